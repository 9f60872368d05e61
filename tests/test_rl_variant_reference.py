"""Bit-for-bit reference of the shipped configurations and checkpoints across the
training-variants refactor (issue 38): each config's first PPO iteration on a tiny linear
version, a resumed iteration of an old checkpoint, and every tracked checkpoint's outputs.

The digests in ``tests/data/variant_reference.json`` were written by the code before the
research switches became variants (``python tests/test_rl_variant_reference.py``; run it
again only on purpose, when a change is meant to alter training). A test here reproduces
each of them exactly: the old flat keys of these configs and checkpoints must mean what
they meant.
"""

from __future__ import annotations

import hashlib
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

import pytest
import torch

from gustctrl.envs.task import CRITIC_STATE_SIZE
from gustctrl.rl import load_checkpoint, load_policy, train
from gustctrl.rl.checkpoint import save_checkpoint
from gustctrl.rl.config import TrainConfig, load_config
from gustctrl.rl.ppo import CHECKPOINT_NAME, Trainer

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "tests" / "data" / "variant_reference.json"

#: The configurations whose first iteration is pinned: the shipped ones, the residual PID
#: runs of lab/, and lab/ runs of the switches no shipped config sets.
CONFIGS = [
    *sorted(str(p.relative_to(ROOT)) for p in (ROOT / "configs").glob("*.json")),
    "lab/configs/mid_three_residual_pid.json",
    "lab/configs/quarter_single_residual_pid.json",
    "lab/configs/mid_three_frozen_norm.json",
    "lab/configs/mid_three_residual_p50_exact_ar09_lr3_adv0.json",
]
#: Further cases: a config with overrides, for switches and paths no config takes in its
#: first iteration (the policy loss under exogenous noise needs no warm-up; return scaling).
EXTRA = {
    "mid_three_residual_no_warmup": ("configs/mid_three_residual.json",
                                     {"ppo.critic_warmup_iterations": 0}),
    "mid_three_residual_pid_all_switches": (
        "lab/configs/mid_three_residual_pid.json",
        {"ppo.critic_warmup_iterations": 0, "ppo.scale_rewards": True,
         "ppo.advantage_lambda": 0.5, "ppo.update_obs_norm": False}),
}
#: Transfer sources for configs whose own checkpoint is not in the repository (None: a
#: fresh policy).
INIT = {"configs/mid_three_residual_anneal.json":
        "lab/runs/mid_three_residual_p50_exact_ar09_lr3_exo_s2/checkpoint.pt",
        "lab/configs/mid_three_frozen_norm.json": "lab/runs/quarter_three_transfer/checkpoint.pt",
        "lab/configs/mid_three_residual_p50_exact_ar09_lr3_adv0.json": None}
#: Old checkpoints whose run is resumed for one more (tiny) iteration.
RESUME = ["lab/runs/mid_three_residual_p50_exact_ar09_lr3_exo_s2/checkpoint.pt"]
#: Every tracked checkpoint whose policy's outputs are pinned.
CHECKPOINTS = sorted(str(p.relative_to(ROOT)) for p in [
    *(ROOT / "controllers").glob("*/*.pt"), *(ROOT / "lab" / "runs").glob("*/checkpoint.pt")])

TIMING = ("rollout_s", "update_s")


def tiny(config: TrainConfig) -> TrainConfig:
    """``config`` on the fitted linear plant (for an IBPM config), 2 envs x 24 steps, one
    update epoch over 2 minibatches; pretraining and a warm start shrunk alike."""
    changes: dict[str, Any] = {"env.episode_steps": 24, "ppo.num_envs": 2,
                               "ppo.num_steps": 24, "ppo.update_epochs": 1,
                               "ppo.num_minibatches": 2, "ppo.vector": None}
    if config.env.plant == "ibpm":
        changes.update({"env.plant": "linear", "env.plant_kwargs": {"model": "fitted"}})
    if config.pretrain is not None:
        changes.update({"pretrain.episodes": 2, "pretrain.epochs": 1})
    if config.warm_start is not None:
        changes["warm_start.iterations"] = 1
    if config.refine is not None:  # pinned: the PPO part; the refinement has its own tests
        changes.update({"refine.rounds": 1, "refine.cases_per_round": 2,
                        "refine.steps_per_round": 1})
    return config.override(**changes)


def _digest(parts: list[Any]) -> str:
    h = hashlib.sha256()
    for part in parts:
        if isinstance(part, torch.Tensor):
            part = part.detach().contiguous()
            h.update(str((part.dtype, tuple(part.shape))).encode())
            h.update(part.numpy().tobytes())
        else:
            h.update(json.dumps(part, sort_keys=True).encode())
    return h.hexdigest()


def trainer_digest(trainer: Trainer) -> dict[str, str]:
    """The policy's parameters (and buffers) and the learning curve, timings left out."""
    state = trainer.policy.state_dict()
    rows = [{k: v for k, v in row.items() if k not in TIMING} for row in trainer.curve]
    return {"parameters": _digest([x for k in sorted(state) for x in (k, state[k])]),
            "curve": _digest(rows)}


def first_iteration(key: str) -> dict[str, str]:
    source, overrides = EXTRA.get(key, (key, {}))
    config = tiny(load_config(ROOT / source, **overrides))
    if key in INIT:
        config = config.override(**{"init.checkpoint": INIT[key] and str(ROOT / INIT[key])})
    elif config.init.checkpoint is not None:
        config = config.override(**{"init.checkpoint": str(ROOT / config.init.checkpoint)})
    with tempfile.TemporaryDirectory() as out:
        return trainer_digest(train(config, out, iterations=1))


def resumed_iteration(path: str | Path) -> dict[str, str]:
    """One more iteration of the run saved in ``path``, its configuration made tiny
    (`tiny`) but everything else (policy, optimiser, generators, iteration) as saved."""
    state = load_checkpoint(path)
    state["config"] = tiny(TrainConfig.from_dict(state["config"])).to_dict()
    with tempfile.TemporaryDirectory() as out:
        save_checkpoint(Path(out) / CHECKPOINT_NAME, state)
        trainer = Trainer.resume(out)
        trainer.run_iteration()
        trainer.close()
        return trainer_digest(trainer)


def policy_outputs(path: str | Path) -> str:
    """The checkpoint's deterministic action, policy mean, value and log-probability of
    fixed actions on fixed random windows, critic states and exploration offsets."""
    policy = load_policy(path)
    g = torch.Generator().manual_seed(0)
    obs = 0.3 * torch.randn((5, policy.window, policy.obs_size), generator=g)
    env_state = torch.randn((5, CRITIC_STATE_SIZE), generator=g)
    offset = 0.1 * torch.randn((5, 1), generator=g)
    actions = 0.5 * torch.randn((5, 1), generator=g)
    with torch.no_grad():
        state = policy.critic_input(env_state, offset)
        _, logprob, entropy, value = policy.get_action_and_value(
            obs, actions, state=state, noise_offset=offset)
        return _digest([policy(obs), policy.action_mean(obs), logprob, entropy, value])


def compute_reference(extra_checkpoints: list[str] = ()) -> dict[str, Any]:
    return {
        "first_iteration": {k: first_iteration(k) for k in [*CONFIGS, *EXTRA]},
        "resumed": {p: resumed_iteration(ROOT / p) for p in [*RESUME, *extra_checkpoints]},
        "policy_outputs": {p: policy_outputs(ROOT / p) for p in
                           [*CHECKPOINTS, *extra_checkpoints]},
    }


def _reference() -> dict[str, Any]:
    return json.loads(REFERENCE.read_text())


@pytest.mark.slow
@pytest.mark.parametrize("key", [*CONFIGS, *EXTRA])
def test_first_iteration_is_unchanged(key):
    assert first_iteration(key) == _reference()["first_iteration"][key]


@pytest.mark.slow
@pytest.mark.parametrize("path", RESUME)
def test_old_checkpoint_resumes_unchanged(path):
    assert resumed_iteration(ROOT / path) == _reference()["resumed"][path]


@pytest.mark.parametrize("path", CHECKPOINTS)
def test_checkpoint_policy_is_unchanged(path):
    assert policy_outputs(ROOT / path) == _reference()["policy_outputs"][path]


def test_reference_covers_every_config_and_checkpoint():
    ref = _reference()
    assert set(ref["first_iteration"]) == {*CONFIGS, *EXTRA}
    assert set(CHECKPOINTS) <= set(ref["policy_outputs"]) and len(CHECKPOINTS) >= 6


if __name__ == "__main__":
    # python tests/test_rl_variant_reference.py [OUT.json [EXTRA_CHECKPOINT ...]]
    torch.set_num_threads(1)
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else REFERENCE
    target.write_text(json.dumps(compute_reference(sys.argv[2:]), indent=1, sort_keys=True)
                      + "\n")
    print(f"wrote {target}")
