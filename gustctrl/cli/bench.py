"""``gustctrl bench``: timing benchmarks of the solver, the plant and the deployed controllers.

The options and the printed tables are here; the measurements are in
`gustctrl.bench.solver` (solver, plant) and `gustctrl.bench.controllers` (controllers).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from gustctrl.cli import _args

BAR_MS = 8.0
PLANT_BAR_S = 5.0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="timing benchmarks", description="Timing benchmarks.")
    targets = p.add_subparsers(dest="target", metavar="TARGET")
    s = targets.add_parser(
        "solver",
        help="median ms per solver step on the paper grid",
        description="Median wall time per step (one core) on the paper grid "
        "for a fixed and a pitching plate, set-up time and peak memory, "
        f"against the bar of {BAR_MS} ms per step for the pitching plate.",
    )
    s.add_argument("--steps", type=_args.limited("bench_steps"), default=200,
                   help="steps per timed block")
    s.add_argument("--repeats", type=_args.limited("repeats"), default=5,
                   help="alternating blocks per configuration")
    s.add_argument("--profile", action="store_true", help="also break a step down by component")
    s.add_argument("--json", action="store_true", help="print the result as JSON")
    s.set_defaults(func=run_solver)
    pl = targets.add_parser("plant", help="IBPM plant timings (paper grid): one episode, "
                            "or plate-steps per second of the batched plant",
                            description="Without --batch: median wall time of a 100-step "
                            "single-gust episode including reset on the paper grid (one core; "
                            f"bar {PLANT_BAR_S} s), and two episodes in two processes at once. "
                            "With --batch: plate-steps per second of the batched plant for "
                            "each batch size, beside the float64 single-plate plant timed in "
                            "alternating blocks of the same run.")
    pl.add_argument("--repeats", type=_args.limited("repeats"), default=5,
                    help="timed blocks per configuration")
    pl.add_argument("--batch", type=_batches, default=None, metavar="B[,B...]",
                    help="batch sizes of the batched plant, e.g. 24 or 24,72,256")
    pl.add_argument("--dtype", choices=["float32", "float64"], default="float32",
                    help="precision of the batched plant (default float32)")
    pl.add_argument("--device", type=_args.torch_device, default="cpu",
                    help="cpu (default), cuda or cuda:N")
    pl.add_argument("--steps", type=_args.limited("bench_steps"), default=20,
                    help="control steps per timed block (default 20)")
    pl.add_argument("--json", action="store_true", help="print the result as JSON")
    pl.set_defaults(func=run_plant)
    _register_controller(targets)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])


def run_solver(args: argparse.Namespace) -> int:
    from gustctrl.bench.solver import bench_solver, profile_step

    res = bench_solver(steps=args.steps, repeats=args.repeats)
    res["bar_ms"] = BAR_MS
    res["meets_bar"] = res["pitching_ms_per_step"] <= BAR_MS
    if args.profile:
        res["profile_ms_per_step"] = dict(profile_step())
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    print(f"paper grid {res['grid']}, {res['body_points']} plate points")
    print(
        f"fixed plate    : {res['fixed_ms_per_step']:.2f} ms/step (median of {args.repeats} blocks)"
    )
    print(
        f"pitching plate : {res['pitching_ms_per_step']:.2f} ms/step "
        f"({res['pitching_over_fixed']:.2f}x fixed; bar {BAR_MS} ms: "
        f"{'met' if res['meets_bar'] else 'NOT met'})"
    )
    print(f"set-up         : {res['setup_cold_s']:.2f} s cold, {res['setup_warm_s']:.2f} s warm")
    print(f"peak memory    : {res['peak_rss_mb']:.0f} MB")
    if args.profile:
        for k, v in res["profile_ms_per_step"].items():
            print(f"  {k:45s} {v:6.2f} ms")
    return 0


def _batches(text: str) -> tuple[int, ...]:
    limited = _args.limited("batch")
    return tuple(limited(v) for v in text.split(","))


def run_batched_plant(args: argparse.Namespace) -> int:
    from gustctrl.bench.solver import bench_batched_plant

    res = bench_batched_plant(args.batch, args.dtype, args.device, args.steps, args.repeats)
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    print(f"{res['device_name']} ({res['device']}, {res['torch_threads']} torch thread(s)); "
          f"median of {args.repeats} blocks of {args.steps} control steps")
    print(f"single plate, float64 (IBPMPlant): {res['single_float64_ms_per_step']:.2f} ms per "
          f"step, {1e3 / res['single_float64_ms_per_step']:.0f} plate-steps/s")
    for row in res["batched"]:
        print(f"batch {row['batch']:4d}, {res['dtype']}: {row['ms_per_plate_step']:.3f} ms per "
              f"plate-step, {row['plate_steps_per_s']:.0f} plate-steps/s "
              f"({row['ratio_to_single_float64']:.2f}x the single plate's step)")
    print(f"peak resident memory: {res['peak_rss_mb']:.0f} MB")
    return 0


def run_plant(args: argparse.Namespace) -> int:
    if args.batch is not None:
        return run_batched_plant(args)
    from gustctrl.bench.solver import bench_plant

    res = bench_plant(repeats=args.repeats)
    res["bar_s"] = PLANT_BAR_S
    res["meets_bar"] = res["episode_s_median"] <= PLANT_BAR_S
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    print(f"100-step episode incl. reset: {res['episode_s_median']:.2f} s median of "
          f"{args.repeats} (bar {PLANT_BAR_S} s: {'met' if res['meets_bar'] else 'NOT met'})")
    print("two episodes in two processes: "
          + ", ".join(f"{v:.2f} s" for v in res["two_processes_episode_s"])
          + f" ({res['ratio_parallel_over_single']:.2f}x a single episode)")
    return 0


def _register_controller(targets: argparse._SubParsersAction) -> None:
    """Add the ``controller`` target to ``gustctrl bench``'s sub-parsers."""
    # numpy and the standard library only: torch and onnxruntime load when it runs
    from gustctrl.bench.controllers import BAR_US, CHORD_M, SPEED_M_S

    c = targets.add_parser(
        "controller", help="microseconds per decision: ONNX vs torch policy vs PID vs P",
        description="Median and p99 wall time per controller decision (batch 1, one core) "
        "of the ONNX controller, the same policy in torch, PID and P, against the bar of "
        f"{BAR_US:g} microseconds for ONNX and the control period of a {CHORD_M} m plate at "
        f"{SPEED_M_S:g} m/s.")
    c.add_argument("--onnx", type=Path, default=None, help="exported controller (default: the "
                   "first shipped one)")
    c.add_argument("--checkpoint", type=Path, default=None,
                   help="the checkpoint the ONNX file came from (for the torch timing)")
    c.add_argument("--decisions", type=_args.limited("decisions"), default=5000,
                   help="timed decisions per controller")
    c.add_argument("--threads", type=_args.limited("threads"), default=1)
    c.add_argument("--json", action="store_true", help="print the result as JSON")
    c.set_defaults(func=run_controller)


def run_controller(args: argparse.Namespace) -> int:
    from gustctrl.bench.controllers import bench_controllers

    # a bad pair (missing file, another policy) is the CLI's one-line error, exit 2
    res = bench_controllers(args.onnx, args.checkpoint, decisions=args.decisions,
                            threads=args.threads)
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    lat, per = res["latency"], res["control_period"]
    print(f"model {res['model']} ({res['encoder']}, window {res['window']}), {res['threads']} "
          f"thread(s), {res['decisions_per_controller']} decisions each")
    for name, label in (("onnx", "ONNX (onnxruntime)"), ("onnx_session_run", "  session.run only"),
                        ("torch", "torch policy"), ("pid", "PID"), ("p", "P")):
        print(f"{label:22s} median {lat[name]['median_us']:8.1f} us   p99 "
              f"{lat[name]['p99_us']:8.1f} us")
    print(f"bar: ONNX median <= {res['bar_us']:g} us: {'met' if res['meets_bar'] else 'NOT met'}")
    print(f"control period of a {per['chord_m']} m plate at {per['speed_m_s']:g} m/s: "
          f"{per['seconds'] * 1e6:.0f} us (dt_control {per['dt_control']:g} x c/U); ONNX median "
          f"is {100 * res['onnx_median_fraction_of_period']:.1f}% of it, p99 "
          f"{100 * res['onnx_p99_fraction_of_period']:.1f}%")
    return 0
