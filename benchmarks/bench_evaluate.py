"""Wall time of evaluating a controller on a case set: one plant per case against batched.

Runs the same controller over the same cases of the IBPM plant three ways, in this
process on one thread, without the cache: per case on the float64 plant (the default of
`gustctrl evaluate`), batched float64 (``--batch B``) and batched float32 (``--batch B
--plant-opt dtype=float32``), and prints each wall time, the speed-up against the first
and the largest reward difference to it.

    python benchmarks/bench_evaluate.py --controller p:kp=2 --pivot quarter \\
        --cases single-15 --batch 15 --repeats 1
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import torch

from gustctrl.evaluation import Evaluator, PlantSpec


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--controller", default="p:kp=2")
    ap.add_argument("--pivot", default="quarter")
    ap.add_argument("--cases", default="single-15")
    ap.add_argument("--batch", type=int, default=15)
    ap.add_argument("--repeats", type=int, default=1, help="runs of each mode (median)")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    modes = [("per case, float64", {}, 1), (f"batch {args.batch}, float64", {}, args.batch),
             (f"batch {args.batch}, float32", {"dtype": "float32"}, args.batch)]
    evaluators = {name: Evaluator(PlantSpec("ibpm", args.pivot, opts), n_workers=1,
                                  progress=False, batch=b) for name, opts, b in modes}
    times: dict[str, list[float]] = {name: [] for name, _, _ in modes}
    rewards: dict[str, np.ndarray] = {}
    for _ in range(args.repeats):  # modes alternate, so slow drifts of the machine share out
        for name, _, _ in modes:
            t0 = time.perf_counter()
            res = evaluators[name].evaluate(args.controller, args.cases)
            times[name].append(time.perf_counter() - t0)
            rewards[name] = res.values("reward")
    base_name = modes[0][0]
    base = statistics.median(times[base_name])
    print(f"{args.controller} at {args.pivot} chord on {args.cases} ({len(rewards[base_name])} "
          f"cases), IBPM plant, one thread, median of {args.repeats}")
    print("| mode | wall time | speed-up | mean reward | max |reward diff| |")
    print("|---|---|---|---|---|")
    for name, _, _ in modes:
        t = statistics.median(times[name])
        diff = float(np.max(np.abs(rewards[name] - rewards[base_name])))
        print(f"| {name} | {t:.1f} s | {base / t:.2f}x | {rewards[name].mean():.4f} | "
              f"{diff:.2e} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
