"""The state of a batch of plates and its I/O: fields, clocks, divergence records,
snapshots, and one plate's state to and from a `FlowState`.

Every plate has its vorticity, its streamfunction (held relative to the solver's
reference flow, if any), its constraint force, time, step count, the circulation a
sponge removed from it, and, once its flow blew up, the error that froze it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch

from gustctrl.flow.errors import SolverDivergedError
from gustctrl.flow.grid import Grid
from gustctrl.flow.precision import Placement
from gustctrl.flow.reference import ReferenceFlow, absolute_psi, relative_psi
from gustctrl.flow.state import FlowState

__all__ = ["BatchState"]


class BatchState:
    """Fields and counters of B plates on one grid.

    Parameters
    ----------
    batch : int
        Number of plates B.
    grid : Grid
        The body-frame grid.
    n_points : int
        Body points (the constraint force has 2 n_points components per plate).
    placement : Placement
        Precision and device of the fields (the constraint force is float64).

    Attributes
    ----------
    omega, psi : torch.Tensor
        (B, *node_shape) vorticity and (relative) streamfunction.
    f : torch.Tensor
        (B, 2 n_points) constraint force, float64.
    times, removed : ndarray
        (B,) time and circulation removed by the sponge.
    step_counts : ndarray
        (B,) steps taken.
    diverged : dict
        Plates whose flow blew up, by index: the error (time, step, reason). Such a
        plate is not advanced until its slot is given a new state.
    """

    def __init__(self, batch: int, grid: Grid, n_points: int, placement: Placement) -> None:
        self.batch, self.grid, self.placement = batch, grid, placement
        self.times = np.zeros(batch)
        self.step_counts = np.zeros(batch, dtype=np.int64)
        self.removed = np.zeros(batch)
        self.diverged: dict[int, SolverDivergedError] = {}
        self.omega = placement.zeros((batch, *grid.node_shape))
        self.psi = torch.zeros_like(self.omega)
        self.f = placement.zeros((batch, 2 * n_points), torch.float64)

    # -- a step ---------------------------------------------------------------------------
    def commit(self, keep: np.ndarray, omega: torch.Tensor, psi: torch.Tensor,
               f: torch.Tensor | None, removed: np.ndarray, dt: float) -> None:
        """Take the new fields of the plates ``keep`` (a mask) and advance their clocks
        by ``dt``; the others keep theirs."""
        if keep.all():
            self.omega, self.psi = omega, psi
            if f is not None:
                self.f = f
        else:
            sel = torch.as_tensor(keep, device=self.placement.device)
            self.omega = torch.where(sel[:, None, None], omega, self.omega)
            self.psi = torch.where(sel[:, None, None], psi, self.psi)
            if f is not None:
                self.f = torch.where(sel[:, None], f, self.f)
        self.removed[keep] += removed[keep]
        self.times[keep] += dt
        self.step_counts[keep] += 1

    # -- snapshots ------------------------------------------------------------------------
    def snapshot(self) -> dict:
        """A copy of every plate's flow, times and counters (see `restore`)."""
        return {"omega": self.omega.clone(), "psi": self.psi.clone(), "f": self.f.clone(),
                "times": self.times.copy(), "steps": self.step_counts.copy(),
                "removed": self.removed.copy(), "diverged": dict(self.diverged)}

    def restore(self, snap: dict, indices: Sequence[int] | None = None) -> None:
        """Return the plates ``indices`` (default all) to a `snapshot`."""
        idx = list(range(self.batch)) if indices is None else list(indices)
        if not idx:
            return
        self.omega[idx] = snap["omega"][idx]
        self.psi[idx] = snap["psi"][idx]
        self.f[idx] = snap["f"][idx]
        self.times[idx] = snap["times"][idx]
        self.step_counts[idx] = snap["steps"][idx]
        self.removed[idx] = snap["removed"][idx]
        for b in idx:
            self.diverged.pop(b, None)
            if b in snap["diverged"]:
                self.diverged[b] = snap["diverged"][b]

    # -- one plate as a FlowState ---------------------------------------------------------
    def flow_state(self, index: int, ref: ReferenceFlow | None, motion: dict,
                   meta: dict) -> FlowState:
        """Plate ``index`` as a `FlowState` (float64 numpy arrays), with its ``motion``
        state and the solver description ``meta``."""
        return FlowState(
            omega=self.omega[index].cpu().numpy().astype(float),
            t=float(self.times[index]),
            step=int(self.step_counts[index]),
            f=self.f[index].cpu().numpy().astype(float),
            motion=motion,
            meta={**meta, "removed_circulation": float(self.removed[index])},
            psi=absolute_psi(self.psi, ref)[index].cpu().numpy(),
        )

    def check_shape(self, state: FlowState) -> None:
        """ValueError unless ``state`` is a flow on this grid."""
        if state.omega.shape != self.grid.node_shape:
            raise ValueError(f"state vorticity has shape {state.omega.shape}, grid needs "
                             f"{self.grid.node_shape}")

    def put(self, state: FlowState, indices: Sequence[int], ref: ReferenceFlow | None,
            psi_of: Callable[[torch.Tensor], torch.Tensor]) -> None:
        """Put ``state`` into the plates ``indices`` and clear their divergence records;
        its streamfunction is recomputed (``psi_of``) when it holds none."""
        self.check_shape(state)
        idx, p = list(indices), self.placement
        omega = p.tensor(state.omega)
        psi = (relative_psi(p.tensor(state.psi, torch.float64), ref, p.dtype)
               if state.psi is not None and state.psi.shape == self.grid.node_shape
               else psi_of(omega))
        self.omega[idx] = omega
        self.psi[idx] = psi
        if self.f.shape[1]:
            self.f[idx] = p.tensor(state.f, torch.float64)
        self.times[idx] = float(state.t)
        self.step_counts[idx] = int(state.step)
        self.removed[idx] = float(state.meta.get("removed_circulation", 0.0))
        for b in idx:
            self.diverged.pop(b, None)
