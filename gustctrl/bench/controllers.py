"""Per-decision latency of the deployable controllers (what ``gustctrl bench controller``
runs; its options and printing are in `gustctrl.cli.bench`).

A decision is one ``controller(measurement)`` call, the whole work a controller does per
control step: for the learned controllers that is the window update and one batch-1
inference. The ONNX controller (onnxruntime, one thread), the same policy in torch (one
thread), PID and P are timed on the measurements of a recorded closed-loop gust episode
on the linear plant, in interleaved blocks so that machine noise affects all alike. The
bar is an ONNX median of at most `BAR_US` microseconds; the result also gives the control
period of a real plate, dt_control * c / U, for c = 0.1 m at U = 10 m/s.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from gustctrl.bench.machine import pin_threads
from gustctrl.limits import check_limit

__all__ = ["BAR_US", "CHORD_M", "SPEED_M_S", "bench_controllers", "control_period_s"]

BAR_US = 100.0
#: The dimensional example of the issue: a 0.1 m plate in a 10 m/s stream.
CHORD_M, SPEED_M_S = 0.1, 10.0


def control_period_s(dt_control: float = 0.03, chord_m: float = CHORD_M,
                     speed_m_s: float = SPEED_M_S) -> float:
    """Seconds per control step of a real plate: the convective time c/U times dt_control."""
    return float(dt_control) * float(chord_m) / float(speed_m_s)


def bench_controllers(onnx_path: str | Path | None = None,
                      checkpoint: str | Path | None = None, *, decisions: int = 5000,
                      blocks: int = 5, warmup: int = 200, threads: int = 1) -> dict[str, Any]:
    """Median and p99 latency per decision (microseconds) of ONNX, torch policy, PID and P.

    Parameters
    ----------
    onnx_path, checkpoint : path, optional
        The exported controller and the checkpoint it came from. Default: the first
        shipped controller that has a checkpoint; if there is none, a freshly initialised
        paper transformer exported to a temporary file.
    decisions : int
        Timed decisions per controller, split into ``blocks`` interleaved blocks.
    warmup : int
        Untimed decisions per controller first.
    threads : int
        Threads of the onnxruntime session and of torch.
    """
    for name, value in (("decisions", decisions), ("blocks", blocks)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    check_limit("decisions", decisions, "decisions")
    check_limit("decisions", warmup, "warmup")
    check_limit("threads", threads, "threads")
    if isinstance(warmup, bool) or not isinstance(warmup, int) or warmup < 0:
        raise ValueError(f"warmup must be an integer >= 0, got {warmup!r}")
    pin_threads(threads)
    import torch

    from gustctrl.controllers import PID, P
    from gustctrl.deploy.runtime import OnnxController
    from gustctrl.rl.policy_controller import PolicyController

    torch.set_num_threads(threads)
    with tempfile.TemporaryDirectory() as tmp:
        onnx_path, checkpoint, source = _models(onnx_path, checkpoint, Path(tmp))
        onnx = OnnxController(onnx_path, threads=threads)
        controllers = {
            "onnx": onnx,
            "torch": PolicyController.from_checkpoint(checkpoint),
            "pid": PID(kp=20.0, ki=5.0, kd=0.5),
            "p": P(kp=20.0),
        }
        episode = _episode(onnx.pivot)
        _check_same_policy(onnx, controllers["torch"], episode, onnx_path, checkpoint)
        controllers["onnx_session_run"] = _SessionOnly(onnx, episode)
        per = {name: [] for name in controllers}
        for block in range(-1, blocks):
            for name, ctrl in controllers.items():
                n = warmup if block < 0 else decisions // blocks
                times = _time_calls(ctrl, episode, n)
                if block >= 0:
                    per[name].append(times)
    results: dict[str, Any] = {}
    for name, chunks in per.items():
        t = np.concatenate(chunks) * 1e6
        results[name] = {"median_us": float(np.median(t)), "p99_us": float(np.percentile(t, 99)),
                         "mean_us": float(np.mean(t)), "n": int(t.size)}
    period = control_period_s(onnx.dt_control)
    return {
        "model": source, "encoder": onnx.info.encoder, "window": onnx.window,
        "threads": threads, "decisions_per_controller": results["onnx"]["n"],
        "latency": results, "bar_us": BAR_US,
        "meets_bar": results["onnx"]["median_us"] <= BAR_US,
        "control_period": {"dt_control": onnx.dt_control, "chord_m": CHORD_M,
                           "speed_m_s": SPEED_M_S, "seconds": period},
        "onnx_median_fraction_of_period": results["onnx"]["median_us"] * 1e-6 / period,
        "onnx_p99_fraction_of_period": results["onnx"]["p99_us"] * 1e-6 / period,
    }


# -- internals -------------------------------------------------------------------------
def _models(onnx_path, checkpoint, tmp: Path) -> tuple[Path, Path, str]:
    if onnx_path is not None and checkpoint is not None:
        return Path(onnx_path), Path(checkpoint), str(onnx_path)
    if onnx_path is not None or checkpoint is not None:
        raise ValueError("give both --onnx and --checkpoint (the torch timing needs the "
                         "checkpoint the ONNX file was exported from), or neither")
    from gustctrl.deploy.registry import load_registry

    for entry in load_registry():
        if "checkpoint" in entry.files and not entry.verify(deep=False):
            return entry.onnx, entry.files["checkpoint"], f"shipped:{entry.name}"
    import torch

    from gustctrl.deploy.export import export_policy
    from gustctrl.envs.single import GustLiftEnv
    from gustctrl.rl.checkpoint import save_checkpoint
    from gustctrl.rl.networks import ActorCritic
    from gustctrl.rl.ppo import policy_state

    torch.manual_seed(0)
    meta = GustLiftEnv().plant_meta
    policy = ActorCritic.for_plant(meta)
    save_checkpoint(tmp / "policy.pt", policy_state(policy, meta, None))
    export_policy(policy, tmp / "policy.onnx", meta)
    return tmp / "policy.onnx", tmp / "policy.pt", "untrained paper transformer"


#: Largest |ONNX - torch| action on the same measurements for the two to count as one
#: policy: ten times the exporter's own check (`gustctrl.deploy.export.VERIFY_ATOL`).
SAME_POLICY_ATOL = 1e-4


def _check_same_policy(onnx, torch_ctrl, episode: list, onnx_path, checkpoint) -> None:
    """Refuse an ``--onnx``/``--checkpoint`` pair that is not one policy: timing a model
    against another one's torch copy would compare two different controllers."""
    ms = episode[: max(onnx.window + 5, 30)]
    worst = 0.0
    for ctrl in (onnx, torch_ctrl):
        ctrl.reset()
    try:
        for m in ms:
            worst = max(worst, abs(float(onnx(m)) - float(torch_ctrl(m))))
    except ValueError as exc:  # e.g. another window or feature count
        raise ValueError(f"--onnx {onnx_path} and --checkpoint {checkpoint} are not the same "
                         f"policy ({exc}); give the checkpoint the ONNX file was exported "
                         "from") from None
    if not worst <= SAME_POLICY_ATOL:
        raise ValueError(f"--onnx {onnx_path} and --checkpoint {checkpoint} are not the same "
                         f"policy: their actions on the same {len(ms)} measurements differ by "
                         f"up to {worst:.3g} (> {SAME_POLICY_ATOL:g}); give the checkpoint "
                         "the ONNX file was exported from")
    for ctrl in (onnx, torch_ctrl):
        ctrl.reset()


def _episode(pivot: float) -> list:
    """The measurements of a P-controlled single-gust episode on the linear plant."""
    from gustctrl.controllers import P
    from gustctrl.gusts import sample_gusts
    from gustctrl.plant.linear import LinearPlant
    from gustctrl.sim import simulate

    traj = simulate(LinearPlant(pivot=pivot), P(kp=20.0),
                    sample_gusts(1, np.random.default_rng(0)), n_steps=99)
    return list(traj.measurements())


def _time_calls(ctrl, episode: list, n: int) -> np.ndarray:
    times = np.empty(n)
    clock = time.perf_counter
    for i in range(n):
        m = episode[i % len(episode)]
        if i % len(episode) == 0:
            ctrl.reset()
        t0 = clock()
        ctrl(m)
        times[i] = clock() - t0
    return times


class _SessionOnly:
    """The ONNX inference alone on a fixed window (no window update, no conversion), timed
    like a controller to show where a decision's time goes."""

    def __init__(self, onnx, episode: list) -> None:
        self.session, self.feed = onnx.session, [onnx.output_name]
        rows = [m.observation(onnx.info.observation_extras) for m in episode[: onnx.window]]
        rows += [rows[-1]] * (onnx.window - len(rows))
        self.inputs = {onnx.input_name: np.asarray([rows], dtype=np.float32)}

    def reset(self) -> None:
        pass

    def __call__(self, measurement) -> float:
        return self.session.run(self.feed, self.inputs)[0][0, 0]
