"""Benchmark of the PPO training stack: the linear plant's overheads, or IBPM iterations.

Prints, for one iteration of ``--envs`` environments x ``--steps`` control steps:

- the rollout time, split into the plant's own cost (the same actions replayed on bare
  plants), the policy's batched inference, and the rest (environment wrapper, vector
  environment, buffers): the overhead per environment step beyond the plant;
- the PPO update time for ``--epochs`` epochs over the batch (paper Table II, scratch
  single gust: 24 envs x 100 steps x 24 epochs; the bar is 30 s on one core).

    OMP_NUM_THREADS=1 python benchmarks/bench_ppo.py [--envs 24 --steps 100 --epochs 24]

With ``--plant ibpm`` it times whole PPO iterations (rollout, advantages, update) of a
training configuration (default ``configs/ibpm_mid_single_pretrain_kp50.json``: 24 envs
x 100 control steps, 8 epochs) on the viscous plant, for each ``--vectors`` mode in
alternating repeats of the same run: ``batched`` (one batched plant in this process, in
``--dtype``) against ``async`` (one float64 plant per process, as the configuration
shipped before the batched plant):

    python benchmarks/bench_ppo.py --plant ibpm [--vectors batched,async --repeats 2]

``--device cuda`` puts the batched plant on a GPU (the policy and the update stay on the
CPU, as in `gustctrl train`).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from gustctrl.rl.config import NetworkConfig, PPOConfig, TrainConfig, load_config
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
    parser.add_argument("--plant", choices=["linear", "ibpm"], default="linear")
    parser.add_argument("--config", default="configs/ibpm_mid_single_pretrain_kp50.json",
                        help="with --plant ibpm: the training configuration timed")
    parser.add_argument("--vectors", default="batched,async",
                        help="with --plant ibpm: vector modes compared (batched, sync, async)")
    parser.add_argument("--dtype", default="float32", choices=["float32", "float64"],
                        help="with --plant ibpm: precision of the batched plant")
    parser.add_argument("--device", default="cpu",
                        help="with --plant ibpm: device of the batched plant (cpu, cuda)")
    parser.add_argument("--repeats", type=int, default=2,
                        help="with --plant ibpm: iterations timed per mode (alternating)")
    args = parser.parse_args()
    torch.manual_seed(0)
    if args.plant == "ibpm":
        return ibpm_iterations(args)
    torch.set_num_threads(args.threads)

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


def ibpm_iterations(args: argparse.Namespace) -> None:
    """Whole PPO iterations of an IBPM configuration per vector mode, alternating."""
    import dataclasses
    import statistics

    cfg = load_config(args.config)
    modes = args.vectors.split(",")
    ppo = cfg.ppo
    steps = ppo.num_steps
    times: dict[str, list[dict]] = {m: [] for m in modes}
    envs = {}
    # process-based vector envs first, and torch's thread pool only after them: a worker
    # forked from a process whose OpenMP pool is running deadlocks
    for mode in sorted(modes, key=lambda m: m != "async"):
        if mode != "async":
            torch.set_num_threads(args.threads)
        env_cfg = cfg.env
        if mode == "batched":
            env_cfg = dataclasses.replace(
                env_cfg, plant_kwargs={**env_cfg.plant_kwargs, "dtype": args.dtype,
                                       "device": args.device})
        t0 = time.perf_counter()
        envs[mode] = make_vector_env(env_cfg, ppo.num_envs, mode)
        envs[mode].reset(seed=0)
        print(f"{mode}: set-up {time.perf_counter() - t0:.1f} s", flush=True)
    meta = envs[modes[0]].get_attr("plant_meta")[0]
    for rep in range(args.repeats):
        for mode in modes:
            torch.manual_seed(rep)
            policy = ActorCritic(meta["window"], meta["observation_size"], cfg.network)
            opt = torch.optim.Adam(policy.parameters(), lr=ppo.learning_rate, eps=1e-5)
            seeds = [1000 * rep + e for e in range(ppo.num_envs)]
            n = steps or int(envs[mode].get_attr("episode_steps")[0])
            t0 = time.perf_counter()
            ro = collect_rollout(envs[mode], policy, n, seeds)
            t1 = time.perf_counter()
            adv, ret = compute_gae(ro.rewards, ro.values, ro.terminated, ro.truncated,
                                   ro.valid, ro.next_value, ppo.gamma, ppo.gae_lambda)
            ppo_update(policy, opt, ro, adv, ret, ppo, np.random.default_rng(rep))
            t2 = time.perf_counter()
            times[mode].append({"rollout_s": t1 - t0, "update_s": t2 - t1,
                                "iteration_s": t2 - t0, "env_steps": ro.n_valid})
            print(f"repeat {rep} {mode:8s}: rollout {t1 - t0:6.1f} s, update {t2 - t1:5.1f} s, "
                  f"iteration {t2 - t0:6.1f} s", flush=True)
    for e in envs.values():
        e.close()
    med = {m: statistics.median(r["iteration_s"] for r in times[m]) for m in modes}
    result = {"config": args.config, "threads": args.threads, "dtype": args.dtype,
              "device": args.device,
              "num_envs": ppo.num_envs, "update_epochs": ppo.update_epochs,
              "median_iteration_s": med, "runs": times}
    if len(modes) > 1:
        result["ratio_first_over_others"] = {m: med[m] / med[modes[0]] for m in modes[1:]}
    if args.json:
        print(json.dumps(result))
        return
    for m in modes:
        print(f"{m:8s}: median iteration {med[m]:.1f} s over {args.repeats}")
    for m, r in result.get("ratio_first_over_others", {}).items():
        print(f"{modes[0]} is {r:.2f}x faster than {m}")


if __name__ == "__main__":
    main()
