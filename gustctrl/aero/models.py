"""Continuous-time state-space models of a pitching flat plate in thin-airfoil theory.

The model (docs/linear.md) is Theodorsen's lift split into an added-mass part and a
circulatory part, written in the paper's convention (alpha positive counter-clockwise =
nose down, steady C_L = -2 pi alpha), for a pivot at distance d from mid-chord:

    C_L     = C_L,am + C_L,c
    C_L,am  = m (pi/2) (d alpha_ddot - alpha_dot)       (potential-flow added mass, linearised)
    C_L,c   = -a [Wagner lag](alpha_eff) + a [Kussner lag](w)
    alpha_eff = alpha + (l - d) alpha_dot                            (downwash at x = l,
                                                                     l = 1/4: 3/4 chord)

with a the lift slope (2 pi), m an added-mass scale (1), w the gust upwash at the leading
edge, and each lag 1 - sum A_i exp(-b_i s) (s = 2t) realised by one first-order state per
term. States: [alpha, alpha_dot, wagner_1..n, kussner_1..m]; inputs: [alpha_ddot, w];
outputs: [cl, alpha, alpha_dot, cdp_1..]. The only direct feedthrough from alpha_ddot is
m pi d / 2 in C_L (-pi/8 at the quarter chord, none at mid-chord).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import control
import numpy as np
import scipy.linalg

from gustctrl.aero.theodorsen import (
    BR_WAGNER,
    JONES_WAGNER,
    KUSSNER_THREE_TERM,
    KUSSNER_TWO_TERM,
    LagModel,
)
from gustctrl.geometry import DEFAULT_SENSORS, pivot_offset

__all__ = [
    "DEFAULT_SENSORS",
    "FITTED_PATH",
    "PRESETS",
    "AeroModel",
    "SampledModel",
    "discretize",
    "lag_system",
    "plate_model",
    "pressure_shapes",
    "resolve_model",
]


@dataclass(frozen=True)
class AeroModel:
    """Parameters of the linear lift model; the defaults are classical thin-airfoil theory.

    Parameters
    ----------
    wagner : LagModel
        Circulatory lag (Wagner function) applied to the kinematic angle alpha_eff.
    kussner : LagModel
        Gust lag (Kussner function) applied to the leading-edge upwash w.
    lift_slope : float
        a in C_L = -a alpha (2 pi in thin-airfoil theory).
    added_mass_scale : float
        m multiplying both potential-flow added-mass terms.
    downwash_point : float
        l, the chord position (from mid-chord, downstream positive) whose pitch-rate
        downwash enters alpha_eff; 1/4 is the 3/4-chord point of thin-airfoil theory.
    gust_point : float
        Chord position (from mid-chord) of the gust upwash w that drives the Kussner lag;
        -1/2, the leading edge, is where Kussner's frozen-gust theory references it. The
        plant evaluates the gust field there (`gustctrl.plant.linear.LinearPlant`); it does
        not enter the state-space matrices.
    name : str
        Label for configs and reports.
    """

    wagner: LagModel = JONES_WAGNER
    kussner: LagModel = KUSSNER_TWO_TERM
    lift_slope: float = 2 * math.pi
    added_mass_scale: float = 1.0
    downwash_point: float = 0.25
    gust_point: float = -0.5
    name: str = "classical"
    extra: dict = field(default_factory=dict, compare=False, hash=False)

    def __post_init__(self) -> None:
        for attr in ("wagner", "kussner"):
            if not isinstance(getattr(self, attr), LagModel):
                raise TypeError(f"AeroModel.{attr} must be a LagModel")
        for attr in ("lift_slope", "added_mass_scale", "downwash_point", "gust_point"):
            v = getattr(self, attr)
            if not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"AeroModel.{attr} must be a finite number, got {v!r}")

    def to_dict(self) -> dict:
        return {
            "name": self.name, "wagner": self.wagner.to_dict(), "kussner": self.kussner.to_dict(),
            "lift_slope": float(self.lift_slope), "added_mass_scale": float(self.added_mass_scale),
            "downwash_point": float(self.downwash_point), "gust_point": float(self.gust_point),
        }

    @classmethod
    def from_dict(cls, d: dict) -> AeroModel:
        return cls(
            wagner=LagModel.from_dict(d["wagner"]), kussner=LagModel.from_dict(d["kussner"]),
            lift_slope=float(d["lift_slope"]), added_mass_scale=float(d["added_mass_scale"]),
            downwash_point=float(d["downwash_point"]),
            gust_point=float(d.get("gust_point", -0.5)), name=str(d.get("name", "custom")),
        )


#: The parameter set fitted to IBPM responses at Re = 200 on the paper grid
#: (gustctrl.studies.linear_fit; written by benchmarks/fit_linear.py).
FITTED_PATH = Path(__file__).with_name("fitted_re200.json")


def _fitted() -> dict[str, AeroModel]:
    try:
        data = json.loads(FITTED_PATH.read_text())
    except FileNotFoundError:
        return {}
    return {"fitted": replace(AeroModel.from_dict(data["model"]), name="fitted")}


#: Named models: R.T. Jones' Wagner with two- or three-term Kussner, the fourth-order
#: (Brunton & Rowley-style) fit of C(k) with three-term Kussner, and ``"fitted"``: the
#: classical structure with coefficients fitted to the IBPM plant (docs/linear.md).
PRESETS: dict[str, AeroModel] = {
    "classical": AeroModel(),
    "classical-k3": AeroModel(kussner=KUSSNER_THREE_TERM, name="classical-k3"),
    "br": AeroModel(wagner=BR_WAGNER, kussner=KUSSNER_THREE_TERM, name="br"),
    **_fitted(),
}


def resolve_model(model: str | AeroModel) -> AeroModel:
    """An `AeroModel` from a preset name or an `AeroModel` (returned as is)."""
    if isinstance(model, AeroModel):
        return model
    if isinstance(model, str):
        try:
            return PRESETS[model]
        except KeyError:
            hint = (f" ({FITTED_PATH.name} is missing: run benchmarks/fit_linear.py)"
                    if model == "fitted" else "")
            raise ValueError(f"model must be one of {sorted(PRESETS)} or an AeroModel, "
                             f"got {model!r}{hint}") from None
    raise TypeError(f"model must be a preset name or an AeroModel, got {type(model).__name__}")


def _check_sensors(sensor_positions: Sequence[float]) -> np.ndarray:
    x = np.asarray(sensor_positions, dtype=float).reshape(-1)
    if np.any(~np.isfinite(x)) or np.any(np.abs(x) >= 0.5):
        raise ValueError("sensor_positions must lie strictly inside the chord, in (-0.5, 0.5) "
                         f"from mid-chord, got {list(map(float, x))}")
    return x


def pressure_shapes(x: Sequence[float]) -> dict[str, np.ndarray]:
    """Thin-airfoil chordwise load shapes at positions ``x`` (from mid-chord), each
    normalised to unit lift (its integral over the chord is 1):

    - ``flat``: (2/pi) sqrt((1 - xi)/(1 + xi)), xi = 2x, the flat-plate (Glauert A0) load;
    - ``camber``: (4/pi) sqrt(1 - xi^2), the A1 load of a linearly varying downwash;
    - ``ellipse``: (8/pi) sqrt(1/4 - x^2), the added-mass load of a plate accelerating
      normal to itself (its x-weighted version gives the pitching-acceleration load).
    """
    x = _check_sensors(x)
    xi = 2 * x
    return {
        "flat": (2 / np.pi) * np.sqrt((1 - xi) / (1 + xi)),
        "camber": (4 / np.pi) * np.sqrt(1 - xi**2),
        "ellipse": (8 / np.pi) * np.sqrt(0.25 - x**2),
    }


def lag_system(lag: LagModel, name: str = "lag") -> control.StateSpace:
    """One-input one-output realisation whose unit-step response is ``lag.indicial(2 t)``.

    State z_i' = 2 b_i (u - z_i) (unit DC gain each), output
    y = (1 - sum A_i) u + sum A_i z_i.
    """
    a, b = np.asarray(lag.amplitudes), 2.0 * np.asarray(lag.rates)
    return control.ss(np.diag(-b), b[:, None], a[None, :], [[lag.initial_value]],
                      inputs=["u"], outputs=["y"],
                      states=[f"{name}{i}" for i in range(lag.order)], name=name)


def plate_model(pivot: str | float = "mid", model: str | AeroModel = "classical",
                sensor_positions: Sequence[float] | None = DEFAULT_SENSORS) -> control.StateSpace:
    """Continuous-time model: inputs [alpha_ddot, w], outputs [cl, alpha, alpha_dot, cdp...].

    Parameters
    ----------
    pivot : "mid", "quarter" or float
        Pitch axis, as distance d from mid-chord (positive downstream).
    model : preset name or AeroModel
        Lift model parameters (`PRESETS`).
    sensor_positions : sequence of float or None
        Chord positions (from mid-chord) of model pressure-jump outputs; None for none.

    Notes
    -----
    The pressure jump C_dp = (P_lower - P_upper)/(rho U^2/2) at x is (docs/linear.md)

        C_dp(x) = C_L,am * ellipse-type load
                  - a l alpha_dot * camber(x)
                  + (C_L,c + a l alpha_dot) * flat(x),

    where the added-mass load is -4 m sqrt(1/4 - x^2) (alpha_dot - d alpha_ddot +
    alpha_ddot x / 2) (exact potential flow), the quasi-steady pitch-rate (A1) load is
    carried without lag, and the rest of the circulatory lift (Wagner- and Kussner-lagged)
    takes the flat-plate shape. The loads integrate to C_L exactly.
    """
    d = pivot_offset(pivot)
    p = resolve_model(model)
    x = _check_sensors(sensor_positions) if sensor_positions is not None else np.zeros(0)
    wag, kus = p.wagner, p.kussner
    nw, nk = wag.order, kus.order
    nx = 2 + nw + nk
    iw, ik = slice(2, 2 + nw), slice(2 + nw, nx)
    a_l, m, ell = p.lift_slope, p.added_mass_scale, p.downwash_point
    bw, bk = 2.0 * np.asarray(wag.rates), 2.0 * np.asarray(kus.rates)

    A = np.zeros((nx, nx))
    B = np.zeros((nx, 2))
    A[0, 1] = 1.0
    B[1, 0] = 1.0
    # Wagner states follow alpha_eff = alpha + (l - d) alpha_dot
    A[iw, 0] = bw
    A[iw, 1] = bw * (ell - d)
    A[iw, iw] = np.diag(-bw)
    # Kussner states follow the leading-edge upwash
    A[ik, ik] = np.diag(-bk)
    B[ik, 1] = bk

    # circulatory lift row
    c_circ = np.zeros(nx)
    c_circ[0] = -a_l * wag.initial_value
    c_circ[1] = -a_l * wag.initial_value * (ell - d)
    c_circ[iw] = -a_l * np.asarray(wag.amplitudes)
    c_circ[ik] = a_l * np.asarray(kus.amplitudes)
    d_circ = np.array([0.0, a_l * kus.initial_value])
    # added-mass lift row
    c_am = np.zeros(nx)
    c_am[1] = -m * np.pi / 2
    d_am = np.array([m * np.pi * d / 2, 0.0])

    rows_c = [c_circ + c_am, np.eye(nx)[0], np.eye(nx)[1]]
    rows_d = [d_circ + d_am, np.zeros(2), np.zeros(2)]
    if x.size:
        sh = pressure_shapes(x)
        sq = np.sqrt(0.25 - x**2)
        for j in range(x.size):
            c = sh["flat"][j] * c_circ
            c[1] += a_l * ell * (sh["flat"][j] - sh["camber"][j]) - 4 * m * sq[j]
            dd = sh["flat"][j] * d_circ
            dd = dd + np.array([-4 * m * sq[j] * (x[j] / 2 - d), 0.0])
            rows_c.append(c)
            rows_d.append(dd)
    states = ["alpha", "alpha_dot"] + [f"wagner{i}" for i in range(nw)] + [
        f"kussner{i}" for i in range(nk)]
    outputs = ["cl", "alpha", "alpha_dot"] + [f"cdp{j}" for j in range(x.size)]
    return control.ss(A, B, np.array(rows_c), np.array(rows_d), inputs=["alpha_ddot", "w"],
                      outputs=outputs, states=states, name="plate")


@dataclass(frozen=True)
class SampledModel:
    """A plate model sampled at the control step.

    Over one step of length ``dt`` the pitch acceleration is held (zero-order hold) and the
    upwash is piecewise linear between ``substeps + 1`` equally spaced samples
    w_0 .. w_n (w_0 at the start of the step, w_n at its end):

        x+ = Ad x + Ba alpha_ddot + G @ [w_0, ..., w_n]
        y+ = C x+ + Da alpha_ddot + Dw w_n            (measured at the end of the step)

    ``sysd`` is ``control.c2d(sys, dt, 'zoh')`` restricted to the alpha_ddot input; Ad and
    Ba are its matrices.
    """

    sysd: control.StateSpace
    Ad: np.ndarray
    Ba: np.ndarray
    G: np.ndarray
    C: np.ndarray
    Da: np.ndarray
    Dw: np.ndarray
    dt: float
    substeps: int


def discretize(sys: control.StateSpace, dt: float, substeps: int = 5) -> SampledModel:
    """Sample a `plate_model` (inputs [alpha_ddot, w]) at control step ``dt``.

    The alpha_ddot path is the exact zero-order hold of ``control.c2d``; the gust path is
    exact for an upwash that is linear between samples ``dt/substeps`` apart (first-order
    hold, by Van Loan's block exponential), so a smooth gust is sampled at the flow solver's
    rate (0.006 = 0.03/5) rather than held over the whole control step.
    """
    if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite number > 0, got {dt!r}")
    if not isinstance(substeps, int | np.integer) or substeps < 1:
        raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
    if sys.ninputs != 2 or not sys.isctime():
        raise ValueError("discretize expects a continuous plate_model with inputs [alpha_ddot, w]")
    sysd = control.c2d(sys[:, 0], dt, "zoh")
    A, Bw = np.asarray(sys.A), np.asarray(sys.B)[:, 1]
    nx, n, h = A.shape[0], int(substeps), dt / substeps
    M = np.zeros((nx + 2, nx + 2))
    M[:nx, :nx] = A
    M[:nx, nx] = Bw
    M[nx, nx + 1] = 1.0
    E = scipy.linalg.expm(M * h)
    phi, g0, g1 = E[:nx, :nx], E[:nx, nx], E[:nx, nx + 1] / h
    G = np.zeros((nx, n + 1))
    for j in range(n):
        p = np.linalg.matrix_power(phi, n - 1 - j)
        G[:, j] += p @ (g0 - g1)
        G[:, j + 1] += p @ g1
    return SampledModel(
        sysd=sysd, Ad=np.asarray(sysd.A), Ba=np.asarray(sysd.B)[:, 0], G=G,
        C=np.asarray(sys.C), Da=np.asarray(sys.D)[:, 0], Dw=np.asarray(sys.D)[:, 1],
        dt=float(dt), substeps=n,
    )
