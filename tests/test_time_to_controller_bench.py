"""Tests of benchmarks/time_to_controller.py in its smoke mode (linear plant, seconds):
the JSON it writes, a two-stage run, the stop at the target and at the cap, bad input."""

from __future__ import annotations

import json

import pytest
from conftest import load_benchmark

from gustctrl.evaluation import parse_cases

ttc = load_benchmark("time_to_controller")
CONFIG = "configs/quarter_single_scratch.json"


@pytest.fixture(autouse=True)
def _repo_root(monkeypatch):
    monkeypatch.chdir(ttc.ROOT)


def _run(tmp_path, *extra: str) -> dict:
    out = tmp_path / "run"
    rc = ttc.main(["--smoke", "--no-cache", "--out", str(out), *extra])
    assert rc == 0
    return json.loads((out / "result.json").read_text())


def test_two_stage_run_stops_at_the_target_and_checks_the_fresh_cases(tmp_path):
    # a target every policy reaches: the first probe (the end of the fixed stage) stops it
    d = _run(tmp_path, "--target=-1e9", "--stage", f"{CONFIG}:2", "--stage", CONFIG)
    assert d["status"] == "reached"
    assert d["method"] == "quarter_single_scratch+quarter_single_scratch"
    assert d["reached"]["iteration"] == 2 and len(d["curve"]) == 1
    point = d["curve"][0]
    for key in ("iteration", "train_wall_s", "probe_wall_s", "control_steps", "plate_steps",
                "mean_reward", "rollout_s", "update_s"):
        assert key in point
    assert point["control_steps"] == 2 * 2 * 10   # 2 iterations x 2 envs x 10 steps
    assert point["plate_steps"] == 0               # the linear plant has no solver
    assert d["stages"][0]["ran_iterations"] == 2
    assert "ran_iterations" not in d["stages"][1]  # never started
    assert d["fresh"]["cases"] == "single-30:15,16"
    assert d["fresh"]["policy"]["n_cases"] == 2
    assert d["fresh"]["margin_over_baseline"] == pytest.approx(
        d["fresh"]["policy"]["mean_reward"] - d["fresh"]["baseline"]["mean_reward"])
    m = d["machine"]
    assert m["cpus"] >= 1 and len(m["loadavg_start"]) == 3 and len(m["loadavg_end"]) == 3
    assert d["baseline"]["controller"] == {"type": "p", "kp": 2.0}
    assert d["target"] == {"mean_reward": -1e9, "margin": 20.0, "given": True}
    assert d["totals"]["wall_s"] >= d["totals"]["train_wall_s"] > 0
    # the table docs/plant.md quotes reads it back
    row = ttc.table([str(tmp_path / "run" / "result.json")]).splitlines()[-1]
    assert row.startswith("| quarter_single_scratch+quarter_single_scratch | 1 | reached | 2 |")
    assert "0 / 40" in row


def test_unreached_target_probes_every_k_and_stops_at_the_cap(tmp_path):
    d = _run(tmp_path, "--max-minutes", "0.02", "--probe-every", "2", "--stage", CONFIG)
    assert d["status"] == "cap" and d["reached"] is None and "fresh" not in d
    # best P on the linear plant scores ~10 on these short cases: + 20 is out of reach
    assert d["target"]["mean_reward"] == pytest.approx(d["baseline"]["mean_reward"] + 20)
    its = [p["iteration"] for p in d["curve"]]
    assert its[:-1] == list(range(2, 2 * len(its) - 1, 2))  # every 2, then the cap's probe
    steps = [p["control_steps"] for p in d["curve"]]
    assert steps == [20 * i for i in its]
    walls = [p["train_wall_s"] for p in d["curve"]]
    assert walls == sorted(walls)


def test_fresh_cases_are_disjoint_from_the_held_out_set():
    held, fresh = parse_cases("single-15"), parse_cases("single-30:15-29")
    assert len(fresh) == 15
    assert [c.name for c in fresh] == [f"single-30:{i}" for i in range(15, 30)]
    assert [c.name for c in parse_cases("single-15:0,3-4")] == [
        "single-15:0", "single-15:3", "single-15:4"]
    for bad in ("single-30:5-3", "single-30:a-b", "single-30:28-31"):
        with pytest.raises(ValueError):
            parse_cases(bad)
    assert not {json.dumps(c.gusts.to_list()) for c in held} & \
        {json.dumps(c.gusts.to_list()) for c in fresh}


def test_bad_input_is_one_line_and_status_2(tmp_path, capsys):
    assert ttc.main(["--smoke", "--out", str(tmp_path / "a"), "--stage", "nope.json"]) == 2
    assert "--stage nope.json" in capsys.readouterr().err
    assert ttc.main(["--smoke", "--out", str(tmp_path / "b"), "--fresh-cases",
                     "single-15:0"]) == 2
    assert "shares cases" in capsys.readouterr().err


def test_a_warm_start_config_runs_as_its_two_stages(tmp_path):
    # the fast recipe: a warm stage on the linear model, then the run proper
    d = _run(tmp_path, "--target=-1e9", "--stage", "configs/quarter_single_fast.json")
    assert [s["config"] for s in d["stages"]] == ["configs/quarter_single_fast.json#warm_start",
                                                 "configs/quarter_single_fast.json"]
    assert d["stages"][0]["plant"] == "linear" and d["stages"][0]["iterations"] == 20
    assert d["stages"][0]["ran_iterations"] == 20 and d["status"] == "reached"
