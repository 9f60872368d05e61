"""Tests of expert pretraining and transfer on the linear plant."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gustctrl.controllers import P
from gustctrl.envs.single import GustLiftEnv
from gustctrl.rl import TrainConfig, load_checkpoint, load_policy, pretrain, train
from gustctrl.rl.ppo import Trainer
from gustctrl.rl.pretrain import (
    collect_dagger_data,
    collect_expert_data,
    evaluate_controller,
    evaluate_policy,
)

# every test here pretrains or trains a policy (a shared fixture): the whole module is slow
pytestmark = pytest.mark.slow

torch.set_num_threads(1)

# Kp = 20 is a well-damped gain on the classical linear mid-chord plant.
PRETRAIN = {
    "seed": 2,
    "env": {"plant": "linear", "pivot": "mid", "n_gusts": 1},
    "ppo": {"num_envs": 4, "iterations": 1, "update_epochs": 1},
    "pretrain": {"expert": "p:kp=20", "episodes": 16, "epochs": 30, "learning_rate": 3e-3},
}


@pytest.fixture(scope="module")
def pretrained(tmp_path_factory):
    out = tmp_path_factory.mktemp("pretrain")
    cfg = TrainConfig.from_dict(PRETRAIN)
    policy, report = pretrain(cfg, out, eval_episodes=16)
    return cfg, out, policy, report


def test_pretraining_reproduces_the_p_controllers_reward(pretrained):
    cfg, _, policy, report = pretrained
    # The report compares both on 16 episodes the expert data did not contain.
    assert report.policy_mean_reward == pytest.approx(report.expert_mean_reward, rel=0.05)
    env = cfg.env.make()
    seeds = list(range(900, 908))
    p_rewards = evaluate_controller(P(20), env, seeds)
    from gustctrl.rl.pretrain import evaluate_policy

    assert evaluate_policy(policy, env, seeds).mean() == pytest.approx(p_rewards.mean(), rel=0.05)
    assert report.imitation_mse < 1e-3 and report.samples == 16 * 100
    assert report.value_mse is not None


def test_pretrained_file_and_report(pretrained):
    _, out, policy, report = pretrained
    state = load_checkpoint(out / "pretrained.pt")
    assert state["pretrain_report"]["imitation_mse"] == report.imitation_mse
    assert state["plant_meta"]["window"] == 20
    x = torch.randn(4, 20, 12)
    torch.testing.assert_close(load_policy(state)(x), policy(x))
    assert (out / "pretrain_report.json").is_file()


def test_expert_data_are_saturated_normalised_actions():
    env = GustLiftEnv(plant="linear", n_gusts=1, episode_steps=30)
    data = collect_expert_data(env, P(200.0), [0, 1], gamma=1.0)
    assert data.obs.shape == (60, 20, 12) and data.actions.shape == (60, 1)
    assert np.abs(data.actions).max() == pytest.approx(1.0)       # saturated at +-10
    cl = data.obs[:, -1, -2]
    np.testing.assert_allclose(data.actions[:, 0], np.clip(20.0 * cl, -1, 1), rtol=1e-5,
                               atol=1e-6)
    # Returns are rewards-to-go within each episode (gamma = 1: the episode total at its start).
    np.testing.assert_allclose(data.returns[[0, 30]], data.episode_rewards, rtol=1e-5)
    assert np.all(-np.diff(data.returns[:30]) <= 1 + 1e-5)      # each step's reward is <= 1



def test_expert_episodes_on_a_vector_env_are_the_single_env_episodes():
    from gustctrl.controllers import PID
    from gustctrl.envs.vector import GustLiftVectorEnv
    from gustctrl.rl.pretrain import evaluate_policy

    single = GustLiftEnv(plant="linear", n_gusts=1, episode_steps=30)
    vec = GustLiftVectorEnv(3, plant="linear", n_gusts=1, episode_steps=30)
    expert = PID(20.0, 50.0, 0.5)  # stateful: each episode needs its own copy
    seeds = [4, 11, 12, 30, 31]    # two chunks on 3 plates, the second padded
    a = collect_expert_data(single, expert, seeds)
    b = collect_expert_data(vec, expert, seeds, progress=True)
    for name in ("obs", "actions", "returns", "episode_rewards", "episode_cut"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_array_equal(evaluate_controller(expert, single, seeds),
                                  evaluate_controller(expert, vec, seeds))
    from gustctrl.rl.config import NetworkConfig
    from gustctrl.rl.networks import ActorCritic

    torch.manual_seed(0)
    policy = ActorCritic(20, single.plant.observation_size, NetworkConfig(), -10.0, 10.0)
    np.testing.assert_array_equal(evaluate_policy(policy, single, seeds),
                                  evaluate_policy(policy, vec, seeds))


def test_ppo_continues_from_pretraining_and_transfer_keeps_what_is_asked(tmp_path, pretrained):
    cfg, out, _, _ = pretrained
    # PPO from the pretrained file: its first rollout acts with the pretrained policy.
    run = train(cfg, tmp_path / "ppo", from_checkpoint=out / "pretrained.pt", iterations=1)
    assert run.extra["init"].endswith("pretrained.pt")
    source = load_checkpoint(tmp_path / "ppo" / "checkpoint.pt")

    three = cfg.override(**{"env.n_gusts": 3, "init.keep_value_head": False,
                            "init.keep_optimizer": False})
    new_policy, opt = Trainer.initial_policy(three, tmp_path / "ppo" / "checkpoint.pt")
    old = load_policy(source)
    x = torch.randn(5, 20, 12)
    torch.testing.assert_close(new_policy.action_mean(x), old.action_mean(x))
    assert not torch.allclose(new_policy.get_value(x), old.get_value(x))
    assert opt is None

    keep = cfg.override(**{"init.keep_optimizer": True})
    kept, opt = Trainer.initial_policy(keep, tmp_path / "ppo" / "checkpoint.pt")
    torch.testing.assert_close(kept.get_value(x), old.get_value(x))
    assert opt["state"]
    with pytest.raises(ValueError, match="no optimiser state"):
        Trainer.initial_policy(keep, out / "pretrained.pt")

    transfer = train(three, tmp_path / "three", from_checkpoint=tmp_path / "ppo" / "checkpoint.pt",
                     iterations=1)
    assert transfer.config.env.n_gusts == 3 and len(transfer.curve) == 1
    assert load_checkpoint(tmp_path / "three" / "checkpoint.pt")["extra"]["init"].endswith(
        "checkpoint.pt")


def test_transfer_refuses_an_incompatible_policy(tmp_path, pretrained):
    cfg, out, _, _ = pretrained
    other = cfg.override(**{"env.window": 10})
    with pytest.raises(ValueError, match="windows of shape"):
        train(other, tmp_path / "w", from_checkpoint=out / "pretrained.pt", iterations=1)


def test_expert_data_carries_critic_states_for_an_asymmetric_critic():
    from gustctrl.envs.task import CRITIC_STATE_SIZE
    from gustctrl.rl.config import NetworkConfig, PretrainConfig
    from gustctrl.rl.networks import ActorCritic
    from gustctrl.rl.pretrain import pretrain_policy

    env = GustLiftEnv(plant="linear", n_gusts=2, episode_steps=30)
    data = collect_expert_data(env, P(20), [1, 2, 3])
    assert data.critic_states.shape == (90, CRITIC_STATE_SIZE)
    np.testing.assert_allclose(data.critic_states[:30, 0], np.arange(30) / 30, atol=1e-6)
    torch.manual_seed(0)
    policy = ActorCritic(20, 12, NetworkConfig(), variants={"critic": {"state": True}})
    report = pretrain_policy(policy, data, PretrainConfig(expert="p:kp=20", epochs=3))
    assert report.value_mse is not None and np.isfinite(report.value_mse)


class _LiftLabel:
    """A stateless 'expert' whose action is a known function of the lift: alpha_ddot = 40 C_L."""

    def reset(self) -> None:
        pass

    def __call__(self, m) -> float:
        return 40.0 * m.cl


def test_dagger_data_are_the_policy_driven_episodes_labelled_by_the_expert(pretrained):
    policy = pretrained[2]
    env = GustLiftEnv(plant="linear", pivot="mid", n_gusts=1)
    seeds = [31, 32]
    data = collect_dagger_data(env, _LiftLabel(), policy, seeds, progress=False)
    # the policy drove: the episode rewards are the deterministic policy's
    np.testing.assert_allclose(data.episode_rewards, evaluate_policy(policy, env, seeds))
    # the expert labelled: each label is its (normalised, saturated) action on the lift of
    # the newest observation (column n_sensors of the window's last row)
    cl = data.obs[:, -1, env.plant.n_sensors].astype(float)
    np.testing.assert_allclose(data.actions[:, 0], np.clip(40.0 * cl / 10.0, -1, 1), atol=1e-5)
    with torch.no_grad():
        driven = torch.clamp(policy.action_mean(torch.as_tensor(data.obs)), -1, 1).numpy()
    assert np.abs(driven[:, 0] - data.actions[:, 0]).max() > 0.05  # labels are not the driver's


def test_dagger_rounds_add_policy_driven_data_and_refit(tmp_path):
    cfg = TrainConfig.from_dict({**PRETRAIN, "pretrain": {
        **PRETRAIN["pretrain"], "expert": "pid:kp=20,ki=400,kd=0.5", "episodes": 2,
        "epochs": 3, "dagger_rounds": 2}})
    _, report = pretrain(cfg, tmp_path, eval_episodes=2)
    _, plain = pretrain(cfg.override(**{"pretrain.dagger_rounds": 0}), None, eval_episodes=0)
    assert (report.dagger_rounds, plain.dagger_rounds) == (2, 0)
    # the expert's episodes, then two rounds of policy-driven ones (which a poor early
    # policy may end at the pitch limit, so shorter than 100 steps)
    assert plain.samples == 2 * 100
    assert 2 * 100 + 2 * 2 < report.samples <= 3 * 2 * 100
    with pytest.raises(ValueError, match=r"pretrain\.dagger_rounds"):
        TrainConfig.from_dict({**PRETRAIN, "pretrain": {**PRETRAIN["pretrain"],
                                                        "dagger_rounds": -1}})


def test_saturation_loss_only_counts_a_mean_short_of_the_experts_limit():
    from gustctrl.rl.pretrain import _imitation_loss

    mean = torch.tensor([[1.5], [0.8], [1.5], [-1.3], [-0.9]])
    target = torch.tensor([[1.0], [1.0], [0.5], [-1.0], [-1.0]])
    per_row = [0.0, 0.04, 1.0, 0.0, 0.01]
    assert float(_imitation_loss(mean, target, "saturation")) == pytest.approx(np.mean(per_row))
    plain = [0.25, 0.04, 1.0, 0.09, 0.01]
    assert float(_imitation_loss(mean, target, "mse")) == pytest.approx(np.mean(plain))
    with pytest.raises(ValueError, match=r"pretrain\.loss"):
        TrainConfig.from_dict({**PRETRAIN, "pretrain": {**PRETRAIN["pretrain"], "loss": "l1"}})
