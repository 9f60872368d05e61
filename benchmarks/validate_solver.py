"""Full-resolution validation of the flow solver; writes docs/validation_results.json and the
results table of docs/validation.md (between the RESULTS markers).

Usage: python benchmarks/validate_solver.py [--cases lgf,poisson,...] [--level full]
                                           [--cylinder100-history FILE]
Takes about 7 hours on one core, most of it the Re = 100 cylinder: the dx = 0.015 wake to
t = 48 (about 2 h), then dx = 0.01 from it to t = 74 (4-5 h); the Re = 40 one takes
30 min. The Re = 100 history, written (resumably, with checkpoints) by
benchmarks/cylinder_domain_study.py for the same settings, can be evaluated instead
(``--cylinder100-history docs/results/cylinder100/<label>.npz``).
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import time
from datetime import UTC, datetime
from pathlib import Path

from gustctrl.cli.validate import format_table
from gustctrl.flow.solver import SOLVER_REVISION
from gustctrl.studies.validation import CASES, case_cylinder100, run_cases

DOC = Path("docs/validation.md")


def _provenance() -> str:
    """When and from which commit this invocation ran, so merged rows stay traceable."""
    try:
        sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--",
                                "gustctrl", "benchmarks"],
                               capture_output=True, text=True, check=True).stdout.strip()
        commit = sha + ("+local changes" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        commit = "unknown commit"
    return f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC, {commit}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--level", default="full", choices=["coarse", "full"])
    ap.add_argument("--out", default="docs/validation_results.json")
    ap.add_argument("--cylinder100-history", default=None,
                    help="evaluate the cylinder100 checks on this saved history")
    ap.add_argument("--checkpoint-dir", default="runs/validate",
                    help="where the Re = 100 run checkpoints, so a rerun resumes it")
    args = ap.parse_args()
    t0 = time.perf_counter()
    # at the start: the code that runs is the code imported now, whatever HEAD is later
    ran = f"run {_provenance()} on {platform.processor() or platform.machine()}"
    names = args.cases.split(",")
    reuse = args.cylinder100_history and "cylinder100" in names
    rows = run_cases([n for n in names if not (reuse and n == "cylinder100")], args.level,
                     progress=lambda n: print(f"running {n} ...", flush=True),
                     checkpoint_dir=args.checkpoint_dir)
    if reuse:
        print(f"cylinder100: evaluating the saved history {args.cylinder100_history}")
        rows += case_cylinder100(args.level, history=args.cylinder100_history)
    table = format_table(rows)
    print(table)
    fresh = []
    for r in rows:
        d = r.to_dict()
        d["source"] = (f"saved history {args.cylinder100_history}, evaluated {ran}"
                       if reuse and r.case == "cylinder Re=100" else ran)
        d["solver"] = SOLVER_REVISION
        fresh.append(d)
    print(f"{len(rows)} checks in {time.perf_counter() - t0:.0f} s")
    path = Path(args.out)
    old = json.loads(path.read_text()) if path.exists() else {"rows": []}
    # rows of another solver revision (none recorded: revision 1) are out of date
    keep = [r for r in old.get("rows", []) if r["case"] not in {x.case for x in rows}
            and r.get("solver", 1) == SOLVER_REVISION]
    if old.get("level", args.level) != args.level:
        keep = []
    # each row carries its own source and seconds: a file merged from several invocations
    result = {"level": args.level, "rows": keep + fresh}
    path.write_text(json.dumps(result, indent=2))
    if DOC.exists():
        text = DOC.read_text()
        start, end = "<!-- RESULTS -->", "<!-- /RESULTS -->"
        if start in text and end in text:
            from gustctrl.studies.validation import Check

            fields = Check.__dataclass_fields__
            body = format_table([Check(**{k: v for k, v in r.items() if k in fields})
                                 for r in result["rows"]])
            head, rest = text.split(start, 1)
            _, tail = rest.split(end, 1)
            DOC.write_text(f"{head}{start}\n```\n{body}\n```\n{end}{tail}")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
