"""Export a trained policy to one self-contained ONNX file (what ``gustctrl export`` runs).

The graph is `ActorCritic.forward`, the deployable path: raw observation window ->
observation normalisation -> encoder -> policy mean -> clip to [-1, 1] -> physical
alpha_ddot. Input ``observation_window`` is ``(batch, N, F)`` float32 with a symbolic
batch axis, output ``alpha_ddot`` is ``(batch, 1)``. The metadata of
`gustctrl.deploy.metadata` travels in ``metadata_props``, with the digest of the whole
model (``gustctrl.graph_sha256``, `gustctrl.deploy.metadata.graph_sha256`) that
`OnnxController` checks on every load.

How: torch's TorchScript exporter (``dynamo=False``). torch 2.x defaults to the dynamo
exporter, which needs the optional ``onnxscript`` package and may write the weights to an
external-data side file; the networks here have no data-dependent control flow (the
transformer is written without the fused fast path), so tracing captures them exactly.
The trace uses a batch of 2 so that the batch axis cannot be specialised to 1. Every
export is verified before it is written: ``onnx.checker`` with ``full_check=True``, no
external data, and onnxruntime's answers for batches of 1 and 3 against torch's.
"""

from __future__ import annotations

import hashlib
import io
import os
import tempfile
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import torch

from gustctrl import __version__
from gustctrl.deploy.metadata import INPUT_NAME, OUTPUT_NAME, build_metadata, stamp_digest
from gustctrl.rl.checkpoint import load_checkpoint, load_policy
from gustctrl.rl.networks import ActorCritic

__all__ = ["DEFAULT_OPSET", "ExportError", "export_checkpoint", "export_policy", "to_onnx"]

DEFAULT_OPSET = 17
#: Largest |onnxruntime - torch| accepted by the post-export check (alpha_ddot units).
VERIFY_ATOL = 1e-5


class ExportError(RuntimeError):
    """The exported graph failed a check (shape, external data, numerical agreement)."""


def to_onnx(policy: ActorCritic, plant_meta: dict[str, Any],
            training_config: dict[str, Any] | None = None, *, opset: int = DEFAULT_OPSET,
            extra_metadata: dict[str, str] | None = None) -> onnx.ModelProto:
    """The verified ONNX model of ``policy`` with its metadata (nothing is written).

    Parameters
    ----------
    policy : ActorCritic
        The trained network; its normalisation statistics are baked in as constants.
    plant_meta : dict
        What it was trained on (`GustLiftEnv.plant_meta`: pivot, dt_control, sensors...).
    training_config : dict, optional
        The run's configuration (`TrainConfig.to_dict()`), stored with its sha256.
    opset : int
        ONNX opset (>= 14).
    extra_metadata : dict of str, optional
        More ``metadata_props`` (e.g. the source checkpoint's hash).
    """
    if not isinstance(policy, ActorCritic):
        raise TypeError(f"policy must be an ActorCritic, got {type(policy).__name__}")
    if not isinstance(opset, int) or not 14 <= opset <= 21:
        raise ValueError(f"opset must be an integer in [14, 21], got {opset!r}")
    metadata = build_metadata(plant_meta, policy.window, policy.obs_size,
                              (policy.action_low, policy.action_high), policy.config.encoder,
                              training_config, __version__)
    policy = policy.eval()
    example = torch.zeros(2, policy.window, policy.obs_size)
    buf = io.BytesIO()
    with warnings.catch_warnings(), torch.no_grad():
        # The legacy-exporter deprecation notice and the LSTM tracer notes; the numerical
        # check below is what proves the graph right.
        warnings.simplefilter("ignore")
        torch.onnx.export(
            policy, (example,), buf, dynamo=False, opset_version=opset,
            input_names=[INPUT_NAME], output_names=[OUTPUT_NAME],
            dynamic_axes={INPUT_NAME: {0: "batch"}, OUTPUT_NAME: {0: "batch"}},
            do_constant_folding=True,
        )
    model = onnx.load_from_string(buf.getvalue())
    model.producer_name = "gustctrl"
    model.producer_version = __version__
    model.doc_string = ("gustctrl lift controller: raw observation window (batch, N, F) -> "
                        "alpha_ddot (batch, 1); see metadata_props")
    for key, value in {**metadata, **(extra_metadata or {})}.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, str(value)
    # Last: the digest of the whole model as exported, so the runtime can refuse a file
    # changed afterwards in any way (onnx.checker and onnxruntime accept most such edits).
    stamp_digest(model)
    _verify(model, policy)
    return model


def export_policy(policy: ActorCritic, out: str | Path, plant_meta: dict[str, Any],
                  training_config: dict[str, Any] | None = None, *,
                  opset: int = DEFAULT_OPSET,
                  extra_metadata: dict[str, str] | None = None) -> Path:
    """Export ``policy`` to the single file ``out`` (written atomically); see `to_onnx`."""
    model = to_onnx(policy, plant_meta, training_config, opset=opset,
                    extra_metadata=extra_metadata)
    return _write_atomic(Path(out), model.SerializeToString())


def export_checkpoint(checkpoint: str | Path, out: str | Path, *,
                      opset: int = DEFAULT_OPSET) -> Path:
    """Export the policy of a training checkpoint (or a run directory holding
    ``checkpoint.pt``) with the plant description and configuration saved in it."""
    path = Path(checkpoint)
    if path.is_dir():
        path = path / "checkpoint.pt"
    state = load_checkpoint(path)
    if not state.get("plant_meta"):
        raise ValueError(f"checkpoint {path} has no plant_meta; export the policy with "
                         "export_policy(policy, out, plant_meta=...) instead")
    extra = {"source_checkpoint_sha256": hashlib.sha256(path.read_bytes()).hexdigest()}
    if state.get("iteration") is not None:
        extra["training_iteration"] = str(int(state["iteration"]))
    return export_policy(load_policy(state), out, dict(state["plant_meta"]), state.get("config"),
                         opset=opset, extra_metadata=extra)


# -- internals -------------------------------------------------------------------------
def _verify(model: onnx.ModelProto, policy: ActorCritic) -> None:
    onnx.checker.check_model(model, full_check=True)
    external = [t.name for t in model.graph.initializer
                if t.data_location == onnx.TensorProto.EXTERNAL]
    if external:
        raise ExportError(f"the exported graph keeps {len(external)} tensor(s) in external data "
                          f"({external[:3]}...); it must be one self-contained file")
    dims = model.graph.input[0].type.tensor_type.shape.dim
    if not dims[0].dim_param or [d.dim_value for d in dims[1:]] != [policy.window,
                                                                     policy.obs_size]:
        raise ExportError(f"exported input shape {[d.dim_param or d.dim_value for d in dims]} is "
                          f"not (batch, {policy.window}, {policy.obs_size}) with a symbolic batch")
    import onnxruntime as ort

    session = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(0)
    norm = policy.normalizer
    # Windows spread over a few standard deviations of the training data, so that the
    # check exercises the normaliser's clip and every regime of the action clip.
    spread = (1.0 / norm.scale.numpy()) if norm.enabled else np.ones(policy.obs_size)
    centre = norm.shift.numpy() if norm.enabled else np.zeros(policy.obs_size)
    for batch in (1, 3):
        x = (centre + 3.0 * spread * rng.standard_normal((batch, policy.window, policy.obs_size)))
        x = x.astype(np.float32)
        got = session.run([OUTPUT_NAME], {INPUT_NAME: x})[0]
        with torch.no_grad():
            want = policy(torch.from_numpy(x)).numpy()
        if got.shape != (batch, 1) or not np.allclose(got, want, rtol=0.0, atol=VERIFY_ATOL):
            err = np.max(np.abs(got - want)) if got.shape == want.shape else float("nan")
            raise ExportError(f"onnxruntime and torch disagree on the exported graph (batch "
                              f"{batch}: output shape {got.shape}, max |difference| {err:.3g} > "
                              f"{VERIFY_ATOL})")


def _write_atomic(path: Path, data: bytes) -> Path:
    if path.suffix != ".onnx":
        raise ValueError(f"the output file must end in .onnx, got {str(path)!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes it private; an exported model is meant to be shared
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
