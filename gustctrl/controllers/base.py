"""The controller interface: what every lift controller in gustctrl looks like from outside.

A controller is a stateful object that, given the latest `Measurement` of a plant,
returns the pitch acceleration alpha_ddot to hold over the next control step. P, PID,
linear-model designs, trained policies and ONNX files all implement the same
`Controller` protocol, so `gustctrl.sim.simulate` and `gustctrl.evaluation` treat them
alike.

Timing (see `gustctrl.plant.base`): the measurement a controller sees after step k was
taken at the end of step k, so its output is applied one step after the lift it reacts
to.

Most controllers subclass `BaseController`, which supplies the plant checks
(`check_plant`, `bind`) and the bookkeeping of the control step.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np

from gustctrl.plant.base import Measurement, Plant, require_plant

__all__ = [
    "DT_CONTROL",
    "BaseController",
    "Controller",
    "Reference",
    "check_dt",
]

#: The paper's control step (5 solver steps of 0.006).
DT_CONTROL = 0.03

# Control steps are derived from solver steps in floating point (5 * 0.006), so compare
# them with a relative tolerance rather than exactly.
_DT_RTOL = 1e-9


def check_dt(dt: float | None, name: str = "dt_control", allow_none: bool = True) -> float | None:
    """Validate a control step: a finite positive number (or None where allowed)."""
    if dt is None:
        if allow_none:
            return None
        raise ValueError(f"{name} must be a positive number, got None")
    try:
        value = float(dt)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a positive number, got {dt!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {dt!r}")
    return value


@runtime_checkable
class Controller(Protocol):
    """What `simulate` and `evaluate` need from a controller.

    Attributes
    ----------
    dt_control : float or None
        The control step the controller was designed for; None if it works at any step.
    """

    dt_control: float | None

    def reset(self) -> None:
        """Forget all internal state (integrators, filters, observation windows)."""

    def __call__(self, measurement: Measurement) -> float:
        """Return alpha_ddot for the next control step, given the latest measurement."""

    def check_plant(self, plant: Plant) -> None:
        """Raise ValueError if the controller cannot run on ``plant`` (no state change)."""

    def bind(self, plant: Plant) -> None:
        """`check_plant`, then adopt what the controller takes from the plant (limits...)."""

    def spec(self) -> dict[str, Any]:
        """A JSON-serialisable description that `controller_from_spec` turns back into it."""


class Reference:
    """A lift reference C_Lref: a constant, a function of time, or samples on the control grid.

    Parameters
    ----------
    value : float, callable or array_like
        A constant; a callable ``f(t) -> float``; or samples ``r[k]`` at the times
        ``t_k = k * dt`` (linearly interpolated between samples and held after the last).
    dt : float, optional
        Sample spacing of an array reference (default: the paper's control step 0.03).

    Notes
    -----
    Only constants and sampled references are serialisable (`to_spec`); a callable
    reference is for interactive use and cannot be evaluated in worker processes.
    """

    def __init__(self, value: float | Callable[[float], float] | Any = 0.0,
                 dt: float | None = None) -> None:
        if isinstance(value, Reference):
            self._const, self._func, self._samples, self.dt = (
                value._const, value._func, value._samples, value.dt)
            return
        self._const: float | None = None
        self._func: Callable[[float], float] | None = None
        self._samples: np.ndarray | None = None
        self.dt = check_dt(dt if dt is not None else DT_CONTROL, "reference dt")
        if isinstance(value, dict):
            self.dt = check_dt(value.get("dt", DT_CONTROL), "reference dt")
            value = value.get("values")
        if callable(value):
            self._func = value
        elif np.ndim(value) == 0:
            self._const = _finite_float(value, "cl_ref")
        else:
            samples = np.asarray(value, dtype=float)
            if samples.ndim != 1 or samples.size == 0 or not np.all(np.isfinite(samples)):
                raise ValueError("cl_ref samples must be a non-empty 1-D array of finite numbers")
            self._samples = samples

    def __call__(self, t: float) -> float:
        if self._const is not None:
            return self._const
        if self._func is not None:
            return float(self._func(float(t)))
        return float(self.samples(np.array([t]))[0])

    @property
    def constant(self) -> float | None:
        """The value of a constant reference; None for a callable or sampled one."""
        return self._const

    def samples(self, t: np.ndarray) -> np.ndarray:
        """The reference at the times ``t`` (array in, array out)."""
        t = np.asarray(t, dtype=float)
        if self._const is not None:
            return np.full(t.shape, self._const)
        if self._func is not None:
            return np.array([float(self._func(float(ti))) for ti in t.ravel()]).reshape(t.shape)
        grid = np.arange(self._samples.size) * self.dt
        return np.interp(t, grid, self._samples)

    def to_spec(self) -> float | dict[str, Any]:
        """A float for a constant, ``{"values": [...], "dt": dt}`` for samples."""
        if self._const is not None:
            return self._const
        if self._samples is not None:
            return {"values": [float(v) for v in self._samples], "dt": self.dt}
        raise TypeError(
            "a callable cl_ref cannot be serialised; pass a constant or an array of samples "
            "on the control grid to get a spec (needed by evaluate and the CLI)"
        )

    def __repr__(self) -> str:
        if self._const is not None:
            return f"Reference({self._const!r})"
        if self._func is not None:
            return f"Reference({self._func!r})"
        return f"Reference(<{self._samples.size} samples>, dt={self.dt})"


def require_controller(obj: Any, what: str = "controller") -> Any:
    """``obj`` if it has the `Controller` interface (callable, ``reset``, ``check_plant`` or
    ``bind``), else a TypeError naming ``what`` (a spec string names the way to build one)."""
    if (callable(obj) and hasattr(obj, "reset")
            and (hasattr(obj, "check_plant") or hasattr(obj, "bind"))):
        return obj
    hint = (f"; a spec string is not a controller, build one with "
            f"gustctrl.controller_from_spec({obj!r})" if isinstance(obj, str | dict) else "")
    text = repr(obj)
    text = text if len(text) <= 60 else text[:57] + "..."
    raise TypeError(f"{what} must be a Controller (e.g. gustctrl.P(kp=60)), got "
                    f"{type(obj).__name__} {text}{hint}")


class BaseController:
    """Shared plumbing for controllers: the control-step check and the default `bind`.

    Subclasses set ``dt_control`` and ``type_name`` and implement `reset`, `__call__`
    and `spec`.
    """

    #: Name under which the controller type is registered (``spec()["type"]``).
    type_name: str = ""
    dt_control: float | None = None

    def check_plant(self, plant: Plant) -> None:
        """Refuse a plant whose control step differs from ``dt_control``."""
        require_plant(plant, batch=True)
        if self.dt_control is None:
            return
        plant_dt = float(plant.dt_control)
        if not math.isclose(plant_dt, self.dt_control, rel_tol=_DT_RTOL, abs_tol=0.0):
            raise ValueError(
                f"{type(self).__name__} was designed for dt_control = {self.dt_control}, but the "
                f"plant steps dt_control = {plant_dt}; build the controller (or the plant) with "
                "the same control step"
            )

    def bind(self, plant: Plant) -> None:
        """Check the plant; the default adopts nothing from it."""
        self.check_plant(plant)

    def reset(self) -> None:
        raise NotImplementedError

    def __call__(self, measurement: Measurement) -> float:
        raise NotImplementedError

    def spec(self) -> dict[str, Any]:
        raise NotImplementedError

    def __repr__(self) -> str:
        try:
            params = {k: v for k, v in self.spec().items() if k != "type"}
        except TypeError:
            params = {}
        inner = ", ".join(f"{k}={v!r}" for k, v in params.items() if not isinstance(v, list))
        return f"{type(self).__name__}({inner})"


def _finite_float(value: Any, name: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return x
