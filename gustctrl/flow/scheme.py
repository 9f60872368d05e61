"""The time-stepping scheme: integrating-factor half-explicit Runge-Kutta (IF-HERK)
scheme A of Liska & Colonius (2016), its stages, and the test of each step's result.

Each of the three stages applies half an integrating factor (the exact viscous
propagator over half a step), adds the explicit rates (advection and forcing) with the
weights of the tableau, and ends with one saddle-point solve (`Projection`) that
enforces no slip. Per step: 3 free-space Poisson solves, 4 integrating-factor
applications, 3 nonlinear terms and 3 small dense products with the precomputed
constraint operator. The scheme knows the flow only through the `Model` it steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch

from gustctrl.flow.frames import BodyFrame
from gustctrl.flow.projection import Projection
from gustctrl.flow.reference import ReferenceFlow
from gustctrl.flow.viscous import IntegratingFactor

__all__ = ["BLOWUP_CFL", "FORCE_DEFINITIONS", "IFHERK", "Model", "StepResult", "blow_up"]

# Explicit tableau and stage times of scheme A.
_SQ3 = math.sqrt(3.0)
_A11 = 0.5
_A21, _A22 = _SQ3 / 3.0, (3.0 - _SQ3) / 3.0
_A31, _A32, _A33 = (3.0 + _SQ3) / 6.0, -_SQ3 / 3.0, (3.0 + _SQ3) / 6.0

#: Local Courant number beyond which the solution is taken to have blown up.
BLOWUP_CFL = 20.0
#: What a step may report as the force on the body (see `IFHERK.step_force`).
FORCE_DEFINITIONS = ("step", "last-stage")

Kinematics = tuple[np.ndarray, np.ndarray]


class Model(Protocol):
    """What the scheme needs of the flow it steps."""

    ref: ReferenceFlow | None

    def kinematics(self, t: np.ndarray) -> Kinematics:
        """Angle and rate of every plate at its own time ``t[b]``."""

    def rates(self, omega: torch.Tensor, psi: torch.Tensor, t: np.ndarray, kin: Kinematics,
              check: bool = False) -> tuple[torch.Tensor, np.ndarray | None]:
        """Explicit right-hand side, and with ``check`` each plate's largest speed."""

    def psi_of(self, y: torch.Tensor) -> torch.Tensor:
        """The (relative) streamfunction of vorticity ``y``."""

    def damp(self, y: torch.Tensor) -> np.ndarray:
        """Apply the sponge to ``y`` in place; the circulation removed per plate."""


@dataclass
class StepResult:
    """A step's new fields before they are committed, and what tests them."""

    omega: torch.Tensor
    psi: torch.Tensor
    f: torch.Tensor | None
    removed: np.ndarray
    speed: np.ndarray
    finite: np.ndarray


class IFHERK:
    """Scheme A of Liska & Colonius (2016) on one grid and time step.

    Parameters
    ----------
    dt : float
        Time step.
    half_if : IntegratingFactor
        Half a step's integrating factor, in the field precision.
    projection : Projection or None
        The stages' no-slip solve (None: unbounded flow, no constraint).
    frame : BodyFrame
        The plates' frame (the first stage's force is turned into the last's frame).
    """

    def __init__(self, dt: float, half_if: IntegratingFactor, projection: Projection | None,
                 frame: BodyFrame) -> None:
        self.dt, self.half_if, self.projection, self.frame = dt, half_if, projection, frame

    def step(self, model: Model, omega: torch.Tensor, psi: torch.Tensor, t: np.ndarray,
             force_definition: str = "step") -> StepResult:
        """One step of every plate from ``omega``, ``psi`` at times ``t``."""
        if self.projection is None:
            return self._step_unconstrained(model, omega, psi, t)
        dt, h, proj, ref = self.dt, self.half_if.apply, self.projection, model.ref
        cw = (slice(None), *proj.ops.corr_win)
        k_half, k_end = model.kinematics(t + 0.5 * dt), model.kinematics(t + dt)
        y = omega
        n0, speed = model.rates(y, psi, t, model.kinematics(t), check=True)
        p = h(y)
        q = h(n0)
        # (torch.add with alpha: one pass per term instead of a scale and an add)
        y1 = torch.add(p, q, alpha=dt * _A11)
        z1, corr1, psi1 = proj.project(y1, k_half, "half", ref)
        k1 = q
        k1[cw] += corr1 * (1.0 / (dt * _A11))
        n1, _ = model.rates(y1, psi1, t + 0.5 * dt, k_half)
        y2 = h(torch.add(p, k1, alpha=dt * _A21).add_(n1, alpha=dt * _A22))
        z2, _, psi2 = proj.project(y2, k_end, "half", ref)
        n2, _ = model.rates(y2, psi2, t + dt, k_end)
        k2 = n1
        k2[cw] += proj.correction(z2, proj.ops.cr) * (1.0 / (dt * _A22))
        y3 = h(torch.add(p, k1, alpha=dt * _A31).add_(k2, alpha=dt * _A32))
        y3.add_(n2, alpha=dt * _A33)
        removed = model.damp(y3)  # before the last projection: the step ends with no slip
        z3, _, psi3 = proj.project(y3, k_end, "zero", ref)
        f = self.step_force(z1, z2, z3, (k_half[0], k_end[0]), force_definition)
        finite = (torch.isfinite(f).all(dim=1) & torch.isfinite(y3.sum(dim=(-2, -1)))).cpu()
        return StepResult(y3, psi3, f, removed, speed, finite.numpy())

    def _step_unconstrained(self, model: Model, omega: torch.Tensor, psi: torch.Tensor,
                            t: np.ndarray) -> StepResult:
        """The same scheme with no body (no constraint force)."""
        dt, h = self.dt, self.half_if.apply
        k_half, k_end = model.kinematics(t + 0.5 * dt), model.kinematics(t + dt)
        y = omega
        p = h(y)
        n0, speed = model.rates(y, psi, t, model.kinematics(t), check=True)
        k1 = h(n0)
        y1 = p + (dt * _A11) * k1
        n1, _ = model.rates(y1, model.psi_of(y1), t + 0.5 * dt, k_half)
        y2 = h(p + (dt * _A21) * k1 + (dt * _A22) * n1)
        n2, _ = model.rates(y2, model.psi_of(y2), t + dt, k_end)
        y3 = h(p + (dt * _A31) * k1 + (dt * _A32) * n1) + (dt * _A33) * n2
        removed = model.damp(y3)
        finite = torch.isfinite(y3.sum(dim=(-2, -1))).cpu().numpy()
        return StepResult(y3, model.psi_of(y3), None, removed, speed, finite)

    def step_force(self, z1: torch.Tensor, z2: torch.Tensor, z3: torch.Tensor,
                   angles: tuple[np.ndarray, np.ndarray],
                   definition: str = "step") -> torch.Tensor:
        """Constraint force of the step just taken (body components at its end), (B, 2n).

        Each stage's multiplier enters the new vorticity with its weight in the last row
        of the tableau, and the integrating factor conserves the vorticity impulse, so
        this combination is exactly the momentum the step gave the fluid: the force is
        minus the rate of change of the impulse (tested). Stage 1 acted in the body frame
        of half a step earlier: ``angles`` holds every plate's angle at the middle and at
        the end of the step. The last stage's multiplier on its own (``definition`` =
        "last-stage", solver revision 1) is short of it by roughly O((nu dt/dx^2)^2),
        1.6 % at nu dt/dx^2 = 0.27 (benchmarks/force_balance.py), an error that grows
        under refinement at fixed dt/dx.
        """
        if definition not in FORCE_DEFINITIONS:
            raise ValueError(f"force_definition must be one of {FORCE_DEFINITIONS}, got "
                             f"{definition!r}")
        if definition == "last-stage":
            return z3 * (1.0 / (self.dt * _A33))
        a1, a3 = angles
        if not np.array_equal(a1, a3):
            z1 = self.frame.rotate_multipliers(z1, a1 - a3)
        return ((_A31 / _A11) * z1 + (_A32 / _A22) * z2 + z3) * (1.0 / self.dt)


def blow_up(speed: float, finite: bool, dt: float, dx: float) -> str | None:
    """Why a plate's step is taken to have blown up (its local Courant number, or
    non-finite fields), or None if it did not."""
    courant = speed * dt / dx
    if not courant < BLOWUP_CFL:
        return f"local Courant number {courant:.3g} (max speed {speed:.3g})"
    if not finite:
        return "non-finite vorticity or force"
    return None

