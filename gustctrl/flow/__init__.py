"""The flow solver: grid operators and lattice Green's functions, integrating-factor
time marching, immersed bodies, and the IBPM solver that ties them together."""

from gustctrl.flow.bodies import Body, cylinder, plate, point_body
from gustctrl.flow.errors import SolverDivergedError, StabilityError
from gustctrl.flow.grid import PAPER_GRID, Grid
from gustctrl.flow.motion import FixedAngle, PitchRamp, PrescribedPitch, ZeroOrderHoldPitch
from gustctrl.flow.solver import FlowSolver, StepOutput
from gustctrl.flow.sponge import OutflowSponge
from gustctrl.flow.state import FlowState

__all__ = [
    "PAPER_GRID",
    "Body",
    "FixedAngle",
    "FlowSolver",
    "FlowState",
    "Grid",
    "OutflowSponge",
    "PitchRamp",
    "PrescribedPitch",
    "SolverDivergedError",
    "StabilityError",
    "StepOutput",
    "ZeroOrderHoldPitch",
    "cylinder",
    "plate",
    "point_body",
]
