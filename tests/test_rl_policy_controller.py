"""Tests of `PolicyController`: a trained policy behind the common controller protocol."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gustctrl.controllers import Controller, controller_from_spec
from gustctrl.envs.single import GustLiftEnv
from gustctrl.gusts import sample_gusts
from gustctrl.plant.linear import LinearPlant
from gustctrl.rl import PolicyController, TrainConfig, train
from gustctrl.rl.checkpoint import save_checkpoint
from gustctrl.rl.ppo import policy_state
from gustctrl.rl.pretrain import _policy_act, run_episode
from gustctrl.sim import simulate

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    cfg = TrainConfig.from_dict({
        "seed": 5, "env": {"plant": "linear", "pivot": "mid", "n_gusts": 1},
        "ppo": {"num_envs": 2, "iterations": 1, "update_epochs": 1, "learning_rate": 1e-3},
    })
    trainer = train(cfg, out)
    with torch.no_grad():   # give the policy a visible, non-trivial response to C_L
        trainer.policy.actor_mean[-1].weight.mul_(3.0)
    path = out / "policy.pt"
    save_checkpoint(path, policy_state(trainer.policy, trainer.plant_meta, cfg))
    return path


def test_protocol_and_spec(checkpoint):
    ctrl = PolicyController.from_checkpoint(checkpoint)
    assert isinstance(ctrl, Controller)
    assert ctrl.dt_control == pytest.approx(0.03)
    assert ctrl.spec() == {"type": "policy", "checkpoint": str(checkpoint)}
    again = controller_from_spec(ctrl.spec())
    assert isinstance(again, PolicyController)


def test_simulate_matches_the_environment_episode(checkpoint):
    ctrl = PolicyController.from_checkpoint(checkpoint)
    gusts = sample_gusts(1, np.random.default_rng(7))
    traj = simulate(LinearPlant(pivot="mid"), ctrl, gusts)
    env = GustLiftEnv(plant="linear", pivot="mid")
    ep = run_episode(env, _policy_act(ctrl.policy), gusts=gusts)
    np.testing.assert_allclose(traj.applied, env.to_physical(0) + 10 * ep["actions"], atol=1e-5)
    np.testing.assert_allclose(traj.rewards, ep["rewards"], rtol=1e-5, atol=1e-4)
    assert np.abs(traj.applied).max() > 0.2 and len(traj.applied) == 100   # acts, no cut
    # reset() clears the window: a second run is identical.
    traj2 = simulate(LinearPlant(pivot="mid"), ctrl, gusts)
    np.testing.assert_array_equal(traj.applied, traj2.applied)


def test_window_padding_on_first_call(checkpoint):
    ctrl = PolicyController.from_checkpoint(checkpoint)
    plant = LinearPlant()
    m0 = plant.reset(sample_gusts(1, np.random.default_rng(0)))
    ctrl.reset()
    a0 = ctrl(m0)
    window = np.tile(m0.observation(), (20, 1)).astype(np.float32)
    assert a0 == pytest.approx(float(ctrl.policy(torch.from_numpy(window)[None])[0, 0]))


def test_check_plant_refuses_another_setup(checkpoint):
    ctrl = PolicyController.from_checkpoint(checkpoint)
    ctrl.check_plant(LinearPlant(pivot="mid"))
    with pytest.raises(ValueError, match="pivot"):
        ctrl.check_plant(LinearPlant(pivot="quarter"))
    with pytest.raises(ValueError, match="dt_control"):
        ctrl.check_plant(LinearPlant(dt_control=0.06))
    with pytest.raises(ValueError, match="observation features"):
        ctrl.check_plant(LinearPlant(sensor_positions=[0.0, 0.1]))
    with pytest.raises(ValueError, match="sensor_positions"):
        ctrl.check_plant(LinearPlant(sensor_positions=np.linspace(-0.4, 0.4, 10)))
    with pytest.raises(ValueError, match="action_limits"):
        ctrl.check_plant(LinearPlant(action_limits=(-5.0, 5.0)))
