"""The P-loop stability boundary: linear prediction against the IBPM plant.

For each pivot and gain, the kicked P loop a_k = Kp C_L(m_k) (no gusts) is run on the IBPM
plant and the growth per step of its period-2 lift oscillation is compared with the
spectral radius of the sampled loop on the classical and fitted linear models, and with the
models' stable ranges. It is a boundary check of a few 60-step runs, not a reward sweep.

    OMP_NUM_THREADS=1 python examples/linear_p_boundary.py [--coarse] [--kick 0.2]
        [--quarter 2.0,2.2,2.35] [--mid 50,60,70] [--json out.json]
"""

from __future__ import annotations

import argparse
import json

from gustctrl.flow import Grid
from gustctrl.linear import analysis
from gustctrl.plant.ibpm import IBPMPlant
from gustctrl.studies.linear_compare import p_loop_growth

MODELS = ("classical", "fitted")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--coarse", action="store_true", help="coarse IBPM grid (dx = 0.03)")
    ap.add_argument("--kick", type=float, default=0.2, help="command pulse at step 0")
    ap.add_argument("--quarter", default="2.0,2.2,2.35", help="quarter-chord gains")
    ap.add_argument("--mid", default="50,60,70", help="mid-chord gains")
    ap.add_argument("--json", help="also write the rows to this JSON file")
    args = ap.parse_args()
    grid = Grid((-1.395, 2.175), (-0.885, 0.885), 0.03) if args.coarse else Grid()
    rows = []
    for pivot, text in (("quarter", args.quarter), ("mid", args.mid)):
        ranges = {m: analysis.stable_gain_range(pivot, m).intervals for m in MODELS}
        print(f"{pivot} chord, predicted stable Kp: "
              + "; ".join(f"{m} {lo:.3g}..{hi:.3g}" for m, iv in ranges.items()
                          for lo, hi in iv))
        plant = IBPMPlant(pivot, grid=grid)
        for kp in (float(v) for v in text.split(",") if v.strip()):
            r = p_loop_growth(plant, kp, kick=args.kick)
            for m in MODELS:
                r[f"rho_{m}"] = analysis.spectral_radius(kp, analysis.pitch_model(pivot, m))
            r["pivot"] = pivot
            rows.append(r)
            print(f"  Kp = {kp:g}: IBPM period-2 growth/step {r['growth']:.4f} (steps "
                  f"{r['window'][0]}-{r['window'][1]}, {r['saturated_steps']} saturated); "
                  f"predicted spectral radius classical {r['rho_classical']:.4f}, "
                  f"fitted {r['rho_fitted']:.4f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
