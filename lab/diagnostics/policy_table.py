"""Mean ± std of several policies of one run over a case set, as the paper's Table III.

Reads the JSON that ``gustctrl evaluate -c SPEC1 -c SPEC2 ... --out FILE`` writes (one
result per controller, e.g. the last five policies of a training run) and prints the
reward as mean ± std over all (policy, case) pairs, the std over the policies' means,
and each policy's own mean ± std over cases.

    python lab/diagnostics/policy_table.py controllers/ibpm_quarter_single/eval_last5_single15.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def summarise(path: Path) -> dict:
    data = json.loads(path.read_text())
    results = data if isinstance(data, list) else [data]
    per_policy = [np.array([c["reward"] for c in r["per_case"]]) for r in results]
    pooled = np.concatenate(per_policy)
    means = np.array([v.mean() for v in per_policy])
    return {"file": str(path), "cases": results[0]["cases"], "n_policies": len(results),
            "mean": float(pooled.mean()), "std_over_policies_and_cases": float(pooled.std()),
            "std_of_policy_means": float(means.std()),
            "policies": [{"controller": r["controller_string"], "mean": float(v.mean()),
                          "std": float(v.std())} for r, v in zip(results, per_policy,
                                                                  strict=True)]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("files", nargs="+", type=Path)
    ap.add_argument("--json", action="store_true", help="print the summaries as JSON")
    args = ap.parse_args(argv)
    out = [summarise(f) for f in args.files]
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    for s in out:
        print(f"{s['file']}: {s['n_policies']} policies x {len(s['cases'])} cases: "
              f"{s['mean']:.2f} ± {s['std_over_policies_and_cases']:.2f} "
              f"(std of the policies' means {s['std_of_policy_means']:.2f})")
        for p in s["policies"]:
            print(f"  {p['controller']}: {p['mean']:.2f} ± {p['std']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
