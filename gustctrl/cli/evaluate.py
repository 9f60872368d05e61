"""``gustctrl evaluate``: mean/std metrics of controllers over a named gust case set.

Its plant, parallelism and cache options are those of every command that runs controllers
(`gustctrl.cli._common`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from gustctrl.cli import _args
from gustctrl.cli._common import (
    add_common_args,
    cases_from_args,
    evaluator_options,
    plant_from_args,
)

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "evaluate", help="evaluate controllers on a gust case set",
        description="Run each controller on every case of a named, seeded gust case set "
        "(single-15, three-45, eight-10, train:single-30, single-15:3, ...) and report the "
        "episode reward and norms as mean ± std over cases. Results are cached.")
    p.add_argument("--controller", "-c", action="append", required=True, metavar="SPEC",
                   help="controller spec, e.g. none, p:kp=60, 'pid:kp=60,ki=5,kd=0.5', "
                   "@file.json (repeatable)")
    p.add_argument("--cases", default="single-15",
                   help="case set (default single-15), or a JSON file: a list of cases (each a "
                   "list of gusts or an object with 'gusts'), an object with 'cases', or one "
                   "case as `simulate` takes (--gusts-json) or writes (summary.json)")
    p.add_argument("--json", action="store_true", help="print the full results as JSON")
    p.add_argument("--out", type=Path, default=None, help="also write the JSON results here")
    add_common_args(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gustctrl.evaluation import Evaluator, results_table

    cases = cases_from_args(args.cases)
    if args.out is not None:
        _args.output_file(args.out, "--out")  # before simulating, not after
    with Evaluator(plant_from_args(args), **evaluator_options(args)) as ev:
        results = ev.evaluate_many(args.controller, cases, n_steps=args.steps)
    payload = [r.to_dict() for r in results]
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(payload if len(payload) > 1 else payload[0], indent=1,
                                   allow_nan=False))
    if args.json:
        print(json.dumps(payload if len(payload) > 1 else payload[0], indent=1))
        return 0
    print(f"{len(results[0].cases)} cases ({args.cases}), plant {args.plant}, pivot "
          f"{args.pivot}")
    print(results_table(results))
    return 0

