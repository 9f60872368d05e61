"""Gust upwash of the paper's body-force gusts (gustctrl.aero.gust_upwash)."""

import time

import numpy as np
import pytest
import scipy.integrate

from gustctrl.aero.gust_upwash import gust_upwash, impulse_velocity
from gustctrl.gusts import Gust, GustSequence, sample_gusts

D = (1.2, -0.7)


def _fd(f, x, y, e=1e-5):
    return (f(x + e, y) - f(x - e, y)) / (2 * e), (f(x, y + e) - f(x, y - e)) / (2 * e)


@pytest.mark.parametrize("point", [(0.03, 0.01), (0.12, -0.05), (0.7, 0.4)])
def test_impulse_velocity_is_the_solenoidal_part_of_the_impulse(point):
    s2 = 0.01
    u = lambda x, y: impulse_velocity(x, y, *D, s2)[0]  # noqa: E731
    v = lambda x, y: impulse_velocity(x, y, *D, s2)[1]  # noqa: E731
    g = lambda x, y: np.exp(-(x * x + y * y) / s2) / (np.pi * s2)  # noqa: E731
    ux, uy = _fd(u, *point)
    vx, vy = _fd(v, *point)
    gx, gy = _fd(g, *point)
    assert abs(ux + vy) < 1e-6                                   # divergence-free
    assert vx - uy == pytest.approx(D[1] * gx - D[0] * gy, rel=1e-6, abs=1e-6)  # same curl


def test_impulse_far_field_is_a_dipole_and_series_branch_is_continuous():
    x, y = 3.0, 4.0
    r2 = x * x + y * y
    u, v = impulse_velocity(x, y, *D, 0.01)
    dot = (D[0] * x + D[1] * y) / r2
    assert u == pytest.approx((2 * dot * x - D[0]) / (2 * np.pi * r2), rel=1e-10)
    assert v == pytest.approx((2 * dot * y - D[1]) / (2 * np.pi * r2), rel=1e-10)
    # either side of the small-radius switch
    s2 = 0.01
    r_switch = np.sqrt(1e-3 * s2)
    a = impulse_velocity(r_switch * 0.999, 0.0, *D, s2)
    b = impulse_velocity(r_switch * 1.001, 0.0, *D, s2)
    np.testing.assert_allclose(a, b, rtol=1e-4)


def _reference(g, t, nu):
    def f(tau):
        age = t - tau
        _, v = impulse_velocity(-0.5 - g.x0 - age, -g.y0, g.Dx, g.Dy,
                                g.sigma_x * g.sigma_y + 4 * nu * age)
        return float(v) * np.exp(-(((tau - g.t0) / g.sigma_t) ** 2)) / (np.sqrt(np.pi) * g.sigma_t)

    lo, hi = g.t0 - 5 * g.sigma_t, min(t, g.t0 + 5 * g.sigma_t)
    return scipy.integrate.quad(f, lo, hi, limit=400, epsabs=1e-13)[0] if hi > lo else 0.0


@pytest.mark.parametrize("nu", [0.0, 1 / 200])
def test_upwash_quadrature_against_adaptive_reference(nu):
    g = Gust(Dx=1.2, Dy=0.8, y0=0.02, sigma_x=0.05, sigma_y=0.05, t0=0.5, strength=1.0)
    t = np.linspace(0, 3, 61)
    w = gust_upwash(g, t, nu=nu)
    ref = np.array([_reference(g, tt, nu) for tt in t])
    assert np.abs(ref).max() > 1.0  # a strong gust: w/U above one near the core
    np.testing.assert_allclose(w, ref, atol=1e-9)


def test_upwash_causal_additive_and_sign():
    gs = sample_gusts(3, np.random.default_rng(4))
    t = np.linspace(0, 3, 301)
    total = gust_upwash(gs, t)
    parts = sum(gust_upwash(g, t) for g in gs)
    np.testing.assert_allclose(total, parts, atol=1e-14)
    assert np.all(gust_upwash(gs, np.array([-1.0, -0.6])) == 0.0)  # before any forcing
    # an upward impulse right at the leading edge blows upward there
    up = Gust(Dx=0.0, Dy=0.5, x0=-0.5, y0=0.0, t0=0.5, strength=1.0)
    assert gust_upwash(up, 0.5, nu=0.0) > 0
    assert gust_upwash(None, t).shape == t.shape


def test_upwash_speed_and_bad_input():
    gs = sample_gusts(8, np.random.default_rng(0))
    t = np.arange(1001) * 0.006
    t0 = time.perf_counter()
    gust_upwash(gs, t)
    print(f"upwash of 8 gusts at 1001 times: {1e3 * (time.perf_counter() - t0):.1f} ms")
    with pytest.raises(ValueError, match="nu must be finite"):
        gust_upwash(gs, t, nu=-1)
    with pytest.raises(ValueError, match="n_nodes"):
        gust_upwash(gs, t, n_nodes=1)
    with pytest.raises(TypeError, match="gusts must be"):
        gust_upwash([1, 2], t)
    assert isinstance(gs, GustSequence)
