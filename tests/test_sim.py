"""Closed-loop simulation: indexing, rewards and norms against hand computations, the cut,
trajectory storage, and runs on the linear plant."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_sim_plants import ToyPlant

from gustctrl.controllers import PID, NoControl, OpenLoop, P
from gustctrl.gusts import Gust, GustSequence, sample_gusts
from gustctrl.reward import RewardConfig
from gustctrl.sim import Trajectory, episode_duration, metrics, replay, simulate

DT = 0.03


def _synthetic() -> Trajectory:
    """Three steps with round numbers, so every metric can be computed by hand."""
    return Trajectory(
        t=np.array([0.0, 0.03, 0.06, 0.09]), cdp=np.zeros((4, 2)),
        cl=np.array([0.0, 0.3, -0.6, 0.15]), cd=np.zeros(4), alpha=np.array([0, 0.1, -0.2, 0]),
        alpha_dot=np.zeros(4), cl_ref=np.zeros(4),
        commanded=np.array([5.0, -15.0, 10.0]), applied=np.array([5.0, -10.0, 10.0]),
        rewards=np.array([0.0, 0.0, 0.0]), cut=False, dt_control=DT,
        action_limits=(-10.0, 10.0))


def test_metrics_against_hand_computation():
    m = metrics(_synthetic())
    # ||C_L||_2 = sqrt(dt (0.3^2 + 0.6^2 + 0.15^2)) = sqrt(0.03 * 0.4725)
    assert m["cl_norm"] == pytest.approx(math.sqrt(0.03 * 0.4725))
    assert m["action_norm"] == pytest.approx(math.sqrt(0.03 * 225.0))
    assert m["iae"] == pytest.approx(0.03 * 1.05)
    assert m["ise"] == pytest.approx(0.03 * 0.4725)
    assert m["peak_cl"] == pytest.approx(0.6)
    assert m["max_alpha"] == pytest.approx(0.2)
    assert m["saturated_fraction"] == pytest.approx(2 / 3)  # -10 and 10 sit at the limits
    assert m["n_steps"] == 3 and m["duration"] == pytest.approx(0.09) and m["cut"] is False


def test_rewards_of_a_run_against_hand_computation():
    # Open loop on the toy plant with actions 2, -1, 4, recomputed step by step
    plant = ToyPlant(pivot="quarter")
    traj = simulate(plant, OpenLoop([2.0, -1.0, 4.0]), n_steps=3)
    # by hand: alpha'' held per step, C_L = -2 pi a - pi/2 a' - pi/8 u
    alpha = alpha_dot = 0.0
    expected, prev = [], 0.0
    for u in (2.0, -1.0, 4.0):
        alpha += alpha_dot * DT + 0.5 * u * DT**2
        alpha_dot += u * DT
        cl = -2 * math.pi * alpha - 0.5 * math.pi * alpha_dot - math.pi / 8 * u
        expected.append(1 - (cl / 0.3) ** 2 - abs((u - prev) / 10))
        prev = u
    assert traj.rewards == pytest.approx(expected, rel=1e-12)
    assert traj.metrics()["reward"] == pytest.approx(sum(expected))
    assert traj.t == pytest.approx([0.0, 0.03, 0.06, 0.09])
    # the measurement returned by step k already feels action k (quarter-chord feedthrough)
    assert traj.cl[1] == pytest.approx(-2 * math.pi * 0.5 * 2 * DT**2
                                       - 0.5 * math.pi * 2 * DT - math.pi / 4)


def test_cut_run_stops_at_the_cut_step_with_the_penalty():
    plant = ToyPlant()
    traj = simulate(plant, OpenLoop([10.0] * 100), n_steps=100)
    assert traj.cut
    k = traj.n_steps
    assert k < 100 and abs(traj.alpha[-1]) > math.pi / 4 and abs(traj.alpha[-2]) <= math.pi / 4
    base = 1 - (traj.cl[-1] / 0.3) ** 2 - 0.0
    assert traj.rewards[-1] == pytest.approx(base - 100.0)
    assert traj.rewards[0] == pytest.approx(1 - (traj.cl[1] / 0.3) ** 2 - 1.0)
    assert traj.metrics()["cut"] is True


def test_reward_config_and_reference_profile():
    gusts = GustSequence((Gust(Dy=0.5, t0=0.5),))
    cfg = RewardConfig(cl_scale=0.5, action_scale=5.0)
    traj = simulate(ToyPlant(), P(5.0, cl_ref=0.1), gusts, reward=cfg)
    e = traj.cl[1:] - 0.1
    a = traj.applied
    prev = np.r_[0.0, a[:-1]]
    assert traj.rewards == pytest.approx(1 - (e / 0.5) ** 2 - np.abs((a - prev) / 5.0))
    assert np.all(traj.cl_ref == 0.1)  # the controller's reference drives the reward too
    other = simulate(ToyPlant(), P(5.0, cl_ref=0.1), gusts, cl_ref=0.0)
    assert other.cl_ref[5] == 0.0


def test_duration_and_steps():
    assert simulate(ToyPlant(), NoControl(), sample_gusts(1, np.random.default_rng(1))).n_steps \
        == 100
    assert episode_duration(8) == pytest.approx(6.0)
    assert simulate(ToyPlant(), NoControl(), duration=0.3).n_steps == 10
    with pytest.raises(ValueError, match="whole number"):
        simulate(ToyPlant(), NoControl(), duration=0.1)
    with pytest.raises(ValueError, match="not both"):
        simulate(ToyPlant(), NoControl(), duration=0.3, n_steps=10)
    with pytest.raises(ValueError, match="n_steps"):
        simulate(ToyPlant(), NoControl(), n_steps=0)


class _Nan(NoControl):
    def __call__(self, m):
        return math.nan if m.t > 0.05 else 0.0


def test_non_finite_command_is_reported_with_its_step():
    with pytest.raises(ValueError, match="step 2"):
        simulate(ToyPlant(), _Nan(), n_steps=5)


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_trajectory_round_trip(tmp_path, suffix):
    gusts = sample_gusts(2, np.random.default_rng(3))
    traj = simulate(ToyPlant(pivot="quarter"), PID(1.0, ki=0.5, kd=0.01), gusts)
    path = traj.save(tmp_path / f"run{suffix}")
    back = Trajectory.load(path)
    for name in ("t", "cl", "cd", "alpha", "alpha_dot", "cl_ref", "cdp", "commanded",
                 "applied", "rewards"):
        assert np.array_equal(getattr(back, name), getattr(traj, name)), name
    assert back.cut == traj.cut and back.meta == traj.meta
    assert back.metrics() == traj.metrics()
    assert back.meta["controller"]["type"] == "pid"
    assert GustSequence.from_list(back.meta["gusts"]) == gusts


def test_load_refuses_other_files(tmp_path):
    bad = tmp_path / "x.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="header"):
        Trajectory.load(bad)
    with pytest.raises(ValueError, match=r"\.npz or \.csv"):
        Trajectory.load(tmp_path / "x.txt")


def test_runs_on_the_linear_plant_at_both_pivots():
    from gustctrl.plant.linear import LinearPlant

    gusts = sample_gusts(1, np.random.default_rng(0))
    for pivot in ("mid", "quarter"):
        plant = LinearPlant(pivot=pivot)
        for controller in (NoControl(), P(2.0), PID(5.0, ki=1.0, kd=0.05)):
            traj = simulate(plant, controller, gusts)
            assert traj.n_steps == 100 and not traj.cut
            assert np.all(np.abs(traj.applied) <= 10.0)
            assert traj.cdp.shape == (101, plant.n_sensors)
            prev = np.r_[0.0, traj.applied[:-1]]
            assert traj.rewards == pytest.approx(
                1 - (traj.cl[1:] / 0.3) ** 2 - np.abs(traj.applied - prev) / 10)
    # the quarter-chord feedthrough makes the P law blow up between Kp = 2 and 3
    plant = LinearPlant(pivot="quarter")
    r2 = simulate(plant, P(2.0), gusts).metrics()["reward"]
    r3 = simulate(plant, P(3.0), gusts).metrics()["reward"]
    assert r3 < r2 - 1000


def test_callback_sees_every_measurement_with_the_plant_in_that_state():
    from gustctrl.plant.linear import LinearPlant

    seen = []
    plant = LinearPlant(pivot="quarter")
    traj = simulate(plant, P(2.0), sample_gusts(1, np.random.default_rng(1)), n_steps=12,
                    callback=lambda k, p, m: seen.append((k, m.t, p is plant)))
    assert [k for k, _, _ in seen] == list(range(13))
    np.testing.assert_array_equal([t for _, t, _ in seen], traj.t)
    assert all(same for _, _, same in seen)


def test_replay_gives_the_actions_that_drove_the_run():
    from gustctrl.plant.linear import LinearPlant

    plant = LinearPlant(pivot="mid")
    gusts = sample_gusts(2, np.random.default_rng(3))
    # a PID has state (integrator, filter) and saturates: replay must rebuild both
    pid = PID(40.0, ki=5.0, kd=1.0, tf=0.03)
    traj = simulate(plant, pid, gusts)
    assert (np.abs(traj.commanded) >= 10.0).any()          # it does reach its limits
    np.testing.assert_array_equal(replay(plant, pid, traj), traj.commanded)
    # another controller on the same inputs gives its own actions
    np.testing.assert_allclose(replay(plant, P(20.0), traj),
                               20.0 * traj.cl[: traj.n_steps])
