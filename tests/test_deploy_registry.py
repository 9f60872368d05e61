"""The shipped controller registry, ``gustctrl controllers`` and ``gustctrl export``."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from gustctrl.cli import main
from gustctrl.controllers import controller_from_spec
from gustctrl.deploy.registry import (
    FORMAT,
    RegistryError,
    default_comparison,
    default_comparison_specs,
    default_registry_path,
    get_shipped,
    load_registry,
    ship,
    shipped_controllers,
)
from gustctrl.deploy.runtime import OnnxController
from gustctrl.gusts import sample_gusts
from gustctrl.plant.linear import LinearPlant
from gustctrl.sim import simulate

REPO = Path(__file__).resolve().parents[1]
SHIPPED_CKPT = REPO / "controllers" / "linear_mid_single" / "checkpoint.pt"


def test_the_shipped_registry_names_its_training_task_and_verifies():
    entries = load_registry()
    assert default_registry_path() == REPO / "controllers" / "registry.json"
    assert entries, "the repository ships at least one controller"
    for e in entries:
        t = e.trained_on
        assert t["plant"] in ("linear", "ibpm") and t["pivot"] in ("mid", "quarter")
        assert isinstance(t["n_gusts"], int) and t["n_gusts"] >= 1
        assert e.onnx.parent == REPO / "exported"
        assert e.verify(deep=True) == []
        assert e.onnx.stat().st_size < 2_000_000
        assert all(f.stat().st_size < 3_000_000 for f in e.files.values())
        info = e.load().info
        assert info.trained_on()["plant"] == t["plant"] and info.trained_on()["n_gusts"] == t[
            "n_gusts"]


def test_shipped_linear_policy_runs_and_regulates():
    entry = get_shipped("linear_mid_single")
    assert entry.trained_on["plant"] == "linear" and entry.pivot_offset == 0.0
    gusts = sample_gusts(1, np.random.default_rng(4))
    rl = simulate(LinearPlant("mid"), entry.load(), gusts)
    free = simulate(LinearPlant("mid"), controller_from_spec("none"), gusts)
    assert not rl.cut and rl.rewards.sum() > free.rewards.sum()
    assert rl.rewards.sum() > 95.0  # the registry's summary says ~98.8 on single-15


def test_default_comparison_specs_filter_by_pivot_and_plant():
    mid = default_comparison_specs("mid")
    assert {"type": "onnx", "path": str(REPO / "exported" / "linear_mid_single.onnx")} in mid
    assert default_comparison_specs(0.0) == mid
    labelled = dict((spec["path"], label) for label, spec in default_comparison("mid"))
    assert "trained on linear, mid, 1 gust" in labelled[mid[0]["path"]]
    assert default_comparison_specs("mid", plant="ibpm") == [
        e.spec() for e in shipped_controllers("mid", "ibpm")]
    assert all(s["path"] != mid[0]["path"] for s in default_comparison_specs("quarter"))
    for spec in mid:
        ctrl = controller_from_spec(spec)
        assert isinstance(ctrl, OnnxController) and ctrl.pivot == 0.0
    with pytest.raises(ValueError, match="pivot"):
        default_comparison_specs("tail")


def test_labels_tell_imitation_from_rl():
    # Pretrained on an expert with no PPO iteration: a supervised copy, not RL.
    from gustctrl.deploy.registry import ShippedController

    def entry(**trained_on):
        return ShippedController("x", Path("x.onnx"), {"plant": "ibpm", "pivot": "mid",
                                                       "n_gusts": 3, **trained_on})

    assert entry(pretrain_expert="pid:kp=1", iterations=None).label.startswith("imitation x (")
    assert entry(pretrain_expert="p:kp=50", iterations=77).label.startswith("RL x (")
    # a residual policy: its PID law plus a refined correction, no imitation
    assert get_shipped("ibpm_mid_three_refined").label.startswith("RL ")
    assert get_shipped("ibpm_mid_three_refined").trained_on["refine_rounds"] == 50
    assert get_shipped("linear_mid_single").label.startswith("RL ")  # pretrained + 50 PPO


@pytest.fixture
def root(tmp_path):
    """A scratch repository root holding a copy of the shipped checkpoint."""
    (tmp_path / "controllers" / "run").mkdir(parents=True)
    shutil.copy(SHIPPED_CKPT, tmp_path / "controllers" / "run" / "checkpoint.pt")
    (tmp_path / "controllers" / "run" / "notes.txt").write_text("evaluation notes\n")
    return tmp_path


def test_ship_records_the_task_from_the_checkpoint(root):
    reg = root / "controllers" / "registry.json"
    entry = ship("demo", root / "controllers" / "run", description="test", registry=reg,
                 files={"evaluation": root / "controllers" / "run" / "notes.txt"},
                 summary={"mean_reward": 1.5})
    assert entry.onnx == (root / "exported" / "demo.onnx").resolve()
    data = json.loads(reg.read_text())
    assert data["format"] == FORMAT
    (raw,) = data["controllers"]
    assert raw["onnx"] == "exported/demo.onnx"
    assert raw["files"] == {"checkpoint": "controllers/run/checkpoint.pt",
                            "evaluation": "controllers/run/notes.txt"}
    assert raw["trained_on"]["plant"] == "linear" and raw["trained_on"]["pivot"] == "mid"
    assert raw["trained_on"]["n_gusts"] == 1 and raw["trained_on"]["window"] == 20
    (loaded,) = load_registry(reg)
    assert loaded.verify() == [] and loaded.summary == {"mean_reward": 1.5}
    with pytest.raises(RegistryError, match="already has"):
        ship("demo", root / "controllers" / "run", registry=reg)
    ship("demo", root / "controllers" / "run", registry=reg, replace=True)
    assert len(load_registry(reg)) == 1
    with pytest.raises(RegistryError, match="outside the registry root"):
        ship("other", SHIPPED_CKPT, registry=reg)
    with pytest.raises(RegistryError, match="name"):
        ship("bad name!", root / "controllers" / "run", registry=reg)
    assert sorted(p.name for p in (root / "exported").iterdir()) == ["demo.onnx"]


def test_tampered_or_missing_files_are_reported_and_refused(root, capsys):
    reg = root / "controllers" / "registry.json"
    ship("demo", root / "controllers" / "run", registry=reg)
    onnx_file = root / "exported" / "demo.onnx"
    onnx_file.write_bytes(onnx_file.read_bytes()[:-10])
    (entry,) = load_registry(reg)
    assert any("sha256" in p for p in entry.verify())
    # the built-in comparison refuses a damaged shipped controller, it does not drop it
    with pytest.raises(RegistryError, match=r"shipped controller 'demo'.*sha256"):
        default_comparison_specs("mid", registry=reg)
    with pytest.raises(RegistryError, match="sha256"):
        entry.load()
    capsys.readouterr()
    assert main(["controllers", "verify", "--registry", str(reg)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "demo" in captured.err and "sha256" in captured.err
    assert captured.err.strip().splitlines()[-1].startswith("gustctrl controllers: error:")
    onnx_file.unlink()
    assert any("missing" in p for p in entry.verify())


def _registry_text(*entries) -> str:
    return json.dumps({"format": FORMAT, "controllers": list(entries)})


_OK = {"name": "a", "onnx": "x.onnx", "trained_on": {"plant": "linear", "pivot": "mid",
                                                     "n_gusts": 1}}


@pytest.mark.parametrize("text, message", [
    ("{not json", "cannot be read"),
    ('{"format": "other"}', "format"),
    (_registry_text({"name": "a", "onnx": "x.onnx"}), r"missing key\(s\) \['trained_on'\]"),
    (_registry_text({**_OK, "trained_on": {"plant": "linear", "pivot": "mid"}}), "n_gusts"),
    (_registry_text({**_OK, "trained_on": {**_OK["trained_on"], "pivot": "nose"}}), "pivot"),
    (_registry_text(_OK, _OK), "twice"),
])
def test_bad_registries_give_clear_errors(tmp_path, text, message):
    reg = tmp_path / "controllers" / "registry.json"
    reg.parent.mkdir()
    reg.write_text(text)
    with pytest.raises(RegistryError, match=message):
        load_registry(reg)
    with pytest.raises(RegistryError, match="does not exist"):
        load_registry(tmp_path / "none.json")


def test_controllers_cli_lists_and_ships(root, capsys):
    reg = root / "controllers" / "registry.json"
    assert main(["controllers", "ship", "demo", str(root / "controllers" / "run"),
                 "--registry", str(reg), "--description", "cli test",
                 "--summary", '{"mean_reward": 2.5, "plant": "linear", "cases": "x"}']) == 0
    capsys.readouterr()
    assert main(["controllers", "list", "--registry", str(reg)]) == 0
    text = capsys.readouterr().out
    assert "demo" in text and "linear" in text and "mid" in text and "2.50" in text
    assert main(["controllers", "list", "--registry", str(reg), "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert row["spec"] == {"type": "onnx", "path": str(root / "exported" / "demo.onnx")}
    assert row["trained_on"]["n_gusts"] == 1 and "trained on linear" in row["label"]
    assert main(["controllers", "list", "--registry", str(reg), "--pivot", "quarter"]) == 0
    assert "no shipped controllers" in capsys.readouterr().out
    assert main(["controllers", "verify", "--registry", str(reg)]) == 0
    assert main(["controllers", "list", "--registry", str(root / "nope.json")]) == 2
    assert main(["controllers", "ship", "x", str(root / "missing.pt"),
                 "--registry", str(reg)]) == 2


def test_export_cli(root, capsys):
    out = root / "m.onnx"
    assert main(["export", str(root / "controllers" / "run" / "checkpoint.pt"), str(out),
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["input"] == [None, 20, 12] and summary["pivot"] == 0.0
    assert summary["trained_on"]["plant"] == "linear"
    # Exporting the shipped checkpoint reproduces the shipped file byte for byte.
    assert out.read_bytes() == get_shipped("linear_mid_single").onnx.read_bytes()
    assert main(["export", str(root / "missing.pt"), str(root / "x.onnx")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["export", str(root / "controllers" / "run"), str(root / "x.txt")]) == 2
    assert ".onnx" in capsys.readouterr().err


@pytest.mark.slow
def test_the_embedding_example_runs_without_torch():
    import subprocess
    import sys

    res = subprocess.run([sys.executable, str(REPO / "examples" / "deploy_onnx.py"),
                          "--steps", "30"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "torch imported: False" in res.stdout
    assert "largest difference from gustctrl's OnnxController: 0.0e+00" in res.stdout
