"""Exact lattice integrating factor exp(nu tau L_h) of the discrete viscous operator.

On the infinite lattice the heat semigroup of the 5-point Laplacian is separable,
E(m, n) = e^{-4a} I_m(2a) I_n(2a) with a = nu tau / dx^2 (modified Bessel functions),
so it is applied as two short 1-D convolutions. Its support is truncated where the
kernel falls below machine precision; values that spread past the box are dropped,
which is how vorticity diffuses out of the computational domain.
"""

from __future__ import annotations

import numpy as np
import scipy.ndimage as ndi
from scipy.special import ive

from gustctrl.flow.grid import Grid

__all__ = ["IntegratingFactor"]


class IntegratingFactor:
    """exp(nu * tau * nabla_h^2) on the node field of ``grid`` (boundary nodes kept zero).

    Parameters
    ----------
    grid : Grid
    nu_tau : float
        Viscosity times the time interval, nu * tau (>= 0).
    tol : float
        Relative cut-off of the 1-D kernel; 1e-14 of the centre weight is below the
        round-off of the convolution itself.
    """

    def __init__(self, grid: Grid, nu_tau: float, tol: float = 1e-14):
        if nu_tau < 0:
            raise ValueError(f"nu * tau must be >= 0, got {nu_tau}")
        self.grid = grid
        self.a = nu_tau / grid.dx**2
        self.identity = self.a == 0.0
        if self.identity:
            self.kernel = np.ones(1)
            return
        m = np.arange(0, 200)
        k = ive(m, 2.0 * self.a)  # I_m(2a) e^{-2a}
        half = int(np.nonzero(k >= tol * k[0])[0].max())
        self.kernel = np.concatenate([k[half:0:-1], k[: half + 1]])
        if half >= 199 or 2 * half + 1 > min(grid.node_shape):
            raise ValueError(
                f"viscous number nu*tau/dx^2 = {self.a:.3g} is too large for this grid: the "
                f"integrating-factor kernel would span {2 * half + 1} cells"
            )

    @property
    def support(self) -> int:
        """Half-width of the kernel in cells."""
        return len(self.kernel) // 2

    def apply(self, omega: np.ndarray) -> np.ndarray:
        if self.identity:
            return omega.copy()
        out = ndi.convolve1d(omega, self.kernel, axis=-2, mode="constant")
        out = ndi.convolve1d(out, self.kernel, axis=-1, mode="constant", output=out)
        out[..., 0, :] = 0.0
        out[..., -1, :] = 0.0
        out[..., :, 0] = 0.0
        out[..., :, -1] = 0.0
        return out
