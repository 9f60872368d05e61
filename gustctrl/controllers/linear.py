"""A controller that runs any discrete python-control system on a selection of measurements.

This is how linear-model designs (LQG, H2/H-infinity, loop-shaped compensators) enter the
common closed loop: design on a model, discretise at the plant's control step, wrap.

Inputs are named signals of the `Measurement` (see `INPUT_SIGNALS`); the system's single
output is alpha_ddot. Sign conventions follow the plant's: positive alpha is nose down.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from typing import Any

import numpy as np

from gustctrl.controllers.base import BaseController, Reference
from gustctrl.plant.base import Measurement, Plant

__all__ = ["INPUT_SIGNALS", "LinearController"]

#: Signals a `LinearController` can read, in the order given by ``inputs``.
#: ``cdp`` and ``observation`` expand to several inputs (all sensors; the paper's
#: observation [C_dp(1..n), C_L, alpha]); ``cdp[i]`` is sensor i (0-based); ``action``
#: is the pitch acceleration applied over the previous step (an estimator's plant input).
INPUT_SIGNALS = ("error", "cl", "cd", "alpha", "alpha_dot", "action", "cdp", "cdp[i]",
                 "observation")

_SCALARS = ("error", "cl", "cd", "alpha", "alpha_dot", "action")
_CDP_ITEM = re.compile(r"^cdp\[(\d+)\]$")


class LinearController(BaseController):
    """Discrete linear time-invariant controller u -> alpha_ddot.

    ``x_{k+1} = A x_k + B u_k``, ``alpha_ddot_k = C x_k + D u_k``, with u_k the selected
    signals of measurement k; x starts at 0 on `reset`.

    Parameters
    ----------
    sys : control.StateSpace or control.TransferFunction
        A discrete system with an explicit sampling time ``sys.dt`` (the control step it
        was designed for) and one output. Transfer functions are converted to state space.
    inputs : sequence of str
        Signal names (`INPUT_SIGNALS`), default ``["error"]`` = C_L - C_Lref.
    cl_ref : float, callable or array_like
        Lift reference for the ``error`` input.
    """

    type_name = "linear"

    def __init__(self, sys: Any, inputs: Sequence[str] = ("error",), cl_ref: Any = 0.0) -> None:
        import control

        if isinstance(sys, control.TransferFunction):
            sys = control.tf2ss(sys)
        if not isinstance(sys, control.StateSpace):
            raise TypeError(f"sys must be a control.StateSpace or TransferFunction, got "
                            f"{type(sys).__name__}")
        if not sys.isdtime(strict=True) or sys.dt is True or sys.dt is None:
            raise ValueError(
                "sys must be discrete with an explicit sampling time equal to the plant's "
                f"control step (e.g. control.c2d(sys, 0.03, 'zoh')), got dt = {sys.dt!r}"
            )
        if sys.noutputs != 1:
            raise ValueError(f"sys must have exactly one output (alpha_ddot), got {sys.noutputs}")
        if isinstance(inputs, str):
            inputs = [inputs]
        self.inputs = [str(s) for s in inputs]
        if not self.inputs:
            raise ValueError(f"inputs must name at least one of {INPUT_SIGNALS}")
        for name in self.inputs:
            if name not in (*_SCALARS, "cdp", "observation") and not _CDP_ITEM.match(name):
                raise ValueError(f"unknown input signal {name!r}; valid: {INPUT_SIGNALS}")
        self.sys = sys
        self.dt_control = float(sys.dt)
        self.A, self.B, self.C, self.D = (np.asarray(m, dtype=float) for m in
                                          (sys.A, sys.B, sys.C, sys.D))
        for m, name in ((self.A, "A"), (self.B, "B"), (self.C, "C"), (self.D, "D")):
            if not np.all(np.isfinite(m)):
                raise ValueError(f"sys.{name} must be finite")
        self.reference = Reference(cl_ref)
        self._expandable = any(n in ("cdp", "observation") for n in self.inputs)
        if not self._expandable and len(self.inputs) != sys.ninputs:
            raise ValueError(f"sys has {sys.ninputs} inputs but inputs names {len(self.inputs)}: "
                             f"{self.inputs}")
        self.reset()

    def check_plant(self, plant: Plant) -> None:
        super().check_plant(plant)
        n = self._n_inputs(plant.n_sensors)
        if n != self.sys.ninputs:
            raise ValueError(f"inputs {self.inputs} give {n} signals on a plant with "
                             f"{plant.n_sensors} sensors, but sys has {self.sys.ninputs} inputs")
        for name in self.inputs:
            match = _CDP_ITEM.match(name)
            if match and int(match.group(1)) >= plant.n_sensors:
                raise ValueError(f"input {name!r}: the plant has sensors 0..{plant.n_sensors - 1}")

    def _n_inputs(self, n_sensors: int) -> int:
        sizes = {"cdp": n_sensors, "observation": n_sensors + 2}
        return sum(sizes.get(name, 1) for name in self.inputs)

    def reset(self) -> None:
        self._x = np.zeros(self.A.shape[0])

    def signals(self, m: Measurement) -> np.ndarray:
        """The input vector u_k that ``inputs`` selects from measurement ``m``."""
        parts: list[Any] = []
        for name in self.inputs:
            if name == "error":
                parts.append(float(m.cl) - self.reference(m.t))
            elif name == "cdp":
                parts.extend(np.asarray(m.cdp, dtype=float))
            elif name == "observation":
                parts.extend(m.observation())
            elif match := _CDP_ITEM.match(name):
                parts.append(float(m.cdp[int(match.group(1))]))
            else:
                parts.append(float(getattr(m, name)))
        u = np.asarray(parts, dtype=float)
        if u.size != self.B.shape[1]:
            raise ValueError(f"inputs {self.inputs} gave {u.size} signals, sys expects "
                             f"{self.B.shape[1]}")
        return u

    def __call__(self, measurement: Measurement) -> float:
        u = self.signals(measurement)
        y = self.C @ self._x + self.D @ u
        self._x = self.A @ self._x + self.B @ u
        return float(y[0])

    def spec(self) -> dict[str, Any]:
        return {
            "type": self.type_name,
            "A": self.A.tolist(), "B": self.B.tolist(), "C": self.C.tolist(), "D": self.D.tolist(),
            "dt": self.dt_control, "inputs": list(self.inputs), "cl_ref": self.reference.to_spec(),
        }

    @classmethod
    def from_params(cls, dt: float, A: Any = None, B: Any = None, C: Any = None, D: Any = None,
                    num: Any = None, den: Any = None, inputs: Sequence[str] = ("error",),
                    cl_ref: Any = 0.0) -> LinearController:
        """Build from a spec's parameters: state-space ``A, B, C, D`` or SISO ``num, den``."""
        import control

        if dt is None or not math.isfinite(float(dt)) or float(dt) <= 0:
            raise ValueError(f"dt must be a positive sampling time, got {dt!r}")
        if num is not None or den is not None:
            if A is not None or B is not None or C is not None:
                raise ValueError("give either A, B, C, D or num, den, not both")
            if num is None or den is None:
                raise ValueError("a transfer-function spec needs both num and den")
            sys = control.tf(np.atleast_1d(np.asarray(num, dtype=float)),
                             np.atleast_1d(np.asarray(den, dtype=float)), float(dt))
        else:
            if D is None or (A is None) != (B is None) or (A is None) != (C is None):
                raise ValueError("a state-space spec needs A, B, C and D (or only D for a "
                                 "static gain)")
            d = np.atleast_2d(np.asarray(D, dtype=float))
            if A is None or np.size(A) == 0:
                a = np.zeros((0, 0))
                b = np.zeros((0, d.shape[1]))
                c = np.zeros((d.shape[0], 0))
            else:
                a, b, c = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (A, B, C))
            sys = control.ss(a, b, c, d, float(dt))
        return cls(sys, inputs=inputs, cl_ref=cl_ref)
