"""Outflow sponge: removes wake vorticity smoothly before it reaches the downstream edge.

With free-space (LGF) boundaries the box only has to hold the vorticity, but a wake
that keeps shedding eventually reaches the downstream edge. There the vorticity is cut
off abruptly: the central advection stencil piles it up on the last interior nodes and
each shed vortex vanishes at once, which changes the velocity the vortex street induces
at the body once per shedding cycle. A sponge damps the vorticity over a band at least
one wake wavelength long, so that both signs of the street fade together and the body
sees a smoothly truncated wake. It is a numerical device, not physics: keep it well
downstream of the region whose flow you report.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from gustctrl.flow.grid import Grid

__all__ = ["OutflowSponge"]


@dataclass(frozen=True)
class OutflowSponge:
    """Damping band along the downstream (x-max) edge of the grid.

    The vorticity is multiplied by ``exp(-sigma(x) dt)`` at the end of every step, with
    ``sigma`` rising as ``sin^2`` from 0 at ``x_max - width`` to its peak at the edge.
    The peak is set so that vorticity carried through the band at the free-stream speed
    loses ``efolds`` e-folds: ``sigma_max = 2 efolds U / width``.

    Parameters
    ----------
    width : float
        Length of the band (body lengths); it should span at least one wake wavelength.
    efolds : float
        Total damping of vorticity advected through the band at the free-stream speed.
    """

    width: float = 4.0
    efolds: float = 10.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.width) and self.width > 0):
            raise ValueError(f"width must be a positive length, got {self.width!r}")
        if not (math.isfinite(self.efolds) and self.efolds > 0):
            raise ValueError(f"efolds must be positive, got {self.efolds!r}")

    def sigma(self, grid: Grid, speed: float) -> tuple[slice, np.ndarray]:
        """(slice of node columns, damping rate on those columns broadcast over y)."""
        x = grid.x_nodes
        x0 = grid.xlim[1] - self.width
        if x0 <= grid.xlim[0]:
            raise ValueError(
                f"sponge width {self.width} does not fit in the grid x-range {grid.xlim}"
            )
        i0 = int(np.searchsorted(x, x0))
        s = np.sin(0.5 * math.pi * (x[i0:] - x0) / self.width) ** 2
        return slice(i0, None), (2.0 * self.efolds * speed / self.width) * s[:, None]

    def to_dict(self) -> dict:
        return {"width": self.width, "efolds": self.efolds}


class SpongeApplier:
    """The sponge bound to one grid and time step (the precomputed decay factors)."""

    def __init__(self, sponge: OutflowSponge, grid: Grid, speed: float, dt: float,
                 dtype: torch.dtype = torch.float64, device: str | torch.device = "cpu"):
        self.cols, sigma = sponge.sigma(grid, speed)
        self._loss = torch.as_tensor(-np.expm1(-sigma * dt), dtype=dtype, device=device)
        self._area = grid.dx**2

    def apply(self, omega: torch.Tensor) -> torch.Tensor:
        """Damp a batch of node fields ``(B, nx+1, ny+1)`` in place; returns the
        circulation removed from each, shape ``(B,)``."""
        band = omega[..., self.cols, :]
        removed = band * self._loss
        band -= removed
        return removed.sum(dim=(-2, -1)) * self._area
