"""Lattice Green's function of the 5-point Laplacian and the free-space Poisson solver.

G(m, n) = (1/2pi) int_0^pi (1 - cos(m t) e^{-|n| s}) / sinh(s) dt,  cosh s = 2 - cos t,

normalised so that G(0, 0) = 0; it satisfies L G = delta for the unscaled 5-point
Laplacian L on the infinite lattice. Convolving node vorticity with -dx^2 G gives the
streamfunction of the unbounded flow (nabla^2 psi = -omega), evaluated only where it is
needed. The convolution is linear (not periodic): both arrays are zero-padded to at
least twice the grid in each direction, and the FFT sizes are rounded up to 5-smooth
numbers. Tables are cached on disk (`gustctrl.cache`, subfolder ``lgf``), keyed by their
size, with a checksum: a damaged table is recomputed with a warning, never used.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import numpy as np
import scipy.fft as sfft
import torch

from gustctrl import cache
from gustctrl.cache import cache_dir  # re-exported: its old home, for older imports
from gustctrl.flow.grid import Grid, cache_blocks

__all__ = ["LGFPoisson", "cache_dir", "lgf_table"]

_TABLE_VERSION = 1

_Field = TypeVar("_Field", torch.Tensor, np.ndarray)


def _lgf_quadrature(m_max: int, n_max: int) -> np.ndarray:
    """G(m, n) for 0 <= m <= m_max, 0 <= n <= n_max by Gauss-Legendre quadrature.

    The integrand is smooth on [0, pi] (the 1/sinh(s) singularity is removable), so a
    Gauss rule with a few nodes per oscillation of cos(m t) converges exponentially.
    Splitting the sum into two matrix products is exact for a fixed rule.
    """
    q = 4 * max(m_max, n_max) + 400
    x, w = np.polynomial.legendre.leggauss(q)
    t = 0.5 * np.pi * (x + 1.0)
    w = 0.5 * np.pi * w
    half = np.sin(0.5 * t)
    s = 2.0 * np.arcsinh(half)  # cosh s = 2 - cos t
    sinh_s = 2.0 * half * np.sqrt(1.0 + half**2)
    ws = w / sinh_s
    cos_mt = np.cos(np.outer(np.arange(m_max + 1), t))
    exp_ns = np.exp(-np.outer(np.arange(n_max + 1), s))
    table = (ws.sum() - (cos_mt * ws) @ exp_ns.T) / (2.0 * np.pi)
    table[0, 0] = 0.0
    return table


def lgf_table(m_max: int, n_max: int, use_cache: bool = True) -> np.ndarray:
    """Table of G(m, n), 0 <= m <= m_max, 0 <= n <= n_max (cached on disk, checksummed)."""
    size = max(m_max, n_max)

    def compute() -> np.ndarray:
        table = _lgf_quadrature(size, size)
        return 0.5 * (table + table.T)  # G is symmetric; average away quadrature noise

    def decode(payload: bytes) -> np.ndarray:
        table = cache.decode_arrays(payload, ("table",))["table"]
        if table.shape != (size + 1, size + 1) or not np.isfinite(table).all():
            raise ValueError(f"table of shape {table.shape}, expected {(size + 1, size + 1)}")
        return table

    path = cache.cache_dir("lgf") / f"lgf_v{_TABLE_VERSION}_{size}.npz" if use_cache else None
    table = cache.cached(path, compute, lambda t: cache.encode_arrays({"table": t}), decode,
                         use_cache=use_cache)
    return table[: m_max + 1, : n_max + 1]


def _smooth_size(n: int) -> int:
    """Smallest 5-smooth integer >= n that is even (fast for real FFTs)."""
    while True:
        if n % 2 == 0:
            k = n
            for p in (2, 3, 5):
                while k % p == 0:
                    k //= p
            if k == 1:
                return n
        n += 1


class LGFPoisson:
    """Free-space solve of nabla^2 psi = -omega on the nodes of a grid.

    ``solve`` maps node vorticity (shape ``(..., nx+1, ny+1)``) to the node
    streamfunction of the same shape. The forward transform runs only over the rows
    that hold data and the inverse only over the rows that are kept (pruned FFT).

    The transforms are torch operations in the precision and on the device given by
    ``dtype`` and ``device`` (`astype` makes a copy in another one); `solve` also takes
    and returns numpy arrays, for set-up and checks.
    """

    def __init__(self, grid: Grid, use_cache: bool = True, dtype: torch.dtype = torch.float64,
                 device: str | torch.device = "cpu"):
        self.grid = grid
        n0, n1 = grid.node_shape
        self.m0 = _smooth_size(2 * n0 - 1)
        self.m1 = _smooth_size(2 * n1 - 1)
        g = lgf_table(self.m0 // 2, self.m1 // 2, use_cache=use_cache)
        i = np.arange(self.m0)
        j = np.arange(self.m1)
        kernel = g[np.minimum(i, self.m0 - i)][:, np.minimum(j, self.m1 - j)]
        # The kernel is even, so its transform is real; the -dx^2 factor maps L^-1 to psi.
        khat = sfft.fft(sfft.rfft(kernel, axis=0), axis=1)
        self._bind((-(grid.dx**2)) * khat.real, dtype, torch.device(device))

    def _bind(self, kernel_hat: np.ndarray, dtype: torch.dtype, device: torch.device) -> None:
        self.kernel_hat = kernel_hat  # float64 numpy, the reference
        self.dtype, self.device = dtype, device
        self.cdtype = torch.complex64 if dtype == torch.float32 else torch.complex128
        # (m0/2+1, m1, 2), each value twice: multiplies the (re, im) pairs of a complex
        # array's real view contiguously (a broadcast last axis is several times slower)
        k = torch.as_tensor(kernel_hat, dtype=dtype, device=device)
        self._khat = torch.stack([k, k], dim=-1)

    def astype(self, dtype: torch.dtype, device: str | torch.device = "cpu") -> LGFPoisson:
        """The same solver with its transforms in another precision or on another device."""
        other = object.__new__(LGFPoisson)
        other.grid, other.m0, other.m1 = self.grid, self.m0, self.m1
        other._bind(self.kernel_hat, dtype, torch.device(device))
        return other

    def solve(self, omega: _Field) -> _Field:
        """psi of ``omega`` (a tensor, or a numpy array: then float64 in and out)."""
        if isinstance(omega, torch.Tensor):
            blocks = cache_blocks(omega)
            if len(blocks) == 1:
                return self.inverse(self.forward(omega))
            # block by block, so that the padded transforms stay in cache
            out = torch.empty_like(omega)
            for part in blocks:
                out[part] = self.inverse(self.forward(omega[part]))
            return out
        x = torch.as_tensor(np.asarray(omega, dtype=float), dtype=self.dtype, device=self.device)
        return self.inverse(self.forward(x)).cpu().numpy().astype(float)

    # The pieces below let the solver reuse one transform for both the constraint and
    # the velocity: psi in a small window (at the body) and the transform of a field that
    # is non-zero only in a small window (the constraint correction) cost a fraction of
    # a full solve.
    def _apply_symbol(self, f: torch.Tensor) -> torch.Tensor:
        # the symbol is real: scale re and im in place instead of a complex product
        torch.view_as_real(f).mul_(self._khat)
        return f

    def forward(self, omega: torch.Tensor) -> torch.Tensor:
        """Transform of node vorticity, multiplied by the LGF symbol (psi in Fourier space)."""
        # real transform along the long axis first, then a complex one over the kept rows
        f = torch.fft.rfft(omega, n=self.m0, dim=-2)
        f = torch.fft.fft(f, n=self.m1, dim=-1)
        return self._apply_symbol(f)

    def inverse(self, psi_hat: torch.Tensor) -> torch.Tensor:
        """Node streamfunction from `forward`'s output."""
        n0, n1 = self.grid.node_shape
        f = torch.fft.ifft(psi_hat, dim=-1)[..., :n1]
        return torch.fft.irfft(f, n=self.m0, dim=-2)[..., :n0, :]

    def window_inverse(self, rows: slice,
                       cols: slice) -> Callable[[torch.Tensor], torch.Tensor]:
        """A function psi_hat -> psi[rows, cols] (partial inverse transform)."""
        j = np.arange(cols.start, cols.stop)
        k = np.arange(self.m1)
        w = torch.as_tensor(np.exp(2j * np.pi * np.outer(k, j) / self.m1) / self.m1,
                            dtype=self.cdtype, device=self.device)

        def apply(psi_hat: torch.Tensor) -> torch.Tensor:
            f = psi_hat @ w
            return torch.fft.irfft(f, n=self.m0, dim=-2)[..., rows, :]

        return apply

    def window_forward(self, rows: slice,
                       cols: slice) -> Callable[[torch.Tensor], torch.Tensor]:
        """A function w -> forward(field that equals w on [rows, cols], zero elsewhere)."""
        phase = np.exp(-2j * np.pi * np.arange(self.m0 // 2 + 1) * rows.start / self.m0)
        phase = torch.as_tensor(phase[:, None], dtype=self.cdtype, device=self.device)
        width = cols.stop - cols.start

        def apply(w: torch.Tensor) -> torch.Tensor:
            f = torch.fft.rfft(w, n=self.m0, dim=-2)
            f *= phase
            full = f.new_zeros((*f.shape[:-1], self.m1))
            full[..., cols.start : cols.start + width] = f
            return self._apply_symbol(torch.fft.fft(full, dim=-1))

        return apply
