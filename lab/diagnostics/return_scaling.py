"""From-scratch PPO on the linear plant with and without the value clip and return scaling.

The question behind `ppo.scale_rewards`: from scratch the first returns are O(-1000), so
without the value clip the value loss swamps the shared encoder's clipped gradient and
the policy does not learn; with the clip the critic cannot follow a policy whose returns
are O(10-100). Scaling the rewards by the running std of the discounted return should
serve both. For every seed and each of the four combinations this trains the set-up of
`test_short_ppo_run_improves_on_its_starting_policy` (mid chord, one gust, 8 envs x one
episode, 10 iterations, lr 3e-3, clip 0.2, 8 epochs, 4 minibatches) and prints the
deterministic policy's mean reward on 8 held-out gusts before and after, the learning
curve's first and last-three mean, and the critic's last explained variance:

    python lab/diagnostics/return_scaling.py [--seeds 1,2,3 --iterations 10 --json out.json]
"""

from __future__ import annotations

import argparse
import json
import tempfile

import numpy as np
import torch

from gustctrl.rl import TrainConfig
from gustctrl.rl.ppo import Trainer
from gustctrl.rl.pretrain import evaluate_policy

COMBINATIONS = ((True, False), (False, False), (False, True), (True, True))


def run(seed: int, clip_vloss: bool, scale_rewards: bool, iterations: int) -> dict:
    cfg = TrainConfig.from_dict({"seed": seed, "ppo": {
        "num_envs": 8, "iterations": iterations, "update_epochs": 8, "num_minibatches": 4,
        "learning_rate": 3e-3, "clip_coef": 0.2, "clip_vloss": clip_vloss,
        "scale_rewards": scale_rewards}})
    held_out = list(range(100, 108))
    with tempfile.TemporaryDirectory() as out:
        trainer = Trainer(cfg, out)
        env = cfg.env.make()
        before = float(evaluate_policy(trainer.policy, env, held_out).mean())
        trainer.train()
        trainer.close()
        after = float(evaluate_policy(trainer.policy, env, held_out).mean())
    curve = [row["mean_reward"] for row in trainer.curve]
    return {"seed": seed, "clip_vloss": clip_vloss, "scale_rewards": scale_rewards,
            "before": before, "after": after, "curve_first": curve[0],
            "curve_last3": float(np.mean(curve[-3:])),
            "explained_variance": trainer.curve[-1]["explained_variance"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="1,2,3")
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    rows = []
    print("| seed | clip_vloss | scale_rewards | held out before | after | curve first | "
          "last 3 | explained var. |\n|---|---|---|---|---|---|---|---|")
    for seed in (int(s) for s in args.seeds.split(",")):
        for clip, scale in COMBINATIONS:
            r = run(seed, clip, scale, args.iterations)
            rows.append(r)
            print(f"| {seed} | {clip} | {scale} | {r['before']:.0f} | {r['after']:.0f} | "
                  f"{r['curve_first']:.0f} | {r['curve_last3']:.0f} | "
                  f"{r['explained_variance']:.2f} |", flush=True)
    print("\nmedian over seeds of the held-out mean after training:")
    for clip, scale in COMBINATIONS:
        after = [r["after"] for r in rows if (r["clip_vloss"], r["scale_rewards"]) == (clip, scale)]
        print(f"  clip_vloss={clip!s:5} scale_rewards={scale!s:5}: {np.median(after):.0f} "
              f"(min {min(after):.0f}, max {max(after):.0f})")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
