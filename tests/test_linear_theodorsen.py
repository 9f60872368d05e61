"""Theodorsen's function and its rational approximations (gustctrl.aero.theodorsen)."""

import numpy as np
import pytest

from gustctrl.aero.theodorsen import (
    BR_WAGNER,
    JONES_WAGNER,
    KUSSNER_THREE_TERM,
    KUSSNER_TWO_TERM,
    LagModel,
    approximation_error,
    fit_theodorsen,
    theodorsen,
)


def test_exact_theodorsen_limits_and_table_values():
    c = theodorsen(np.array([0.0, 0.1, 0.5, 1.0, 200.0]))
    assert c[0] == 1.0
    # classical tabulated values F + iG (Theodorsen 1935; Bisplinghoff et al. table 5-1)
    assert c[1] == pytest.approx(0.8319 - 0.1723j, abs=2e-4)
    assert c[2] == pytest.approx(0.5979 - 0.1507j, abs=2e-4)
    assert c[3] == pytest.approx(0.5394 - 0.1003j, abs=2e-4)
    assert abs(c[4] - 0.5) < 2e-3
    with pytest.raises(ValueError, match="k must be finite and >= 0"):
        theodorsen(-1.0)


def test_jones_within_three_percent():
    err = approximation_error(JONES_WAGNER)
    print(f"Jones C(k) error over k in [0, 2]: {err}")
    assert err["max_rel"] <= 0.03
    assert err["max_rel"] > 0.01  # it is an approximation; a zero error would mean a bug


def test_brunton_rowley_style_fit_within_half_percent_and_reproducible():
    err = approximation_error(BR_WAGNER)
    print(f"4th-order fit C(k) error over k in [0, 2]: {err}")
    assert err["max_rel"] <= 0.005
    refit = fit_theodorsen(4)
    np.testing.assert_allclose(refit.amplitudes, BR_WAGNER.amplitudes, rtol=1e-6)
    np.testing.assert_allclose(refit.rates, BR_WAGNER.rates, rtol=1e-6)
    # Wagner's phi(0) = 1/2 (C(inf) = 1/2) is held exactly
    assert BR_WAGNER.initial_value == pytest.approx(0.5, abs=1e-9)
    # higher order fits better
    assert approximation_error(fit_theodorsen(5))["max_rel"] < err["max_rel"]


def test_indicial_functions_match_notes_formulas():
    s = np.linspace(0, 40, 81)
    np.testing.assert_allclose(JONES_WAGNER.indicial(s),
                               1 - 0.165 * np.exp(-0.0455 * s) - 0.335 * np.exp(-0.3 * s))
    np.testing.assert_allclose(KUSSNER_TWO_TERM.indicial(s),
                               1 - 0.5 * np.exp(-0.13 * s) - 0.5 * np.exp(-s))
    np.testing.assert_allclose(
        KUSSNER_THREE_TERM.indicial(s),
        1 - 0.236 * np.exp(-0.058 * s) - 0.513 * np.exp(-0.364 * s) - 0.171 * np.exp(-2.42 * s))
    assert KUSSNER_TWO_TERM.initial_value == 0.0
    assert KUSSNER_THREE_TERM.initial_value == pytest.approx(0.08)


def test_frequency_response_is_laplace_of_indicial():
    # C(k) = p Phi(p) at p = ik; check by numerical Laplace transform at p = 0.3
    p = 0.3
    s = np.linspace(0, 400, 400001)
    phi = BR_WAGNER.indicial(s)
    laplace = np.trapezoid(phi * np.exp(-p * s), s) * p
    a, b = np.array(BR_WAGNER.amplitudes), np.array(BR_WAGNER.rates)
    assert laplace == pytest.approx(1 - np.sum(a * p / (p + b)), rel=1e-6)


def test_lag_model_validation():
    with pytest.raises(ValueError, match="rates must be > 0"):
        LagModel((0.5,), (-1.0,))
    with pytest.raises(ValueError, match="as many amplitudes as rates"):
        LagModel((0.5, 0.1), (1.0,))
    with pytest.raises(ValueError, match="order must be a positive integer"):
        fit_theodorsen(0)
    m = LagModel.from_dict(JONES_WAGNER.to_dict())
    assert m == JONES_WAGNER
