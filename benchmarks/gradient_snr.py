"""Signal and noise of the PPO policy gradient of one policy on the plant.

Collects ``--batches`` independent rollouts (fresh gusts and exploration noise each) of
``--envs`` environments with the policy of a checkpoint, exactly as the trainer does, and
for each GAE lambda computes every batch's policy gradient at the rollout policy (the
clipped surrogate's gradient at ratio 1, advantages normalised over the batch as PPO does;
actor parameters only). With batch gradients g_i = g + n_i it prints

* the signal |g|^2, estimated without bias by the mean of g_i . g_j over i != j;
* the noise tr Cov(n) = mean |g_i|^2 - signal;
* their ratio, the SNR of one batch, and ``batches for cos 0.5``: how many such batches
  one update would need for two independent estimates of its direction to agree with
  cosine 0.5 (cos = S / (S + N / m) for m batches);
* the mean cosine between batches, directly measured.

A small SNR says that an update's direction is mostly the noise of its batch (see
docs/training.md, "Gradient signal and noise"). The environment, gamma and lambda come
from the checkpoint's config unless given. ``--scores recorded,exogenous`` computes each
row under both ways of scoring correlated exploration (``variants.exploration.exogenous``) on the
same rollouts; the reference is then the exogenous Monte Carlo gradient, the unbiased
one, and ``expected cos`` compares each row's expected direction with it (from cross
products of different batches; docs/training.md, "Scoring correlated exploration").

    R=lab/runs/mid_three_residual_p50_exact_ar09_lr3
    python benchmarks/gradient_snr.py $R/policies/iter_00010.pt --batches 8 --envs 24 \
        --lambdas 0,0.5,0.8,0.9,0.95,1
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from gustctrl.rl import CheckpointError, load_checkpoint, load_policy
from gustctrl.rl.config import TrainConfig
from gustctrl.rl.ppo import compute_gae, flat_samples, make_vector_env, score_samples
from gustctrl.rl.rollout import collect_rollout
from gustctrl.rl.seeding import env_seeds, stream_seed
from gustctrl.rl.variants import Variants


def batch_gradient(policy: torch.nn.Module, samples: dict[str, torch.Tensor],
                   adv: torch.Tensor, params: list[torch.nn.Parameter],
                   exogenous_noise: bool = False) -> torch.Tensor:
    """Flattened gradient of PPO's surrogate loss at ratio 1 over a rollout's valid
    samples (`gustctrl.rl.ppo.flat_samples`) with their advantages ``adv``, the action
    scored as the trainer scores it (`gustctrl.rl.ppo.score_samples`), with the
    ``exploration`` variant's ``exogenous`` set to ``exogenous_noise``."""
    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    spec = policy.variants.spec()
    if "exploration" in spec:
        spec["exploration"] = {**spec["exploration"], "exogenous": exogenous_noise}
    policy.variants = Variants(spec)
    logprob, _, _ = score_samples(policy, samples, torch.arange(len(adv)))
    # d/dtheta of -mean(A * ratio) at ratio 1 is -mean(A * dlogpi/dtheta)
    loss = -(adv * logprob).mean()
    grads = torch.autograd.grad(loss, params, allow_unused=True)
    return torch.cat([torch.zeros(p.numel()) if g is None else g.reshape(-1)
                      for p, g in zip(params, grads, strict=True)])


def snr(grads: list[torch.Tensor]) -> dict[str, float]:
    """Signal, noise and cosines of independent estimates ``grads`` of one gradient."""
    g = torch.stack(grads).double()
    m = len(grads)
    dots = g @ g.T
    cross = dots[~torch.eye(m, dtype=torch.bool)]
    signal = float(cross.mean())
    noise = float(dots.diagonal().mean()) - signal
    norms = dots.diagonal().sqrt()
    cos = [float(dots[i, j] / (norms[i] * norms[j]))
           for i, j in itertools.combinations(range(m), 2)]
    ratio = signal / noise if noise > 0 else float("inf")
    return {"signal": signal, "noise": noise, "snr_one_batch": ratio,
            "batches_for_cos_0.5": (1.0 / ratio) if ratio > 0 else float("inf"),
            "mean_cos": float(np.mean(cos)), "cos_sem": float(np.std(cos) / np.sqrt(len(cos)))}


def expected_cos(a: list[torch.Tensor], b: list[torch.Tensor]) -> float:
    """Cosine between the expected gradients of two estimators computed on the same
    batches: E[a_i . b_j] over i != j (independent batches, so no shared noise) over the
    square root of both signals. NaN where a signal is not positive."""
    x, y = torch.stack(a).double(), torch.stack(b).double()
    off = ~torch.eye(len(a), dtype=torch.bool)
    cross = float((x @ y.T)[off].mean())
    sx, sy = float((x @ x.T)[off].mean()), float((y @ y.T)[off].mean())
    return cross / np.sqrt(sx * sy) if sx > 0 and sy > 0 else float("nan")


def _label(key: tuple[str, float], scores: list[str]) -> str:
    """A row's name in the JSON: the lambda, as in earlier outputs, prefixed by the score
    when there are two."""
    return f"{key[1]}" if len(scores) == 1 else f"{key[0]} {key[1]}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoint", type=Path, help="a run's checkpoint.pt or a policy file")
    ap.add_argument("--batches", type=int, default=6, help="independent rollouts (default 6)")
    ap.add_argument("--envs", type=int, default=24, help="environments per rollout (default 24)")
    ap.add_argument("--lambdas", default="0,0.5,0.8,0.95,1",
                    help="GAE lambdas, comma-separated (default 0,0.5,0.8,0.95,1)")
    ap.add_argument("--gamma", type=float, default=None, help="default: the run's")
    ap.add_argument("--scores", default=None,
                    help="how correlated exploration is scored, comma-separated: recorded "
                         "(the rollout's offsets), exogenous (variants.exploration.exogenous); "
                         "default: "
                         "the run's. The reference gradient is exogenous lambda 1 if given")
    ap.add_argument("--seed", type=int, default=1000,
                    help="seed of the gusts and noise (default 1000, not a training seed)")
    ap.add_argument("--json", type=Path, default=None, help="write the table here")
    ap.add_argument("--save", type=Path, default=None,
                    help="write the batch gradients here (.npz), to analyse them again")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    try:
        lambdas = [float(x) for x in args.lambdas.split(",")]
        if not all(0.0 <= x <= 1.0 for x in lambdas):
            raise ValueError
    except ValueError:
        print(f"gradient_snr: --lambdas must be numbers in [0, 1], got {args.lambdas!r}",
              file=sys.stderr)
        return 2
    if args.batches < 2 or args.envs < 1:
        print("gradient_snr: --batches must be at least 2 and --envs at least 1",
              file=sys.stderr)
        return 2
    try:
        state = load_checkpoint(args.checkpoint)
        policy = load_policy(state)
        if not state.get("config"):
            raise ValueError(f"{args.checkpoint} holds no training config")
        config = TrainConfig.from_dict(state["config"])
    except (CheckpointError, ValueError, OSError) as exc:
        print(f"gradient_snr: {exc}", file=sys.stderr)
        return 2
    gamma = config.ppo.gamma if args.gamma is None else args.gamma
    exploration = config.variants.get("exploration", {})
    scores = (args.scores or ("exogenous" if exploration.get("exogenous") else "recorded")
              ).split(",")
    if not scores or any(x not in ("recorded", "exogenous") for x in scores):
        print(f"gradient_snr: --scores must list recorded and/or exogenous, got {args.scores!r}",
              file=sys.stderr)
        return 2
    keys = [(sc, lam) for sc in scores for lam in lambdas]
    # the policy mean's parameters: all but the critic's and the exploration std
    critic = {id(p) for p in policy.critic_parameters()} | {id(policy.actor_logstd)}
    named = [(n, p) for n, p in policy.named_parameters() if id(p) not in critic]
    params = [p for _, p in named]
    for p in policy.parameters():
        p.requires_grad_(True)
    envs = make_vector_env(config.env, args.envs)
    steps = int(envs.get_attr("episode_steps")[0])
    grads: dict[tuple[str, float], list[torch.Tensor]] = {k: [] for k in keys}
    explained = []
    start = time.perf_counter()
    for b in range(args.batches):
        seeds = env_seeds(args.seed, "rollout", b, args.envs)
        gen = torch.Generator().manual_seed(stream_seed(args.seed, "torch", b))
        rollout = collect_rollout(envs, policy, steps, seeds, gen)
        gae = {lam: compute_gae(rollout.rewards, rollout.values, rollout.terminated,
                                rollout.truncated, rollout.valid, rollout.next_value,
                                gamma, lam)
               for lam in {*lambdas, config.ppo.gae_lambda}}
        samples, keep = flat_samples(rollout), rollout.valid.reshape(-1)
        for sc, lam in keys:
            grads[sc, lam].append(batch_gradient(policy, samples,
                                                 gae[lam][0].reshape(-1)[keep], params,
                                                 exogenous_noise=sc == "exogenous"))
        # how well the critic predicts the run's own value targets
        v, r = rollout.values[rollout.valid], gae[config.ppo.gae_lambda][1][rollout.valid]
        explained.append(float(1 - torch.var(r - v) / torch.var(r)))
        print(f"batch {b + 1}/{args.batches}: reward {np.nanmean(rollout.episode_returns):.2f}, "
              f"{time.perf_counter() - start:.0f} s", file=sys.stderr)
    envs.close()
    if args.save is not None:
        np.savez_compressed(args.save, **{f"{sc}_lambda_{lam:g}": torch.stack(g).numpy()
                                          for (sc, lam), g in grads.items()})
    rows = {k: snr(g) for k, g in grads.items()}
    # Adam divides each coordinate by its rms gradient, so an update follows the per-
    # coordinate direction, not the raw one (whose norm a few coordinates can dominate).
    pre = {k: snr(list(torch.stack(g) / torch.stack(g).pow(2).mean(0).sqrt().clamp_min(1e-12)))
           for k, g in grads.items()}
    # Is each lambda's expected direction an ascent direction of the least biased
    # estimate (the largest lambda; 1 is Monte Carlo; the exogenous score if given, the
    # unbiased one with correlated noise)? Project every batch's reference gradient on the
    # direction estimated from the *other* batches, so the two are independent: a mean
    # projection several standard errors above zero says yes.
    ref_key = ("exogenous" if "exogenous" in scores else "recorded", max(lambdas))
    ref = torch.stack(grads[ref_key]).double()
    for key in keys:
        a = torch.stack(grads[key]).double()
        proj = []
        for j in range(len(a)):
            d = torch.cat([a[:j], a[j + 1:]]).mean(0)
            proj.append(float(ref[j] @ d / d.norm()))
        rows[key]["ref_slope"] = float(np.mean(proj))
        rows[key]["ref_slope_sem"] = float(np.std(proj, ddof=1) / np.sqrt(len(proj)))
        rows[key]["cos_with_ref"] = expected_cos(grads[key], grads[ref_key])
    print(f"{args.checkpoint}: {args.batches} batches of {args.envs} x {steps} steps, "
          f"gamma {gamma}, {sum(p.numel() for p in params)} actor parameters, "
          f"explained variance {np.mean(explained):.2f}, noise_correlation "
          f"{exploration.get('correlation', 0.0)}, std {float(policy.action_std().detach()):.3f}")
    print("| score | lambda | signal | noise | SNR of one batch | batches for cos 0.5 | mean cos "
          "(sem) | per coordinate (Adam): SNR | mean cos | "
          f"{ref_key[0]} lambda {ref_key[1]:g} gradient along it (sem) | expected cos with "
          "that |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for (sc, lam), r in rows.items():
        q = pre[sc, lam]
        print(f"| {sc} | {lam:g} | {r['signal']:.3g} | {r['noise']:.3g} | "
              f"{r['snr_one_batch']:.3f} | "
              f"{r['batches_for_cos_0.5']:.1f} | {r['mean_cos']:.3f} ({r['cos_sem']:.3f}) | "
              f"{q['snr_one_batch']:.3f} | {q['mean_cos']:.3f} | "
              f"{r['ref_slope']:+.2f} ({r['ref_slope_sem']:.2f}) | {r['cos_with_ref']:+.2f} |")
    lam = config.ppo.gae_lambda if config.ppo.gae_lambda in lambdas else lambdas[-1]
    print(f"\nby parameter tensor, {scores[0]} score, lambda {lam:g}:")
    print("| tensor | size | share of signal | SNR of one batch |")
    print("|---|---|---|---|")
    g, at = torch.stack(grads[scores[0], lam]), 0
    for name, size in ((n, p.numel()) for n, p in named):
        r = snr(list(g[:, at:at + size]))
        print(f"| {name} | {size} | {r['signal'] / rows[scores[0], lam]['signal']:.3f} | "
              f"{r['snr_one_batch']:.3f} |")
        at += size
    if args.json is not None:
        args.json.write_text(json.dumps({
            "checkpoint": str(args.checkpoint), "batches": args.batches, "envs": args.envs,
            "gamma": gamma, "explained_variance": explained,
            "reference": f"{ref_key[0]} {ref_key[1]:g}",
            "rows": {_label(k, scores): v for k, v in rows.items()},
            "per_coordinate": {_label(k, scores): v for k, v in pre.items()}}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
