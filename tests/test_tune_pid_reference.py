"""`tune_pid` reproduces, to the bit, the searches it ran before it was split into steps
(issue 38): four searches on the linear plant, one per start and search mode, against
tests/data/tune_pid_reference.json (regenerate: ``python tests/test_tune_pid_reference.py``,
only when a change of results is intended)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from gustctrl.evaluation import tune_pid

REFERENCE = Path(__file__).with_name("data") / "tune_pid_reference.json"
COMMON = dict(cases="train:single-3", n_workers=1, progress=False)
SEARCHES = {
    "grid-nelder-mead": dict(plant="linear", max_evals=25),
    "random": dict(plant="linear", method="random", seed=1, x0=(5.0, 1.0, 0.1), max_evals=8),
    "stable-on-classical": dict(plant="linear:quarter", stable_on="classical", max_evals=22),
    "x0-tf-nelder-mead": dict(plant="linear", x0=(20.0, 40.0, 0.2), tf=0.05, max_evals=12),
}


def run(name: str) -> dict:
    kw = dict(SEARCHES[name])
    plant = kw.pop("plant")
    kind, _, pivot = plant.partition(":")
    from gustctrl.evaluation import PlantSpec

    out = tune_pid(plant=PlantSpec(kind, pivot or "mid"), **COMMON, **kw).to_dict()
    out.pop("wall_time")
    return json.loads(json.dumps(out))  # as stored: tuples become lists


@pytest.mark.parametrize("name", sorted(SEARCHES))
def test_tune_pid_reproduces_its_reference(name):
    want = json.loads(REFERENCE.read_text())[name]
    assert run(name) == want


if __name__ == "__main__":
    REFERENCE.write_text(json.dumps({n: run(n) for n in sorted(SEARCHES)}, indent=1) + "\n")
    print(f"wrote {REFERENCE}", file=sys.stderr)
