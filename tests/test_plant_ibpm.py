"""The IBPM gust plant on a coarse grid: timing, limits, refusals, determinism, sensors."""

import json
import math

import numpy as np
import pytest
from plant_contract import assert_pitch_limit_ends_the_run

from gustctrl.flow import Grid, SolverDivergedError
from gustctrl.gusts import Gust, GustSequence, sample_gusts
from gustctrl.plant.ibpm import IBPMPlant

COARSE = Grid((-1.395, 2.175), (-0.885, 0.885), 0.03)


@pytest.fixture(scope="module")
def plants():
    return {p: IBPMPlant(pivot=p, grid=COARSE) for p in ("mid", "quarter")}


def _gusts(seed=3, n=1):
    return sample_gusts(n, np.random.default_rng(seed))


def test_reset_starts_from_developed_symmetric_flow(plants):
    plant = plants["mid"]
    assert plant.dt_control == pytest.approx(0.03)
    assert plant.warmup_report["cd_change_last_unit"] < 1e-4
    m = plant.reset(_gusts())
    assert m.t == 0.0 and m.alpha == 0.0 and m.alpha_dot == 0.0 and m.action == 0.0
    assert abs(m.cl) < 1e-8 and m.cd > 0
    assert m.observation().shape == (12,)
    np.testing.assert_allclose(m.cdp, 0.0, atol=1e-8)
    json.dumps(plant.config())


def test_same_gusts_and_actions_give_bit_identical_measurements(plants):
    plant = plants["quarter"]
    actions = [0.0, 3.0, -10.0, 25.0, 1.5, -0.5, 0.0, 7.0]

    def run():
        plant.reset(_gusts(seed=5))
        return np.array([plant.step(a)[0].observation() for a in actions])

    np.testing.assert_array_equal(run(), run())


def test_saturation_and_refusal_of_non_finite_commands(plants):
    plant = plants["mid"]
    plant.reset(_gusts())
    m, cut = plant.step(50.0)
    assert m.action == 10.0 and not cut
    m, _ = plant.step(-1e9)
    assert m.action == -10.0
    before = plant.snapshot()
    for bad in (float("nan"), float("inf"), -float("inf")):
        with pytest.raises(ValueError, match="finite"):
            plant.step(bad)
    after = plant.snapshot()
    np.testing.assert_array_equal(before.flow.omega, after.flow.omega)
    assert before.motion == after.motion and after.steps == before.steps


def test_pitch_limit_ends_the_run_until_reset(plants):
    plant = plants["mid"]
    plant.reset(GustSequence())
    assert_pitch_limit_ends_the_run(plant, max_steps=60)
    assert plant.reset().alpha == 0.0


def test_zero_order_hold_kinematics_are_exact(plants):
    plant = plants["quarter"]
    plant.reset()
    a = [2.0, -1.0, 4.0]
    m = None
    for x in a:
        m, _ = plant.step(x)
    dt = plant.dt_control
    # exact integration of a piecewise-constant acceleration
    alpha_dot = dt * sum(a)
    alpha = sum(x * dt * dt * (len(a) - k - 0.5) for k, x in enumerate(a))
    assert m.alpha_dot == pytest.approx(alpha_dot, rel=1e-12)
    assert m.alpha == pytest.approx(alpha, rel=1e-12)


def test_quarter_chord_added_mass_jump_and_none_at_mid_chord(plants):
    jumps = {p: plant.added_mass_jump() for p, plant in plants.items()}
    # coarse grid: the regularised plate is ~2 dx longer than c, hence the looser bound
    assert jumps["quarter"] == pytest.approx(-math.pi / 8, rel=0.2)
    assert abs(jumps["mid"]) < 0.1 * math.pi / 8


def test_snapshot_restore_branches_a_run(plants):
    plant = plants["mid"]
    plant.reset(_gusts(seed=11))
    for _ in range(5):
        plant.step(1.0)
    snap = plant.snapshot()
    ref = [plant.step(a)[0].cl for a in (2.0, -3.0, 0.0)]
    plant.restore(snap)
    assert [plant.step(a)[0].cl for a in (2.0, -3.0, 0.0)] == ref


def test_out_of_box_gust_is_refused_naming_the_parameter(plants):
    with pytest.raises(ValueError, match="x0"):
        plants["mid"].reset(GustSequence((Gust(x0=-3.0),)))
    with pytest.raises(ValueError, match="sigma_x"):
        Gust(sigma_x=0.0)
    with pytest.raises(ValueError, match="Dy"):
        Gust(Dy=float("nan"))


def test_diverged_solver_raises_and_leaves_the_plant_state_untouched(plants):
    plant = plants["mid"]
    monster = Gust(Dx=300.0, Dy=300.0, x0=-0.6, y0=0.0, sigma_x=0.05, sigma_y=0.05, t0=0.05,
                   sigma_t=0.05, strength=1.0)
    plant.reset(GustSequence((monster,)))
    with pytest.raises(SolverDivergedError):
        for _ in range(40):
            before = plant.snapshot()
            plant.step(0.0)
    after = plant.snapshot()
    np.testing.assert_array_equal(before.flow.omega, after.flow.omega)
    assert np.isfinite(after.flow.omega).all() and after.steps == before.steps


@pytest.mark.slow
def test_pressure_taps_are_smooth_in_space_and_time(plants):
    plant = plants["mid"]
    plant.reset(sample_gusts(1, np.random.default_rng(2), strength=0.2))
    worst = np.zeros(plant.n_sensors)
    for k in range(50):
        plant.step(3.0 * math.cos(0.3 * k))
        worst = np.maximum(worst, plant.tap_roughness())
    # the taps 0.05 c from the edges sit on the (physical) edge singularity, and the next
    # ones still see its curvature on this coarse grid
    assert worst[2:-2].max() < 0.04, worst
    assert worst[1:-1].max() < 0.1, worst
    # in time, under a smooth command and no gust: no step-to-step jitter
    plant.reset()
    hist = np.array([plant.step(5.0 * math.sin(0.2 * k))[0].cdp for k in range(40)])
    assert np.abs(np.diff(hist, 2, axis=0)).max() < 0.05 * np.ptp(hist)


def test_lift_decomposition_adds_up_and_matches_the_added_mass_formula(plants):
    from gustctrl.plant.decomposition import added_mass_lift, decompose_lift

    plant = plants["quarter"]
    gusts = _gusts(seed=4)
    plant.reset(gusts)
    ref = [plant.step(0.0)[0].cl for _ in range(12)]
    plant.reset(gusts)
    actions = [3.0 * math.cos(0.5 * k) for k in range(12)]
    ms = [plant.step(a)[0] for a in actions]
    cl = np.array([m.cl for m in ms])
    alpha = np.array([m.alpha for m in ms])
    rate = np.array([m.alpha_dot for m in ms])
    parts = decompose_lift(cl, alpha, rate, np.array(actions), np.array(ref), d=plant.pivot)
    total = parts["added_mass"] + parts["gust"] + parts["circulatory"]
    np.testing.assert_allclose(total, cl, atol=1e-14)
    np.testing.assert_allclose(parts["added_mass_alpha_ddot"],
                               -math.pi / 8 * np.array(actions) * np.cos(alpha))
    accel, _ = added_mass_lift(alpha, rate, np.array(actions), -0.25, exact=True)
    np.testing.assert_allclose(
        accel, parts["added_mass_alpha_ddot"] + 0.125 * math.pi * rate**2 * np.sin(alpha))
    with pytest.raises(ValueError, match="cl_uncontrolled"):
        decompose_lift(cl, alpha, rate, np.array(actions), np.array(ref[:5]), d=-0.25)


@pytest.mark.slow
def test_render_and_animation_are_written(plants, tmp_path):
    from gustctrl.vorticity_plots import FrameRecorder, animate

    plant = plants["mid"]
    rec = FrameRecorder(plant, every=2)
    rec.reset(_gusts())
    for k in range(6):
        rec.step(2.0 * math.sin(k))
    assert len(rec.frames) == 4
    plant.render(tmp_path / "w.png")
    animate(rec, tmp_path / "a.gif", fps=4)
    assert (tmp_path / "w.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "a.gif").read_bytes()[:6] in (b"GIF89a", b"GIF87a")


def test_a_plant_from_its_config_is_the_plant_from_keywords(plants):
    from gustctrl.plant.ibpm import IBPMConfig

    cfg = IBPMConfig(pivot="quarter", grid=COARSE)
    plant = IBPMPlant(cfg)
    assert plant.settings == plants["quarter"].settings == cfg
    assert plant.config() == plants["quarter"].config()
    assert plant.solver.config == cfg.flow()
    with pytest.raises(TypeError, match="'substep'"):
        IBPMPlant(pivot="mid", grid=COARSE, substep=3)
