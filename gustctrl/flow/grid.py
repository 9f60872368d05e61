"""Uniform staggered Cartesian grid and its discrete operators (body-fixed coordinates).

Layout (ViscousFlow/ibpm convention): vorticity and streamfunction live at the cell
nodes (x_i, y_j), i = 0..nx, j = 0..ny; the x-velocity u on the vertical cell edges
(x_i, y_{j+1/2}) ("x-faces"), the y-velocity v on the horizontal edges (x_{i+1/2}, y_j)
("y-faces"). Vorticity on the outermost nodes is held at zero: the lattice Green's
function supplies the unbounded-domain streamfunction, so no boundary condition is
needed, and vorticity that reaches the edge of the box leaves it.

All operators act on the last two axes, so a leading batch axis works unchanged, and on
numpy arrays or torch tensors alike (the solver marches torch tensors; set-up, plots and
checks pass numpy arrays).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from types import EllipsisType
from typing import TYPE_CHECKING, TypeVar

import numpy as np
import scipy.sparse as sp

if TYPE_CHECKING:
    import torch

__all__ = ["CPU_BLOCK", "PAPER_GRID", "Grid", "cache_blocks", "zero_rim"]

# A node field: a numpy array or a torch tensor (the operators take either).
_Field = TypeVar("_Field", np.ndarray, "torch.Tensor")


@dataclass(frozen=True)
class Grid:
    """A uniform grid covering ``xlim x ylim`` with spacing ``dx``.

    Parameters
    ----------
    xlim, ylim : (float, float)
        Extent of the box in body-fixed coordinates (chords).
    dx : float
        Grid spacing; the box lengths must be integer multiples of it.
    """

    xlim: tuple[float, float] = (-1.395, 2.175)
    ylim: tuple[float, float] = (-0.885, 0.885)
    dx: float = 0.015

    def __post_init__(self) -> None:
        object.__setattr__(self, "xlim", (float(self.xlim[0]), float(self.xlim[1])))
        object.__setattr__(self, "ylim", (float(self.ylim[0]), float(self.ylim[1])))
        if not (math.isfinite(self.dx) and self.dx > 0):
            raise ValueError(f"grid spacing dx must be a positive number, got {self.dx!r}")
        for name, (lo, hi) in (("xlim", self.xlim), ("ylim", self.ylim)):
            if not hi > lo:
                raise ValueError(f"{name} must be increasing, got {(lo, hi)}")
            cells = (hi - lo) / self.dx
            if abs(cells - round(cells)) > 1e-6 * max(1.0, cells):
                raise ValueError(
                    f"{name} length {hi - lo} is not an integer multiple of dx = {self.dx}"
                )
            if round(cells) < 8:
                raise ValueError(f"{name} spans only {round(cells)} cells; need at least 8")

    # -- sizes and coordinates -----------------------------------------------------------
    @property
    def nx(self) -> int:
        """Number of cells in x."""
        return round((self.xlim[1] - self.xlim[0]) / self.dx)

    @property
    def ny(self) -> int:
        return round((self.ylim[1] - self.ylim[0]) / self.dx)

    @property
    def node_shape(self) -> tuple[int, int]:
        return (self.nx + 1, self.ny + 1)

    @property
    def xface_shape(self) -> tuple[int, int]:
        return (self.nx + 1, self.ny)

    @property
    def yface_shape(self) -> tuple[int, int]:
        return (self.nx, self.ny + 1)

    @cached_property
    def x_nodes(self) -> np.ndarray:
        return self.xlim[0] + self.dx * np.arange(self.nx + 1)

    @cached_property
    def y_nodes(self) -> np.ndarray:
        return self.ylim[0] + self.dx * np.arange(self.ny + 1)

    @cached_property
    def x_cells(self) -> np.ndarray:
        return self.xlim[0] + self.dx * (np.arange(self.nx) + 0.5)

    @cached_property
    def y_cells(self) -> np.ndarray:
        return self.ylim[0] + self.dx * (np.arange(self.ny) + 0.5)

    def node_coords(self) -> tuple[np.ndarray, np.ndarray]:
        """Meshgrids (X, Y) of the nodes, shape `node_shape`."""
        return np.meshgrid(self.x_nodes, self.y_nodes, indexing="ij")

    def xface_coords(self) -> tuple[np.ndarray, np.ndarray]:
        return np.meshgrid(self.x_nodes, self.y_cells, indexing="ij")

    def yface_coords(self) -> tuple[np.ndarray, np.ndarray]:
        return np.meshgrid(self.x_cells, self.y_nodes, indexing="ij")

    def key(self) -> str:
        return (
            f"x{self.xlim[0]:g}_{self.xlim[1]:g}_y{self.ylim[0]:g}_{self.ylim[1]:g}_dx{self.dx:g}"
        )

    def to_dict(self) -> dict:
        return {"xlim": list(self.xlim), "ylim": list(self.ylim), "dx": self.dx}

    def resample(self, values: np.ndarray, source: Grid) -> np.ndarray:
        """A node field of ``source`` on the nodes of this grid (bilinear; zero where this
        grid reaches beyond ``source``).

        Used to start a fine-grid run from a developed coarse-grid flow (grid sequencing):
        bilinear interpolation keeps the field's integral (the circulation) to second
        order in the coarse spacing.
        """
        from scipy.interpolate import RegularGridInterpolator

        values = np.asarray(values, dtype=float)
        if values.shape != source.node_shape:
            raise ValueError(f"values must have the source grid's node shape "
                             f"{source.node_shape}, got {values.shape}")
        interp = RegularGridInterpolator((source.x_nodes, source.y_nodes), values,
                                         bounds_error=False, fill_value=0.0)
        xx, yy = self.node_coords()
        return interp(np.stack([xx.ravel(), yy.ravel()], axis=-1)).reshape(self.node_shape)

    # -- operators (last two axes) ---------------------------------------------------------
    def velocity(self, psi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Face velocities (u on x-faces, v on y-faces) of the node streamfunction ``psi``."""
        inv = 1.0 / self.dx
        u = (psi[..., :, 1:] - psi[..., :, :-1]) * inv
        v = (psi[..., :-1, :] - psi[..., 1:, :]) * inv
        return u, v

    def curl(self, fx: np.ndarray, fy: np.ndarray) -> np.ndarray:
        """Node curl dfy/dx - dfx/dy of a face field; zero on the boundary nodes.

        This is the exact transpose of `velocity`, which makes the immersed-boundary
        operators adjoint to each other and keeps the Schur complement symmetric.
        """
        out = _zero_rim(fx, tuple(fx.shape[:-2]) + self.node_shape)
        out[..., 1:-1, 1:-1] = (
            fy[..., 1:, 1:-1] - fy[..., :-1, 1:-1] - fx[..., 1:-1, 1:] + fx[..., 1:-1, :-1]
        ) / self.dx
        return out

    def lamb_curl(self, omega: np.ndarray, u: np.ndarray, v: np.ndarray,
                  out: np.ndarray | None = None) -> np.ndarray:
        """curl(u x omega) = -(u . grad) omega, from node vorticity and face velocities.

        The Lamb vector u x omega = (v omega, -u omega) is formed on the faces with
        omega averaged from the two adjacent nodes and the other velocity component
        averaged from its four neighbours; faces on the box edge carry nothing because
        the boundary vorticity is zero.
        """
        out = _zero_rim(omega, tuple(omega.shape), out)
        vs = v[..., :-1, :] + v[..., 1:, :]
        fx = vs[..., :, :-1] + vs[..., :, 1:]  # 4 v's around x-faces i = 1..nx-1
        fx *= omega[..., 1:-1, :-1] + omega[..., 1:-1, 1:]
        us = u[..., :, :-1] + u[..., :, 1:]
        fy = us[..., :-1, :] + us[..., 1:, :]  # 4 u's around y-faces j = 1..ny-1
        fy *= omega[..., :-1, 1:-1] + omega[..., 1:, 1:-1]
        # fy carries -u*omega: the minus sign is folded into the difference below
        inner = out[..., 1:-1, 1:-1]
        inner[...] = fy[..., :-1, :]
        inner -= fy[..., 1:, :]
        inner += fx[..., :, :-1]
        inner -= fx[..., :, 1:]
        inner *= 0.125 / self.dx
        return out

    def velocity_matrix(self) -> sp.csr_matrix:
        """Sparse matrix of `velocity`: nodes (raveled) -> [u.ravel(), v.ravel()]."""
        nxn, nyn = self.node_shape
        idx = np.arange(nxn * nyn).reshape(nxn, nyn)
        inv = 1.0 / self.dx
        rows_u = np.arange((nxn) * (nyn - 1)).reshape(nxn, nyn - 1)
        rows_v = (nxn * (nyn - 1)) + np.arange((nxn - 1) * nyn).reshape(nxn - 1, nyn)
        r = np.concatenate([rows_u.ravel(), rows_u.ravel(), rows_v.ravel(), rows_v.ravel()])
        c = np.concatenate(
            [idx[:, 1:].ravel(), idx[:, :-1].ravel(), idx[:-1, :].ravel(), idx[1:, :].ravel()]
        )
        n_u, n_v = rows_u.size, rows_v.size
        d = np.concatenate(
            [np.full(n_u, inv), np.full(n_u, -inv), np.full(n_v, inv), np.full(n_v, -inv)]
        )
        return sp.csr_matrix((d, (r, c)), shape=(n_u + n_v, nxn * nyn))


def _zero_rim(x, shape: tuple[int, ...], out=None):
    """An array of ``shape`` (or ``out``) in the type, precision and device of ``x``
    whose outermost rows and columns are zero (the callers write the interior)."""
    if isinstance(x, np.ndarray) and out is None:
        return np.zeros(shape, dtype=x.dtype if x.dtype.kind == "f" else float)
    # filling only the rim saves a pass over the field
    return zero_rim(x.new_empty(shape) if out is None else out)


def zero_rim(field: _Field) -> _Field:
    """Zero the outermost rows and columns of node fields (the held-at-zero boundary
    vorticity) in place; returns ``field``."""
    field[..., 0, :] = 0.0
    field[..., -1, :] = 0.0
    field[..., :, 0] = 0.0
    field[..., :, -1] = 0.0
    return field


#: Fields per block of a batched operator on the CPU: four float32 fields of the paper
#: grid and their temporaries stay in the 2 MB core cache, where a whole batch of 24
#: would stream every pass from memory (the multi-pass operators run 2x faster so).
CPU_BLOCK = 4


def cache_blocks(x: torch.Tensor) -> list[slice | EllipsisType]:
    """Index blocks over the leading (batch) axis of ``x`` for cache-sized work on the
    CPU; one block for unbatched arrays and on a GPU."""
    if x.ndim < 3 or x.device.type != "cpu" or x.shape[0] <= CPU_BLOCK:
        return [Ellipsis]
    n = x.shape[0]
    return [slice(i, min(i + CPU_BLOCK, n)) for i in range(0, n, CPU_BLOCK)]


PAPER_GRID = Grid()
