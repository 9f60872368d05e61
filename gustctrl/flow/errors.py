"""Exceptions raised by the flow solver."""

from __future__ import annotations

__all__ = ["SolverDivergedError", "StabilityError"]


class SolverDivergedError(RuntimeError):
    """The solution became non-finite or blew up; the solver state is left at the last good step."""

    def __init__(self, step: int, t: float, reason: str):
        self.step = step
        self.t = t
        self.reason = reason
        super().__init__(f"flow solver diverged at step {step} (t = {t:.6g}): {reason}")


class StabilityError(ValueError):
    """A time step or grid that the time-marching scheme cannot integrate stably."""
