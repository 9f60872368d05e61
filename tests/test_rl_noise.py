"""Correlated exploration noise (`NetworkConfig.noise_correlation`): the AR(1) process the
rollout draws, the conditional likelihood PPO scores it by, and its configuration."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from gustctrl.rl import TrainConfig
from gustctrl.rl.networks import ActorCritic
from gustctrl.rl.ppo import Trainer, collect_rollout, draw_noise, make_vector_env
from gustctrl.rl.rollout import exploration_conditional

torch.set_num_threads(1)

SMALL = {
    "name": "noise", "seed": 3,
    "env": {"n_gusts": 1, "episode_steps": 20},
    "network": {"init_action_std": 2.0},
    "ppo": {"num_envs": 3, "iterations": 2, "update_epochs": 2, "num_minibatches": 2,
            "learning_rate": 1e-3},
}


def _cfg(rho: float) -> TrainConfig:
    return TrainConfig.from_dict(SMALL).override(**{"network.noise_correlation": rho})


def _rollout(rho: float, steps: int = 45, n: int = 3, seed: int = 0):
    cfg = _cfg(rho)
    envs = make_vector_env(cfg.env, n)
    torch.manual_seed(0)
    policy = ActorCritic(20, 12, cfg.network)
    noise = draw_noise(torch.Generator().manual_seed(seed), steps, n)
    ro = collect_rollout(envs, policy, steps, list(range(1, n + 1)), noise=noise)
    envs.close()
    return policy, ro, noise


def test_config_bounds():
    assert _cfg(0.9).network.noise_correlation == 0.9
    for bad in (1.0, -0.1, float("nan"), True):
        with pytest.raises(ValueError, match=r"network\.noise_correlation must lie in \[0"):
            _cfg(bad)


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
    assert policy.config.noise_correlation == 0.8


def test_training_with_correlated_noise_is_deterministic_and_resumes(tmp_path):
    """Two iterations with rho = 0.8 twice give the same parameters; the checkpoint's spec
    keeps the correlation."""
    runs = []
    for name in ("a", "b"):
        trainer = Trainer(_cfg(0.8), tmp_path / name)
        trainer.train()
        runs.append({k: v.clone() for k, v in trainer.policy.state_dict().items()})
        trainer.close()
    for k in runs[0]:
        assert torch.equal(runs[0][k], runs[1][k]), k
    resumed = Trainer.resume(tmp_path / "a")
    assert resumed.policy.config.noise_correlation == 0.8
    resumed.close()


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
