"""The projection of each IF-HERK stage: the saddle-point solve that enforces no slip.

Given a candidate vorticity, the multipliers (the constraint forces at the body points)
are those whose regularised curl, added to it, makes the velocity at the body points
equal the frame's; they come from the float64 pseudo-inverse of the stage's Schur
complement (`ConstraintOperators`) in either field precision, as one matrix product
over the whole batch's (B, 2n) right-hand side.
"""

from __future__ import annotations

import numpy as np
import torch

from gustctrl.flow.frames import BodyFrame
from gustctrl.flow.lgf import LGFPoisson
from gustctrl.flow.operators import ConstraintOperators
from gustctrl.flow.reference import ReferenceFlow

__all__ = ["Projection"]


class Projection:
    """No slip at the body points of every plate, stage by stage.

    Parameters
    ----------
    ops : ConstraintOperators
        The constraint's precomputed operators.
    poisson : LGFPoisson
        The Poisson solver in the field precision.
    frame : BodyFrame
        Pivot and free stream (the velocity the constraint asks for).
    dtype : torch.dtype
        Precision of the fields.
    """

    def __init__(self, ops: ConstraintOperators, poisson: LGFPoisson, frame: BodyFrame,
                 dtype: torch.dtype) -> None:
        self.ops, self.poisson, self.frame, self.dtype = ops, poisson, frame, dtype

    def rhs(self, alpha: np.ndarray, rate: np.ndarray) -> torch.Tensor:
        """u_frame(X) - U_inf at the body points (what E u_psi must equal), (B, 2n)."""
        return self.frame.constraint_rhs(self.ops.points, alpha, rate)

    def correction(self, z: torch.Tensor, op: torch.Tensor) -> torch.Tensor:
        """The vorticity of multipliers ``z`` (B, 2n) on the correction window."""
        return (z.to(self.dtype) @ op).reshape(-1, *self.ops.corr_shape)

    def project(self, y: torch.Tensor, kin: tuple[np.ndarray, np.ndarray], stage: str,
                ref: ReferenceFlow | None = None):
        """Enforce no slip on the candidate ``y`` (in place) with the operators of
        ``stage`` ("half" or "zero") at the kinematics ``kin`` (angles, rates); return
        (z, correction, psi), psi relative to ``ref``.

        With the streamfunction table (small grids) the slip is read off psi of ``y``
        and the correction's streamfunction added from the table; otherwise one forward
        transform serves twice: its partial inverse at the body gives the slip, and after
        adding the (windowed) transform of the correction its full inverse is the
        streamfunction of the corrected field.
        """
        ops, b = self.ops, y.shape[0]
        s_inv_t, corr_op = ops.stage_ops[stage]
        if ops.psi_table is not None:
            psi = self.poisson.solve(y if ref is None else ref.relative(y))
            slip = psi.reshape(b, -1)[:, ops.read_idx] @ ops.ec_win_t
        else:
            psi_hat = self.poisson.forward(y if ref is None else ref.relative(y))
            slip = ops.psi_window(psi_hat).reshape(b, -1) @ ops.ec_win_t
        slip = slip.to(torch.float64)
        if ref is not None:
            slip = slip + ref.slip
        z = (self.rhs(*kin) - slip) @ s_inv_t
        corr = self.correction(z, corr_op)
        y[(slice(None), *ops.corr_win)] += corr
        if ops.psi_table is not None:
            psi += (z.to(self.dtype) @ ops.psi_table[stage]).reshape(psi.shape)
            return z, corr, psi
        psi_hat += ops.corr_forward(corr)
        return z, corr, self.poisson.inverse(psi_hat)
