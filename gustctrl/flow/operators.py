"""Operator set-up of the flow solver: the Poisson solver and integrating factor in the
field precision, and the no-slip constraint's operators, built once per solver.

Because the body never moves on the body-frame grid, the constraint's operators are
precomputed: E (interpolation of the velocity of a node streamfunction to the body
points), C R (the curl of the regularised point forces), their images under half an
integrating factor, and the pseudo-inverses of the two Schur complements the IF-HERK
stages need (stages 1 and 2 under half an integrating factor, the last stage under
none). Everything is built in float64 on the CPU, and cast afterwards: the Schur
complements need the reference precision whatever the fields are marched in. Dense
arrays live on small windows around the body, since (points x nodes) arrays over the
whole grid would take tens of GB on fine grids.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import torch

from gustctrl.flow.bodies import Body
from gustctrl.flow.grid import Grid
from gustctrl.flow.lgf import LGFPoisson
from gustctrl.flow.precision import IF_TOL, Placement
from gustctrl.flow.regularize import interpolation_matrix
from gustctrl.flow.viscous import IntegratingFactor

__all__ = ["ConstraintOperators", "FieldOperators", "window_indices"]

# Largest streamfunction table of the constraint correction kept (float64 bytes), and the
# batch from which reading it beats the windowed transforms.
_PSI_TABLE_BYTES = 64 * 2**20
_PSI_TABLE_MIN_BATCH = 6


def node_window(grid: Grid, nodes: np.ndarray, pad: int) -> tuple[slice, slice]:
    """Bounding box of flat node indices, widened by ``pad`` and clipped to the grid."""
    rows, cols = np.unravel_index(np.unique(nodes), grid.node_shape)
    n0, n1 = grid.node_shape
    return (slice(max(rows.min() - pad, 0), min(rows.max() + pad + 1, n0)),
            slice(max(cols.min() - pad, 0), min(cols.max() + pad + 1, n1)))


def window_shape(window: tuple[slice, slice]) -> tuple[int, int]:
    """Node counts of a window along each axis."""
    return tuple(w.stop - w.start for w in window)


def window_indices(grid: Grid, window: tuple[slice, slice]) -> np.ndarray:
    """Flat (C-order) indices of the nodes in a window."""
    rows = np.arange(window[0].start, window[0].stop)
    cols = np.arange(window[1].start, window[1].stop)
    return (rows[:, None] * grid.node_shape[1] + cols[None, :]).ravel()


class FieldOperators:
    """The Poisson solver and the half-step integrating factor, each both in float64 on
    the CPU (``setup_*``, what the constraint operators are built with) and in the field
    precision (``poisson``, ``half_if``; the same objects for the reference fields).

    Parameters
    ----------
    grid : Grid
        The body-frame grid.
    nu, dt : float
        Viscosity and time step (the integrating factor is exp(nu dt/2 L)).
    placement : Placement
        Precision and device of the fields.
    use_cache : bool
        Whether the lattice Green's function may come from the disk cache.
    """

    def __init__(self, grid: Grid, nu: float, dt: float, placement: Placement,
                 use_cache: bool = True) -> None:
        self.setup_poisson = LGFPoisson(grid, use_cache=use_cache)
        self.poisson = (self.setup_poisson if placement.reference else
                        self.setup_poisson.astype(placement.dtype, placement.device))
        self.setup_if = IntegratingFactor(grid, 0.5 * nu * dt)
        self.half_if = (self.setup_if if placement.dtype == torch.float64 else
                        IntegratingFactor(grid, 0.5 * nu * dt, tol=IF_TOL[placement.dtype]))


class ConstraintOperators:
    """The no-slip constraint of one body on one grid, for every IF-HERK stage.

    Parameters
    ----------
    grid : Grid
        The body-frame grid.
    body : Body
        The body's surface points.
    kernel : str
        Regularised delta function ("roma3" or "yang3").
    fields : FieldOperators
        The Poisson solver and integrating factor.
    placement : Placement
        Precision and device of the fields.
    batch : int
        Number of plates (decides whether the streamfunction table pays).

    Attributes
    ----------
    ec : scipy.sparse matrix
        E C: body-point velocity [u..., v...] of a node streamfunction.
    interp : scipy.sparse matrix
        E, the regularised interpolation from faces to the body points.
    corr_win : tuple of slice
        The nodes the constraint correction touches.
    stage_ops : dict
        Per stage kind ("half": stages 1-2, under half an integrating factor; "zero":
        the last stage): the float64 Schur pseudo-inverse (transposed) and the
        correction operator.
    schur_cond : float
        Condition number of the half-step Schur complement.
    s_half_inv, s_zero_inv : ndarray
        The pseudo-inverses of the two Schur complements.
    psi_table : dict or None
        Streamfunction of a unit multiplier's correction over the whole grid, per stage
        kind, when it is small and the batch large enough for it to pay.
    traction_filter_t : torch.Tensor
        The smoothing of tractions (Goza et al. 2016), on one component's points.
    """

    def __init__(self, grid: Grid, body: Body, kernel: str, fields: FieldOperators,
                 placement: Placement, batch: int) -> None:
        tensor, t64 = placement.tensor, torch.float64
        self.n = nb = body.n
        self.interp, self.ec, cr, interior = _sparse_operators(grid, body, kernel)
        cw, hcr_win, cr_win = _correction_window(grid, cr, fields.setup_if, nb)
        self.corr_win, self.corr_shape = cw, window_shape(cw)
        self.hcr, self.cr = tensor(hcr_win), tensor(cr_win)
        b2 = _velocity_rows(grid, self.ec, cw, interior, fields.setup_poisson)
        s_half, s_zero = b2 @ hcr_win.T, b2 @ cr_win.T
        # the nodes the body velocity reads (for E C psi)
        self.read_win = rw = node_window(grid, self.ec.indices, 0)
        self.ec_win_t = tensor(self.ec[:, window_indices(grid, rw)].toarray().T)
        self.read_idx = tensor(window_indices(grid, rw), torch.int64)
        self.psi_table = _psi_table(grid, cw, self.corr_shape, {"half": hcr_win, "zero": cr_win},
                                    fields.setup_poisson, placement, batch)
        self.psi_window = fields.poisson.window_inverse(*rw)
        self.corr_forward = fields.poisson.window_forward(*cw)
        self.schur_cond = float(np.linalg.cond(s_half))
        self.s_half_inv = np.linalg.pinv(s_half, rcond=1e-12)
        self.s_zero_inv = np.linalg.pinv(s_zero, rcond=1e-12)
        self.stage_ops = {"half": (tensor(self.s_half_inv.T, t64), self.hcr),
                          "zero": (tensor(self.s_zero_inv.T, t64), self.cr)}
        self.points = tensor(body.points, t64)
        self.ds = tensor(body.ds, t64)
        # filter for smooth tractions (Goza et al. 2016): f~ = W f / W 1, W = E E^T
        w = (self.interp @ self.interp.T).toarray()
        self.traction_filter = w / w.sum(axis=1, keepdims=True)
        self.traction_filter_t = tensor(self.traction_filter[:nb, :nb], t64)


def _sparse_operators(grid: Grid, body: Body, kernel: str):
    """E, E C (body velocity from node streamfunction), C R (curl of the regularised
    point forces, R = E^T diag(ds)/dx^2) and the mask of interior nodes."""
    interp = interpolation_matrix(grid, body.points, kernel)
    vel = grid.velocity_matrix()
    interior = np.zeros(grid.node_shape, dtype=bool)
    interior[1:-1, 1:-1] = True
    mask = sp.diags(interior.ravel().astype(float))
    ec = (interp @ vel @ mask).tocsr()
    ds2 = np.concatenate([body.ds, body.ds])
    reg = (interp.T @ sp.diags(ds2 / grid.dx**2)).tocsr()
    cr = (mask @ vel.T @ reg).tocsr()
    return interp, ec, cr, interior


def _correction_window(grid: Grid, cr, setup_if: IntegratingFactor, nb: int):
    """The window the constraint correction touches, and C R and H C R on it, (2n, nodes).

    The half-step integrating factor spreads C R f by its kernel's support, so a window
    padded by more than that holds H C R f exactly; it is then cut to the nodes it
    reaches.
    """
    spread = node_window(grid, cr.nonzero()[0], setup_if.support + 1)
    cr_spread = cr[window_indices(grid, spread)].toarray().T.reshape(
        (2 * nb, *window_shape(spread)))
    hcr_spread = setup_if.apply(cr_spread)
    nz = np.nonzero(np.abs(hcr_spread).sum(axis=0))
    cw = tuple(slice(w.start + k.min(), w.start + k.max() + 1)
               for w, k in zip(spread, nz, strict=True))
    local = tuple(slice(c.start - w.start, c.stop - w.start)
                  for c, w in zip(cw, spread, strict=True))
    hcr_win = hcr_spread[(slice(None), *local)].reshape(2 * nb, -1)
    cr_win = cr_spread[(slice(None), *local)].reshape(2 * nb, -1)
    return cw, hcr_win, cr_win


def _velocity_rows(grid: Grid, ec, cw: tuple[slice, slice], interior: np.ndarray,
                   setup_poisson: LGFPoisson) -> np.ndarray:
    """B2 = E C L^-1 on the correction window: rows from Poisson solves of the
    (symmetric) LGF, in chunks sized to keep the padded transforms near 64 MB."""
    cw_idx = window_indices(grid, cw)
    n2 = ec.shape[0]
    b2 = np.empty((n2, len(cw_idx)))
    ect = ec.T.tocsc()
    chunk = int(np.clip(2**26 // (16 * setup_poisson.m0 * setup_poisson.m1), 1, 32))
    for start in range(0, n2, chunk):
        cols = ect[:, start : start + chunk].toarray().T.reshape((-1, *grid.node_shape))
        b2[start : start + chunk] = setup_poisson.solve(cols).reshape(len(cols), -1)[:, cw_idx]
    b2 *= interior.ravel()[cw_idx][None, :]
    return b2


def _psi_table(grid: Grid, cw: tuple[slice, slice], corr_shape: tuple[int, int],
               ops: dict[str, np.ndarray], setup_poisson: LGFPoisson, placement: Placement,
               batch: int) -> dict[str, torch.Tensor] | None:
    """The streamfunction of a unit multiplier's correction, over the whole grid, per
    stage kind, when the table is small (the paper grid: 2n x nodes = 96 x 28441) and
    the batch large enough: then each stage needs only the full transform pair, and the
    correction's streamfunction is one matrix product. Reading the table costs about a
    full transform per stage whatever the batch, so it pays from a few plates on; on
    large grids the windowed transforms do the same job."""
    n2 = next(iter(ops.values())).shape[0]
    table_bytes = n2 * grid.node_shape[0] * grid.node_shape[1] * 8
    if table_bytes > _PSI_TABLE_BYTES or batch < _PSI_TABLE_MIN_BATCH:
        return None
    table = {}
    for name, op in ops.items():
        fields = np.zeros((n2, *grid.node_shape))
        fields[(slice(None), *cw)] = op.reshape(n2, *corr_shape)
        table[name] = placement.tensor(setup_poisson.solve(fields).reshape(n2, -1))
    return table
