"""Rollout throughput on 1 against 2 Ray actors, and the inputs of the cluster scaling model.

On a local Ray instance, for one PPO iteration of ``--envs`` environments x ``--steps``
control steps, this measures alternately (the machine may be shared, so every repeat
times every variant back to back) and reports medians of ``--repeats``:

- the rollout on this process's `LocalCollector` (the sync vector env, the baseline);
- the same ``--envs`` envs on 1 actor and split over 2 actors (strong scaling: the
  iteration time ratio), as the learner sees it (weights put in the object store,
  segments sent back and joined);
- 2 actors holding ``--envs`` envs each (weak scaling: twice the envs, the throughput
  ratio in env steps per second against 1 actor);
- the weight broadcast: putting the policy's state dict and loading it in every actor;
- the learner's PPO update on the batch (``ppo`` section of the default config).

It prints the model of an iteration on N machines with one actor each,
``T(N) = T_rollout(1) / N + T_update + T_broadcast``, from the measured inputs.

    OMP_NUM_THREADS=1 python benchmarks/bench_ray.py [--envs 24 --steps 100 --repeats 7]
    OMP_NUM_THREADS=1 python benchmarks/bench_ray.py --plant ibpm --envs 4 --steps 30 --repeats 3
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

# Keep the local Ray instance on the loopback address (read by Ray at import).
os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")

import numpy as np
import ray
import torch

from gustctrl.rl.config import NetworkConfig, PPOConfig, RayConfig, TrainConfig
from gustctrl.rl.distributed import RayRolloutCollector
from gustctrl.rl.networks import ActorCritic
from gustctrl.rl.ppo import LocalCollector, compute_gae, ppo_update


def _time(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=24)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--plant", default="linear", choices=["linear", "ibpm"])
    parser.add_argument("--json", action="store_true", help="print one JSON line")
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)

    # Logical CPUs: the three collectors' five actors of one CPU each exist side by side,
    # but only the collector that is collecting runs, on one core per actor.
    ray.init(num_cpus=5, include_dashboard=False, object_store_memory=int(2e8),
             log_to_driver=False, configure_logging=False)
    cfg = TrainConfig.from_dict({"env": {"episode_steps": args.steps, "plant": args.plant}})
    policy = ActorCritic(20, 12, NetworkConfig())
    with torch.no_grad():     # small actions about zero, so that no episode is cut short
        policy.actor_mean[-1].weight.zero_()
        policy.actor_mean[-1].bias.zero_()
        policy.actor_logstd.fill_(-3.0)
    e = args.envs
    collectors = {
        "local": (LocalCollector(cfg.env, e), e),
        "1 actor": (RayRolloutCollector(cfg.env, e, RayConfig(actors=1)), e),
        "2 actors": (RayRolloutCollector(cfg.env, e, RayConfig(actors=2)), e),
        "2 actors x2": (RayRolloutCollector(cfg.env, 2 * e, RayConfig(actors=2)), 2 * e),
    }
    for c, n in collectors.values():                       # warm-up: build the policies
        c.collect(policy, 2, list(range(n)), torch.Generator().manual_seed(0))

    spec = policy.spec()
    two = collectors["2 actors"][0]

    def broadcast() -> None:
        ref = ray.put({k: v.detach() for k, v in policy.state_dict().items()})
        ray.get([a.load.remote(spec, ref) for a in two.actors])

    times: dict[str, list[float]] = {name: [] for name in (*collectors, "broadcast")}
    valid: dict[str, int] = {}
    rollout = None
    for r in range(args.repeats):
        for name, (c, n) in collectors.items():
            gen = torch.Generator().manual_seed(r)
            t0 = time.perf_counter()
            got = c.collect(policy, args.steps, list(range(n)), gen)
            times[name].append(time.perf_counter() - t0)
            valid[name] = got.n_valid
            if name == "local":
                rollout = got
        times["broadcast"].append(_time(broadcast))
    n_steps = rollout.n_valid

    ppo = PPOConfig(num_envs=args.envs)
    adv, ret = compute_gae(rollout.rewards, rollout.values, rollout.terminated,
                           rollout.truncated, rollout.valid, rollout.next_value, ppo.gamma,
                           ppo.gae_lambda)
    opt = torch.optim.Adam(policy.parameters(), lr=ppo.learning_rate, eps=1e-5)
    t_update = statistics.median(
        _time(lambda: ppo_update(policy, opt, rollout, adv, ret, ppo, np.random.default_rng(0)))
        for _ in range(3))
    for c, _ in collectors.values():
        c.close()
    ray.shutdown()

    med = {name: statistics.median(v) for name, v in times.items()}
    rate = {k: valid[k] / med[k] for k in collectors}
    strong = med["1 actor"] / med["2 actors"]
    weak = rate["2 actors x2"] / rate["1 actor"]
    model = {n: med["1 actor"] / n + t_update + med["broadcast"] for n in (1, 2, 4, 8, 16)}
    result = {
        "plant": args.plant, "envs": e, "steps": args.steps, "repeats": args.repeats,
        "env_steps": n_steps, "cpus": os.cpu_count(),
        "rollout_s": {k: med[k] for k in collectors},
        "rollout_s_all": {k: times[k] for k in collectors},
        "steps_per_s": rate,
        "strong_time_ratio_1_to_2": strong,
        "weak_throughput_ratio_2_to_1": weak,
        "broadcast_s": med["broadcast"],
        "update_s": t_update, "update_epochs": ppo.update_epochs,
        "update_minibatches": ppo.num_minibatches,
        "model_iteration_s": model,
        "model_speedup": {n: model[1] / t for n, t in model.items()},
    }
    if args.json:
        print(json.dumps(result))
        return
    print(f"{args.plant} plant, {e} envs x {args.steps} steps = {n_steps} env steps, medians "
          f"of {args.repeats} alternating repeats, {os.cpu_count()} CPUs")
    for name, (_, n) in collectors.items():
        print(f"  rollout, {name:<12} {n:>3} envs {med[name]:7.3f} s  "
              f"({rate[name]:.0f} env steps/s)")
    print(f"  strong scaling, {e} envs: 1 actor / 2 actors iteration time {strong:.2f}x")
    print(f"  weak scaling, {e} envs per actor: 2 actors / 1 actor throughput {weak:.2f}x")
    print(f"  weight broadcast to 2 actors {med['broadcast'] * 1e3:.1f} ms; PPO update "
          f"({ppo.update_epochs} epochs x {ppo.num_minibatches} minibatches) {t_update:.2f} s")
    print("model, one actor per machine: T(N) = T_rollout(1)/N + T_update + T_broadcast")
    for n, t in model.items():
        print(f"  N = {n:>2}: {t:.2f} s per iteration, {model[1] / t:.2f}x")

if __name__ == "__main__":
    main()
