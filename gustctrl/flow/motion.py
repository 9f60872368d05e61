"""Rigid pitching kinematics of the body about a pivot fixed in the lab.

A motion returns (alpha, alpha_dot, alpha_ddot) at any time; alpha is positive
counter-clockwise (nose down for a flow along +x). The solver uses the angle and rate
only, so the acceleration may jump between control steps.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

__all__ = ["FixedAngle", "Motion", "PitchRamp", "PrescribedPitch", "ZeroOrderHoldPitch"]


class Motion:
    """Base class: pitch kinematics as a function of time."""

    def __call__(self, t: float) -> tuple[float, float, float]:
        raise NotImplementedError

    def get_state(self) -> dict:
        return {}

    def set_state(self, state: dict) -> None:
        pass


@dataclass
class FixedAngle(Motion):
    """A plate held at a constant angle ``alpha`` (radians)."""

    alpha: float = 0.0

    def __call__(self, t: float) -> tuple[float, float, float]:
        return self.alpha, 0.0, 0.0

    def get_state(self) -> dict:
        return {"type": "fixed", "alpha": self.alpha}


class PrescribedPitch(Motion):
    """Pitch given by user functions alpha(t), alpha_dot(t), alpha_ddot(t)."""

    def __init__(
        self,
        alpha: Callable[[float], float],
        alpha_dot: Callable[[float], float],
        alpha_ddot: Callable[[float], float] | None = None,
    ):
        self.alpha, self.alpha_dot = alpha, alpha_dot
        self.alpha_ddot = alpha_ddot or (lambda t: 0.0)

    def __call__(self, t: float) -> tuple[float, float, float]:
        return float(self.alpha(t)), float(self.alpha_dot(t)), float(self.alpha_ddot(t))

    def get_state(self) -> dict:
        return {"type": "prescribed"}


@dataclass
class PitchRamp(Motion):
    """Constant ``alpha_ddot`` from rest, starting at ``t_start`` (a step in alpha_ddot)."""

    alpha_ddot: float = 1.0
    t_start: float = 0.0
    alpha0: float = 0.0

    def __call__(self, t: float) -> tuple[float, float, float]:
        tau = t - self.t_start
        if tau <= 0:
            return self.alpha0, 0.0, 0.0
        return self.alpha0 + 0.5 * self.alpha_ddot * tau**2, self.alpha_ddot * tau, self.alpha_ddot

    def get_state(self) -> dict:
        return {
            "type": "ramp",
            "alpha_ddot": self.alpha_ddot,
            "t_start": self.t_start,
            "alpha0": self.alpha0,
        }


class ZeroOrderHoldPitch(Motion):
    """Piecewise-constant alpha_ddot, integrated exactly; set by a controller each step.

    ``hold(t, alpha_ddot)`` starts a new segment at time ``t`` from the current angle and
    rate, which are continuous across segments.
    """

    def __init__(self, alpha: float = 0.0, alpha_dot: float = 0.0, t0: float = 0.0):
        self.t0, self.alpha0, self.alpha_dot0, self.alpha_ddot = t0, alpha, alpha_dot, 0.0

    def __call__(self, t: float) -> tuple[float, float, float]:
        tau = t - self.t0
        a = self.alpha0 + self.alpha_dot0 * tau + 0.5 * self.alpha_ddot * tau**2
        return a, self.alpha_dot0 + self.alpha_ddot * tau, self.alpha_ddot

    def hold(self, t: float, alpha_ddot: float) -> None:
        if not math.isfinite(alpha_ddot):
            raise ValueError(f"alpha_ddot must be finite, got {alpha_ddot!r}")
        a, ad, _ = self(t)
        self.t0, self.alpha0, self.alpha_dot0, self.alpha_ddot = t, a, ad, float(alpha_ddot)

    def get_state(self) -> dict:
        return {
            "type": "zoh",
            "t0": self.t0,
            "alpha0": self.alpha0,
            "alpha_dot0": self.alpha_dot0,
            "alpha_ddot": self.alpha_ddot,
        }

    def set_state(self, state: dict) -> None:
        self.t0, self.alpha0 = state["t0"], state["alpha0"]
        self.alpha_dot0, self.alpha_ddot = state["alpha_dot0"], state["alpha_ddot"]
