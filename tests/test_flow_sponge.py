"""The outflow sponge: circulation budget, locality, and argument checks."""

import numpy as np
import pytest

from gustctrl.flow import FlowSolver, Grid, OutflowSponge, cylinder


def _blob_solver(sponge):
    # a vortex patch drifting downstream with the free stream into the sponge band
    grid = Grid((-1.0, 3.0), (-1.0, 1.0), 0.05)
    s = FlowSolver(grid, body=None, Re=200.0, dt=0.02, sponge=sponge)
    x, y = grid.node_coords()
    omega = np.exp(-((x - 0.5) ** 2 + y**2) / 0.1**2)
    omega[0, :] = omega[-1, :] = omega[:, 0] = omega[:, -1] = 0.0
    s.set_vorticity(omega)
    return s


def test_sponge_accounts_for_the_circulation_it_removes():
    s = _blob_solver(OutflowSponge(width=1.5, efolds=10.0))
    gamma0 = s.circulation()
    s.step(150)  # the patch has crossed the band (x = 1.5..3) by t = 3
    assert s.circulation() < 1e-3 * gamma0
    # what left the grid is the sponge's to within the exp(-10) that got through
    assert s.removed_circulation == pytest.approx(gamma0, rel=2e-3)


def test_without_sponge_the_patch_piles_up_at_the_edge():
    s = _blob_solver(None)
    s.step(100)
    incoming = np.abs(s.omega).max()
    s.step(25)
    assert s.removed_circulation == 0.0
    # the central stencil half-blocks the edge: the last interior nodes overshoot
    assert np.abs(s.omega[-4:-1]).max() > 1.2 * incoming


def test_sponge_leaves_the_upstream_flow_untouched():
    grid = Grid((-1.0, 3.0), (-1.0, 1.0), 0.05)
    runs = []
    for sponge in (None, OutflowSponge(width=1.0)):
        s = FlowSolver(grid, body=cylinder(0.25, dx=0.05), Re=100.0, dt=0.02, sponge=sponge)
        s.step(10)  # the start-up vorticity has not reached x = 2 yet
        runs.append(s.omega.copy())
    # the heat kernel and the projection are global, so "untouched" means to round-off
    np.testing.assert_allclose(runs[1], runs[0], rtol=0, atol=1e-12 * np.abs(runs[0]).max())


def test_sponge_arguments_are_checked():
    with pytest.raises(ValueError, match="width"):
        OutflowSponge(width=0.0)
    with pytest.raises(ValueError, match="efolds"):
        OutflowSponge(efolds=float("nan"))
    with pytest.raises(ValueError, match="does not fit"):
        FlowSolver(Grid((-1.0, 1.0), (-1.0, 1.0), 0.05), body=None, dt=0.02,
                   sponge=OutflowSponge(width=5.0))
    with pytest.raises(TypeError, match="OutflowSponge"):
        FlowSolver(Grid((-1.0, 1.0), (-1.0, 1.0), 0.05), body=None, dt=0.02, sponge=2.0)
