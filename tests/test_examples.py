"""The solver example runs end to end (the other examples are exercised by the tests of
what they show, e.g. tests/test_deploy_registry.py runs deploy_onnx.py)."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_pitching_plate_example_writes_its_outputs_and_restarts_exactly(tmp_path):
    res = subprocess.run([sys.executable, str(REPO / "examples" / "pitching_plate_flow.py"),
                          "--t-end", "0.3", "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "continues bit for bit" in res.stdout
    with open(tmp_path / "forces.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 50 and set(rows[0]) == {"t", "cl", "cd", "alpha_deg"}
    # pitching nose down (alpha > 0) from rest gives negative lift once the start transient
    # has passed (README, "Conventions")
    assert float(rows[-1]["alpha_deg"]) > 0 and float(rows[-1]["cl"]) < 0
    assert (tmp_path / "vorticity.png").stat().st_size > 10_000
    assert (tmp_path / "forces.png").stat().st_size > 10_000
