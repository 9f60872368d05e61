"""Domain study of the steady Re = 40 cylinder: how the box's size changes the drag.

A steady wake carries vorticity all the way to the downstream edge. Wherever the box ends
it (an edge or an `OutflowSponge`), the wake's velocity deficit ends too. To the cylinder
this looks like a sink of the deficit flux, about C_D D U / 2, at that distance L. The
sink speeds up the flow at the body by about C_D D U / (4 pi L), so the drag comes out
too high by a relative amount of order C_D D / (2 pi L). The measured excess is about
twice that estimate (docs/validation.md). This script measures the effect: it runs the
``cylinder40`` validation set-up in boxes x in [-2, EDGE], y in [-YLIM, YLIM], with a
sponge of width SPONGE (0 = none), and prints the steady C_D of each (mean over the last
2 time units) and its drift over that interval.

Usage: python benchmarks/cylinder40_domain_study.py --dx 0.05 --t-end 40
           --runs 6:0:2.5,12:4:4,20:6:4,...
Results are merged into lab/results/validation/cylinder40_study.json, one row per
(dx, t_end, edge, sponge, ylim, solver revision).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from gustctrl.flow.solver import SOLVER_REVISION
from gustctrl.studies.validation import steady_drag

OUT = Path("lab/results/validation/cylinder40_study.json")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dx", type=float, default=0.05)
    ap.add_argument("--t-end", type=float, default=40.0)
    ap.add_argument("--runs", default="6:0:2.5,12:4:4,20:6:4,30:10:4")
    args = ap.parse_args()
    rows = []
    print(f"{'edge':>5} {'sponge':>6} {'ylim':>5} {'C_D':>8} {'drift':>9} {'s':>6}")
    for spec in args.runs.split(","):
        edge, sponge, ylim = (float(v) for v in spec.split(":"))
        start = time.perf_counter()
        cd, drift = steady_drag(40.0, args.dx, (-2.0, edge), (-ylim, ylim), args.t_end,
                                sponge)
        row = {"dx": args.dx, "t_end": args.t_end, "edge": edge, "sponge": sponge,
               "ylim": ylim, "solver": SOLVER_REVISION, "cd": cd, "drift": drift,
               "seconds": time.perf_counter() - start}
        rows.append(row)
        print(f"{edge:5g} {sponge:6g} {ylim:5g} {row['cd']:8.4f} {row['drift']:9.2e} "
              f"{row['seconds']:6.0f}", flush=True)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    old = json.loads(OUT.read_text()) if OUT.exists() else []
    fields = ("dx", "t_end", "edge", "sponge", "ylim", "solver")
    new = {tuple(r[k] for k in fields) for r in rows}
    kept = [r for r in old if tuple(r[k] for k in fields) not in new]
    OUT.write_text(json.dumps(kept + rows, indent=2))


if __name__ == "__main__":
    main()
