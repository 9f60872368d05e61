"""Classical controllers: no control, the paper's P law, a discrete PID, and open loop.

Sign convention: positive alpha is nose down, so a positive lift error calls for a
positive pitch acceleration, and the paper's law alpha_ddot = Kp (C_L - C_Lref) regulates
with Kp > 0. The PID keeps the same sign on each of its terms.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from gustctrl.controllers.base import (
    DT_CONTROL,
    BaseController,
    Reference,
    _finite_float,
    check_dt,
)
from gustctrl.plant.base import Measurement, Plant

__all__ = ["PID", "NoControl", "OpenLoop", "P"]

RefLike = float | Callable[[float], float] | Sequence[float] | np.ndarray | Reference


class NoControl(BaseController):
    """alpha_ddot = 0 always (the plate is held at alpha = 0 unless the plant drifts)."""

    type_name = "none"
    dt_control = None

    def reset(self) -> None:
        pass

    def __call__(self, measurement: Measurement) -> float:
        return 0.0

    def spec(self) -> dict[str, Any]:
        return {"type": self.type_name}


class P(BaseController):
    """The paper's proportional law, alpha_ddot = Kp (C_L - C_Lref(t)) (eq. Pcontrol).

    Parameters
    ----------
    kp : float
        Proportional gain; > 0 regulates (positive alpha is nose down).
    cl_ref : float, callable or array_like
        Lift reference, see `Reference`.
    dt_control : float, optional
        Control step the gain was tuned for; None (default) runs at any step, since the
        law itself has no dynamics.
    """

    type_name = "p"

    def __init__(self, kp: float, cl_ref: RefLike = 0.0, dt_control: float | None = None) -> None:
        self.kp = _finite_float(kp, "kp")
        self.reference = Reference(cl_ref)
        self.dt_control = check_dt(dt_control)

    def reset(self) -> None:
        pass

    def __call__(self, measurement: Measurement) -> float:
        return self.kp * (float(measurement.cl) - self.reference(measurement.t))

    def spec(self) -> dict[str, Any]:
        return {"type": self.type_name, "kp": self.kp, "cl_ref": self.reference.to_spec(),
                "dt_control": self.dt_control}


class PID(BaseController):
    """Discrete PID on the lift error with a filtered derivative and back-calculation.

    With e_k = C_L,k - C_Lref(t_k) and y_k = C_L,k, the output at step k is

        v_k = kp e_k + I_k + D_k,        u_k = sat(v_k),
        D_k = (tf D_{k-1} + kd (y_k - y_{k-1})) / (tf + dt),
        I_{k+1} = I_k + dt (ki e_k + kt (u_k - v_k)).

    The derivative acts on the measurement, not the error, so a step in C_Lref gives no
    derivative kick; it is the backward-Euler discretisation of kd s / (tf s + 1), stable
    for every tf >= 0 (tf = 0 is a plain backward difference). The integrator is forward
    Euler, so I_k only holds errors up to step k-1; when the output saturates, the
    back-calculation term bleeds the excess ``u - v`` off the integrator at rate kt
    (anti-windup).

    Parameters
    ----------
    kp, ki, kd : float
        Gains; ``ki, kd >= 0``. ``alpha_ddot = kp e + ki int(e) + kd dy/dt``.
    tf : float
        Derivative filter time constant (>= 0), default one control step.
    kt : float, optional
        Back-calculation (tracking) gain, in [0, 1/dt]. Default: 1/T_t with Åström's
        rule T_t = sqrt(T_i T_d) (T_t = T_i when kd = 0), capped at 1/dt. Unused when
        ki = 0 (then there is nothing to wind up, and kt must stay 0 so that
        saturation does not leave a permanent offset).
    cl_ref : float, callable or array_like
        Lift reference.
    dt_control : float
        Control step the discretisation uses (default 0.03); plants with another step
        are refused.
    limits : (float, float), optional
        Saturation limits for the anti-windup. Default: the plant's ``action_limits``,
        taken in `bind`. Limits given here must lie within the plant's. Before any
        `bind` and without limits the PID runs unsaturated.
    bumpless : bool
        If True (default), the first output after `reset` equals the action applied over
        the previous step (``measurement.action``, 0 at the start of a run) by
        initialising the integrator, so switching a PID in mid-run does not kick the
        actuator. Needs ki > 0; the derivative never kicks, since its filter starts from
        the first measurement.
    track_applied : bool
        If True, the back-calculation tracks the action the plant reports it applied
        (``measurement.action`` of the next call) instead of the PID's own output:
        ``I_{k+1} = I_k + dt (ki e_k + kt (a_k - v_k))``. Driving the plant itself the two
        are the same (a_k = u_k, to round-off). Run beside another controller, as the
        expert labelling a policy's episodes (DAgger), the integrator then follows the
        actions that were applied, so with kt = 1/dt its output depends only on the last
        applied action and the newest lifts: ``u_k = sat(a_{k-1} + kp (e_k - e_{k-1}) +
        dt ki e_{k-1} + D_k - D_{k-1})``, which an observation window holding the applied
        action can represent. Default False (the classical form).
    """

    type_name = "pid"

    def __init__(self, kp: float, ki: float = 0.0, kd: float = 0.0, tf: float | None = None,
                 kt: float | None = None, cl_ref: RefLike = 0.0,
                 dt_control: float = DT_CONTROL, limits: Sequence[float] | None = None,
                 bumpless: bool = True, track_applied: bool = False) -> None:
        self.dt_control = check_dt(dt_control, allow_none=False)
        dt = self.dt_control
        self.kp = _finite_float(kp, "kp")
        self.ki = _nonneg(ki, "ki")
        self.kd = _nonneg(kd, "kd")
        self.tf = dt if tf is None else _nonneg(tf, "tf")
        if kt is None:
            kt = self._default_kt()
        self.kt = _nonneg(kt, "kt")
        if self.kt * dt > 1.0 + 1e-12:
            raise ValueError(
                f"kt must lie in [0, 1/dt_control] = [0, {1.0 / dt:g}] so that the "
                f"back-calculation does not overshoot, got {kt!r}"
            )
        if self.ki == 0.0 and self.kt != 0.0:
            raise ValueError(f"kt must be 0 when ki = 0 (no integrator to unwind), got kt = {kt!r}")
        self.reference = Reference(cl_ref)
        self._limits_given = limits is not None
        self.limits = _check_limits(limits) if limits is not None else None
        self.bumpless = bool(bumpless)
        if not isinstance(track_applied, bool):
            raise ValueError(f"track_applied must be true or false, got {track_applied!r}")
        self.track_applied = track_applied
        self.reset()

    def _default_kt(self) -> float:
        if self.ki == 0.0:
            return 0.0
        if self.kp == 0.0:
            return 1.0 / self.dt_control
        ti = abs(self.kp) / self.ki
        tt = math.sqrt(ti * abs(self.kd / self.kp)) if self.kd > 0 else ti
        return min(1.0 / tt, 1.0 / self.dt_control) if tt > 0 else 1.0 / self.dt_control

    # -- plant -------------------------------------------------------------------------
    def check_plant(self, plant: Plant) -> None:
        super().check_plant(plant)
        if self._limits_given:
            lo, hi = plant.action_limits
            if self.limits[0] < lo or self.limits[1] > hi:
                raise ValueError(
                    f"PID limits {self.limits} must lie within the plant's action_limits "
                    f"{tuple(plant.action_limits)}, or the anti-windup tracks a saturation "
                    "that never happens"
                )

    def bind(self, plant: Plant) -> None:
        """Check the plant and, unless limits were given, adopt its saturation limits."""
        self.check_plant(plant)
        if not self._limits_given:
            self.limits = _check_limits(plant.action_limits)

    # -- loop --------------------------------------------------------------------------
    def reset(self) -> None:
        self._integral = 0.0
        self._deriv = 0.0
        self._y_prev: float | None = None
        self._v_prev: float | None = None  # unsaturated output awaiting its applied action

    @property
    def state(self) -> dict[str, float | None]:
        """Integrator, filtered derivative, previous measurement and, with ``track_applied``,
        the unsaturated output whose back-calculation waits for its applied action
        (read-only copy)."""
        return {"integral": self._integral, "derivative": self._deriv, "y_prev": self._y_prev,
                "v_prev": self._v_prev}

    def __call__(self, measurement: Measurement) -> float:
        dt = self.dt_control
        y = float(measurement.cl)
        e = y - self.reference(measurement.t)
        p = self.kp * e
        first = self._y_prev is None
        if first:
            self._deriv = 0.0
            if self.bumpless and self.ki > 0.0:
                self._integral = self._saturate(float(measurement.action)) - p
        else:
            self._deriv = (self.tf * self._deriv + self.kd * (y - self._y_prev)) / (self.tf + dt)
            if self._v_prev is not None:
                self._integral += dt * self.kt * (float(measurement.action) - self._v_prev)
        v = p + self._integral + self._deriv
        u = self._saturate(v)
        if self.ki > 0.0:
            if self.track_applied:
                # the back-calculation waits for the action the plant applied (next call)
                self._integral += dt * self.ki * e
                self._v_prev = v
            else:
                self._integral += dt * (self.ki * e + self.kt * (u - v))
        self._y_prev = y
        return u

    def _saturate(self, v: float) -> float:
        if self.limits is None:
            return v
        return min(max(v, self.limits[0]), self.limits[1])

    def window_weights(self, length: int) -> np.ndarray:
        """This PID as a function of a window of lifts and the last applied action.

        With full back-calculation that tracks the applied action (``kt = 1/dt``,
        ``track_applied``) and zero reference, the unsaturated output is the velocity form

            v_k = a_{k-1} + kp (y_k - y_{k-1}) + dt ki y_{k-1} + D_k - D_{k-1},

        and D_k, the filtered derivative, is a fixed linear function of the lifts (its
        memory shrinks by tf / (tf + dt) per step). Returns ``w`` of shape ``(length,)``
        with v_k = a_{k-1} + w @ [y_{k-length+1}, ..., y_k] (oldest first, as in an
        `ObservationWindow`), the derivative started from zero at the window's oldest
        lift. From the second call after `reset` on, this equals the PID's output to the
        truncated derivative memory, (tf / (tf + dt))^(length - 1) of D; at the first call
        the bumpless PID returns a_{-1} and a window padded by repetition gives a_{-1} +
        dt ki y_0. A residual policy puts this law under its learned correction
        (the ``residual`` variant, `gustctrl.rl.variants.residual`).
        """
        if isinstance(length, bool) or not isinstance(length, int) or length < 2:
            raise ValueError(f"length must be an integer >= 2, got {length!r}")
        if abs(self.kt * self.dt_control - 1.0) > 1e-9 or self.ki == 0.0:
            raise ValueError(f"window_weights needs ki > 0 and kt = 1/dt_control "
                             f"({1.0 / self.dt_control:g}), got ki = {self.ki:g}, kt = "
                             f"{self.kt:g}: only then is the PID a function of the window")
        if self.reference.constant != 0.0:  # a constant 0, not a callable or samples
            raise ValueError("window_weights needs the reference C_Lref = 0")
        dt = self.dt_control
        c, b = self.tf / (self.tf + dt), self.kd / (self.tf + dt)
        eye = np.eye(length)
        d_prev = d = np.zeros(length)   # D_j as coefficients over the window's lifts
        for j in range(1, length):
            d_prev, d = d, c * d + b * (eye[j] - eye[j - 1])
        w = d - d_prev
        w[-1] += self.kp
        w[-2] += dt * self.ki - self.kp
        return w

    def spec(self) -> dict[str, Any]:
        return {
            "type": self.type_name, "kp": self.kp, "ki": self.ki, "kd": self.kd, "tf": self.tf,
            "kt": self.kt, "cl_ref": self.reference.to_spec(), "dt_control": self.dt_control,
            "limits": list(self.limits) if self._limits_given else None,
            "bumpless": self.bumpless,
            # only when set, so the specs (and cache keys) of classical PIDs stay as they were
            **({"track_applied": True} if self.track_applied else {}),
        }


class OpenLoop(BaseController):
    """A prescribed alpha_ddot sequence: the k-th call after `reset` returns ``actions[k]``.

    Parameters
    ----------
    actions : array_like
        The commands, one per control step.
    fill : float
        Returned once the sequence is exhausted (default 0).
    dt_control : float, optional
        Control step the sequence was written for (None: any).
    """

    type_name = "openloop"

    def __init__(self, actions: Sequence[float] | np.ndarray, fill: float = 0.0,
                 dt_control: float | None = None) -> None:
        a = np.asarray(actions, dtype=float).ravel()
        if not np.all(np.isfinite(a)):
            raise ValueError("actions must all be finite numbers")
        self.actions = a
        self.fill = _finite_float(fill, "fill")
        self.dt_control = check_dt(dt_control)
        self.reset()

    def reset(self) -> None:
        self._k = 0

    def __call__(self, measurement: Measurement) -> float:
        k = self._k
        self._k += 1
        return float(self.actions[k]) if k < self.actions.size else self.fill

    def spec(self) -> dict[str, Any]:
        return {"type": self.type_name, "actions": [float(v) for v in self.actions],
                "fill": self.fill, "dt_control": self.dt_control}


def _nonneg(value: Any, name: str) -> float:
    x = _finite_float(value, name)
    if x < 0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return x


def _check_limits(limits: Sequence[float]) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in limits)
    except (TypeError, ValueError):
        raise ValueError(f"limits must be a pair (low, high), got {limits!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"limits must be finite with low < high, got {limits!r}")
    return lo, hi
