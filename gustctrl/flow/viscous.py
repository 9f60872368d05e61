"""Exact lattice integrating factor exp(nu tau L_h) of the discrete viscous operator.

On the infinite lattice the heat semigroup of the 5-point Laplacian is separable,
E(m, n) = e^{-4a} I_m(2a) I_n(2a) with a = nu tau / dx^2 (modified Bessel functions),
so it is applied as two short 1-D convolutions. Its support is truncated where the
kernel falls below the round-off of the precision it is applied in; values that spread
past the box are dropped, which is how vorticity diffuses out of the computational
domain. The convolutions are torch operations, so the same code serves a batch of
fields in float32 or float64, on the CPU or a GPU.
"""

from __future__ import annotations

from typing import TypeVar

import numpy as np
import torch
from scipy.special import ive

from gustctrl.flow.grid import Grid, cache_blocks, zero_rim

__all__ = ["IntegratingFactor"]

_Field = TypeVar("_Field", torch.Tensor, np.ndarray)


class IntegratingFactor:
    """exp(nu * tau * nabla_h^2) on the node field of ``grid`` (boundary nodes kept zero).

    Parameters
    ----------
    grid : Grid
    nu_tau : float
        Viscosity times the time interval, nu * tau (>= 0).
    tol : float
        Relative cut-off of the 1-D kernel; 1e-14 of the centre weight is below the
        round-off of the convolution itself in float64 (a float32 solver passes 1e-7).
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

    def apply(self, omega: _Field) -> _Field:
        """exp(nu tau L_h) omega for a tensor ``(..., nx+1, ny+1)`` (or a numpy array,
        float64 in and out)."""
        if not isinstance(omega, torch.Tensor):
            x = torch.as_tensor(np.asarray(omega, dtype=float))
            return self.apply(x).numpy()
        if self.identity:
            return omega.clone()
        out = torch.empty_like(omega)
        for part in cache_blocks(omega):
            # the second pass reads the first's output while it is still in cache
            zero_rim(_convolve(_convolve(omega[part], self.kernel, -2), self.kernel, -1,
                               out=out[part]))
        return out


def _convolve(x: torch.Tensor, kernel: np.ndarray, dim: int,
              out: torch.Tensor | None = None) -> torch.Tensor:
    """Linear convolution with a short symmetric kernel along ``dim``, zero outside.

    Shifted fused multiply-adds: for kernels of a few taps this is cheaper than an FFT
    and than conv1d, and it keeps the batch and both precisions on one code path.
    """
    half = len(kernel) // 2
    n = x.shape[dim]
    out = torch.mul(x, float(kernel[half]), out=out)
    for s in range(1, min(half, n - 1) + 1):
        out.narrow(dim, s, n - s).add_(x.narrow(dim, 0, n - s), alpha=float(kernel[half + s]))
        out.narrow(dim, 0, n - s).add_(x.narrow(dim, s, n - s), alpha=float(kernel[half - s]))
    return out
