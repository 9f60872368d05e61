"""Reference outputs of the linear design and fit, for bit-for-bit regression tests.

`cases()` runs `gustctrl.linear.analysis.design_lqg` (both pivots, the classical and the
fitted model, with and without the pressure taps, other weights) and
`gustctrl.studies.linear_fit.fit_model` (a synthetic fit on the linear plant, with fixed
parameters, a prior and held-out runs) through the public API, so that the two functions
can be split into their steps without a change in any number they give.

Run as a script to (re)write ``tests/data/linear_reference.npz``; only do that on
purpose, from code whose outputs are the reference::

    OMP_NUM_THREADS=1 .venv/bin/python tests/linear_reference.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from solver_reference import write

from gustctrl.aero.models import AeroModel
from gustctrl.aero.theodorsen import LagModel
from gustctrl.gusts import Gust, GustSequence
from gustctrl.linear import analysis
from gustctrl.plant.linear import LinearPlant
from gustctrl.studies import linear_fit as fit
from gustctrl.studies.responses import record

PATH = Path(__file__).resolve().parent / "data" / "linear_reference.npz"
#: a "true" model unlike the classical one, for the synthetic fit
TRUTH = AeroModel(wagner=LagModel((0.05, 0.4), (0.08, 0.5)), kussner=LagModel((0.6, 0.2),
                  (0.3, 2.0)), lift_slope=4.8, added_mass_scale=1.1, downwash_point=-0.1,
                  gust_point=-0.55, name="truth")
GUST = GustSequence((Gust(Dx=1.2, Dy=0.5, y0=0.05, sigma_x=0.08, sigma_y=0.08, t0=0.5,
                          strength=0.02),))
_LQG = {"mid_classical": ("mid", "classical", {}),
        "quarter_fitted": ("quarter", "fitted", {}),
        "quarter_sensors": ("quarter", "classical", {"measure_sensors": True}),
        "mid_sensors_taps": ("mid", "fitted", {"measure_sensors": True,
                                              "sensor_positions": [-0.3, 0.0, 0.3]}),
        "mid_weights": ("mid", "fitted", {"rate_scale": 1.0, "alpha_weight": 0.0,
                                          "gust_bandwidth": 5.0, "accel_noise": 0.1})}


def _lqg_cases() -> dict[str, dict[str, np.ndarray]]:
    out = {}
    for name, (pivot, model, kw) in _LQG.items():
        c = analysis.design_lqg(pivot, model, **kw)
        out[f"lqg_{name}"] = {k: np.asarray(getattr(c, k)) for k in "ABCD"}
        out[f"lqg_{name}"]["labels"] = np.array([*c.input_labels, *c.state_labels])
    return out


def _fit_result(res: fit.FitResult) -> dict[str, np.ndarray]:
    errors = sorted(res.errors)
    return {"theta": fit._pack(res.model), "cost": np.array(res.cost),
            "nfev": np.array(res.nfev), "success": np.array(res.success),
            "errors": np.array([[res.errors[k]["classical"], res.errors[k]["fitted"]]
                                for k in errors]),
            "rms": np.array([[res.rms[k]["classical"], res.rms[k]["fitted"]]
                             for k in errors])}


def _fit_cases() -> dict[str, dict[str, np.ndarray]]:
    runs = [record(LinearPlant("mid", model=TRUTH), fit.pulse_train(150), label="p-mid"),
            record(LinearPlant("quarter", model=TRUTH), fit.pulse_train(150), label="p-q"),
            record(LinearPlant("mid", model=TRUTH), np.zeros(80), GUST, label="gust")]
    check = [record(LinearPlant("quarter", model=TRUTH), fit.smooth_manoeuvre(),
                    label="check")]
    return {"fit_fixed": _fit_result(fit.fit_model(
                runs, "classical", prior=1e-3, check=check,
                fixed={"lift_slope": 4.8, "gust_point": -0.5})),
            "fit_br_prior": _fit_result(fit.fit_model(runs[:1], "br", prior=1e-2,
                                                      dt=0.03, substeps=5))}


def cases() -> dict[str, dict[str, np.ndarray]]:
    """Every case by name: its arrays by name."""
    return {**_lqg_cases(), **_fit_cases()}


if __name__ == "__main__":
    sys.exit(write(PATH, cases))
