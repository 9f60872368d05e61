"""An exported controller run by onnxruntime alone: `OnnxController`.

This is the deployment path, so nothing on it imports torch (a test checks): the model
file holds the whole policy, its metadata say what plant it expects, and the controller
keeps the observation window itself, padded exactly as in training
(`gustctrl.plant.observation.ObservationWindow`, the environment's own: the first
measurement after `reset` fills the window). Torch is never imported (gymnasium is, only
because ``import gustctrl`` registers the task with it).

`OnnxController` implements the `gustctrl.controllers.Controller` protocol and is
registered as controller type ``"onnx"``, so ``controller_from_spec("onnx:path=m.onnx")``,
`gustctrl.sim.simulate` and `gustctrl.evaluation.evaluate` run it like a P or PID law.
Every load recomputes the digest of the whole model and refuses a file that differs from
the ``gustctrl.graph_sha256`` written at export (`check_digest`): any edited node,
attribute, weight, input or output, opset or metadata entry. A file without the digest is
refused too, unless the caller trusts it explicitly (``trust_unsigned=True``, or
``--trust-unsigned`` on the command line, which sets ``GUSTCTRL_TRUST_UNSIGNED=1``).
"""

from __future__ import annotations

import copy
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort

from gustctrl.deploy.metadata import (
    DIGEST_KEY,
    MetadataError,
    ModelInfo,
    graph_sha256,
)
from gustctrl.errors import TRUST_ENV
from gustctrl.plant.base import Measurement, Plant, check_trained_setup
from gustctrl.plant.observation import ObservationWindow

__all__ = ["MetadataError", "OnnxController", "OnnxModelError", "check_digest", "open_session",
           "trusts_unsigned"]


class OnnxModelError(ValueError):
    """An ONNX file cannot be used as a controller: unreadable, truncated or wrong shape."""


def open_session(path: str | Path, threads: int = 1) -> ort.InferenceSession:
    """An onnxruntime CPU session on ``path`` with ``threads`` intra-op threads.

    One thread is the default: a decision is a few small matrix products, and with more
    threads the hand-over between them costs more than it saves (and competes with the
    plant, or with the other controllers of an evaluation, for the cores).
    """
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads must be an integer >= 1, got {threads!r}")
    path = Path(path)
    data = _read_model(path)
    return _session(path, data, threads)


def _read_model(path: Path) -> bytes:
    if not path.is_file():
        raise OnnxModelError(f"ONNX model {str(path)!r} does not exist")
    try:
        return path.read_bytes()
    except OSError as exc:
        raise OnnxModelError(f"ONNX model {path}: cannot be read ({exc.strerror or exc})") \
            from None


def _session(path: Path, data: bytes, threads: int) -> ort.InferenceSession:
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    options.log_severity_level = 3  # errors only; the exception below carries the message
    try:
        return ort.InferenceSession(data, options, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own (pybind) exception types
        raise OnnxModelError(
            f"{path} is not a usable ONNX model ({len(data)} bytes; truncated or corrupt?): "
            f"{str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__}"
        ) from None


_WARNED_NO_DIGEST: set[str] = set()


def trusts_unsigned(trust_unsigned: bool | None = None) -> bool:
    """``trust_unsigned``, or (None) whether ``$GUSTCTRL_TRUST_UNSIGNED`` says so."""
    if trust_unsigned is not None:
        if not isinstance(trust_unsigned, bool):
            raise TypeError(f"trust_unsigned must be True or False, got {trust_unsigned!r}")
        return trust_unsigned
    return os.environ.get(TRUST_ENV, "").strip().lower() in ("1", "true", "yes")


def check_digest(path: str | Path, data: bytes, trust_unsigned: bool | None = None) -> None:
    """Refuse a model that differs from the `DIGEST_KEY` digest recorded at export.

    A model without the digest (an older export, or the key removed) is refused unless
    ``trust_unsigned`` (default: ``$GUSTCTRL_TRUST_UNSIGNED``); then it loads with one
    warning per file.
    """
    import onnx  # lazy: only the controller, not every user of this module, needs it

    try:
        model = onnx.load_from_string(data)
    except Exception as exc:  # protobuf's DecodeError and friends: the file is damaged
        raise OnnxModelError(f"{path}: the model cannot be parsed ({type(exc).__name__}); the "
                             "file is damaged") from None
    wanted = [p.value for p in model.metadata_props if p.key == DIGEST_KEY]
    if len(wanted) > 1:
        raise OnnxModelError(f"{path} carries {len(wanted)} {DIGEST_KEY} entries (edited "
                             "after export); re-export it")
    if not wanted:
        if not trusts_unsigned(trust_unsigned):
            raise OnnxModelError(
                f"{path} carries no {DIGEST_KEY} (exported by an older gustctrl, or the key "
                "was removed), so it cannot be checked; re-export it with `gustctrl export`, "
                "or load it anyway with --trust-unsigned (trust_unsigned=True)")
        if str(path) not in _WARNED_NO_DIGEST:
            _WARNED_NO_DIGEST.add(str(path))
            warnings.warn(f"{path} carries no {DIGEST_KEY}; loaded unchecked because it is "
                          "trusted (--trust-unsigned)", stacklevel=3)
        return
    if graph_sha256(model) != wanted[0]:
        raise OnnxModelError(f"{path} does not match the {DIGEST_KEY} recorded at export: "
                             "its graph, weights, inputs/outputs, opset or metadata were "
                             "damaged or edited; re-export it")


class OnnxController:
    """Deterministic controller from an exported ``.onnx`` file (see `gustctrl.deploy.export`).

    Parameters
    ----------
    path : str or Path
        The exported model.
    threads : int
        onnxruntime intra-op threads (default 1, for latency).
    trust_unsigned : bool, optional
        Load a file that carries no graph digest (with a warning). Default:
        ``$GUSTCTRL_TRUST_UNSIGNED`` (``--trust-unsigned``), else False.

    Raises
    ------
    OnnxModelError
        The file is missing, unreadable or truncated, differs from its graph digest,
        carries none (unless trusted), or its input is not ``(batch, window, n_features)``
        float32 / its output not ``(batch, 1)``.
    MetadataError
        A metadata key is missing or invalid.
    """

    type_name = "onnx"

    def __init__(self, path: str | Path, threads: int = 1,
                 trust_unsigned: bool | None = None) -> None:
        self.path = Path(path)
        self.threads = threads
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ValueError(f"threads must be an integer >= 1, got {threads!r}")
        self.trust_unsigned = trust_unsigned
        data = _read_model(self.path)
        self._session = _session(self.path, data, threads)
        # the digest first: an edited file is reported as edited, whatever else it breaks
        check_digest(self.path, data, trust_unsigned)
        meta = self._session.get_modelmeta().custom_metadata_map
        self.info = ModelInfo.from_metadata(meta, source=str(self.path))
        self._input, self._output = self._check_io()
        self.dt_control: float | None = self.info.dt_control
        self._window = ObservationWindow(self.info.window, self.info.n_features)

    # -- what the model expects -------------------------------------------------------------
    @property
    def window(self) -> int:
        return self.info.window

    @property
    def n_features(self) -> int:
        return self.info.n_features

    @property
    def pivot(self) -> float:
        return self.info.pivot

    @property
    def action_limits(self) -> tuple[float, float]:
        return self.info.action_limits

    @property
    def sensor_positions(self) -> tuple[float, ...]:
        return self.info.sensor_positions

    @property
    def session(self) -> ort.InferenceSession:
        """The onnxruntime session (for batched use outside the controller loop)."""
        return self._session

    @property
    def input_name(self) -> str:
        return self._input

    @property
    def output_name(self) -> str:
        return self._output[0]

    @property
    def metadata(self) -> dict[str, str]:
        """The raw ``metadata_props`` of the model."""
        return dict(self._session.get_modelmeta().custom_metadata_map)

    # -- Controller protocol ----------------------------------------------------------------
    def __deepcopy__(self, memo: dict[int, Any]) -> OnnxController:
        """A controller for a concurrent run (`gustctrl.sim.iter_batch` copies one per slot):
        its own observation window, the same onnxruntime session. The session holds no
        run state (``run`` is stateless and may be called from several runs), and it
        cannot be copied or pickled."""
        clone = copy.copy(self)
        clone._window = copy.deepcopy(self._window, memo)
        return clone

    def reset(self) -> None:
        self._window.clear()

    def __call__(self, measurement: Measurement) -> float:
        obs = measurement.observation(self.info.observation_extras)
        if not np.all(np.isfinite(obs)):
            raise ValueError(f"the measurement at t = {measurement.t} holds NaN or inf "
                             "(C_dp, C_L, alpha or an extra); the controller state is unchanged")
        window = self._window.push(obs)
        return float(self._session.run(self._output, {self._input: window[None]})[0][0, 0])

    def predict(self, windows: np.ndarray) -> np.ndarray:
        """alpha_ddot ``(batch, 1)`` for raw windows ``(batch, N, F)`` (or one ``(N, F)``)."""
        x = np.asarray(windows, dtype=np.float32)
        if x.ndim == 2:
            x = x[None]
        want = (self.window, self.n_features)
        if x.ndim != 3 or x.shape[1:] != want or x.shape[0] < 1:
            raise ValueError(f"windows must have shape (batch, {want[0]}, {want[1]}) or "
                             f"{want}, got {np.shape(windows)}")
        return self._session.run(self._output, {self._input: np.ascontiguousarray(x)})[0]

    def check_plant(self, plant: Plant) -> None:
        """Refuse a plant whose features, control step, pivot or limits differ from training;
        warn when it is another kind of plant (e.g. linear-trained, run on IBPM)."""
        check_trained_setup(self.path.name, plant, n_features=self.n_features,
                            extras=self.info.observation_extras,
                            trained_on=self.info.trained_on()["plant"],
                            dt_control=self.info.dt_control, pivot=self.pivot,
                            sensor_positions=self.sensor_positions,
                            action_limits=self.action_limits)

    def bind(self, plant: Plant) -> None:
        """`check_plant`; the model's clip already matches the plant's limits."""
        self.check_plant(plant)

    def spec(self) -> dict[str, Any]:
        spec: dict[str, Any] = {"type": self.type_name, "path": str(self.path)}
        if self.trust_unsigned is not None:
            spec["trust_unsigned"] = self.trust_unsigned
        return spec

    def __repr__(self) -> str:
        return (f"OnnxController({str(self.path)!r}, {self.info.encoder}, window={self.window}, "
                f"pivot={self.pivot:g}, dt_control={self.dt_control:g})")

    # -- internals --------------------------------------------------------------------------
    def _check_io(self) -> tuple[str, list[str]]:
        inputs, outputs = self._session.get_inputs(), self._session.get_outputs()
        want = f"(batch, {self.window}, {self.n_features})"
        if len(inputs) != 1 or len(outputs) != 1:
            raise OnnxModelError(f"{self.path} has {len(inputs)} inputs and {len(outputs)} "
                                 f"outputs; a controller has one input {want} and one output "
                                 "(batch, 1)")
        inp, out = inputs[0], outputs[0]
        shape = list(inp.shape)
        if (inp.type != "tensor(float)" or len(shape) != 3
                or shape[1:] != [self.window, self.n_features] or isinstance(shape[0], int)):
            raise OnnxModelError(f"{self.path}: input {inp.name!r} is {inp.type} of shape "
                                 f"{shape}; expected float32 {want} with a symbolic batch axis "
                                 "(as the metadata window and n_features say)")
        oshape = list(out.shape)
        if out.type != "tensor(float)" or len(oshape) != 2 or oshape[1] != 1:
            raise OnnxModelError(f"{self.path}: output {out.name!r} is {out.type} of shape "
                                 f"{oshape}; expected float32 (batch, 1)")
        return inp.name, [out.name]
