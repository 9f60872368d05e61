"""Residual policies (the ``residual`` variant, `gustctrl.rl.variants.residual`): a fixed
base law under the network's output, the P law of ``kp`` or the PID of ``pid`` (its
velocity form on the observation window), in torch and ONNX."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gustctrl.controllers import P, controller_from_spec
from gustctrl.deploy.export import export_checkpoint
from gustctrl.deploy.runtime import OnnxController
from gustctrl.gusts import sample_gusts
from gustctrl.plant.linear import LinearPlant
from gustctrl.rl import PolicyController, TrainConfig, load_checkpoint, load_policy, train
from gustctrl.rl.checkpoint import save_checkpoint
from gustctrl.rl.networks import ActorCritic
from gustctrl.rl.ppo import Trainer, policy_state
from gustctrl.rl.variants import Residual
from gustctrl.sim import simulate

torch.set_num_threads(1)

KP = 20.0
# Extras move nothing before C_L, but they make the observation longer than the paper's,
# so a wrong column (the default obs_size - 2) would read alpha_dot instead of C_L.
CFG = {"seed": 3, "env": {"plant": "linear", "pivot": "mid", "n_gusts": 1,
                          "observation_extras": ["alpha_dot", "action"]},
       "variants": {"residual": {"kp": KP}},
       "ppo": {"num_envs": 2, "iterations": 1, "update_epochs": 1}}


# The quarter-chord PID of controllers/baselines.json (kt = 1/dt).
PID_SPEC = ("pid:kp=5.425375041170585,ki=285.46830835943086,kd=0.04611685804459731,tf=0.03,"
            "kt=33.333333333333336")
PID_CFG = {**CFG, "env": {**CFG["env"], "pivot": "quarter"},
           "variants": {"residual": {"pid": PID_SPEC}}}


def _trained(tmp_path_factory, cfg_dict, name):
    out = tmp_path_factory.mktemp(name)
    cfg = TrainConfig.from_dict(cfg_dict)
    return out, cfg, train(cfg, out)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return _trained(tmp_path_factory, CFG, "residual")


@pytest.fixture(scope="module")
def run_pid(tmp_path_factory):
    return _trained(tmp_path_factory, PID_CFG, "residual_pid")


def _save_zeroed(trainer, cfg, path):
    with torch.no_grad():
        trainer.policy.actor_mean[-1].weight.zero_()
        trainer.policy.actor_mean[-1].bias.zero_()
    save_checkpoint(path, policy_state(trainer.policy, trainer.plant_meta, cfg))
    return path


def test_zero_correction_is_the_p_law_in_torch_and_onnx(run, tmp_path):
    _, cfg, trainer = run
    assert trainer.policy.cl_index == 10        # after the 10 pressure taps
    path = _save_zeroed(trainer, cfg, tmp_path / "zeroed.pt")
    gusts = sample_gusts(1, np.random.default_rng(11))
    want = simulate(LinearPlant(pivot="mid"), P(KP), gusts)
    got = simulate(LinearPlant(pivot="mid"), PolicyController.from_checkpoint(path), gusts)
    np.testing.assert_allclose(got.applied, want.applied, atol=2e-4)
    assert np.abs(want.applied).max() > 1.0      # the law does act on this gust
    onnx = export_checkpoint(path, tmp_path / "zeroed.onnx")
    deployed = simulate(LinearPlant(pivot="mid"), OnnxController(onnx), gusts)
    np.testing.assert_allclose(deployed.applied, want.applied, atol=2e-4)


def test_fresh_residual_policy_is_its_p_law():
    cfg = TrainConfig.from_dict(CFG)
    policy = ActorCritic(4, 14, cfg.network, cl_index=10, variants=cfg.variants)
    obs = torch.randn(64, 4, 14) * 0.1
    p_law = torch.clamp(KP * obs[:, -1, 10:11], -10, 10)
    with torch.no_grad():
        torch.testing.assert_close(policy(obs), p_law, rtol=1e-6, atol=1e-5)
    assert (p_law.abs() > 1.0).any()             # the law does act on these windows
    # a policy without a base law keeps CleanRL's small random output layer
    plain = ActorCritic(4, 14, cl_index=10)
    assert plain.actor_mean[-1].weight.abs().max() > 0


def test_the_zero_output_layer_learns(run):
    """One PPO iteration from the zero layer moves it (its gradient is not zero)."""
    out, _, _ = run
    # the run's checkpoint, written before any test zeroes the trainer's policy in place
    trained = load_policy(load_checkpoint(out / "checkpoint.pt"))
    assert trained.actor_mean[-1].weight.abs().max() > 0


def test_spec_round_trip_and_old_specs():
    cfg = TrainConfig.from_dict(CFG)
    policy = ActorCritic(4, 14, cfg.network, cl_index=10, variants=cfg.variants)
    again = ActorCritic.from_spec(policy.spec())
    assert again.cl_index == 10 and again.variants.get("residual").kp == KP
    old = {k: v for k, v in ActorCritic(4, 12).spec().items()
           if k not in ("cl_index", "variants")}
    assert ActorCritic.from_spec(old).cl_index == 10 and not old.get("variants")
    # a spec saved before the variants: the gain was a flat key of the network config
    flat = {k: v for k, v in policy.spec().items() if k != "variants"}
    flat["config"] = {**flat["config"], "residual_kp": KP, "residual_pid": ""}
    legacy = ActorCritic.from_spec(flat)
    legacy.load_state_dict(policy.state_dict())
    obs = torch.randn(8, 4, 14)
    with torch.no_grad():
        torch.testing.assert_close(legacy(obs), policy(obs), rtol=0, atol=0)
    with pytest.raises(ValueError, match="cl_index"):
        ActorCritic(4, 12, cl_index=12)


def test_transfer_keeps_the_base_law(run):
    out = run[0]
    plain = TrainConfig.from_dict({**CFG, "variants": {}})
    with pytest.raises(ValueError, match=r"variants\.residual is none but the policy .* "
                                         r"was trained with \{'kp': 20\.0"):
        Trainer.initial_policy(plain, out / "checkpoint.pt")


def test_bad_residual_gain_is_refused():
    with pytest.raises(ValueError, match=r"variants\.residual\.kp must lie in"):
        TrainConfig.from_dict({**CFG, "variants": {"residual": {"kp": -1}}}).validate()
    with pytest.raises(ValueError, match=r"variants\.residual needs a base law"):
        TrainConfig.from_dict({**CFG, "variants": {"residual": {}}}).validate()
    with pytest.raises(ValueError, match=r"variants\.residual: unknown key\(s\) \['gain'\]"):
        TrainConfig.from_dict({**CFG, "variants": {"residual": {"gain": 2}}}).validate()


def test_zero_correction_is_the_pid_in_torch_and_onnx(run_pid, tmp_path):
    out, cfg, trainer = run_pid
    # the run's checkpoint, before the policy is zeroed in place: one iteration moved the
    # zero-initialised output layer, so its gradient is not zero
    trained = load_policy(load_checkpoint(out / "checkpoint.pt"))
    assert trained.actor_mean[-1].weight.abs().max() > 0
    assert (trainer.policy.cl_index, trainer.policy.action_index) == (10, 13)
    with torch.no_grad():
        trainer.policy.actor_mean[-1].weight.zero_()
        trainer.policy.actor_mean[-1].bias.zero_()
    path = tmp_path / "zeroed.pt"
    save_checkpoint(path, policy_state(trainer.policy, trainer.plant_meta, cfg))
    gusts = sample_gusts(1, np.random.default_rng(11))
    want = simulate(LinearPlant(pivot="quarter"), controller_from_spec(PID_SPEC), gusts)
    got = simulate(LinearPlant(pivot="quarter"), PolicyController.from_checkpoint(path), gusts)
    assert np.abs(want.applied).max() > 0.3      # the PID does act on this gust (0.68)
    np.testing.assert_allclose(got.applied, want.applied, atol=2e-4)
    onnx = export_checkpoint(path, tmp_path / "zeroed.onnx")
    deployed = simulate(LinearPlant(pivot="quarter"), OnnxController(onnx), gusts)
    np.testing.assert_allclose(deployed.applied, want.applied, atol=2e-4)


def test_fresh_policy_is_the_velocity_form_on_random_windows():
    cfg = TrainConfig.from_dict(PID_CFG)
    policy = ActorCritic(20, 14, cfg.network, cl_index=10, action_index=13,
                         variants=cfg.variants)
    obs = torch.randn(64, 20, 14, dtype=torch.float64) * 0.1
    obs[:, :, 13] = torch.randn(64, 20, dtype=torch.float64) * 8
    w = torch.as_tensor(Residual(pid=PID_SPEC).base_pid().window_weights(20))
    law = torch.clamp(obs[:, -1, 13] + obs[:, :, 10] @ w, -10, 10).unsqueeze(-1)
    with torch.no_grad():
        torch.testing.assert_close(policy(obs.float()).double(), law, rtol=0, atol=2e-5)
    assert (law.abs() > 1.0).any() and (law.abs() == 10).any()   # acts, and saturates


def test_pid_spec_round_trip_and_bad_setups(run_pid):
    cfg = TrainConfig.from_dict(PID_CFG)
    policy = ActorCritic(20, 14, cfg.network, cl_index=10, action_index=13,
                         variants=cfg.variants)
    again = ActorCritic.from_spec(policy.spec())
    assert again.action_index == 13 and again.variants.get("residual").pid == PID_SPEC
    torch.testing.assert_close(again.pid_weights, policy.pid_weights)
    assert "pid_weights" not in policy.state_dict()     # rebuilt from the config
    # the applied action must be in the observation
    no_action = {**PID_CFG, "env": {**PID_CFG["env"], "observation_extras": ["alpha_dot"]}}
    with pytest.raises(ValueError, match="observation_extras"):
        train(TrainConfig.from_dict(no_action), run_pid[0] / "no_action")
    # a PID that is not a function of the window, or two base laws
    for residual, match in (({"pid": "pid:kp=5,ki=285,kt=10"}, "kt = 1/dt"),
                            ({"pid": "p:kp=2"}, "not a pid"),
                            ({"pid": PID_SPEC, "kp": 2.0}, "set one")):
        variants = {"residual": residual}
        with pytest.raises(ValueError, match=r"variants\.residual\.(pid|kp)"):
            TrainConfig.from_dict({**PID_CFG, "variants": variants}).validate()
        with pytest.raises(ValueError, match=match):
            TrainConfig.from_dict({**PID_CFG, "variants": variants}).validate()
    # a transfer keeps the base law
    with pytest.raises(ValueError, match=r"variants\.residual is none .*'pid': 'pid:kp=5\.4"):
        Trainer.initial_policy(TrainConfig.from_dict({**PID_CFG, "variants": {}}),
                               run_pid[0] / "checkpoint.pt")
