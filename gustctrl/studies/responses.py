"""Recorded open-loop responses of a plant: the data that linear models are fitted to and
compared against.

A `Response` is one run from the plant's reset state under a prescribed alpha_ddot sequence
and a gust sequence, recorded with `gustctrl.sim.simulate` so the timing is that of every
other run (measurement 0 at reset, measurement k+1 at the end of step k). IBPM runs cost
seconds to minutes, so `record` can cache them on disk (`gustctrl.cache`, subfolder
``responses``, checksummed: a damaged entry is recomputed with a warning), keyed by the
plant's full configuration (grid, Re, dt, kernel, pivot, sensors, version), the actions,
the gusts and the solver revision: a refit or a rerun of a comparison then costs
milliseconds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gustctrl import cache
from gustctrl.flow.solver import SOLVER_REVISION
from gustctrl.gusts import Gust, GustSequence, as_gust_sequence
from gustctrl.plant.base import Plant

__all__ = ["Response", "record", "relative_error"]

_CACHE_VERSION = 1


@dataclass(frozen=True)
class Response:
    """An open-loop run of a plant.

    Attributes
    ----------
    label : str
        What the run was (e.g. ``"pulses"``, ``"single-15:0"``).
    pivot : float
        Pivot offset d of the plant.
    gusts : GustSequence
    t, cl, alpha : numpy.ndarray, shape (n + 1,)
        Measurement times, lift and pitch angle; index 0 is the reset measurement.
    applied : numpy.ndarray, shape (n,)
        The alpha_ddot applied over each step (after saturation).
    cut : bool
        Whether the run ended at the pitch limit.
    plant : dict
        The plant's `Plant.config`.
    """

    label: str
    pivot: float
    gusts: GustSequence
    t: np.ndarray
    cl: np.ndarray
    alpha: np.ndarray
    applied: np.ndarray
    cut: bool
    plant: dict[str, Any] = field(default_factory=dict)

    @property
    def n_steps(self) -> int:
        return len(self.applied)


def relative_error(cl_model: np.ndarray, cl_ref: np.ndarray) -> float:
    """||C_L,model - C_L,ref||_2 / ||C_L,ref||_2 over the measurements after reset.

    Index 0 (the reset measurement) is left out, as the reward leaves it out. The two
    histories must have the same length (a run cut early is compared on its common part by
    the caller).
    """
    a, b = np.asarray(cl_model, float), np.asarray(cl_ref, float)
    if a.shape != b.shape or a.ndim != 1 or a.size < 2:
        raise ValueError(f"need two lift histories of equal length >= 2, got shapes "
                         f"{a.shape} and {b.shape}")
    ref = np.linalg.norm(b[1:])
    if ref == 0:
        raise ValueError("the reference lift history is identically zero after reset")
    return float(np.linalg.norm(a[1:] - b[1:]) / ref)


def _cache_path(plant: Plant, actions: np.ndarray, gusts: GustSequence, n_steps: int) -> Path:
    key = cache.cache_key({"plant": plant.config(), "actions": [float(a) for a in actions],
                           "gusts": gusts.to_list(), "n": n_steps, "v": _CACHE_VERSION},
                         solver_revision=SOLVER_REVISION)
    return cache.cache_dir("responses") / f"{type(plant).__name__.lower()}_{key}.npz"


def record(plant: Plant, actions: Sequence[float] | np.ndarray,
           gusts: GustSequence | Sequence[Gust] | Gust | None = None, n_steps: int | None = None,
           *, label: str = "", use_cache: bool = False, progress: bool = False) -> Response:
    """Run ``plant`` open loop from its reset state and record the response.

    Parameters
    ----------
    plant : Plant
        Any plant (`IBPMPlant`, `LinearPlant`, ...); it is reset.
    actions : array_like
        alpha_ddot per control step; steps beyond its end get 0.
    gusts : GustSequence, list of Gust, Gust or None
    n_steps : int, optional
        Number of steps (default: ``len(actions)``).
    label : str
        Stored in the response.
    use_cache : bool
        Read and write the on-disk cache (meant for the expensive IBPM plant). Two runs
        with the same plant configuration, actions and gusts are deterministic, so the
        cached copy is the same run.
    progress : bool
        Show a progress bar over the steps.
    """
    from gustctrl.controllers.basic import OpenLoop
    from gustctrl.sim import simulate

    a = np.asarray(actions, dtype=float).ravel()
    if not np.all(np.isfinite(a)):
        raise ValueError("actions must all be finite numbers")
    n = a.size if n_steps is None else n_steps
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"n_steps must be a positive integer, got {n_steps!r}")
    seq = as_gust_sequence(gusts)
    path = _cache_path(plant, a, seq, int(n)) if use_cache else None
    fields = ("t", "cl", "alpha", "applied", "cut")

    def compute() -> dict[str, np.ndarray]:
        traj = simulate(plant, OpenLoop(a), seq, n_steps=int(n), progress=progress)
        return {"t": traj.t, "cl": traj.cl, "alpha": traj.alpha, "applied": traj.applied,
                "cut": np.bool_(traj.cut)}

    def decode(payload: bytes) -> dict[str, np.ndarray]:
        z = cache.decode_arrays(payload, fields)
        if z["applied"].shape != (len(z["t"]) - 1,) or not np.isfinite(z["cl"]).all():
            raise ValueError("inconsistent response arrays")
        return z

    z = cache.cached(path, compute, cache.encode_arrays, decode, use_cache=use_cache)
    resp = Response(label, float(plant.pivot), seq, z["t"], z["cl"], z["alpha"], z["applied"],
                    bool(z["cut"]), plant.config())
    return resp
