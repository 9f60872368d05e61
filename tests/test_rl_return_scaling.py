"""Return scaling (the ``reward_scaling`` variant, `gustctrl.rl.variants.returns`): the
statistics, their checkpoint, and invariance of training to the size of the rewards."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from gustctrl.rl import TrainConfig, load_checkpoint, train
from gustctrl.rl.normalization import ReturnScaler
from gustctrl.rl.ppo import Trainer

torch.set_num_threads(1)

SMALL = {
    "name": "small", "seed": 3,
    "env": {"plant": "linear", "n_gusts": 1, "episode_steps": 20},
    "ppo": {"num_envs": 3, "iterations": 3, "update_epochs": 2, "num_minibatches": 2,
            "learning_rate": 1e-3},
    "variants": {"reward_scaling": {}},
}


def test_discounted_returns_restart_with_each_episode():
    g = 0.5
    scaler = ReturnScaler(g)
    assert scaler.scale == 1.0
    # one env: episode 0..1 (done at 1), 2 = autoreset (invalid), episode 3..4
    rewards = torch.tensor([[1.0], [2.0], [0.0], [4.0], [8.0]])
    valid = torch.tensor([[True], [True], [False], [True], [True]])
    done = torch.tensor([[False], [True], [False], [False], [True]])
    scaler.update(rewards, valid, done)
    returns = torch.tensor([1.0, 2.0 + g * 1.0, 4.0, 8.0 + g * 4.0], dtype=torch.float64)
    assert float(scaler.count) == 4
    assert float(scaler.mean) == pytest.approx(float(returns.mean()))
    assert float(scaler.var) == pytest.approx(float(returns.var(unbiased=False)))
    assert scaler.scale == pytest.approx(float(returns.var(unbiased=False)) ** -0.5)
    # merging a second rollout equals one pass over both
    both = ReturnScaler(g)
    both.update(torch.cat([rewards, rewards], 1), torch.cat([valid, valid], 1),
                torch.cat([done, done], 1))
    scaler.update(rewards, valid, done)
    assert float(scaler.var) == pytest.approx(float(both.var))
    copy = ReturnScaler(g)
    copy.load_state_dict(scaler.state_dict())
    assert copy.scale == scaler.scale
    with pytest.raises(ValueError, match="damaged"):
        copy.load_state_dict({"count": 1.0, "mean": 0.0, "var": float("nan")})
    with pytest.raises(ValueError, match="NaN"):
        scaler.update(torch.tensor([[float("nan")]]), torch.tensor([[True]]),
                      torch.tensor([[True]]))


def _trained_params(tmp_path, name: str, scale: bool, factor: float) -> dict:
    """Parameters after 2 iterations, with every reward multiplied by ``factor``."""
    config = TrainConfig.from_dict(SMALL).override(
        variants={"reward_scaling": {}} if scale else {})
    trainer = Trainer(config, tmp_path / name)
    collect = trainer.collector.collect

    def scaled(*args, **kwargs):
        rollout = collect(*args, **kwargs)
        return replace(rollout, rewards=rollout.rewards * factor)

    trainer.collector.collect = scaled
    trainer.train(2)
    trainer.close()
    return {k: v.clone() for k, v in trainer.policy.state_dict().items()}


@pytest.mark.slow
def test_scaled_training_does_not_depend_on_the_size_of_the_rewards(tmp_path):
    base = _trained_params(tmp_path, "a", True, 1.0)
    big = _trained_params(tmp_path, "b", True, 1000.0)
    for k in base:
        torch.testing.assert_close(base[k], big[k], atol=2e-4, rtol=1e-3, msg=k)
    # without the scaling the same factor changes the run (the test can fail)
    plain = _trained_params(tmp_path, "c", False, 1.0)
    plain_big = _trained_params(tmp_path, "d", False, 1000.0)
    moved = max(float((plain[k] - plain_big[k]).abs().max()) for k in plain)
    assert moved > 1e-2


@pytest.mark.slow
def test_return_statistics_resume_exactly(tmp_path):
    full = train(TrainConfig.from_dict(SMALL), tmp_path / "full")
    train(TrainConfig.from_dict(SMALL), tmp_path / "part", iterations=2)
    resumed = train(None, tmp_path / "part", resume=True, iterations=3)
    a = load_checkpoint(tmp_path / "full" / "checkpoint.pt")
    b = load_checkpoint(tmp_path / "part" / "checkpoint.pt")
    assert a["return_scaler"] == b["return_scaler"] and a["return_scaler"]["count"] > 0
    for k, v in full.policy.state_dict().items():
        assert torch.equal(v, resumed.policy.state_dict()[k]), k
    assert [r["reward_scale"] for r in a["curve"]] == [r["reward_scale"] for r in b["curve"]]
    assert all(0 < r["reward_scale"] < 1 for r in a["curve"])


def test_bad_flag_values_are_refused():
    # the flat key of older configurations is still read, and checked
    assert "reward_scaling" in TrainConfig.from_dict(
        {**SMALL, "variants": {}, "ppo": {**SMALL["ppo"], "scale_rewards": True}}).variants
    with pytest.raises(ValueError, match=r"ppo\.scale_rewards must be true or false"):
        TrainConfig.from_dict({**SMALL, "ppo": {**SMALL["ppo"], "scale_rewards": "false"}}
                              ).validate()


def test_flags_are_checked_in_every_section():
    # 0 is falsy, so without the check it would silently read as false.
    with pytest.raises(ValueError, match=r"init\.keep_log_std must be true or false, got 0"):
        TrainConfig.from_dict({**SMALL, "init": {"keep_log_std": 0}}).validate()
    with pytest.raises(ValueError, match=r"config\.tensorboard must be true or false"):
        TrainConfig.from_dict({**SMALL, "tensorboard": "yes"}).validate()
