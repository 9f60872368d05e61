"""The classical baselines of ``controllers/baselines.json``: the specs build, the labels
the built-in comparison shows stay, and the "best classical controller" marks agree with
the results recorded beside them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gustctrl.controllers import controller_from_spec
from gustctrl.deploy.registry import RegistryError, baseline_specs, best_classical

FILE = Path(__file__).resolve().parents[1] / "controllers" / "baselines.json"
# The tasks of issue 39: case sets per pivot on which the best classical controller is named.
TASKS = {"quarter": ("single-15", "three-45", "eight-15"), "mid": ("three-45", "eight-15")}


def _entries(pivot: str) -> list[dict]:
    return json.loads(FILE.read_text())[pivot]


@pytest.mark.parametrize("pivot", ["quarter", "mid"])
def test_shipped_baselines_build_and_keep_their_labels(pivot):
    labels = [label for label, _ in baseline_specs(pivot, FILE, everything=True)]
    assert labels[0] == "no control"
    assert "tuned PID (IBPM)" in labels
    assert any(label.startswith("best P (Kp=") for label in labels)
    for entry in _entries(pivot):
        controller_from_spec(entry["spec"])
        assert entry["source"].startswith("gustctrl ")  # the recipe comes first


@pytest.mark.parametrize("pivot", ["quarter", "mid"])
def test_best_classical_is_the_best_recorded_result(pivot):
    # each task names one entry, and no other entry records a higher mean on that set
    for cases in TASKS[pivot]:
        label, spec = best_classical(pivot, cases, FILE)
        scored = {e["label"]: e["results"][cases]["mean"] for e in _entries(pivot)
                  if cases in e.get("results", {})}
        assert scored[label] == max(scored.values()), (cases, scored)
        assert spec == next(e["spec"] for e in _entries(pivot) if e["label"] == label)
        # the best one is shown by the built-in comparison
        assert label in [lab for lab, _ in baseline_specs(pivot, FILE)]
    assert best_classical(pivot, "no-such-set", FILE) is None


def test_in_comparison_and_best_for_checks(tmp_path):
    f = tmp_path / "baselines.json"
    p = {"label": "P", "spec": {"type": "p", "kp": 2.0}, "best_for": ["single-15"]}
    weak = {"label": "weak", "spec": {"type": "p", "kp": 1.0}, "in_comparison": False}
    f.write_text(json.dumps({"quarter": [p, weak]}))
    assert [lab for lab, _ in baseline_specs("quarter", f)] == ["no control", "P"]
    assert [lab for lab, _ in baseline_specs("quarter", f, everything=True)] == \
        ["no control", "P", "weak"]
    assert best_classical("quarter", "single-15", f) == ("P", p["spec"])
    f.write_text(json.dumps({"quarter": [p, {**weak, "best_for": ["single-15"]}]}))
    with pytest.raises(RegistryError, match="2 entries are 'best_for' 'single-15'"):
        best_classical("quarter", "single-15", f)
    f.write_text(json.dumps({"quarter": [{**p, "best_for": "single-15"}]}))
    with pytest.raises(RegistryError, match="must be a list"):
        baseline_specs("quarter", f)
