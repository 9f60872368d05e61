"""Loads on the body from the constraint force: forces, tractions and pressure jumps.

The constraint force f (per unit length, on the fluid, body components [fx..., fy...]
at the body points) is the step's momentum transfer (see `IFHERK.step_force`); the body
feels minus it. Summed with the point weights it gives the force, point by point the
traction jump, and on a plate the pressure jump across it (its +y component), optionally
smoothed by the filter of Goza et al. (2016).
"""

from __future__ import annotations

import numpy as np
import torch

from gustctrl.flow.bodies import Body
from gustctrl.flow.frames import BodyFrame
from gustctrl.flow.operators import ConstraintOperators
from gustctrl.flow.precision import Placement

__all__ = ["BodyLoads"]


class BodyLoads:
    """The loads of one body, read off the constraint force of every plate of a batch.

    Parameters
    ----------
    body : Body
        The body's points.
    ops : ConstraintOperators
        Its constraint operators (point weights, traction filter).
    placement : Placement
        Where the constraint force lives.
    """

    def __init__(self, body: Body, ops: ConstraintOperators, placement: Placement) -> None:
        self.body, self.ops, self.placement = body, ops, placement
        self._sensor_maps: dict[tuple[float, ...], torch.Tensor] = {}

    def forces(self, f: torch.Tensor, alpha: np.ndarray) -> np.ndarray:
        """Force on each body (per unit span), lab components (B, 2), from the
        constraint forces ``f`` (B, 2n) and the angles ``alpha`` (B,)."""
        nb, ds = self.body.n, self.ops.ds
        fb = -torch.stack([f[:, :nb] @ ds, f[:, nb:] @ ds], dim=1)
        return BodyFrame.vectors_to_lab(fb.cpu().numpy(), alpha)

    def tractions(self, f: torch.Tensor, filtered: bool = True) -> torch.Tensor:
        """Traction jump at the body points in body components, (B, N, 2): force per
        length by the fluid (point by point the same stage combination as the force)."""
        nb = self.body.n
        t = -torch.stack([f[:, :nb], f[:, nb:]], dim=2)
        if filtered:
            t = self.ops.traction_filter_t @ t
        return t

    def pressure_jumps(self, f: torch.Tensor, x: np.ndarray, q: float,
                       filtered: bool = True) -> np.ndarray:
        """C_dp = (p_lower - p_upper)/q at chord positions ``x`` (from mid-chord, linear
        between body points) for every plate, shape (B, *x.shape); ``q`` the dynamic
        pressure 0.5 rho U^2."""
        if self.body.kind != "plate":
            raise ValueError("pressure_jump is defined for a plate body")
        x = np.asarray(x, dtype=float)
        half = 0.5 * self.body.params["chord"]
        if np.any(np.abs(x) > half):
            raise ValueError(f"sensor positions must lie on the plate, |x| <= {half}")
        cdp = self.tractions(f, filtered)[:, :, 1] @ self._sensor_map(x) / q
        return cdp.cpu().numpy().reshape(f.shape[0], *x.shape)

    def _sensor_map(self, x: np.ndarray) -> torch.Tensor:
        """Linear interpolation from the body points to ``x``, as a matrix (the
        interpolant of each unit vector), kept per set of positions."""
        key = tuple(x.ravel().tolist())
        m = self._sensor_maps.get(key)
        if m is None:
            xs = self.body.points[:, 0]
            eye = np.eye(self.body.n)
            m = self.placement.tensor(np.stack([np.interp(x.ravel(), xs, e) for e in eye]),
                                      torch.float64)
            self._sensor_maps[key] = m
        return m
