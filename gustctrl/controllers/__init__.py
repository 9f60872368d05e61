"""Lift controllers behind one interface: no control, P, PID, linear systems, open loop.

Every controller implements the `Controller` protocol (``reset()``, ``__call__(measurement)
-> alpha_ddot``, ``dt_control``, ``check_plant``/``bind``, ``spec()``) and can be named by
a serialisable spec (`controller_from_spec("p:kp=60")`). Trained policies and ONNX
controllers from other modules register their own spec types with `register_controller`.
"""

from gustctrl.controllers.base import DT_CONTROL, BaseController, Controller, Reference
from gustctrl.controllers.basic import PID, NoControl, OpenLoop, P
from gustctrl.controllers.spec import (
    canonical_spec,
    controller_from_spec,
    format_spec,
    parse_spec,
    register_controller,
    registered_types,
)


def __getattr__(name: str):
    # python-control is slow to import; load LinearController only when asked for.
    if name == "LinearController":
        from gustctrl.controllers.linear import LinearController

        return LinearController
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "DT_CONTROL",
    "PID",
    "BaseController",
    "Controller",
    "LinearController",
    "NoControl",
    "OpenLoop",
    "P",
    "Reference",
    "canonical_spec",
    "controller_from_spec",
    "format_spec",
    "parse_spec",
    "register_controller",
    "registered_types",
]
