"""LinearPlant semantics (gustctrl.plant.linear)."""

import json
import math
import time

import numpy as np
import pytest

from gustctrl.gusts import Gust, GustSequence, sample_gusts
from gustctrl.plant.base import PitchLimitReached
from gustctrl.plant.linear import LinearPlant
from gustctrl.reward import episode_rewards


def weak_gust():
    return GustSequence((Gust(Dx=0.12, Dy=0.05, y0=0.1, sigma_x=0.08, sigma_y=0.08, t0=0.5),))


def run_p(plant, kp, gusts, n=100):
    m = plant.reset(gusts)
    cl, act, cut = [], [], False
    for _ in range(n):
        m, cut = plant.step(kp * m.cl)
        cl.append(m.cl)
        act.append(m.action)
        if cut:
            break
    return np.array(cl), np.array(act), cut


def test_reset_measurement_and_sensor_defaults():
    p = LinearPlant("quarter")
    m = p.reset(sample_gusts(1, np.random.default_rng(0)))
    assert (m.t, m.alpha, m.alpha_dot, m.action) == (0.0, 0.0, 0.0, 0.0)
    assert m.observation().shape == (12,)
    np.testing.assert_allclose(p.sensor_positions,
                               [-0.45, -0.35, -0.25, -0.15, -0.05, 0.05, 0.15, 0.25, 0.35, 0.45])
    assert p.observation_size == 12 and p.pivot == -0.25


def test_quarter_chord_measurement_feels_the_step_command_at_once():
    assert LinearPlant("quarter").sampled.Da[0] == pytest.approx(-math.pi / 8)
    # with a tiny step only the feedthrough is left in the first measurement
    p = LinearPlant("quarter", dt_control=1e-6)
    p.reset()
    m, _ = p.step(1.0)
    assert m.cl == pytest.approx(-math.pi / 8, abs=1e-5)
    q = LinearPlant("mid", dt_control=1e-6)
    q.reset()
    m2, _ = q.step(1.0)
    assert abs(m2.cl) < 1e-5


def test_saturation_and_applied_action():
    p = LinearPlant("mid")
    p.reset()
    m, _ = p.step(25.0)
    assert m.action == 10.0
    m, _ = p.step(-1e9)
    assert m.action == -10.0


def test_nan_refused_state_untouched():
    p = LinearPlant("quarter")
    p.reset(sample_gusts(1, np.random.default_rng(2)))
    p.step(3.0)
    snap = p.snapshot()
    for bad in (float("nan"), float("inf"), "x"):
        with pytest.raises((ValueError, TypeError)):
            p.step(bad)
    after = p.snapshot()
    np.testing.assert_array_equal(snap.x, after.x)
    assert snap.k == after.k


def test_pitch_limit_ends_run_until_reset():
    p = LinearPlant("mid")
    p.reset()
    cut, n = False, 0
    while not cut:
        m, cut = p.step(10.0)
        n += 1
    assert abs(m.alpha) > math.pi / 4
    assert n == math.ceil(math.sqrt(2 * (math.pi / 4) / 10) / 0.03 - 1e-9)  # alpha = a t^2/2
    with pytest.raises(PitchLimitReached):
        p.step(0.0)
    p.reset()
    p.step(0.0)


def test_snapshot_restore_determinism():
    p = LinearPlant("quarter", model="br")
    p.reset(sample_gusts(3, np.random.default_rng(5)))
    for a in np.linspace(-0.2, 0.2, 30):
        p.step(a)
    snap = p.snapshot()
    run1 = [p.step(a)[0].cl for a in np.linspace(0.1, -0.1, 150)]  # crosses a chunk boundary
    snap.x[:] = 99.0  # the snapshot is a copy (restoring copies again)
    p.restore(p.snapshot())
    p2 = LinearPlant("quarter", model="br")
    p2.reset(sample_gusts(3, np.random.default_rng(5)))
    for a in np.linspace(-0.2, 0.2, 30):
        p2.step(a)
    snap2 = p2.snapshot()
    run2 = [p2.step(a)[0].cl for a in np.linspace(0.1, -0.1, 150)]
    p2.restore(snap2)
    run3 = [p2.step(a)[0].cl for a in np.linspace(0.1, -0.1, 150)]
    assert run1 == run2 == run3
    with pytest.raises(TypeError, match="LinearPlantState"):
        p.restore({"x": 1})


def test_steady_lift_slope_sign_on_plant():
    p = LinearPlant("mid")
    p.reset()
    for _ in range(5):
        p.step(1.0)
    for _ in range(5):
        m, _ = p.step(-1.0)
    assert m.alpha_dot == pytest.approx(0.0, abs=1e-12) and m.alpha > 0
    for _ in range(20000):  # the slowest Wagner lag needs t >> 1/0.091
        m, _ = p.step(0.0)
    assert m.cl == pytest.approx(-2 * math.pi * m.alpha, rel=1e-6)


def test_p_control_regulates_on_mid_chord():
    p = LinearPlant("mid")
    g = weak_gust()
    cl0, a0, _ = run_p(p, 0.0, g)
    cl1, a1, cut = run_p(p, 10.0, g)
    assert not cut
    assert np.sum(cl1**2) < 0.5 * np.sum(cl0**2)
    assert episode_rewards(cl1, a1, cut).sum() > episode_rewards(cl0, a0, False).sum()


def test_config_is_json_and_validation():
    p = LinearPlant(0.1, model="classical-k3", sensor_positions=[-0.2, 0.2])
    cfg = json.loads(json.dumps(p.config()))
    assert cfg["pivot"] == 0.1 and cfg["model"]["kussner"]["name"] == "kussner3"
    assert p.reset().cdp.shape == (2,)
    with pytest.raises(ValueError, match="dt_control"):
        LinearPlant(dt_control=-1)
    with pytest.raises(ValueError, match="action_limits"):
        LinearPlant(action_limits=(1, -1))
    with pytest.raises(ValueError, match="alpha_limit"):
        LinearPlant(alpha_limit=0)
    with pytest.raises(RuntimeError, match="before reset"):
        LinearPlant().step(0.0)


def test_episode_timing():
    p = LinearPlant("quarter")
    gusts = sample_gusts(3, np.random.default_rng(0))
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        run_p(p, 1.0, gusts)
        times.append(time.perf_counter() - t0)
    print(f"100-step episode incl. reset (3 gusts): median {1e3 * np.median(times):.2f} ms")
