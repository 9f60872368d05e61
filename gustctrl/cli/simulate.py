"""``gustctrl simulate``: run the flow around a plate and write forces, state and a snapshot."""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="run the flow around a plate (fixed or pitching, optional gusts)",
        description="Runs the IBPM solver around a flat plate from an impulsive start (or a "
        "stored state) and writes forces.csv (t, C_L, C_D, alpha, alpha_dot, circulation), "
        "final_state.npz and vorticity.png into --out.",
    )
    p.add_argument("--time", type=float, default=3.0, help="simulated time (convective units)")
    p.add_argument(
        "--alpha",
        type=float,
        default=0.0,
        help="fixed angle in degrees (positive counter-clockwise = nose down)",
    )
    p.add_argument(
        "--pitch",
        default=None,
        metavar="SPEC",
        help="prescribed pitching instead of a fixed angle: 'ramp:accel=A,start=T' "
        "(constant alpha_ddot from rest) or 'sine:amp=DEG,freq=F' "
        "(alpha = amp sin(2 pi F t))",
    )
    p.add_argument(
        "--pivot", default="mid", help="'mid', 'quarter' or the distance d from mid-chord (chords)"
    )
    p.add_argument(
        "--gusts-json",
        default=None,
        metavar="FILE",
        help="JSON list of gusts (Dx, Dy, x0, y0, sigma_x, sigma_y, t0, sigma_t)",
    )
    p.add_argument(
        "--gust",
        action="append",
        default=[],
        metavar="K=V,...",
        help="one gust as comma-separated parameters (repeatable), e.g. "
        "'Dy=0.5,y0=0.1,sigma_x=0.07,sigma_y=0.07'",
    )
    p.add_argument("--Re", type=float, default=200.0, help="Reynolds number")
    p.add_argument("--dx", type=float, default=0.015, help="grid spacing")
    p.add_argument("--dt", type=float, default=None, help="time step (default 0.4 dx)")
    p.add_argument(
        "--initial-state",
        default=None,
        metavar="FILE",
        help="start from a saved flow state instead of an impulsive start",
    )
    p.add_argument("--out", default="gustctrl-out/simulate", help="output directory")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=run)


def _parse_kv(text: str) -> dict[str, float]:
    out = {}
    for item in filter(None, text.split(",")):
        if "=" not in item:
            raise SystemExit(f"error: expected KEY=VALUE in {text!r}, got {item!r}")
        k, v = item.split("=", 1)
        out[k.strip()] = float(v)
    return out


def _motion(args):
    from gustctrl.flow import FixedAngle, PitchRamp, PrescribedPitch

    if args.pitch is None:
        return FixedAngle(math.radians(args.alpha))
    kind, _, rest = args.pitch.partition(":")
    kv = _parse_kv(rest)
    if kind == "ramp":
        return PitchRamp(
            kv.get("accel", 1.0), t_start=kv.get("start", 0.0), alpha0=math.radians(args.alpha)
        )
    if kind == "sine":
        amp, w = math.radians(kv.get("amp", 5.0)), 2 * math.pi * kv.get("freq", 0.5)
        return PrescribedPitch(
            lambda t: amp * math.sin(w * t),
            lambda t: amp * w * math.cos(w * t),
            lambda t: -amp * w * w * math.sin(w * t),
        )
    raise SystemExit(f"error: --pitch must start with 'ramp:' or 'sine:', got {args.pitch!r}")


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from gustctrl.flow import FlowSolver, FlowState, Grid
    from gustctrl.gusts import Gust, GustSequence
    from gustctrl.plant.base import pivot_offset
    from gustctrl.viz import save_vorticity

    gusts = []
    if args.gusts_json:
        gusts.extend(GustSequence.from_json(Path(args.gusts_json).read_text()).gusts)
    gusts.extend(Gust.from_dict(_parse_kv(g)) for g in args.gust)
    seq = GustSequence(tuple(gusts))
    base = Grid()
    xl = (round(base.xlim[0] / args.dx) * args.dx, round(base.xlim[1] / args.dx) * args.dx)
    yl = (round(base.ylim[0] / args.dx) * args.dx, round(base.ylim[1] / args.dx) * args.dx)
    grid = Grid(xl, yl, args.dx)
    seq.validate_in_box(grid.xlim, grid.ylim)
    solver = FlowSolver(
        grid,
        Re=args.Re,
        dt=args.dt or 0.4 * args.dx,
        motion=_motion(args),
        pivot=pivot_offset(args.pivot),
        forcing=seq,
    )
    if args.initial_state:
        solver.set_state(FlowState.load(args.initial_state))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    n = round(args.time / solver.dt)
    rows = []
    for _ in tqdm(range(n), desc="simulate", unit="step", disable=args.no_progress):
        o = solver.step()
        rows.append((o.t, o.cl, o.cd, o.alpha, o.alpha_dot, o.circulation))
    with open(out / "forces.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", "cl", "cd", "alpha", "alpha_dot", "circulation"])
        w.writerows(rows)
    solver.get_state().save(out / "final_state.npz")
    save_vorticity(solver, out / "vorticity.png", sensors=None)
    summary = {
        "steps": n,
        "t_end": solver.t,
        "cl_final": rows[-1][1] if rows else None,
        "cd_final": rows[-1][2] if rows else None,
        "gusts": seq.to_list(),
        "solver": solver.describe(),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(f"wrote {out}/forces.csv, final_state.npz, vorticity.png, summary.json")
    return 0
