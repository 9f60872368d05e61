"""Tests of the warm-start stage (multi-fidelity): its configuration, that
``train`` runs it and hands its policy over exactly as two chained runs would, and that a
run killed inside the warm stage finishes it on the next start."""

from __future__ import annotations

import pytest
import torch

from gustctrl.rl import TrainConfig, load_config, train
from gustctrl.rl.config import warm_start_stage
from gustctrl.rl.training import WARM_START_DIR

torch.set_num_threads(1)

SMALL = {
    "name": "small", "seed": 3,
    "env": {"plant": "linear", "n_gusts": 1, "episode_steps": 20},
    "ppo": {"num_envs": 3, "iterations": 2, "update_epochs": 2, "num_minibatches": 2,
            "learning_rate": 1e-3},
    "warm_start": {"iterations": 2, "overrides": {"env.episode_steps": 10,
                                                  "ppo.learning_rate": 3e-3}},
}


def _params(trainer) -> dict[str, torch.Tensor]:
    return {k: v.clone() for k, v in trainer.policy.state_dict().items()}


def _assert_same(a, b) -> None:
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k


def test_warm_start_stage_is_the_run_with_its_overrides():
    cfg = TrainConfig.from_dict(SMALL)
    warm = warm_start_stage(cfg)
    assert warm.env.episode_steps == 10 and warm.ppo.learning_rate == 3e-3
    assert warm.ppo.iterations == 2 and warm.warm_start is None
    assert warm.seed == cfg.seed and warm.network == cfg.network
    assert warm.ppo.num_envs == cfg.ppo.num_envs and warm.name == "small-warm_start"


@pytest.mark.parametrize("warm, message", [
    ({"iterations": 2, "overrides": {"network.d_model": 16}}, "not a dotted key"),
    ({"iterations": 2, "overrides": {}}, "non-empty"),
    ({"iterations": 0, "overrides": {"env.episode_steps": 10}}, "iterations"),
    ({"iterations": 2, "overrides": {"ppo.num_envs": 0}}, "warm_start.overrides"),
    ({"iterations": 2, "overrides": {"env.episode_steps": 10}, "extra": 1}, "unknown key"),
])
def test_bad_warm_start_sections_are_refused_by_name(warm, message):
    with pytest.raises((ValueError, TypeError), match=message):
        TrainConfig.from_dict({**SMALL, "warm_start": warm})


def test_warm_start_and_pretrain_together_are_refused():
    with pytest.raises(ValueError, match="either a warm_start or a pretrain"):
        TrainConfig.from_dict({**SMALL, "pretrain": {"expert": "p:kp=20", "episodes": 2}})


@pytest.mark.slow
def test_train_runs_the_warm_stage_then_transfers_like_two_chained_runs(tmp_path):
    cfg = TrainConfig.from_dict(SMALL)
    one = train(cfg, tmp_path / "one")
    assert (tmp_path / "one" / WARM_START_DIR / "checkpoint.pt").is_file()
    first = train(warm_start_stage(cfg), tmp_path / "a")
    second = train(cfg.override(warm_start=None), tmp_path / "b",
                   from_checkpoint=tmp_path / "a" / "checkpoint.pt")
    _assert_same(_params(one), _params(second))
    assert first.iteration == 2 and one.iteration == 2
    # killed inside the warm stage (one of its two iterations done): the next start
    # finishes it and goes on, to the same policy
    train(warm_start_stage(cfg), tmp_path / "killed" / WARM_START_DIR, iterations=1)
    again = train(cfg, tmp_path / "killed")
    _assert_same(_params(one), _params(again))


def test_the_fast_recipe_warm_starts_on_the_fitted_linear_model():
    cfg = load_config("quarter_single_fast")
    warm = warm_start_stage(cfg)
    assert cfg.env.plant == "ibpm" and warm.env.plant == "linear"
    assert warm.env.plant_kwargs == {"model": "fitted"}
    assert warm.env.pivot == cfg.env.pivot == "quarter"
