"""Linear control design on the thin-airfoil plate models: the stable gain range of the P
law, closed-loop poles and LQG / mixed-sensitivity (H-infinity) controllers (`analysis`).

The models themselves live in `gustctrl.aero` (one layer down, beside the flow solver);
their names are re-exported here for convenience. The fit of a model to the IBPM plant
and the IBPM-versus-linear comparison are studies (`gustctrl.studies.linear_fit`,
`gustctrl.studies.linear_compare`).
"""

from gustctrl.aero import (
    PRESETS,
    AeroModel,
    LagModel,
    discretize,
    fit_theodorsen,
    gust_upwash,
    plate_model,
    theodorsen,
)

__all__ = ["PRESETS", "AeroModel", "LagModel", "discretize", "fit_theodorsen", "gust_upwash",
           "plate_model", "theodorsen"]
