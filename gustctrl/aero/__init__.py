"""Linear unsteady aerodynamics of the pitching plate: the physics of the linear plants.

Theodorsen's function and its rational (indicial-lag) approximations (`theodorsen`), the
continuous and sampled state-space plate models with their presets, including the model
fitted to the IBPM plant (`models`), and the upwash that the paper's body-force gusts
induce at the plate (`gust_upwash`). This package sits beside `gustctrl.flow`, below the
plants: `gustctrl.plant.linear.LinearPlant` wraps these models, control design on them is
`gustctrl.linear`, and the fit to the viscous solver is a study
(`gustctrl.studies.linear_fit`).
"""

from gustctrl.aero.gust_upwash import gust_upwash
from gustctrl.aero.models import PRESETS, AeroModel, discretize, plate_model, resolve_model
from gustctrl.aero.theodorsen import LagModel, fit_theodorsen, theodorsen

__all__ = ["PRESETS", "AeroModel", "LagModel", "discretize", "fit_theodorsen", "gust_upwash",
           "plate_model", "resolve_model", "theodorsen"]
