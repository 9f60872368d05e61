"""Bad inputs get one line, not a traceback: the CLI cases of issue 20 and the API coercions.

Every CLI case runs `gustctrl.cli.main` (what the installed script calls) and checks exit
status 2, one ``gustctrl <cmd>: error:`` line naming the option or file, and no
traceback; a few run the real installed entry point in a subprocess, with and without
``--debug``.
"""

import itertools
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gustctrl.cli import main
from gustctrl.envs.single import GustLiftEnv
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
        "bad_curve.csv": "iteration,mean_reward\n1,2.5\n2,abc\n",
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
    # issue 40: every user-given size has a documented limit (gustctrl.limits)
    ("sweep-values-limit", ["sweep", "kp", "--plant", "linear", "--values", "0:1e9:1e-9"],
     "--values: range '0:1e9:1e-9': 1e+18 is above the limit of 1,000 values per sweep"),
    ("sweep-values-nan", ["sweep", "kp", "--plant", "linear", "--values", "1,nan"], "--values"),
    ("sweep-budget-limit", ["sweep", "pid", "--plant", "linear", "--budget", "1e9"], "--budget"),
    ("sim-duration-limit", [*LIN, "--duration", "1e12"],
     "--duration: 1e+12 is above the limit of 3,000 time units per episode"),
    ("sim-gusts-limit", [*LIN, "--gusts", "100000"],
     "--gusts: 100000 is above the limit of 64 gusts per episode"),
    ("sim-flow-steps-limit", [*FLOW[:-2], "--time", "100", "--dt", "1e-9", "--out", "out"],
     "solver steps per flow run"),
    ("sim-dx-limit", [*FLOW[:1], "--flow", "--dx", "1e-5", "--no-progress", "--out", "out"],
     "--dx"),
    ("eval-cases-limit", ["evaluate", "--plant", "linear", "-c", "none", "--cases",
                          "single-100000000"], "--cases single-100000000"),
    ("eval-gust-count-limit", ["evaluate", "--plant", "linear", "-c", "none", "--cases",
                               "n1000-2"], "gusts per episode"),
    ("eval-steps-limit", ["evaluate", "--plant", "linear", "-c", "none", "--steps", "1e9"],
     "--steps"),
    ("eval-workers-limit", ["evaluate", "--plant", "linear", "-c", "none", "--workers", "5000"],
     "--workers"),
    ("eval-batch-limit", ["evaluate", "--plant", "linear", "-c", "none", "--batch", "100000"],
     "--batch"),
    ("train-iterations-limit", ["train", "config.json", "--iterations", "10000000"],
     "--iterations"),
    ("bench-decisions-limit", ["bench", "controller", "--decisions", "1000000000"],
     "--decisions"),
    # issue 40: messages give the right reason and name the file or option
    ("train-dev-null", ["train", "/dev/null"], "/dev/null is not a regular file"),
    ("train-folder", ["train", "."], ". is a folder"),
    ("curves-broken-csv", ["curves", "bad_curve.csv", "--out", "c.png"],
     "bad_curve.csv, line 3, column 'mean_reward': 'abc' is not a number"),
    ("stability-inf-gain", ["linear", "stability", "--gains", "1,inf"], "--gains"),
    ("stability-dt-nan", ["linear", "stability", "--dt", "nan"], "--dt"),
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


# == issue 40: the classes of the second reliability round ===================================
REPO = Path(__file__).resolve().parents[1]
TINY_RUN = {"name": "tiny", "seed": 0,
            "env": {"plant": "linear", "pivot": "mid", "n_gusts": 1, "episode_steps": 10},
            "ppo": {"iterations": 500, "num_envs": 2, "update_epochs": 1,
                    "num_minibatches": 1},
            "network": {"encoder": "mlp", "mlp_hidden": [8]}}


# -- lost data: one process per run directory --------------------------------------------------
_HOLD = ("import sys, time\n"
         "from gustctrl.rl.rundir import own_run_dir\n"
         "with own_run_dir(sys.argv[1]):\n"
         "    print('held', flush=True)\n"
         "    time.sleep(600)\n")


def test_a_second_process_on_a_run_directory_is_refused_and_kill_9_frees_it(work, capsys):
    (work / "tiny.json").write_text(json.dumps(TINY_RUN))
    holder = subprocess.Popen([sys.executable, "-c", _HOLD, "run"], stdout=subprocess.PIPE,
                              text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        assert _run_main(["train", "tiny.json", "--out", "run", "--iterations", "1",
                          "--quiet"]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and "Traceback" not in err
        assert f"run directory run is in use by another process (pid {holder.pid})" in err
        assert not (work / "run" / "checkpoint.pt").exists()  # nothing of it was written
    finally:
        holder.kill()  # SIGKILL: the lock dies with the process, nothing is left to clean up
        holder.wait()
    assert main(["train", "tiny.json", "--out", "run", "--iterations", "1", "--quiet"]) == 0
    assert (work / "run" / "checkpoint.pt").is_file()


def test_the_run_lock_is_reentrant_in_one_process_and_released_after(tmp_path):
    from gustctrl.rl.rundir import LOCK_NAME, RunDirectoryBusy, own_run_dir

    (tmp_path / "r" / "policies").mkdir(parents=True)
    left = [tmp_path / "r" / ".checkpoint.pt.x1.tmp", tmp_path / "r" / "policies" / ".i.pt.tmp"]
    for f in left:  # what a writer killed mid-write leaves
        f.write_text("partial")
    with own_run_dir(tmp_path / "r"), own_run_dir(tmp_path / "r"):  # train -> pretrain
        assert not any(f.exists() for f in left)
        assert (tmp_path / "r" / LOCK_NAME).read_text().strip() == str(os.getpid())
        probe = subprocess.run([sys.executable, "-c", _HOLD.replace("600", "0"),
                                str(tmp_path / "r")], capture_output=True, text=True)
        assert probe.returncode != 0 and RunDirectoryBusy.__name__ in probe.stderr
    done = subprocess.run([sys.executable, "-c", _HOLD.replace("600", "0"), str(tmp_path / "r")],
                          capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.strip() == "held"


@pytest.mark.slow
def test_two_train_processes_on_one_out(work):
    """The issue's case: two `gustctrl train` on the same --out; the second gets one line."""
    (work / "tiny.json").write_text(json.dumps(TINY_RUN))
    first = subprocess.Popen([*_cli_cmd(), "train", "tiny.json", "--out", "same", "--quiet"],
                             stderr=subprocess.PIPE, text=True)
    try:
        lock = work / "same" / ".gustctrl-run.lock"
        for _ in range(600):
            if lock.is_file() and lock.read_text().strip() == str(first.pid):
                break
            import time

            time.sleep(0.1)
        second = _cli(["train", "tiny.json", "--out", "same", "--quiet"])
        assert second.returncode == 2 and second.stderr.count("\n") == 1
        assert "run directory same is in use by another process" in second.stderr
    finally:
        first.kill()
        first.wait()


def _cli_cmd() -> list[str]:
    script = Path(sys.executable).with_name("gustctrl")
    return [str(script)] if script.exists() else [sys.executable, "-m", "gustctrl.cli"]


# -- unbounded work: the limits of the API ------------------------------------------------------
def test_the_api_refuses_what_the_command_line_refuses():
    from gustctrl.evaluation import Evaluator, case_set
    from gustctrl.limits import LIMITS, LimitError
    from gustctrl.rl.config import TrainConfig
    from gustctrl.sim import resolve_steps

    rng = np.random.default_rng(0)
    cases = [
        (lambda: sample_gusts(100_000, rng), "number of gusts n: 100000"),
        (lambda: GustSequence(tuple(Gust() for _ in range(65))), "gust sequence: 65"),
        (lambda: case_set("single-100000000"), "case count: 100000000"),
        (lambda: resolve_steps(0.03, duration=1e12), "duration: 1e\\+12"),
        (lambda: resolve_steps(1e-9, duration=1.0), "control steps per episode"),
        (lambda: resolve_steps(0.03, n_steps=10**9), "n_steps"),
        (lambda: Evaluator("linear", n_workers=10**4), "n_workers"),
        (lambda: Evaluator("linear", batch=10**6), "batch"),
        (lambda: TrainConfig.from_dict({"ppo": {"num_envs": 10**6}}).validate(), "num_envs"),
        (lambda: TrainConfig.from_dict({"ppo": {"num_envs": 1000}}).validate(),
         "ppo.num_envs x the steps"),
        (lambda: TrainConfig.from_dict({"env": {"window": 10**5}}).validate(), "env.window"),
    ]
    for make, message in cases:
        with pytest.raises(LimitError, match=message):
            make()
    from gustctrl.evaluation import sweep_kp

    endless = (float(i) for i in itertools.count())  # a generator is counted, not expanded
    with pytest.raises(LimitError, match="values per sweep"):
        sweep_kp(endless, "single-1")
    assert all(lim.maximum > 0 and lim.unit for lim in LIMITS.values())


def test_every_limit_is_documented():
    from gustctrl.limits import limits_table

    assert limits_table() in (REPO / "docs" / "reliability.md").read_text()


# -- tampered ONNX ------------------------------------------------------------------------------
def _edit_onnx(src: Path, dst: Path, edit) -> Path:
    import onnx

    model = onnx.load(str(src))
    edit(model)
    onnx.save_model(model, str(dst))
    return dst


def _gemm_alpha(model) -> None:
    import onnx

    gemm = next(n for n in model.graph.node if n.op_type == "Gemm")
    kept = [a for a in gemm.attribute if a.name != "alpha"]
    del gemm.attribute[:]
    gemm.attribute.extend([*kept, onnx.helper.make_attribute("alpha", 2.0)])


def _no_digest(model) -> None:
    from gustctrl.deploy.metadata import DIGEST_KEY

    keep = [p for p in model.metadata_props if p.key != DIGEST_KEY]
    del model.metadata_props[:]
    model.metadata_props.extend(keep)


def test_a_changed_gemm_alpha_or_a_removed_digest_is_refused(work, capsys, monkeypatch):
    from gustctrl.deploy.runtime import OnnxController, OnnxModelError

    monkeypatch.delenv("GUSTCTRL_TRUST_UNSIGNED", raising=False)
    shipped = REPO / "exported" / "linear_mid_single.onnx"
    alpha = _edit_onnx(shipped, work / "alpha.onnx", _gemm_alpha)
    bare = _edit_onnx(shipped, work / "bare.onnx", _no_digest)
    import onnxruntime as ort

    ort.InferenceSession(str(alpha), providers=["CPUExecutionProvider"])  # it still runs
    with pytest.raises(OnnxModelError, match=r"alpha\.onnx does not match"):
        OnnxController(alpha)
    with pytest.raises(OnnxModelError, match=r"bare\.onnx carries no .*--trust-unsigned"):
        OnnxController(bare)
    sim = ["simulate", "--plant", "linear", "--no-progress", "--out", "o", "--controller"]
    for path, names in ((alpha, "alpha.onnx does not match"), (bare, "bare.onnx carries no")):
        assert main([*sim, f"onnx:path={path}"]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and names in err
    # the user's explicit trust: the CLI flag (anywhere) or the API argument
    assert main([*sim, f"onnx:path={bare}", "--trust-unsigned"]) == 0
    assert "GUSTCTRL_TRUST_UNSIGNED" not in os.environ  # not left behind by main()
    OnnxController(bare, trust_unsigned=True)
    with pytest.raises(OnnxModelError):
        OnnxController(alpha, trust_unsigned=True)  # trust does not excuse a wrong digest


# -- non-finite results -------------------------------------------------------------------------
HUGE = [{"Dy": 0.5, "strength": 1e300}]


def test_a_non_finite_lift_or_reward_is_a_divergence_never_a_number(work, capsys):
    from gustctrl.controllers import NoControl
    from gustctrl.errors import DivergenceError
    from gustctrl.sim import simulate

    gusts = GustSequence.from_list(HUGE)
    with pytest.raises(DivergenceError, match=r"diverged at step 1 \(t = 0\.03\): reward -inf"):
        simulate(LinearPlant(), NoControl(), gusts)
    (work / "huge.json").write_text(json.dumps(HUGE))
    assert main([*LIN, "--gusts-json", "huge.json"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "diverged at step 1" in err
    assert not (work / "out" / "summary.json").exists()
    assert main(["evaluate", "--plant", "linear", "-c", "none", "--cases", "huge.json",
                 "--no-progress", "--out", "r.json"]) == 2
    assert "diverged" in capsys.readouterr().err
    assert not (work / "r.json").exists()
    entries = list((work / "cache").rglob("*.json")) if (work / "cache").exists() else []
    assert entries == []  # never cached


def test_a_linear_plant_whose_state_overflows_diverges_and_keeps_its_last_state():
    from gustctrl.errors import DivergenceError
    from gustctrl.plant.base import PlantList

    plant = LinearPlant()
    plant.reset()
    plant._x[:] = 1e308  # as a gust of strength 1e300 leaves it a few steps later
    before = plant.snapshot()
    with pytest.raises(DivergenceError, match="the linear plant diverged at step 1"):
        plant.step(0.0)
    assert plant.t == 0.0 and np.array_equal(plant.snapshot().x, before.x)
    batch = PlantList([LinearPlant(), LinearPlant()])
    batch.reset([None, None])
    batch.plants[1]._x[:] = 1e308
    out = batch.step([0.0, 0.0])
    assert sorted(out.measurements) == [0] and isinstance(out.diverged[1], DivergenceError)


# -- half-handled errors ------------------------------------------------------------------------
def test_compare_refuses_a_shipped_controller_whose_file_is_missing_or_wrong(work, capsys,
                                                                             monkeypatch):
    import shutil

    for name in ("controllers", "exported"):
        (work / "repo" / name).mkdir(parents=True)
    registry = json.loads((REPO / "controllers" / "registry.json").read_text())
    entry = next(e for e in registry["controllers"] if e["name"] == "linear_mid_single")
    shutil.copy(REPO / entry["onnx"], work / "repo" / entry["onnx"])
    registry["controllers"] = [{**entry, "files": {}}]
    (work / "repo" / "controllers" / "registry.json").write_text(json.dumps(registry))
    monkeypatch.setenv("GUSTCTRL_REGISTRY", str(work / "repo" / "controllers" / "registry.json"))
    onnx_file = work / "repo" / entry["onnx"]
    onnx_file.write_bytes(onnx_file.read_bytes() + b"\0")
    builtin = ["compare", "--plant", "linear", "--case", "single-15:0", "--out", "cmp",
               "--workers", "1", "--no-progress"]
    assert main(builtin) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "linear_mid_single" in err and "sha256" in err
    onnx_file.unlink()
    assert main(builtin) == 2
    assert "is missing" in capsys.readouterr().err
    assert not (work / "cmp" / "compare.md").exists()


def test_worker_warnings_arrive_as_one_line(capfd, monkeypatch):
    import warnings

    from gustctrl.errors import PROG_ENV
    from gustctrl.runners import process_pool

    monkeypatch.setenv(PROG_ENV, "gustctrl evaluate")
    with process_pool(1) as pool:
        pool.submit(warnings.warn, "a warning\nfrom a worker").result()
    err = capfd.readouterr().err
    assert err.strip().splitlines() == ["gustctrl evaluate: warning: a warning from a worker"]


def test_the_api_names_a_plant_or_controller_argument_of_the_wrong_type():
    import gustctrl

    with pytest.raises(TypeError, match=r"plant must be a Plant .*got str 'linear'.*make_plant"):
        gustctrl.simulate("linear", gustctrl.P(60))
    with pytest.raises(TypeError, match=r"controller must be a Controller .*controller_from_spec"):
        gustctrl.simulate(LinearPlant(), "p:kp=60")
    with pytest.raises(TypeError, match="plant must be a Plant"):
        gustctrl.P(60).bind("linear")
    plants = gustctrl.make_plant_batch("linear", "mid", 2)
    with pytest.raises(TypeError, match=r"controllers\[1\] must be a Controller"):
        gustctrl.simulate_batch(plants, [gustctrl.P(60), 60], [None, None])


def test_bench_controller_refuses_an_onnx_and_a_checkpoint_of_two_policies(work, capsys):
    other = REPO / "controllers" / "ibpm_quarter_single" / "policy.pt"
    assert main(["bench", "controller", "--onnx", str(REPO / "exported" / "linear_mid_single.onnx"),
                 "--checkpoint", str(other), "--decisions", "10"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "are not the same policy" in err and "--checkpoint" in err
