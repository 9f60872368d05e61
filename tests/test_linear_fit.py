"""The empirical-model machinery without the flow solver: the fast lift recursion, the
least-squares fit on synthetic data, the stored fitted preset, the response cache and the
comparison inputs (gustctrl.studies.linear_fit, responses, compare)."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from gustctrl.aero.models import FITTED_PATH, PRESETS, AeroModel, resolve_model
from gustctrl.aero.theodorsen import LagModel
from gustctrl.cache import CacheWarning
from gustctrl.gusts import PAPER_GUST_STRENGTH, Gust, GustSequence
from gustctrl.linear import analysis
from gustctrl.plant.linear import LinearPlant
from gustctrl.studies import linear_fit as fit
from gustctrl.studies.linear_compare import comparison_inputs, p_loop_growth
from gustctrl.studies.responses import record, relative_error

GUST = GustSequence((Gust(Dx=1.2, Dy=0.5, y0=0.05, sigma_x=0.08, sigma_y=0.08, t0=0.5,
                          strength=0.02),))

# a "true" model unlike the classical one, for the synthetic fit
TRUTH = AeroModel(wagner=LagModel((0.05, 0.4), (0.08, 0.5)), kussner=LagModel((0.6, 0.2),
                  (0.3, 2.0)), lift_slope=4.8, added_mass_scale=1.1, downwash_point=-0.1,
                  gust_point=-0.55, name="truth")


@pytest.mark.parametrize("pivot", ["mid", "quarter"])
@pytest.mark.parametrize("model", ["classical", TRUTH])
def test_fast_recursion_matches_the_plant(pivot, model):
    actions = fit.pulse_train(150) + 0.3 * np.sin(np.arange(150) / 4)
    plant = LinearPlant(pivot, model=model)
    for gusts in (None, GUST):
        r = record(plant, actions, gusts)
        np.testing.assert_allclose(fit.model_cl(model, pivot, actions, gusts), r.cl,
                                   rtol=0, atol=1e-12)
    # the gust point moves the upwash sample point of the plant
    assert plant.config()["upwash_point"] == [resolve_model(model).gust_point, 0.0]


@pytest.mark.slow
def test_fit_recovers_a_known_model_from_its_own_responses():
    runs = [record(LinearPlant("mid", model=TRUTH), fit.step_and_hold(300), label="hold"),
            record(LinearPlant("mid", model=TRUTH), fit.pulse_train(150), label="p-mid"),
            record(LinearPlant("quarter", model=TRUTH), fit.pulse_train(150), label="p-q"),
            record(LinearPlant("mid", model=TRUTH), np.zeros(100), GUST, label="gust")]
    check = [record(LinearPlant("quarter", model=TRUTH), fit.smooth_manoeuvre(), label="s")]
    res = fit.fit_model(runs, "classical", prior=0.0, check=check)
    for label, e in res.errors.items():
        assert e["fitted"] < 1e-3, (label, e)
        assert e["classical"] > 0.05, (label, e)
    f = res.model
    assert f.lift_slope == pytest.approx(TRUTH.lift_slope, rel=2e-2)
    assert f.added_mass_scale == pytest.approx(TRUTH.added_mass_scale, rel=1e-3)
    assert f.downwash_point == pytest.approx(TRUTH.downwash_point, abs=5e-3)
    assert f.gust_point == pytest.approx(TRUTH.gust_point, abs=5e-3)
    assert res.success and "lift_slope" in res.table()
    json.dumps(res.to_dict())


def test_fixed_parameters_are_held_and_checked():
    runs = [record(LinearPlant("quarter", model=TRUTH), fit.pulse_train(150), label="p")]
    res = fit.fit_model(runs, "classical", fixed={"lift_slope": 5.0, "gust_point": -0.5})
    assert res.model.lift_slope == 5.0 and res.model.gust_point == -0.5
    assert res.errors["p"]["fitted"] < res.errors["p"]["classical"]
    with pytest.raises(ValueError, match="unknown parameter"):
        fit.fit_model(runs, fixed={"slope": 5.0})
    with pytest.raises(ValueError, match="lift_slope must lie in"):
        fit.fit_model(runs, fixed={"lift_slope": -1.0})
    with pytest.raises(ValueError, match="prior"):
        fit.fit_model(runs, prior=-1.0)
    with pytest.raises(ValueError, match="at least one"):
        fit.fit_model([])


def test_settled_lift_slope_of_a_hold():
    r = record(LinearPlant("mid", model=TRUTH), fit.step_and_hold(500))
    s = fit.settled_lift_slope(r)
    # TRUTH's slowest lag (rate 0.08 per semichord) has all but decayed after 15 time units
    phi = TRUTH.wagner.indicial(2 * r.t[-1])
    assert s["lift_slope"] == pytest.approx(TRUTH.lift_slope * phi, rel=1e-3)
    assert s["change"] < 0.02
    with pytest.raises(ValueError, match="too short"):
        fit.settled_lift_slope(record(LinearPlant("mid"), fit.step_and_hold(50)))


def test_stored_fitted_preset_is_consistent():
    data = json.loads(FITTED_PATH.read_text())
    model = PRESETS["fitted"]
    assert model == replace(AeroModel.from_dict(data["model"]), name="fitted")
    assert fit.load_fitted().lift_slope == model.lift_slope
    # the fitted lift slope is the settled IBPM value, well below 2 pi at Re = 200
    assert 0.6 * 2 * math.pi < model.lift_slope < 0.85 * 2 * math.pi
    for label, e in data["errors"].items():
        assert e["fitted"] < e["classical"], label
    # the stored stability ranges are what the code computes from the stored model
    for pivot in ("mid", "quarter"):
        got = analysis.stable_gain_range(pivot, "fitted").intervals
        np.testing.assert_allclose(got, data["stability"][pivot]["fitted"], rtol=1e-6)
    plant = LinearPlant("quarter", model="fitted")
    plant.reset(GUST)
    assert np.isfinite(plant.step(1.0)[0].cl)
    assert plant.sampled.Da[0] == pytest.approx(-math.pi / 8 * model.added_mass_scale)


def test_missing_fitted_file_gives_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"fit_linear\.py"):
        fit.load_fitted(tmp_path / "none.json")


def test_record_caches_by_plant_actions_and_gusts(tmp_path, monkeypatch):
    monkeypatch.setenv("GUSTCTRL_CACHE", str(tmp_path))
    plant = LinearPlant("quarter")
    a = fit.smooth_manoeuvre(70)
    first = record(plant, a, GUST, use_cache=True)
    files = list((tmp_path / "responses").glob("*.npz"))
    assert len(files) == 1
    again = record(plant, a, GUST, use_cache=True)
    np.testing.assert_array_equal(first.cl, again.cl)
    # another input is another entry; a damaged entry is recomputed
    record(plant, 2 * a, GUST, use_cache=True)
    assert len(list((tmp_path / "responses").glob("*.npz"))) == 2
    files[0].write_bytes(b"garbage")
    with pytest.warns(CacheWarning, match=files[0].name):
        np.testing.assert_array_equal(record(plant, a, GUST, use_cache=True).cl, first.cl)
    with pytest.raises(ValueError, match="finite"):
        record(plant, [0.0, math.nan])
    with pytest.raises(ValueError, match="n_steps"):
        record(plant, a, n_steps=0)


def test_relative_error():
    ref = np.array([0.0, 1.0, -1.0, 2.0])
    assert relative_error(ref, ref) == 0.0
    assert relative_error(2 * ref, ref) == pytest.approx(1.0)
    assert relative_error(np.r_[5.0, ref[1:]], ref) == 0.0   # the reset sample is left out
    with pytest.raises(ValueError, match="equal length"):
        relative_error(ref[:3], ref)
    with pytest.raises(ValueError, match="zero"):
        relative_error(ref, np.zeros(4))


def test_comparison_inputs():
    inp = comparison_inputs(["single-15:0", "eight-15:0"], weak_strength=0.04)
    assert [i.kind for i in inp] == ["manoeuvre", "weak", "strong", "strong"]
    assert inp[1].gusts[0].strength == 0.04 and len(inp[1].gusts) == 1
    assert inp[2].gusts[0].strength == PAPER_GUST_STRENGTH
    assert inp[1].gusts[0].Dy == inp[2].gusts[0].Dy
    assert [len(i.actions) for i in inp] == [100, 100, 100, 200]
    assert len(inp[3].gusts) == 8 and not np.any(inp[3].actions)
    # the manoeuvre stays small and returns close to rest
    r = record(LinearPlant("mid"), inp[0].actions)
    assert np.abs(r.alpha).max() == pytest.approx(math.radians(2.0), rel=0.02)
    assert abs(r.alpha[-1]) < 1e-12 and abs(r.alpha[-10]) < 1e-12   # back at rest
    with pytest.raises(ValueError, match="weak_strength"):
        comparison_inputs(["single-15:0"], weak_strength=0.0)


@pytest.mark.parametrize(("pivot", "model", "kp"), [("quarter", "classical", 2.35),
                                                   ("quarter", "fitted", 2.35),
                                                   ("mid", "classical", 30.0)])
def test_kicked_p_loop_growth_measures_the_predicted_spectral_radius(pivot, model, kp):
    r = p_loop_growth(LinearPlant(pivot, model=model), kp, kick=0.2)
    rho = analysis.spectral_radius(kp, analysis.pitch_model(pivot, model))
    assert rho > 1 and r["growth"] == pytest.approx(rho, rel=5e-3)
    stable = p_loop_growth(LinearPlant(pivot, model=model), 0.8 * kp, kick=0.2)
    assert stable["growth"] < 1 and stable["saturated_steps"] == 0
    with pytest.raises(ValueError, match="n_steps"):
        p_loop_growth(LinearPlant(pivot), kp, n_steps=5)
