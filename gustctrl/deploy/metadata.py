"""The metadata an exported controller carries, written by the exporter, read by the runtime.

An exported ``.onnx`` file is the whole deployable controller, so everything a user needs
to wire it to a plate lives in its ``metadata_props`` (string key/value pairs): the input
layout (window length, feature order and units), the plant it was trained for (pivot,
control step, action limits, sensor positions) and where it came from (the training
configuration, its hash, the gustctrl version), and `DIGEST_KEY`, the digest of the whole
model (`graph_sha256`: every node with its attributes, every initializer, the inputs and
outputs, the opset and IR version, and every other metadata entry) that the runtime
recomputes on every load, so a file changed after export in any way that could change
what onnxruntime computes (a flipped weight, a Gemm's ``alpha``, an edited ``window``) is
refused even though it still parses and runs. This module is the single definition of
those keys; it imports neither torch nor onnx at import time, so the runtime can use it.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from gustctrl.plant.factory import PlantSpec, recorded_plant
from gustctrl.plant.observation import check_observation_extras, feature_table
from gustctrl.plant.observation import n_features as feature_count  # n_features: a key here

__all__ = [
    "DIGEST_KEY",
    "FORMAT",
    "INPUT_NAME",
    "OUTPUT_NAME",
    "REQUIRED_KEYS",
    "MetadataError",
    "ModelInfo",
    "build_metadata",
    "config_hash",
    "graph_sha256",
    "stamp_digest",
]

#: Value of the ``gustctrl.format`` key; bumped when the layout below changes.
FORMAT = "gustctrl-onnx-1"
INPUT_NAME = "observation_window"
OUTPUT_NAME = "alpha_ddot"

#: Keys every exported controller carries (all values are strings; JSON where structured).
REQUIRED_KEYS = (
    "gustctrl.format",
    "gustctrl.version",
    "window",
    "n_features",
    "features",
    "sensor_positions",
    "pivot",
    "dt_control",
    "action_limits",
    "output",
    "units",
    "encoder",
    "training_config",
    "training_config_sha256",
    "plant_meta",
)

#: Key of the digest of the whole model (`graph_sha256`). Not in `REQUIRED_KEYS`: a file
#: without it (exported by an older gustctrl, which digested the weights alone under
#: ``weights_sha256``, or with the key removed) is refused unless the user trusts it
#: explicitly (``--trust-unsigned``, ``trust_unsigned=True``).
DIGEST_KEY = "gustctrl.graph_sha256"

_UNITS = ("nondimensional: chord c = free-stream speed U = density rho = 1; time in c/U; "
          "angles in radians, alpha positive counter-clockwise with the flow along +x "
          "(nose down)")
_OUTPUT = ("alpha_ddot: pitch acceleration about the pivot (rad per (c/U)^2), shape "
           "(batch, 1), already clipped to action_limits; hold it for one control step")


class MetadataError(ValueError):
    """An exported controller's metadata is missing a key or holds an invalid value."""


def config_hash(config: Any) -> str:
    """sha256 of the canonical JSON of a training configuration (sorted keys, no spaces)."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def graph_sha256(model: Any) -> str:
    """sha256 of an ONNX ``ModelProto`` as onnxruntime reads it, less the digest entry.

    The model is serialised deterministically (protobuf fields in field-number order)
    with the `DIGEST_KEY` entry of ``metadata_props`` left out, so the digest covers
    everything else the file holds: the IR version, the opset imports, every node (its
    operator, domain, inputs, outputs and every attribute, e.g. a Gemm's ``alpha``), every
    initializer and ``Constant`` tensor, the graph's inputs, outputs and value infos,
    local functions, and the other metadata entries, including those the runtime reads
    (``window``, ``action_limits``, ``pivot``...). It detects damage and edits; it is not a
    signature against someone who recomputes it.
    """
    from onnx import ModelProto  # lazy: the metadata keys themselves need no onnx

    copy = ModelProto()
    copy.CopyFrom(model)
    keep = [p for p in copy.metadata_props if p.key != DIGEST_KEY]
    del copy.metadata_props[:]
    copy.metadata_props.extend(keep)
    return hashlib.sha256(copy.SerializeToString(deterministic=True)).hexdigest()


def stamp_digest(model: Any) -> Any:
    """Set the `DIGEST_KEY` entry of ``model`` (in place) to its `graph_sha256`; the last
    change to a model before it is written."""
    keep = [p for p in model.metadata_props if p.key != DIGEST_KEY]
    del model.metadata_props[:]
    model.metadata_props.extend(keep)
    digest = graph_sha256(model)  # before the entry is added (an empty one would count)
    entry = model.metadata_props.add()
    entry.key, entry.value = DIGEST_KEY, digest
    return model


def _extras(plant_meta: Mapping[str, Any], source: str) -> tuple[str, ...]:
    try:
        return check_observation_extras(plant_meta.get("observation_extras"))
    except ValueError as exc:
        raise MetadataError(f"{source}: plant_meta {exc}") from None


def _plant(plant_meta: Mapping[str, Any], source: str) -> PlantSpec | None:
    try:
        return recorded_plant(plant_meta)
    except ValueError as exc:
        raise MetadataError(f"{source}: plant_meta plant {exc}") from None


def build_metadata(plant_meta: Mapping[str, Any], window: int, n_features: int,
                   action_limits: Sequence[float], encoder: str,
                   training_config: Mapping[str, Any] | None, version: str) -> dict[str, str]:
    """The ``metadata_props`` of an exported controller, as strings.

    Parameters
    ----------
    plant_meta : mapping
        What the policy was trained on (`gustctrl.envs.single.GustLiftEnv.plant_meta`); needs
        ``pivot``, ``dt_control`` and ``sensor_positions``.
    window, n_features : int
        The input shape ``(N, F)`` of one observation window.
    action_limits : (low, high)
        The clip baked into the graph.
    encoder : str
        ``"transformer"``, ``"lstm"`` or ``"mlp"``.
    training_config : mapping or None
        The run's `TrainConfig` as a dict (None for a policy without one).
    version : str
        gustctrl version that exported the model.
    """
    missing = [k for k in ("pivot", "dt_control", "sensor_positions") if k not in plant_meta]
    if missing:
        raise MetadataError(f"plant_meta lacks {missing}; the exported controller must say "
                            "which pivot, control step and sensors it was trained for")
    sensors = [float(x) for x in plant_meta["sensor_positions"]]
    extras = _extras(plant_meta, "the policy")
    if feature_count(len(sensors), extras) != int(n_features):
        raise MetadataError(f"plant_meta has {len(sensors)} sensors and the extras "
                            f"{list(extras)}, so {feature_count(len(sensors), extras)} features, "
                            f"but the policy reads {n_features}")
    config = None if training_config is None else json.loads(json.dumps(training_config))
    meta = {
        "gustctrl.format": FORMAT,
        "gustctrl.version": str(version),
        "window": str(int(window)),
        "n_features": str(int(n_features)),
        "features": json.dumps(feature_table(sensors, extras)),
        "sensor_positions": json.dumps(sensors),
        "pivot": repr(float(plant_meta["pivot"])),
        "dt_control": repr(float(plant_meta["dt_control"])),
        "action_limits": json.dumps([float(v) for v in action_limits]),
        "output": _OUTPUT,
        "units": _UNITS,
        "encoder": str(encoder),
        "training_config": json.dumps(config, sort_keys=True),
        "training_config_sha256": config_hash(config),
        "plant_meta": json.dumps(dict(plant_meta), sort_keys=True),
    }
    ModelInfo.from_metadata(meta)  # the exporter never writes what the runtime would refuse
    return meta


@dataclass(frozen=True)
class ModelInfo:
    """The parsed metadata of an exported controller (see `REQUIRED_KEYS`)."""

    format: str
    version: str
    window: int
    n_features: int
    features: list[dict[str, Any]]
    sensor_positions: tuple[float, ...]
    pivot: float
    dt_control: float
    action_limits: tuple[float, float]
    encoder: str
    training_config: dict[str, Any] | None
    training_config_sha256: str
    plant_meta: dict[str, Any]

    @classmethod
    def from_metadata(cls, meta: Mapping[str, str], source: str = "model") -> ModelInfo:
        """Parse and validate ``metadata_props``; `MetadataError` names what is wrong."""
        missing = [k for k in REQUIRED_KEYS if k not in meta]
        if missing:
            raise MetadataError(
                f"{source} lacks metadata key(s) {missing}; it was not exported by "
                "`gustctrl export` (or was edited). Re-export it from its checkpoint")
        if meta["gustctrl.format"] != FORMAT:
            raise MetadataError(f"{source} has gustctrl.format {meta['gustctrl.format']!r}; "
                                f"this runtime reads {FORMAT!r}")

        def parse(key: str, kind: type) -> Any:
            try:
                value = json.loads(meta[key]) if kind in (list, dict) else kind(meta[key])
            except (TypeError, ValueError):
                raise MetadataError(f"{source}: metadata {key!r} = {meta[key]!r} is not a valid "
                                    f"{kind.__name__}") from None
            if kind in (list, dict) and not isinstance(value, kind):
                raise MetadataError(f"{source}: metadata {key!r} must be a JSON "
                                    f"{kind.__name__}, got {meta[key]!r}")
            return value

        window, n_features = parse("window", int), parse("n_features", int)
        sensors = parse("sensor_positions", list)
        limits = parse("action_limits", list)
        pivot, dt = parse("pivot", float), parse("dt_control", float)
        features = parse("features", list)
        plant_meta = parse("plant_meta", dict)
        extras = _extras(plant_meta, source)
        _plant(plant_meta, source)
        try:
            config = json.loads(meta["training_config"])
        except ValueError:
            raise MetadataError(f"{source}: metadata 'training_config' is not JSON") from None
        checks = [
            (window >= 1, f"window must be >= 1, got {window}"),
            (n_features == feature_count(len(sensors), extras),
             f"n_features ({n_features}) must be the sensor count + 2 + the extras "
             f"{list(extras)} ({feature_count(len(sensors), extras)})"),
            (len(features) == n_features,
             f"features lists {len(features)} entries for n_features = {n_features}"),
            (len(limits) == 2 and all(math.isfinite(float(v)) for v in limits)
             and float(limits[0]) < float(limits[1]),
             f"action_limits must be [low, high] with low < high, got {limits}"),
            (math.isfinite(dt) and dt > 0, f"dt_control must be > 0, got {dt}"),
            (math.isfinite(pivot) and -0.5 <= pivot <= 0.5,
             f"pivot must lie in [-0.5, 0.5], got {pivot}"),
            (config is None or isinstance(config, dict),
             "training_config must be a JSON object or null"),
            (config_hash(config) == meta["training_config_sha256"],
             "training_config does not match training_config_sha256 (edited after export?)"),
        ]
        for ok, message in checks:
            if not ok:
                raise MetadataError(f"{source}: {message}")
        return cls(
            format=meta["gustctrl.format"], version=meta["gustctrl.version"], window=window,
            n_features=n_features, features=features,
            sensor_positions=tuple(float(x) for x in sensors), pivot=pivot, dt_control=dt,
            action_limits=(float(limits[0]), float(limits[1])), encoder=meta["encoder"],
            training_config=config, training_config_sha256=meta["training_config_sha256"],
            plant_meta=plant_meta,
        )

    @property
    def observation_extras(self) -> tuple[str, ...]:
        """The `gustctrl.plant.observation.OBSERVATION_EXTRAS` after [C_dp, C_L, alpha] (checked
        when parsed; none for the paper's observation)."""
        return tuple(self.plant_meta.get("observation_extras") or ())

    @property
    def trained_plant(self) -> PlantSpec | None:
        """The plant the policy was trained on as ``plant_meta`` records it (its typed
        settings in full, ``.settings()``; `gustctrl.plant.factory.plant_record`), or
        None for a model exported before the record existed."""
        return _plant(self.plant_meta, "model")

    def trained_on(self) -> dict[str, Any]:
        """The task of the training run: plant kind, pivot, gust count (when recorded)."""
        env = (self.training_config or {}).get("env") or {}
        plant = self.trained_plant
        return {"plant": env.get("plant") if plant is None else plant.kind,
                "pivot": env.get("pivot", self.pivot),
                "pivot_offset": self.pivot, "n_gusts": env.get("n_gusts"),
                "plant_kwargs": env.get("plant_kwargs") or {}}
