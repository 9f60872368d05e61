"""What a new user meets first: the repository's layout, the README, one default plant,
the built-in comparison's line-up, ecosystem fit (Stable-Baselines3, plain controller
objects), quiet progress and the cache command."""

from __future__ import annotations

import inspect
import json
import os
import re
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

import gustctrl
from gustctrl.cli import main
from gustctrl.comparison import SATURATION_FLAG, compare, summarize
from gustctrl.deploy.registry import LINEUP_LIMIT, comparison_lineup, load_registry

REPO = Path(__file__).resolve().parents[1]


def _tracked() -> list[str]:
    try:
        out = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True,
                             check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")  # an sdist or wheel has no lab/ to keep apart
    return [line for line in out.splitlines() if line]


# -- the repository is a package, its research record apart ---------------------------------
def test_the_research_record_stays_apart_and_small():
    files = _tracked()
    outside = [f for f in files if not f.startswith("lab/")]
    assert len(outside) <= 300, f"{len(outside)} tracked files outside lab/"
    # one policy per shipped controller, no run checkpoints
    shipped = {e.name for e in load_registry()}
    pts = [f for f in outside if f.endswith(".pt")]
    assert len(pts) <= len(shipped), pts
    assert all(f.startswith("controllers/") for f in pts)
    lab_bytes = sum((REPO / f).stat().st_size for f in files if f.startswith("lab/")
                    and (REPO / f).is_file())
    assert lab_bytes < 10e6, f"lab/ holds {lab_bytes / 1e6:.1f} MB"
    assert (REPO / "lab" / "README.md").is_file()


def test_user_pages_stay_short():
    assert len((REPO / "README.md").read_text().splitlines()) <= 110
    assert len((REPO / "docs" / "training.md").read_text().splitlines()) <= 450


@pytest.mark.slow
def test_the_readme_python_example_runs(tmp_path):
    code = re.search(r"```python\n(.*?)```", (REPO / "README.md").read_text(), re.S).group(1)
    script = tmp_path / "example.py"
    script.write_text(code)
    done = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                          text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    rewards = [float(x) for x in done.stdout.split()]
    assert len(rewards) == 2 and rewards[1] > rewards[0]  # the transformer beats P(2) there


# -- one default plant ---------------------------------------------------------------------
def test_every_entry_point_defaults_to_the_ibpm_plant():
    from gustctrl.cli import build_parser
    from gustctrl.rl.config import EnvConfig

    parser = build_parser()
    for command in (["evaluate", "-c", "p:kp=50", "--cases", "single-15:0"],
                    ["sweep", "kp"], ["simulate"]):
        assert parser.parse_args(command).plant == "ibpm", command
    assert inspect.signature(gustctrl.GustLiftEnv).parameters["plant"].default == "ibpm"
    assert EnvConfig().plant == "ibpm"
    assert gustctrl.PlantSpec().kind == "ibpm"
    assert inspect.signature(gustctrl.evaluate).parameters["plant"].default == "ibpm"


@pytest.mark.slow
def test_gymnasium_make_builds_the_ibpm_plant():
    import gymnasium

    env = gymnasium.make("gustctrl/GustLift-v0")
    assert isinstance(env.unwrapped.plant, gustctrl.IBPMPlant)


# -- the built-in comparison ---------------------------------------------------------------
@pytest.mark.parametrize("pivot", ["mid", "quarter"])
@pytest.mark.parametrize("plant", ["ibpm", "linear"])
def test_the_builtin_lineup_is_short_and_honest(pivot, plant):
    lineup = comparison_lineup(pivot, plant)
    assert len(lineup) <= LINEUP_LIMIT
    roles = [e.role for e in lineup]
    assert roles[:3] == ["none", "best P", "best classical"]
    # baselines tuned on the IBPM plant say so when shown on another
    raw = {json.dumps(lab.spec, sort_keys=True): lab.label
           for lab in comparison_lineup(pivot, "ibpm")[1:3]}
    for e in lineup[1:3]:
        own = raw[json.dumps(e.spec, sort_keys=True)]
        assert (e.label == own) == (plant == "ibpm"), (e.label, own)
    # transformers of this pivot trained on this plant only (all of them with everything)
    shipped = {str(e.onnx): e for e in load_registry()}
    for e in lineup[3:]:
        t = shipped[e.spec["path"]].trained_on
        assert t["plant"] == plant and t["pivot"] == pivot
    everything = comparison_lineup(pivot, plant, everything=True)
    assert len(everything) >= len(lineup)


def _row(index, case, reward, saturated=0.0, cut=False):
    return {"index": index, "case": case, "label": f"c{index}", "reward": reward,
            "saturated_fraction": saturated, "cut": cut}


def test_the_summary_sorts_pairs_and_flags():
    rows = [_row(0, "a", 10.0), _row(0, "b", 20.0),                       # best classical
            _row(1, "a", 12.0), _row(1, "b", 19.0),                       # ahead on one case
            _row(2, "a", 5.0, saturated=1.0), _row(2, "b", 6.0, saturated=1.0),
            _row(3, "a", -50.0, cut=True), _row(3, "b", 30.0, saturated=SATURATION_FLAG + 0.1)]
    summary = summarize(rows, ["best classical", "transformer", "transformer", "transformer"])
    assert [r["label"] for r in summary] == ["c1", "c0", "c2", "c3"]
    first = summary[0]
    assert first["vs_classical"] == {"mean": 0.5, "wins": 1, "of": 2}
    flags = {r["label"]: r["flags"] for r in summary}
    assert flags["c0"] == "" and flags["c1"] == ""
    assert "every step" in flags["c2"]
    assert "pitch runaway (a)" in flags["c3"] and "% of steps (b)" in flags["c3"]


# -- ecosystem fit -------------------------------------------------------------------------
def test_stable_baselines3_builds_and_checks_the_environment():
    pytest.importorskip("stable_baselines3")  # in the dev extra
    from stable_baselines3.common.env_checker import check_env
    from stable_baselines3.common.env_util import make_vec_env

    vec = make_vec_env("gustctrl/GustLift-v0", n_envs=2, env_kwargs={"plant": "linear"})
    obs = vec.reset()
    assert obs.shape == (2, 20, 12)
    _, rewards, _, _ = vec.step(np.zeros((2, 1), dtype=np.float32))
    assert rewards.shape == (2,) and np.all(np.isfinite(rewards))
    import gymnasium

    check_env(gymnasium.make("gustctrl/GustLift-v0", plant="linear").unwrapped)
    env = gymnasium.make("gustctrl/GustLift-v0", plant="linear", render_mode="rgb_array")
    env.reset(seed=1)
    env.step(np.array([0.1], dtype=np.float32))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3


class PlainP:
    """A user's controller: the Controller methods, no gustctrl base class, no registration."""

    dt_control = None

    def __init__(self, kp: float) -> None:
        self.kp = kp

    def reset(self) -> None:
        pass

    def __call__(self, m) -> float:
        return self.kp * m.cl

    def check_plant(self, plant) -> None:
        pass

    def bind(self, plant) -> None:
        pass

    def spec(self) -> dict:
        return {"type": "plain-p", "kp": self.kp}


class Unpicklable(PlainP):
    def __init__(self, kp: float) -> None:
        super().__init__(kp)
        self.lock = threading.Lock()  # cannot be pickled: runs in this process only


@pytest.mark.parametrize("cls", [PlainP, Unpicklable])
def test_a_plain_controller_object_evaluates_like_the_builtin(cls, tmp_path):
    reference = gustctrl.evaluate(gustctrl.P(20.0), "single-15:0,1", plant="linear",
                                  n_workers=1, progress=False)
    got = gustctrl.evaluate(cls(20.0), "single-15:0,1", plant="linear", n_workers=2,
                            progress=False, cache_dir=tmp_path)
    assert [c["reward"] for c in got.per_case] == [c["reward"] for c in reference.per_case]
    again = gustctrl.evaluate(cls(20.0), "single-15:0,1", plant="linear", n_workers=1,
                              progress=False, cache_dir=tmp_path)
    # a picklable object is cached by its content; one known by reference never is
    assert again.n_simulated == (0 if cls is PlainP else 2)


def test_compare_takes_plain_objects_beside_specs(tmp_path):
    result = compare({"mine": PlainP(20.0), "P20": "p:kp=20", "none": "none"},
                     "single-15:0,1", plant="linear", reference="P20", out=tmp_path)
    mine = result.trajectories["single-15:0"]["mine"]
    builtin = result.trajectories["single-15:0"]["P20"]
    np.testing.assert_array_equal(mine.cl, builtin.cl)
    ranked = {r["label"]: r for r in result.summary}
    assert ranked["mine"]["vs_classical"] == {"mean": 0.0, "wins": 0, "of": 2}
    assert ranked["P20"]["role"] == "best classical"
    assert (tmp_path / "single-15_1" / "compare.png").is_file()
    assert "| mine |" in (tmp_path / "summary.md").read_text()
    with pytest.raises(ValueError, match="reference"):
        compare(["none"], "single-15:0", plant="linear", reference="nope")


def test_object_specs_are_refused_from_text():
    from gustctrl.controllers import controller_from_spec

    for text in ('{"type": "object", "pickle": "gASVAAAA"}', "object:pickle=x"):
        with pytest.raises(ValueError, match="only from a controller object"):
            controller_from_spec(text)


# -- quiet progress, the cache command, model cards ------------------------------------------
def test_progress_bars_only_on_a_terminal_and_never_when_quiet(monkeypatch):
    from gustctrl import progress

    class Tty:
        def __init__(self, tty):
            self.tty = tty

        def isatty(self):
            return self.tty

        def write(self, s):
            pass

        def flush(self):
            pass

    monkeypatch.delenv(progress.QUIET_ENV, raising=False)
    monkeypatch.setattr(sys, "stderr", Tty(False))
    assert not progress.bars_enabled() and progress.progress_bar(total=3).disable
    monkeypatch.setattr(sys, "stderr", Tty(True))
    assert progress.bars_enabled()
    monkeypatch.setenv(progress.QUIET_ENV, "1")
    assert not progress.bars_enabled()


def test_quiet_is_taken_from_anywhere_on_the_line(monkeypatch, capsys):
    from gustctrl import progress

    seen = []
    monkeypatch.setattr(progress, "notice", lambda m: seen.append(m))
    monkeypatch.delenv(progress.QUIET_ENV, raising=False)
    import gustctrl.cli.cache as cache_cli

    def probe(args):
        seen.append(os.environ.get(progress.QUIET_ENV))
        return 0

    monkeypatch.setattr(cache_cli, "run_info", probe)
    assert main(["cache", "info", "--quiet"]) == 0  # a command with no --quiet of its own
    assert seen == ["1"] and progress.QUIET_ENV not in os.environ  # restored afterwards


def test_cache_info_and_clear(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("GUSTCTRL_CACHE", str(tmp_path))
    (tmp_path / "evaluation" / "ab").mkdir(parents=True)
    (tmp_path / "evaluation" / "ab" / "x.json").write_text("{}")
    assert main(["cache", "info", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert {r["kind"]: r["files"] for r in info["kinds"]}["evaluation"] == 1
    assert main(["cache", "clear", "nonsense", "--yes"]) == 2
    assert main(["cache", "clear", "evaluation", "--yes"]) == 0
    assert not (tmp_path / "evaluation").exists()


def test_every_shipped_controller_has_a_model_card(capsys):
    from gustctrl.deploy.registry import render_card

    for e in load_registry():
        for key in ("summary", "task", "recipe", "compute", "chosen_on", "evaluation"):
            assert e.card.get(key), (e.name, key)
        recipe = e.card["recipe"].split()
        configs = [w for w in recipe if w.startswith("configs/")]
        assert configs and all((REPO / c).is_file() for c in configs), e.name
        card = render_card(e)
        assert e.sha256["onnx"] in card and "| case set |" in card
    assert main(["controllers", "list"]) == 0
    out = capsys.readouterr().out
    assert all(e.card["summary"] in out for e in load_registry())
    assert main(["controllers", "show", "ibpm_quarter_single"]) == 0
    assert "quarter_single_scratch.json" in capsys.readouterr().out
