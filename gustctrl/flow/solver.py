"""Immersed-boundary projection solver for 2-D incompressible flow past pitching bodies:
the orchestration of the operators, the time-stepping scheme, the forcing, the loads
and the batch's state (each in a module of its own under `gustctrl.flow`).

Vorticity-streamfunction form on a staggered grid with free-space (lattice Green's
function) boundaries, marched by the integrating-factor half-explicit Runge-Kutta
scheme A of Liska & Colonius (2016) (`gustctrl.flow.scheme`). The equations are solved
in the frame of the body (`gustctrl.flow.frames`):

    d omega/dt + (u - u_frame) . grad omega = nu lap omega + curl(R f) + curl(F_gust),
    E u = u_frame(X)     (no slip at the body points X),

with omega the lab-frame vorticity written in body coordinates, u = u_psi + U_inf the
lab velocity in body components and u_frame = alpha_dot z x (x - x_pivot) the velocity
of the rotating frame. Because the body never moves on this grid, the Schur complements
of the constraint are built and pseudo-inverted once (`gustctrl.flow.operators`); a
pitching plate costs the same as a fixed one. Body forces (gusts) are defined in the
inertial frame and rotated in (`gustctrl.flow.forcing`).

In the body frame every plate of a set has the same grid, body points, Schur complements,
integrating factor and lattice Green's function, so `BatchedFlowSolver` advances B plates
at once, each with its own pitch kinematics, forcing, time and state
(`gustctrl.flow.batch_state`): the batch is the leading axis of every field and each
IF-HERK stage's constraint solve (`gustctrl.flow.projection`) is one matrix product over
a (B, 2n) right-hand side. The fields are torch tensors in float64 (the reference) or
float32, on the CPU or a CUDA device (`gustctrl.flow.precision`); the multipliers of the
small, ill-conditioned constraint solve stay in float64 in either precision. The settings
are one `FlowConfig`. `FlowSolver` is the single plate, the B = 1 case, in float64 on
the CPU by default, with numpy-facing accessors.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from gustctrl.flow.batch_state import BatchState
from gustctrl.flow.config import CFL_LIMIT, FlowConfig
from gustctrl.flow.errors import SolverDivergedError
from gustctrl.flow.forcing import GustForcing, flatten_forcing
from gustctrl.flow.frames import BodyFrame
from gustctrl.flow.grid import Grid, cache_blocks
from gustctrl.flow.loads import BodyLoads
from gustctrl.flow.motion import FixedAngle, Motion
from gustctrl.flow.operators import ConstraintOperators, FieldOperators
from gustctrl.flow.precision import (
    DTYPES,
    Placement,
    default_dtype,
    flush_subnormals,
    precision,
    resolve_device,
    resolve_dtype,
)
from gustctrl.flow.projection import Projection
from gustctrl.flow.reference import ReferenceFlow, absolute_psi, relative_psi
from gustctrl.flow.scheme import IFHERK, StepResult, blow_up
from gustctrl.flow.sponge import SpongeApplier
from gustctrl.flow.state import STATE_KEYS, FlowState, check_description

__all__ = ["CFL_LIMIT", "DTYPES", "SOLVER_REVISION", "STATE_KEYS", "BatchedFlowSolver",
           "FlowConfig", "FlowSolver", "StepOutput", "check_description", "default_dtype",
           "precision", "resolve_device", "resolve_dtype"]

#: Revision of what the solver computes, part of the key of every on-disk cache of its
#: results. 2: the force is the step's momentum transfer (all stages), not the last
#: stage's multiplier alone.
SOLVER_REVISION = 2


@dataclass(frozen=True)
class StepOutput:
    """Body loads at the current time, inertial frame (coefficients use 0.5 rho U^2 c)."""

    t: float
    cl: float
    cd: float
    alpha: float
    alpha_dot: float
    circulation: float


class BatchedFlowSolver:
    """Viscous flow past B copies of one rigid body, each in its own body-fixed frame.

    Every plate shares the grid, the body and the precomputed operators; each has its
    own pitch motion, forcing, time, step count and flow. `step` advances all of them;
    a plate whose flow blows up is frozen at its last good step and reported in
    `diverged` (by index) while the others go on.

    Parameters
    ----------
    config : FlowConfig or Grid, optional
        The solver settings (default `FlowConfig()`: the paper's grid and plate, Re =
        200, dt = 0.006, float64 on the CPU unless a `precision` block says otherwise);
        a `Grid` stands for ``FlowConfig(grid=...)``.
    batch : int
        Number of plates B.
    motions : sequence of Motion, optional
        Pitch kinematics of each plate (default: all fixed at alpha = 0).
    forcings : sequence of sequences of force fields, optional
        Per plate, objects with ``force(x, y, t) -> (fx, fy)`` in lab coordinates,
        ``active(t)`` and optionally ``bbox()``, e.g. `gustctrl.gusts.Gust` or a
        `GustSequence`. Fields with a ``gaussian(t)`` method (isotropic Gaussians such
        as the paper's gusts) are evaluated for the whole batch at once.
    **settings
        Fields of `FlowConfig` replacing those of ``config`` (``grid``, ``body``, ``Re``,
        ``dt``, ``pivot``, ``freestream``, ``kernel``, ``cfl_limit``, ``use_cache``,
        ``sponge``, ``dtype``, ``device``). With a sponge, the circulation it removes
        accumulates per plate in ``removed``.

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

    def __init__(self, config: FlowConfig | Grid | None = None, *, batch: int = 1,
                 motions: Sequence[Motion] | None = None,
                 forcings: Sequence[Sequence] | None = None, **settings: Any) -> None:
        self.config = cfg = FlowConfig.build(config, **settings)
        if isinstance(batch, bool) or not isinstance(batch, int | np.integer) or batch < 1:
            raise ValueError(f"batch must be a positive integer, got {batch!r}")
        self.grid, self.batch = cfg.grid, int(batch)
        self.placement = Placement.resolve(cfg.dtype, cfg.device)
        self.dtype, self.device = self.placement.dtype, self.placement.device
        self.body = cfg.resolved_body()
        self.Re, self.nu, self.dt = cfg.Re, 1.0 / cfg.Re, cfg.dt
        self.motions = list(motions) if motions is not None else [
            FixedAngle(0.0) for _ in range(self.batch)]
        self.forcings = [flatten_forcing(f) for f in
                         (forcings if forcings is not None else [None] * self.batch)]
        if len(self.motions) != self.batch or len(self.forcings) != self.batch:
            raise ValueError(f"give one motion and one forcing list per plate ({self.batch}), "
                             f"got {len(self.motions)} and {len(self.forcings)}")
        self.pivot, self.freestream, self.kernel = cfg.pivot, cfg.freestream, cfg.kernel
        self.sponge = cfg.sponge
        self.frame = BodyFrame(self.pivot, self.freestream)
        self._build(cfg.use_cache)
        self.state = BatchState(self.batch, self.grid, self.n_points, self.placement)
        #: The flow psi is held relative to (`set_reference`; none by default).
        self.ref: ReferenceFlow | None = None
        self._active = np.ones(self.batch, dtype=bool)

    def _build(self, use_cache: bool) -> None:
        """The operators, the scheme, the forcing and the loads of this configuration."""
        g, p = self.grid, self.placement
        self._sponge = None if self.sponge is None else SpongeApplier(
            self.sponge, g, self.u_ref, self.dt, self.dtype, self.device)
        fields = FieldOperators(g, self.nu, self.dt, p, use_cache)
        self.poisson, self.half_if = fields.poisson, fields.half_if
        # face coordinates of the frame's rotation velocity alpha_dot z x (x - x_pivot)
        self._y_xf = p.tensor(g.y_cells[None, :])
        self._x_yf = p.tensor(g.x_cells[:, None] - self.pivot)
        self.gust_forcing = GustForcing(g, self.frame, p)
        self.constraint = self.projection = self.body_loads = None
        if self.body is not None:
            self.constraint = ConstraintOperators(g, self.body, self.kernel, fields, p,
                                                  self.batch)
            self.projection = Projection(self.constraint, self.poisson, self.frame, self.dtype)
            self.body_loads = BodyLoads(self.body, self.constraint, p)
        self.scheme = IFHERK(self.dt, self.half_if, self.projection, self.frame)

    @property
    def u_ref(self) -> float:
        """Reference speed of the force coefficients (the free stream, or 1 without one)."""
        return self.freestream if self.freestream > 0 else 1.0

    @property
    def n_points(self) -> int:
        """Number of body points (0 without a body)."""
        return 0 if self.body is None else self.body.n

    @property
    def times(self) -> np.ndarray:
        """Time of every plate, (B,)."""
        return self.state.times

    @property
    def step_counts(self) -> np.ndarray:
        """Steps every plate has taken, (B,)."""
        return self.state.step_counts

    @property
    def removed(self) -> np.ndarray:
        """Circulation the sponge has removed from every plate, (B,)."""
        return self.state.removed

    @property
    def diverged(self) -> dict[int, SolverDivergedError]:
        """Plates whose flow blew up, by index: the error (time, step, reason). Such a
        plate is not advanced until its slot is given a new state."""
        return self.state.diverged

    # -- the model the scheme steps --------------------------------------------------------
    def kinematics(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Angle and rate of every plate at its own time ``t[b]``."""
        alpha = np.empty(self.batch)
        rate = np.empty(self.batch)
        for b, (motion, tb) in enumerate(zip(self.motions, t, strict=True)):
            alpha[b], rate[b] = motion(float(tb))[:2]
        return alpha, rate

    def rates(self, omega: torch.Tensor, psi: torch.Tensor, t: np.ndarray,
              kin: tuple[np.ndarray, np.ndarray],
              check: bool = False) -> tuple[torch.Tensor, np.ndarray | None]:
        """Explicit right-hand side (advection by the relative velocity plus body
        forcing), and with ``check`` each plate's largest face speed (the blow-up test
        of the step, once per step)."""
        alpha, rate = kin
        r = self.placement.column(rate)
        ub, vb = (self.placement.column(w) for w in self.frame.freestream_body(alpha))
        out = torch.empty_like(omega)
        speed = omega.new_empty((2, omega.shape[0])) if check else None
        for part in cache_blocks(omega):
            u, v = self.grid.velocity(psi[part])
            u += ub[part] + r[part] * self._y_xf
            v += vb[part] - r[part] * self._x_yf
            if self.ref is not None:
                u += self.ref.u
                v += self.ref.v
            if check:
                for k, w in enumerate((u, v)):
                    speed[k, part] = w.reshape(w.shape[0], -1).abs().amax(dim=1)
            self.grid.lamb_curl(omega[part], u, v, out=out[part])
        self.gust_forcing.add_curl(out, self.forcings, t, alpha)
        return out, None if speed is None else speed.amax(dim=0).cpu().numpy().astype(float)

    def psi_of(self, y: torch.Tensor) -> torch.Tensor:
        """The (relative) streamfunction of vorticity ``y``."""
        return self.poisson.solve(y if self.ref is None else self.ref.relative(y))

    def damp(self, y: torch.Tensor) -> np.ndarray:
        """Apply the sponge to ``y`` in place; the circulation removed from each plate."""
        if self._sponge is None:
            return np.zeros(self.batch)
        return self._sponge.apply(y).cpu().numpy().astype(float)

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
        with flush_subnormals():
            for _ in range(n):
                s = self.state
                self._commit(self.scheme.step(self, s.omega, s.psi, s.times.copy(),
                                              self.force_definition))

    def _commit(self, res: StepResult) -> None:
        """Take the new fields of the plates that are still good; freeze the others at
        their last good step and record why (step index and the step's end time)."""
        dt = self.dt
        for b in range(self.batch):
            if b in self.diverged or not self._active[b]:
                continue
            reason = blow_up(res.speed[b], res.finite[b], dt, self.grid.dx)
            if reason is not None:
                self.diverged[b] = SolverDivergedError(int(self.step_counts[b]) + 1,
                                                       float(self.times[b] + dt), reason)
        keep = self._active.copy()
        keep[list(self.diverged)] = False
        self.state.commit(keep, res.omega, res.psi, res.f, res.removed, dt)

    def set_reference(self, omega: np.ndarray | None) -> None:
        """March the streamfunction relative to the flow of vorticity ``omega`` (None:
        absolute, the default); see `ReferenceFlow`. The IBPM plant uses its developed
        flow as the reference in float32; the flow is unchanged."""
        full = None if self.ref is None else absolute_psi(self.state.psi, self.ref)
        self.ref = None if omega is None else ReferenceFlow(
            omega, self.grid, self.placement,
            None if self.constraint is None else self.constraint.ec)
        if full is not None:
            self.state.psi = relative_psi(full, self.ref, self.dtype)

    # -- frames -----------------------------------------------------------------------------
    def to_lab(self, x: np.ndarray, y: np.ndarray,
               alpha: float) -> tuple[np.ndarray, np.ndarray]:
        """Lab coordinates of body-frame points at angle ``alpha`` (the pivot is fixed
        in both frames)."""
        return self.frame.to_lab(x, y, alpha)

    def to_body(self, x: np.ndarray, y: np.ndarray,
                alpha: float) -> tuple[np.ndarray, np.ndarray]:
        """Body-frame coordinates of lab points at angle ``alpha``."""
        return self.frame.to_body(x, y, alpha)

    # -- outputs, whole batch -------------------------------------------------------------
    def angles(self) -> tuple[np.ndarray, np.ndarray]:
        """Pitch angle and rate of every plate now."""
        return self.kinematics(self.times)

    def body_forces(self) -> np.ndarray:
        """Force on each body (per unit span), lab components (B, 2): the momentum the
        last step gave the fluid, per unit time (equal to minus the rate of change of
        the vorticity impulse; see `IFHERK.step_force`)."""
        if self.body is None:
            return np.zeros((self.batch, 2))
        return self.body_loads.forces(self.state.f, self.angles()[0])

    def circulations(self) -> np.ndarray:
        """Total circulation on each grid (wake plus the bound vortex sheet), (B,)."""
        total = self.state.omega.sum(dim=(-2, -1), dtype=torch.float64)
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
        return self.body_loads.tractions(self.state.f, filtered)

    def pressure_jumps(self, x: np.ndarray, filtered: bool = True) -> np.ndarray:
        """C_dp = (p_lower - p_upper)/(0.5 rho U^2) of every plate at chord positions
        ``x`` (from mid-chord, linear between body points), shape (B, len(x))."""
        if self.body is None or self.body.kind != "plate":
            raise ValueError("pressure_jump is defined for a plate body")
        return self.body_loads.pressure_jumps(self.state.f, x, 0.5 * self.u_ref**2, filtered)

    # -- per-slot state -------------------------------------------------------------------
    def get_state(self, index: int = 0) -> FlowState:
        """The flow state of plate ``index`` (float64 numpy arrays)."""
        return self.state.flow_state(index, self.ref, self.motions[index].get_state(),
                                     self.describe())

    def set_state(self, state: FlowState, check: bool = True, index: int = 0) -> None:
        """Put ``state`` into plate ``index`` (and clear its divergence record)."""
        self.set_states(state, [index], check)

    def set_states(self, state: FlowState, indices: Sequence[int], check: bool = True) -> None:
        """Put the same ``state`` into the plates ``indices`` (e.g. the developed flow at
        the reset of several runs); with ``check``, refuse one saved by a solver that
        differs in a key of `STATE_KEYS`."""
        idx = list(indices)
        self.state.check_shape(state)
        if check:
            mine = self.describe()
            check_description(state.meta, {k: mine[k] for k in STATE_KEYS})
        self.state.put(state, idx, self.ref, self.psi_of)
        for b in idx:
            motion = self.motions[b]
            if state.motion.get("type") == motion.get_state().get("type"):
                motion.set_state(state.motion)

    def snapshot(self) -> dict:
        """A copy of every plate's flow, times and counters (see `restore`)."""
        return self.state.snapshot()

    def restore(self, snap: dict, indices: Sequence[int] | None = None) -> None:
        """Return the plates ``indices`` (default all) to a `snapshot`."""
        self.state.restore(snap, indices)

    def describe(self) -> dict:
        """What a stored flow state records of the solver that made it."""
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

    Takes the parameters of `BatchedFlowSolver` (a `FlowConfig` or `Grid`, and its
    fields as keywords) except ``batch``, with one ``motion`` (default: fixed at alpha =
    0) and one ``forcing`` list instead of the per-plate sequences. ``omega``, ``psi``
    and ``f`` are numpy arrays (views of the fields in float64 on the CPU, the
    default); a step that blows up raises `SolverDivergedError` and leaves the state at
    the last good step.
    """

    def __init__(self, config: FlowConfig | Grid | None = None, *,
                 motion: Motion | None = None, forcing: Sequence | None = None,
                 **settings: Any) -> None:
        super().__init__(config, batch=1,
                         motions=[motion if motion is not None else FixedAngle(0.0)],
                         forcings=[forcing], **settings)

    # -- the single plate's state as attributes -------------------------------------------
    @property
    def motion(self) -> Motion:
        """The plate's pitch kinematics."""
        return self.motions[0]

    @motion.setter
    def motion(self, value: Motion) -> None:
        self.motions[0] = value

    @property
    def forcing(self) -> list:
        """The plate's force fields (flattened)."""
        return self.forcings[0]

    @forcing.setter
    def forcing(self, value: Sequence | None) -> None:
        self.forcings[0] = flatten_forcing(value)

    @property
    def omega(self) -> np.ndarray:
        """Node vorticity (body frame), a view of the field on the CPU."""
        return self.state.omega[0].cpu().numpy()

    @property
    def psi(self) -> np.ndarray:
        """Node streamfunction (absolute, whatever the reference flow)."""
        if self.ref is None:
            return self.state.psi[0].cpu().numpy()
        return absolute_psi(self.state.psi, self.ref)[0].cpu().numpy()

    @property
    def f(self) -> np.ndarray:
        """Constraint force on the fluid at the body points, [fx..., fy...]."""
        return self.state.f[0].cpu().numpy()

    @property
    def t(self) -> float:
        """Time."""
        return float(self.times[0])

    @property
    def step_count(self) -> int:
        """Steps taken."""
        return int(self.step_counts[0])

    @property
    def removed_circulation(self) -> float:
        """Circulation the sponge has removed."""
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
        self.state.omega[0] = self.placement.tensor(omega)
        self.state.psi[0] = self.psi_of(self.state.omega[0])
        if t is not None:
            self.times[0] = float(t)

    # -- outputs --------------------------------------------------------------------------
    def slip(self) -> np.ndarray:
        """E u - u_body at the body points now ([u..., v...]); zero to round-off."""
        rhs = self.projection.rhs(*self.angles())[0].cpu().numpy()
        return self.constraint.ec @ self.psi.ravel().astype(float) - rhs

    def to_lab(self, x: np.ndarray, y: np.ndarray,
               alpha: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Lab coordinates of body-frame points (the pivot is fixed in both frames)."""
        return super().to_lab(x, y, self.motion(self.t)[0] if alpha is None else alpha)

    def body_force(self) -> np.ndarray:
        """Force on the body (per unit span), lab components (Fx, Fy) (see `body_forces`)."""
        return self.body_forces()[0]

    def output(self) -> StepOutput:
        """The loads now."""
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
        ub, vb = self.frame.freestream_body(alpha)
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
