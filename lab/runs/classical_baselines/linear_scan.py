"""Scan of LQG and H-infinity design weights on the fitted linear plate plant.

Research script (not part of the package): each design is made by
`gustctrl.linear.analysis`, checked for stability on the fitted model, and scored on the
training sets train:single-15 and train:three-15 of the linear plant with the fitted
model (never on the evaluation sets single-15 / three-45 / eight-15). The best designs
are then written as specs for the IBPM evaluations of run_all.sh.

    D=lab/runs/classical_baselines; python $D/linear_scan.py --pivot quarter --out $D
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from pathlib import Path

import numpy as np

from gustctrl.evaluation.evaluator import Evaluator, PlantSpec
from gustctrl.linear import analysis

# Earlier passes: cl_scale (0.3, 0.1, 0.03), rate_scale (10, 30), gust_bandwidth (2, 0.5,
# 0.1), accel_noise (0.5, 2), gust_intensity (1-30) and cl_noise (0.02-0.001) moved the
# quarter-chord score by less than 0.3 (97.2-97.44). The reward charges |a_k - a_{k-1}|/10,
# not its square: at a typical step of 0.3 the quadratic charge of the default rate_scale
# 10 is 30 times smaller, so this grid charges the rate more (smaller rate_scale), and
# weighs alpha less (the reward has no alpha term).
LQG_GRID = {"rate_scale": [10.0, 3.0, 1.0, 0.3], "alpha_weight": [1.0, 0.1, 0.01],
            "gust_bandwidth": [2.0, 0.5]}
# A first pass with bandwidth 3, 10, 30 or effort_weight 0.1, 0.02 gave unstable loops only
# (spectral radius 1.07-2.5 at quarter chord): the Pade-lag design does not hold the
# sampled loop at higher bandwidth.
HINF_GRID = {"bandwidth": [0.3, 1.0, 2.0], "effort_weight": [2.0, 0.5, 0.2]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--pivot", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    ev = Evaluator(PlantSpec("linear", args.pivot, {"model": "fitted"}), n_workers=1,
                   cache_dir=None, progress=False)
    cases = ["train:single-15", "train:three-15"]
    rows = []
    t0 = time.perf_counter()
    for kind, grid in (("lqg", LQG_GRID), ("hinf", HINF_GRID)):
        for values in itertools.product(*grid.values()):
            opts = dict(zip(grid, values, strict=True))
            try:
                ss = (analysis.design_lqg if kind == "lqg" else analysis.design_mixsyn)(
                    args.pivot, "fitted", **opts)
            except Exception as exc:  # a weight set the Riccati solvers refuse
                rows.append({"kind": kind, **opts, "error": str(exc)[:80]})
                continue
            z = analysis.loop_poles(ss, args.pivot, "fitted")
            rho = float(np.abs(z).max())
            rate = analysis.control_rate_pole(z)
            row = {"kind": kind, **opts, "spectral_radius": rho,
                   "rate_pole": None if rate is None else abs(rate)}
            if rho < 1.0:
                spec = analysis.controller_spec(ss)
                row.update({c: ev.evaluate(spec, c).mean["reward"] for c in cases})
                row["score"] = float(np.mean([row[c] for c in cases]))
            rows.append(row)
            print(json.dumps(row), flush=True)
    out = Path(args.out)
    best = {}
    for kind in ("lqg", "hinf"):
        ok = [r for r in rows if r["kind"] == kind and "score" in r]
        b = max(ok, key=lambda r: r["score"])
        best[kind] = b
        opts = {k: b[k] for k in (LQG_GRID if kind == "lqg" else HINF_GRID)}
        ss = (analysis.design_lqg if kind == "lqg" else analysis.design_mixsyn)(
            args.pivot, "fitted", **opts)
        (out / f"{kind}_tuned_{args.pivot}.json").write_text(
            json.dumps(analysis.controller_spec(ss), indent=1))
    (out / f"linear_scan_{args.pivot}.json").write_text(json.dumps(
        {"cases": cases, "plant": "linear, model=fitted", "rows": rows, "best": best,
         "wall_time": time.perf_counter() - t0}, indent=1))
    print("best", json.dumps(best))


if __name__ == "__main__":
    main()
