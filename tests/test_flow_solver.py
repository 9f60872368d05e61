"""The IBPM solver on coarse grids: symmetry, signs, added mass, Kelvin, states, errors."""

import math

import numpy as np
import pytest

from gustctrl.flow import (
    FixedAngle,
    FlowSolver,
    FlowState,
    Grid,
    SolverDivergedError,
    StabilityError,
    ZeroOrderHoldPitch,
    cylinder,
)
from gustctrl.gusts import Gust
from gustctrl.studies.validation import case_added_mass, case_lamb_oseen, case_plate

COARSE = Grid((-1.395, 2.175), (-0.885, 0.885), 0.03)


def test_plate_symmetry_lift_sign_and_kelvin():
    rows = case_plate("coarse")
    assert all(r.passed for r in rows), [r for r in rows if not r.passed]


def test_added_mass_jump_quarter_chord_and_none_at_mid_chord():
    rows = case_added_mass("coarse")
    assert all(r.passed for r in rows), [r for r in rows if not r.passed]


def test_lamb_oseen_viscous_decay():
    rows = case_lamb_oseen("coarse")
    assert all(r.passed for r in rows), [r for r in rows if not r.passed]


def test_schur_complement_is_well_conditioned():
    s = FlowSolver(COARSE, dt=0.012)
    assert s.constraint.schur_cond < 1e3


def test_no_slip_holds_at_the_body_points():
    motion = ZeroOrderHoldPitch()
    s = FlowSolver(COARSE, dt=0.012, motion=motion, pivot=-0.25)
    motion.hold(0.0, 3.0)
    s.step(20)
    rhs = s.projection.rhs(*s.angles()).numpy()
    assert np.abs(s.slip()).max() < 1e-10 * np.abs(rhs).max()
    # the streamfunction the step carries is that of its vorticity
    np.testing.assert_allclose(s.psi, s.poisson.solve(s.omega), atol=1e-12)


def test_zero_acceleration_hold_equals_fixed_angle():
    a = FlowSolver(COARSE, dt=0.012, motion=FixedAngle(0.0))
    b = FlowSolver(COARSE, dt=0.012, motion=ZeroOrderHoldPitch())
    a.step(15)
    b.step(15)
    np.testing.assert_array_equal(a.omega, b.omega)


def test_same_inputs_give_bit_identical_runs():
    def run():
        m = ZeroOrderHoldPitch()
        s = FlowSolver(COARSE, dt=0.012, motion=m, forcing=[Gust(Dx=0.3, Dy=0.2, t0=0.1,
                                                                      strength=1.0)])
        out = []
        for k in range(6):
            m.hold(s.t, [1.0, -2.0, 0.5, 3.0, 0.0, -1.0][k])
            out.append(s.step(3).cl)
        return np.array(out), s.omega

    (c1, w1), (c2, w2) = run(), run()
    np.testing.assert_array_equal(c1, c2)
    np.testing.assert_array_equal(w1, w2)


def test_state_save_load_continues_identically(tmp_path):
    m = ZeroOrderHoldPitch()
    s = FlowSolver(COARSE, dt=0.012, motion=m, pivot=-0.25)
    m.hold(0.0, 2.0)
    s.step(10)
    path = s.get_state().save(tmp_path / "state.npz")
    copy = s.get_state()
    ref = s.step(10).cl
    m2 = ZeroOrderHoldPitch()
    s2 = FlowSolver(COARSE, dt=0.012, motion=m2, pivot=-0.25)
    s2.set_state(FlowState.load(path))
    assert s2.step(10).cl == ref
    s.set_state(copy)  # in-memory copy restores too
    assert s.step(10).cl == ref


def test_state_mismatch_and_corrupt_file_are_refused(tmp_path):
    s = FlowSolver(COARSE, dt=0.012)
    state = s.get_state()
    other = FlowSolver(COARSE, dt=0.006)
    with pytest.raises(ValueError, match="dt"):
        other.set_state(state)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a state")
    with pytest.raises(ValueError, match="not a readable"):
        FlowState.load(bad)


def test_unstable_time_step_is_refused_with_the_limit():
    with pytest.raises(StabilityError, match=r"Courant number .* limit 0.5"):
        FlowSolver(COARSE, dt=0.03)


def test_divergence_raises_with_step_and_time_and_keeps_last_good_state():
    huge = Gust(
        Dx=50.0, Dy=50.0, x0=-0.2, y0=0.05, sigma_x=0.05, sigma_y=0.05, t0=0.3, sigma_t=0.05,
        strength=1.0,
    )
    s = FlowSolver(COARSE, dt=0.012, forcing=[huge])
    with pytest.raises(SolverDivergedError) as info:
        s.step(200)
    assert info.value.step > 0 and info.value.t > 0
    assert np.isfinite(s.omega).all()
    assert s.step_count == info.value.step - 1 > 0


def test_gust_impulse_is_applied_in_the_inertial_frame():
    """The vorticity source of a gust carries its lab impulse whatever the plate angle."""
    g = Gust(Dx=1.2, Dy=-0.7, x0=-0.6, y0=0.1, sigma_x=0.08, sigma_y=0.08, t0=0.0, strength=1.0)
    for alpha in (0.0, 0.4):
        s = FlowSolver(COARSE, dt=0.012, motion=FixedAngle(alpha), pivot=-0.25, forcing=[g])
        src = s.gust_forcing.curl(s.forcings, np.array([0.0]), np.array([alpha]))[0].numpy()
        xb, yb = COARSE.node_coords()
        area = COARSE.dx**2
        pb = np.array([(yb * src).sum() * area, -((xb - s.pivot) * src).sum() * area])
        c, sn = math.cos(alpha), math.sin(alpha)
        lab = np.array([c * pb[0] - sn * pb[1], sn * pb[0] + c * pb[1]])
        expected = np.array([g.Dx, g.Dy]) * g.amplitude(0.0) * math.pi * g.sigma_x * g.sigma_y
        np.testing.assert_allclose(lab, expected, rtol=2e-3)


def test_cylinder_runs_with_drag_and_no_lift():
    grid = Grid((-2.0, 4.0), (-2.0, 2.0), 0.1)
    s = FlowSolver(grid, body=cylinder(0.5, dx=0.1), Re=40.0, dt=0.04)
    out = s.step(100)
    assert 1.3 < out.cd < 2.5
    assert abs(out.cl) < 1e-8


def test_pressure_jump_is_smooth_and_integrates_to_normal_force():
    s = FlowSolver(COARSE, dt=0.012, motion=FixedAngle(math.radians(5)))
    s.step(50)
    cdp = s.pressure_jump()
    inner = cdp[3:-3]
    # no point-to-point (grid-scale) oscillation: second differences << the signal range
    assert np.abs(np.diff(inner, 2)).max() < 0.05 * np.ptp(inner)
    normal = s.traction(frame="body")[:, 1] @ s.body.ds / 0.5
    assert cdp @ s.body.ds == pytest.approx(normal, rel=1e-12)
    assert normal < 0  # nose-down plate: negative lift
    with pytest.raises(ValueError, match="on the plate"):
        s.pressure_jump([0.7])


def test_user_force_field_and_user_point_body():
    """Any object with force(x, y, t) and active(t) forces the flow; a user point set that
    equals the plate's points behaves exactly like the plate."""
    from gustctrl.flow import plate, point_body

    class Uniform:
        def active(self, t):
            return t < 0.1

        def force(self, x, y, t):
            return np.zeros_like(x), np.where(np.abs(x + 0.8) < 0.1, 1.0, 0.0)

    ref = plate(dx=COARSE.dx)
    a = FlowSolver(COARSE, dt=0.012, forcing=[Uniform()])
    b = FlowSolver(COARSE, dt=0.012, body=point_body(ref.points, ref.ds), forcing=[Uniform()])
    a.step(10)
    b.step(10)
    assert np.abs(a.omega).max() > 0
    np.testing.assert_allclose(a.omega, b.omega, atol=1e-12)
    assert a.output().cl == pytest.approx(b.output().cl, abs=1e-12)
    with pytest.raises(TypeError, match="force"):
        FlowSolver(COARSE, dt=0.012, forcing=[object()])


@pytest.mark.slow
def test_setup_memory_does_not_scale_with_points_times_nodes():
    # dense (2 x points) x nodes operators would take ~0.5 GB here (and tens of GB on the
    # fine cylinder grids of benchmarks/cylinder_domain_study.py); the set-up works on
    # windows around the body and on bounded chunks of Poisson solves instead
    import tracemalloc

    from gustctrl.flow import FlowSolver, Grid, cylinder

    grid = Grid((-2.0, 16.0), (-2.0, 2.0), 0.025)
    body = cylinder(0.5, dx=0.025)
    dense_bytes = 3 * 2 * body.n * grid.node_shape[0] * grid.node_shape[1] * 8
    tracemalloc.start()
    try:
        FlowSolver(grid, body=body, Re=100.0, dt=0.01, use_cache=False)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert dense_bytes > 4e8
    assert peak < 2e8, f"set-up peaked at {peak / 1e6:.0f} MB"


def test_windowed_schur_complements_equal_a_dense_build():
    # the set-up builds them on windows around the body; over the whole grid, one unit
    # point force at a time, they must come out the same
    from gustctrl.flow import FlowSolver, Grid, cylinder

    dx = 0.05
    s = FlowSolver(Grid((-2.0, 4.0), (-1.5, 1.5), dx), body=cylinder(0.5, dx=dx), Re=100.0,
                   dt=0.4 * dx)
    g, nb = s.grid, s.body.n
    ds2 = np.concatenate([s.body.ds, s.body.ds])
    n_u = g.xface_shape[0] * g.xface_shape[1]
    zero, half = [], []
    for k in range(2 * nb):
        faces = s.constraint.interp.T[:, [k]].toarray().ravel() * ds2[k] / dx**2  # R e_k
        source = g.curl(faces[:n_u].reshape(g.xface_shape), faces[n_u:].reshape(g.yface_shape))
        zero.append(s.constraint.ec @ s.poisson.solve(source).ravel())
        half.append(s.constraint.ec @ s.poisson.solve(s.half_if.apply(source)).ravel())
    for dense, windowed in ((np.array(zero).T, s.constraint.s_zero_inv),
                             (np.array(half).T, s.constraint.s_half_inv)):
        inv = np.linalg.pinv(dense, rcond=1e-12)
        assert np.abs(inv - windowed).max() < 1e-10 * np.abs(windowed).max()


def test_force_definition_changes_the_reported_force_not_the_flow():
    step = FlowSolver(COARSE, dt=0.012, motion=FixedAngle(math.radians(10.0)))
    last = FlowSolver(COARSE, dt=0.012, motion=FixedAngle(math.radians(10.0)))
    last.force_definition = "last-stage"
    for _ in range(10):
        a, b = step.step(), last.step()
    np.testing.assert_array_equal(step.omega, last.omega)
    assert a.cl != b.cl and abs(a.cl - b.cl) < 0.05 * abs(a.cl)  # revision 1 vs 2: a few %
    last.force_definition = "nonsense"
    with pytest.raises(ValueError, match="force_definition"):
        last.step()
