"""``gustctrl simulate``: one closed-loop episode on a plant, or (``--flow``) a raw flow run.

Episode mode (default) resets a plant with gusts (``--gusts N --seed S`` drawn per
Table I, or explicit ones), runs a controller (default: none) and writes the measurement
history (CSV and NPZ), a JSON summary of the episode metrics, a lift/action history
PNG and, on the IBPM plant, a final vorticity snapshot (``--animate``: a GIF).

Flow mode (``--flow``) runs the solver around a plate held at a fixed angle or under
prescribed pitching for a given time and writes the force history, the final flow
state and a vorticity snapshot.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path

from gustctrl.cli import _args
from gustctrl.errors import UsageError
from gustctrl.limits import check_limit


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="run one episode on a plant (default) or a raw flow simulation (--flow)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--plant", default="ibpm", choices=["ibpm", "linear"],
                   help="episode mode: which plant (default ibpm)")
    p.add_argument("--pivot", default="mid", type=_args.pivot,
                   help="'mid', 'quarter' or the distance d from mid-chord (chords)")
    p.add_argument("--controller", default="none", metavar="SPEC",
                   help="controller spec, e.g. 'none', 'p:kp=60', 'pid:kp=40,ki=5,kd=1' or a "
                   "JSON file (episode mode)")
    p.add_argument("--gusts", type=_args.limited("gusts", _args.non_negative_int), default=1,
                   metavar="N",
                   help="number of Table I gusts to draw (episode mode; default 1)")
    p.add_argument("--seed", type=_args.non_negative_int, default=0,
                   help="seed of the gust draw")
    p.add_argument("--gusts-json", default=None, metavar="FILE", type=_args.existing_file,
                   help="explicit gusts: a JSON list of {Dx, Dy, x0, y0, sigma_x, sigma_y, t0, "
                   "sigma_t, strength} (strength defaults to the calibrated "
                   "PAPER_GUST_STRENGTH, as for drawn gusts); replaces the random draw")
    p.add_argument("--gust", action="append", default=[], metavar="K=V,...",
                   help="one explicit gust as comma-separated parameters (repeatable), e.g. "
                   "'Dy=0.5,y0=0.1,sigma_x=0.07,sigma_y=0.07'")
    p.add_argument("--duration", type=_args.limited("duration", _args.positive_float),
                   default=None,
                   help="episode length (default: max(3, 0.75 n) time units for n gusts: 3 up to "
                   "four, 6 for eight)")
    p.add_argument("--animate", action="store_true", help="also write animation.gif (ibpm)")
    p.add_argument("--flow", action="store_true",
                   help="raw flow mode: prescribed kinematics instead of a control loop")
    p.add_argument("--time", type=_args.limited("duration", _args.positive_float), default=3.0,
                   help="flow mode: simulated time")
    p.add_argument("--alpha", type=_args.finite_float, default=0.0,
                   help="flow mode: fixed angle in degrees (positive counter-clockwise = nose "
                   "down)")
    p.add_argument("--pitch", default=None, metavar="SPEC",
                   help="flow mode: 'ramp:accel=A,start=T' (constant alpha_ddot from rest) or "
                   "'sine:amp=DEG,freq=F' (alpha = amp sin(2 pi F t))")
    p.add_argument("--initial-state", default=None, metavar="FILE", type=_args.existing_file,
                   help="flow mode: start from a saved flow state instead of an impulsive start")
    p.add_argument("--Re", type=_args.positive_float, default=200.0, help="Reynolds number")
    p.add_argument("--dx", type=_args.positive_float, default=0.015,
                   help="grid spacing (paper: 0.015)")
    p.add_argument("--dt", type=_args.positive_float, default=None,
                   help="solver time step (default 0.006 for the plant, 0.4 dx in flow mode)")
    p.add_argument("--out", default="gustctrl-out/simulate", help="output directory")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=run)


def _parse_kv(text: str, option: str) -> dict[str, float]:
    """``"k=v,k=v"`` as numbers; `UsageError` naming ``option`` otherwise."""
    out = {}
    for item in filter(None, text.split(",")):
        k, eq, v = item.partition("=")
        if not eq:
            raise UsageError(f"{option} {text!r}: expected KEY=VALUE, got {item!r}")
        try:
            out[k.strip()] = float(v)
        except ValueError:
            raise UsageError(f"{option} {text!r}: {k.strip()} must be a number, got "
                             f"{v!r}") from None
    return out


def _explicit_gusts(args):
    from gustctrl.gusts import Gust, GustSequence

    gusts = []
    if args.gusts_json:
        try:
            gusts.extend(GustSequence.from_json(Path(args.gusts_json).read_text()).gusts)
        except (ValueError, TypeError, KeyError, AttributeError, OSError) as exc:
            from gustctrl.cli import _one_line

            raise UsageError(f"--gusts-json {args.gusts_json}: {_one_line(exc)} (expected a "
                             "JSON list of gust objects, or an object with 'gusts')") from None
    for text in args.gust:
        try:
            gusts.append(Gust.from_dict(_parse_kv(text, "--gust")))
        except (ValueError, TypeError) as exc:
            if isinstance(exc, UsageError):
                raise
            raise UsageError(f"--gust {text!r}: {exc}") from None
    return GustSequence(tuple(gusts)) if (args.gusts_json or args.gust) else None


def _controller(text: str):
    from gustctrl.controllers import controller_from_spec

    try:
        return controller_from_spec(text)
    except (ValueError, TypeError, KeyError, OSError) as exc:
        from gustctrl.cli import _one_line

        raise UsageError(f"--controller {text}: {_one_line(exc)}") from None


def _grid(dx: float):
    from gustctrl.flow import Grid

    base = Grid()
    cells = ((base.xlim[1] - base.xlim[0]) / dx) * ((base.ylim[1] - base.ylim[0]) / dx)
    check_limit("grid_cells", cells, "--dx", detail=f"--dx {dx:g} on the paper box")
    if abs(dx - base.dx) < 1e-12:
        return base
    snap = [round(v / dx) * dx for v in (*base.xlim, *base.ylim)]
    return Grid((snap[0], snap[1]), (snap[2], snap[3]), dx)


def run(args: argparse.Namespace) -> int:
    return run_flow(args) if args.flow else run_episode(args)


def run_episode(args: argparse.Namespace) -> int:
    import numpy as np

    from gustctrl.gusts import sample_gusts
    from gustctrl.result_plots import plot_histories, save_figure
    from gustctrl.sim import simulate

    out = _args.output_dir(args.out, "--out")
    controller = _controller(args.controller)
    gusts = _explicit_gusts(args)
    if gusts is None:
        gusts = sample_gusts(args.gusts, np.random.default_rng(args.seed))
    if args.plant == "ibpm":
        from gustctrl.plant.ibpm import IBPMPlant

        plant = IBPMPlant(pivot=args.pivot, grid=_grid(args.dx), Re=args.Re,
                          dt=args.dt or 0.006)
    else:
        from gustctrl.plant.linear import LinearPlant

        plant = LinearPlant(pivot=args.pivot)
    runner = plant
    if args.animate and args.plant == "ibpm":
        from gustctrl.vorticity_plots import FrameRecorder

        runner = FrameRecorder(plant, every=2)
    traj = simulate(runner, controller, gusts, duration=args.duration,
                    progress=not args.no_progress)
    traj.save(out / "trajectory.npz")
    (out / "trajectory.csv").write_text(traj.to_csv())
    summary = {"metrics": traj.metrics(), "gusts": gusts.to_list(), "plant": plant.config(),
               "controller": controller.spec()}
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float,
                                                         allow_nan=False))
    save_figure(plot_histories({args.controller: traj}), out / "lift.png")
    written = ["trajectory.npz", "trajectory.csv", "summary.json", "lift.png"]
    if args.plant == "ibpm":
        plant.render(out / "vorticity.png")
        written.append("vorticity.png")
        if args.animate:
            from gustctrl.vorticity_plots import animate

            animate(runner, out / "animation.gif")
            written.append("animation.gif")
    m = traj.metrics()
    print(f"episode reward {m['reward']:.2f}  ||C_L||_2 {m['cl_norm']:.3f}  "
          f"||alpha_ddot||_2 {m['action_norm']:.3f}  cut {m['cut']}")
    print(f"wrote {', '.join(written)} to {out}")
    return 0


def _motion(args):
    from gustctrl.flow import FixedAngle, PitchRamp, PrescribedPitch

    if args.pitch is None:
        return FixedAngle(math.radians(args.alpha))
    kind, _, rest = args.pitch.partition(":")
    kv = _parse_kv(rest, "--pitch")
    if kind == "ramp":
        return PitchRamp(kv.get("accel", 1.0), t_start=kv.get("start", 0.0),
                         alpha0=math.radians(args.alpha))
    if kind == "sine":
        amp, w = math.radians(kv.get("amp", 5.0)), 2 * math.pi * kv.get("freq", 0.5)
        return PrescribedPitch(lambda t: amp * math.sin(w * t),
                               lambda t: amp * w * math.cos(w * t),
                               lambda t: -amp * w * w * math.sin(w * t))
    raise UsageError(f"--pitch must start with 'ramp:' or 'sine:', got {args.pitch!r}")


def run_flow(args: argparse.Namespace) -> int:
    from gustctrl.flow import FlowSolver, FlowState
    from gustctrl.gusts import GustSequence
    from gustctrl.plant.base import pivot_offset
    from gustctrl.progress import progress_bar as tqdm
    from gustctrl.vorticity_plots import save_vorticity

    out = _args.output_dir(args.out, "--out")
    motion = _motion(args)
    seq = _explicit_gusts(args) or GustSequence()
    grid = _grid(args.dx)
    seq.validate_in_box(grid.xlim, grid.ylim)
    dt = args.dt or 0.4 * args.dx
    check_limit("solver_steps", round(args.time / dt), "--time",
                detail=f"--time {args.time:g} / dt {dt:g}")  # before the solver is set up
    solver = FlowSolver(grid, Re=args.Re, dt=dt, motion=motion,
                        pivot=pivot_offset(args.pivot), forcing=seq)
    if args.initial_state:
        solver.set_state(FlowState.load(args.initial_state))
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
    save_vorticity(solver, out / "vorticity.png")
    summary = {"steps": n, "t_end": solver.t, "cl_final": rows[-1][1] if rows else None,
               "cd_final": rows[-1][2] if rows else None, "gusts": seq.to_list(),
               "solver": solver.describe()}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(f"wrote forces.csv, final_state.npz, vorticity.png, summary.json to {out}")
    return 0
