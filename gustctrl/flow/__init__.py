"""The flow solver: grid operators and lattice Green's functions, integrating-factor
time marching, immersed bodies, and the IBPM solver that ties them together (its parts
one a module: `config`, `precision`, `frames`, `operators`, `forcing`, `projection`,
`scheme`, `reference`, `loads`, `batch_state`; `solver` puts them together).

The names below load their modules on first use, so that importing a light part
(``gustctrl.flow.grid`` for the paper's box, ``gustctrl.flow.errors``) does not bring in
torch: the deployment path of a linear plant with an ONNX controller runs without it.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "PAPER_GRID": "grid",
    "Body": "bodies",
    "FixedAngle": "motion",
    "FlowConfig": "config",
    "FlowSolver": "solver",
    "BatchedFlowSolver": "solver",
    "FlowState": "state",
    "Grid": "grid",
    "OutflowSponge": "sponge",
    "PitchRamp": "motion",
    "PrescribedPitch": "motion",
    "SolverDivergedError": "errors",
    "StabilityError": "errors",
    "StepOutput": "solver",
    "ZeroOrderHoldPitch": "motion",
    "cylinder": "bodies",
    "plate": "bodies",
    "point_body": "bodies",
    "precision": "solver",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'gustctrl.flow' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"gustctrl.flow.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
