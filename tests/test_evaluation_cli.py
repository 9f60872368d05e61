"""The evaluate, sweep and compare commands and the figures they write (on the toy plant)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_sim_plants import ToyPlant

from gustctrl.cli import main
from gustctrl.cli.compare import split_pivot
from gustctrl.cli.sweep import parse_values
from gustctrl.controllers import P
from gustctrl.evaluation import case_set, sweep_kp
from gustctrl.result_plots import describe, plot_histories, plot_sweep
from gustctrl.sim import Trajectory, simulate

TOY = ["--plant", "test_sim_plants:toy_factory", "--no-progress", "--workers", "1"]


def _is_png(path):
    return path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 5000


def test_evaluate_json(tmp_path, capsys):
    rc = main(["evaluate", "-c", "p:kp=5", "-c", "none", "--cases", "single-3", "--json",
               "--cache", str(tmp_path), *TOY])
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    assert [d["controller"]["type"] for d in data] == ["p", "none"]
    assert len(data[0]["per_case"]) == 3
    assert data[0]["mean"]["reward"] == pytest.approx(
        np.mean([c["reward"] for c in data[0]["per_case"]]))
    # the second run comes from the cache
    main(["evaluate", "-c", "p:kp=5", "--cases", "single-3", "--json", "--cache",
          str(tmp_path), *TOY])
    assert json.loads(capsys.readouterr().out)["n_simulated"] == 0


def test_evaluate_reports_bad_input(capsys):
    assert main(["evaluate", "-c", "p:gain=1", "--cases", "single-3", "--no-cache", *TOY]) == 2
    assert "bad parameters" in capsys.readouterr().err
    assert main(["evaluate", "-c", "p:kp=1", "--cases", "dozen-3", "--no-cache", *TOY]) == 2


def test_sweep_kp_writes_tables_and_figure(tmp_path, capsys):
    rc = main(["sweep", "kp", "--pivot", "both", "--values", "0:2:1,4", "--cases", "single-2",
               "--out", str(tmp_path), "--no-cache", *TOY])
    assert rc == 0
    assert "best Kp" in capsys.readouterr().out
    data = json.loads((tmp_path / "sweep_quarter.json").read_text())
    assert data["values"] == [0, 1, 2, 4] and len(data["mean"]) == 4
    assert (tmp_path / "sweep_mid.csv").read_text().count("\n") == 5
    assert _is_png(tmp_path / "sweep.png")


def test_sweep_pid_tunes_and_reports_cost(tmp_path, capsys):
    rc = main(["sweep", "pid", "--cases", "train:single-2", "--eval-cases", "single-2",
               "--budget", "17", "--compare-kp", "0:10:5", "--out", str(tmp_path),
               "--no-cache", *TOY])
    assert rc == 0
    out = capsys.readouterr().out
    assert "evaluations" in out and "on single-2" in out
    report = json.loads((tmp_path / "tune.json").read_text())
    assert report["tuned"]["n_evaluations"] <= 17
    assert report["eval"]["pid"]["controller"]["type"] == "pid"


def test_compare_writes_figure_table_and_trajectories(tmp_path, capsys):
    rc = main(["compare", "none", "p:kp=5", "p:kp=1@quarter", "--case", "single-15:3",
               "--out", str(tmp_path), *TOY])
    assert rc == 0
    assert _is_png(tmp_path / "compare.png")
    assert (tmp_path / "compare.md").read_text().count("\n") == 5
    traj = Trajectory.load(tmp_path / "2_p.npz")
    assert traj.meta["plant"]["pivot"] == -0.25
    direct = simulate(ToyPlant("quarter"), P(1.0), case_set("single-15")[3].gusts)
    assert np.array_equal(traj.cl, direct.cl)
    assert main(["compare", "none", "--case", "nonsense", "--out", str(tmp_path), *TOY]) == 2


@pytest.mark.slow
def test_compare_batched_gives_the_same_runs(tmp_path, capsys):
    args = ["compare", "none", "pid:kp=8,ki=2,kd=0.1", "p:kp=1@quarter", "--case",
            "single-15:1,4", *TOY, "--no-progress"]
    assert main([*args, "--out", str(tmp_path / "one")]) == 0
    assert main([*args, "--out", str(tmp_path / "batch"), "--batch", "2"]) == 0
    assert (tmp_path / "one" / "compare.csv").read_text() == \
        (tmp_path / "batch" / "compare.csv").read_text()
    # --workers 2 (the last --workers wins): the same runs from a pool, batched or not
    for extra in (["--workers", "2"], ["--workers", "2", "--batch", "2"]):
        assert main([*args, "--out", str(tmp_path / "pool"), *extra]) == 0
        assert (tmp_path / "pool" / "compare.csv").read_text() == \
            (tmp_path / "one" / "compare.csv").read_text()
    assert main([*args, "--out", str(tmp_path / "x"), "--batch", "2", "--ray", "local"]) == 2
    assert "--batch and --ray" in capsys.readouterr().err


@pytest.mark.slow
def test_compare_several_cases_and_the_builtin_comparison(tmp_path, capsys):
    rc = main(["compare", "none", "p:kp=5", "--case", "single-15:1,4", "--out",
               str(tmp_path / "two"), *TOY])
    assert rc == 0
    assert _is_png(tmp_path / "two" / "single-15_1" / "compare.png")
    assert (tmp_path / "two" / "compare.md").read_text().count("\n") == 2 + 4
    # no SPEC: the built-in comparison (baselines + shipped controllers), here on the
    # linear plant to keep it fast
    rc = main(["compare", "--plant", "linear", "--out", str(tmp_path / "builtin"),
               "--no-progress"])
    assert rc == 0
    table = (tmp_path / "builtin" / "compare.md").read_text()
    assert "no control" in table and "three-45:0" in table and "eight-15:11" in table


def test_helpers():
    assert parse_values("0:10:5,12") == [0.0, 5.0, 10.0, 12.0]
    assert parse_values("0:20:10,5:15:5") == [0.0, 5.0, 10.0, 15.0, 20.0]
    with pytest.raises(ValueError, match="start:stop:step"):
        parse_values("0:1")
    assert split_pivot("p:kp=2@quarter") == ("p:kp=2", "quarter")
    assert split_pivot("@ctrl.json") == ("@ctrl.json", None)
    assert split_pivot("p:kp=2@-0.1") == ("p:kp=2", -0.1)
    assert describe({"type": "p", "kp": 60.0}) == "P (Kp=60)"


def test_plot_functions_return_figures(tmp_path):
    gusts = case_set("single-2")[1].gusts
    runs = [simulate(ToyPlant(), P(k), gusts) for k in (0.0, 5.0)]
    fig = plot_histories(runs, path=tmp_path / "h.png")
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend[1].startswith("P (Kp=5)") and f"{runs[1].metrics()['reward']:.2f}" in legend[1]
    # the legend sits outside the axes: its box overlaps neither plot
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    box = fig.legends[0].get_window_extent(renderer)
    assert not any(box.overlaps(ax.get_window_extent(renderer)) for ax in fig.axes)
    # every line its own colour, even two of the same controller type
    colours = [line.get_color() for line in fig.axes[0].get_lines()[:2]]
    assert len(set(colours)) == 2
    assert _is_png(tmp_path / "h.png")
    res = sweep_kp([0, 50, 60, 70], "single-2", "test_sim_plants:toy_factory", n_workers=1,
                   progress=False)
    fig = plot_sweep({"P": res}, inset=(55, 75), path=tmp_path / "s.png")
    assert len(fig.axes[0].child_axes) == 1 and _is_png(tmp_path / "s.png")
    with pytest.raises(ValueError, match="yscale"):
        plot_sweep(res, yscale="log")
    with pytest.raises(ValueError, match="at least one"):
        plot_histories([])


def test_every_line_gets_a_colour_of_its_own():
    from gustctrl.result_plots import COLORS, _styles

    # a policy checkpoint and an ONNX model are both RL: the first takes the paper's blue,
    # the others a colour of their own, so no two lines are told apart by dashes alone
    styles = _styles(["none", "policy", "onnx", "p", "policy"], None)
    colours = [c for c, _ in styles]
    assert colours[:2] == [COLORS["none"], COLORS["policy"]] and colours[3] == COLORS["p"]
    assert len(set(colours)) == 5 and all(d == "-" for _, d in styles)


def test_pid_start_gains_keep_their_order():
    from gustctrl.cli.sweep import _gains

    assert _gains("33.7,2395,1.36") == [33.7, 2395.0, 1.36]
    with pytest.raises(ValueError, match="KP,KI,KD"):
        _gains("1,2")
