"""``gustctrl linear``: stability of the sampled P loop, linear controller design on the
thin-airfoil models (gustctrl.linear), and the IBPM-versus-linear comparison."""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from gustctrl.aero.models import PRESETS
from gustctrl.cli import _args
from gustctrl.linear import analysis


def _gains(text: str) -> list[float]:
    """``--gains``: comma-separated finite numbers (at most the sweep-values limit)."""
    from gustctrl.limits import exceeds

    try:
        gains = [_args.finite_float(v.strip()) for v in text.split(",") if v.strip()]
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated finite numbers, got {text!r}") from None
    if not gains:
        raise argparse.ArgumentTypeError(f"expected at least one gain, got {text!r}")
    problem = exceeds("sweep_values", len(gains))
    if problem:
        raise argparse.ArgumentTypeError(f"{len(gains)} gains: {problem}")
    return gains


def _pole_entry(z: np.ndarray) -> dict:
    rate = analysis.control_rate_pole(z)
    rho = float(np.abs(z).max())
    return {"spectral_radius": rho, "stable": bool(rho < 1.0),
            "control_rate_pole": None if rate is None else [rate.real, rate.imag],
            "poles": [[float(v.real), float(v.imag)] for v in z]}


def _loop_controller(spec: str, dt: float):
    """The P, PID or linear controller of ``spec`` as the discrete StateSpace the loop
    analysis takes."""
    from gustctrl.controllers import PID, LinearController, P, controller_from_spec

    try:
        ctrl = controller_from_spec(spec)
    except (ValueError, KeyError, TypeError, OSError) as exc:
        raise ValueError(f"--controller: {exc}") from None
    if isinstance(ctrl, P):
        return ctrl, analysis.pid_statespace(ctrl.kp, dt=dt)
    if isinstance(ctrl, PID):
        if abs(ctrl.dt_control - dt) > 1e-12:
            raise ValueError(f"--controller: its dt_control {ctrl.dt_control:g} differs from "
                             f"--dt {dt:g}")
        return ctrl, analysis.pid_statespace(ctrl.kp, ctrl.ki, ctrl.kd, ctrl.tf, dt=dt)
    if isinstance(ctrl, LinearController):
        if abs(ctrl.dt_control - dt) > 1e-12:
            raise ValueError(f"--controller: its dt {ctrl.dt_control:g} differs from "
                             f"--dt {dt:g}")
        # the loop reads the plate model's outputs by these names (cdp taps are not in it)
        names = [s.replace("[", "").replace("]", "") for s in ctrl.inputs]
        if not names or names[-1] != "action" or any(
                s not in ("cl", "alpha", "alpha_dot") for s in names[:-1]):
            raise ValueError(f"--controller: a linear spec needs inputs from cl, alpha, "
                             f"alpha_dot followed by action, got {ctrl.inputs}")
        import control

        ss = control.ss(ctrl.A, ctrl.B, ctrl.C, ctrl.D, ctrl.dt_control, inputs=names,
                        outputs=["alpha_ddot"])
        return ctrl, ss
    raise ValueError(f"--controller: only p, pid and linear specs have a linear loop here, "
                     f"got {spec!r}")


def _pole_line(label: str, g: dict) -> str:
    z = np.array([complex(*p) for p in g["poles"]])
    lead = ", ".join(f"{v.real:+.4f}{v.imag:+.4f}j" for v in z[:3])
    rate = g["control_rate_pole"]
    rate_text = ("none" if rate is None
                 else f"{rate[0]:+.4f}{rate[1]:+.4f}j (|z| = {abs(complex(*rate)):.4f})")
    return (f"  {label}: spectral radius {g['spectral_radius']:.6f} "
            f"({'stable' if g['stable'] else 'UNSTABLE'}); leading poles {lead}; "
            f"control-rate pole {rate_text}")


def _stability(args: argparse.Namespace) -> int:
    rng = analysis.stable_gain_range(args.pivot, args.model, args.dt, kp_max=args.kp_max)
    sampled = analysis.pitch_model(args.pivot, args.model, args.dt)
    gains = [{"kp": kp, **_pole_entry(analysis.closed_loop_poles(kp, sampled))}
             for kp in args.gains]
    out = {**rng.to_dict(), "gains": gains}
    loops = []
    for spec in args.controller or []:
        ctrl, ss = _loop_controller(spec, args.dt)
        loops.append({"controller": ctrl.spec(),
                      **_pole_entry(analysis.loop_poles(ss, args.pivot, args.model))})
    if loops:
        out["controllers"] = loops
    if args.plot:
        out["plot"] = analysis.plot_spectral_radius_sweep(args.plot, (args.pivot,), args.model,
                                                          args.dt)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"P law alpha_ddot = Kp (C_L - C_Lref), one-step delay, {args.model} model, "
          f"pivot d = {rng.pivot:+.3f}, dt = {rng.dt}")
    if not rng.intervals:
        print(f"  no stable gain in [-{rng.kp_max:g}, {rng.kp_max:g}]")
    for lo, hi in rng.intervals:
        print(f"  stable for {lo:.6g} < Kp < {hi:.6g}")
    for g in gains:
        print(_pole_line(f"Kp = {g['kp']:g}", g))
    for spec, g in zip(args.controller or [], loops, strict=True):
        print(_pole_line(spec, g))
    if args.plot:
        print(f"  sweep plot written to {args.plot}")
    return 0


# The design parameters --opt may set: the float keywords of each design function.
_DESIGN_OPTS = {
    "lqg": ("cl_scale", "rate_scale", "alpha_weight", "gust_bandwidth", "gust_intensity",
            "cl_noise", "alpha_noise", "cdp_noise", "accel_noise"),
    "hinf": ("bandwidth", "peak", "low_freq_gain", "effort_weight", "integrator_shift"),
}


def _design_opts(kind: str, items: list[str]) -> dict[str, float]:
    """``["KEY=VALUE", ...]`` -> keywords of the ``kind`` design, or one-line ValueError."""
    opts: dict[str, float] = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or key not in _DESIGN_OPTS[kind]:
            raise ValueError(f"--opt {item!r}: {kind} takes KEY=VALUE with KEY one of "
                             f"{', '.join(_DESIGN_OPTS[kind])}")
        try:
            opts[key] = float(value)
        except ValueError:
            raise ValueError(f"--opt {item!r}: {value!r} is not a number") from None
    return opts


def _design(args: argparse.Namespace) -> int:
    opts = _design_opts(args.kind, args.opt or [])
    if args.kind == "lqg":
        ctrl = analysis.design_lqg(args.pivot, args.model, args.dt,
                                   measure_sensors=args.sensors, **opts)
    else:
        try:
            ctrl = analysis.design_mixsyn(args.pivot, args.model, args.dt, **opts)
        except ImportError as exc:
            print(f"gustctrl linear design hinf: {exc}", file=sys.stderr)
            return 1
    spec = analysis.controller_spec(ctrl)
    with open(args.out, "w") as f:
        json.dump(spec, f, indent=1)
    print(f"{args.kind} controller for the {args.pivot}-chord {args.model} model "
          f"({ctrl.nstates} states, inputs {spec['inputs']}, dt {spec['dt']}) written to "
          f"{args.out}")
    return 0


def _compare(args: argparse.Namespace) -> int:
    from gustctrl.studies.linear_compare import run_comparison, write_comparison

    grid = None
    if args.coarse:
        from gustctrl.flow import Grid

        grid = Grid((-1.395, 2.175), (-0.885, 0.885), 0.03)
    results = run_comparison(args.case or ["single-15:0"], args.pivot, args.models, grid,
                             args.weak_strength, use_cache=not args.no_cache,
                             progress=args.progress)
    paths = write_comparison(results, args.out, stem=f"compare_{args.pivot}")
    names = list(args.models)
    print(f"{'input':<24}{'peak |C_L| IBPM':>16}" + "".join(f"{'err ' + m:>16}" for m in names))
    for r in results:
        row = r.row()
        print(f"{row['input']:<24}{row['peak_cl_ibpm']:>16.3f}"
              + "".join(f"{row['error_' + m]:>16.3f}" for m in names)
              + (f"   IBPM vs scaled weak run {row['error_ibpm-scaled']:.3f}"
                 if "error_ibpm-scaled" in row else ""))
    print("written: " + ", ".join(str(p) for p in paths.values()))
    return 0


def _models(text: str) -> list[str]:
    names = [v.strip() for v in text.split(",") if v.strip()]
    bad = [n for n in names if n not in PRESETS]
    if bad or not names:
        raise argparse.ArgumentTypeError(
            f"--models must be comma-separated names from {sorted(PRESETS)}, got {text!r}")
    return names


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("linear", help="linear (Theodorsen/Wagner/Kussner) analysis and "
                              "controller design")
    sub = p.add_subparsers(dest="linear_command", metavar="ACTION", required=True)

    def common(q: argparse.ArgumentParser) -> None:
        q.add_argument("--pivot", choices=["mid", "quarter"], default="mid")
        q.add_argument("--model", choices=sorted(PRESETS), default="classical")
        q.add_argument("--dt", type=_args.positive_float, default=0.03,
                       help="control step (default 0.03)")

    s = sub.add_parser("stability", help="stable Kp range of the sampled P loop")
    common(s)
    s.add_argument("--gains", type=_gains, default=[1.0, 2.0, 3.0],
                   help="comma-separated gains at which to print closed-loop poles")
    s.add_argument("--kp-max", type=_args.positive_float, default=1000.0,
                   help="search |Kp| up to this")
    s.add_argument("--controller", action="append", metavar="SPEC",
                   help="also print the linearised loop poles of this P, PID or linear spec (off "
                   "saturation; repeatable), e.g. pid:kp=30,ki=1900,kd=2")
    s.add_argument("--json", action="store_true", help="print JSON")
    s.add_argument("--plot", metavar="PNG", help="write a spectral-radius sweep plot")
    s.set_defaults(func=_stability)

    d = sub.add_parser("design", help="design a discrete linear controller, write it as JSON")
    d.add_argument("kind", choices=["lqg", "hinf"])
    common(d)
    d.add_argument("--sensors", action="store_true", help="LQG: also measure the 10 taps")
    d.add_argument("--opt", action="append", metavar="KEY=VALUE",
                   help="design parameter (repeatable). lqg: " + ", ".join(_DESIGN_OPTS["lqg"])
                   + " (gustctrl.linear.analysis.design_lqg); hinf: "
                   + ", ".join(_DESIGN_OPTS["hinf"]) + " (design_mixsyn)")
    d.add_argument("--out", required=True, help="output JSON file")
    d.set_defaults(func=_design)

    c = sub.add_parser("compare", help="IBPM against linear models: lift histories and error "
                       "norms for a small manoeuvre, a weak gust and strong gust cases")
    c.add_argument("--case", action="append", metavar="CASES",
                   help="strong-gust case(s), e.g. single-15:0 (repeatable; default "
                   "single-15:0); the first one's gusts also give the weak-gust input")
    c.add_argument("--pivot", choices=["mid", "quarter"], default="mid")
    c.add_argument("--models", type=_models,
                   default=[m for m in ("classical", "fitted") if m in PRESETS],
                   help="comma-separated linear models (default classical,fitted)")
    c.add_argument("--weak-strength", type=_args.positive_float, default=0.03,
                   help="gust strength of the weak input (eq. 1 = 1; default 0.03)")
    c.add_argument("--coarse", action="store_true",
                   help="IBPM on the coarse test grid (dx = 0.03) instead of the paper grid")
    c.add_argument("--no-cache", action="store_true", help="do not reuse cached IBPM runs")
    c.add_argument("--progress", action="store_true", help="show progress bars")
    c.add_argument("--out", required=True, help="output folder")
    c.set_defaults(func=_compare)
