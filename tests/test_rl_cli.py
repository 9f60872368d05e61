"""Tests of the ``gustctrl train`` / ``pretrain`` / ``curves`` commands and the curve plot."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from gustctrl.cli import main
from gustctrl.rl import load_checkpoint
from gustctrl.rl.curves import moving_average, plot_learning_curves, read_curve_csv

torch.set_num_threads(1)

CFG = {
    "name": "cli", "seed": 9,
    "env": {"plant": "linear", "n_gusts": 1, "episode_steps": 15},
    "ppo": {"num_envs": 2, "iterations": 3, "update_epochs": 1, "num_minibatches": 1},
    "pretrain": {"expert": "p:kp=20", "episodes": 2, "epochs": 2},
}


@pytest.fixture
def cfg_path(tmp_path):
    path = tmp_path / "cfg.json"
    path.write_text(json.dumps(CFG))
    return path


@pytest.mark.slow
def test_train_resume_and_curves(tmp_path, cfg_path, capsys):
    out = tmp_path / "run"
    assert main(["train", str(cfg_path), "--out", str(out), "--iterations", "1", "--quiet"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["iteration"] == 1
    # The config has a pretrain section: a new run pretrains first.
    assert (out / "pretrained.pt").is_file()
    assert "pretrain" in load_checkpoint(out / "checkpoint.pt")["extra"]
    assert main(["train", "--resume", "--out", str(out), "--quiet"]) == 0
    assert load_checkpoint(out / "checkpoint.pt")["iteration"] == 3
    curve = read_curve_csv(out / "learning_curve.csv")
    assert curve["iteration"].tolist() == [1, 2, 3]
    assert main(["train", str(cfg_path), "--out", str(out), "--quiet"]) == 2   # exists
    assert "already holds a run" in capsys.readouterr().err
    png = tmp_path / "c.png"
    assert main(["curves", str(out / "learning_curve.csv"), str(out / "learning_curve.csv"),
                 "--label", "a", "--label", "a", "--out", str(png)]) == 0
    assert png.stat().st_size > 1000
    assert main(["curves", str(out / "learning_curve.csv"), "--out", str(png),
                 "--ylim=-200,100"]) == 0
    with pytest.raises(SystemExit):   # argparse: one line naming the option, exit 2
        main(["curves", str(out / "learning_curve.csv"), "--out", str(png), "--ylim", "5,1"])
    assert "--ylim" in capsys.readouterr().err


def test_pretrain_command_and_transfer_from_it(tmp_path, cfg_path, capsys):
    out = tmp_path / "pre"
    assert main(["pretrain", str(cfg_path), "--out", str(out), "--eval-episodes", "2"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["samples"] == 2 * 15 and report["imitation_mse"] >= 0
    run = tmp_path / "from"
    assert main(["train", str(cfg_path), "--from", str(out / "pretrained.pt"), "--out", str(run),
                 "--iterations", "1", "--quiet"]) == 0
    assert load_checkpoint(run / "checkpoint.pt")["extra"]["init"].endswith("pretrained.pt")


def test_cli_errors_are_messages_not_tracebacks(tmp_path, cfg_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"ppo": {"clip_coef": 2.0}}))
    assert main(["train", str(bad), "--out", str(tmp_path / "x"), "--quiet"]) == 2
    assert "ppo.clip_coef" in capsys.readouterr().err
    assert main(["train", "--resume", "--out", str(tmp_path / "none"), "--quiet"]) == 2
    assert "nothing to resume" in capsys.readouterr().err


def test_resume_with_config_starts_a_run_that_is_not_there_yet(tmp_path, cfg_path, capsys):
    # the same command line starts a run and then continues it (restart scripts)
    out = tmp_path / "run"
    cmd = ["train", str(cfg_path), "--out", str(out), "--resume", "--quiet"]
    assert main([*cmd, "--iterations", "1"]) == 0
    assert "starting a new run" in capsys.readouterr().err
    assert load_checkpoint(out / "checkpoint.pt")["iteration"] == 1
    assert main([*cmd, "--iterations", "2"]) == 0
    assert "starting a new run" not in capsys.readouterr().err
    assert load_checkpoint(out / "checkpoint.pt")["iteration"] == 2
    assert read_curve_csv(out / "learning_curve.csv")["iteration"].tolist() == [1, 2]


def test_moving_average_and_plot_with_seed_band(tmp_path):
    x = np.arange(10.0)
    ma = moving_average(x, 3)
    assert ma[0] == 0 and ma[1] == 0.5 and ma[-1] == pytest.approx(8.0)
    paths = []
    for seed in range(2):
        p = tmp_path / f"s{seed}.csv"
        rows = ["iteration,mean_reward"] + [f"{i},{i + seed}" for i in range(1, 6)]
        p.write_text("\n".join(rows) + "\n")
        paths.append(p)
    out = plot_learning_curves({"two seeds": paths}, tmp_path / "fig.png", window=2)
    assert out.stat().st_size > 1000
    with pytest.raises(ValueError, match="mean_reward"):
        (tmp_path / "bad.csv").write_text("a,b\n1,2\n")
        read_curve_csv(tmp_path / "bad.csv")
