"""Embed an exported controller with onnxruntime and numpy alone, and close the loop.

    python examples/deploy_onnx.py [exported/linear_mid_single.onnx] [--steps 100]

`EmbeddedController` below is all a deployment needs: the ``.onnx`` file, onnxruntime and
numpy. It reads the metadata the exporter wrote (window length, feature order, pivot,
control step, limits), keeps the last N observations [C_dp(1..10), C_L, alpha], fills
the window with the first observation after a reset, and returns the pitch acceleration
to hold over the next control step. The loop runs it on gustctrl's linear plant as a
stand-in for the experiment (swap in your rig's sensor read-out and actuator), next to
gustctrl's own `OnnxController`, and checks that the two agree and that torch was never
imported.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import onnxruntime as ort

DEFAULT_MODEL = Path(__file__).resolve().parents[1] / "exported" / "linear_mid_single.onnx"


class EmbeddedController:
    """An exported gustctrl controller, with no dependency beyond onnxruntime and numpy."""

    def __init__(self, path: str | Path) -> None:
        options = ort.SessionOptions()
        options.intra_op_num_threads = 1  # one small model, one decision at a time
        self.session = ort.InferenceSession(str(path), options,
                                            providers=["CPUExecutionProvider"])
        meta = self.session.get_modelmeta().custom_metadata_map
        self.window = int(meta["window"])
        self.features = [f["name"] for f in json.loads(meta["features"])]
        self.pivot = float(meta["pivot"])
        self.dt_control = float(meta["dt_control"])
        self.action_limits = tuple(json.loads(meta["action_limits"]))
        self.input = self.session.get_inputs()[0].name
        self.buffer = np.zeros((1, self.window, len(self.features)), dtype=np.float32)
        self.fresh = True

    def reset(self) -> None:
        self.fresh = True

    def decide(self, cdp: np.ndarray, cl: float, alpha: float) -> float:
        """alpha_ddot for the next control step from the latest measurement."""
        obs = np.concatenate([cdp, [cl, alpha]]).astype(np.float32)
        if self.fresh:  # the same padding the policy was trained with
            self.buffer[0, :] = obs
            self.fresh = False
        else:
            self.buffer[0, :-1] = self.buffer[0, 1:]
            self.buffer[0, -1] = obs
        return float(self.session.run(None, {self.input: self.buffer})[0][0, 0])


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("model", nargs="?", type=Path, default=DEFAULT_MODEL)
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--seed", type=int, default=0, help="seed of the random gust")
    args = p.parse_args()

    ctrl = EmbeddedController(args.model)
    print(f"{args.model.name}: window {ctrl.window} x {len(ctrl.features)} features "
          f"{ctrl.features[0]}..{ctrl.features[-1]}, pivot d = {ctrl.pivot:g}, "
          f"dt_control {ctrl.dt_control:g}, limits {ctrl.action_limits}")

    # The plant side: gustctrl's linear model as the stand-in for the experiment.
    from gustctrl.deploy.runtime import OnnxController
    from gustctrl.gusts import sample_gusts
    from gustctrl.plant.linear import LinearPlant
    from gustctrl.reward import episode_rewards

    plant = LinearPlant(pivot=ctrl.pivot, dt_control=ctrl.dt_control,
                        action_limits=ctrl.action_limits)
    reference = OnnxController(args.model)
    reference.bind(plant)  # refuses a plant the controller was not trained for
    ctrl.reset()
    reference.reset()
    m = plant.reset(sample_gusts(1, np.random.default_rng(args.seed)))
    cl, applied, worst = [], [], 0.0
    for _ in range(args.steps):
        a = ctrl.decide(m.cdp, m.cl, m.alpha)
        worst = max(worst, abs(a - reference(m)))
        m, cut = plant.step(a)
        cl.append(m.cl)
        applied.append(m.action)
        if cut:
            break
    reward = episode_rewards(np.array(cl), np.array(applied), cut).sum()
    print(f"{len(cl)} steps, sum of rewards {reward:.2f}, peak |C_L| {np.max(np.abs(cl)):.3f}, "
          f"max |alpha_ddot| {np.max(np.abs(applied)):.2f}")
    print(f"largest difference from gustctrl's OnnxController: {worst:.1e}")
    print(f"torch imported: {'torch' in sys.modules}")
    return 0 if worst == 0.0 and "torch" not in sys.modules else 1


if __name__ == "__main__":
    sys.exit(main())
