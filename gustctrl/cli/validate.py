"""``gustctrl validate``: run the solver validation cases and print a pass/fail table."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterable
from typing import TYPE_CHECKING

from gustctrl.cli import _args

if TYPE_CHECKING:
    from gustctrl.studies.validation import Check


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "validate",
        help="check the flow solver against exact solutions and published numbers",
        description="Runs the validation cases on coarse grids (two to three minutes) or, with "
        "--full, at the resolution of the accuracy bars (about 7 hours on one core). Exits "
        "non-zero when any check fails.",
    )
    p.add_argument("--full", action="store_true", help="run at full resolution")
    p.add_argument("--dtype", choices=["float64", "float32"], default="float64",
                   help="precision of every solver the cases build (default float64)")
    p.add_argument("--device", type=_args.torch_device, default="cpu",
                   help="cpu (default), cuda or cuda:N")
    p.add_argument(
        "--cases",
        default=None,
        help="comma-separated subset of: lgf, poisson, lamb-oseen, plate, momentum, "
        "added-mass, plate-convergence, cylinder40, cylinder100",
    )
    p.add_argument("--json", default=None, metavar="FILE", help="also write the rows as JSON")
    p.add_argument(
        "--checkpoint-dir",
        default=None,
        metavar="DIR",
        help="checkpoint the Re = 100 cylinder run to DIR every 1000 steps, so that a rerun "
        "after an interruption resumes (worth it with --full, which runs it for hours); "
        "the dx = 0.015 flow that starts the full run is kept there too",
    )
    p.set_defaults(func=run)


def format_table(rows: Iterable[Check]) -> str:
    head = ("case", "quantity", "computed", "reference", "tolerance", "pass")
    cells = [head] + [
        (
            r.case,
            r.quantity,
            f"{r.computed:.6g}",
            r.reference if isinstance(r.reference, str) else f"{r.reference:.6g}",
            r.tolerance,
            "PASS" if r.passed else "FAIL",
        )
        for r in rows
    ]
    widths = [max(len(str(c[i])) for c in cells) for i in range(len(head))]
    lines = ["  ".join(str(c[i]).ljust(widths[i]) for i in range(len(head))) for c in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from gustctrl.flow.solver import precision
    from gustctrl.studies.validation import run_cases

    names = args.cases.split(",") if args.cases else None
    level = "full" if args.full else "coarse"
    with precision(args.dtype, args.device):
        rows = run_cases(
            names,
            level,
            progress=lambda n: print(f"running {n} ({level}, {args.dtype}) ...",
                                     file=sys.stderr, flush=True),
            checkpoint_dir=args.checkpoint_dir,
        )
    print(format_table(rows))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump([r.to_dict() for r in rows], fh, indent=2)
    failed = [r for r in rows if not r.passed]
    print(f"\n{len(rows) - len(failed)}/{len(rows)} checks passed")
    return 1 if failed else 0
