"""`gustctrl simulate`: an episode on the plant (coarse grid) and a raw flow run."""

import json

import numpy as np
import pytest

from gustctrl.cli import main
from gustctrl.sim import Trajectory


@pytest.mark.slow
def test_simulate_episode_writes_history_summary_and_pictures(tmp_path):
    out = tmp_path / "ep"
    rc = main(["simulate", "--dx", "0.03", "--gusts", "1", "--seed", "3", "--pivot", "quarter",
               "--controller", "p:kp=1", "--duration", "0.6", "--animate", "--out", str(out),
               "--no-progress"])
    assert rc == 0
    for name in ("trajectory.npz", "trajectory.csv", "summary.json", "lift.png",
                 "vorticity.png", "animation.gif"):
        assert (out / name).stat().st_size > 0, name
    summary = json.loads((out / "summary.json").read_text())
    traj = Trajectory.load(out / "trajectory.npz")
    assert traj.n_steps == 20 and summary["metrics"]["n_steps"] == 20
    assert summary["metrics"]["reward"] == np.sum(traj.rewards)
    assert summary["plant"]["pivot"] == -0.25 and summary["controller"]["type"] == "p"
    assert len(summary["gusts"]) == 1


def test_simulate_flow_mode_with_a_gust_and_a_ramp(tmp_path):
    out = tmp_path / "flow"
    rc = main(["simulate", "--flow", "--dx", "0.03", "--time", "0.12", "--pitch",
               "ramp:accel=2,start=0.05", "--pivot", "quarter", "--gust", "Dy=0.2,y0=0.1",
               "--out", str(out), "--no-progress"])
    assert rc == 0
    rows = (out / "forces.csv").read_text().splitlines()
    assert rows[0] == "t,cl,cd,alpha,alpha_dot,circulation" and len(rows) == 1 + 10
    assert (out / "final_state.npz").exists() and (out / "vorticity.png").exists()
    # a stored state restarts the flow (same set-up), and a mismatched one is refused
    again = ["simulate", "--flow", "--dx", "0.03", "--time", "0.06", "--pitch",
             "ramp:accel=2,start=0.05", "--initial-state", str(out / "final_state.npz"),
             "--out", str(tmp_path / "again"), "--no-progress"]
    assert main([*again, "--pivot", "quarter"]) == 0
    t = [float(r.split(",")[0]) for r in (tmp_path / "again" / "forces.csv").read_text()
         .splitlines()[1:]]
    assert abs(t[0] - 0.132) < 1e-9
    # the CLI reports the mismatch in one line (exit 2); --debug re-raises it
    assert main([*again, "--pivot", "mid"]) == 2
    with pytest.raises(ValueError, match="pivot"):
        main([*again, "--pivot", "mid", "--debug"])
