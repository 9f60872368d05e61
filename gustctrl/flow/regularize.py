"""Regularised delta functions and the interpolation/regularisation operators E and R.

E interpolates face velocities to the body points; R = E^T diag(ds) / dx^2 spreads
point forces (per unit length) back onto the faces as a force density. The default
kernel is the smoothed 3-point function of Yang et al. (2009), which removes most of the
point-to-point oscillation of the raw immersed-boundary tractions.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.sparse as sp

from gustctrl.flow.grid import Grid

__all__ = ["KERNELS", "interpolation_matrix", "roma3", "yang3"]


def yang3(r: np.ndarray) -> np.ndarray:
    """Smoothed 3-point delta function (support |r| < 2), in units of the grid spacing."""
    r = np.abs(np.asarray(r, dtype=float))
    out = np.zeros_like(r)
    s3 = np.sqrt(3.0)
    inner = r <= 1.0
    a = r[inner]
    out[inner] = (
        17 / 48
        + s3 * np.pi / 108
        + a / 4
        - a**2 / 4
        + (1 - 2 * a) / 16 * np.sqrt(np.maximum(-12 * a**2 + 12 * a + 1, 0.0))
        - s3 / 12 * np.arcsin(s3 / 2 * (2 * a - 1))
    )
    outer = (r > 1.0) & (r < 2.0)
    a = r[outer]
    out[outer] = (
        55 / 48
        - s3 * np.pi / 108
        - 13 * a / 12
        + a**2 / 4
        + (2 * a - 3) / 48 * np.sqrt(np.maximum(-12 * a**2 + 36 * a - 23, 0.0))
        + s3 / 36 * np.arcsin(s3 / 2 * (2 * a - 3))
    )
    return out


def roma3(r: np.ndarray) -> np.ndarray:
    """Roma, Peskin & Berger (1999) 3-point delta function (support |r| < 1.5)."""
    r = np.abs(np.asarray(r, dtype=float))
    out = np.zeros_like(r)
    inner = r <= 0.5
    out[inner] = (1 + np.sqrt(1 - 3 * r[inner] ** 2)) / 3
    outer = (r > 0.5) & (r < 1.5)
    out[outer] = (5 - 3 * r[outer] - np.sqrt(np.maximum(1 - 3 * (1 - r[outer]) ** 2, 0.0))) / 6
    return out


KERNELS: dict[str, tuple[Callable[[np.ndarray], np.ndarray], int]] = {
    "yang3": (yang3, 2),
    "roma3": (roma3, 2),
}


def _axis_weights(pos: np.ndarray, origin: float, dx: float, n: int, kernel, width: int):
    """Indices (k, npts, 2w) and weights of the 1-D kernel around each point."""
    base = np.floor((pos - origin) / dx).astype(int)
    offsets = np.arange(-width + 1, width + 1)
    idx = base[:, None] + offsets[None, :]
    wts = kernel((origin + idx * dx - pos[:, None]) / dx)
    if (idx.min() < 0) or (idx.max() >= n):
        raise ValueError("a body point lies within two cells of the edge of the grid")
    return idx, wts


def interpolation_matrix(grid: Grid, points: np.ndarray, kernel: str = "yang3") -> sp.csr_matrix:
    """Sparse E: [u.ravel(), v.ravel()] on the faces -> [u(X_k)..., v(X_k)...] at the points.

    Row k interpolates u at point k, row N + k interpolates v at point k.
    """
    try:
        fn, width = KERNELS[kernel]
    except KeyError:
        raise ValueError(f"kernel must be one of {sorted(KERNELS)}, got {kernel!r}") from None
    points = np.asarray(points, dtype=float)
    npts = len(points)
    dx = grid.dx
    blocks = []
    # u lives at (x_i, y_{j+1/2}); v at (x_{i+1/2}, y_j)
    for comp, (x0, y0, shape) in enumerate(
        (
            (grid.xlim[0], grid.ylim[0] + 0.5 * dx, grid.xface_shape),
            (grid.xlim[0] + 0.5 * dx, grid.ylim[0], grid.yface_shape),
        )
    ):
        ix, wx = _axis_weights(points[:, 0], x0, dx, shape[0], fn, width)
        iy, wy = _axis_weights(points[:, 1], y0, dx, shape[1], fn, width)
        cols = (ix[:, :, None] * shape[1] + iy[:, None, :]).reshape(npts, -1)
        vals = (wx[:, :, None] * wy[:, None, :]).reshape(npts, -1)
        rows = np.repeat(np.arange(npts), cols.shape[1]) + comp * npts
        blocks.append((rows, cols.ravel(), vals.ravel()))
    n_u = grid.xface_shape[0] * grid.xface_shape[1]
    n_v = grid.yface_shape[0] * grid.yface_shape[1]
    rows = np.concatenate([blocks[0][0], blocks[1][0]])
    cols = np.concatenate([blocks[0][1], blocks[1][1] + n_u])
    vals = np.concatenate([blocks[0][2], blocks[1][2]])
    keep = vals != 0.0
    return sp.csr_matrix((vals[keep], (rows[keep], cols[keep])), shape=(2 * npts, n_u + n_v))
