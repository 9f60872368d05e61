"""Frame changes between the inertial (lab) frame and a plate's body-fixed frame.

The solver works in the frame of each body, which turns about the pivot (fixed in both
frames) by the pitch angle alpha. `BodyFrame` holds the pivot and the free stream and
converts points, vectors and the free stream between frames, and gives the velocity the
no-slip constraint asks for at the body points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

__all__ = ["BodyFrame"]


@dataclass(frozen=True)
class BodyFrame:
    """The body-fixed frame of plates pitching about ``pivot`` in a free stream.

    Parameters
    ----------
    pivot : float
        Pivot position on the body x-axis (from mid-chord, positive downstream).
    freestream : float
        Free-stream speed U along the lab x-axis.
    """

    pivot: float
    freestream: float

    def to_lab(self, x: np.ndarray, y: np.ndarray,
               alpha: float) -> tuple[np.ndarray, np.ndarray]:
        """Lab coordinates of body-frame points at angle ``alpha``."""
        c, s = math.cos(alpha), math.sin(alpha)
        dxp = x - self.pivot
        return self.pivot + c * dxp - s * y, s * dxp + c * y

    def to_body(self, x: np.ndarray, y: np.ndarray,
                alpha: float) -> tuple[np.ndarray, np.ndarray]:
        """Body-frame coordinates of lab points at angle ``alpha``."""
        c, s = math.cos(alpha), math.sin(alpha)
        dxp = x - self.pivot
        return self.pivot + c * dxp + s * y, -s * dxp + c * y

    def freestream_body(self, alpha):
        """Lab free stream (U, 0) in body components, for an angle or an array of them."""
        return self.freestream * np.cos(alpha), -self.freestream * np.sin(alpha)

    @staticmethod
    def vectors_to_lab(v: np.ndarray, alpha) -> np.ndarray:
        """Body components (..., 2) to lab components at angle(s) ``alpha`` (one per row
        for an array)."""
        c, s = np.cos(alpha), np.sin(alpha)
        return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)

    def constraint_rhs(self, points: torch.Tensor, alpha: np.ndarray,
                       rate: np.ndarray) -> torch.Tensor:
        """u_frame(X) - U_inf at the body ``points`` (what E u_psi must equal), (B, 2n),
        for every plate's angle and rate; float64 on the points' device."""
        a = torch.as_tensor(alpha, dtype=torch.float64, device=points.device)[:, None]
        r = torch.as_tensor(rate, dtype=torch.float64, device=points.device)[:, None]
        px, py = points[:, 0], points[:, 1]
        return torch.cat([-r * py - self.freestream * torch.cos(a),
                          r * (px - self.pivot) + self.freestream * torch.sin(a)], dim=1)

    @staticmethod
    def rotate_multipliers(z: torch.Tensor, angle: np.ndarray) -> torch.Tensor:
        """Point vectors [x..., y...] per plate, (B, 2n), turned by ``angle`` (B,): from a
        frame at alpha to one at alpha - angle."""
        c = torch.as_tensor(np.cos(angle), dtype=torch.float64, device=z.device)[:, None]
        s = torch.as_tensor(np.sin(angle), dtype=torch.float64, device=z.device)[:, None]
        nb = z.shape[1] // 2
        zx, zy = z[:, :nb], z[:, nb:]
        return torch.cat([c * zx - s * zy, s * zx + c * zy], dim=1)
