"""``gustctrl sweep``: the P-gain sweep of the paper and the PID tuner.

``gustctrl sweep kp --pivot quarter --values 0,1,2,3,4 --cases single-15 --out DIR``
writes ``sweep.json``, ``sweep.csv`` (one per pivot) and ``sweep.png``;
``gustctrl sweep pid --cases train:single-30 --budget 60 --eval-cases single-15`` tunes a
PID on training cases and reports it on evaluation cases next to the best P gain.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable
from pathlib import Path

from gustctrl.cli import _args
from gustctrl.cli._common import (
    add_common_args,
    cases_from_args,
    evaluator_options,
    plant_from_args,
)
from gustctrl.limits import exceeds

__all__ = ["parse_values", "register"]


def parse_values(text: str) -> list[float]:
    """``"0,1,2"`` or ``"start:stop:step"`` (stop included) or a mix: ``"0:50:10,55,60"``;
    returned sorted, without repeats."""
    out: list[float] = []
    for part in filter(None, (s.strip() for s in text.split(","))):
        if ":" in part:
            try:
                start, stop, step = (float(v) for v in part.split(":"))
            except ValueError:
                raise ValueError(f"range {part!r}: expected start:stop:step") from None
            if not all(map(math.isfinite, (start, stop, step))):
                raise ValueError(f"range {part!r}: start, stop and step must be finite")
            if step <= 0 or stop < start:
                raise ValueError(f"range {part!r}: need step > 0 and stop >= start")
            count = math.floor((stop - start) / step + 1e-9) + 1
            # counted before it is expanded: 0:1e9:1e-9 would be 1e18 values
            problem = exceeds("sweep_values", len(out) + count)
            if problem:
                raise ValueError(f"range {part!r}: {problem}")
            out.extend(float(start + i * step) for i in range(count))
        else:
            value = float(part)
            if not math.isfinite(value):
                raise ValueError(f"value {part!r} is not a finite number")
            out.append(value)
            problem = exceeds("sweep_values", len(out))
            if problem:
                raise ValueError(f"{len(out)} values: {problem}")
    if not out:
        raise ValueError(f"no values in {text!r}")
    return sorted(set(out))  # overlapping ranges (a zoom such as 55:75:5) merge cleanly


def _pivots(text: str) -> list[str | float]:
    """``--pivot`` of ``sweep kp``: one pivot, a comma-separated list or ``both``."""
    names = ["mid", "quarter"] if text == "both" else [s.strip() for s in text.split(",")]
    return [_args.pivot(n) for n in names]


def _arg_type(parse: Callable[[str], list[float]]) -> Callable[[str], list[float]]:
    """``parse`` as an argparse type: its ValueError becomes argparse's one-line error."""
    def convert(text: str) -> list[float]:
        try:
            return parse(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    convert.__name__ = parse.__name__
    return convert


def _values_text(text: str) -> list[float]:
    try:
        return parse_values(text)
    except ValueError as exc:
        if "could not convert" in str(exc):
            raise ValueError(f"expected numbers or start:stop:step ranges, got {text!r}") \
                from None
        raise


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("sweep", help="P-gain sweep and PID tuning",
                              description="Parameter studies over a gust case set.")
    sub = p.add_subparsers(dest="study", metavar="STUDY", required=True)

    kp = sub.add_parser("kp", help="sweep the P gain (paper Figs. eval_*_mid, Table III)")
    kp.add_argument("--values", default="0:100:10", type=_arg_type(_values_text),
                    help="gains, e.g. 0,1,2 or 0:100:10")
    kp.add_argument("--cases", default="single-15")
    kp.add_argument("--out", type=Path, default=None, help="folder for JSON, CSV and PNG")
    kp.add_argument("--inset", default=None, type=_arg_type(_values_text), metavar="LO,HI",
                    help="zoomed inset range")
    kp.add_argument("--json", action="store_true")
    add_common_args(kp, pivot_help="mid, quarter, an offset d, a list 'mid,quarter' or 'both'",
                    pivot_type=_arg_type(_pivots))
    kp.set_defaults(func=run_kp)

    pid = sub.add_parser("pid", help="tune PID gains on training cases")
    pid.add_argument("--cases", default="train:single-30",
                     help="TRAINING case set the gains are tuned on")
    pid.add_argument("--eval-cases", default="single-15",
                     help="evaluation set to report the tuned PID on ('' to skip)")
    pid.add_argument("--budget", type=_args.limited("epochs"), default=60,
                     help="objective evaluations")
    pid.add_argument("--method", choices=("nelder-mead", "random"), default="nelder-mead")
    pid.add_argument("--x0", default=None, type=_arg_type(_gains), metavar="KP,KI,KD",
                     help="start gains")
    pid.add_argument("--tf", type=_args.positive_float, default=None,
                     help="derivative filter time constant")
    pid.add_argument("--seed", type=int, default=0)
    pid.add_argument("--stable-on", default=None, choices=("classical", "br", "fitted"),
                     metavar="MODEL",
                     help="reject gains whose loop with this linear plate model (classical, "
                     "br, fitted) is unstable, without simulating them; 100-step episodes "
                     "do not show a slowly growing instability")
    pid.add_argument("--compare-kp", default="0:100:5", type=_arg_type(_values_text),
                     help="P gains searched for the best-P baseline on the training set")
    pid.add_argument("--out", type=Path, default=None, help="write tune.json here")
    pid.add_argument("--json", action="store_true")
    add_common_args(pid)
    pid.set_defaults(func=run_pid)


def run_kp(args: argparse.Namespace) -> int:
    from gustctrl.evaluation import PAPER, Evaluator, sweep_kp
    from gustctrl.result_plots import plot_sweep

    cases = cases_from_args(args.cases)
    if args.out is not None:
        _args.output_dir(args.out, "--out")
    options = evaluator_options(args)
    results = {}
    for pivot in args.pivot:
        with Evaluator(plant_from_args(args, pivot), **options) as ev:
            results[pivot] = sweep_kp(args.values, cases, evaluator=ev)
    if args.json:
        print(json.dumps({str(k): r.to_dict() for k, r in results.items()}, indent=1))
    else:
        for pivot, res in results.items():
            best_kp, best_r = res.best
            print(f"pivot {pivot}, {len(res.results[0].cases)} cases ({args.cases}), "
                  f"plant {args.plant}: best Kp = {best_kp:g} (sum r_t = {best_r:.2f})")
            print("| Kp | sum r_t (mean ± std) | cut |")
            print("|---|---|---|")
            for v, m, s, r in zip(res.values, res.mean, res.std, res.results, strict=True):
                print(f"| {v:g} | {m:.2f} ± {s:.2f} | {100 * r.mean['cut']:.0f}% |")
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        for pivot, res in results.items():
            (args.out / f"sweep_{pivot}.json").write_text(json.dumps(res.to_dict(), indent=1,
                                                                            allow_nan=False))
            (args.out / f"sweep_{pivot}.csv").write_text(res.to_csv())
        reference = None
        if "quarter" in results and args.cases.startswith("single"):
            p = PAPER["quarter_single_p"]
            reference = {"paper, quarter chord (IBPM)": (list(p), list(p.values()))}
        inset = tuple(args.inset) if args.inset else None
        plot_sweep({f"P control, {k} pivot": r for k, r in results.items()},
                   reference=reference, inset=inset,
                   title=f"{args.cases}, plant {args.plant}", path=args.out / "sweep.png")
        print(f"wrote {args.out}/sweep.png and sweep_*.json/.csv")
    return 0


def _gains(text: str) -> list[float]:
    """``"kp,ki,kd"`` in that order (not sorted, unlike `parse_values`)."""
    try:
        gains = [float(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"--x0 must be three numbers KP,KI,KD, got {text!r}") from None
    if len(gains) != 3:
        raise ValueError(f"--x0 must be three numbers KP,KI,KD, got {text!r}")
    return gains


def run_pid(args: argparse.Namespace) -> int:
    from gustctrl.controllers.spec import describe_spec as describe
    from gustctrl.evaluation import Evaluator, sweep_kp, tune_pid

    cases = cases_from_args(args.cases)
    eval_cases = cases_from_args(args.eval_cases, "--eval-cases") if args.eval_cases else None
    if args.out is not None:
        _args.output_dir(args.out, "--out")
    with Evaluator(plant_from_args(args), **evaluator_options(args)) as ev:
        tuned = tune_pid(cases, x0=args.x0, tf=args.tf, method=args.method,
                         max_evals=args.budget, seed=args.seed, stable_on=args.stable_on,
                         evaluator=ev)
        best_p = sweep_kp(args.compare_kp, cases, evaluator=ev)
        kp_best, kp_train = best_p.best
        report = {"tuned": tuned.to_dict(), "best_p_train": {"kp": kp_best,
                                                              "mean_reward": kp_train}}
        if eval_cases:
            on_eval = ev.evaluate_many([tuned.spec, {"type": "p", "kp": kp_best}], eval_cases)
            report["eval"] = {"cases": args.eval_cases,
                              "pid": on_eval[0].to_dict(), "best_p": on_eval[1].to_dict()}
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "tune.json").write_text(json.dumps(report, indent=1))
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    print(f"tuned {describe(tuned.spec)} on {args.cases}: mean sum r_t = "
          f"{tuned.mean_reward:.2f} ± {tuned.std_reward:.2f}")
    print(f"  cost: {tuned.n_evaluations} evaluations, {tuned.n_simulations} simulations, "
          f"{tuned.wall_time:.1f} s ({tuned.method})")
    if tuned.stable_on is not None:
        print(f"  {tuned.n_rejected} gain sets rejected as unstable on the {tuned.stable_on} "
              "model")
    print(f"  best P on {args.cases}: Kp = {kp_best:g}, mean sum r_t = {kp_train:.2f}")
    if "eval" in report:
        pid_r, p_r = report["eval"]["pid"], report["eval"]["best_p"]
        print(f"  on {args.eval_cases}: PID {pid_r['mean']['reward']:.2f} ± "
              f"{pid_r['std']['reward']:.2f}, P(Kp={kp_best:g}) {p_r['mean']['reward']:.2f} ± "
              f"{p_r['std']['reward']:.2f}")
    print(f"  spec: {json.dumps(tuned.spec)}")
    return 0
