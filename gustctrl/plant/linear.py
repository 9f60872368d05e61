"""Linear unsteady-aerodynamics plants: the thin-airfoil (Theodorsen / Wagner / Kussner)
model of gustctrl.aero.models behind the common `Plant` interface.

The continuous model is sampled exactly at the control step (zero-order hold on the pitch
acceleration, piecewise-linear upwash between samples at the solver's rate); the gust
upwash of the sequence is precomputed at reset, in chunks, so a step is a few small
matrix-vector products. Saturation, the pitch-limit ending, the end-of-step measurement
timing and the gusts accepted (inside the paper grid's box, `GustSequence.validate_in_box`)
are those of the IBPM plant.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gustctrl.aero.gust_upwash import gust_upwash
from gustctrl.aero.models import (
    DEFAULT_SENSORS,
    AeroModel,
    SampledModel,
    discretize,
    plate_model,
    resolve_model,
)
from gustctrl.flow.grid import PAPER_GRID
from gustctrl.gusts import Gust, GustSequence
from gustctrl.plant.base import Measurement, PitchLimitReached, Plant, pivot_offset

__all__ = ["LinearPlant", "LinearPlantState"]

# Upwash is precomputed this many control steps at a time.
_CHUNK_STEPS = 100


class _GustForcing:
    """Upwash samples of one gust sequence and their per-step contribution to the state.

    Values only ever get appended (deterministically), so snapshots may share this object.
    """

    def __init__(self, gusts: GustSequence, model: SampledModel, nu: float,
                 point: tuple[float, float]) -> None:
        self.gusts = gusts
        self.model = model
        self.nu = nu
        self.point = point
        self.w = np.zeros(0)                # upwash at t = i dt / substeps
        self.forcing = np.zeros((0, model.Ad.shape[0]))   # G @ w-window, per step
        self._extend(_CHUNK_STEPS)

    def _extend(self, n_steps: int) -> None:
        m, n = self.model, self.model.substeps
        have = self.forcing.shape[0]
        i0 = len(self.w)
        i1 = (have + n_steps) * n + 1
        t = np.arange(i0, i1) * (m.dt / n)
        self.w = np.concatenate([self.w, gust_upwash(self.gusts, t, self.point, nu=self.nu)])
        idx = (have + np.arange(n_steps))[:, None] * n + np.arange(n + 1)[None, :]
        self.forcing = np.concatenate([self.forcing, self.w[idx] @ m.G.T])

    def step(self, k: int) -> tuple[np.ndarray, float]:
        """State forcing over step k and the upwash at its end."""
        if k >= self.forcing.shape[0]:
            self._extend(_CHUNK_STEPS)
        return self.forcing[k], float(self.w[(k + 1) * self.model.substeps])


@dataclass(frozen=True)
class LinearPlantState:
    """A snapshot of a `LinearPlant` (the state vector is a private copy)."""

    x: np.ndarray
    k: int
    cut: bool
    gusts: _GustForcing | None


class LinearPlant(Plant):
    """Thin-airfoil pitching-plate plant with Wagner and Kussner lags.

    Parameters
    ----------
    pivot : "mid", "quarter" or float
        Pitch axis, as distance d from mid-chord (chords, positive downstream).
    model : preset name or AeroModel
        "classical" (Jones' Wagner, two-term Kussner), "classical-k3", "br" (fourth-order
        fit of C(k), three-term Kussner), "fitted" (coefficients fitted to the IBPM plant
        at Re = 200, `gustctrl.studies.linear_fit`) or any `AeroModel`. The gust upwash is taken
        at the model's ``gust_point`` on the chord line.
    dt_control : float
        Control step; the pitch acceleration is held constant over it.
    action_limits : (low, high)
        Saturation of the pitch acceleration.
    sensor_positions : sequence of float or None
        Pressure-jump sensor positions from mid-chord; None gives the paper's ten taps.
    alpha_limit : float
        The run ends when |alpha| exceeds this.
    gust_substeps : int
        Upwash samples per control step (linear in between); 5 = the solver step 0.006.
    nu : float
        Viscosity 1/Re used for the gusts' spreading (0: inviscid).
    """

    def __init__(self, pivot: str | float = "mid", model: str | AeroModel = "classical",
                 dt_control: float = 0.03, action_limits: tuple[float, float] = (-10.0, 10.0),
                 sensor_positions: Sequence[float] | None = None,
                 alpha_limit: float = math.pi / 4, gust_substeps: int = 5,
                 nu: float = 1.0 / 200.0) -> None:
        self.pivot = pivot_offset(pivot)
        self.model = resolve_model(model)
        if not (isinstance(dt_control, int | float) and math.isfinite(dt_control)
                and dt_control > 0):
            raise ValueError(f"dt_control must be a finite number > 0, got {dt_control!r}")
        try:
            lo, hi = (float(v) for v in action_limits)
        except (TypeError, ValueError):
            raise ValueError(
                f"action_limits must be a pair (low, high), got {action_limits!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(
                f"action_limits must be finite with low < high, got {action_limits!r}")
        if not (isinstance(alpha_limit, int | float) and alpha_limit > 0
                and math.isfinite(alpha_limit)):
            raise ValueError(f"alpha_limit must be a finite number > 0, got {alpha_limit!r}")
        if not (isinstance(nu, int | float) and math.isfinite(nu) and nu >= 0):
            raise ValueError(f"nu must be a finite number >= 0, got {nu!r}")
        self.dt_control = float(dt_control)
        self.action_limits = (lo, hi)
        self.alpha_limit = float(alpha_limit)
        self.nu = float(nu)
        positions = DEFAULT_SENSORS if sensor_positions is None else sensor_positions
        self.continuous_system = plate_model(self.pivot, self.model, positions)
        self.sensor_positions = np.asarray(positions, dtype=float).copy()
        self.sampled = discretize(self.continuous_system, self.dt_control, gust_substeps)
        # the gust is evaluated on the chord line of the plate at alpha = 0 (linear theory)
        self.upwash_point = (float(self.model.gust_point), 0.0)
        self._x: np.ndarray | None = None
        self._k = 0
        self._cut = False
        self._gusts: _GustForcing | None = None

    # -- Plant interface ----------------------------------------------------------------
    @property
    def t(self) -> float:
        return self._k * self.dt_control

    def reset(self, gusts: GustSequence | None = None) -> Measurement:
        if gusts is not None and not isinstance(gusts, GustSequence):
            if isinstance(gusts, Gust):
                gusts = GustSequence((gusts,))
            elif isinstance(gusts, list | tuple):
                gusts = GustSequence(tuple(gusts))
            else:
                raise TypeError(f"gusts must be a GustSequence or None, got {type(gusts).__name__}")
        if gusts:
            # The IBPM plant's box: both plants refuse the same gusts (the thin-airfoil
            # upwash itself has no box, but a gust the flow solver cuts off is no Table I gust).
            gusts.validate_in_box(PAPER_GRID.xlim, PAPER_GRID.ylim)
        forcing = (_GustForcing(gusts, self.sampled, self.nu, self.upwash_point)
                   if gusts else None)
        self._gusts = forcing
        self._x = np.zeros(self.sampled.Ad.shape[0])
        self._k = 0
        self._cut = False
        w0 = float(forcing.w[0]) if forcing else 0.0
        return self._finite(self._measure(0.0, w0), 0)

    def step(self, alpha_ddot: float) -> tuple[Measurement, bool]:
        if self._x is None:
            raise RuntimeError("LinearPlant.step called before reset()")
        if self._cut:
            raise PitchLimitReached(
                f"the run ended at the pitch limit |alpha| > {self.alpha_limit}; call reset()")
        _, a = self._check_action(alpha_ddot)
        m = self.sampled
        if self._gusts is not None:
            forcing, w_end = self._gusts.step(self._k)
            with np.errstate(over="ignore", invalid="ignore"):  # reported by _finite
                x = m.Ad @ self._x + m.Ba * a + forcing
        else:
            w_end = 0.0
            with np.errstate(over="ignore", invalid="ignore"):
                x = m.Ad @ self._x + m.Ba * a
        meas = self._finite(self._measure(a, w_end, x, self._k + 1), self._k + 1)
        self._x = x  # kept only once the step is known to be finite
        self._k += 1
        self._cut = abs(meas.alpha) > self.alpha_limit
        return meas, self._cut

    def snapshot(self) -> LinearPlantState:
        if self._x is None:
            raise RuntimeError("LinearPlant.snapshot called before reset()")
        return LinearPlantState(self._x.copy(), self._k, self._cut, self._gusts)

    def restore(self, state: LinearPlantState) -> None:
        if not isinstance(state, LinearPlantState):
            raise TypeError(f"state must be a LinearPlantState from snapshot(), got "
                            f"{type(state).__name__}")
        if state.x.shape != self.sampled.Ad.shape[:1]:
            raise ValueError(f"state has {state.x.shape[0]} states, this plant has "
                             f"{self.sampled.Ad.shape[0]} (snapshot of another plant?)")
        if state.gusts is not None and state.gusts.model is not self.sampled:
            raise ValueError("snapshot was taken on another LinearPlant")
        self._x = state.x.copy()
        self._k = int(state.k)
        self._cut = bool(state.cut)
        self._gusts = state.gusts

    def config(self) -> dict[str, Any]:
        return {
            "plant": "linear",
            "pivot": self.pivot,
            "model": self.model.to_dict(),
            "dt_control": self.dt_control,
            "action_limits": list(self.action_limits),
            "sensor_positions": [float(v) for v in self.sensor_positions],
            "alpha_limit": self.alpha_limit,
            "gust_substeps": self.sampled.substeps,
            "nu": self.nu,
            "upwash_point": list(self.upwash_point),
        }

    # -- helpers ------------------------------------------------------------------------
    def _measure(self, a: float, w: float, x: np.ndarray | None = None,
                 k: int | None = None) -> Measurement:
        """The measurement of state ``x`` at step ``k`` (default: the current ones)."""
        m = self.sampled
        x = self._x if x is None else x
        t = self.t if k is None else k * self.dt_control
        with np.errstate(over="ignore", invalid="ignore"):  # reported by _finite instead
            y = m.C @ x + m.Da * a + m.Dw * w
        return Measurement(
            t=t, cdp=y[3:].copy(), cl=float(y[0]), cd=0.0, alpha=float(y[1]),
            alpha_dot=float(y[2]), action=float(a), extra={"upwash": w},
        )
