"""Benchmark of the PPO training stack on the linear plant (one CPU thread by default).

Prints, for one iteration of ``--envs`` environments x ``--steps`` control steps:

- the rollout time, split into the plant's own cost (the same actions replayed on bare
  plants), the policy's batched inference, and the rest (environment wrapper, vector
  environment, buffers): the overhead per environment step beyond the plant;
- the PPO update time for ``--epochs`` epochs over the batch (paper Table II, scratch
  single gust: 24 envs x 100 steps x 24 epochs; the bar is 30 s on one core).

    OMP_NUM_THREADS=1 python benchmarks/bench_ppo.py [--envs 24 --steps 100 --epochs 24]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from gustctrl.rl.config import NetworkConfig, PPOConfig, TrainConfig
from gustctrl.rl.networks import ActorCritic
from gustctrl.rl.ppo import collect_rollout, compute_gae, make_vector_env, ppo_update


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=24)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--epochs", type=int, default=24)
    parser.add_argument("--minibatches", type=int, default=8)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--encoder", default="transformer", choices=["transformer", "lstm", "mlp"])
    parser.add_argument("--json", action="store_true", help="print one JSON line")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)

    cfg = TrainConfig.from_dict({"env": {"episode_steps": args.steps}})
    envs = make_vector_env(cfg.env, args.envs)
    policy = ActorCritic(20, 12, NetworkConfig(encoder=args.encoder))
    with torch.no_grad():     # small actions about zero, so that no episode is cut short
        policy.actor_mean[-1].weight.zero_()
        policy.actor_mean[-1].bias.zero_()
        policy.actor_logstd.fill_(-3.0)
    seeds = list(range(args.envs))

    collect_rollout(envs, policy, 5, seeds)                   # warm-up
    t0 = time.perf_counter()
    ro = collect_rollout(envs, policy, args.steps, seeds)
    t_rollout = time.perf_counter() - t0
    n_steps = ro.n_valid

    # The plant alone: the same gusts and the actions the environments applied.
    plants = [e.plant for e in envs.envs]
    gusts = [e.gusts for e in envs.envs]
    actions = [[e.to_physical(a) for a in ro.actions[:, i].numpy()]
               for i, e in enumerate(envs.envs)]
    t0 = time.perf_counter()
    for plant, g, acts in zip(plants, gusts, actions, strict=True):
        plant.reset(g)
        for a in acts:
            if plant.step(a)[1]:
                break
    t_plant = time.perf_counter() - t0

    # The policy's share: batched inference on the rollout's windows, one call per step.
    t0 = time.perf_counter()
    with torch.no_grad():
        for t in range(args.steps):
            policy.get_action_and_value(ro.obs[t])
    t_policy = time.perf_counter() - t0
    envs.close()

    ppo = PPOConfig(update_epochs=args.epochs, num_minibatches=args.minibatches,
                    clip_coef=0.2, num_envs=args.envs)
    adv, ret = compute_gae(ro.rewards, ro.values, ro.terminated, ro.truncated, ro.valid,
                           ro.next_value, ppo.gamma, ppo.gae_lambda)
    opt = torch.optim.Adam(policy.parameters(), lr=ppo.learning_rate, eps=1e-5)
    t0 = time.perf_counter()
    ppo_update(policy, opt, ro, adv, ret, ppo, np.random.default_rng(0))
    t_update = time.perf_counter() - t0

    us = 1e6 / n_steps
    result = {
        "envs": args.envs, "steps": args.steps, "epochs": args.epochs,
        "minibatches": args.minibatches, "threads": args.threads, "encoder": args.encoder,
        "env_steps": n_steps,
        "rollout_s": t_rollout, "plant_s": t_plant, "policy_s": t_policy,
        "plant_us_per_step": t_plant * us,
        "policy_us_per_env_step": t_policy * us,
        "overhead_us_per_env_step": (t_rollout - t_plant) * us,
        "overhead_excl_policy_us_per_env_step": (t_rollout - t_plant - t_policy) * us,
        "update_s": t_update, "update_bar_s": 30.0,
    }
    if args.json:
        print(json.dumps(result))
        return
    print(f"rollout: {args.envs} envs x {args.steps} steps = {n_steps} env steps "
          f"in {t_rollout:.2f} s")
    print(f"  plant alone          {t_plant:.3f} s  ({result['plant_us_per_step']:.1f} us/step)")
    print(f"  overhead beyond plant {result['overhead_us_per_env_step']:.1f} us/env step, of which "
          f"policy inference {result['policy_us_per_env_step']:.1f} us and env/vector/buffers "
          f"{result['overhead_excl_policy_us_per_env_step']:.1f} us")
    print(f"PPO update: {args.epochs} epochs x {args.minibatches} minibatches over {n_steps} "
          f"samples in {t_update:.2f} s (bar: 30 s)")


if __name__ == "__main__":
    main()
