"""Correlated exploration noise (the ``exploration`` variant,
`gustctrl.rl.variants.exploration`): the AR(1) process the rollout draws, the conditional
likelihood PPO scores it by, and its configuration."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from gustctrl.rl import TrainConfig
from gustctrl.rl.networks import ActorCritic
from gustctrl.rl.ppo import Trainer, collect_rollout, draw_noise, make_vector_env
from gustctrl.rl.variants import Variants
from gustctrl.rl.variants.exploration import exogenous_offsets, exploration_conditional

torch.set_num_threads(1)

SMALL = {
    "name": "noise", "seed": 3,
    "env": {"plant": "linear", "n_gusts": 1, "episode_steps": 20},
    "network": {"init_action_std": 2.0},
    "ppo": {"num_envs": 3, "iterations": 2, "update_epochs": 2, "num_minibatches": 2,
            "learning_rate": 1e-3},
}


def _cfg(rho: float, **params) -> TrainConfig:
    explore = {"exploration": {"correlation": rho, **params}} if rho else {}
    return TrainConfig.from_dict({**SMALL, "variants": explore})


def _rollout(rho: float, steps: int = 45, n: int = 3, seed: int = 0):
    cfg = _cfg(rho)
    envs = make_vector_env(cfg.env, n)
    torch.manual_seed(0)
    policy = ActorCritic(20, 12, cfg.network, variants=cfg.variants)
    noise = draw_noise(torch.Generator().manual_seed(seed), steps, n)
    ro = collect_rollout(envs, policy, steps, list(range(1, n + 1)), noise=noise)
    envs.close()
    return policy, ro, noise


def test_config_bounds():
    assert _cfg(0.9).variants == {"exploration": {"correlation": 0.9, "exogenous": False}}
    for bad in (1.0, -0.1, float("nan"), True):
        with pytest.raises(ValueError,
                           match=r"variants\.exploration\.correlation must lie in \[0"):
            _cfg(bad)
    with pytest.raises(ValueError, match=r"variants\.exploration\.correlation must be > 0"):
        TrainConfig.from_dict({**SMALL, "variants": {"exploration": {"exogenous": True}}})
    with pytest.raises(ValueError, match=r"variants\.exploration\.exogenous must be true"):
        _cfg(0.5, exogenous="yes")


def test_conditional_is_stationary_at_episode_starts():
    prev = torch.tensor([[0.5], [-2.0]])
    fresh = torch.tensor([[True], [False]])
    offset, scale = exploration_conditional(0.8, prev, fresh)
    assert offset.tolist() == [[0.0], [pytest.approx(-1.6)]]
    assert scale.tolist() == [[1.0], [pytest.approx(0.6)]]


def test_white_noise_rollout_is_unchanged():
    """rho = 0: every action is mean + std * xi, with the offsets 0 and scales 1."""
    policy, ro, noise = _rollout(0.0)
    with torch.no_grad():
        mean = torch.stack([policy.action_mean(ro.obs[t]) for t in range(len(ro.obs))])
    torch.testing.assert_close(ro.actions, mean + policy.action_std() * noise)
    assert torch.all(ro.noise_offsets == 0) and torch.all(ro.noise_scales == 1)


def test_correlated_noise_follows_the_ar1_recursion_and_restarts_each_episode():
    rho = 0.9
    policy, ro, noise = _rollout(rho)
    std = policy.action_std().item()
    with torch.no_grad():
        mean = torch.stack([policy.action_mean(ro.obs[t]) for t in range(len(ro.obs))])
    eps = (ro.actions - mean)[..., 0]
    xi = noise[..., 0]
    # 20-step episodes: steps 20 and 41 are autoreset steps, 0, 21 and 42 episode starts.
    for t in (0, 21, 42):
        torch.testing.assert_close(eps[t], std * xi[t], rtol=1e-5, atol=1e-6)
        assert torch.all(ro.noise_offsets[t] == 0) and torch.all(ro.noise_scales[t] == 1)
    inner = [t for t in range(1, 45) if t not in (20, 21, 41, 42)]
    for t in inner:
        torch.testing.assert_close(
            eps[t], rho * eps[t - 1] + math.sqrt(1 - rho**2) * std * xi[t],
            rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(ro.noise_offsets[t], rho * eps[t - 1], rtol=1e-5, atol=1e-6)
    # the recorded log-probabilities are those of the conditional Gaussian
    with torch.no_grad():
        _, logp, _, _ = policy.get_action_and_value(
            ro.obs.reshape(-1, 20, 12), ro.actions.reshape(-1, 1),
            noise_offset=ro.noise_offsets.reshape(-1, 1),
            noise_scale=ro.noise_scales.reshape(-1, 1))
    torch.testing.assert_close(logp, ro.logprobs.reshape(-1), rtol=1e-5, atol=1e-5)
    # ... which white noise would score differently (the test can fail)
    with torch.no_grad():
        _, white, _, _ = policy.get_action_and_value(ro.obs.reshape(-1, 20, 12),
                                                     ro.actions.reshape(-1, 1))
    assert not torch.allclose(white, ro.logprobs.reshape(-1), atol=1e-2)


def test_correlated_noise_has_the_stationary_std_and_lag_one_correlation():
    """Over 16 envs x 19 steps the noise has the policy's std and correlation rho."""
    rho = 0.7
    policy, ro, _ = _rollout(rho, steps=20, n=16, seed=5)
    std = policy.action_std().item()
    with torch.no_grad():
        mean = torch.stack([policy.action_mean(ro.obs[t]) for t in range(20)])
    eps = (ro.actions - mean)[:20, :, 0].numpy() / std
    assert np.std(eps) == pytest.approx(1.0, abs=0.12)
    lag1 = np.mean(eps[1:] * eps[:-1]) / np.mean(eps**2)
    assert lag1 == pytest.approx(rho, abs=0.1)
    white_policy, white, _ = _rollout(0.0, steps=20, n=16, seed=5)
    with torch.no_grad():
        white_mean = torch.stack([white_policy.action_mean(white.obs[t]) for t in range(20)])
    e0 = (white.actions - white_mean)[:20, :, 0].numpy()
    assert abs(np.mean(e0[1:] * e0[:-1]) / np.mean(e0**2)) < 0.2


def test_a_transferred_policy_explores_as_the_run_says(tmp_path):
    src = Trainer(_cfg(0.0), tmp_path / "src")
    src.train()
    src.close()
    policy, _ = Trainer.initial_policy(_cfg(0.8), tmp_path / "src" / "checkpoint.pt")
    assert policy.variants.get("exploration").correlation == 0.8


def test_training_with_correlated_noise_is_deterministic_and_resumes(tmp_path):
    """Two iterations with rho = 0.8 twice give the same parameters; the checkpoint's spec
    keeps the correlation."""
    resumed = _train_twice_and_resume(_cfg(0.8), tmp_path)
    assert resumed.policy.variants.get("exploration").correlation == 0.8
    resumed.close()


def _train_twice_and_resume(cfg: TrainConfig, tmp_path) -> Trainer:
    """Train ``cfg`` twice into tmp_path/a and /b, assert the same parameters, and resume a."""
    runs = []
    for name in ("a", "b"):
        trainer = Trainer(cfg, tmp_path / name)
        trainer.train()
        runs.append({k: v.clone() for k, v in trainer.policy.state_dict().items()})
        trainer.close()
    for k in runs[0]:
        assert torch.equal(runs[0][k], runs[1][k]), k
    return Trainer.resume(tmp_path / "a")


def test_rollout_blocks_joined_equal_the_whole_rollout():
    """Correlated noise is per environment, so actors that each step a block of the envs
    with its columns of the noise (`RolloutWorker`, Ray) give the whole rollout."""
    from gustctrl.rl.distributed import RolloutWorker, join_segments

    cfg = _cfg(0.9)
    policy, whole, noise = _rollout(0.9, steps=25, n=3)
    seeds = [1, 2, 3]
    segments = []
    for block in (slice(0, 2), slice(2, 3)):
        worker = RolloutWorker(cfg.env, block.stop - block.start)
        segments.append(worker.collect(policy.spec(), policy.state_dict(), 25, seeds[block],
                                       noise[:, block].numpy()))
        worker.close()
    joined = join_segments(segments)
    for name in ("actions", "logprobs", "noise_offsets", "noise_scales"):
        torch.testing.assert_close(getattr(joined, name), getattr(whole, name),
                                   rtol=1e-5, atol=1e-6, msg=name)
    assert joined.noise_offsets[1:].abs().sum() > 0


def _linear_reward_rollout(policy: ActorCritic, rho: float, n: int, weights: torch.Tensor):
    """n one-step-per-time episodes of len(weights) steps on a toy task: the window is the
    one-hot time index, the reward w_t * a_t, so dJ/dmean_t = w_t exactly. Returns the
    rollout (AR(1) exploration drawn as `collect_rollout` draws it) and the returns-to-go
    of the noise alone (a baseline that does not depend on the noise)."""
    from gustctrl.envs.task import CRITIC_STATE_SIZE
    from gustctrl.rl.rollout import Rollout

    steps = len(weights)
    gen = torch.Generator().manual_seed(11)
    obs = torch.eye(steps).reshape(steps, 1, 1, steps).expand(steps, n, 1, steps).clone()
    with torch.no_grad():
        mean = torch.stack([policy.action_mean(obs[t]) for t in range(steps)])
    std = policy.action_std().detach()
    eps, offsets, scales = torch.zeros(steps, n, 1), torch.zeros(steps, n), torch.ones(steps, n)
    for t in range(steps):
        fresh = torch.full((n, 1), t == 0)
        off, sc = exploration_conditional(rho, eps[t - 1] if t else torch.zeros(n, 1), fresh)
        eps[t] = off + sc * std * torch.randn((n, 1), generator=gen)
        offsets[t], scales[t] = off[:, 0], sc[:, 0]
    zeros, false = torch.zeros(steps, n), torch.zeros(steps, n, dtype=torch.bool)
    ro = Rollout(obs, mean + eps, zeros, zeros, weights[:, None] * (mean + eps)[..., 0],
                 false, false, ~false, torch.zeros(n), np.zeros(n), np.zeros(n, dtype=int),
                 np.zeros(n, dtype=bool), torch.zeros(steps, n, CRITIC_STATE_SIZE),
                 offsets, scales)
    to_go = torch.flip(torch.cumsum(torch.flip(weights[:, None] * eps[..., 0], [0]), 0), [0])
    return ro, to_go


@pytest.mark.parametrize("rho", [0.0, 0.9])
def test_exogenous_score_is_unbiased_and_the_recorded_one_is_filtered(rho):
    """The likelihood-ratio gradient over 20,000 toy episodes, scored as PPO scores it:
    with ``exogenous`` it estimates the true dJ/dtheta = sum_t dmean_t/dtheta w_t;
    with the recorded offsets, sum_t dmean_t/dtheta sum_k rho^k w_{t+k}, which here points
    elsewhere. With white noise the two scores are the same."""
    from gustctrl.rl.config import NetworkConfig
    from gustctrl.rl.ppo import flat_samples, score_samples

    steps, n = 6, 20000
    torch.manual_seed(0)
    policy = ActorCritic(1, steps, NetworkConfig(encoder="mlp", init_action_std=2.0,
                                                 normalize_obs=False))
    weights = torch.tensor([0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    ro, to_go = _linear_reward_rollout(policy, rho, n, weights)
    samples = flat_samples(ro)
    params = [p for name, p in policy.named_parameters() if name.startswith(("encoder.",
                                                                            "actor_mean."))]

    def gradient(exogenous: bool) -> torch.Tensor:
        policy.variants = Variants(
            {"exploration": {"correlation": rho, "exogenous": exogenous}} if rho else {})
        logp, _, _ = score_samples(policy, samples, torch.arange(steps * n))
        return torch.cat([g.reshape(-1) for g in torch.autograd.grad(
            (to_go.reshape(-1) * logp).sum() / n, params)])

    def along(w: torch.Tensor) -> torch.Tensor:
        means = policy.action_mean(ro.obs[:, 0])[:, 0]
        return torch.cat([g.reshape(-1) for g in torch.autograd.grad((w * means).sum(), params)])

    filtered = torch.tensor([sum(rho**k * weights[t + k] for k in range(steps - t))
                             for t in range(steps)])
    true, smeared = along(weights), along(filtered)
    exo, recorded = gradient(True), gradient(False)
    assert (exo - true).norm() < 0.2 * true.norm()
    assert (recorded - smeared).norm() < 0.2 * smeared.norm()
    if rho:
        assert (recorded - true).norm() > 0.5 * true.norm()
        # at the rollout policy the exogenous offsets are the recorded ones
        with torch.no_grad():
            torch.testing.assert_close(
                exogenous_offsets(policy, samples["prev_obs"], samples["prev_actions"],
                                  samples["fresh"], rho), samples["offsets"],
                rtol=1e-5, atol=1e-6)
    else:
        torch.testing.assert_close(exo, recorded)


def test_a_critic_that_reads_the_carried_over_noise(tmp_path):
    """The ``critic`` variant's ``noise``: the value head reads rho * eps_{t-1} in units of the
    initial std (0 at an episode's first step), needs correlated noise, and a run from a
    checkpoint whose critic does not read it needs a new value head."""
    with pytest.raises(ValueError, match=r"variants\.critic\.noise needs correlated"):
        _cfg(0.0).override(**{"variants.critic": {"noise": True}})
    cfg = _cfg(0.8, exogenous=True).override(**{"variants.critic": {"noise": True}})
    policy = ActorCritic(20, 12, cfg.network, variants=cfg.variants)
    assert policy.critic_state_size == 1
    env_state, offset = torch.zeros((2, 5)), torch.tensor([[0.1], [-0.2]])
    unit = 2.0 / 10.0                                  # init_action_std / action half-range
    torch.testing.assert_close(policy.critic_input(env_state, offset), offset / unit)
    assert torch.all(policy.critic_input(env_state, None) == 0)
    # the value depends on it, so the rollout must give it
    obs = torch.zeros((2, 20, 12))
    with torch.no_grad():
        v0, v1 = (policy.get_value(obs, policy.critic_input(env_state, o))
                  for o in (torch.zeros(2, 1), torch.full((2, 1), 0.5)))
    assert not torch.allclose(v0, v1)
    with pytest.raises(ValueError, match=r"variants\.critic"):
        policy.get_value(obs, None)
    # two iterations train and resume; the same seed gives the same parameters
    resumed = _train_twice_and_resume(cfg, tmp_path)
    assert resumed.policy.variants.get("critic").noise
    assert resumed.policy.variants.get("exploration").exogenous
    resumed.close()
    # transfer: from a critic that does not read the noise to one that does
    plain = Trainer(_cfg(0.8), tmp_path / "plain")
    plain.train()
    plain.close()
    with pytest.raises(ValueError, match=r"variants\.critic is .*'noise': True.* reads "
                       r"nothing beyond the window; set init\.keep_value_head"):
        Trainer.initial_policy(cfg, tmp_path / "plain" / "checkpoint.pt")
    fresh, _ = Trainer.initial_policy(cfg.override(**{"init.keep_value_head": False}),
                                      tmp_path / "plain" / "checkpoint.pt")
    assert fresh.critic_state_size == 1 and fresh.variants.get("critic").noise
