"""The coarse-grid validation cases not covered elsewhere: plate refinement and cylinders.

These are the cases ``gustctrl validate`` runs; the full-resolution numbers are in
docs/validation.md. Each check carries its own tolerance (see gustctrl.studies.validation).
"""

from pathlib import Path

import numpy as np
import pytest

from gustctrl.flow import FlowSolver, Grid
from gustctrl.flow.bodies import cylinder
from gustctrl.studies.validation import (
    CYLINDER100,
    WakeRun,
    case_cylinder40,
    case_cylinder100,
    case_momentum,
    case_plate_convergence,
    impulse_balance,
    run_cases,
    shedding_cycles,
    shedding_stats,
)


@pytest.mark.parametrize("case", [case_plate_convergence, case_cylinder40, case_cylinder100,
                                  case_momentum])
@pytest.mark.slow
def test_coarse_validation_case_passes(case, tmp_path):
    if case is case_cylinder100:
        # through run_cases, which hands the resumable case its checkpoint folder; the
        # checkpoint is gone once the run completes
        rows = run_cases(["cylinder100"], "coarse", checkpoint_dir=tmp_path / "ck")
        assert rows and not list((tmp_path / "ck").iterdir())
    else:
        rows = case("coarse")
    failed = [f"{r.quantity}: {r.computed:.4g} vs {r.reference} ({r.tolerance})"
              for r in rows if not r.passed]
    assert rows and not failed


def test_the_recorded_full_re100_run_is_the_full_level_and_passes():
    # the history docs/validation.md quotes: its load refuses other settings, another
    # solver revision or another end time, so a change to CYLINDER100["full"] or to the
    # solver's forces without a rerun fails here
    history = (Path(__file__).parents[1] / "docs/results/cylinder100"
               / f"{CYLINDER100['full'].label}.npz")
    rows = case_cylinder100("full", history=history)
    assert len(rows) == 3 and all(r.passed for r in rows)


def test_the_last_stage_multiplier_alone_misses_the_momentum_balance():
    # what the force was before SOLVER_REVISION 2: short by ~1 % at nu dt/dx^2 = 0.2
    class LastStage(FlowSolver):
        force_definition = "last-stage"

    def gap(cls):
        dx = 0.05
        s = cls(Grid((-3.0, 4.0), (-2.5, 2.5), dx), body=cylinder(0.5, dx=dx), Re=40.0,
                dt=0.4 * dx)
        return impulse_balance(s, 20)

    assert gap(FlowSolver) < 1e-12
    assert gap(LastStage) > 5e-3


def test_a_pitching_plate_needs_the_stage_force_in_its_own_frame():
    # stage 1 acts half a step earlier, at another angle; combined unrotated, the
    # lab-frame momentum balance is four times worse than the scheme's own O(dt^2) gap
    from gustctrl.flow.motion import PitchRamp

    def gap(rotate):
        dx = 0.03
        s = FlowSolver(Grid((-1.44, 2.16), (-0.96, 0.96), dx), Re=200.0, dt=0.4 * dx,
                       pivot=-0.25, motion=PitchRamp(2.0, t_start=0.0))
        if not rotate:  # stage 1's multiplier taken as if it acted at the end's angle
            combine = s.scheme.step_force
            s.scheme.step_force = lambda z1, z2, z3, angles, definition: combine(
                z1, z2, z3, (angles[1], angles[1]), definition)
        return impulse_balance(s, 40)

    assert gap(True) < 1e-3 < gap(False)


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
    # cycle by cycle: a drag that settles exponentially shows up in the per-cycle means
    periods, cycle_cd = shedding_cycles(t, cl, cd + 0.1 * np.exp(-(t - 40.0) / 6.0), 40.0)
    np.testing.assert_allclose(periods, 1 / 0.165, rtol=1e-4)
    assert len(cycle_cd) == sh.cycles and np.all(np.diff(cycle_cd) < 0)
    assert cycle_cd[-1] - 1.35 < 0.3 * (cycle_cd[0] - 1.35)


def _wake_solver(dt=0.02, sponge_width=1.0):
    from gustctrl.flow import FlowSolver, Grid, OutflowSponge
    from gustctrl.flow.bodies import cylinder
    from gustctrl.gusts import Gust

    return FlowSolver(Grid((-1.0, 3.0), (-1.0, 1.0), 0.05), body=cylinder(0.5, dx=0.05),
                      Re=100.0, dt=dt, sponge=OutflowSponge(width=sponge_width),
                      forcing=[Gust(Dx=0.0, Dy=0.3, x0=1.0, y0=0.3, sigma_x=0.3,
                                    sigma_y=0.3, t0=0.2, sigma_t=0.1, strength=1.0)])


def test_a_checkpointed_run_resumes_to_the_same_record(tmp_path):
    import numpy as np

    from gustctrl.flow import FlowState
    from gustctrl.studies.validation import _history

    straight = _history(_wake_solver(), 30)
    ck = tmp_path / "run.npz"
    # "interrupted" after step 20: the last checkpoint holds steps 1..10 and 11..20
    first = _history(_wake_solver(), 20, checkpoint=ck, every=10)
    assert FlowState.load(ck).step == 10 and len(first["t"]) == 20
    resumed_solver = _wake_solver()
    resumed = _history(resumed_solver, 30, checkpoint=ck, every=10)
    for k in straight:
        assert np.array_equal(straight[k], resumed[k]), k
    assert resumed_solver.removed_circulation == _wake_solver_removed(30)


def _wake_solver_removed(n):
    s = _wake_solver()
    for _ in range(n):
        s.step()
    return s.removed_circulation


def test_a_checkpoint_of_another_run_or_without_its_record_is_refused(tmp_path):
    from gustctrl.flow import FlowState
    from gustctrl.studies.validation import _history

    ck = tmp_path / "run.npz"
    _history(_wake_solver(), 12, checkpoint=ck, every=5)
    with pytest.raises(ValueError, match="dt"):
        _history(_wake_solver(dt=0.01), 20, checkpoint=ck)
    with pytest.raises(ValueError, match="sponge"):
        _history(_wake_solver(sponge_width=0.5), 20, checkpoint=ck)
    state = FlowState.load(ck)
    state.history = {k: v[:-1] for k, v in state.history.items()}
    state.save(ck)
    with pytest.raises(ValueError, match="no complete record"):
        _history(_wake_solver(), 20, checkpoint=ck)


def test_a_wake_history_of_another_solver_revision_is_refused(tmp_path):
    run = WakeRun(dx=0.05, edge=22.0, sponge=10.0, t_end=0.04, window=0.02)
    t, cl, cd = np.array([0.02, 0.04]), np.array([0.1, 0.2]), np.array([1.3, 1.4])
    run.save(tmp_path / "h.npz", t, cl, cd)
    assert np.array_equal(run.load(tmp_path / "h.npz")[2], cd)
    # a history written before the revision was recorded holds revision-1 forces
    np.savez(tmp_path / "old.npz", t=t, cl=cl, cd=cd, **run._settings())
    with pytest.raises(ValueError, match="solver revision 1"):
        run.load(tmp_path / "old.npz")
    with pytest.raises(ValueError, match="not the run"):
        WakeRun(dx=0.05, edge=30.0, sponge=10.0, t_end=0.04, window=0.02).load(
            tmp_path / "h.npz")


def test_resampling_a_node_field_onto_a_finer_grid_is_second_order():
    coarse, fine = Grid((-1.0, 1.0), (-1.0, 1.0), 0.05), Grid((-1.0, 1.0), (-1.0, 1.0), 0.02)

    def blob(g):
        x, y = g.node_coords()
        return np.exp(-((x - 0.1) ** 2 + y**2) / 0.08)

    errors = []
    for dx in (0.1, 0.05):
        src = Grid((-1.0, 1.0), (-1.0, 1.0), dx)
        errors.append(np.abs(fine.resample(blob(src), src) - blob(fine)).max())
    assert errors[1] < 0.3 * errors[0] and errors[1] < 0.02
    # the integral (for vorticity: the circulation) is kept
    on_fine = fine.resample(blob(coarse), coarse)
    assert on_fine.sum() * 0.02**2 == pytest.approx(blob(coarse).sum() * 0.05**2, rel=1e-3)
    with pytest.raises(ValueError, match="node shape"):
        fine.resample(blob(fine), coarse)


def test_a_sequenced_wake_run_starts_from_the_coarse_flow_at_its_time(tmp_path):
    from gustctrl.flow import FlowState

    box = dict(edge=4.0, sponge=1.0, window=0.2, ylim=1.5)
    coarse = WakeRun(dx=0.1, t_end=0.4, **box)
    _, _, cd_coarse = coarse.run(keep={0.4: tmp_path / "s.npz"})
    seed = FlowState.load(tmp_path / "s.npz")
    assert seed.t == pytest.approx(0.4) and seed.meta["grid"]["dx"] == 0.1
    fine = WakeRun(dx=0.05, t_end=0.6, seed_dx=0.1, seed_t=0.4, **box)
    assert fine.label == "dx0.05_edge4_sponge1_ylim1.5_from0.1_at0.4"
    assert fine.seed_run == coarse
    t, _, cd = fine.run(seed=seed)
    assert len(t) == 10 and t[0] == pytest.approx(0.42) and t[-1] == pytest.approx(0.6)
    # the same flow, finer: the drag carries on from the coarse run's (within 30 %)
    assert abs(cd[-1] - cd_coarse[-1]) < 0.3 * abs(cd_coarse[-1])
    # without a seed the coarse run is run first
    assert np.array_equal(fine.run()[2], cd)
    with pytest.raises(ValueError, match="starts from rest"):
        coarse.run(seed=seed)
    with pytest.raises(ValueError, match="not the run"):
        WakeRun(dx=0.05, t_end=0.6, seed_dx=0.1, seed_t=0.3, **box).run(seed=seed)
    with pytest.raises(ValueError, match="not the run"):
        WakeRun(dx=0.05, t_end=0.6, seed_dx=0.2, seed_t=0.4, **box).run(seed=seed)
    # the seed's box, body and sponge are checked as FlowSolver.set_state checks them
    other = {**box, "ylim": 1.0}
    with pytest.raises(ValueError, match=r"not the run.*saved with grid"):
        WakeRun(dx=0.05, t_end=0.6, seed_dx=0.1, seed_t=0.4, **other).run(seed=seed)
    with pytest.raises(ValueError, match=r"not the run.*saved with body"):
        WakeRun(dx=0.05, t_end=0.6, seed_dx=0.1, seed_t=0.4, spacing=1.0, **box).run(seed=seed)
    # resumably: the coarse state is made in the work folder, kept, and reused
    work = tmp_path / "work"
    assert np.array_equal(fine.run_resumable(work)[2], cd)
    kept = coarse.state_path(work, 0.4)
    assert sorted(p.name for p in work.iterdir()) == [kept.name]
    assert np.array_equal(FlowState.load(kept).omega, seed.omega)
    made = kept.stat().st_mtime_ns
    assert np.array_equal(fine.run_resumable(work, keep=(0.5,))[2], cd)
    assert kept.stat().st_mtime_ns == made and fine.state_path(work, 0.5).exists()
