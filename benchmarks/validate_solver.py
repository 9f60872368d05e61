"""Full-resolution validation of the flow solver; writes docs/validation_results.json and the
results table of docs/validation.md (between the RESULTS markers).

Usage: python benchmarks/validate_solver.py [--cases lgf,poisson,...] [--level full]
Takes tens of minutes on one core (the Re = 100 cylinder dominates).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

from gustctrl.cli.validate import format_table
from gustctrl.flow.validation import CASES, run_cases

DOC = Path("docs/validation.md")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--level", default="full", choices=["coarse", "full"])
    ap.add_argument("--out", default="docs/validation_results.json")
    args = ap.parse_args()
    t0 = time.perf_counter()
    rows = run_cases(args.cases.split(","), args.level,
                     progress=lambda n: print(f"running {n} ...", flush=True))
    table = format_table(rows)
    print(table)
    result = {"level": args.level, "machine": platform.processor() or platform.machine(),
              "seconds": time.perf_counter() - t0, "rows": [r.to_dict() for r in rows]}
    path = Path(args.out)
    old = json.loads(path.read_text()) if path.exists() else {"rows": []}
    keep = [r for r in old.get("rows", []) if r["case"] not in {x.case for x in rows}]
    result["rows"] = keep + result["rows"]
    path.write_text(json.dumps(result, indent=2))
    if DOC.exists():
        text = DOC.read_text()
        start, end = "<!-- RESULTS -->", "<!-- /RESULTS -->"
        if start in text and end in text:
            from gustctrl.flow.validation import Check

            body = format_table([Check(**{k: v for k, v in r.items()}) for r in result["rows"]])
            head, rest = text.split(start, 1)
            _, tail = rest.split(end, 1)
            DOC.write_text(f"{head}{start}\n```\n{body}\n```\n{end}{tail}")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
