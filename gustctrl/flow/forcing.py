"""Body forcing of the flow (gusts): the curl of lab-frame force fields on the body grid.

Force fields are defined in the inertial frame; each plate sees them rotated into its
own frame at its own time. Isotropic Gaussians (fields with a ``gaussian(t)`` method,
such as the paper's gusts) are evaluated for the whole batch at once as outer products
of 1-D samples; any other field with ``force(x, y, t)`` is sampled on the face sub-box
its ``bbox()`` (when it has one) says can feel it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch

from gustctrl.flow.frames import BodyFrame
from gustctrl.flow.grid import Grid
from gustctrl.flow.precision import Placement

__all__ = ["GustForcing", "flatten_forcing"]


def flatten_forcing(forcing) -> list:
    """One plate's forcing as a flat list of fields (a `GustSequence` gives its gusts);
    TypeError for an item without ``force(x, y, t)`` and ``active(t)``."""
    if forcing is None:
        return []
    items = list(forcing) if isinstance(forcing, list | tuple) else [forcing]
    out = []
    for item in items:
        if hasattr(item, "gusts"):
            out.extend(item.gusts)
        else:
            if not (hasattr(item, "force") and hasattr(item, "active")):
                raise TypeError(f"forcing items need force(x, y, t) and active(t); got {item!r}")
            out.append(item)
    return out


class GustForcing:
    """The curl of every plate's body force on one grid, in each plate's frame.

    Parameters
    ----------
    grid : Grid
        The body-frame grid.
    frame : BodyFrame
        Pivot and free stream of the plates.
    placement : Placement
        Precision and device of the fields the curl is added to.
    """

    def __init__(self, grid: Grid, frame: BodyFrame, placement: Placement) -> None:
        self.grid, self.frame, self.placement = grid, frame, placement
        self._xf = grid.xface_coords()
        self._yf = grid.yface_coords()
        # face coordinates, 1-D, for the separable (batched) Gaussian forcing
        t64 = torch.float64
        self._face_axes = {
            "x": (placement.tensor(grid.x_nodes, t64), placement.tensor(grid.y_cells, t64)),
            "y": (placement.tensor(grid.x_cells, t64), placement.tensor(grid.y_nodes, t64)),
        }

    def curl(self, forcings: Sequence[list], t: np.ndarray,
             alpha: np.ndarray) -> torch.Tensor | None:
        """Curl of every plate's body force, (B, *node_shape), or None if none acts."""
        out = self.placement.zeros((len(forcings), *self.grid.node_shape))
        return out if self.add_curl(out, forcings, t, alpha) else None

    def add_curl(self, out: torch.Tensor, forcings: Sequence[list], t: np.ndarray,
                 alpha: np.ndarray) -> bool:
        """Add the curl of every plate's body force (``forcings[b]`` at time ``t[b]`` and
        angle ``alpha[b]``) to ``out``, (B, *node_shape); False if none acts."""
        gauss, other = [], []
        for b, fields in enumerate(forcings):
            for field in fields:
                if not field.active(float(t[b])):
                    continue
                params = field.gaussian(float(t[b])) if hasattr(field, "gaussian") else None
                if params is not None:
                    gauss.append((b, *params))
                else:
                    other.append((b, field))
        if gauss:
            out[:, 1:-1, 1:-1] += self.gaussian_curl(np.array(gauss), alpha, len(forcings))
        g, p = self.grid, self.placement
        for b, field in other:
            fx, fy = p.zeros(g.xface_shape), p.zeros(g.yface_shape)
            self._add_field(fx, fy, field, float(t[b]), float(alpha[b]))
            out[b] += g.curl(fx, fy)
        return bool(gauss or other)

    def gaussian_curl(self, rows: np.ndarray, alpha: np.ndarray, batch: int) -> torch.Tensor:
        """Interior curl of isotropic Gaussian forces, rows (plate, Fx, Fy, x0, y0, sigma)
        in the lab frame, for the whole batch: (B, nx-1, ny-1).

        A round Gaussian is the same function in any rotated frame, so in body
        coordinates each face component is an outer product of two 1-D Gaussians about
        the rotated centre, and the grid's curl (d fy/dx - d fx/dy, `Grid.curl`) of an
        outer product is an outer product of a difference and a sample: per plate, one
        matrix product over its gusts.
        """
        p, t64 = self.placement, torch.float64
        plate_of = rows[:, 0].astype(int)
        a = alpha[plate_of]
        c, s = np.cos(a), np.sin(a)
        gx, gy, x0, y0, sig = rows[:, 1], rows[:, 2], rows[:, 3], rows[:, 4], rows[:, 5]
        # lab -> body: the centre about the pivot, and the force components
        pivot = self.frame.pivot
        dxp = x0 - pivot
        xb, yb = pivot + c * dxp + s * y0, -s * dxp + c * y0
        amp_x, amp_y = c * gx + s * gy, -s * gx + c * gy

        def samples(coords: torch.Tensor, centre: np.ndarray) -> torch.Tensor:
            z = (coords[None, :] - p.tensor(centre, t64)[:, None]) / p.tensor(sig, t64)[:, None]
            return torch.exp(-(z**2))

        (xn, yc), (xc, yn) = self._face_axes["x"], self._face_axes["y"]
        ex, ey = samples(xn, xb), samples(yc, yb)       # fx = amp_x ex(x) ey(y) on x-faces
        hx, hy = samples(xc, xb), samples(yn, yb)       # fy = amp_y hx(x) hy(y) on y-faces
        inv = 1.0 / self.grid.dx
        # curl = [amp_y (hx[i] - hx[i-1]) hy[j] - amp_x ex[i] (ey[j] - ey[j-1])] / dx
        left = torch.stack([p.tensor(amp_y * inv, t64)[:, None] * torch.diff(hx),
                            -p.tensor(amp_x * inv, t64)[:, None] * ex[:, 1:-1]],
                           dim=1)                       # (R, 2, nx-1)
        right = torch.stack([hy[:, 1:-1], torch.diff(ey)], dim=1)   # (R, 2, ny-1)
        return _per_plate_product(left.to(p.dtype), right.to(p.dtype), plate_of, batch)

    def _add_field(self, fx: torch.Tensor, fy: torch.Tensor, field, t: float,
                   alpha: float) -> None:
        """A general force field, evaluated on the face sub-box that can feel it."""
        c, s = math.cos(alpha), math.sin(alpha)
        for comp, (xx, yy), out in ((0, self._xf, fx), (1, self._yf, fy)):
            sl = self._subbox(field, alpha, xx, yy)
            if sl is None:
                continue
            xl, yl = self.frame.to_lab(xx[sl], yy[sl], alpha)
            gx, gy = field.force(xl, yl, t)
            # lab -> body components
            part = (c * gx + s * gy) if comp == 0 else (-s * gx + c * gy)
            out[sl] += self.placement.tensor(part)

    def _subbox(self, field, alpha: float, xx: np.ndarray, yy: np.ndarray):
        """Index window of the face array that can feel ``field`` (its lab bbox, rotated)."""
        if not hasattr(field, "bbox"):
            return (slice(None), slice(None))
        x0, x1, y0, y1 = field.bbox()
        cx, cy = self.frame.to_body(np.array([x0, x0, x1, x1]), np.array([y0, y1, y0, y1]),
                                    alpha)
        xs, ys = xx[:, 0], yy[0, :]
        i0, i1 = np.searchsorted(xs, cx.min()), np.searchsorted(xs, cx.max(), side="right")
        j0, j1 = np.searchsorted(ys, cy.min()), np.searchsorted(ys, cy.max(), side="right")
        if i1 <= i0 or j1 <= j0:
            return None
        return (slice(i0, i1), slice(j0, j1))


def _per_plate_product(left: torch.Tensor, right: torch.Tensor, plate_of: np.ndarray,
                       batch: int) -> torch.Tensor:
    """Sum over each plate's rows of the rank-2 outer products left[r, k] x right[r, k]:
    the rows gathered side by side per plate (zero-padded), one batched matrix product.

    Rows come plate by plate, so a row's slot is its offset from its plate's first row.
    """
    counts = np.bincount(plate_of, minlength=batch)
    slot = np.arange(len(plate_of)) - (np.cumsum(counts) - counts)[plate_of]
    width = 2 * int(counts.max())
    u = left.new_zeros((batch, width, left.shape[-1]))
    v = right.new_zeros((batch, width, right.shape[-1]))
    pos = torch.as_tensor(plate_of, device=left.device)
    for k in (0, 1):
        col = torch.as_tensor(2 * slot + k, device=left.device)
        u[pos, col] = left[:, k]
        v[pos, col] = right[:, k]
    return u.transpose(1, 2) @ v
