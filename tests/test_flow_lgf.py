"""Lattice Green's function values and the free-space Poisson solve."""

import math

import numpy as np
import pytest

from gustctrl.cache import CacheWarning
from gustctrl.flow import Grid
from gustctrl.flow.lgf import LGFPoisson, _lgf_quadrature, lgf_table
from gustctrl.studies.validation import case_lgf, case_poisson


def test_lgf_reference_values_far_field_and_symmetry():
    rows = case_lgf()
    assert all(r.passed for r in rows), [r for r in rows if not r.passed]


def test_lgf_satisfies_discrete_laplace_equation():
    g = _lgf_quadrature(40, 40)
    full = np.concatenate([g[:0:-1], g], axis=0)
    full = np.concatenate([full[:, :0:-1], full], axis=1)  # G on [-40, 40]^2
    lap = full[2:, 1:-1] + full[:-2, 1:-1] + full[1:-1, 2:] + full[1:-1, :-2] - 4 * full[1:-1, 1:-1]
    centre = lap.shape[0] // 2
    assert lap[centre, centre] == pytest.approx(1.0, abs=1e-12)
    lap[centre, centre] = 0.0
    assert np.abs(lap).max() < 1e-12


def test_lgf_cache_roundtrip(tmp_path, monkeypatch):
    monkeypatch.setenv("GUSTCTRL_CACHE", str(tmp_path))
    a = lgf_table(30, 20)
    assert any(tmp_path.iterdir())
    b = lgf_table(30, 20)
    np.testing.assert_array_equal(a, b)
    # a corrupt cache file is recomputed with a warning naming it, not trusted
    (entry,) = (tmp_path / "lgf").glob("*.npz")
    entry.write_bytes(b"garbage")
    with pytest.warns(CacheWarning, match=entry.name):
        np.testing.assert_allclose(lgf_table(30, 20), a, atol=1e-14)


def test_poisson_second_order_convergence():
    rows = case_poisson()
    order = rows[-1]
    assert order.passed, order
    errs = [r.computed for r in rows[:-1]]
    assert errs[0] > errs[1] > errs[2]


def test_poisson_is_linear_and_free_space():
    grid = Grid((-1.0, 1.0), (-0.5, 0.5), 0.05)
    solver = LGFPoisson(grid)
    rng = np.random.default_rng(1)
    a = np.zeros(grid.node_shape)
    b = np.zeros(grid.node_shape)
    a[1:-1, 1:-1] = rng.standard_normal((grid.nx - 1, grid.ny - 1))
    b[1:-1, 1:-1] = rng.standard_normal((grid.nx - 1, grid.ny - 1))
    np.testing.assert_allclose(
        solver.solve(2 * a - b), 2 * solver.solve(a) - solver.solve(b), atol=1e-12
    )
    # a point vortex: psi far away follows -(Gamma/2pi) ln r, not a wall-bounded solution
    w = np.zeros(grid.node_shape)
    i0, j0 = grid.nx // 2, grid.ny // 2
    w[i0, j0] = 1.0 / grid.dx**2
    psi = solver.solve(w)
    r1, r2 = 10 * grid.dx, 15 * grid.dx
    d = psi[i0 + 15, j0] - psi[i0 + 10, j0]
    assert d == pytest.approx(-math.log(r2 / r1) / (2 * math.pi), rel=2e-3)
    # batched input gives the same answer
    both = solver.solve(np.stack([a, b]))
    np.testing.assert_allclose(both[1], solver.solve(b), atol=1e-13)


def test_threaded_transforms_give_identical_streamfunction():
    # long runs may use scipy.fft.set_workers for speed; that must not change any number
    import scipy.fft

    grid = Grid((-1.0, 1.5), (-0.5, 0.5), 0.05)
    solver = LGFPoisson(grid)
    omega = np.random.default_rng(3).standard_normal(grid.node_shape)
    serial = solver.solve(omega)
    with scipy.fft.set_workers(2):
        threaded = solver.solve(omega)
    assert np.array_equal(serial, threaded)
