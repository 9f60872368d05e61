"""Paired comparison of evaluation results (`gustctrl.evaluation.paired`, `gustctrl paired`)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_evaluation_cli import TOY

from gustctrl.cli import main
from gustctrl.evaluation import EvaluationResult, load_results, paired, select_result

PLANT = {"kind": "toy", "pivot": 0.0}


def _result(rewards, kp=1.0, cases=None, plant=PLANT) -> EvaluationResult:
    cases = cases or [f"single-{len(rewards)}:{i}" for i in range(len(rewards))]
    per_case = [{"reward": float(r), "cl_norm": 0.1, "action_norm": 1.0, "iae": 0.1,
                 "ise": 0.01, "peak_cl": 0.2, "max_alpha": 0.1, "saturated_fraction": 0.0,
                 "n_steps": 100, "cut": False} for r in rewards]
    return EvaluationResult(controller={"type": "p", "kp": kp, "cl_ref": 0.0,
                                        "dt_control": None},
                            plant=dict(plant), cases=list(cases), per_case=per_case)


def test_paired_statistics_of_known_differences():
    base = _result([10.0, 20.0, 30.0, 40.0, 50.0])
    other = _result([11.0, 19.0, 33.0, 40.0, 55.0], kp=2.0)  # diffs +1, -1, +3, 0, +5
    c = paired(other, base)
    assert c.n == 5
    assert c.mean_diff == pytest.approx(1.6)
    assert c.median_diff == pytest.approx(1.0)
    assert (c.better, c.worse, c.equal) == (3, 1, 1)
    assert (c.best_case, c.best_diff) == ("single-5:4", pytest.approx(5.0))
    assert (c.worst_case, c.worst_diff) == ("single-5:1", pytest.approx(-1.0))
    assert c.ci[0] <= c.mean_diff <= c.ci[1]
    assert -1.0 <= c.ci[0] and c.ci[1] <= 5.0          # a mean of resampled diffs
    assert paired(other, base) == c                    # seeded: the same interval again
    assert 0.0 < c.wilcoxon_p <= 1.0
    assert c.controller == "p:kp=2,cl_ref=0" and c.baseline == "p:kp=1,cl_ref=0"


def test_a_consistent_gain_is_significant_and_noise_is_not():
    rng = np.random.default_rng(3)
    spread = rng.normal(90.0, 8.0, size=45)          # case-to-case spread of the rewards
    base = _result(spread)
    gain = paired(_result(spread + 0.5 + rng.normal(0, 0.1, 45), kp=2.0), base)
    noise = paired(_result(spread + rng.normal(0, 1.0, 45), kp=2.0), base)
    assert gain.ci[0] > 0 and gain.wilcoxon_p < 1e-6 and gain.better == 45
    assert noise.ci[0] < 0 < noise.ci[1] and noise.wilcoxon_p > 0.01


def test_identical_results_have_no_test_and_zero_interval():
    base = _result([1.0, 2.0, 3.0])
    c = paired(base, base)
    assert c.mean_diff == 0 and c.ci == (0.0, 0.0) and c.equal == 3
    assert np.isnan(c.wilcoxon_p)


def test_unpaired_inputs_are_refused():
    base = _result([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="different cases"):
        paired(_result([1.0, 2.0]), base)
    with pytest.raises(ValueError, match="different cases"):
        paired(_result([1.0, 2.0, 3.0], cases=["a", "b", "c"]), base)
    with pytest.raises(ValueError, match=r"different plants.*pivot"):
        paired(_result([1.0, 2.0, 3.0], plant={"kind": "toy", "pivot": -0.25}), base)
    rev1, rev2 = ({**PLANT, "solver_revision": r} for r in (1, 2))
    with pytest.raises(ValueError, match=r"different revisions of the flow solver \(2 and 1\)"):
        paired(_result([1.0, 2.0, 3.0], plant=rev2), _result([1.0, 2.0, 3.0], plant=rev1))
    # a result saved before plants recorded their revision is compared on the rest
    assert paired(_result([1.0, 2.0, 4.0], plant=rev2), base).mean_diff == pytest.approx(1 / 3)
    with pytest.raises(ValueError, match=r"different plants.*pivot"):
        paired(_result([1.0, 2.0, 3.0], plant={**rev2, "pivot": -0.25}), base)
    with pytest.raises(ValueError, match="unknown metric"):
        paired(base, base, "lift")
    with pytest.raises(ValueError, match="confidence"):
        paired(base, base, confidence=1.5)


def test_load_results_reads_evaluate_and_sweep_files(tmp_path):
    a, b = _result([1.0, 2.0]), _result([3.0, 4.0], kp=5.0)
    (tmp_path / "one.json").write_text(json.dumps(a.to_dict()))
    (tmp_path / "two.json").write_text(json.dumps([a.to_dict(), b.to_dict()]))
    (tmp_path / "sweep.json").write_text(json.dumps({"per_value": [a.to_dict(), b.to_dict()]}))
    (one,) = load_results(tmp_path / "one.json")
    assert one.cases == a.cases and one.per_case == a.per_case   # the "case" key dropped
    assert len(load_results(tmp_path / "two.json")) == 2
    sweep = load_results(tmp_path / "sweep.json")
    assert select_result(sweep, "p:kp=5", "sweep").values().tolist() == [3.0, 4.0]
    assert select_result(sweep, "p:kp=5,cl_ref=0", "sweep") is sweep[1]
    with pytest.raises(ValueError, match="holds 2 controllers"):
        select_result(sweep, None, "sweep")
    with pytest.raises(ValueError, match="no controller 'p:kp=7'"):
        select_result(sweep, "p:kp=7", "sweep")
    (tmp_path / "bad.json").write_text('{"controller": {"type": "p"}}')
    with pytest.raises(ValueError, match=r"bad\.json: not an evaluation result"):
        load_results(tmp_path / "bad.json")


def test_paired_command_on_evaluated_files(tmp_path, capsys):
    base, other = tmp_path / "base.json", tmp_path / "other.json"
    common = ["--cases", "single-3", "--cache", str(tmp_path / "cache"), *TOY]
    assert main(["evaluate", "-c", "p:kp=2", "-c", "none", "--out", str(base), *common]) == 0
    assert main(["evaluate", "-c", "p:kp=5", "--out", str(other), *common]) == 0
    capsys.readouterr()
    out = tmp_path / "paired.json"
    assert main(["paired", str(other), "--against", str(base), "--baseline", "p:kp=2",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| p:kp=5,cl_ref=0 |" in text and "Wilcoxon" in text
    (row,) = json.loads(out.read_text())
    ref = load_results(other)[0].values() - select_result(load_results(base), "p:kp=2",
                                                           "base").values()
    assert row["mean_diff"] == pytest.approx(ref.mean()) and row["n"] == 3


@pytest.mark.parametrize("argv, needle", [
    (["{missing}", "--against", "{base}", "--baseline", "p:kp=2"], "missing.json"),
    (["{base}", "--against", "{base}"], "holds 2 controllers"),
    (["{base}", "--against", "{base}", "--baseline", "p:kp=9"], "no controller 'p:kp=9'"),
    (["{base}", "--against", "{base}", "--baseline", "p:kp=2", "--metric", "lift"],
     "--metric lift"),
    (["{base}", "--against", "{base}", "--baseline", "p:kp=2", "--confidence", "2"],
     "--confidence"),
    (["{bad}", "--against", "{base}", "--baseline", "p:kp=2"], "not valid JSON"),
    (["{short}", "--against", "{base}", "--baseline", "p:kp=2"], "different cases"),
])
def test_paired_command_bad_input_is_one_line(tmp_path, capsys, argv, needle):
    files = {"base": tmp_path / "base.json", "bad": tmp_path / "bad.json",
             "short": tmp_path / "short.json", "missing": tmp_path / "missing.json"}
    files["base"].write_text(json.dumps([_result([1.0, 2.0], kp=2.0).to_dict(),
                                         _result([1.0, 3.0], kp=3.0).to_dict()]))
    files["bad"].write_text("{not json")
    files["short"].write_text(json.dumps(_result([1.0]).to_dict()))
    assert main(["paired", *(a.format(**files) for a in argv)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("gustctrl paired: error:") and needle in err
    assert len(err.splitlines()) == 1
