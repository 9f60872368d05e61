"""A wheel (a non-editable install) carries the shipped controllers and the training
recipes, and finds them."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

PROBE = """
import json, gustctrl
from gustctrl.deploy.registry import default_registry_path, shipped_controllers
from gustctrl.rl.config import resolve_config
entries = shipped_controllers()
print(json.dumps({"package": gustctrl.__file__, "registry": str(default_registry_path()),
                  "names": [e.name for e in entries],
                  "recipe": str(resolve_config("quarter_single_scratch")),
                  "problems": {e.name: e.verify(deep=True) for e in entries}}))
"""


@pytest.mark.slow
def test_a_built_wheel_ships_and_verifies_every_registered_controller(tmp_path):
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                    "-q", "-w", str(tmp_path / "dist"), str(REPO)], check=True)
    (wheel,) = (tmp_path / "dist").glob("gustctrl-*.whl")
    site = tmp_path / "site"
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        z.extractall(site)
    # Only the registry's folders (and the top-level files) ship: a stale build/ directory
    # must not smuggle in folders that no longer exist, and the research record (lab/)
    # is never part of the package.
    registry = json.loads((REPO / "controllers" / "registry.json").read_text())
    folders = {Path(f).parts[1] for c in registry["controllers"] for f in c["files"].values()}
    prefix = "gustctrl/_shipped/controllers/"
    stray = [n for n in names if n.startswith(prefix) and "/" in n[len(prefix):]
             and n[len(prefix):].split("/")[0] not in folders]
    assert not stray, f"wheel ships unregistered controller files, e.g. {stray[:3]}"
    env = {k: v for k, v in os.environ.items() if k != "GUSTCTRL_REGISTRY"}
    env["PYTHONPATH"] = str(site)
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=tmp_path, env=env, check=True,
                         capture_output=True, text=True).stdout
    got = json.loads(out.strip().splitlines()[-1])
    assert Path(got["package"]).is_relative_to(site), "the probe imported the source tree"
    assert Path(got["registry"]) == site / "gustctrl" / "_shipped" / "controllers" / "registry.json"
    repo_names = [c["name"] for c in json.loads(
        (REPO / "controllers" / "registry.json").read_text())["controllers"]]
    assert got["names"] == repo_names and repo_names
    assert got["problems"] == {n: [] for n in repo_names}
    assert Path(got["recipe"]) == (site / "gustctrl" / "_shipped" / "configs"
                                   / "quarter_single_scratch.json")
