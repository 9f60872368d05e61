"""Tests of the gymnasium environment `gustctrl.envs.single.GustLiftEnv` on the linear plant."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from gustctrl.envs import ENV_ID
from gustctrl.envs.single import GustLiftEnv
from gustctrl.envs.task import default_episode_steps
from gustctrl.gusts import Gust, GustSequence, sample_gusts
from gustctrl.plant.linear import LinearPlant
from gustctrl.plant.observation import ObservationWindow
from gustctrl.reward import RewardConfig, episode_rewards, step_reward


def _zero():
    return np.zeros(1, dtype=np.float32)


@pytest.mark.parametrize("pivot", ["mid", "quarter"])
def test_check_env_passes(pivot):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # The observation space is unbounded on purpose (pressure coefficients have no bound).
        warnings.filterwarnings("ignore", message=".*Box observation space (min|max)imum value")
        check_env(gym.make(ENV_ID, pivot=pivot, n_gusts=1, plant="linear").unwrapped)


def test_registered_and_made_through_gymnasium():
    env = gym.make(ENV_ID, pivot="quarter", n_gusts=3, plant="linear")
    assert env.spec.id == "gustctrl/GustLift-v0"
    obs, info = env.reset(seed=3)
    assert obs.shape == (20, 12) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    assert env.unwrapped.episode_steps == 100 and len(info["gusts"]) == 3
    assert gym.make(ENV_ID, n_gusts=8, plant="linear").unwrapped.episode_steps == 200
    assert default_episode_steps(1) == 100 and default_episode_steps(8) == 200
    assert env.unwrapped.plant.pivot == -0.25


def test_reset_pads_window_and_steps_shift_it():
    env = GustLiftEnv(plant="linear", window=6)
    obs, _ = env.reset(seed=0)
    first = env.measurement.observation()
    np.testing.assert_allclose(obs, np.tile(first, (6, 1)).astype(np.float32))
    prev = obs
    for _ in range(3):
        obs, *_ = env.step(np.array([0.3], dtype=np.float32))
        np.testing.assert_array_equal(obs[:-1], prev[1:])
        np.testing.assert_allclose(obs[-1], env.measurement.observation().astype(np.float32))
        assert obs[-1, -2] == np.float32(env.measurement.cl)     # C_L then alpha, last
        assert obs[-1, -1] == np.float32(env.measurement.alpha)
        prev = obs


def test_reward_terminated_truncated_and_info():
    env = GustLiftEnv(plant="linear", episode_steps=100)
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    cl, applied, rewards = [], [], []
    terminated = truncated = False
    while not (terminated or truncated):
        a = rng.uniform(-1.5, 1.5, size=1).astype(np.float32)
        _, r, terminated, truncated, info = env.step(a)
        assert info["commanded_action"] == pytest.approx(10 * float(np.clip(a[0], -1, 1)))
        assert set(info) >= {"t", "cdp", "cl", "cd", "alpha", "alpha_dot", "action", "step"}
        cl.append(info["cl"])
        applied.append(info["action"])
        rewards.append(r)
    expected = episode_rewards(np.array(cl), np.array(applied), cut=terminated)
    np.testing.assert_allclose(rewards, expected, rtol=1e-12, atol=1e-12)
    assert terminated != truncated
    with pytest.raises(RuntimeError, match="reset"):
        env.step(_zero())


def test_pitch_limit_terminates_with_penalty():
    env = GustLiftEnv(plant="linear", n_gusts=0)
    env.reset(seed=0)
    prev, k = 0.0, 0
    while True:
        _, r, terminated, truncated, info = env.step(np.array([1.0], dtype=np.float32))
        k += 1
        if terminated:
            break
        assert not truncated
        prev = info["action"]
    assert abs(info["alpha"]) > math.pi / 4 and k < 100
    assert r == pytest.approx(step_reward(info["cl"], info["action"], prev, True))
    assert r < -99


def test_time_limit_truncates():
    env = GustLiftEnv(plant="linear", n_gusts=1, episode_steps=7)
    env.reset(seed=0)
    flags = [env.step(_zero())[2:4] for _ in range(7)]
    assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])


def test_seeding_draws_gusts_from_np_random_only():
    env = GustLiftEnv(plant="linear", n_gusts=2)
    _, info_a = env.reset(seed=42)
    obs_a = [env.step(_zero())[0] for _ in range(5)]
    _, info_b = env.reset(seed=42)
    obs_b = [env.step(_zero())[0] for _ in range(5)]
    assert info_a["gusts"] == info_b["gusts"]
    np.testing.assert_array_equal(obs_a, obs_b)
    # gymnasium seeds np_random as default_rng(seed); the gusts are Table I draws from it.
    assert info_a["gusts"] == sample_gusts(2, np.random.default_rng(42)).to_list()
    _, info_c = env.reset(seed=43)
    assert info_c["gusts"] != info_a["gusts"]
    _, info_d = env.reset()          # no seed: continues the stream, new gusts
    assert info_d["gusts"] not in (info_a["gusts"], info_c["gusts"])


def test_reset_with_given_gusts_and_reward_config():
    gusts = GustSequence((Gust(Dy=0.5, y0=0.1, t0=0.5),))
    env = GustLiftEnv(plant="linear", reward={"cl_scale": 0.6}, cl_ref=0.1)
    _, info = env.reset(seed=0, options={"gusts": gusts.to_list()})
    assert info["gusts"] == gusts.to_list()
    _, r, *_, info = env.step(_zero())
    cfg = RewardConfig(cl_ref=0.1, cl_scale=0.6)
    assert r == pytest.approx(step_reward(info["cl"], info["action"], 0.0, False, cfg))
    with pytest.raises(ValueError, match="unknown key"):
        env.reset(options={"gust": []})


def test_bad_arguments_are_refused_clearly():
    with pytest.raises(ValueError, match="pivot"):
        GustLiftEnv(plant="linear", pivot="tail")
    with pytest.raises(ValueError, match="n_gusts"):
        GustLiftEnv(plant="linear", n_gusts=-1)
    with pytest.raises(ValueError, match="window"):
        GustLiftEnv(plant="linear", window=0)
    with pytest.raises(ValueError, match="episode_steps"):
        GustLiftEnv(plant="linear", episode_steps=0)
    with pytest.raises(ValueError, match="cl_scale"):
        GustLiftEnv(plant="linear", reward={"cl_scale": 0.0})
    with pytest.raises(ValueError, match="unknown key"):
        GustLiftEnv(plant="linear", reward={"scale": 1.0})
    with pytest.raises(ValueError, match="plant kind"):
        GustLiftEnv(plant="cfd")


def test_bad_action_leaves_state_unchanged():
    env = GustLiftEnv(plant="linear")
    env.reset(seed=5)
    env.step(np.array([0.2], dtype=np.float32))
    snap = env.plant.snapshot()
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan], dtype=np.float32))
    with pytest.raises(ValueError, match="one value"):
        env.step(np.zeros(2, dtype=np.float32))
    after_bad = env.step(np.array([0.4], dtype=np.float32))[0]
    env.plant.restore(snap)
    m = env.plant.step(env.to_physical(np.float32(0.4)))[0]
    np.testing.assert_array_equal(after_bad[-1], m.observation().astype(np.float32))


def test_factory_callable_and_pivot_check():
    env = GustLiftEnv(plant=lambda pivot, **kw: LinearPlant(pivot=pivot, **kw), pivot="quarter")
    assert env.plant.pivot == -0.25
    with pytest.raises(ValueError, match="pivot"):
        GustLiftEnv(plant=lambda pivot, **kw: LinearPlant(pivot="mid"), pivot="quarter")
    env = GustLiftEnv(plant="linear", sensor_positions=[-0.3, 0.0, 0.3], window=4)
    assert env.observation_space.shape == (4, 5)


def test_observation_window_unit():
    w = ObservationWindow(3, 2)
    np.testing.assert_array_equal(w.push([1, 2]), [[1, 2]] * 3)   # first push pads
    np.testing.assert_array_equal(w.push([3, 4]), [[1, 2], [1, 2], [3, 4]])
    with pytest.raises(ValueError, match="expects 2"):
        w.push([1, 2, 3])
    w.clear()
    np.testing.assert_array_equal(w.push([5, 6]), [[5, 6]] * 3)


def _run_vector(envs, steps):
    obs, _ = envs.reset(seed=[11, 12, 13])
    out = [obs]
    rewards, dones = [], []
    for _ in range(steps):
        obs, r, term, trunc, _ = envs.step(np.zeros((3, 1), dtype=np.float32))
        out.append(obs)
        rewards.append(r)
        dones.append(term | trunc)
    envs.close()
    return np.array(out), np.array(rewards), np.array(dones)


def test_sync_and_async_vector_envs_agree_and_autoreset_next_step():
    def make():
        return GustLiftEnv(plant="linear", n_gusts=1, episode_steps=4, window=3)

    mode = gym.vector.AutoresetMode.NEXT_STEP
    sync = _run_vector(gym.vector.SyncVectorEnv([make] * 3, autoreset_mode=mode), 10)
    asyn = _run_vector(gym.vector.AsyncVectorEnv([make] * 3, autoreset_mode=mode), 10)
    for a, b in zip(sync, asyn, strict=True):
        np.testing.assert_array_equal(a, b)
    obs, rewards, dones = sync
    assert dones[3].all() and dones[8].all() and not dones[4].any()
    # Step 5 (index 4) is the autoreset step: reward 0, and a freshly padded window.
    assert (rewards[4] == 0).all() and (rewards[:4] != 0).all()
    fresh = obs[5]
    assert np.all(fresh == fresh[:, :1, :])
    # Each env has its own seed, so its own gusts.
    assert not np.allclose(obs[3][0], obs[3][1])


def test_critic_state_describes_progress_and_gusts():
    from gustctrl.envs.task import CRITIC_GUST_SLOTS, CRITIC_STATE_SIZE, critic_state

    g = GustSequence((Gust(Dy=0.5, y0=0.25, sigma_x=0.1, sigma_y=0.1, t0=0.5),
                      Gust(Dy=-1.0, y0=-0.125, sigma_x=0.05, sigma_y=0.05, t0=1.0)))
    s = critic_state(g, 10, 100, 0.03)               # t = 0.3: 1 spread before the first
    assert s.shape == (CRITIC_STATE_SIZE,) == (1 + 5 * CRITIC_GUST_SLOTS,)
    assert s.dtype == np.float32
    np.testing.assert_allclose(s[:11], [0.1, 1, 0.5, 1, 1, -0.2, 1, -1, -0.5, -1, -0.7],
                               atol=1e-6)
    assert not s[11:].any()                          # empty slots
    assert critic_state(g, 100, 100, 0.03)[5] == 1.0  # long after: saturated
    assert not critic_state(GustSequence(()), 0, 5, 0.03).any()


def test_env_infos_carry_the_critic_state():
    from gustctrl.envs.task import critic_state

    env = GustLiftEnv(plant="linear", n_gusts=3, episode_steps=12)
    _, info = env.reset(seed=4)
    np.testing.assert_array_equal(info["critic_state"], critic_state(env.gusts, 0, 12, 0.03))
    for _ in range(3):
        *_, info = env.step(np.zeros(1, dtype=np.float32))
    np.testing.assert_array_equal(info["critic_state"], critic_state(env.gusts, 3, 12, 0.03))
    assert info["critic_state"][0] == pytest.approx(0.25)


def test_a_single_env_is_a_vector_of_one():
    from gustctrl.envs.vector import GustLiftVectorEnv, OneSlotVectorEnv, as_vector_env

    vec = GustLiftVectorEnv(2, plant="linear", episode_steps=3)
    assert as_vector_env(vec) is vec
    one = as_vector_env(GustLiftEnv(plant="linear", episode_steps=3))
    twin = GustLiftEnv(plant="linear", episode_steps=3)
    assert isinstance(one, OneSlotVectorEnv) and one.num_envs == 1
    obs, info = one.reset(seed=[4])
    want, want_info = twin.reset(seed=4)
    assert obs.shape == (1, *want.shape) and np.array_equal(obs[0], want)
    assert np.array_equal(info["critic_state"][0], want_info["critic_state"])
    for _ in range(3):
        obs, r, term, trunc, info = one.step(np.array([[0.3]], dtype=np.float32))
        w, wr, wterm, wtrunc, _ = twin.step(np.array([0.3], dtype=np.float32))
        assert np.array_equal(obs[0], w) and r.tolist() == [wr]
        assert (term[0], trunc[0]) == (wterm, wtrunc)
    assert trunc[0] and one.measurements[0] is one.env.measurement
    # gymnasium's reset_mask: a vector of one restarts its one slot, or refuses
    obs, _ = one.reset(seed=[5], options={"reset_mask": np.array([True])})
    assert np.array_equal(obs[0], twin.reset(seed=5)[0])
    with pytest.raises(ValueError, match="reset_mask"):
        one.reset(options={"reset_mask": np.array([False])})
