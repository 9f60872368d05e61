"""``gustctrl export CHECKPOINT OUT.onnx``: a trained policy as one deployable ONNX file.

CHECKPOINT is a training checkpoint, a policy file (``policies/iter_*.pt``,
``pretrained.pt``) or a run directory holding ``checkpoint.pt``. The file written holds the
whole controller (normalisation, encoder, policy mean, action scaling and clip) and its
metadata; run it with ``onnx:path=OUT.onnx`` anywhere a controller spec is accepted.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

__all__ = ["register"]


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "export", help="export a trained policy to a self-contained ONNX file",
        description="Export the policy of a checkpoint (or run directory) to one ONNX file: "
        "input (batch, N, 12) float32 raw observation window, output (batch, 1) alpha_ddot, "
        "with the pivot, control step, limits, feature order and training config in its "
        "metadata. The export is verified against torch before it is written.")
    p.add_argument("checkpoint", type=Path, help="checkpoint file or run directory")
    p.add_argument("out", type=Path, help="output file (.onnx)")
    p.add_argument("--opset", type=int, default=None, help="ONNX opset (default 17)")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gustctrl.deploy.export import DEFAULT_OPSET, export_checkpoint
    from gustctrl.deploy.runtime import OnnxController

    path = export_checkpoint(args.checkpoint, args.out, opset=args.opset or DEFAULT_OPSET)
    info = OnnxController(path).info
    summary = {
        "out": str(path), "bytes": path.stat().st_size, "encoder": info.encoder,
        "input": [None, info.window, info.n_features], "pivot": info.pivot,
        "dt_control": info.dt_control, "action_limits": list(info.action_limits),
        "trained_on": info.trained_on(), "training_config_sha256": info.training_config_sha256,
    }
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        t = summary["trained_on"]
        print(f"wrote {path} ({summary['bytes'] / 1024:.0f} KiB): {info.encoder}, input "
              f"(batch, {info.window}, {info.n_features}) -> alpha_ddot (batch, 1) in "
              f"{list(info.action_limits)}; trained on plant {t['plant']}, pivot {t['pivot']} "
              f"(d = {info.pivot:g}), {t['n_gusts']} gust(s), dt_control {info.dt_control:g}")
    return 0
