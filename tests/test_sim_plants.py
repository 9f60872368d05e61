"""Small toy plants used by the controller, simulation and evaluation tests, and their own checks.

`ToyPlant` mimics the structure of the real pitching-plate plants (exact zero-order-hold
pitch kinematics, quasi-steady lift -2 pi alpha, the added-mass terms with the
quarter-chord feedthrough, a lift bump per gust, the pitch-limit cut) in a few lines, so
tests do not depend on the linear or IBPM plants. `FirstOrderPlant` is a saturating
first-order lag for the PID anti-windup tests.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from plant_contract import assert_pitch_limit_ends_the_run

from gustctrl.gusts import Gust, GustSequence
from gustctrl.plant.base import Measurement, PitchLimitReached, Plant, pivot_offset


class ToyPlant(Plant):
    """alpha'' = a; C_L = -2 pi alpha - (pi/2) alpha' + (pi d / 2) a + sum of gust bumps."""

    def __init__(self, pivot="mid", dt_control=0.03, action_limits=(-10.0, 10.0),
                 n_sensors=10, alpha_limit=math.pi / 4, gust_gain=0.6, gust_width=0.15):
        self.pivot = pivot_offset(pivot)
        self.dt_control = float(dt_control)
        self.action_limits = tuple(float(v) for v in action_limits)
        self.sensor_positions = np.linspace(-0.45, 0.45, n_sensors)
        self.alpha_limit = float(alpha_limit)
        self.gust_gain = float(gust_gain)
        self.gust_width = float(gust_width)
        self.n_resets = 0
        self._gusts = GustSequence()
        self._state = None

    def _lift(self, t, alpha, alpha_dot, a):
        gust = sum(self.gust_gain * g.Dy * math.exp(-(((t - g.t0 - 0.9) / self.gust_width) ** 2))
                   for g in self._gusts)
        return (-2 * math.pi * alpha - 0.5 * math.pi * alpha_dot
                + 0.5 * math.pi * self.pivot * a + gust)

    def _measure(self, a):
        t, alpha, alpha_dot = self._state["t"], self._state["alpha"], self._state["alpha_dot"]
        cl = self._lift(t, alpha, alpha_dot, a)
        weights = 2.0 * (0.5 - self.sensor_positions)
        return Measurement(t=t, cdp=cl * weights + alpha, cl=cl, cd=0.1 + cl**2,
                           alpha=alpha, alpha_dot=alpha_dot, action=a)

    def reset(self, gusts=None):
        self.n_resets += 1
        self._gusts = gusts if gusts is not None else GustSequence()
        self._state = {"t": 0.0, "k": 0, "alpha": 0.0, "alpha_dot": 0.0, "cut": False}
        return self._measure(0.0)

    def step(self, alpha_ddot):
        _, a = self._check_action(alpha_ddot)
        if self._state["cut"]:
            raise PitchLimitReached("run ended at the pitch limit; reset first")
        s, dt = self._state, self.dt_control
        s["alpha"] += s["alpha_dot"] * dt + 0.5 * a * dt * dt
        s["alpha_dot"] += a * dt
        s["k"] += 1
        s["t"] = s["k"] * dt
        s["cut"] = abs(s["alpha"]) > self.alpha_limit
        return self._measure(a), s["cut"]

    def snapshot(self):
        return dict(self._state), self._gusts

    def restore(self, state):
        self._state, self._gusts = dict(state[0]), state[1]

    def config(self):
        return {"kind": "toy", "pivot": self.pivot, "dt_control": self.dt_control,
                "action_limits": list(self.action_limits), "n_sensors": self.n_sensors,
                "alpha_limit": self.alpha_limit, "gust_gain": self.gust_gain,
                "gust_width": self.gust_width}


class FirstOrderPlant(Plant):
    """y' = (-y + gain * sat(u)) / tau + w, exactly discretised; reports y as C_L."""

    def __init__(self, tau=0.3, gain=-1.0, dt_control=0.03, action_limits=(-1.0, 1.0),
                 disturbance=0.0):
        self.tau, self.gain, self.dt_control = tau, gain, dt_control
        self.action_limits = action_limits
        self.disturbance = disturbance
        self.sensor_positions = np.zeros(0)
        self.pivot = 0.0
        self.alpha_limit = math.inf

    def reset(self, gusts=None):
        self._y, self._k = 0.0, 0
        return self._m(0.0)

    def _m(self, a):
        return Measurement(t=self._k * self.dt_control, cdp=np.zeros(0), cl=self._y, cd=0.0,
                           alpha=0.0, alpha_dot=0.0, action=a)

    def step(self, alpha_ddot):
        _, a = self._check_action(alpha_ddot)
        phi = math.exp(-self.dt_control / self.tau)
        self._y = phi * self._y + (1 - phi) * (self.gain * a + self.tau * self.disturbance)
        self._k += 1
        return self._m(a), False

    def snapshot(self):
        return (self._y, self._k)

    def restore(self, state):
        self._y, self._k = state

    def config(self):
        return {"kind": "first-order", "tau": self.tau, "gain": self.gain}


def toy_factory(pivot="mid", **kw):
    """Picklable factory for the evaluation tests (spawned workers import this module)."""
    return ToyPlant(pivot=pivot, **kw)


# -- checks of the toy plants themselves ---------------------------------------------------
def test_toy_plant_kinematics_and_feedthrough():
    plant = ToyPlant(pivot="quarter")
    m0 = plant.reset()
    assert m0.cl == 0.0 and m0.alpha == 0.0
    m1, cut = plant.step(2.0)
    dt = plant.dt_control
    assert m1.alpha == pytest.approx(0.5 * 2.0 * dt * dt)
    assert m1.alpha_dot == pytest.approx(2.0 * dt)
    # quarter-chord direct feedthrough -pi/8 per unit alpha_ddot
    expected = -2 * math.pi * m1.alpha - 0.5 * math.pi * m1.alpha_dot - math.pi / 8 * 2.0
    assert m1.cl == pytest.approx(expected)
    assert not cut


def test_toy_plant_saturates_and_cuts():
    plant = ToyPlant()
    plant.reset()
    m, _ = plant.step(1e6)
    assert m.action == 10.0
    assert_pitch_limit_ends_the_run(plant)


def test_toy_plant_gust_bump_sign_follows_dy():
    plant = ToyPlant()
    plant.reset(GustSequence((Gust(Dy=0.5, t0=0.5),)))
    cls = [plant.step(0.0)[0].cl for _ in range(60)]
    assert max(cls) == pytest.approx(0.3, rel=0.05)
    assert min(cls) >= 0.0
