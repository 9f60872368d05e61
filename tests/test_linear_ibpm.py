"""Linear models against the IBPM plant on the coarse grid: the sign and size of the steady
lift slope, the benefit of the empirical fit on a held-out manoeuvre, and the comparison
command."""

import json
import math

import pytest

from gustctrl.cli import main
from gustctrl.flow import Grid
from gustctrl.plant.ibpm import IBPMPlant
from gustctrl.plant.linear import LinearPlant
from gustctrl.studies import linear_fit as fit
from gustctrl.studies.responses import record, relative_error

# every test here records IBPM responses: the whole module is slow
pytestmark = pytest.mark.slow

COARSE = Grid((-1.395, 2.175), (-0.885, 0.885), 0.03)


@pytest.fixture(scope="module")
def plants():
    return {p: IBPMPlant(pivot=p, grid=COARSE) for p in ("mid", "quarter")}


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_steady_lift_slope_sign_and_size_agree_with_ibpm(plants, sign):
    # a pulse pair takes alpha to +-1.3 degrees and holds it for 2.7 time units
    actions = sign * fit.step_and_hold(100)
    ib = record(plants["mid"], actions)
    alpha = ib.alpha[-1]
    assert alpha == pytest.approx(sign * 0.0225) and abs(ib.alpha[-1] - ib.alpha[-50]) < 1e-12
    slope_ibpm = -ib.cl[-1] / alpha
    assert slope_ibpm > 0   # nose down (alpha > 0) gives negative lift
    for model, tol in (("classical", 0.25), ("fitted", 0.10)):
        lin = record(LinearPlant("mid", model=model), actions)
        slope = -lin.cl[-1] / alpha
        assert slope > 0
        assert slope == pytest.approx(slope_ibpm, rel=tol), model


@pytest.fixture(scope="module")
def coarse_fit(plants):
    runs = [record(plants["mid"], fit.step_and_hold(200), label="hold"),
            record(plants["mid"], fit.pulse_train(140), label="pulses-mid"),
            record(plants["quarter"], fit.pulse_train(140), label="pulses-quarter")]
    check = [record(plants[p], fit.smooth_manoeuvre(80), label=f"smooth-{p}")
             for p in ("mid", "quarter")]
    slope = fit.settled_lift_slope(runs[0])["lift_slope"]
    return fit.fit_model(runs, "classical", check=check, fixed={"lift_slope": slope})


def test_fit_improves_the_lift_error_on_a_held_out_manoeuvre(coarse_fit):
    for label in ("smooth-mid", "smooth-quarter"):
        e = coarse_fit.errors[label]
        assert e["fitted"] < 0.5 * e["classical"], (label, e)
        assert e["fitted"] < 0.15, (label, e)
    # the IBPM plant's instantaneous pitch-rate lift at mid-chord is weaker than potential
    # theory's -(pi/2 + pi/4) alpha_dot: that is what moves the P-loop limit up
    f = coarse_fit.model
    rate_lift = f.added_mass_scale * math.pi / 2 + f.lift_slope * f.wagner.initial_value * \
        f.downwash_point
    assert rate_lift < 0.75 * (math.pi / 2 + math.pi / 4)


def test_fitted_plant_follows_ibpm_better_than_classical_on_quarter_chord_pulses(plants):
    # the paper-grid fit (the shipped preset) transfers to the coarse grid
    a = fit.smooth_manoeuvre(80)
    ib = record(plants["quarter"], a)
    errs = {m: relative_error(record(LinearPlant("quarter", model=m), a).cl, ib.cl)
            for m in ("classical", "fitted")}
    assert errs["fitted"] < 0.6 * errs["classical"], errs


def test_compare_command_writes_figure_and_table(tmp_path, capsys):
    rc = main(["linear", "compare", "--case", "single-15:0", "--pivot", "quarter", "--coarse",
               "--no-cache", "--out", str(tmp_path)])
    assert rc == 0
    data = json.loads((tmp_path / "compare_quarter.json").read_text())
    rows = {r["kind"]: r for r in data["rows"]}
    assert set(rows) == {"manoeuvre", "weak", "strong"}
    assert (tmp_path / "compare_quarter.png").stat().st_size > 10_000
    csv_text = (tmp_path / "compare_quarter.csv").read_text()
    assert csv_text.startswith("input,kind,pivot") and "error_fitted" in csv_text
    # small inputs: the fitted model is close; the strong gust breaks superposition, so
    # even the fitted model is much worse there than on the weak version of the same gust
    assert rows["manoeuvre"]["error_fitted"] < rows["manoeuvre"]["error_classical"]
    assert rows["weak"]["error_fitted"] < rows["weak"]["error_classical"]
    assert rows["strong"]["error_fitted"] > 1.5 * rows["weak"]["error_fitted"]
    assert rows["strong"]["error_ibpm-scaled"] > 0.1
    h = data["histories"][0]
    assert len(h["cl"]["ibpm"]) == len(h["t"]) == 101
    assert "single-15:0" in capsys.readouterr().out


def test_compare_command_rejects_bad_input(tmp_path, capsys):
    assert main(["linear", "compare", "--case", "single-15:99", "--coarse", "--out",
                 str(tmp_path)]) == 2
    assert "out of range" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["linear", "compare", "--models", "nope", "--out", str(tmp_path)])
