"""Fit the linear (Wagner/Kussner) plate model to IBPM responses at Re = 200 and store it.

Records `gustctrl.studies.linear_fit.fit_inputs` (a step-and-hold, pulse trains on both pivots, a
weak gust) and the held-out `check_inputs` on the IBPM plant (cached on disk, so a rerun
only refits), fits the classical model's coefficients, and writes the parameter set with
its errors and the predicted P-loop stability ranges to gustctrl/aero/fitted_re200.json,
which `LinearPlant(model="fitted")` loads. On the paper grid the IBPM runs take a few
minutes on one core the first time.

Usage: python benchmarks/fit_linear.py [--coarse] [--out PATH] [--prior 1e-3]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from gustctrl.flow import PAPER_GRID, Grid
from gustctrl.linear import analysis
from gustctrl.studies.linear_fit import FITTED_PATH, fit_ibpm

COARSE = Grid((-1.395, 2.175), (-0.885, 0.885), 0.03)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--coarse", action="store_true", help="use the coarse test grid (dx 0.03)")
    ap.add_argument("--out", type=Path, default=FITTED_PATH)
    ap.add_argument("--prior", type=float, default=1e-3)
    args = ap.parse_args()
    t0 = time.perf_counter()
    res = fit_ibpm(COARSE if args.coarse else PAPER_GRID, prior=args.prior, progress=True)
    elapsed = time.perf_counter() - t0
    print(res.table())
    print(f"settled IBPM lift slope: {res.settings['settled']}")
    stability = {}
    for pivot in ("mid", "quarter"):
        stability[pivot] = {
            key: [list(iv) for iv in analysis.stable_gain_range(pivot, model).intervals]
            for key, model in (("classical", res.classical), ("fitted", res.model))
        }
        print(f"stable Kp, {pivot} chord: {stability[pivot]}")
    out = {**res.to_dict(), "stability": stability, "seconds": round(elapsed, 1),
           "command": "python benchmarks/fit_linear.py" + (" --coarse" if args.coarse else "")}
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    print(f"written to {args.out} ({elapsed:.0f} s)")


if __name__ == "__main__":
    main()
