"""Linear unsteady aerodynamics of the pitching plate: Theodorsen's function and its
rational approximations (`theodorsen`), state-space plate models (`models`), the gust
upwash of the paper's body-force gusts (`gust_upwash`), linear analysis and controller
design (`analysis`), the empirical model fitted to the IBPM plant (`fit`, on recorded
`responses`) and the IBPM-versus-linear comparison (`compare`). The plant wrapper is
`gustctrl.plant.linear.LinearPlant`."""

from gustctrl.linear.gust_upwash import gust_upwash
from gustctrl.linear.models import PRESETS, AeroModel, discretize, plate_model
from gustctrl.linear.theodorsen import LagModel, fit_theodorsen, theodorsen

__all__ = ["PRESETS", "AeroModel", "LagModel", "discretize", "fit_theodorsen", "gust_upwash",
           "plate_model", "theodorsen"]
