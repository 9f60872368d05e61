"""State-space plate models and their sampling (gustctrl.aero.models)."""

import math

import control
import numpy as np
import pytest

from gustctrl.aero.models import (
    DEFAULT_SENSORS,
    PRESETS,
    AeroModel,
    discretize,
    lag_system,
    plate_model,
    pressure_shapes,
    resolve_model,
)
from gustctrl.aero.theodorsen import BR_WAGNER, JONES_WAGNER, KUSSNER_THREE_TERM


def test_added_mass_feedthrough_quarter_and_mid():
    for model in PRESETS:
        q = plate_model("quarter", model)
        m = plate_model("mid", model)
        # the fitted preset scales the added mass (IBPM: 1.08, the regularised plate is
        # effectively a little longer); the classical ones have exactly -pi/8
        scale = PRESETS[model].added_mass_scale
        assert scale == 1.0 or model == "fitted"
        assert q.D[0, 0] == pytest.approx(-math.pi / 8 * scale, abs=1e-14)
        assert m.D[0, 0] == 0.0
        # no other output feels alpha_ddot at once except the pressure taps
        assert np.all(q.D[1:3, 0] == 0)
    assert plate_model(0.3).D[0, 0] == pytest.approx(math.pi * 0.3 / 2)


def test_steady_lift_slope_sign():
    # hold alpha = 0.02 (initial condition, alpha_dot = 0, no input): C_L -> -2 pi alpha
    for pivot in ("mid", "quarter"):
        sys = plate_model(pivot, "classical", None)
        x0 = np.zeros(sys.nstates)
        x0[0] = 0.02
        t = np.linspace(0, 400, 2001)
        r = control.initial_response(sys, t, x0)
        cl = r.outputs[0]
        assert cl[-1] == pytest.approx(-2 * math.pi * 0.02, rel=1e-6)
        assert np.all(cl < 0)


@pytest.mark.parametrize("wagner", [JONES_WAGNER, BR_WAGNER])
def test_impulsive_start_reproduces_wagner(wagner):
    sys = plate_model("quarter", AeroModel(wagner=wagner), None)
    x0 = np.zeros(sys.nstates)
    x0[0] = 0.01
    t = np.linspace(0, 30, 601)
    r = control.initial_response(sys, t, x0)
    np.testing.assert_allclose(r.outputs[0], -2 * math.pi * 0.01 * wagner.indicial(2 * t),
                               rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("model", ["classical", "classical-k3"])
def test_gust_step_reproduces_kussner(model):
    p = resolve_model(model)
    sys = plate_model("mid", p, None)
    t = np.linspace(0, 30, 601)
    r = control.step_response(sys, t, input=1)
    np.testing.assert_allclose(r.outputs[0, 0], 2 * math.pi * p.kussner.indicial(2 * t),
                               rtol=1e-9, atol=1e-12)


def test_lag_system_step_is_indicial():
    t = np.linspace(0, 20, 401)
    r = control.step_response(lag_system(KUSSNER_THREE_TERM), t)
    np.testing.assert_allclose(r.outputs, KUSSNER_THREE_TERM.indicial(2 * t), atol=1e-12)


def test_pressure_taps_integrate_to_lift():
    # Gauss-Chebyshev in x = -cos(theta)/2 handles the leading-edge singularity exactly
    n = 400
    theta = (np.arange(n) + 0.5) * np.pi / n
    x = -0.5 * np.cos(theta)
    wts = 0.5 * np.sin(theta) * np.pi / n
    for pivot in ("mid", "quarter", 0.1):
        sys = plate_model(pivot, "br", x)
        C, D = np.asarray(sys.C), np.asarray(sys.D)
        np.testing.assert_allclose(wts @ C[3:], C[0], atol=1e-10)
        np.testing.assert_allclose(wts @ D[3:], D[0], atol=1e-10)
    for shape in pressure_shapes(x).values():
        assert wts @ shape == pytest.approx(1.0, abs=1e-10)


def test_steady_pressure_is_flat_plate_load():
    sys = plate_model("mid", "classical", DEFAULT_SENSORS)
    x0 = np.zeros(sys.nstates)
    x0[0] = 0.05
    x0[2:4] = 0.05  # Wagner states settled at alpha_eff
    y = np.asarray(sys.C) @ x0
    xi = 2 * np.asarray(DEFAULT_SENSORS)
    flat = (2 / np.pi) * np.sqrt((1 - xi) / (1 + xi))
    np.testing.assert_allclose(y[3:], -2 * math.pi * 0.05 * flat)
    assert y[3] < y[12] < 0  # nose-down: downward load, largest at the leading edge


def test_discretize_matches_c2d_and_exact_gust_path():
    sys = plate_model("quarter", "br")
    m = discretize(sys, 0.03, 5)
    ref = control.c2d(sys[:, 0], 0.03, "zoh")
    np.testing.assert_allclose(m.Ad, ref.A, atol=1e-14)
    np.testing.assert_allclose(m.Ba, np.asarray(ref.B)[:, 0], atol=1e-14)
    # gust path: piecewise-linear w between samples 0.006 apart vs. forced_response
    # (which interpolates inputs linearly) on the same grid
    rng = np.random.default_rng(1)
    w = rng.normal(size=6)
    t = np.linspace(0, 0.03, 6)
    r = control.forced_response(sys, t, np.vstack([np.zeros(6), w]), return_x=True)
    np.testing.assert_allclose(m.G @ w, r.states[:, -1], atol=1e-12)


def test_bad_inputs():
    with pytest.raises(ValueError, match="sensor_positions must lie strictly inside"):
        plate_model("mid", "classical", [0.5])
    with pytest.raises(ValueError, match="model must be one of"):
        plate_model("mid", "nonsense")
    with pytest.raises(ValueError, match="pivot must be one of"):
        plate_model("tail")
    with pytest.raises(ValueError, match="dt must be a finite number"):
        discretize(plate_model(), 0.0)
    with pytest.raises(ValueError, match="lift_slope must be a finite"):
        AeroModel(lift_slope=float("nan"))
    assert AeroModel.from_dict(PRESETS["br"].to_dict()) == PRESETS["br"]
