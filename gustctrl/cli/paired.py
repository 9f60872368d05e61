"""``gustctrl paired``: per-case differences of evaluated controllers against a baseline."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from gustctrl.cli import _args


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "paired", help="compare evaluation results case by case against a baseline",
        description="Read the JSON of `gustctrl evaluate --out` or `gustctrl sweep --out` "
        "and compare every controller in RESULTS with the baseline case by case (the same "
        "seeded cases on the same plant): mean and median difference, a bootstrap "
        "confidence interval of the mean, cases better / worse / equal, the Wilcoxon "
        "signed-rank p-value, and the cases of the largest gain and loss. No simulation.")
    p.add_argument("results", nargs="+", type=Path, metavar="RESULTS",
                   help="evaluation JSON files (each may hold several controllers)")
    p.add_argument("--against", required=True, type=Path, metavar="FILE",
                   help="evaluation JSON of the baseline")
    p.add_argument("--baseline", default=None, metavar="SPEC",
                   help="which controller of --against (needed when it holds several, "
                   "e.g. a sweep: p:kp=50)")
    p.add_argument("--metric", default="reward",
                   help="per-case metric (default reward; also cl_norm, action_norm, ...)")
    p.add_argument("--confidence", type=float, default=0.95,
                   help="level of the bootstrap interval (default 0.95)")
    p.add_argument("--json", action="store_true", help="print the comparisons as JSON")
    p.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gustctrl.errors import UsageError
    from gustctrl.evaluation.paired import (
        METRICS,
        PairedComparison,
        load_results,
        paired,
        select_result,
    )

    if args.metric not in METRICS:
        raise UsageError(f"--metric {args.metric}: choose from {', '.join(METRICS)}")
    if not 0.0 < args.confidence < 1.0:
        raise UsageError(f"--confidence {args.confidence}: must be between 0 and 1")
    if args.out is not None:
        _args.output_file(args.out, "--out")
    base = select_result(load_results(args.against), args.baseline, f"--against {args.against}")
    rows = []
    for path in args.results:
        for result in load_results(path):
            try:
                rows.append(paired(result, base, args.metric, confidence=args.confidence))
            except ValueError as exc:
                raise UsageError(f"{path}: {exc}") from None
    payload = [r.to_dict() for r in rows]
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(payload, indent=1))
    if args.json:
        print(json.dumps(payload, indent=1))
        return 0
    print(f"{rows[0].n} cases ({base.cases[0]} ...), baseline {rows[0].baseline}")
    print(PairedComparison.table_header(rows[0].baseline, args.metric, args.confidence))
    print("\n".join(r.row() for r in rows))
    return 0
