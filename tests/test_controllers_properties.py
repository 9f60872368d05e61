"""Property tests: every controller's output is finite for finite inputs, and the action the
plant applies never leaves its limits, whatever the controller asks for."""

from __future__ import annotations

import math

import control
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from test_sim_plants import ToyPlant

from gustctrl.controllers import PID, LinearController, NoControl, OpenLoop, P
from gustctrl.gusts import Gust, GustSequence
from gustctrl.plant.base import Measurement
from gustctrl.sim import simulate

finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False, allow_infinity=False)
gain = st.floats(min_value=0.0, max_value=1e3, allow_nan=False, allow_infinity=False)

measurement = st.builds(
    lambda t, cl, alpha, alpha_dot, action, cdp: Measurement(
        t=t, cdp=np.array(cdp), cl=cl, cd=0.0, alpha=alpha, alpha_dot=alpha_dot, action=action),
    t=st.floats(min_value=0.0, max_value=10.0), cl=finite, alpha=finite, alpha_dot=finite,
    action=finite, cdp=st.lists(finite, min_size=10, max_size=10),
)


@st.composite
def controllers(draw):
    kind = draw(st.sampled_from(["none", "p", "pid", "openloop", "linear"]))
    if kind == "none":
        return NoControl()
    if kind == "p":
        return P(draw(finite), cl_ref=draw(st.floats(-1, 1)))
    if kind == "pid":
        return PID(draw(finite), ki=draw(gain), kd=draw(gain),
                   tf=draw(st.floats(min_value=0.0, max_value=1.0)),
                   cl_ref=draw(st.floats(-1, 1)), bumpless=draw(st.booleans()))
    if kind == "openloop":
        return OpenLoop(draw(st.lists(finite, min_size=1, max_size=50)))
    # a stable first-order filter with random gains on the full observation
    pole = draw(st.floats(min_value=-0.99, max_value=0.99))
    b = draw(st.lists(finite, min_size=12, max_size=12))
    d = draw(st.lists(finite, min_size=12, max_size=12))
    sys = control.ss([[pole]], [b], [[draw(finite)]], [d], 0.03)
    return LinearController(sys, inputs=["observation"])


@settings(max_examples=60, deadline=None)
@given(controllers(), st.lists(measurement, min_size=1, max_size=30))
def test_output_is_finite_for_finite_inputs(controller, ms):
    controller.bind(ToyPlant())
    controller.reset()
    for m in ms:
        assert math.isfinite(controller(m))


@settings(max_examples=40, deadline=None)
@given(controllers(), st.floats(-1.0, 1.0), st.sampled_from(["mid", "quarter"]),
       st.tuples(st.floats(-20.0, -0.1), st.floats(0.1, 20.0)))
def test_applied_action_never_leaves_the_limits(controller, dy, pivot, limits):
    plant = ToyPlant(pivot=pivot, action_limits=limits)
    gusts = GustSequence((Gust(Dy=dy, t0=0.5),))
    traj = simulate(plant, controller, gusts, n_steps=40)
    lo, hi = limits
    assert np.all(traj.applied >= lo) and np.all(traj.applied <= hi)
    assert np.array_equal(traj.applied, np.clip(traj.commanded, lo, hi))
    assert np.all(np.isfinite(traj.rewards))
