"""Flow states: an in-memory copy of the solver state and its on-disk format.

File format (``.npz``, written atomically): arrays ``omega`` (node vorticity in body
coordinates, shape (nx+1, ny+1)), ``psi`` (its streamfunction, kept so that a restored
run continues bit for bit) and ``f`` (constraint force per unit length on the fluid,
body components, [fx..., fy...]); scalars ``t`` and ``step``; ``meta``, a JSON string
with the grid, Re, dt, body, pivot and the motion state, so a file can be checked against
the solver it is loaded into; and optionally ``history_<name>`` arrays, time series
recorded up to this state, so a long run checkpointed in this format resumes with its
record.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["STATE_KEYS", "FlowState", "check_description"]

FORMAT_VERSION = 1


@dataclass
class FlowState:
    omega: np.ndarray
    t: float
    step: int
    f: np.ndarray
    motion: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)
    psi: np.ndarray | None = None
    history: dict[str, np.ndarray] = field(default_factory=dict)

    def copy(self) -> FlowState:
        return FlowState(
            self.omega.copy(),
            self.t,
            self.step,
            self.f.copy(),
            dict(self.motion),
            json.loads(json.dumps(self.meta)),
            None if self.psi is None else self.psi.copy(),
            {k: v.copy() for k, v in self.history.items()},
        )

    def save(self, path: str | os.PathLike) -> Path:
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        with open(tmp, "wb") as fh:
            self._write(fh)
        os.replace(tmp, path)
        return path

    def to_bytes(self) -> bytes:
        """The file format of `save`, in memory (what a cache entry stores)."""
        buf = io.BytesIO()
        self._write(buf)
        return buf.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes, source: str = "flow state") -> FlowState:
        """The state `to_bytes` gave; ValueError naming ``source`` if it is unreadable."""
        return cls.load(io.BytesIO(data), source=source)

    def _write(self, fh) -> None:
        header = {"format": FORMAT_VERSION, "motion": self.motion, "meta": self.meta}
        extra = {} if self.psi is None else {"psi": self.psi}
        extra.update({f"history_{k}": np.asarray(v) for k, v in self.history.items()})
        np.savez(
            fh,
            **extra,
            omega=self.omega,
            f=self.f,
            t=np.float64(self.t),
            step=np.int64(self.step),
            meta=np.array(json.dumps(header)),
        )

    @classmethod
    def load(cls, path: str | os.PathLike | io.BytesIO, source: str | None = None) -> FlowState:
        """Read a state written by `save`; ValueError (one line, naming the file) otherwise."""
        source = str(path) if source is None else source
        if not isinstance(path, io.BytesIO) and not Path(path).is_file():
            raise ValueError(f"{source}: no such flow-state file")
        try:
            with np.load(path, allow_pickle=False) as data:
                header = json.loads(str(data["meta"]))
                if header.get("format") != FORMAT_VERSION:
                    raise ValueError(f"unsupported flow-state format {header.get('format')!r}")
                psi = data["psi"].copy() if "psi" in data.files else None
                history = {k.removeprefix("history_"): data[k].copy()
                           for k in data.files if k.startswith("history_")}
                return cls(
                    data["omega"].copy(),
                    float(data["t"]),
                    int(data["step"]),
                    data["f"].copy(),
                    header["motion"],
                    header["meta"],
                    psi,
                    history,
                )
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            # zipfile.BadZipFile is what a truncated or bit-flipped .npz raises
            raise ValueError(f"{source}: not a readable gustctrl flow state "
                             f"({type(exc).__name__}: {exc})") from None


#: The parts of a solver's description (`BatchedFlowSolver.describe`) a stored flow state
#: must share with the solver that takes it up (freestream and kernel may differ: the
#: state is the vorticity).
STATE_KEYS = ("grid", "Re", "dt", "body", "pivot", "sponge")


def check_description(saved: dict, expected: dict) -> None:
    """Refuse a flow state whose description ``saved`` differs from ``expected`` in any
    key of ``expected`` that it records (files older than a key pass on it)."""
    for key, value in expected.items():
        if key in saved and saved[key] != value:
            raise ValueError(f"state was saved with {key} = {saved[key]}, solver has {value}")
