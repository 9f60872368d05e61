"""Reproduction checks of the IBPM gust plant on the paper grid (results for docs/plant.md).

1. Uncontrolled episode rewards over the evaluation case sets single-15 and three-45,
   against the paper (about 15 and about -175), for the shipped gust strength and,
   with --scan, for other strengths (the calibration of PAPER_GUST_STRENGTH).
2. The quarter-chord lift jump after a step in alpha_ddot, against -(pi/8), and its
   absence at mid-chord.
3. Smoothness of the pressure taps against the distribution one point spacing away.

Usage: python benchmarks/plant_reproduction.py [--scan 0.354,0.2,0.16] [--cases-scan 15]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from gustctrl.evaluation import PlantSpec, case_set, evaluate
from gustctrl.gusts import PAPER_GUST_STRENGTH, Gust, GustSequence
from gustctrl.plant.ibpm import IBPMPlant

PAPER = {"single-15": 15.0, "three-45": -175.0}


def rescaled(cases, strength):
    return [GustSequence(tuple(Gust(**{**g.to_dict(), "strength": strength}) for g in c.gusts))
            for c in cases]


def no_control(cases, label):
    t0 = time.perf_counter()
    res = evaluate("none", cases, plant=PlantSpec("ibpm", "mid"), n_workers=2,
                   cache_dir=Path("gustctrl-out/cache"))
    r = res.values("reward")
    return {"cases": label, "n": len(r), "mean": float(r.mean()), "std": float(r.std()),
            "min": float(r.min()), "max": float(r.max()), "seconds": time.perf_counter() - t0}


def added_mass_jump():
    rows = {pivot: IBPMPlant(pivot=pivot).added_mass_jump() for pivot in ("quarter", "mid")}
    return {"quarter_jump_per_unit": rows["quarter"], "mid_jump_per_unit": rows["mid"],
            "expected_quarter": -math.pi / 8,
            "quarter_rel_error": abs(rows["quarter"] / (-math.pi / 8) - 1)}


def tap_smoothness():
    plant = IBPMPlant()
    plant.reset(case_set("single-15")[1].gusts)
    worst = np.zeros(plant.n_sensors)
    for k in range(100):
        plant.step(3.0 * math.cos(0.3 * k))
        worst = np.maximum(worst, plant.tap_roughness())
    return {"max_neighbour_deviation_over_peak": [float(v) for v in worst]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scan", default="", help="comma-separated gust strengths to compare")
    ap.add_argument("--cases-scan", type=int, default=15, help="single-gust cases per scan point")
    ap.add_argument("--out", default="docs/plant_results.json")
    args = ap.parse_args()
    out = {"gust_strength": PAPER_GUST_STRENGTH, "paper": PAPER}
    out["no_control"] = [no_control(name, name) for name in ("single-15", "three-45")]
    for row in out["no_control"]:
        print(f"no control {row['cases']}: {row['mean']:.2f} +- {row['std']:.2f} "
              f"(paper ~{PAPER[row['cases']]}) [{row['seconds']:.0f} s]", flush=True)
    scan = []
    for s in filter(None, args.scan.split(",")):
        for name in ("single-15", "three-45"):
            cases = rescaled(case_set(name)[: args.cases_scan], float(s))
            row = no_control(cases, f"{name}[:{args.cases_scan}]")
            row["strength"] = float(s)
            scan.append(row)
            print(f"strength {s} {row['cases']}: {row['mean']:.2f} +- {row['std']:.2f}",
                  flush=True)
    out["strength_scan"] = scan
    out["added_mass"] = added_mass_jump()
    print("added mass:", out["added_mass"], flush=True)
    out["taps"] = tap_smoothness()
    print("taps:", out["taps"], flush=True)
    Path(args.out).write_text(json.dumps(out, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
