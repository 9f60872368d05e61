"""Is the period-two mode what a residual correction costs on eight gusts? (issue 39,
research; not imported by the package.)

A residual policy's correction c_t (the policy minus its own base law, both from the same
observation window) averaged over two control steps, (c_t + c_{t-1}) / 2, has no gain at
period two: a post-hoc filter of a trained policy, no retraining. Evaluated with the
package's `gustctrl.evaluation.evaluate` on the IBPM plant (float64), as ``gustctrl
evaluate`` does; compare the result with the unfiltered policy on the same cases.

    python lab/diagnostics/two_step_correction.py CHECKPOINT --cases train@9000:eight-24 \
        --out OUT.json
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from gustctrl.evaluation import evaluate
from gustctrl.evaluation.cases import parse_cases
from gustctrl.plant.factory import PlantSpec
from gustctrl.rl import PolicyController
from gustctrl.rl.refine import _zero_correction


class TwoStepCorrection:
    """The base law plus the two-step mean of the correction of the policy ``checkpoint``."""

    def __init__(self, checkpoint: str) -> None:
        self.full = PolicyController.from_checkpoint(checkpoint)
        self.base = PolicyController.from_checkpoint(checkpoint)
        _zero_correction(self.base.policy)
        self.checkpoint, self.prev = checkpoint, 0.0
        self.dt_control = self.full.dt_control

    def reset(self) -> None:
        self.full.reset()
        self.base.reset()
        self.prev = 0.0

    def __call__(self, measurement) -> float:
        a_full, a_base = self.full(measurement), self.base(measurement)
        c = a_full - a_base
        a = a_base + 0.5 * (c + self.prev)
        self.prev = c
        lo, hi = self.full.plant_meta["action_limits"]
        return float(np.clip(a, lo, hi))

    def check_plant(self, plant) -> None:
        self.full.check_plant(plant)

    def bind(self, plant) -> None:
        self.full.bind(plant)
        self.base.bind(plant)

    def spec(self) -> dict:
        return {"type": "two_step_correction", "checkpoint": self.checkpoint}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("checkpoint")
    ap.add_argument("--cases", default="train@9000:eight-24")
    ap.add_argument("--pivot", default="quarter")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    n = len(parse_cases(args.cases))
    res = evaluate(TwoStepCorrection(args.checkpoint), args.cases,
                   PlantSpec("ibpm", args.pivot), n_workers=1, progress=False, batch=n)
    with open(args.out, "w") as f:
        json.dump(res.to_dict(), f, indent=1)
    print(f"{args.checkpoint} two-step correction on {args.cases}: {res.mean['reward']:.3f}")


if __name__ == "__main__":
    main()
