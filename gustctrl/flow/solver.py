"""Immersed-boundary projection solver for 2-D incompressible flow past pitching bodies.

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

In the body frame every plate of a set has the same grid, body points, Schur complements,
integrating factor and lattice Green's function, so `BatchedFlowSolver` advances B plates
at once, each with its own pitch kinematics, forcing, time and state: the batch is the
leading axis of every field and each IF-HERK stage's constraint solve is one matrix
product over a (B, 2n) right-hand side. The fields are torch tensors in float64 (the
reference) or float32, on the CPU or a CUDA device; the multipliers of the small,
ill-conditioned constraint solve stay in float64 in either precision. `FlowSolver` is
the single plate, the B = 1 case, in float64 on the CPU by default, with numpy-facing
accessors.

Per time step: 3 free-space Poisson solves, 4 integrating-factor applications, 3
nonlinear terms and 3 small dense products with the precomputed constraint operator.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import torch

from gustctrl.flow.bodies import Body, plate
from gustctrl.flow.errors import SolverDivergedError, StabilityError
from gustctrl.flow.grid import PAPER_GRID, Grid, cache_blocks
from gustctrl.flow.lgf import LGFPoisson
from gustctrl.flow.motion import FixedAngle, Motion
from gustctrl.flow.regularize import interpolation_matrix
from gustctrl.flow.sponge import OutflowSponge, SpongeApplier
from gustctrl.flow.state import FlowState
from gustctrl.flow.viscous import IntegratingFactor

__all__ = ["CFL_LIMIT", "DTYPES", "SOLVER_REVISION", "BatchedFlowSolver", "FlowSolver",
           "StepOutput", "default_dtype", "precision", "resolve_device", "resolve_dtype"]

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

#: Field precisions by name.
DTYPES = {"float64": torch.float64, "float32": torch.float32}
# Largest streamfunction table of the constraint correction kept (float64 bytes).
_PSI_TABLE_BYTES = 64 * 2**20
_PSI_TABLE_MIN_BATCH = 6
# Cut-off of the integrating-factor kernel: below the round-off of each precision.
_IF_TOL = {torch.float64: 1e-14, torch.float32: 1e-7}


_DEFAULTS: dict[str, str | torch.dtype | torch.device] = {"dtype": "float64", "device": "cpu"}


class precision:
    """Within the block, solvers built without ``dtype``/``device`` use these.

    For running code that builds its own solvers in another precision, e.g. the
    validation cases in float32 (``gustctrl validate --dtype float32``)::

        with precision("float32"):
            rows = run_cases(["plate"])
    """

    def __init__(self, dtype: str | torch.dtype = "float64",
                 device: str | torch.device = "cpu") -> None:
        resolve_dtype(dtype)
        resolve_device(device)
        self._new = {"dtype": dtype, "device": device}

    def __enter__(self) -> precision:
        self._old = dict(_DEFAULTS)
        _DEFAULTS.update(self._new)
        return self

    def __exit__(self, *exc) -> None:
        _DEFAULTS.update(self._old)


def default_dtype() -> torch.dtype:
    """The precision solvers built now get without a ``dtype`` (see `precision`)."""
    return resolve_dtype(_DEFAULTS["dtype"])


def resolve_dtype(dtype: str | torch.dtype) -> torch.dtype:
    """A field precision from its name ("float64", "float32") or a torch dtype."""
    if isinstance(dtype, torch.dtype) and dtype in DTYPES.values():
        return dtype
    if isinstance(dtype, str) and dtype in DTYPES:
        return DTYPES[dtype]
    raise ValueError(f"dtype must be one of {sorted(DTYPES)}, got {dtype!r}")


def resolve_device(device: str | torch.device) -> torch.device:
    """A torch device from "cpu", "cuda" or "cuda:N"; CUDA only where torch sees one."""
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError):
        raise ValueError(f"device must be 'cpu', 'cuda' or 'cuda:N', got {device!r}") from None
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"device {device!r} was asked for, but torch sees no CUDA device "
                             "(use device='cpu')")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise ValueError(f"device {device!r}: only {torch.cuda.device_count()} CUDA "
                             "device(s) present")
    elif dev.type != "cpu":
        raise ValueError(f"device must be 'cpu', 'cuda' or 'cuda:N', got {device!r}")
    return dev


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


class BatchedFlowSolver:
    """Viscous flow past B copies of one rigid body, each in its own body-fixed frame.

    Every plate shares the grid, the body and the precomputed operators; each has its
    own pitch motion, forcing, time, step count and flow. `step` advances all of them;
    a plate whose flow blows up is frozen at its last good step and reported in
    `diverged` (by index) while the others go on.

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
    batch : int
        Number of plates B.
    motions : sequence of Motion, optional
        Pitch kinematics of each plate (default: all fixed at alpha = 0).
    pivot : float
        Pivot position on the body x-axis (distance d from mid-chord, positive downstream).
    forcings : sequence of sequences of force fields, optional
        Per plate, objects with ``force(x, y, t) -> (fx, fy)`` in lab coordinates,
        ``active(t)`` and optionally ``bbox()``, e.g. `gustctrl.gusts.Gust` or a
        `GustSequence`. Fields with a ``gaussian(t)`` method (isotropic Gaussians such
        as the paper's gusts) are evaluated for the whole batch at once.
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
        the circulation it removes accumulates per plate in ``removed``).
    dtype : "float64" or "float32", optional
        Precision of the fields (the constraint multipliers stay in float64); default
        float64, or what an enclosing `precision` block sets.
    device : "cpu", "cuda" or "cuda:N", optional
        Where the fields live; CUDA only when asked for and present (default the CPU, or
        what an enclosing `precision` block sets).

    Attributes
    ----------
    force_definition : {"step", "last-stage"}
        What `step` reports as the force on the body: ``"step"`` (the default, solver
        revision 2), the momentum the whole step gave the fluid; ``"last-stage"``
        (revision 1), the last stage's multiplier alone. The flow does not depend on it;
        the older definition is kept to measure the difference
        (benchmarks/force_balance.py).
    """

    force_definition: str = "step"

    def __init__(
        self,
        grid: Grid = PAPER_GRID,
        body: Body | str | None = "plate",
        Re: float = 200.0,
        dt: float = 0.006,
        batch: int = 1,
        motions: Sequence[Motion] | None = None,
        pivot: float = 0.0,
        forcings: Sequence[Sequence] | None = None,
        freestream: float = 1.0,
        kernel: str = "roma3",
        cfl_limit: float = CFL_LIMIT,
        use_cache: bool = True,
        sponge: OutflowSponge | None = None,
        dtype: str | torch.dtype | None = None,
        device: str | torch.device | None = None,
    ):
        if not (math.isfinite(Re) and Re > 0):
            raise ValueError(f"Re must be a positive number, got {Re!r}")
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number, got {dt!r}")
        if not (math.isfinite(freestream) and freestream >= 0):
            raise ValueError(f"freestream must be a non-negative number, got {freestream!r}")
        if isinstance(batch, bool) or not isinstance(batch, int | np.integer) or batch < 1:
            raise ValueError(f"batch must be a positive integer, got {batch!r}")
        cfl = freestream * dt / grid.dx
        if cfl > cfl_limit:
            raise StabilityError(
                f"dt = {dt} gives a Courant number U dt/dx = {cfl:.3g} above the limit "
                f"{cfl_limit} of the IF-HERK scheme on this grid (dx = {grid.dx}); use "
                f"dt <= {cfl_limit * grid.dx / max(freestream, 1e-300):.4g}"
            )
        self.grid = grid
        self.batch = int(batch)
        self.dtype = resolve_dtype(_DEFAULTS["dtype"] if dtype is None else dtype)
        self.device = resolve_device(_DEFAULTS["device"] if device is None else device)
        self.body = plate(dx=grid.dx) if isinstance(body, str) and body == "plate" else body
        if self.body is not None and not isinstance(self.body, Body):
            raise TypeError(f"body must be a Body, 'plate' or None, got {body!r}")
        self.Re, self.nu, self.dt = float(Re), 1.0 / float(Re), float(dt)
        if motions is None:
            motions = [FixedAngle(0.0) for _ in range(self.batch)]
        self.motions = list(motions)
        if forcings is None:
            forcings = [None] * self.batch
        self.forcings = [_flatten_forcing(f) for f in forcings]
        if len(self.motions) != self.batch or len(self.forcings) != self.batch:
            raise ValueError(f"give one motion and one forcing list per plate ({self.batch}), "
                             f"got {len(self.motions)} and {len(self.forcings)}")
        self.pivot = float(pivot)
        self.freestream = float(freestream)
        self.kernel = kernel
        if sponge is not None and not isinstance(sponge, OutflowSponge):
            raise TypeError(f"sponge must be an OutflowSponge or None, got {sponge!r}")
        self.sponge = sponge
        self._sponge = None if sponge is None else SpongeApplier(
            sponge, grid, self.u_ref, self.dt, self.dtype, self.device)
        self._build_operators(use_cache)
        b, shape = self.batch, grid.node_shape
        self.times = np.zeros(b)
        self.step_counts = np.zeros(b, dtype=np.int64)
        self.removed = np.zeros(b)
        #: Plates whose flow blew up, by index: the error (time, step, reason). Such a
        #: plate is not advanced until its slot is given a new state.
        self.diverged: dict[int, SolverDivergedError] = {}
        self._active = np.ones(self.batch, dtype=bool)
        self._omega = torch.zeros((b, *shape), dtype=self.dtype, device=self.device)
        # psi is held relative to a reference flow (`set_reference`; none by default)
        self._psi = torch.zeros_like(self._omega)
        self._ref = None
        self._f = torch.zeros((b, 2 * self.n_points), dtype=torch.float64, device=self.device)

    @property
    def u_ref(self) -> float:
        """Reference speed of the force coefficients (the free stream, or 1 without one)."""
        return self.freestream if self.freestream > 0 else 1.0

    @property
    def n_points(self) -> int:
        return 0 if self.body is None else self.body.n

    def _tensor(self, x, dtype: torch.dtype | None = None) -> torch.Tensor:
        return torch.as_tensor(np.asarray(x), dtype=dtype or self.dtype, device=self.device)

    # -- set-up -------------------------------------------------------------------------
    def _build_operators(self, use_cache: bool) -> None:
        # Operators are built in float64 on the CPU and then cast: the Schur complements
        # need the reference precision whatever the fields are marched in.
        g = self.grid
        setup_poisson = LGFPoisson(g, use_cache=use_cache)
        on_cpu64 = self.dtype == torch.float64 and self.device.type == "cpu"
        self.poisson = setup_poisson if on_cpu64 else setup_poisson.astype(self.dtype,
                                                                            self.device)
        setup_if = IntegratingFactor(g, 0.5 * self.nu * self.dt)
        self.half_if = (setup_if if self.dtype == torch.float64 else
                        IntegratingFactor(g, 0.5 * self.nu * self.dt, tol=_IF_TOL[self.dtype]))
        self._y_xf = self._tensor(g.y_cells[None, :])
        self._x_yf = self._tensor(g.x_cells[:, None] - self.pivot)
        self._xf = g.xface_coords()
        self._yf = g.yface_coords()
        # face coordinates, 1-D, for the separable (batched) Gaussian forcing
        self._face_axes = {
            "x": (self._tensor(g.x_nodes, torch.float64), self._tensor(g.y_cells, torch.float64)),
            "y": (self._tensor(g.x_cells, torch.float64), self._tensor(g.y_nodes, torch.float64)),
        }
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
        pad = setup_if.support + 1
        spread = _node_window(g, cr.nonzero()[0], pad)
        cr_spread = cr[_window_indices(g, spread)].toarray().T.reshape(
            (2 * nb, *_window_shape(spread)))
        hcr_spread = setup_if.apply(cr_spread)
        nz = np.nonzero(np.abs(hcr_spread).sum(axis=0))
        cw = tuple(slice(w.start + k.min(), w.start + k.max() + 1) for w, k in zip(
            spread, nz, strict=True))
        self._corr_win = cw  # the nodes the constraint correction touches
        self._corr_shape = _window_shape(cw)
        local = tuple(slice(c.start - w.start, c.stop - w.start)
                      for c, w in zip(cw, spread, strict=True))
        hcr_win = hcr_spread[(slice(None), *local)].reshape(2 * nb, -1)
        cr_win = cr_spread[(slice(None), *local)].reshape(2 * nb, -1)
        self._hcr = self._tensor(hcr_win)
        self._cr = self._tensor(cr_win)
        # B2 = E C L^-1 on the correction window: rows from Poisson solves of the
        # (symmetric) LGF, in chunks sized to keep the padded transforms near 64 MB
        cw_idx = _window_indices(g, cw)
        b2 = np.empty((2 * nb, len(cw_idx)))
        ect = ec.T.tocsc()
        chunk = int(np.clip(2**26 // (16 * setup_poisson.m0 * setup_poisson.m1), 1, 32))
        for start in range(0, 2 * nb, chunk):
            cols = ect[:, start : start + chunk].toarray().T.reshape((-1, *g.node_shape))
            b2[start : start + chunk] = setup_poisson.solve(cols).reshape(len(cols), -1)[
                :, cw_idx]
        b2 *= interior.ravel()[cw_idx][None, :]
        s_half = b2 @ hcr_win.T
        s_zero = b2 @ cr_win.T
        # the nodes the body velocity reads (for E C psi)
        self._read_win = rw = _node_window(g, ec.indices, 0)
        self._ec_win_t = self._tensor(ec[:, _window_indices(g, rw)].toarray().T)
        self._ec = ec
        self._read_idx = self._tensor(_window_indices(g, rw), torch.int64)
        # The streamfunction of a unit multiplier's correction, over the whole grid, when
        # the table is small (the paper grid: 2n x nodes = 96 x 28441): then each stage
        # needs only the full transform pair, and the correction's streamfunction is one
        # matrix product. On large grids the windowed transforms do the same job.
        # Reading the table costs about a full transform per stage whatever the batch,
        # so it pays from a few plates on.
        table_bytes = 2 * nb * g.node_shape[0] * g.node_shape[1] * 8
        self._psi_table = None
        if table_bytes <= _PSI_TABLE_BYTES and self.batch >= _PSI_TABLE_MIN_BATCH:
            self._psi_table = {}
            for name, op in (("half", hcr_win), ("zero", cr_win)):
                fields = np.zeros((2 * nb, *g.node_shape))
                fields[(slice(None), *cw)] = op.reshape(2 * nb, *self._corr_shape)
                self._psi_table[name] = self._tensor(
                    setup_poisson.solve(fields).reshape(2 * nb, -1))
        self._psi_window = self.poisson.window_inverse(*rw)
        self._corr_forward = self.poisson.window_forward(*self._corr_win)
        self.schur_cond = float(np.linalg.cond(s_half))
        self.s_half_inv = np.linalg.pinv(s_half, rcond=1e-12)
        self.s_zero_inv = np.linalg.pinv(s_zero, rcond=1e-12)
        # per stage kind: the float64 Schur pseudo-inverse and the correction operator
        # ("half": stages 1-2, under half an integrating factor; "zero": the last stage)
        self._stage_ops = {"half": (self._tensor(self.s_half_inv.T, torch.float64), self._hcr),
                           "zero": (self._tensor(self.s_zero_inv.T, torch.float64), self._cr)}
        self._points = self._tensor(self.body.points, torch.float64)
        self._ds = self._tensor(self.body.ds, torch.float64)
        self.interp = interp
        # filter for smooth tractions (Goza et al. 2016): f~ = W f / W 1, W = E E^T
        w = (interp @ interp.T).toarray()
        self._traction_filter = w / w.sum(axis=1, keepdims=True)
        self._traction_filter_t = self._tensor(self._traction_filter[:nb, :nb], torch.float64)
        self._sensor_maps: dict[tuple[float, ...], torch.Tensor] = {}

    # -- kinematics helpers -------------------------------------------------------------
    def _kinematics(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Angle and rate of every plate at its own time ``t[b]``."""
        alpha = np.empty(self.batch)
        rate = np.empty(self.batch)
        for b, (motion, tb) in enumerate(zip(self.motions, t, strict=True)):
            alpha[b], rate[b] = motion(float(tb))[:2]
        return alpha, rate

    def _column(self, values: np.ndarray, dtype: torch.dtype | None = None) -> torch.Tensor:
        """Per-plate scalars as a (B, 1, 1) tensor that broadcasts over a field."""
        return self._tensor(values, dtype).reshape(-1, 1, 1)

    def _constraint_rhs(self, alpha: np.ndarray, rate: np.ndarray) -> torch.Tensor:
        """u_frame(X) - U_inf at the body points (what E u_psi must equal), (B, 2n)."""
        a = self._tensor(alpha, torch.float64)[:, None]
        r = self._tensor(rate, torch.float64)[:, None]
        px, py = self._points[:, 0], self._points[:, 1]
        return torch.cat([-r * py - self.freestream * torch.cos(a),
                          r * (px - self.pivot) + self.freestream * torch.sin(a)], dim=1)

    # -- right-hand side ----------------------------------------------------------------
    def _forcing_curl(self, t: np.ndarray, alpha: np.ndarray) -> torch.Tensor | None:
        """Curl of the body force of every plate at its own time and angle, or None."""
        out = torch.zeros((self.batch, *self.grid.node_shape), dtype=self.dtype,
                          device=self.device)
        return out if self._add_forcing_curl(out, t, alpha) else None

    def _add_forcing_curl(self, out: torch.Tensor, t: np.ndarray, alpha: np.ndarray) -> bool:
        """Add the curl of every plate's body force to ``out``; False if none acts."""
        gauss, other = [], []
        for b in range(self.batch):
            for field in self.forcings[b]:
                if not field.active(float(t[b])):
                    continue
                params = field.gaussian(float(t[b])) if hasattr(field, "gaussian") else None
                if params is not None:
                    gauss.append((b, *params))
                else:
                    other.append((b, field))
        if gauss:
            out[:, 1:-1, 1:-1] += self._gaussian_curl(np.array(gauss), alpha)
        g = self.grid
        for b, field in other:
            fx = torch.zeros(g.xface_shape, dtype=self.dtype, device=self.device)
            fy = torch.zeros(g.yface_shape, dtype=self.dtype, device=self.device)
            self._add_field(fx, fy, field, float(t[b]), float(alpha[b]))
            out[b] += g.curl(fx, fy)
        return bool(gauss or other)

    def _gaussian_curl(self, rows: np.ndarray, alpha: np.ndarray) -> torch.Tensor:
        """Interior curl of isotropic Gaussian forces, rows (plate, Fx, Fy, x0, y0, sigma)
        in the lab frame, for the whole batch: (B, nx-1, ny-1).

        A round Gaussian is the same function in any rotated frame, so in body
        coordinates each face component is an outer product of two 1-D Gaussians about
        the rotated centre, and the grid's curl (d fy/dx - d fx/dy, `Grid.curl`) of an
        outer product is an outer product of a difference and a sample: per plate, one
        matrix product over its gusts.
        """
        plate_of = rows[:, 0].astype(int)
        a = alpha[plate_of]
        c, s = np.cos(a), np.sin(a)
        gx, gy, x0, y0, sig = rows[:, 1], rows[:, 2], rows[:, 3], rows[:, 4], rows[:, 5]
        # lab -> body: the centre about the pivot, and the force components
        dxp = x0 - self.pivot
        xb, yb = self.pivot + c * dxp + s * y0, -s * dxp + c * y0
        amp_x, amp_y = c * gx + s * gy, -s * gx + c * gy

        def samples(coords: torch.Tensor, centre: np.ndarray) -> torch.Tensor:
            z = (coords[None, :] - self._tensor(centre, torch.float64)[:, None]) \
                / self._tensor(sig, torch.float64)[:, None]
            return torch.exp(-(z**2))

        (xn, yc), (xc, yn) = self._face_axes["x"], self._face_axes["y"]
        ex, ey = samples(xn, xb), samples(yc, yb)       # fx = amp_x ex(x) ey(y) on x-faces
        hx, hy = samples(xc, xb), samples(yn, yb)       # fy = amp_y hx(x) hy(y) on y-faces
        inv = 1.0 / self.grid.dx
        # curl = [amp_y (hx[i] - hx[i-1]) hy[j] - amp_x ex[i] (ey[j] - ey[j-1])] / dx
        left = torch.stack([self._tensor(amp_y * inv, torch.float64)[:, None] * torch.diff(hx),
                            -self._tensor(amp_x * inv, torch.float64)[:, None] * ex[:, 1:-1]],
                           dim=1)                       # (R, 2, nx-1)
        right = torch.stack([hy[:, 1:-1], torch.diff(ey)], dim=1)   # (R, 2, ny-1)
        # gather each plate's gusts side by side: rank 2 G per plate, zero-padded
        # (rows come plate by plate, so a row's slot is its offset from its plate's first)
        counts = np.bincount(plate_of, minlength=self.batch)
        slot = np.arange(len(rows)) - (np.cumsum(counts) - counts)[plate_of]
        width = 2 * int(counts.max())
        left, right = left.to(self.dtype), right.to(self.dtype)
        u = left.new_zeros((self.batch, width, left.shape[-1]))
        v = right.new_zeros((self.batch, width, right.shape[-1]))
        pos = torch.as_tensor(plate_of, device=self.device)
        for k in (0, 1):
            col = torch.as_tensor(2 * slot + k, device=self.device)
            u[pos, col] = left[:, k]
            v[pos, col] = right[:, k]
        return u.transpose(1, 2) @ v

    def _add_field(self, fx: torch.Tensor, fy: torch.Tensor, field, t: float,
                   alpha: float) -> None:
        """A general force field, evaluated on the face sub-box that can feel it."""
        c, s = math.cos(alpha), math.sin(alpha)
        for comp, (xx, yy), out in ((0, self._xf, fx), (1, self._yf, fy)):
            sl = self._subbox(field, alpha, xx, yy)
            if sl is None:
                continue
            xl, yl = self.to_lab(xx[sl], yy[sl], alpha)
            gx, gy = field.force(xl, yl, t)
            # lab -> body components
            part = (c * gx + s * gy) if comp == 0 else (-s * gx + c * gy)
            out[sl] += self._tensor(part)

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

    def to_lab(self, x: np.ndarray, y: np.ndarray,
               alpha: float) -> tuple[np.ndarray, np.ndarray]:
        """Lab coordinates of body-frame points at angle ``alpha`` (the pivot is fixed
        in both frames)."""
        c, s = math.cos(alpha), math.sin(alpha)
        dxp = x - self.pivot
        return self.pivot + c * dxp - s * y, s * dxp + c * y

    def to_body(self, x: np.ndarray, y: np.ndarray,
                alpha: float) -> tuple[np.ndarray, np.ndarray]:
        c, s = math.cos(alpha), math.sin(alpha)
        dxp = x - self.pivot
        return self.pivot + c * dxp + s * y, -s * dxp + c * y

    def _freestream_body(self, alpha):
        """Lab free stream (U, 0) in body components, for an angle or an array of them."""
        return self.freestream * np.cos(alpha), -self.freestream * np.sin(alpha)

    def _rates(self, omega: torch.Tensor, psi: torch.Tensor, t: np.ndarray,
               kin: tuple[np.ndarray, np.ndarray],
               check: bool = False) -> tuple[torch.Tensor, np.ndarray | None]:
        """Explicit right-hand side (advection by the relative velocity plus body
        forcing), and with ``check`` each plate's largest face speed (the blow-up test
        of the step, once per step)."""
        alpha, rate = kin
        r = self._column(rate)
        ub, vb = (self._column(w) for w in self._freestream_body(alpha))
        out = torch.empty_like(omega)
        speed = omega.new_empty((2, omega.shape[0])) if check else None
        for part in cache_blocks(omega):
            u, v = self.grid.velocity(psi[part])
            u += ub[part] + r[part] * self._y_xf
            v += vb[part] - r[part] * self._x_yf
            if self._ref is not None:
                u += self._ref["u"]
                v += self._ref["v"]
            if check:
                for k, w in enumerate((u, v)):
                    speed[k, part] = w.reshape(w.shape[0], -1).abs().amax(dim=1)
            self.grid.lamb_curl(omega[part], u, v, out=out[part])
        self._add_forcing_curl(out, t, alpha)
        return out, None if speed is None else speed.amax(dim=0).cpu().numpy().astype(float)

    # -- time marching --------------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance every plate that has not diverged by ``n`` time steps."""
        self.advance(n)

    def advance(self, n: int = 1, active: np.ndarray | None = None) -> None:
        """Advance the plates selected by ``active`` (default all) by ``n`` time steps;
        the others, and any that diverge (see `diverged`), keep their state. Never
        raises for a diverged plate (`FlowSolver.step` does)."""
        self._active = (np.ones(self.batch, dtype=bool) if active is None
                        else np.asarray(active, dtype=bool))
        with _flush_subnormals():
            for _ in range(n):
                self._step_once()

    def _step_once(self) -> None:
        if self.body is None:
            return self._step_unconstrained()
        dt, t, h = self.dt, self.times.copy(), self.half_if.apply
        cw = (slice(None), *self._corr_win)
        k_half, k_end = self._kinematics(t + 0.5 * dt), self._kinematics(t + dt)
        y = self._omega
        n0, speed = self._rates(y, self._psi, t, self._kinematics(t), check=True)
        p = h(y)
        q = h(n0)
        # (torch.add with alpha: one pass per term instead of a scale and an add)
        y1 = torch.add(p, q, alpha=dt * _A11)
        z1, corr1, psi1 = self._project(y1, k_half, "half")
        k1 = q
        k1[cw] += corr1 * (1.0 / (dt * _A11))
        n1, _ = self._rates(y1, psi1, t + 0.5 * dt, k_half)
        y2 = h(torch.add(p, k1, alpha=dt * _A21).add_(n1, alpha=dt * _A22))
        z2, _, psi2 = self._project(y2, k_end, "half")
        n2, _ = self._rates(y2, psi2, t + dt, k_end)
        k2 = n1
        k2[cw] += self._correction(z2, self._cr) * (1.0 / (dt * _A22))
        y3 = h(torch.add(p, k1, alpha=dt * _A31).add_(k2, alpha=dt * _A32))
        y3.add_(n2, alpha=dt * _A33)
        removed = self._damp(y3)
        z3, _, psi3 = self._project(y3, k_end, "zero")
        f = self._step_force(z1, z2, z3, (k_half[0], k_end[0]))
        finite = (torch.isfinite(f).all(dim=1) & torch.isfinite(y3.sum(dim=(-2, -1)))).cpu()
        self._commit(y3, psi3, f, removed, speed, finite.numpy())

    def _commit(self, omega: torch.Tensor, psi: torch.Tensor, f: torch.Tensor | None,
                removed: np.ndarray, speed: np.ndarray, finite: np.ndarray) -> None:
        """Take the new fields of the plates that are still good; freeze the others at
        their last good step and record why (step index and the step's end time)."""
        dt = self.dt
        for b in range(self.batch):
            if b in self.diverged or not self._active[b]:
                continue
            courant = speed[b] * dt / self.grid.dx
            if not courant < _BLOWUP_CFL:
                reason = f"local Courant number {courant:.3g} (max speed {speed[b]:.3g})"
            elif not finite[b]:
                reason = "non-finite vorticity or force"
            else:
                continue
            self.diverged[b] = SolverDivergedError(int(self.step_counts[b]) + 1,
                                                   float(self.times[b] + dt), reason)
        keep = self._active.copy()
        keep[list(self.diverged)] = False
        if keep.all():
            self._omega, self._psi = omega, psi
            if f is not None:
                self._f = f
        else:
            sel = torch.as_tensor(keep, device=self.device)
            self._omega = torch.where(sel[:, None, None], omega, self._omega)
            self._psi = torch.where(sel[:, None, None], psi, self._psi)
            if f is not None:
                self._f = torch.where(sel[:, None], f, self._f)
        self.removed[keep] += removed[keep]
        self.times[keep] += dt
        self.step_counts[keep] += 1

    def set_reference(self, omega: np.ndarray | None) -> None:
        """March the streamfunction relative to the flow of vorticity ``omega`` (None:
        absolute, the default).

        The velocities are differences of psi over dx, so in float32 their round-off is
        that of psi magnified by about |psi| / (dx |u|): 70 times on the paper grid, and
        the constraint multipliers amplify it once more. Written as psi = psi_ref + psi',
        with psi_ref, its velocities and its slip at the body computed once in float64,
        only the perturbation psi' (of omega - omega_ref) carries float32 round-off. The
        IBPM plant uses its developed flow as the reference; the flow is unchanged.
        """
        full = None if self._ref is None else self._psi_full()
        if omega is None:
            self._ref = None
        else:
            omega = np.asarray(omega, dtype=float)
            if omega.shape != self.grid.node_shape:
                raise ValueError(f"reference vorticity must have shape {self.grid.node_shape}")
            psi = LGFPoisson(self.grid).solve(omega)
            u, v = self.grid.velocity(psi)
            self._ref = {
                "omega": self._tensor(omega), "psi": self._tensor(psi, torch.float64),
                "u": self._tensor(u), "v": self._tensor(v),
                "slip": (None if self.body is None else
                         self._tensor(self._ec @ psi.ravel(), torch.float64)),
            }
        if full is not None:
            self._psi = self._relative_psi(full)

    def _psi_of(self, y: torch.Tensor) -> torch.Tensor:
        """The (relative) streamfunction of vorticity ``y``."""
        if self._ref is None:
            return self.poisson.solve(y)
        return self.poisson.solve(y - self._ref["omega"])

    def _psi_full(self) -> torch.Tensor:
        """The absolute streamfunction of every plate, float64."""
        psi = self._psi.to(torch.float64)
        return psi if self._ref is None else psi + self._ref["psi"]

    def _relative_psi(self, psi: torch.Tensor) -> torch.Tensor:
        psi = psi.to(torch.float64)
        return (psi if self._ref is None else psi - self._ref["psi"]).to(self.dtype)

    def _correction(self, z: torch.Tensor, op: torch.Tensor) -> torch.Tensor:
        """The vorticity of multipliers ``z`` (B, 2n) on the correction window."""
        return (z.to(self.dtype) @ op).reshape(-1, *self._corr_shape)

    def _step_force(self, z1: torch.Tensor, z2: torch.Tensor, z3: torch.Tensor,
                    angles: tuple[np.ndarray, np.ndarray]) -> torch.Tensor:
        """Constraint force of the step just taken (body components at its end), (B, 2n).

        Each stage's multiplier enters the new vorticity with its weight in the last row
        of the tableau, and the integrating factor conserves the vorticity impulse, so
        this combination is exactly the momentum the step gave the fluid: the force is
        minus the rate of change of the impulse (tested). The last stage's multiplier on
        its own is short of it by roughly O((nu dt/dx^2)^2), 1.6 % at nu dt/dx^2 = 0.27
        (benchmarks/force_balance.py), an error that grows under refinement at fixed dt/dx.
        """
        if self.force_definition == "last-stage":
            return z3 * (1.0 / (self.dt * _A33))
        if self.force_definition != "step":
            raise ValueError("force_definition must be 'step' or 'last-stage', got "
                             f"{self.force_definition!r}")
        z1 = self._stage1_in_end_frame(z1, angles)
        return ((_A31 / _A11) * z1 + (_A32 / _A22) * z2 + z3) * (1.0 / self.dt)

    def _stage1_in_end_frame(self, z1: torch.Tensor,
                             angles: tuple[np.ndarray, np.ndarray]) -> torch.Tensor:
        """Stage 1 acted in the body frame of half a step earlier; its components in
        the frame at the end of the step. ``angles``: every plate's angle at the middle
        and at the end of the step."""
        a1, a3 = angles
        if np.array_equal(a1, a3):
            return z1
        c = self._tensor(np.cos(a1 - a3), torch.float64)[:, None]
        s = self._tensor(np.sin(a1 - a3), torch.float64)[:, None]
        nb = self.body.n
        zx, zy = z1[:, :nb], z1[:, nb:]
        return torch.cat([c * zx - s * zy, s * zx + c * zy], dim=1)

    def _damp(self, y: torch.Tensor) -> np.ndarray:
        # before the last projection, so the step still ends with exact no slip
        if self._sponge is None:
            return np.zeros(self.batch)
        return self._sponge.apply(y).cpu().numpy().astype(float)

    def _project(self, y: torch.Tensor, kin: tuple[np.ndarray, np.ndarray], stage: str):
        """Enforce no slip on the candidate ``y`` (in place) with the operators of
        ``stage`` ("half" or "zero"); return (z, correction, psi).

        The multipliers z come from the float64 pseudo-inverse of the Schur complement
        in either precision. With the streamfunction table (small grids) the slip is
        read off psi of ``y`` and the correction's streamfunction added from the table;
        otherwise one forward transform serves twice: its partial inverse at the body
        gives the slip, and after adding the (windowed) transform of the correction its
        full inverse is the streamfunction of the corrected field.
        """
        b = y.shape[0]
        s_inv_t, corr_op = self._stage_ops[stage]
        if self._psi_table is not None:
            psi = self._psi_of(y)
            slip = psi.reshape(b, -1)[:, self._read_idx] @ self._ec_win_t
        else:
            psi_hat = self.poisson.forward(y if self._ref is None else y - self._ref["omega"])
            slip = self._psi_window(psi_hat).reshape(b, -1) @ self._ec_win_t
        slip = slip.to(torch.float64)
        if self._ref is not None:
            slip = slip + self._ref["slip"]
        z = (self._constraint_rhs(*kin) - slip) @ s_inv_t
        corr = self._correction(z, corr_op)
        y[(slice(None), *self._corr_win)] += corr
        if self._psi_table is not None:
            psi += (z.to(self.dtype) @ self._psi_table[stage]).reshape(psi.shape)
            return z, corr, psi
        psi_hat += self._corr_forward(corr)
        return z, corr, self.poisson.inverse(psi_hat)

    def _step_unconstrained(self) -> None:
        """The same scheme with no body (no constraint force)."""
        dt, t, h = self.dt, self.times.copy(), self.half_if.apply
        k_half, k_end = self._kinematics(t + 0.5 * dt), self._kinematics(t + dt)
        y = self._omega
        p = h(y)
        n0, speed = self._rates(y, self._psi, t, self._kinematics(t), check=True)
        k1 = h(n0)
        y1 = p + (dt * _A11) * k1
        n1, _ = self._rates(y1, self._psi_of(y1), t + 0.5 * dt, k_half)
        y2 = h(p + (dt * _A21) * k1 + (dt * _A22) * n1)
        n2, _ = self._rates(y2, self._psi_of(y2), t + dt, k_end)
        y3 = h(p + (dt * _A31) * k1 + (dt * _A32) * n1) + (dt * _A33) * n2
        removed = self._damp(y3)
        finite = torch.isfinite(y3.sum(dim=(-2, -1))).cpu().numpy()
        self._commit(y3, self._psi_of(y3), None, removed, speed, finite)

    # -- outputs, whole batch -------------------------------------------------------------
    def angles(self) -> tuple[np.ndarray, np.ndarray]:
        """Pitch angle and rate of every plate now."""
        return self._kinematics(self.times)

    def body_forces(self) -> np.ndarray:
        """Force on each body (per unit span), lab components (B, 2): the momentum the
        last step gave the fluid, per unit time (equal to minus the rate of change of
        the vorticity impulse; see `_step_force`)."""
        if self.body is None:
            return np.zeros((self.batch, 2))
        nb = self.body.n
        fb = -torch.stack([self._f[:, :nb] @ self._ds, self._f[:, nb:] @ self._ds], dim=1)
        fb = fb.cpu().numpy()
        alpha = self.angles()[0]
        c, s = np.cos(alpha), np.sin(alpha)
        return np.stack([c * fb[:, 0] - s * fb[:, 1], s * fb[:, 0] + c * fb[:, 1]], axis=1)

    def circulations(self) -> np.ndarray:
        """Total circulation on each grid (wake plus the bound vortex sheet), (B,)."""
        total = self._omega.sum(dim=(-2, -1), dtype=torch.float64)
        return total.cpu().numpy() * self.grid.dx**2

    def loads(self) -> dict[str, np.ndarray]:
        """Time, lift and drag coefficients, angle, rate and circulation per plate."""
        force = self.body_forces()
        q = 0.5 * self.u_ref**2
        alpha, rate = self.angles()
        return {"t": self.times.copy(), "cl": force[:, 1] / q, "cd": force[:, 0] / q,
                "alpha": alpha, "alpha_dot": rate, "circulation": self.circulations()}

    def tractions(self, filtered: bool = True) -> torch.Tensor:
        """Traction jump at the body points in body components, (B, N, 2): force per
        length by the fluid (point by point the same stage combination as the force)."""
        nb = self.body.n
        t = -torch.stack([self._f[:, :nb], self._f[:, nb:]], dim=2)
        if filtered:
            t = self._traction_filter_t @ t
        return t

    def pressure_jumps(self, x: np.ndarray, filtered: bool = True) -> np.ndarray:
        """C_dp = (p_lower - p_upper)/(0.5 rho U^2) of every plate at chord positions
        ``x`` (from mid-chord, linear between body points), shape (B, len(x))."""
        if self.body is None or self.body.kind != "plate":
            raise ValueError("pressure_jump is defined for a plate body")
        x = np.asarray(x, dtype=float)
        half = 0.5 * self.body.params["chord"]
        if np.any(np.abs(x) > half):
            raise ValueError(f"sensor positions must lie on the plate, |x| <= {half}")
        key = tuple(x.ravel().tolist())
        m = self._sensor_maps.get(key)
        if m is None:
            # linear interpolation as a matrix: the interpolant of each unit vector
            xs = self.body.points[:, 0]
            eye = np.eye(self.body.n)
            m = self._tensor(np.stack([np.interp(x.ravel(), xs, e) for e in eye]),
                             torch.float64)
            self._sensor_maps[key] = m
        cdp = self.tractions(filtered)[:, :, 1] @ m / (0.5 * self.u_ref**2)
        return cdp.cpu().numpy().reshape(self.batch, *x.shape)

    # -- per-slot state -------------------------------------------------------------------
    def get_state(self, index: int = 0) -> FlowState:
        """The flow state of plate ``index`` (float64 numpy arrays)."""
        return FlowState(
            omega=self._omega[index].cpu().numpy().astype(float),
            t=float(self.times[index]),
            step=int(self.step_counts[index]),
            f=self._f[index].cpu().numpy().astype(float),
            motion=self.motions[index].get_state(),
            meta={**self.describe(), "removed_circulation": float(self.removed[index])},
            psi=self._psi_full()[index].cpu().numpy(),
        )

    def set_state(self, state: FlowState, check: bool = True, index: int = 0) -> None:
        """Put ``state`` into plate ``index`` (and clear its divergence record)."""
        self.set_states(state, [index], check)

    def set_states(self, state: FlowState, indices: Sequence[int], check: bool = True) -> None:
        """Put the same ``state`` into the plates ``indices`` (e.g. the developed flow at
        the reset of several runs)."""
        if state.omega.shape != self.grid.node_shape:
            raise ValueError(
                f"state vorticity has shape {state.omega.shape}, grid needs {self.grid.node_shape}"
            )
        if check:
            mine = self.describe()
            check_description(state.meta, {k: mine[k] for k in STATE_KEYS})
        idx = list(indices)
        omega = self._tensor(state.omega)
        psi = (self._relative_psi(self._tensor(state.psi, torch.float64))
               if state.psi is not None and state.psi.shape == self.grid.node_shape
               else self._psi_of(omega))
        self._omega[idx] = omega
        self._psi[idx] = psi
        if self.n_points:
            self._f[idx] = self._tensor(state.f, torch.float64)
        self.times[idx] = float(state.t)
        self.step_counts[idx] = int(state.step)
        self.removed[idx] = float(state.meta.get("removed_circulation", 0.0))
        for b in idx:
            self.diverged.pop(b, None)
            motion = self.motions[b]
            if state.motion.get("type") == motion.get_state().get("type"):
                motion.set_state(state.motion)

    def snapshot(self) -> dict:
        """A copy of every plate's flow, times and counters (see `restore`)."""
        return {"omega": self._omega.clone(), "psi": self._psi.clone(), "f": self._f.clone(),
                "times": self.times.copy(), "steps": self.step_counts.copy(),
                "removed": self.removed.copy(), "diverged": dict(self.diverged)}

    def restore(self, snap: dict, indices: Sequence[int] | None = None) -> None:
        """Return the plates ``indices`` (default all) to a `snapshot`."""
        idx = list(range(self.batch)) if indices is None else list(indices)
        if not idx:
            return
        self._omega[idx] = snap["omega"][idx]
        self._psi[idx] = snap["psi"][idx]
        self._f[idx] = snap["f"][idx]
        self.times[idx] = snap["times"][idx]
        self.step_counts[idx] = snap["steps"][idx]
        self.removed[idx] = snap["removed"][idx]
        for b in idx:
            self.diverged.pop(b, None)
            if b in snap["diverged"]:
                self.diverged[b] = snap["diverged"][b]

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


class FlowSolver(BatchedFlowSolver):
    """Viscous flow past one rigid body, in the body-fixed frame: the B = 1 case of
    `BatchedFlowSolver`, with numpy-facing accessors.

    Takes the parameters of `BatchedFlowSolver` except ``batch``, with one ``motion``
    (default: fixed at alpha = 0) and one ``forcing`` list instead of the per-plate
    sequences. ``omega``, ``psi`` and ``f`` are numpy arrays (views of the fields in
    float64 on the CPU, the default); a step that blows up raises
    `SolverDivergedError` and leaves the state at the last good step.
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
        dtype: str | torch.dtype | None = None,
        device: str | torch.device | None = None,
    ):
        super().__init__(grid, body, Re, dt, 1, [motion if motion is not None else
                                                  FixedAngle(0.0)], pivot, [forcing],
                         freestream, kernel, cfl_limit, use_cache, sponge, dtype, device)

    # -- the single plate's state as attributes -------------------------------------------
    @property
    def motion(self) -> Motion:
        return self.motions[0]

    @motion.setter
    def motion(self, value: Motion) -> None:
        self.motions[0] = value

    @property
    def forcing(self) -> list:
        return self.forcings[0]

    @forcing.setter
    def forcing(self, value: Sequence | None) -> None:
        self.forcings[0] = _flatten_forcing(value)

    @property
    def omega(self) -> np.ndarray:
        return self._omega[0].cpu().numpy()

    @property
    def psi(self) -> np.ndarray:
        if self._ref is None:
            return self._psi[0].cpu().numpy()
        return self._psi_full()[0].cpu().numpy()

    @property
    def f(self) -> np.ndarray:
        return self._f[0].cpu().numpy()

    @property
    def t(self) -> float:
        return float(self.times[0])

    @property
    def step_count(self) -> int:
        return int(self.step_counts[0])

    @property
    def removed_circulation(self) -> float:
        return float(self.removed[0])

    # -- time marching --------------------------------------------------------------------
    def step(self, n: int = 1) -> StepOutput:
        """Advance ``n`` time steps; returns the loads at the new time."""
        for _ in range(n):
            self.advance()
            if self.diverged:
                raise self.diverged.pop(0)
        return self.output()

    def set_vorticity(self, omega: np.ndarray, t: float | None = None) -> None:
        """Replace the vorticity (body-frame nodes; boundary nodes are zeroed)."""
        omega = np.array(omega, dtype=float)
        if omega.shape != self.grid.node_shape:
            raise ValueError(f"omega must have shape {self.grid.node_shape}, got {omega.shape}")
        if not np.isfinite(omega).all():
            raise ValueError("omega must be finite")
        omega[0, :] = omega[-1, :] = 0.0
        omega[:, 0] = omega[:, -1] = 0.0
        self._omega[0] = self._tensor(omega)
        self._psi[0] = self._psi_of(self._omega[0])
        if t is not None:
            self.times[0] = float(t)

    # -- outputs --------------------------------------------------------------------------
    def slip(self) -> np.ndarray:
        """E u - u_body at the body points now ([u..., v...]); zero to round-off."""
        rhs = self._constraint_rhs(*self.angles())[0].cpu().numpy()
        return self._ec @ self.psi.ravel().astype(float) - rhs

    def to_lab(self, x: np.ndarray, y: np.ndarray,
               alpha: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Lab coordinates of body-frame points (the pivot is fixed in both frames)."""
        return super().to_lab(x, y, self.motion(self.t)[0] if alpha is None else alpha)

    def body_force(self) -> np.ndarray:
        """Force on the body (per unit span), lab components (Fx, Fy) (see `body_forces`)."""
        return self.body_forces()[0]

    def output(self) -> StepOutput:
        loads = self.loads()
        return StepOutput(*(float(loads[k][0]) for k in
                            ("t", "cl", "cd", "alpha", "alpha_dot", "circulation")))

    def traction(self, filtered: bool = True, frame: str = "lab") -> np.ndarray:
        """Traction jump on the body at its points, (N, 2): force per length by the fluid
        (point by point the same stage combination as `body_force`)."""
        t = self.tractions(filtered)[0].cpu().numpy()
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
        if x is None:
            return self.traction(filtered=filtered, frame="body")[:, 1] / (0.5 * self.u_ref**2)
        return self.pressure_jumps(x, filtered)[0]

    def circulation(self) -> float:
        """Total circulation on the grid (wake plus the bound vortex sheet)."""
        return float(self.circulations()[0])

    def velocity(self, frame: str = "lab") -> tuple[np.ndarray, np.ndarray]:
        """Face velocities. ``lab``: lab velocity in lab components interpolated to nodes."""
        alpha = self.motion(self.t)[0]
        u, v = self.grid.velocity(self.psi.astype(float))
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


# the parts of `FlowSolver.describe` a stored flow state must share with the solver that
# takes it up (freestream and kernel may differ: the state is the vorticity)
STATE_KEYS = ("grid", "Re", "dt", "body", "pivot", "sponge")


def check_description(saved: dict, expected: dict) -> None:
    """Refuse a flow state whose description ``saved`` differs from ``expected`` in any
    key of ``expected`` that it records (files older than a key pass on it)."""
    for key, value in expected.items():
        if key in saved and saved[key] != value:
            raise ValueError(f"state was saved with {key} = {saved[key]}, solver has {value}")


class _flush_subnormals:
    """Flush subnormal numbers to zero while the solver steps.

    The integrating factor's tails and the far field of a gust leave values below the
    smallest normal number (1e-38 in float32), far below the round-off of the fields,
    and x86 arithmetic on them is tens of times slower: without this a float32 batch is
    no faster than float64. The previous setting cannot be read back, so it is left
    off afterwards (its default).
    """

    def __enter__(self) -> None:
        torch.set_flush_denormal(True)

    def __exit__(self, *exc) -> None:
        torch.set_flush_denormal(False)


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
