"""Evolution strategies on a residual policy's output layer, scored by deterministic
returns (issue 39, research; not imported by the package).

Why: at quarter chord, exploration noise on alpha_ddot goes through the PID loop into the
lift, so PPO's noisy rollouts score a different controller from the deterministic one
(lab/runs/quarter_single_residual_pid/README.md). ES (Salimans et al. 2017, "Evolution
strategies as a scalable alternative to reinforcement learning") explores in parameter
space instead: each perturbed policy runs deterministically, and antithetic pairs share
their gusts, so the difference of a pair's returns is a directional derivative of the
deterministic return with the gust-to-gust spread cancelled.

What is searched: the last linear layer of the actor head (its features, the transformer
encoder and the hidden layers, come from the starting checkpoint and stay fixed), so the
search space is small (33 numbers for the 32-wide head); the policy stays a transformer
controller whose correction is refined by ES. Every iteration: ``--pairs`` antithetic
pairs, each pair on one fresh training-split gust case (``train@<iteration>:single-N``,
or ``three-N`` for a three-gust run; never an evaluation case), all 2 x pairs episodes
batched on one IBPM plant; the gradient estimate of the centred-rank returns drives
Adam. Every ``--eval-every`` iterations the current policy is saved and scored on
``--cases`` (float64 IBPM, as ``gustctrl evaluate``).

    python lab/diagnostics/es_residual.py CHECKPOINT --out lab/runs/quarter_single_es/run \
        [--iterations 100] [--pairs 12] [--sigma 0.003] [--lr 0.002] [--zero-head]
"""

from __future__ import annotations

import argparse
import copy
import json
import time
from pathlib import Path

import numpy as np
import torch

from gustctrl.evaluation import Evaluator, PlantSpec, parse_cases
from gustctrl.rl import load_checkpoint, load_policy
from gustctrl.rl.checkpoint import save_checkpoint
from gustctrl.rl.config import TrainConfig
from gustctrl.rl.ppo import make_vector_env


def head_features(policy, obs: torch.Tensor) -> torch.Tensor:
    """The input of the actor head's last layer, ``(batch, H)``."""
    h = policy.encoder(policy.normalizer(obs))
    for layer in list(policy.actor_mean)[:-1]:
        h = layer(h)
    return h


@torch.no_grad()
def episode_returns(policy, env, weights: torch.Tensor, gusts: list, steps: int) -> np.ndarray:
    """Deterministic returns of the policies whose last layer is ``weights[k]`` (``(K,
    H + 1)``, bias last), slot k on ``gusts[k]``."""
    obs, _ = env.reset(options={"gusts": gusts})
    total = np.zeros(len(gusts))
    done = np.zeros(len(gusts), dtype=bool)
    for _ in range(steps):
        x = torch.as_tensor(obs, dtype=torch.float32)
        h = head_features(policy, x)
        out = (h * weights[:, :-1]).sum(-1, keepdim=True) + weights[:, -1:]
        mean = torch.clamp(out + policy.base_law(x), -1.0, 1.0)
        obs, r, term, trunc, _ = env.step(mean.numpy().reshape(-1))
        total += np.where(done, 0.0, r)
        done |= term | trunc
        if done.all():
            break
    return total


def centred_ranks(x: np.ndarray) -> np.ndarray:
    r = np.empty(len(x))
    r[np.argsort(x)] = np.arange(len(x))
    return r / (len(x) - 1) - 0.5


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoint")
    p.add_argument("--out", required=True)
    p.add_argument("--iterations", type=int, default=100)
    p.add_argument("--pairs", type=int, default=12)
    p.add_argument("--sigma", type=float, default=0.003)
    p.add_argument("--lr", type=float, default=0.002)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval-every", type=int, default=10)
    p.add_argument("--cases", default="single-15")
    p.add_argument("--zero-head", action="store_true",
                   help="start the correction at zero (the base law exactly)")
    p.add_argument("--plant", default=None, help="training plant (default: the checkpoint's)")
    p.add_argument("--steps", type=int, default=None)
    args = p.parse_args()
    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    state = load_checkpoint(args.checkpoint)
    policy = load_policy(state).eval()
    config = TrainConfig.from_dict(state["config"])
    env_cfg = config.env
    if args.plant == "linear":   # a quick check of the loop, on the fitted model
        env_cfg = config.override(**{"env.plant": "linear",
                                     "env.plant_kwargs": {"model": "fitted"}}).env
    last = policy.actor_mean[-1]
    theta = torch.cat([last.weight.detach().reshape(-1), last.bias.detach().reshape(-1)])
    if args.zero_head:
        theta = torch.zeros_like(theta)
    theta = theta.double()
    n = args.pairs
    env = make_vector_env(env_cfg, 2 * n, "batched")
    # longer than any episode: the loop stops when every slot has finished its first
    steps = args.steps or 10_000
    rng = np.random.default_rng(args.seed)
    m = torch.zeros_like(theta)
    v = torch.zeros_like(theta)
    log = []
    evaluator = Evaluator(PlantSpec("ibpm", env_cfg.pivot), n_workers=1, cache_dir=None,
                          progress=False, batch=15)
    cases = parse_cases(args.cases) if args.cases else []

    def save(it: int) -> Path:
        pol = copy.deepcopy(policy)
        with torch.no_grad():
            pol.actor_mean[-1].weight.copy_(theta[:-1].float().reshape_as(last.weight))
            pol.actor_mean[-1].bias.copy_(theta[-1:].float())
        path = out / f"es_{it:04d}.pt"
        save_checkpoint(path, {**state, "policy_state": pol.state_dict(),
                               "es": {"iteration": it, **vars(args)}})
        return path

    def evaluate(it: int) -> None:
        if not cases:
            return
        path = save(it)
        res = evaluator.evaluate({"type": "policy", "checkpoint": str(path)}, cases)
        row = {"iteration": it, "eval_mean": res.mean["reward"],
               "eval_rewards": res.values("reward").tolist()}
        log.append(row)
        print(f"[es] it {it:4d} {args.cases} {row['eval_mean']:.3f}", flush=True)

    # the training cases: the case family of the run's gust count (single, three, eight)
    family = {1: "single", 3: "three", 8: "eight"}[env_cfg.n_gusts]
    evaluate(0)
    t0 = time.perf_counter()
    for it in range(1, args.iterations + 1):
        eps = torch.as_tensor(rng.standard_normal((n, theta.numel())))
        weights = torch.cat([theta + args.sigma * eps, theta - args.sigma * eps]).float()
        gusts = [c.gusts for c in parse_cases(f"train@{1000 + it}:{family}-{n}")]
        ret = episode_returns(policy, env, weights, gusts + gusts, steps)
        plus, minus = ret[:n], ret[n:]
        ranks = centred_ranks(ret)
        diff = torch.as_tensor(ranks[:n] - ranks[n:])
        grad = (diff[:, None] * eps).sum(0) / (2 * n * args.sigma)
        # Adam, ascending
        m = 0.9 * m + 0.1 * grad
        v = 0.999 * v + 0.001 * grad**2
        theta = theta + args.lr * (m / (1 - 0.9**it)) / (torch.sqrt(v / (1 - 0.999**it)) + 1e-8)
        row = {"iteration": it, "mean_pair_return": float(ret.mean()),
               "mean_abs_pair_diff": float(np.abs(plus - minus).mean()),
               "theta_norm": float(theta.norm()), "wall_s": time.perf_counter() - t0}
        log.append(row)
        print(f"[es] it {it:4d} return {row['mean_pair_return']:.3f} |diff| "
              f"{row['mean_abs_pair_diff']:.4f} |theta| {row['theta_norm']:.4f} "
              f"{row['wall_s']:.0f} s", flush=True)
        if it % args.eval_every == 0:
            evaluate(it)
        (out / "es_log.json").write_text(json.dumps(log, indent=1))
    save(args.iterations)
    evaluator.close()


if __name__ == "__main__":
    main()
