"""The package's architecture (docs/architecture.md): the import contract, a light top-level
import that registers the environment, and a repository that stands on its own."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import gustctrl

REPO = Path(__file__).resolve().parents[1]


def _lint_imports() -> str:
    here = Path(sys.executable).with_name("lint-imports")
    found = str(here) if here.exists() else shutil.which("lint-imports")
    if found is None:
        pytest.fail("lint-imports is not installed: pip install -e '.[dev]' brings import-linter")
    return found


def test_the_import_contract_of_pyproject_holds():
    # layers from the CLI down to the flow solver, studies above the library, no cycles
    res = subprocess.run([_lint_imports(), "--no-cache"], cwd=REPO, capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "0 broken" in res.stdout


def _probe(code: str) -> dict:
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True, cwd=REPO)
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_import_gustctrl_is_light_and_registers_the_environment():
    # gymnasium's documented registration: importing the package registers the task
    got = _probe("""
import json, sys
import gymnasium
import gustctrl
gymnasium.register_envs(gustctrl)
heavy = [m for m in ("torch", "control", "onnxruntime", "gustctrl.envs.single",
                     "gustctrl.envs.vector", "gustctrl.plant.factory") if m in sys.modules]
env = gymnasium.make("gustctrl/GustLift-v0", pivot="quarter", plant="linear")
obs, _ = env.reset(seed=0)
print(json.dumps({"heavy": heavy, "shape": list(obs.shape), "torch": "torch" in sys.modules}))
""")
    assert got["heavy"] == []
    assert got["shape"] == [20, 12]


def test_the_environment_is_registered_by_import_gustctrl_alone():
    got = _probe("""
import json, sys
import gustctrl
gym = sys.modules["gymnasium"]
spec = gym.spec("gustctrl/GustLift-v0")
print(json.dumps({"entry": spec.entry_point, "vector": spec.vector_entry_point}))
""")
    assert got == {"entry": "gustctrl.envs.single:GustLiftEnv",
                   "vector": "gustctrl.envs.vector:GustLiftVectorEnv"}


def test_the_custom_import_hook_is_gone():
    # registration is gymnasium.register at import, not a finder on sys.meta_path
    got = _probe("""
import json, sys
before = len(sys.meta_path)
import gustctrl
print(json.dumps({"added": len(sys.meta_path) - before}))
""")
    assert got["added"] == 0


def test_the_top_level_api_resolves_every_name():
    from gustctrl.envs import ENV_ID

    assert gustctrl.ENV_ID is ENV_ID
    for name in gustctrl.__all__:
        assert getattr(gustctrl, name) is not None, name
    assert gustctrl.P is gustctrl.controllers.P
    with pytest.raises(AttributeError, match="no attribute"):
        gustctrl.not_a_name  # noqa: B018


def test_the_linear_models_have_one_home():
    import importlib

    from gustctrl.linear import PRESETS

    assert PRESETS is gustctrl.aero.models.PRESETS
    for old in ("models", "theodorsen", "gust_upwash"):  # the aliases are gone
        with pytest.raises(ModuleNotFoundError):
            importlib.import_module(f"gustctrl.linear.{old}")


def test_every_module_says_in_its_first_lines_what_it_is_for():
    import ast

    bare = []
    for path in sorted((REPO / "gustctrl").rglob("*.py")):
        doc = ast.get_docstring(ast.parse(path.read_text()))
        if not doc or len(doc.splitlines()[0].split()) < 4:
            bare.append(str(path.relative_to(REPO)))
    assert bare == []


def test_nothing_refers_to_files_outside_the_repository():
    # a user of the package has neither the session's notes nor its shared folder
    banned = ("../shared", "shared/reference", "NOTES.md", "NOTES §")
    files = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True,
                           check=True).stdout.split()
    hits = []
    for rel in files:
        path = REPO / rel
        if path.suffix not in {".py", ".md", ".toml", ".json", ".txt", ".cfg", ""} or \
                rel == "tests/test_architecture.py" or not path.is_file():
            continue
        text = path.read_text(errors="replace")
        hits += [f"{rel}: {b}" for b in banned if b in text]
    assert not hits
