"""The coarse-grid validation cases not covered elsewhere: plate refinement and cylinders.

These are the cases ``gustctrl validate`` runs; the full-resolution numbers are in
docs/validation.md. Each check carries its own tolerance (see gustctrl.flow.validation).
"""

import pytest

from gustctrl.flow.validation import (
    case_cylinder40,
    case_cylinder100,
    case_plate_convergence,
    shedding_stats,
)


@pytest.mark.parametrize("case", [case_plate_convergence, case_cylinder40, case_cylinder100])
def test_coarse_validation_case_passes(case):
    rows = case("coarse")
    failed = [f"{r.quantity}: {r.computed:.4g} vs {r.reference} ({r.tolerance})"
              for r in rows if not r.passed]
    assert rows and not failed


def test_shedding_stats_recovers_a_known_signal():
    import numpy as np

    t = np.arange(0.0, 100.0, 0.01)
    cl = 0.33 * np.sin(2 * np.pi * 0.165 * t) + 0.01
    cd = 1.35 + 0.01 * np.sin(4 * np.pi * 0.165 * t)
    sh = shedding_stats(t, cl, cd, 40.0)
    assert sh.strouhal == pytest.approx(0.165, rel=1e-4)
    assert sh.cl_amplitude == pytest.approx(0.33, rel=1e-3)
    assert sh.mean_cd == pytest.approx(1.35, abs=1e-3)
    assert sh.cycles >= 8
