"""Bad inputs get one line, not a traceback: the CLI cases of issue 20 and the API coercions.

Every CLI case runs `gustctrl.cli.main` (what the installed script calls) and checks exit
status 2, one ``gustctrl <cmd>: error:`` line naming the option or file, and no
traceback; a few run the real installed entry point in a subprocess, with and without
``--debug``.
"""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gustctrl.cli import main
from gustctrl.env import GustLiftEnv
from gustctrl.flow.grid import PAPER_GRID
from gustctrl.gusts import Gust, GustSequence, sample_gusts
from gustctrl.plant.linear import LinearPlant


@pytest.fixture
def work(tmp_path, monkeypatch):
    """A scratch folder holding the files the cases name, also the cache root and cwd."""
    monkeypatch.setenv("GUSTCTRL_CACHE", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    files = {
        "unknown.json": '[{"Dy": 0.5, "foo": 1}]',
        "nan.json": '[{"Dy": NaN}]',
        "negsigma.json": '[{"sigma_x": -0.1}]',
        "malformed.json": '[{"Dy": 0.5',
        "flat.json": '[{"Dy": 0.5}, {"Dy": -0.3, "t0": 1.0}]',
        "numbers.json": "[1, 2]",
        "truncated.npz": "PK\x03\x04 not really a zip",
    }
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    (tmp_path / "a_file").write_text("")  # 'a_file/x' cannot be created
    return tmp_path


LIN = ["simulate", "--plant", "linear", "--no-progress", "--out", "out"]
FLOW = ["simulate", "--flow", "--dx", "0.06", "--time", "0.3", "--no-progress", "--out", "out"]

#: (id, argv, what the error line must name)
CASES = [
    ("sim-controller", [*LIN, "--controller", "p:kq=3"], "--controller"),
    ("sim-pivot", [*LIN, "--pivot", "nonsense"], "--pivot"),
    ("sim-gusts", [*LIN, "--gusts", "-2"], "--gusts"),
    ("sim-duration", [*LIN, "--duration", "-1"], "--duration"),
    ("sim-gust-value", [*LIN, "--gust", "Dy=abc"], "--gust"),
    ("sim-gust-key", [*LIN, "--gust", "sigma=0.1"], "--gust"),
    ("sim-json-missing", [*LIN, "--gusts-json", "missing.json"], "--gusts-json"),
    ("sim-json-unknown", [*LIN, "--gusts-json", "unknown.json"], "--gusts-json"),
    ("sim-json-nan", [*LIN, "--gusts-json", "nan.json"], "--gusts-json"),
    ("sim-json-negsigma", [*LIN, "--gusts-json", "negsigma.json"], "--gusts-json"),
    ("sim-json-malformed", [*LIN, "--gusts-json", "malformed.json"], "--gusts-json"),
    ("sim-out", [*LIN, "--out", "a_file/x"], "--out"),
    ("sim-dx", [*LIN, "--dx", "-1"], "--dx"),
    ("sim-re", [*LIN, "--Re", "-5"], "--Re"),
    ("sim-edge-gust", [*LIN, "--gust", "x0=-1.3"], "domain edge"),
    ("sim-diverging", [*FLOW, "--gust", "Dx=1e5,Dy=1e5,x0=-0.5,t0=0.05,sigma_t=0.05"],
     "diverged"),
    ("sim-state-missing", [*FLOW, "--initial-state", "missing.npz"], "--initial-state"),
    ("sim-state-damaged", [*FLOW, "--initial-state", "truncated.npz"], "truncated.npz"),
    ("eval-cases-missing", ["evaluate", "-c", "none", "--cases", "missing.json"],
     "missing.json"),
    ("eval-cases-format", ["evaluate", "-c", "none", "--cases", "numbers.json"], "--cases"),
    ("eval-cache", ["evaluate", "-c", "none", "--cases", "single-1", "--cache", "a_file/x"],
     "--cache"),
    ("eval-out", ["evaluate", "-c", "none", "--cases", "single-1", "--out", "a_file/x.json"],
     "--out"),
    ("eval-pivot", ["evaluate", "-c", "none", "--pivot", "nonsense"], "--pivot"),
    ("sweep-pivot", ["sweep", "kp", "--pivot", "nonsense"], "--pivot"),
    ("sweep-values", ["sweep", "kp", "--values", "1,abc"], "--values"),
    ("compare-pivot", ["compare", "none", "--pivot", "nonsense"], "--pivot"),
    ("compare-workers", ["compare", "none", "--workers", "-3"], "--workers"),
    ("train-iterations", ["train", "config.json", "--iterations", "-1"], "--iterations"),
    ("train-ray", ["train", "config.json", "--ray", "no-port"], "--ray"),
    ("evaluate-ray", ["evaluate", "-c", "none", "--ray", "host:port"], "--ray"),
    ("sweep-ray", ["sweep", "kp", "--ray", "ray://"], "--ray"),
]


def _run_main(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse's own errors
        return int(exc.code)


@pytest.mark.parametrize("argv, names", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_cli_input_gives_one_line_and_exit_2(work, capsys, argv, names):
    assert _run_main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert last.startswith(f"gustctrl {argv[0]}") and ": error: " in last, err
    assert names in last, last
    assert not (work / "out").exists() or not any((work / "out").iterdir())


def test_evaluate_accepts_what_simulate_takes_and_writes(work, capsys):
    assert main(["evaluate", "-c", "none", "--cases", "flat.json", "--no-progress",
                 "--plant", "linear"]) == 0
    assert "1 cases (flat.json)" in capsys.readouterr().out
    assert main([*LIN, "--gusts-json", "flat.json"]) == 0
    assert main(["evaluate", "-c", "none", "--cases", "out/summary.json", "--no-progress",
                 "--json", "--plant", "linear"]) == 0
    result = json.loads(capsys.readouterr().out.split("\n", 2)[-1])
    assert len(result["cases"]) == 1


def _cli(args: list[str], **env: str) -> subprocess.CompletedProcess:
    script = Path(sys.executable).with_name("gustctrl")
    cmd = [str(script)] if script.exists() else [sys.executable, "-m", "gustctrl.cli"]
    return subprocess.run([*cmd, *args], capture_output=True, text=True, timeout=120,
                          env={**os.environ, **env})


@pytest.mark.slow
def test_installed_entry_point_and_debug(work):
    bad = ["simulate", "--plant", "linear", "--controller", "p:kq=3", "--out", "o"]
    done = _cli(bad)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert done.stderr.strip().splitlines() == [done.stderr.strip()]  # exactly one line
    # --debug anywhere on the line, or GUSTCTRL_DEBUG=1, shows the traceback instead
    for shown in (_cli([*bad, "--debug"]), _cli(bad, GUSTCTRL_DEBUG="1")):
        assert shown.returncode != 0 and "Traceback" in shown.stderr
    done = _cli(["compare", "--workers", "-3"])
    assert done.returncode == 2 and "--workers" in done.stderr and "Traceback" not in done.stderr


# -- API coercion -----------------------------------------------------------------------------
def test_plant_step_refuses_strings_and_bools_and_keeps_its_state():
    plant = LinearPlant()
    plant.reset()
    for bad in ("1.5", True, np.bool_(False), None, [1.0, 2.0]):
        with pytest.raises(TypeError, match="real number"):
            plant.step(bad)
    assert plant.t == 0.0
    m, _ = plant.step(np.float32(1.5))
    assert m.action == 1.5
    plant.step(np.array([0.5]))  # a one-element array, as a policy returns it
    assert plant.t == pytest.approx(2 * plant.dt_control)


def test_env_step_none_says_so():
    env = GustLiftEnv(plant="linear", n_gusts=1, window=2)
    env.reset(seed=0)
    with pytest.raises(TypeError, match="None"):
        env.step(None)
    with pytest.raises(ValueError, match="got nan") as info:
        env.step(np.array([np.nan]))
    assert "np.float64" not in str(info.value)


def test_gust_takes_any_real_number_and_stores_floats():
    g = Gust(Dy=np.float32(0.5), x0=np.int64(-1), sigma_x=np.float16(0.0625))
    assert g.Dy == 0.5 and type(g.Dy) is float and type(g.x0) is float
    assert g == Gust(Dy=0.5, x0=-1.0, sigma_x=0.0625)
    with pytest.raises(ValueError, match="Dy"):
        Gust(Dy=True)
    with pytest.raises(ValueError, match="Dy"):
        Gust(Dy="0.5")
    with pytest.raises(ValueError, match="unknown"):
        Gust.from_dict({"sigma": 0.1})


def test_a_typed_gust_is_the_sampled_gust():
    from gustctrl.gusts import PAPER_GUST_STRENGTH

    drawn = sample_gusts(1, np.random.default_rng(0))[0]
    typed = Gust.from_dict({k: v for k, v in drawn.to_dict().items() if k != "strength"})
    assert typed == drawn and typed.strength == PAPER_GUST_STRENGTH


# -- the gust box -----------------------------------------------------------------------------
def test_table_i_gusts_fit_the_paper_box_and_edge_gusts_are_refused_by_both_plants():
    from gustctrl.gusts import EDGE_FORCE_FRACTION

    rng = np.random.default_rng(1)
    drawn = [sample_gusts(3, rng) for _ in range(100)]
    extreme = [Gust(x0=-1.0, y0=y0, sigma_x=0.1, sigma_y=0.1) for y0 in (-0.25, 0.25)]
    lin = LinearPlant()
    for seq in [*drawn, GustSequence(tuple(extreme))]:
        seq.validate_in_box(PAPER_GRID.xlim, PAPER_GRID.ylim)
        lin.reset(seq)
    # the widest Table I gust at the inflow edge is far below the limit
    edge = math.exp(-(((PAPER_GRID.xlim[0] + 1.0) / 0.1) ** 2))
    assert edge < 1e-6 < EDGE_FORCE_FRACTION
    crossing = GustSequence((Gust(x0=-1.2, sigma_x=0.1, sigma_y=0.1),))
    with pytest.raises(ValueError, match=r"domain edge x = -1\.395.*limit 0\.0001"):
        lin.reset(crossing)
    with pytest.raises(ValueError, match=r"y = 0\.885"):
        lin.reset(GustSequence((Gust(y0=0.8),)))


def test_the_ibpm_plant_refuses_the_same_gusts():
    from gustctrl.flow import Grid
    from gustctrl.plant.ibpm import IBPMPlant

    plant = IBPMPlant(grid=Grid(PAPER_GRID.xlim, PAPER_GRID.ylim, 0.03))
    plant.reset(sample_gusts(2, np.random.default_rng(3)))
    with pytest.raises(ValueError, match=r"domain edge x = -1\.395"):
        plant.reset(GustSequence((Gust(x0=-1.2, sigma_x=0.1, sigma_y=0.1),)))


@pytest.mark.parametrize("argv", [
    ["export", "missing.pt", "out.onnx"],
    ["controllers", "list", "--registry", "missing.json"],
    ["controllers", "ship", "x", "missing.pt", "--registry", "reg.json"],
    ["train", "--resume"],
])
def test_debug_shows_the_traceback_of_every_command(work, argv, capsys):
    # the commands leave their errors to the CLI's one policy, so --debug reaches them
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and ": error: " in err
    with pytest.raises(Exception):  # noqa: B017 (whichever error the command raises)
        main([*argv, "--debug"])
