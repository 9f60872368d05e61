"""Atomic, verified checkpoints of a training run, and loading a trained policy from one.

File layout: one header line ``gustctrl-checkpoint <format> <sha256 of payload>\\n``
followed by the payload, a ``torch.save`` of a dict of plain types and tensors (loaded
with ``weights_only=True``, so a checkpoint cannot run code). A checkpoint is written to a
temporary file in the same directory, flushed to disk and moved into place with
`os.replace`, so a run killed at any moment leaves either the previous checkpoint or the
new one, never a partial file. A truncated or altered file fails the hash check and raises
`CheckpointError` naming the file.
"""

from __future__ import annotations

import hashlib
import io
import os
import tempfile
from pathlib import Path
from typing import Any

import torch

from gustctrl.plant.factory import PlantSpec, recorded_plant
from gustctrl.rl.networks import ActorCritic

__all__ = ["FORMAT", "CheckpointError", "load_checkpoint", "load_policy", "save_checkpoint",
           "smooth_correction", "trained_plant"]

FORMAT = 1
_MAGIC = b"gustctrl-checkpoint"
_REQUIRED = ("format", "policy_spec", "policy_state")


class CheckpointError(RuntimeError):
    """A checkpoint file is missing, truncated, corrupt or of an unknown format."""


def save_checkpoint(path: str | Path, state: dict[str, Any]) -> Path:
    """Write ``state`` (plain Python types and tensors) to ``path`` atomically."""
    path = Path(path)
    missing = [k for k in _REQUIRED if k not in state]
    if missing:
        raise ValueError(f"checkpoint state lacks required key(s) {missing}")
    buf = io.BytesIO()
    torch.save(state, buf)
    payload = buf.getvalue()
    header = b"%s %d %s\n" % (_MAGIC, FORMAT, hashlib.sha256(payload).hexdigest().encode())
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(header)
            f.write(payload)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read and verify a checkpoint written by `save_checkpoint`."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    data = path.read_bytes()
    header, sep, payload = data.partition(b"\n")
    parts = header.split(b" ")
    if not sep or len(parts) != 3 or parts[0] != _MAGIC:
        raise CheckpointError(f"{path} is not a gustctrl checkpoint (bad or missing header)")
    if parts[1] != str(FORMAT).encode():
        raise CheckpointError(
            f"{path} has checkpoint format {parts[1].decode(errors='replace')}; this gustctrl "
            f"reads format {FORMAT}"
        )
    if hashlib.sha256(payload).hexdigest().encode() != parts[2]:
        raise CheckpointError(
            f"checkpoint {path} is truncated or corrupt ({len(payload)} payload bytes fail the "
            "sha256 check); use an earlier copy or start the run again"
        )
    try:
        state = torch.load(io.BytesIO(payload), weights_only=True, map_location="cpu")
    except Exception as exc:  # a hash-valid payload that torch cannot read
        raise CheckpointError(f"checkpoint {path} cannot be read: {exc}") from exc
    missing = [k for k in _REQUIRED if k not in state]
    if missing:
        raise CheckpointError(f"checkpoint {path} lacks required key(s) {missing}")
    return state


def load_policy(path_or_state: str | Path | dict[str, Any]) -> ActorCritic:
    """The trained `ActorCritic` of a checkpoint, in eval mode with frozen statistics."""
    state = path_or_state if isinstance(path_or_state, dict) else load_checkpoint(path_or_state)
    policy = ActorCritic.from_spec(state["policy_spec"])
    policy.load_state_dict(state["policy_state"])
    policy.eval()
    for p in policy.parameters():
        p.requires_grad_(False)
    return policy


def smooth_correction(source: str | Path, out: str | Path) -> Path:
    """Write to ``out`` the residual policy of ``source`` with its correction averaged over
    two control steps (``variants.residual.smooth``, `gustctrl.rl.variants.residual`): the
    same weights, no gain of the correction at period two; no retraining. The file records
    where it came from (``derived_from``). ValueError if ``source`` is no residual policy."""
    state = load_checkpoint(source)
    # the canonical spec (a fresh dict): older policies name their residual law with flat
    # network keys
    spec = ActorCritic.from_spec(state["policy_spec"]).spec()
    residual = spec["variants"].get("residual")
    if not residual:
        raise ValueError(f"{source}: not a residual policy (variants.residual), so it has no "
                         "correction to smooth")
    if residual.get("smooth"):
        raise ValueError(f"{source}: its correction is smoothed already")
    residual["smooth"] = True
    ActorCritic.from_spec(spec).load_state_dict(state["policy_state"])  # it still loads
    keep = ("format", "gustctrl_version", "policy_state", "plant_meta", "config",
            "iteration", "refine_round")
    return save_checkpoint(out, {**{k: state[k] for k in keep if k in state},
                                 "policy_spec": spec, "derived_from": {
                                     "checkpoint": str(source),
                                     "change": "variants.residual.smooth = true, no retraining"}})


def trained_plant(path_or_state: str | Path | dict[str, Any]) -> PlantSpec | None:
    """The plant a checkpoint's policy was trained on, as its ``plant_meta`` records it
    (`gustctrl.plant.factory.plant_record`: the typed settings in full, read back with
    ``.settings()``); None for a checkpoint written before the record existed, or of a
    plant without typed settings.

    Raises
    ------
    CheckpointError
        If the record is there but is not a valid plant description.
    """
    state = path_or_state if isinstance(path_or_state, dict) else load_checkpoint(path_or_state)
    try:
        return recorded_plant(state.get("plant_meta") or {})
    except ValueError as exc:
        raise CheckpointError(f"the checkpoint's plant_meta.plant is invalid: {exc}") from None
