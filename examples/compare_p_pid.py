"""Compare no control, the best P law and a tuned PID at both pivots.

    python examples/compare_p_pid.py --plant linear --out gustctrl-out/p_vs_pid

For each pivot (mid- and quarter-chord): find the best P gain and tune a PID on training
gusts, evaluate no control, P and PID on the evaluation set ``single-15``, print a table,
and draw the paper-style lift and action histories of all three on one evaluation case.
Run it with ``--plant ibpm`` once the IBPM plant is available (expect hours, not seconds).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from gustctrl.controllers import controller_from_spec
from gustctrl.evaluation import (
    Evaluator,
    PlantSpec,
    parse_cases,
    results_table,
    sweep_kp,
    tune_pid,
)
from gustctrl.result_plots import describe, plot_histories
from gustctrl.sim import simulate


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--plant", default="linear", help="linear or ibpm")
    p.add_argument("--train", default="train:single-30")
    p.add_argument("--eval", default="single-15")
    p.add_argument("--case", default="single-15:3", help="case shown in the figure")
    p.add_argument("--budget", type=int, default=40, help="PID tuning evaluations")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--cache", default=None)
    p.add_argument("--out", type=Path, default=Path("gustctrl-out/p_vs_pid"))
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    (case,) = parse_cases(args.case)

    for pivot in ("mid", "quarter"):
        plant = PlantSpec(args.plant, pivot)
        with Evaluator(plant, n_workers=args.workers, cache_dir=args.cache,
                       progress=False) as ev:
            grid = np.r_[0:4:0.5, 4:20:2, 20:100:10]
            kp_best, _ = sweep_kp(grid, args.train, evaluator=ev).best
            tuned = tune_pid(args.train, max_evals=args.budget, evaluator=ev)
            specs = [{"type": "none"}, {"type": "p", "kp": kp_best}, tuned.spec]
            results = ev.evaluate_many(specs, args.eval)
            print(f"\n{pivot}-chord pivot, plant {args.plant}, {args.eval} "
                  f"(P and PID tuned on {args.train}; PID cost {tuned.n_evaluations} "
                  f"evaluations, {tuned.wall_time:.1f} s)")
            print(results_table(results))
            runs = {describe(s): simulate(ev.plant, controller_from_spec(s), case.gusts)
                    for s in specs}
        fig_path = args.out / f"compare_{pivot}.png"
        plot_histories(runs, title=f"{case.name}, {pivot}-chord pivot, plant {args.plant}",
                       path=fig_path)
        print(f"wrote {fig_path}")


if __name__ == "__main__":
    main()
