"""`tune_pid` reproduces, to the bit, the searches it ran before it was split into steps
(issue 38): four searches on the linear plant, one per start and search mode. Each is held
to the sha256 of its whole result (`TuneResult.to_dict` without the wall time: every
evaluated point, its reward and std, the best spec, the counts) as recorded by the code
before the split, and to the counts and best reward in the clear, so a failure says what
moved. ``python tests/test_tune_pid_reference.py`` prints the values to record, only for a
change of results that is intended."""

from __future__ import annotations

import hashlib
import json

import pytest

from gustctrl.evaluation import PlantSpec, tune_pid

COMMON = dict(cases="train:single-3", n_workers=1, progress=False)
SEARCHES = {
    "grid-nelder-mead": dict(plant=PlantSpec("linear", "mid"), max_evals=25),
    "random": dict(plant=PlantSpec("linear", "mid"), method="random", seed=1,
                   x0=(5.0, 1.0, 0.1), max_evals=8),
    "stable-on-classical": dict(plant=PlantSpec("linear", "quarter"), stable_on="classical",
                                max_evals=22),
    "x0-tf-nelder-mead": dict(plant=PlantSpec("linear", "mid"), x0=(20.0, 40.0, 0.2),
                              tf=0.05, max_evals=12),
}
# name: (sha256 of the result, n_evaluations, n_simulations, n_rejected, mean_reward)
REFERENCE = {
    "grid-nelder-mead": ("ed68df8c1c7f6162ba88ad28c7c823d48e5bf4acd80e1c8cff68269d1dc6c20f",
                         25, 75, 0, 99.56718492739701),
    "random": ("6361956a1a6d903199b3c51aaf9e118150b6333b728286009a071d6938c8e8f8",
               8, 24, 0, 99.2213190504669),
    "stable-on-classical": ("a46eaa2ddee612f67c11a3db18011fb0d8d7d3196c52a32f9b26df41897ea5da",
                            22, 66, 25, 99.60520441301783),
    "x0-tf-nelder-mead": ("239da84b8360988f73cb85e3c1ad77d0226c67a14ef8b021afa2ff7a2156d63a",
                          12, 36, 0, 99.29875397951157),
}


def run(name: str) -> tuple:
    out = tune_pid(**COMMON, **SEARCHES[name]).to_dict()
    out.pop("wall_time")
    out = json.loads(json.dumps(out))  # tuples become lists, as recorded
    digest = hashlib.sha256(json.dumps(out, sort_keys=True, separators=(",", ":")).encode())
    return (digest.hexdigest(), out["n_evaluations"], out["n_simulations"], out["n_rejected"],
            out["mean_reward"])


@pytest.mark.parametrize("name", sorted(SEARCHES))
def test_tune_pid_reproduces_its_reference(name):
    got, want = run(name), REFERENCE[name]
    assert got[1:] == want[1:]
    assert got[0] == want[0]


if __name__ == "__main__":
    for name in sorted(SEARCHES):
        print(repr(name), run(name))
