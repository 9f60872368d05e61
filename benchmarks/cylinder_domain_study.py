"""Domain study of the Re = 100 cylinder: where the outflow edge is, and the outflow sponge.

Runs the cylinder of the ``cylinder100`` validation case (dx, dt = 0.4 dx, the same
trigger gust) in boxes that end at different x, with and without an `OutflowSponge`,
and prints the Strouhal number, mean drag and lift amplitude of each. Histories go to
docs/results/cylinder100/<label>.npz and a lift-history figure to
docs/figures/cylinder100_domain_dx<dx>.png.

Usage: python benchmarks/cylinder_domain_study.py [--runs 10:0,14:4 ...] [--workers 2]
       [--fft-threads 1] [--ylim 3 --dt-factor 0.4 --spacing 1.4]
The last three are the sensitivity settings (box half-height, dt/dx, surface-point
spacing/dx); runs that change them get the change in their file names.
A run is EDGE:SPONGE_WIDTH (0 = no sponge). One run with the edge at x = 14 takes
~15 min on one core at dx = 0.025. Each run checkpoints its flow state every 1000 steps
to runs/cylinder100/ and a rerun of the same command resumes it, so a fine-grid run can
span sessions.

Grid sequencing: ``--keep-state 48`` writes each run's flow state at t = 48 to
runs/cylinder100/<label>.t48.state.npz, and ``--seed 0.015:48`` starts the runs from the
dx = 0.015 flow of the same box at t = 48, resampled onto the grid ``--dx`` (their
labels end in ``_from0.015_at48``; histories begin at t = 48, so choose ``--window``
to leave out the adjustment after the start). Where that state file is missing the
dx = 0.015 flow is run to t = 48 first (`WakeRun.run_resumable`).
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np
import scipy.fft

from gustctrl.flow.solver import SOLVER_REVISION
from gustctrl.studies.validation import WakeRun, shedding_cycles, shedding_stats

OUT = Path("docs/results/cylinder100")
#: The study's tables (run records, not user pages) go to the research folder.
RECORDS = Path("lab/results/validation")
# flow-state checkpoints of runs in progress (git-ignored; a run that finds its file resumes)
CHECKPOINTS = Path("runs/cylinder100")


def run_one(run: WakeRun, fft_threads: int = 1, keep: tuple[float, ...] = ()) -> str:
    OUT.mkdir(parents=True, exist_ok=True)
    # threaded FFTs change no result: each 1-D transform is still done by one thread
    with scipy.fft.set_workers(fft_threads):
        history = run.run_resumable(CHECKPOINTS, progress=True, keep=keep)
    run.save(OUT / f"{run.label}.npz", *history)
    return run.label


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", default="10:0,10:4,14:4,18:4")
    ap.add_argument("--dx", type=float, default=0.025)
    ap.add_argument("--t-end", type=float, default=120.0)
    ap.add_argument("--window", type=float, default=60.0)
    ap.add_argument("--ylim", type=float, default=3.0, help="box half-height (D)")
    ap.add_argument("--dt-factor", type=float, default=0.4, help="dt / dx")
    ap.add_argument("--spacing", type=float, default=1.4,
                    help="surface-point spacing / dx")
    ap.add_argument("--workers", type=int, default=2, help="runs in parallel")
    ap.add_argument("--fft-threads", type=int, default=1,
                    help="threads for each run's FFTs (use the cores --workers leaves idle)")
    ap.add_argument("--figure", default=None,
                    help="lift-history figure of these runs (default docs/figures/"
                    "cylinder100_domain_dx<dx><variant>.png; '-' for none)")
    ap.add_argument("--keep-state", type=float, action="append", default=[],
                    metavar="T", help="write each run's flow state at time T (repeatable)")
    ap.add_argument("--seed", default=None, metavar="DX:T",
                    help="start from the flow of the same box on grid DX at time T "
                    "(written there by --keep-state T)")
    ap.add_argument("--cycles", action="store_true",
                    help="also print each run's shedding periods and per-cycle mean C_D "
                    "over the window (how a sequenced run settles)")
    ap.add_argument("--report-only", action="store_true",
                    help="only tabulate the histories already in docs/results/cylinder100")
    args = ap.parse_args()
    runs = [tuple(float(v) for v in r.split(":")) for r in args.runs.split(",")]
    seed_dx, seed_t = (float(v) for v in args.seed.split(":")) if args.seed else (0.0, 0.0)
    specs = [WakeRun(args.dx, e, w, args.t_end, args.window, args.ylim, args.dt_factor,
                     args.spacing, seed_dx, seed_t) for e, w in runs]
    if not args.report_only:
        with ProcessPoolExecutor(args.workers) as pool:
            for f in [pool.submit(run_one, spec, args.fft_threads, tuple(args.keep_state))
                      for spec in specs]:
                print("done", f.result(), flush=True)
    rows, histories = [], []
    for spec in specs:
        # refuses a history of other settings or of another solver revision
        t, cl, cd = spec.load(OUT / f"{spec.label}.npz")
        histories.append({"t": t, "cl": cl, "cd": cd})
        t_from = float(t[-1]) - args.window
        sh = shedding_stats(t, cl, cd, t_from)
        rows.append({"label": spec.label, "edge": spec.edge, "sponge": spec.sponge,
                     "dx": spec.dx, "ylim": spec.ylim, "dt_factor": spec.dt_factor,
                     "spacing": spec.spacing, "seed_dx": spec.seed_dx, "seed_t": spec.seed_t,
                     "t_from": t_from, "solver": SOLVER_REVISION, **sh.__dict__})
    print(f"{'edge':>5} {'sponge':>6} {'St':>7} {'mean CD':>8} {'CL amp':>7} {'spread':>7}")
    for r in rows:
        print(f"{r['edge']:5g} {r['sponge']:6g} {r['strouhal']:7.4f} {r['mean_cd']:8.4f} "
              f"{r['cl_amplitude']:7.4f} {r['cl_amplitude_spread']:7.4f}")
    if args.cycles:
        for spec, r, d in zip(specs, rows, histories, strict=True):
            periods, cycle_cd = shedding_cycles(d["t"], d["cl"], d["cd"], r["t_from"])
            print(f"{spec.label}: periods {np.round(periods, 4).tolist()}, "
                  f"cycle-mean C_D {np.round(cycle_cd, 4).tolist()}")
    # one record per grid, updated in place: a row is replaced only by the same run
    # evaluated over the same window by the same solver revision (rows without one are
    # revision 1)
    RECORDS.mkdir(parents=True, exist_ok=True)
    record = RECORDS / f"cylinder100_study_dx{args.dx:g}.json"
    old = json.loads(record.read_text()) if record.exists() else []
    new = {(r["label"], r["t_from"], r["solver"]) for r in rows}
    kept = [r for r in old if (r["label"], r.get("t_from"), r.get("solver", 1)) not in new]
    record.write_text(json.dumps(kept + rows, indent=2))
    if args.figure == "-":
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4))
    for spec, d in zip(specs, histories, strict=True):
        sel = d["t"] > d["t"][-1] - 30.0
        ax.plot(d["t"][sel], d["cl"][sel], lw=1, label=f"edge x={spec.edge:g}, "
                + (f"sponge {spec.sponge:g}" if spec.sponge else "no sponge")
                + (f", from dx={spec.seed_dx:g} at t={spec.seed_t:g}" if spec.seed_dx else ""))
        from_rest = replace(spec, seed_dx=0.0, seed_t=0.0)
        if spec.seed_dx and (OUT / f"{from_rest.label}.npz").exists():
            # a sequenced run against the same grid's run from rest, where there is one
            # (its load refuses a history of another revision or other settings)
            rt, rcl, _ = from_rest.load(OUT / f"{from_rest.label}.npz")
            keep = (rt >= d["t"][sel][0]) & (rt <= d["t"][-1])
            ax.plot(rt[keep], rcl[keep], "k--", lw=0.8,
                    label=f"edge x={spec.edge:g}, from rest")
        seed_grid = replace(spec, dx=spec.seed_dx, seed_dx=0.0, seed_t=0.0)
        if spec.seed_dx and (OUT / f"{seed_grid.label}.npz").exists():
            # the seed's grid over the same window, to show what the finer grid changed;
            # its run may end at another time, which load then checks against
            seed_end = float(np.load(OUT / f"{seed_grid.label}.npz")["t"][-1])
            st, scl, _ = replace(seed_grid, t_end=seed_end).load(
                OUT / f"{seed_grid.label}.npz")
            keep = (st >= d["t"][sel][0]) & (st <= d["t"][-1])
            ax.plot(st[keep], scl[keep], ":", color="0.4", lw=0.8,
                    label=f"dx={spec.seed_dx:g} (the seed's grid), from rest")
    ax.set_xlabel("t U/D")
    ax.set_ylabel("C_L")
    ax.set_title(f"Cylinder Re = 100, dx = {args.dx:g}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.figure or f"docs/figures/cylinder100_domain_dx{args.dx:g}"
                f"{specs[0].variant}.png", dpi=120)


if __name__ == "__main__":
    main()
