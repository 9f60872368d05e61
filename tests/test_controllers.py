"""Arithmetic of each controller: P, PID (filter, anti-windup, bumpless reset), linear, open
loop."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from test_sim_plants import FirstOrderPlant, ToyPlant

from gustctrl.controllers import (
    PID,
    LinearController,
    NoControl,
    OpenLoop,
    P,
    Reference,
)
from gustctrl.gusts import Gust, GustSequence
from gustctrl.plant.base import Measurement
from gustctrl.sim import simulate

DT = 0.03


def meas(cl=0.0, t=0.0, alpha=0.0, alpha_dot=0.0, action=0.0, cdp=None):
    return Measurement(t=t, cdp=np.zeros(10) if cdp is None else np.asarray(cdp, float),
                       cl=cl, cd=0.0, alpha=alpha, alpha_dot=alpha_dot, action=action)


# -- P and references ------------------------------------------------------------------------
def test_p_law_sign_and_reference_forms():
    assert P(60)(meas(cl=0.1)) == pytest.approx(6.0)
    assert P(60, cl_ref=0.05)(meas(cl=0.1)) == pytest.approx(3.0)
    assert P(2, cl_ref=lambda t: t)(meas(cl=1.0, t=0.25)) == pytest.approx(1.5)
    # samples on the control grid, interpolated in between and held after the end
    ref = Reference([0.0, 0.3, 0.6], dt=DT)
    assert ref(0.015) == pytest.approx(0.15)
    assert ref(10.0) == pytest.approx(0.6)
    assert P(1, cl_ref=[0.0, 0.3, 0.6])(meas(cl=1.0, t=2 * DT)) == pytest.approx(0.4)


def test_p_regulates_with_positive_gain_on_toy_plant():
    gusts = GustSequence((Gust(Dy=0.8, t0=0.5),))
    off = simulate(ToyPlant(), NoControl(), gusts).metrics()
    on = simulate(ToyPlant(), P(10), gusts).metrics()
    wrong = simulate(ToyPlant(), P(-10), gusts).metrics()
    assert on["cl_norm"] < 0.6 * off["cl_norm"]
    assert wrong["cl_norm"] > off["cl_norm"]


def test_bad_parameters_name_the_argument():
    with pytest.raises(ValueError, match="kp"):
        P(math.nan)
    with pytest.raises(ValueError, match="ki"):
        PID(1.0, ki=-1.0)
    with pytest.raises(ValueError, match="tf"):
        PID(1.0, kd=1.0, tf=-0.1)
    with pytest.raises(ValueError, match="kt"):
        PID(1.0, ki=1.0, kt=1000.0)
    with pytest.raises(ValueError, match="kt"):
        PID(1.0, kt=1.0)  # no integrator to unwind
    with pytest.raises(ValueError, match="limits"):
        PID(1.0, limits=(1.0, -1.0))
    with pytest.raises(ValueError, match="dt_control"):
        PID(1.0, dt_control=0.0)
    with pytest.raises(ValueError, match="actions"):
        OpenLoop([0.0, math.inf])
    with pytest.raises(ValueError, match="cl_ref"):
        P(1.0, cl_ref=[[0.0, 1.0]])


# -- PID arithmetic ------------------------------------------------------------------------
def test_pid_matches_hand_computation():
    kp, ki, kd, tf = 2.0, 5.0, 0.3, 0.06
    pid = PID(kp, ki, kd, tf=tf, cl_ref=0.1, bumpless=False)
    ys = [0.3, 0.5, 0.2, -0.1]
    integ, deriv, y_prev, expected = 0.0, 0.0, None, []
    for y in ys:
        e = y - 0.1
        deriv = 0.0 if y_prev is None else (tf * deriv + kd * (y - y_prev)) / (tf + DT)
        expected.append(kp * e + integ + deriv)
        integ += DT * ki * e
        y_prev = y
    got = [pid(meas(cl=y, t=k * DT)) for k, y in enumerate(ys)]
    assert got == pytest.approx(expected, rel=1e-12)
    # hand values of the first two outputs, written out
    assert got[0] == pytest.approx(2 * 0.2)
    assert got[1] == pytest.approx(2 * 0.4 + DT * 5 * 0.2 + 0.3 * 0.2 / 0.09)


def test_derivative_filter_step_response():
    kd, tf = 0.5, 0.12
    pid = PID(0.0, kd=kd, tf=tf)
    pid(meas(cl=0.0))  # first call: filter starts from this measurement, no kick
    out = np.array([pid(meas(cl=1.0, t=(k + 1) * DT)) for k in range(400)])
    pole = tf / (tf + DT)
    k = np.arange(400)
    assert out == pytest.approx(kd / (tf + DT) * pole**k, rel=1e-10)
    # the impulse response integrates to kd, as kd s/(tf s + 1) does
    assert np.sum(out) * DT == pytest.approx(kd, rel=1e-6)
    # and follows the continuous (kd/tf) exp(-t/tf) for tf >> dt
    slow = PID(0.0, kd=kd, tf=1.0)
    slow(meas(cl=0.0))
    y = np.array([slow(meas(cl=1.0)) for _ in range(50)])
    t = (np.arange(50) + 1) * DT
    assert y == pytest.approx(kd / 1.0 * np.exp(-t / 1.0), rel=0.05)


def test_derivative_on_measurement_ignores_reference_steps():
    ref = np.r_[np.zeros(5), np.ones(20)]
    a = PID(0.0, kd=1.0, cl_ref=ref)
    outs = [a(meas(cl=0.2, t=k * DT)) for k in range(25)]
    assert outs == pytest.approx([0.0] * 25)


def _run_first_order(pid, n=300, ref=0.8):
    plant = FirstOrderPlant(tau=0.3, gain=-1.0, action_limits=(-1.0, 1.0))
    pid.bind(plant)
    pid.reset()
    m = plant.reset()
    ys, integ = [], []
    for _ in range(n):
        m, _ = plant.step(pid(Measurement(t=m.t, cdp=m.cdp, cl=m.cl, cd=0.0, alpha=0.0,
                                          alpha_dot=0.0, action=m.action)))
        ys.append(m.cl)
        integ.append(pid.state["integral"])
    return np.array(ys), np.array(integ)


def test_pid_anti_windup_limits_overshoot_against_saturating_plant():
    # Holding C_L = -0.8 needs u = 0.8 of the limit 1; the initial error saturates the PI.
    kw = dict(kp=2.0, ki=40.0, cl_ref=-0.8)
    y_aw, i_aw = _run_first_order(PID(**kw))
    y_wind, i_wind = _run_first_order(PID(**kw, kt=0.0))
    assert y_aw[-1] == pytest.approx(-0.8, abs=1e-3)  # both settle on the reference
    assert y_wind[-1] == pytest.approx(-0.8, abs=1e-3)
    overshoot_aw = -0.8 - y_aw.min()
    overshoot_wind = -0.8 - y_wind.min()
    assert overshoot_wind > 3 * overshoot_aw
    assert np.max(np.abs(i_wind)) > 3 * np.max(np.abs(i_aw))
    # with back-calculation the integrator stays near what the actuator can hold
    assert np.max(np.abs(i_aw)) < 1.5


def test_anti_windup_inactive_without_saturation():
    kw = dict(kp=1.0, ki=1.0, cl_ref=-0.1)
    y1, _ = _run_first_order(PID(**kw), n=100)
    y2, _ = _run_first_order(PID(**kw, kt=0.0), n=100)
    assert np.array_equal(y1, y2)


def test_tracking_pid_drives_the_plant_as_the_classical_one():
    # Saturating start: the back-calculation acts, and the applied action equals u_k.
    kw = dict(kp=2.0, ki=40.0, cl_ref=-0.8)
    y_classic, i_classic = _run_first_order(PID(**kw))
    y_track, _ = _run_first_order(PID(**kw, track_applied=True))
    assert np.max(np.abs(y_track - y_classic)) < 1e-12
    assert np.max(np.abs(i_classic)) > 0.5  # the run did wind up and saturate
    assert PID(**kw, track_applied=True).spec()["track_applied"] is True
    assert "track_applied" not in PID(**kw).spec()
    with pytest.raises(ValueError, match="track_applied"):
        PID(1.0, ki=1.0, track_applied="yes")


def test_shadow_pid_with_tracking_reads_only_the_applied_action_and_lifts():
    # Another controller drives (random actions, some beyond the limits); a shadow PID
    # with kt = 1/dt labels each step. Tracking the applied action its label is
    # sat(a_{k-1} + kp (e_k - e_{k-1}) + dt ki e_{k-1} + D_k - D_{k-1}); the classical
    # shadow integrates its own outputs and drifts from it.
    kp, ki, kd, tf, lim = 3.0, 20.0, 0.1, DT, (-1.0, 1.0)
    rng = np.random.default_rng(4)
    drive = rng.uniform(-1.5, 1.5, 200)
    labels = {}
    for track in (True, False):
        pid = PID(kp, ki, kd, tf=tf, kt=1.0 / DT, limits=lim, track_applied=track)
        plant = FirstOrderPlant(tau=0.3, gain=-1.0, action_limits=lim)
        pid.bind(plant)
        m, out = plant.reset(), []
        for a in drive:
            out.append((pid(m), m))
            m, _ = plant.step(float(a))
        labels[track] = out
    deriv, errors = [0.0], []
    pairs = labels[True]
    for k, (label, m) in enumerate(pairs):
        errors.append(m.cl)
        if k == 0:
            continue
        deriv.append((tf * deriv[-1] + kd * (errors[k] - errors[k - 1])) / (tf + DT))
        v = (m.action + kp * (errors[k] - errors[k - 1]) + DT * ki * errors[k - 1]
             + deriv[k] - deriv[k - 1])
        assert label == pytest.approx(min(max(v, lim[0]), lim[1]), abs=1e-12), k
    off = [abs(a[0] - b[0]) for a, b in zip(labels[True], labels[False], strict=True)]
    assert max(off) > 0.1


def test_pid_window_weights_are_the_tracking_pid_on_a_window():
    # Another controller drives, a shadow PID (kt = 1/dt, tracking the applied action)
    # labels each step; from the second step on, sat(a_{k-1} + w @ window of lifts) is its
    # label, to the derivative memory left out of a window of 20 (0.5^19 of D).
    kp, ki, kd, tf, lim, n = 3.0, 20.0, 0.1, DT, (-1.0, 1.0), 20
    pid = PID(kp, ki, kd, tf=tf, kt=1.0 / DT, limits=lim, track_applied=True)
    w = pid.window_weights(n)
    assert w.shape == (n,)
    plant = FirstOrderPlant(tau=0.3, gain=-1.0, action_limits=lim)
    pid.bind(plant)
    drive = np.random.default_rng(5).uniform(-1.5, 1.5, 120)
    m, lifts, worst = plant.reset(), [], 0.0
    for k, a in enumerate(drive):
        label = pid(m)
        lifts.append(m.cl)
        window = np.array(([lifts[0]] * n + lifts)[-n:])  # padded by repetition at reset
        law = min(max(m.action + w @ window, lim[0]), lim[1])
        if k == 0:  # bumpless: the PID gives a_{-1}, the padded window adds dt ki y_0
            assert law == pytest.approx(label + DT * ki * lifts[0], abs=1e-12)
        else:
            worst = max(worst, abs(law - label))
        m, _ = plant.step(float(a))
    assert worst < 1e-5 and np.ptp(lifts) > 0.1
    # a window too short to hold y_{k-1}, or a PID that is not a function of the window
    for bad, match in ((lambda: pid.window_weights(1), "length"),
                       (lambda: PID(kp, ki, kd).window_weights(n), "kt = 1/dt"),
                       (lambda: PID(kp, ki, kt=1 / DT, cl_ref=0.1).window_weights(n), "C_Lref")):
        with pytest.raises(ValueError, match=match):
            bad()


def test_pid_output_stays_within_bound_limits():
    pid = PID(1000.0, ki=100.0, kd=10.0)
    pid.bind(ToyPlant(action_limits=(-3.0, 2.0)))
    outs = [pid(meas(cl=c)) for c in (1.0, -1.0, 5.0, -5.0, 0.0)]
    assert min(outs) >= -3.0 and max(outs) <= 2.0


def test_pid_refuses_limits_wider_than_the_plant():
    with pytest.raises(ValueError, match="within the plant"):
        PID(1.0, limits=(-20.0, 20.0)).check_plant(ToyPlant())
    PID(1.0, limits=(-5.0, 5.0)).check_plant(ToyPlant())


def test_reset_clears_state_and_is_bumpless():
    gusts = GustSequence((Gust(Dy=0.8, t0=0.5),))
    plant = ToyPlant()
    pid = PID(10.0, ki=5.0, kd=0.2)
    traj = simulate(plant, pid, gusts, n_steps=40)
    # resetting in mid-run: the first output continues the last applied action
    last = traj.measurements()
    ms = list(last)
    pid.reset()
    assert pid(ms[-1]) == pytest.approx(traj.applied[-1], rel=1e-12)
    # a reset controller repeats a fresh one exactly
    pid.reset()
    fresh = PID(10.0, ki=5.0, kd=0.2)
    fresh.bind(plant)
    assert [pid(m) for m in ms] == [fresh(m) for m in ms]
    # and the recorded run is reproduced by replaying its measurements
    pid.reset()
    assert np.allclose([pid(m) for m in ms[:-1]], traj.commanded, rtol=0, atol=1e-12)


def test_no_control_and_open_loop():
    assert NoControl()(meas(cl=5.0)) == 0.0
    ol = OpenLoop([1.0, -2.0], fill=0.5)
    assert [ol(meas()) for _ in range(4)] == [1.0, -2.0, 0.5, 0.5]
    ol.reset()
    assert ol(meas()) == 1.0


# -- linear controllers ---------------------------------------------------------------
def test_static_linear_controller_equals_p():
    gusts = GustSequence((Gust(Dy=0.5, t0=0.5),))
    lin = LinearController(control.ss([], [], [], [[7.0]], DT))
    a = simulate(ToyPlant(), lin, gusts)
    b = simulate(ToyPlant(), P(7.0), gusts)
    assert np.allclose(a.commanded, b.commanded, rtol=0, atol=1e-12)


def test_transfer_function_controller_is_a_discrete_integrator():
    # u_k = sum_{j<k} dt e_j : tf(dt, z - 1)
    lin = LinearController(control.tf([DT], [1.0, -1.0], DT))
    es = [0.2, -0.1, 0.4, 0.0]
    outs = [lin(meas(cl=e)) for e in es]
    assert outs == pytest.approx([0.0, DT * 0.2, DT * 0.1, DT * 0.5])
    lin.reset()
    assert lin(meas(cl=1.0)) == 0.0


def test_linear_controller_input_selection():
    lin = LinearController(control.ss([], [], [], [[1.0, 2.0, -1.0]], DT),
                           inputs=["cl", "alpha", "cdp[2]"])
    cdp = np.arange(10) * 0.1
    assert lin(meas(cl=0.5, alpha=0.25, cdp=cdp)) == pytest.approx(0.5 + 0.5 - 0.2)
    full = LinearController(control.ss([], [], [], [np.ones(12)], DT), inputs=["observation"])
    full.check_plant(ToyPlant())
    assert full(meas(cl=0.5, alpha=0.25, cdp=cdp)) == pytest.approx(cdp.sum() + 0.75)
    with pytest.raises(ValueError, match="inputs"):
        full.check_plant(ToyPlant(n_sensors=4))
    with pytest.raises(ValueError, match="unknown input"):
        LinearController(control.ss([], [], [], [[1.0]], DT), inputs=["lift"])
    with pytest.raises(ValueError, match="2 inputs"):
        LinearController(control.ss([], [], [], [[1.0, 1.0]], DT))


def test_linear_controller_refuses_continuous_and_mismatched_dt():
    with pytest.raises(ValueError, match="c2d"):
        LinearController(control.tf([1.0], [1.0, 1.0]))
    lin = LinearController(control.tf([1.0], [1.0, -0.5], 0.05))
    with pytest.raises(ValueError, match="dt_control"):
        simulate(ToyPlant(), lin, n_steps=3)


def test_mismatched_dt_is_refused_before_the_run():
    plant = ToyPlant(dt_control=0.05)
    with pytest.raises(ValueError, match=r"dt_control = 0\.03.*0\.05"):
        simulate(plant, PID(1.0), n_steps=3)
    assert plant.n_resets == 0  # refused before touching the plant
    simulate(plant, P(1.0), n_steps=3)  # the P law has no dynamics, runs at any step
    with pytest.raises(ValueError, match="dt_control"):
        P(1.0, dt_control=0.03).check_plant(plant)
