"""``gustctrl bench controller``: per-decision latency of ONNX, torch policy, PID and P."""

from __future__ import annotations

import argparse
import json

import pytest

from gustctrl.bench.controllers import BAR_US, bench_controllers, control_period_s
from gustctrl.cli import main
from gustctrl.cli.bench import register


def test_control_period_of_the_dimensional_plate():
    assert control_period_s() == pytest.approx(3e-4)  # 0.03 * 0.1 m / 10 m/s
    assert control_period_s(0.03, chord_m=0.2, speed_m_s=10.0) == pytest.approx(6e-4)


def test_bench_times_every_controller_on_the_shipped_model():
    res = bench_controllers(decisions=300, blocks=3, warmup=20)
    assert res["model"].startswith("shipped:")
    lat = res["latency"]
    assert set(lat) == {"onnx", "onnx_session_run", "torch", "pid", "p"}
    for row in lat.values():
        assert row["n"] == 300 and 0 < row["median_us"] <= row["p99_us"]
    # The point of the export: a decision in onnxruntime is cheaper than in torch, and a
    # PID law is cheaper still.
    assert lat["p"]["median_us"] < lat["onnx"]["median_us"] < lat["torch"]["median_us"]
    assert res["meets_bar"] == (lat["onnx"]["median_us"] <= BAR_US)
    assert res["control_period"]["seconds"] == pytest.approx(3e-4)
    assert res["onnx_median_fraction_of_period"] == pytest.approx(
        lat["onnx"]["median_us"] * 1e-6 / 3e-4)


def test_bench_without_shipped_models_uses_a_fresh_policy(tmp_path, monkeypatch):
    empty = tmp_path / "controllers" / "registry.json"
    empty.parent.mkdir()
    empty.write_text(json.dumps({"format": "gustctrl-controllers-1", "controllers": []}))
    monkeypatch.setenv("GUSTCTRL_REGISTRY", str(empty))
    res = bench_controllers(decisions=50, blocks=1, warmup=5)
    assert res["model"] == "untrained paper transformer" and res["window"] == 20


def test_bench_cli_target_and_bad_arguments(capsys, tmp_path):
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    args = parser.parse_args(["bench", "controller", "--decisions", "100", "--json"])
    assert args.func(args) == 0
    assert json.loads(capsys.readouterr().out)["decisions_per_controller"] == 100
    with pytest.raises(SystemExit):
        parser.parse_args(["bench", "controller", "--decisions", "0"])
    assert "--decisions" in capsys.readouterr().err
    assert main(["bench", "controller", "--onnx", str(tmp_path / "m.onnx")]) == 2
    err = capsys.readouterr().err
    assert "--checkpoint" in err and err.count("\n") == 1 and ": error: " in err
