"""A reference flow the streamfunction is marched relative to (float32 accuracy).

The velocities are differences of psi over dx, so in float32 their round-off is that of
psi magnified by about |psi| / (dx |u|): 70 times on the paper grid, and the constraint
multipliers amplify it once more. Written as psi = psi_ref + psi', with psi_ref, its
velocities and its slip at the body computed once in float64, only the perturbation psi'
(of omega - omega_ref) carries float32 round-off. The flow itself is unchanged.
"""

from __future__ import annotations

import numpy as np
import torch

from gustctrl.flow.grid import Grid
from gustctrl.flow.lgf import LGFPoisson
from gustctrl.flow.precision import Placement

__all__ = ["ReferenceFlow"]


class ReferenceFlow:
    """The flow of vorticity ``omega``, computed once in float64.

    Parameters
    ----------
    omega : ndarray
        Node vorticity of the reference flow (body frame), shape ``grid.node_shape``.
    grid : Grid
        The body-frame grid.
    placement : Placement
        Precision and device of the fields it is added to.
    ec : scipy.sparse matrix, optional
        E C of the body (gives the reference flow's velocity at the body points).

    Attributes
    ----------
    omega, u, v : torch.Tensor
        Vorticity and face velocities in the field precision.
    psi, slip : torch.Tensor
        Streamfunction and body-point velocity (None without a body), float64.
    """

    def __init__(self, omega: np.ndarray, grid: Grid, placement: Placement, ec=None) -> None:
        omega = np.asarray(omega, dtype=float)
        if omega.shape != grid.node_shape:
            raise ValueError(f"reference vorticity must have shape {grid.node_shape}")
        psi = LGFPoisson(grid).solve(omega)
        u, v = grid.velocity(psi)
        t64 = torch.float64
        self.omega, self.psi = placement.tensor(omega), placement.tensor(psi, t64)
        self.u, self.v = placement.tensor(u), placement.tensor(v)
        self.slip = None if ec is None else placement.tensor(ec @ psi.ravel(), t64)

    def relative(self, omega: torch.Tensor) -> torch.Tensor:
        """The perturbation of vorticity ``omega`` from the reference."""
        return omega - self.omega


def absolute_psi(psi: torch.Tensor, ref: ReferenceFlow | None) -> torch.Tensor:
    """The absolute streamfunction, float64, of ``psi`` held relative to ``ref``."""
    psi = psi.to(torch.float64)
    return psi if ref is None else psi + ref.psi


def relative_psi(psi: torch.Tensor, ref: ReferenceFlow | None,
                 dtype: torch.dtype) -> torch.Tensor:
    """An absolute streamfunction relative to ``ref``, in the field precision ``dtype``."""
    psi = psi.to(torch.float64)
    return (psi if ref is None else psi - ref.psi).to(dtype)
