"""Immersed-boundary projection solver for 2-D incompressible flow past a pitching body.

Vorticity-streamfunction form on a staggered grid with free-space (lattice Green's
function) boundaries, marched by the integrating-factor half-explicit Runge-Kutta
scheme A of Liska & Colonius (2016). The equations are solved in the frame of the body:

    d omega/dt + (u - u_frame) . grad omega = nu lap omega + curl(R f) + curl(F_gust),
    E u = u_frame(X)     (no slip at the body points X),

with omega the lab-frame vorticity written in body coordinates, u = u_psi + U_inf the
lab velocity in body components and u_frame = alpha_dot z x (x - x_pivot) the velocity
of the rotating frame. Because the body never moves on this grid, the Schur complements
of the constraint are built and pseudo-inverted once; a pitching plate costs the same as
a fixed one. Body forces (gusts) are defined in the inertial frame and rotated in.

Per time step: 3 free-space Poisson solves, 4 integrating-factor applications, 3
nonlinear terms and 3 small dense products with the precomputed constraint operator.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from gustctrl.flow.bodies import Body, plate
from gustctrl.flow.errors import SolverDivergedError, StabilityError
from gustctrl.flow.grid import PAPER_GRID, Grid
from gustctrl.flow.lgf import LGFPoisson
from gustctrl.flow.motion import FixedAngle, Motion
from gustctrl.flow.regularize import interpolation_matrix
from gustctrl.flow.sponge import OutflowSponge, SpongeApplier
from gustctrl.flow.state import FlowState
from gustctrl.flow.viscous import IntegratingFactor

__all__ = ["CFL_LIMIT", "SOLVER_REVISION", "FlowSolver", "StepOutput"]

# IF-HERK scheme A (Liska & Colonius 2016): explicit tableau and stage times.
_SQ3 = math.sqrt(3.0)
_A11 = 0.5
_A21, _A22 = _SQ3 / 3.0, (3.0 - _SQ3) / 3.0
_A31, _A32, _A33 = (3.0 + _SQ3) / 6.0, -_SQ3 / 3.0, (3.0 + _SQ3) / 6.0

#: Revision of what the solver computes, part of the key of every on-disk cache of its
#: results. 2: the force is the step's momentum transfer (all stages), not the last
#: stage's multiplier alone.
SOLVER_REVISION = 2

#: Largest free-stream Courant number U dt/dx accepted. The scheme's stability
#: polynomial is that of RK3 (imaginary-axis bound sqrt(3) on the local speed), and the
#: local speed near plate edges and in a pitching frame reaches ~3 U.
CFL_LIMIT = 0.5
# Local Courant number beyond which the solution is taken to have blown up.
_BLOWUP_CFL = 20.0


@dataclass(frozen=True)
class StepOutput:
    """Body loads at the current time, inertial frame (coefficients use 0.5 rho U^2 c)."""

    t: float
    cl: float
    cd: float
    alpha: float
    alpha_dot: float
    circulation: float


def _node_window(grid: Grid, nodes: np.ndarray, pad: int) -> tuple[slice, slice]:
    """Bounding box of flat node indices, widened by ``pad`` and clipped to the grid."""
    rows, cols = np.unravel_index(np.unique(nodes), grid.node_shape)
    n0, n1 = grid.node_shape
    return (slice(max(rows.min() - pad, 0), min(rows.max() + pad + 1, n0)),
            slice(max(cols.min() - pad, 0), min(cols.max() + pad + 1, n1)))


def _window_shape(window: tuple[slice, slice]) -> tuple[int, int]:
    return tuple(w.stop - w.start for w in window)


def _window_indices(grid: Grid, window: tuple[slice, slice]) -> np.ndarray:
    """Flat (C-order) indices of the nodes in a window."""
    rows = np.arange(window[0].start, window[0].stop)
    cols = np.arange(window[1].start, window[1].stop)
    return (rows[:, None] * grid.node_shape[1] + cols[None, :]).ravel()


class FlowSolver:
    """Viscous flow past one rigid body, in the body-fixed frame.

    Parameters
    ----------
    grid : Grid
        Body-frame grid (default: the paper's box, dx = 0.015).
    body : Body, "plate" or None
        Surface points (default: a unit-chord flat plate, mid-chord at the origin, with
        points spaced 1.4 dx); None for unbounded flow with no body.
    Re : float
        Reynolds number U c / nu.
    dt : float
        Time step; refused if U dt / dx exceeds `CFL_LIMIT`.
    motion : Motion
        Pitch kinematics (default: fixed at alpha = 0).
    pivot : float
        Pivot position on the body x-axis (distance d from mid-chord, positive downstream).
    forcing : sequence of force fields, optional
        Objects with ``force(x, y, t) -> (fx, fy)`` in lab coordinates, ``active(t)`` and
        optionally ``bbox()``, e.g. `gustctrl.gusts.Gust` or a `GustSequence`.
    freestream : float
        Free-stream speed U along the lab x-axis.
    kernel : str
        Regularised delta function: "roma3" (default; its smaller support keeps the
        plate's effective chord within ~1 dx of the true one, see docs/validation.md)
        or "yang3" (the smoothed 3-point kernel of ViscousFlow.jl).
    cfl_limit : float
        Override of the Courant-number limit (for experiments).
    sponge : OutflowSponge, optional
        Damping band along the downstream edge for long-running wakes (off by default;
        the circulation it removes accumulates in ``removed_circulation``).
    """

    def __init__(
        self,
        grid: Grid = PAPER_GRID,
        body: Body | str | None = "plate",
        Re: float = 200.0,
        dt: float = 0.006,
        motion: Motion | None = None,
        pivot: float = 0.0,
        forcing: Sequence | None = None,
        freestream: float = 1.0,
        kernel: str = "roma3",
        cfl_limit: float = CFL_LIMIT,
        use_cache: bool = True,
        sponge: OutflowSponge | None = None,
    ):
        if not (math.isfinite(Re) and Re > 0):
            raise ValueError(f"Re must be a positive number, got {Re!r}")
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number, got {dt!r}")
        if not (math.isfinite(freestream) and freestream >= 0):
            raise ValueError(f"freestream must be a non-negative number, got {freestream!r}")
        cfl = freestream * dt / grid.dx
        if cfl > cfl_limit:
            raise StabilityError(
                f"dt = {dt} gives a Courant number U dt/dx = {cfl:.3g} above the limit "
                f"{cfl_limit} of the IF-HERK scheme on this grid (dx = {grid.dx}); use "
                f"dt <= {cfl_limit * grid.dx / max(freestream, 1e-300):.4g}"
            )
        self.grid = grid
        self.body = plate(dx=grid.dx) if isinstance(body, str) and body == "plate" else body
        if self.body is not None and not isinstance(self.body, Body):
            raise TypeError(f"body must be a Body, 'plate' or None, got {body!r}")
        self.Re, self.nu, self.dt = float(Re), 1.0 / float(Re), float(dt)
        self.motion = motion if motion is not None else FixedAngle(0.0)
        self.pivot = float(pivot)
        self.freestream = float(freestream)
        self.kernel = kernel
        self.forcing = _flatten_forcing(forcing)
        if sponge is not None and not isinstance(sponge, OutflowSponge):
            raise TypeError(f"sponge must be an OutflowSponge or None, got {sponge!r}")
        self.sponge = sponge
        self._sponge = (
            None if sponge is None else SpongeApplier(sponge, grid, self.u_ref, self.dt)
        )
        self.removed_circulation = 0.0
        self._build_operators(use_cache)
        self.t = 0.0
        self.step_count = 0
        self.omega = np.zeros(grid.node_shape)
        self.psi = np.zeros(grid.node_shape)
        self.f = np.zeros(2 * self.n_points)

    @property
    def u_ref(self) -> float:
        """Reference speed of the force coefficients (the free stream, or 1 without one)."""
        return self.freestream if self.freestream > 0 else 1.0

    @property
    def n_points(self) -> int:
        return 0 if self.body is None else self.body.n

    # -- set-up -------------------------------------------------------------------------
    def _build_operators(self, use_cache: bool) -> None:
        g = self.grid
        self.poisson = LGFPoisson(g, use_cache=use_cache)
        self.half_if = IntegratingFactor(g, 0.5 * self.nu * self.dt)
        self._y_xf = g.y_cells[None, :]
        self._x_yf = g.x_cells[:, None]
        self._xf = g.xface_coords()
        self._yf = g.yface_coords()
        if self.body is None:
            return
        nb = self.body.n
        interp = interpolation_matrix(g, self.body.points, self.kernel)
        vel = g.velocity_matrix()
        interior = np.zeros(g.node_shape, dtype=bool)
        interior[1:-1, 1:-1] = True
        mask = sp.diags(interior.ravel().astype(float))
        ec = (interp @ vel @ mask).tocsr()  # body velocity from node streamfunction
        ds2 = np.concatenate([self.body.ds, self.body.ds])
        reg = (interp.T @ sp.diags(ds2 / g.dx**2)).tocsr()  # R = E^T diag(ds)/dx^2
        cr = (mask @ vel.T @ reg).tocsr()  # curl of the regularised point forces
        # Everything below lives on small windows around the body: dense (points x
        # nodes) arrays over the whole grid would take tens of GB on fine grids.
        # The half-step integrating factor spreads C R f by its kernel's support, so a
        # window padded by more than that holds H C R f exactly.
        pad = self.half_if.support + 1
        spread = _node_window(g, cr.nonzero()[0], pad)
        cr_spread = cr[_window_indices(g, spread)].toarray().T.reshape(
            (2 * nb, *_window_shape(spread)))
        hcr_spread = self.half_if.apply(cr_spread)
        nz = np.nonzero(np.abs(hcr_spread).sum(axis=0))
        cw = tuple(slice(w.start + k.min(), w.start + k.max() + 1) for w, k in zip(
            spread, nz, strict=True))
        self._corr_win = cw  # the nodes the constraint correction touches
        local = tuple(slice(c.start - w.start, c.stop - w.start)
                      for c, w in zip(cw, spread, strict=True))
        self._hcr_win = np.ascontiguousarray(hcr_spread[(slice(None), *local)])
        self._cr_win = np.ascontiguousarray(cr_spread[(slice(None), *local)])
        # B2 = E C L^-1 on the correction window: rows from Poisson solves of the
        # (symmetric) LGF, in chunks sized to keep the padded transforms near 64 MB
        cw_idx = _window_indices(g, cw)
        b2 = np.empty((2 * nb, len(cw_idx)))
        ect = ec.T.tocsc()
        chunk = int(np.clip(2**26 // (16 * self.poisson.m0 * self.poisson.m1), 1, 32))
        for start in range(0, 2 * nb, chunk):
            cols = ect[:, start : start + chunk].toarray().T.reshape((-1, *g.node_shape))
            b2[start : start + chunk] = self.poisson.solve(cols).reshape(len(cols), -1)[
                :, cw_idx]
        b2 *= interior.ravel()[cw_idx][None, :]
        s_half = b2 @ self._hcr_win.reshape(2 * nb, -1).T
        s_zero = b2 @ self._cr_win.reshape(2 * nb, -1).T
        # the nodes the body velocity reads (for E C psi)
        self._read_win = rw = _node_window(g, ec.indices, 0)
        self._ec_win = ec[:, _window_indices(g, rw)].tocsr()
        self._ec = ec
        self._psi_window = self.poisson.window_inverse(*rw)
        self._corr_forward = self.poisson.window_forward(*self._corr_win)
        self.schur_cond = float(np.linalg.cond(s_half))
        self.s_half_inv = np.linalg.pinv(s_half, rcond=1e-12)
        self.s_zero_inv = np.linalg.pinv(s_zero, rcond=1e-12)
        self.interp = interp
        # filter for smooth tractions (Goza et al. 2016): f~ = W f / W 1, W = E E^T
        w = (interp @ interp.T).toarray()
        self._traction_filter = w / w.sum(axis=1, keepdims=True)

    # -- kinematics helpers -------------------------------------------------------------
    def _freestream_body(self, alpha: float) -> tuple[float, float]:
        """Lab free stream (U, 0) in body components."""
        return self.freestream * math.cos(alpha), -self.freestream * math.sin(alpha)

    def to_lab(self, x: np.ndarray, y: np.ndarray, alpha: float | None = None):
        """Lab coordinates of body-frame points (the pivot is fixed in both frames)."""
        a = self.motion(self.t)[0] if alpha is None else alpha
        c, s = math.cos(a), math.sin(a)
        dxp = x - self.pivot
        return self.pivot + c * dxp - s * y, s * dxp + c * y

    def to_body(self, x: np.ndarray, y: np.ndarray, alpha: float):
        c, s = math.cos(alpha), math.sin(alpha)
        dxp = x - self.pivot
        return self.pivot + c * dxp + s * y, -s * dxp + c * y

    def _constraint_rhs(self, t: float) -> np.ndarray:
        """u_frame(X) - U_inf at the body points (what E u_psi must equal)."""
        alpha, alpha_dot, _ = self.motion(t)
        ub, vb = self._freestream_body(alpha)
        pts = self.body.points
        return np.concatenate(
            [
                -alpha_dot * pts[:, 1] - ub,
                alpha_dot * (pts[:, 0] - self.pivot) - vb,
            ]
        )

    # -- right-hand side ----------------------------------------------------------------
    def _forcing_curl(self, t: float, alpha: float) -> np.ndarray | None:
        active = [f for f in self.forcing if f.active(t)]
        if not active:
            return None
        g = self.grid
        fx = np.zeros(g.xface_shape)
        fy = np.zeros(g.yface_shape)
        c, s = math.cos(alpha), math.sin(alpha)
        for field in active:
            for comp, (xx, yy), out in ((0, self._xf, fx), (1, self._yf, fy)):
                sl = self._subbox(field, alpha, xx, yy)
                if sl is None:
                    continue
                xl, yl = self.to_lab(xx[sl], yy[sl], alpha)
                gx, gy = field.force(xl, yl, t)
                # lab -> body components
                out[sl] += (c * gx + s * gy) if comp == 0 else (-s * gx + c * gy)
        return g.curl(fx, fy)

    def _subbox(self, field, alpha: float, xx: np.ndarray, yy: np.ndarray):
        """Index window of the face array that can feel ``field`` (its lab bbox, rotated)."""
        if not hasattr(field, "bbox"):
            return (slice(None), slice(None))
        x0, x1, y0, y1 = field.bbox()
        cx, cy = self.to_body(np.array([x0, x0, x1, x1]), np.array([y0, y1, y0, y1]), alpha)
        xs, ys = xx[:, 0], yy[0, :]
        i0, i1 = np.searchsorted(xs, cx.min()), np.searchsorted(xs, cx.max(), side="right")
        j0, j1 = np.searchsorted(ys, cy.min()), np.searchsorted(ys, cy.max(), side="right")
        if i1 <= i0 or j1 <= j0:
            return None
        return (slice(i0, i1), slice(j0, j1))

    def _rates(self, omega: np.ndarray, psi: np.ndarray, t: float, check: bool = False):
        """Explicit right-hand side: advection by the relative velocity plus body forcing."""
        alpha, alpha_dot, _ = self.motion(t)
        ub, vb = self._freestream_body(alpha)
        u, v = self.grid.velocity(psi)
        u += ub + alpha_dot * self._y_xf
        v += vb - alpha_dot * (self._x_yf - self.pivot)
        if check:
            self._check_speed(u, v, t)
        rate = self.grid.lamb_curl(omega, u, v)
        src = self._forcing_curl(t, alpha)
        if src is not None:
            rate += src
        return rate

    def _check_speed(self, u: np.ndarray, v: np.ndarray, t: float) -> None:
        speed = max(float(np.max(np.abs(u))), float(np.max(np.abs(v))))
        if not (speed * self.dt / self.grid.dx < _BLOWUP_CFL):
            raise SolverDivergedError(
                self.step_count + 1,
                t,
                f"local Courant number {speed * self.dt / self.grid.dx:.3g} "
                f"(max speed {speed:.3g})",
            )

    # -- time marching --------------------------------------------------------------------
    def step(self, n: int = 1) -> StepOutput:
        """Advance ``n`` time steps; returns the loads at the new time."""
        for _ in range(n):
            self._step_once()
        return self.output()

    def _step_once(self) -> None:
        if self.body is None:
            return self._step_unconstrained()
        dt, t, h = self.dt, self.t, self.half_if.apply
        cw = self._corr_win
        y = self.omega
        n0 = self._rates(y, self.psi, t, check=True)
        p = h(y)
        q = h(n0)
        y1 = p + (dt * _A11) * q
        z1, corr1, psi1 = self._project(y1, t + 0.5 * dt, self.s_half_inv, self._hcr_win)
        k1 = q
        k1[cw] += corr1 * (1.0 / (dt * _A11))
        n1 = self._rates(y1, psi1, t + 0.5 * dt)
        y2 = h(p + (dt * _A21) * k1 + (dt * _A22) * n1)
        z2, _, psi2 = self._project(y2, t + dt, self.s_half_inv, self._hcr_win)
        n2 = self._rates(y2, psi2, t + dt)
        k2 = n1
        k2[cw] += np.tensordot(z2, self._cr_win, axes=1) * (1.0 / (dt * _A22))
        y3 = h(p + (dt * _A31) * k1 + (dt * _A32) * k2)
        y3 += (dt * _A33) * n2
        self._damp(y3)
        z3, _, psi3 = self._project(y3, t + dt, self.s_zero_inv, self._cr_win)
        f = self._step_force(z1, z2, z3, t)
        if not (np.isfinite(f).all() and np.isfinite(y3.sum())):
            raise SolverDivergedError(self.step_count + 1, t + dt, "non-finite vorticity or force")
        self.omega, self.psi, self.f = y3, psi3, f
        self.t = t + dt
        self.step_count += 1

    def _step_force(self, z1: np.ndarray, z2: np.ndarray, z3: np.ndarray,
                    t: float) -> np.ndarray:
        """Constraint force of the step just taken (body components at its end).

        Each stage's multiplier enters the new vorticity with its weight in the last row
        of the tableau, and the integrating factor conserves the vorticity impulse, so
        this combination is exactly the momentum the step gave the fluid: the force is
        minus the rate of change of the impulse (tested). The last stage's multiplier on
        its own is short of it by roughly O((nu dt/dx^2)^2), 1.6 % at nu dt/dx^2 = 0.27
        (benchmarks/force_balance.py), an error that grows under refinement at fixed dt/dx.
        """
        z1 = self._stage1_in_end_frame(z1, t)
        return ((_A31 / _A11) * z1 + (_A32 / _A22) * z2 + z3) * (1.0 / self.dt)

    def _stage1_in_end_frame(self, z1: np.ndarray, t: float) -> np.ndarray:
        """Stage 1 acted in the body frame of half a step earlier; its components in
        the frame at the end of the step."""
        a1, a3 = self.motion(t + 0.5 * self.dt)[0], self.motion(t + self.dt)[0]
        if a1 == a3:
            return z1
        c, s = math.cos(a1 - a3), math.sin(a1 - a3)
        nb = self.body.n
        return np.concatenate([c * z1[:nb] - s * z1[nb:], s * z1[:nb] + c * z1[nb:]])

    def _damp(self, y: np.ndarray) -> None:
        # before the last projection, so the step still ends with exact no slip
        if self._sponge is not None:
            self.removed_circulation += self._sponge.apply(y)

    def _project(self, y: np.ndarray, t: float, s_inv: np.ndarray, corr_op: np.ndarray):
        """Enforce no slip on the candidate ``y`` (in place); return (z, correction, psi).

        One forward transform serves twice: its partial inverse at the body gives the
        slip of ``y``, and after adding the (windowed) transform of the correction its
        full inverse is the streamfunction of the corrected field.
        """
        psi_hat = self.poisson.forward(y)
        slip = self._ec_win @ self._psi_window(psi_hat).ravel()
        z = s_inv @ (self._constraint_rhs(t) - slip)
        corr = np.tensordot(z, corr_op, axes=1)
        y[self._corr_win] += corr
        psi_hat += self._corr_forward(corr)
        return z, corr, self.poisson.inverse(psi_hat)

    def slip(self) -> np.ndarray:
        """E u - u_body at the body points now ([u..., v...]); zero to round-off."""
        return self._ec @ self.psi.ravel() - self._constraint_rhs(self.t)

    def _step_unconstrained(self) -> None:
        """The same scheme with no body (no constraint force)."""
        dt, t, h = self.dt, self.t, self.half_if.apply
        y = self.omega
        p = h(y)
        k1 = h(self._rates(y, self.psi, t, check=True))
        y1 = p + (dt * _A11) * k1
        n1 = self._rates(y1, self.poisson.solve(y1), t + 0.5 * dt)
        y2 = h(p + (dt * _A21) * k1 + (dt * _A22) * n1)
        n2 = self._rates(y2, self.poisson.solve(y2), t + dt)
        y3 = h(p + (dt * _A31) * k1 + (dt * _A32) * n1) + (dt * _A33) * n2
        self._damp(y3)
        if not np.isfinite(y3.sum()):
            raise SolverDivergedError(self.step_count + 1, t + dt, "non-finite vorticity")
        self.omega, self.psi = y3, self.poisson.solve(y3)
        self.t = t + dt
        self.step_count += 1

    def set_vorticity(self, omega: np.ndarray, t: float | None = None) -> None:
        """Replace the vorticity (body-frame nodes; boundary nodes are zeroed)."""
        omega = np.array(omega, dtype=float)
        if omega.shape != self.grid.node_shape:
            raise ValueError(f"omega must have shape {self.grid.node_shape}, got {omega.shape}")
        if not np.isfinite(omega).all():
            raise ValueError("omega must be finite")
        omega[0, :] = omega[-1, :] = 0.0
        omega[:, 0] = omega[:, -1] = 0.0
        self.omega = omega
        self.psi = self.poisson.solve(omega)
        if t is not None:
            self.t = float(t)

    # -- outputs --------------------------------------------------------------------------
    def body_force(self) -> np.ndarray:
        """Force on the body (per unit span), lab components (Fx, Fy): the momentum the
        last step gave the fluid, per unit time (equal to minus the rate of change of the
        vorticity impulse; see `_step_force`)."""
        if self.body is None:
            return np.zeros(2)
        nb = self.body.n
        fb = -np.array([self.f[:nb] @ self.body.ds, self.f[nb:] @ self.body.ds])
        alpha = self.motion(self.t)[0]
        c, s = math.cos(alpha), math.sin(alpha)
        return np.array([c * fb[0] - s * fb[1], s * fb[0] + c * fb[1]])

    def output(self) -> StepOutput:
        fx, fy = self.body_force()
        q = 0.5 * self.u_ref**2
        alpha, alpha_dot, _ = self.motion(self.t)
        return StepOutput(self.t, fy / q, fx / q, alpha, alpha_dot, self.circulation())

    def traction(self, filtered: bool = True, frame: str = "lab") -> np.ndarray:
        """Traction jump on the body at its points, (N, 2): force per length by the fluid
        (point by point the same stage combination as `body_force`)."""
        nb = self.body.n
        t = -np.column_stack([self.f[:nb], self.f[nb:]])
        if filtered:
            t = self._traction_filter[:nb, :nb] @ t
        if frame == "body":
            return t
        alpha = self.motion(self.t)[0]
        c, s = math.cos(alpha), math.sin(alpha)
        return np.column_stack([c * t[:, 0] - s * t[:, 1], s * t[:, 0] + c * t[:, 1]])

    def pressure_jump(self, x: np.ndarray | None = None, filtered: bool = True) -> np.ndarray:
        """C_dp = (p_lower - p_upper)/(0.5 rho U^2) on a plate, at chord positions ``x``.

        ``x`` is measured from mid-chord along the plate (default: the body points).
        Values between points are interpolated linearly; the normal is the plate's +y.
        """
        if self.body is None or self.body.kind != "plate":
            raise ValueError("pressure_jump is defined for a plate body")
        tb = self.traction(filtered=filtered, frame="body")
        cdp = tb[:, 1] / (0.5 * self.u_ref**2)
        xs = self.body.points[:, 0]
        if x is None:
            return cdp
        x = np.asarray(x, dtype=float)
        half = 0.5 * self.body.params["chord"]
        if np.any(np.abs(x) > half):
            raise ValueError(f"sensor positions must lie on the plate, |x| <= {half}")
        return np.interp(x, xs, cdp)

    def circulation(self) -> float:
        """Total circulation on the grid (wake plus the bound vortex sheet)."""
        return float(self.omega.sum() * self.grid.dx**2)

    def velocity(self, frame: str = "lab") -> tuple[np.ndarray, np.ndarray]:
        """Face velocities. ``lab``: lab velocity in lab components interpolated to nodes."""
        alpha = self.motion(self.t)[0]
        u, v = self.grid.velocity(self.psi)
        ub, vb = self._freestream_body(alpha)
        u = u + ub
        v = v + vb
        if frame == "body-faces":
            return u, v
        un = np.zeros(self.grid.node_shape)
        vn = np.zeros(self.grid.node_shape)
        un[:, 1:-1] = 0.5 * (u[:, 1:] + u[:, :-1])
        un[:, 0], un[:, -1] = u[:, 0], u[:, -1]
        vn[1:-1, :] = 0.5 * (v[1:, :] + v[:-1, :])
        vn[0, :], vn[-1, :] = v[0, :], v[-1, :]
        if frame == "body":
            return un, vn
        c, s = math.cos(alpha), math.sin(alpha)
        return c * un - s * vn, s * un + c * vn

    def node_coords_lab(self) -> tuple[np.ndarray, np.ndarray]:
        """Lab coordinates of the (rotated) grid nodes at the current angle."""
        x, y = self.grid.node_coords()
        return self.to_lab(x, y)

    # -- state ----------------------------------------------------------------------------
    def get_state(self) -> FlowState:
        return FlowState(
            omega=self.omega.copy(),
            t=self.t,
            step=self.step_count,
            f=self.f.copy(),
            motion=self.motion.get_state(),
            meta={**self.describe(), "removed_circulation": self.removed_circulation},
            psi=self.psi.copy(),
        )

    def set_state(self, state: FlowState, check: bool = True) -> None:
        if state.omega.shape != self.grid.node_shape:
            raise ValueError(
                f"state vorticity has shape {state.omega.shape}, grid needs {self.grid.node_shape}"
            )
        if check:
            mine = self.describe()
            check_description(state.meta, {k: mine[k] for k in STATE_KEYS})
        self.omega = state.omega.copy()
        self.f = state.f.copy()
        self.t, self.step_count = float(state.t), int(state.step)
        self.removed_circulation = float(state.meta.get("removed_circulation", 0.0))
        if state.motion.get("type") == self.motion.get_state().get("type"):
            self.motion.set_state(state.motion)
        if state.psi is not None and state.psi.shape == self.grid.node_shape:
            self.psi = state.psi.copy()
        else:
            self.psi = self.poisson.solve(self.omega)

    def describe(self) -> dict:
        return {
            "grid": self.grid.to_dict(),
            "Re": self.Re,
            "dt": self.dt,
            "body": None if self.body is None else self.body.to_dict(),
            "pivot": self.pivot,
            "freestream": self.freestream,
            "kernel": self.kernel,
            "sponge": None if self.sponge is None else self.sponge.to_dict(),
        }


# the parts of `FlowSolver.describe` a stored flow state must share with the solver that
# takes it up (freestream and kernel may differ: the state is the vorticity)
STATE_KEYS = ("grid", "Re", "dt", "body", "pivot", "sponge")


def check_description(saved: dict, expected: dict) -> None:
    """Refuse a flow state whose description ``saved`` differs from ``expected`` in any
    key of ``expected`` that it records (files older than a key pass on it)."""
    for key, value in expected.items():
        if key in saved and saved[key] != value:
            raise ValueError(f"state was saved with {key} = {saved[key]}, solver has {value}")


def _flatten_forcing(forcing) -> list:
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
