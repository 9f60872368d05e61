"""Tune a PID lift controller on training gusts and check it on the evaluation cases.

    python examples/tune_pid.py --pivot mid --plant linear --budget 60 --out gustctrl-out/pid

The gains are tuned by Nelder-Mead on log10(kp, ki, kd) to maximise the mean episode
reward over a TRAINING case set (never the evaluation cases), then the tuned PID and the
best P gain of the same training set are evaluated on ``single-15``. The tuned spec is
written as JSON, usable as ``gustctrl evaluate -c @gustctrl-out/pid/pid_mid.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from gustctrl.evaluation import Evaluator, PlantSpec, sweep_kp, tune_pid
from gustctrl.result_plots import describe


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--plant", default="linear", help="linear or ibpm")
    p.add_argument("--pivot", default="mid")
    p.add_argument("--train", default="train:single-30", help="training case set")
    p.add_argument("--eval", default="single-15", help="evaluation case set")
    p.add_argument("--budget", type=int, default=60, help="objective evaluations")
    p.add_argument("--method", default="nelder-mead", choices=("nelder-mead", "random"))
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--cache", default=None, help="results cache folder")
    p.add_argument("--out", type=Path, default=Path("gustctrl-out/pid"))
    args = p.parse_args()

    plant = PlantSpec(args.plant, args.pivot)
    with Evaluator(plant, n_workers=args.workers, cache_dir=args.cache, progress=False) as ev:
        tuned = tune_pid(args.train, method=args.method, max_evals=args.budget, evaluator=ev)
        print(f"tuned {describe(tuned.spec)} on {args.train}")
        print(f"  mean sum r_t {tuned.mean_reward:.2f} ± {tuned.std_reward:.2f}; cost "
              f"{tuned.n_evaluations} evaluations = {tuned.n_simulations} episodes, "
              f"{tuned.wall_time:.1f} s")
        best = np.argsort([-h["reward"] for h in tuned.history])[:5]
        print("  best points:", ", ".join(
            f"(kp={tuned.history[i]['kp']:.3g}, ki={tuned.history[i]['ki']:.3g}, "
            f"kd={tuned.history[i]['kd']:.3g}) -> {tuned.history[i]['reward']:.2f}" for i in best))

        kp_grid = np.r_[0:10:1, 10:100:5, 100:151:10]
        p_sweep = sweep_kp(kp_grid, args.train, evaluator=ev)
        kp_best, p_train = p_sweep.best
        print(f"best P on {args.train}: Kp = {kp_best:g}, mean sum r_t {p_train:.2f}")

        pid_eval, p_eval = ev.evaluate_many([tuned.spec, {"type": "p", "kp": kp_best}],
                                            args.eval)
        print(f"on {args.eval}:")
        print(f"  {pid_eval.summary()}")
        print(f"  {p_eval.summary()}")

    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"pid_{args.pivot}.json"
    path.write_text(json.dumps(tuned.spec, indent=1))
    (args.out / f"tune_{args.pivot}.json").write_text(json.dumps(tuned.to_dict(), indent=1))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
