"""Tests of the model-based refinement (gustctrl.rl.refine): the surrogate is exact on the
fitted linear plant for any change of the policy, a round ascends the surrogate, a run
resumed after a kill ends bit for bit where an uninterrupted one does, and bad
configurations are refused by name."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from gustctrl.cli import main
from gustctrl.evaluation import parse_cases
from gustctrl.reward import RewardConfig
from gustctrl.rl import TrainConfig, load_checkpoint, load_policy, train
from gustctrl.rl.refine import (
    REFINE_DIR,
    Refiner,
    closed_loop_data,
    observation_sensitivity,
    refine,
    surrogate_return,
)
from gustctrl.rl.rollout import make_vector_env

torch.set_num_threads(1)

PID = ("pid:kp=5.691976501156603,ki=299.4961437092137,kd=0.04291505871182617,tf=0.03,"
       "kt=33.333333333333336,cl_ref=0.0,dt_control=0.03,bumpless=True")
SMALL = {
    "name": "refine-small", "seed": 2,
    "env": {"plant": "linear", "plant_kwargs": {"model": "fitted"}, "pivot": "quarter",
            "n_gusts": 1, "episode_steps": 40, "window": 6,
            "observation_extras": ["alpha_dot", "action"]},
    "network": {"d_model": 16, "n_layers": 1, "n_heads": 2},
    "ppo": {"num_envs": 3, "iterations": 1, "update_epochs": 1, "num_minibatches": 1},
    "variants": {"residual": {"pid": PID}, "critic_warmup": {"iterations": 1}},
    "refine": {"rounds": 2, "cases_per_round": 3, "steps_per_round": 3,
               "learning_rate": 3e-5, "save_every": 1},
}


@pytest.fixture(scope="module")
def start(tmp_path_factory):
    """A one-iteration (critic warm-up) run: the PID with calibrated statistics."""
    cfg = TrainConfig.from_dict({k: v for k, v in SMALL.items() if k != "refine"}
                                | {"variants": {"residual": {"pid": PID}}, "ppo": {
                                    **SMALL["ppo"], "iterations": 2}})
    out = tmp_path_factory.mktemp("start")
    train(cfg, out, iterations=1)
    return out / "checkpoint.pt"


def _perturbed(policy, scale: float = 0.002, seed: int = 0):
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in policy.actor_mean.parameters():
            p.add_(scale * torch.randn(p.shape, generator=gen))
    return policy


def test_the_sensitivity_matches_the_linear_plant_response_to_a_pulse(start):
    meta = load_checkpoint(start)["plant_meta"]
    env = make_vector_env(TrainConfig.from_dict(SMALL).env, 2, "batched")
    gust = [parse_cases("train@3:single-1")[0].gusts] * 2
    obs, _ = env.reset(options={"gusts": gust})
    rows = [obs[:, -1].copy()]
    for k in range(30):
        obs, *_ = env.step(np.array([0.05, 0.05 + (0.1 if k == 4 else 0.0)]))
        rows.append(obs[:, -1].copy())
    y = np.stack(rows, 1)
    response = (y[1, 5:] - y[0, 5:]) / (0.1 * 10.0)      # physical alpha_ddot change of 1
    H = observation_sensitivity(meta, 26)
    assert np.allclose(response, H, atol=1e-9)
    assert H[0, len(meta["sensor_positions"]) + 3] == 1.0  # the applied-action entry


def test_the_surrogate_is_exact_on_the_fitted_linear_plant(start):
    """The data of one policy, the surrogate of another: equal to that other policy's
    real return on the plant the sensitivity comes from."""
    meta = load_checkpoint(start)["plant_meta"]
    base = load_policy(start).eval()
    other = _perturbed(load_policy(start).eval())
    env = make_vector_env(TrainConfig.from_dict(SMALL).env, 3, "batched")
    gusts = [c.gusts for c in parse_cases("train@4:single-3")]
    data = closed_loop_data([base], env, gusts)
    truth = closed_loop_data([other], env, gusts)
    assert not truth["cut"].any()
    assert np.abs(truth["a"] - data["a"]).max() > 1e-3   # the two policies differ
    Y = torch.as_tensor(data["Y"], dtype=torch.float32)
    A = torch.as_tensor(10.0 * data["a"], dtype=torch.float32)
    H = torch.as_tensor(observation_sensitivity(meta, Y.shape[1] - 1), dtype=torch.float32)
    with torch.no_grad():
        value = surrogate_return(other, Y, A, H, len(meta["sensor_positions"]), RewardConfig())
    assert abs(truth["returns"].mean() - data["returns"].mean()) > 0.05
    assert float(value) == pytest.approx(truth["returns"].mean(), abs=2e-3)


def test_a_round_ascends_the_surrogate_and_is_measured_against_the_base_law(start, tmp_path):
    cfg = TrainConfig.from_dict(SMALL)
    refiner = Refiner(cfg, tmp_path, start)
    try:
        row = refiner.run_round()
    finally:
        refiner.close()
    # round 1 starts from a zero correction: the policy is the PID, so the gain is 0
    assert row["difference"] == 0.0 and row["mean_reward"] == row["base_reward"]
    assert row["surrogate_start"] == pytest.approx(row["mean_reward"], abs=1e-3)
    assert row["surrogate_end"] > row["surrogate_start"]
    assert (tmp_path / "policies" / "round_0001.pt").is_file()


def test_a_killed_refinement_resumes_to_the_same_policy(start, tmp_path):
    cfg = TrainConfig.from_dict(SMALL)
    straight = refine(cfg, tmp_path / "a", start)
    refine(cfg, tmp_path / "b", start, rounds=1)              # killed after round 1
    again = refine(cfg, tmp_path / "b", start)
    assert again.round == straight.round == 2
    a, b = straight.policy.state_dict(), again.policy.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert [r["difference"] for r in again.curve] == [r["difference"] for r in straight.curve]


def test_gustctrl_train_runs_ppo_then_the_refinement(tmp_path, capsys):
    path = tmp_path / "cfg.json"
    path.write_text(json.dumps(SMALL))
    assert main(["train", str(path), "--out", str(tmp_path / "run"), "--quiet"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["refine_round"] == 2
    refined = tmp_path / "run" / REFINE_DIR / "checkpoint.pt"
    assert summary["refined_policy"] == str(refined)
    assert (tmp_path / "run" / REFINE_DIR / "learning_curve.png").is_file()
    policy = load_policy(refined)              # a policy checkpoint, as policy:checkpoint=
    assert policy.base_law(torch.zeros(1, policy.window, policy.obs_size)) is not None
    # resuming a finished run changes nothing
    before = refined.read_bytes()
    assert main(["train", str(path), "--out", str(tmp_path / "run"), "--resume",
                 "--quiet"]) == 0
    assert refined.read_bytes() == before


@pytest.mark.parametrize("change, message", [
    ({"variants": {}}, "refine needs the residual variant"),
    ({"refine": {"rounds": 0}}, "refine.rounds"),
    ({"refine": {"learning_rate": -1.0}}, "refine.learning_rate"),
    ({"refine": {"zero_correction": "yes"}}, "refine.zero_correction"),
    ({"refine": {"case_seed": -3}}, "refine.case_seed"),
    ({"refine": {"step": 3}}, "unknown key"),
])
def test_bad_refine_sections_are_refused_by_name(change, message):
    with pytest.raises((ValueError, TypeError), match=message):
        TrainConfig.from_dict({**SMALL, **change})
