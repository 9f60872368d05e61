"""Empirical linear model: `AeroModel` parameters fitted to IBPM responses at Re = 200.

In the spirit of Brunton & Rowley's empirical Theodorsen model, the classical structure of
`gustctrl.aero.models` is kept (a two-term Wagner lag on the kinematic angle, added mass
for any pivot, a two-term Kussner lag on the gust upwash) and its coefficients are fitted
to the viscous solver:

    theta = [a, m, l, x_g, A_1..A_n, ln b_1..ln b_n, C_1..C_m, ln c_1..ln c_m]

(lift slope, added-mass scale, downwash point, gust reference point, Wagner and Kussner
amplitudes and rates; the rates are fitted as logarithms so every lag stays stable).

Data (`fit_inputs`): from the developed flow at alpha = 0, a train of small alpha_ddot = +-1
pulses on each pivot (|alpha| <= 2 degrees, 6 time units) and one weak gust (strength 0.02)
past the plate held at alpha = 0. The residual is the sampled linear model's lift history
minus the IBPM one, each run scaled by its own norm, so the cost is the sum of squared
relative errors ||C_L,lin - C_L,ibpm||_2 / ||C_L,ibpm||_2. A weak Tikhonov term pulls
the parameters towards the classical values; it only matters for the slow Wagner lag,
whose 11-time-unit tail is longer than any run. `scipy.optimize.least_squares` (trust
region reflective, bounded) does the fit.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy.optimize

from gustctrl.aero.gust_upwash import gust_upwash
from gustctrl.aero.models import (
    FITTED_PATH,
    AeroModel,
    discretize,
    plate_model,
    resolve_model,
)
from gustctrl.aero.theodorsen import LagModel
from gustctrl.flow.grid import PAPER_GRID, Grid
from gustctrl.gusts import Gust, GustSequence
from gustctrl.plant.base import pivot_offset
from gustctrl.studies.responses import Response, record, relative_error

__all__ = [
    "FITTED_PATH",
    "FIT_GUST",
    "FitResult",
    "FitRun",
    "check_inputs",
    "fit_inputs",
    "fit_model",
    "fitted_model",
    "load_fitted",
    "model_cl",
    "pulse_train",
    "settled_lift_slope",
    "smooth_manoeuvre",
    "step_and_hold",
]

#: The weak gust of the fitting data: Table I's shape (Dx = 1.2, x0 = -1, sigma_t = 0.2)
#: with a mid-range Dy, y0 and width, at 0.02 of eq. (1)'s force (0.11 of the paper's
#: calibrated strength), so the IBPM response is linear in it.
FIT_GUST = Gust(Dx=1.2, Dy=0.6, x0=-1.0, y0=0.1, sigma_x=0.075, sigma_y=0.075, t0=0.5,
                sigma_t=0.2, strength=0.02)


@dataclass(frozen=True)
class FitRun:
    """One open-loop input of the fitting or checking data."""

    label: str
    pivot: str | float
    actions: np.ndarray
    gusts: GustSequence = field(default_factory=GustSequence)

    @property
    def n_steps(self) -> int:
        return len(self.actions)


def pulse_train(n_steps: int = 300, amplitude: float = 1.0) -> np.ndarray:
    """The fitting manoeuvre: three +-``amplitude`` pulse pairs of widths 5, 8 and 3 steps
    (each pair leaves alpha_dot = 0, so alpha is held between them: +1.3, -2.0 and -1.5
    degrees for amplitude 1), with holds of 1.3 to 1.9 time units in between."""
    if n_steps < 140:
        raise ValueError(f"n_steps must be >= 140 for the pulse train, got {n_steps}")
    a = np.zeros(n_steps)
    for start, width, sign in ((0, 5, 1.0), (70, 8, -1.0), (130, 3, 1.0)):
        a[start:start + width] = sign * amplitude
        a[start + width:start + 2 * width] = -sign * amplitude
    return a


def smooth_manoeuvre(n_steps: int = 100, amplitude: float = math.radians(2.0),
                     period_steps: int = 33, dt: float = 0.03) -> np.ndarray:
    """A held-out manoeuvre unlike the pulses: alpha follows a smooth raised-cosine
    excursion of ``amplitude`` over ``period_steps`` steps, then (from step 1.5 periods)
    a faster one (0.6 of the period) of opposite sign.

    alpha_ddot is the cosine sampled at mid-step; over a whole number of steps its sum and
    first moment vanish, so each excursion returns the plate exactly to alpha = alpha_dot = 0.
    """
    p1 = int(period_steps)
    p2, start2 = round(0.6 * p1), round(1.5 * p1)
    if p1 < 4 or n_steps < start2 + p2:
        raise ValueError(f"need period_steps >= 4 and n_steps >= {start2 + p2}, got "
                         f"period_steps={period_steps}, n_steps={n_steps}")
    a = np.zeros(n_steps)
    for start, n, sign in ((0, p1, 1.0), (start2, p2, -1.0)):
        T = n * dt
        a[start:start + n] = sign * amplitude * 0.5 * (2 * math.pi / T) ** 2 * np.cos(
            2 * math.pi * (np.arange(n) + 0.5) / n)
    return a


def step_and_hold(n_steps: int = 500, amplitude: float = 1.0, width: int = 5) -> np.ndarray:
    """A pulse pair of ``width`` steps that takes alpha to ``amplitude (width dt)^2`` (1.3
    degrees) and holds it: its long tail pins the settled lift slope."""
    if n_steps < 2 * width:
        raise ValueError(f"n_steps must be >= {2 * width}, got {n_steps}")
    a = np.zeros(n_steps)
    a[:width], a[width:2 * width] = amplitude, -amplitude
    return a


def fit_inputs() -> list[FitRun]:
    """The fitting data: the pulse train on each pivot (300 steps), a step-and-hold at
    mid-chord (500 steps, 15 time units), and the weak gust (100 steps, plate held at
    alpha = 0; the pivot does not matter then)."""
    return [
        FitRun("hold-mid", "mid", step_and_hold()),
        FitRun("pulses-mid", "mid", pulse_train()),
        FitRun("pulses-quarter", "quarter", pulse_train()),
        FitRun("weak-gust", "mid", np.zeros(100), GustSequence((FIT_GUST,))),
    ]


def check_inputs() -> list[FitRun]:
    """Held-out data: the smooth manoeuvre on each pivot and a second weak gust (other
    sign, offset and width, strength 0.03)."""
    other = Gust(Dx=1.2, Dy=-0.8, x0=-1.0, y0=-0.15, sigma_x=0.06, sigma_y=0.06, t0=0.5,
                 sigma_t=0.2, strength=0.03)
    return [
        FitRun("smooth-mid", "mid", smooth_manoeuvre()),
        FitRun("smooth-quarter", "quarter", smooth_manoeuvre()),
        FitRun("weak-gust-2", "mid", np.zeros(100), GustSequence((other,))),
    ]


# == fast linear simulation ===============================================================
def _upwash_samples(gusts: GustSequence, n_steps: int, dt: float, substeps: int,
                    x_point: float, nu: float) -> np.ndarray:
    t = np.arange(n_steps * substeps + 1) * (dt / substeps)
    return gust_upwash(gusts, t, (x_point, 0.0), nu=nu) if len(gusts) else np.zeros(t.size)


def model_cl(model: str | AeroModel, pivot: str | float, actions: Sequence[float] | np.ndarray,
             gusts: GustSequence | None = None, dt: float = 0.03, substeps: int = 5,
             nu: float = 1.0 / 200.0, upwash: np.ndarray | None = None) -> np.ndarray:
    """Lift history (n + 1 samples, index 0 at reset) of the sampled linear model under
    the applied ``actions`` and ``gusts``.

    The same recursion as `LinearPlant.step` (tested to round-off), without the plant's
    bookkeeping, so a least-squares fit can call it hundreds of times. ``upwash`` (samples
    at i dt / substeps at the model's gust point) may be passed to skip the quadrature;
    actions must already be saturated.
    """
    p = resolve_model(model)
    a = np.asarray(actions, dtype=float).ravel()
    n = a.size
    sm = discretize(plate_model(pivot, p, None), dt, substeps)
    if upwash is None:
        upwash = _upwash_samples(gusts or GustSequence(), n, dt, substeps, p.gust_point, nu)
    w = np.asarray(upwash, dtype=float)
    if w.shape != (n * substeps + 1,):
        raise ValueError(f"upwash must hold n_steps * substeps + 1 = {n * substeps + 1} "
                         f"samples, got {w.shape}")
    idx = np.arange(n)[:, None] * substeps + np.arange(substeps + 1)[None, :]
    forcing = w[idx] @ sm.G.T
    c, da, dw = sm.C[0], sm.Da[0], sm.Dw[0]
    x = np.zeros(sm.Ad.shape[0])
    cl = np.empty(n + 1)
    cl[0] = dw * w[0]
    for k in range(n):
        x = sm.Ad @ x + sm.Ba * a[k] + forcing[k]
        cl[k + 1] = c @ x + da * a[k] + dw * w[(k + 1) * substeps]
    return cl


# == the fit ==============================================================================
_SCALARS = ("lift_slope", "added_mass_scale", "downwash_point", "gust_point")
_BOUNDS = {"lift_slope": (1.0, 12.0), "added_mass_scale": (0.2, 3.0),
           "downwash_point": (-0.5, 1.0), "gust_point": (-1.5, 0.5)}
_AMP_BOUNDS = (-1.0, 1.5)
_LOG_RATE_BOUNDS = (math.log(1e-3), math.log(30.0))


def _pack(p: AeroModel) -> np.ndarray:
    return np.concatenate([
        [getattr(p, s) for s in _SCALARS],
        p.wagner.amplitudes, np.log(p.wagner.rates),
        p.kussner.amplitudes, np.log(p.kussner.rates),
    ])


def _unpack(theta: np.ndarray, base: AeroModel, name: str) -> AeroModel:
    nw, nk = base.wagner.order, base.kussner.order
    i = len(_SCALARS)
    wag = LagModel(tuple(theta[i:i + nw]), tuple(np.exp(theta[i + nw:i + 2 * nw])), "fit-wagner")
    j = i + 2 * nw
    kus = LagModel(tuple(theta[j:j + nk]), tuple(np.exp(theta[j + nk:j + 2 * nk])),
                   "fit-kussner")
    scalars = {s: float(v) for s, v in zip(_SCALARS, theta[:i], strict=True)}
    return AeroModel(wagner=wag, kussner=kus, name=name, **scalars)


def _bounds(base: AeroModel) -> tuple[np.ndarray, np.ndarray]:
    nw, nk = base.wagner.order, base.kussner.order
    lo = [_BOUNDS[s][0] for s in _SCALARS] + [_AMP_BOUNDS[0]] * nw + [_LOG_RATE_BOUNDS[0]] * nw \
        + [_AMP_BOUNDS[0]] * nk + [_LOG_RATE_BOUNDS[0]] * nk
    hi = [_BOUNDS[s][1] for s in _SCALARS] + [_AMP_BOUNDS[1]] * nw + [_LOG_RATE_BOUNDS[1]] * nw \
        + [_AMP_BOUNDS[1]] * nk + [_LOG_RATE_BOUNDS[1]] * nk
    return np.array(lo), np.array(hi)


@dataclass
class FitResult:
    """A fitted model with its provenance and errors.

    ``errors`` maps each run's label to its relative C_L error
    ||C_L,lin - C_L,ibpm||_2 / ||C_L,ibpm||_2 for the ``"classical"`` starting model and
    the ``"fitted"`` one; ``rms`` holds the RMS C_L errors (absolute).
    """

    model: AeroModel
    classical: AeroModel
    errors: dict[str, dict[str, float]]
    rms: dict[str, dict[str, float]]
    cost: float
    nfev: int
    success: bool
    settings: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        return {"model": self.model.to_dict(), "classical": self.classical.to_dict(),
                "errors": self.errors, "rms_cl_error": self.rms, "cost": self.cost,
                "nfev": self.nfev, "success": self.success, "settings": self.settings}

    def table(self) -> str:
        """A plain-text table of classical against fitted coefficients and the errors."""
        c, f = self.classical.to_dict(), self.model.to_dict()
        lines = [f"{'parameter':<22}{'classical':>12}{'fitted':>12}"]
        for s in _SCALARS:
            lines.append(f"{s:<22}{c[s]:>12.4f}{f[s]:>12.4f}")
        for lag in ("wagner", "kussner"):
            for key in ("amplitudes", "rates"):
                for i, (vc, vf) in enumerate(zip(c[lag][key], f[lag][key], strict=True)):
                    lines.append(f"{f'{lag} {key[:-1]} {i + 1}':<22}{vc:>12.4f}{vf:>12.4f}")
        lines.append(f"{'run':<22}{'classical':>12}{'fitted':>12}   (relative C_L error)")
        for label, e in self.errors.items():
            lines.append(f"{label:<22}{e['classical']:>12.4f}{e['fitted']:>12.4f}")
        return "\n".join(lines)


def _run_errors(runs: Sequence[Response], models: dict[str, AeroModel], dt: float,
                substeps: int, nu: float) -> tuple[dict, dict]:
    rel, rms = {}, {}
    for r in runs:
        rel[r.label], rms[r.label] = {}, {}
        for key, mod in models.items():
            cl = model_cl(mod, r.pivot, r.applied, r.gusts, dt, substeps, nu)
            rel[r.label][key] = relative_error(cl, r.cl)
            rms[r.label][key] = float(np.sqrt(np.mean((cl[1:] - r.cl[1:]) ** 2)))
    return rel, rms


def fit_model(runs: Sequence[Response], start: str | AeroModel = "classical",
              prior: float = 1e-3, dt: float = 0.03, substeps: int = 5,
              nu: float = 1.0 / 200.0, check: Sequence[Response] = (),
              fixed: dict[str, float] | None = None, name: str = "fitted") -> FitResult:
    """Fit the parameters of ``start`` to recorded responses.

    Parameters
    ----------
    runs : sequence of Response
        Open-loop IBPM runs (`record`), e.g. of `fit_inputs`.
    start : preset name or AeroModel
        Starting point, structure (lag orders) and Tikhonov centre of the fit.
    prior : float
        Weight of the pull towards ``start`` (per parameter, in units of the squared
        relative error; 0 turns it off). Amplitudes, log rates and the points are taken
        as is, the lift slope relative to 2 pi.
    dt, substeps, nu
        Control step, upwash samples per step and viscosity of the linear model.
    check : sequence of Response
        Held-out runs whose errors are reported too.
    fixed : dict, optional
        Scalar parameters held at given values instead of fitted, e.g.
        ``{"lift_slope": 4.6}`` (names: lift_slope, added_mass_scale, downwash_point,
        gust_point).
    name : str
        Name of the fitted `AeroModel`.
    """
    if not runs:
        raise ValueError("fit_model needs at least one response")
    if not (math.isfinite(prior) and prior >= 0):
        raise ValueError(f"prior must be a finite number >= 0, got {prior!r}")
    base = resolve_model(start)
    fixed = dict(fixed or {})
    space = _ParameterSpace.of(base, fixed)
    residual = _residual(space, base, name, _normed(runs), prior, dt, substeps, nu)
    sol = scipy.optimize.least_squares(residual, space.theta0, bounds=(space.lo, space.hi),
                                       x_scale="jac", xtol=1e-10, ftol=1e-10, max_nfev=400)
    fitted = _unpack(space.full(sol.x), base, name)
    rel, rms = _run_errors([*runs, *check], {"classical": base, "fitted": fitted}, dt,
                           substeps, nu)
    settings = {"prior": prior, "fixed": fixed, "dt": dt, "substeps": substeps, "nu": nu,
                "start": base.name, "runs": [r.label for r in runs],
                "check": [r.label for r in check]}
    return FitResult(fitted, base, rel, rms, float(sol.cost), int(sol.nfev), bool(sol.success),
                     settings)


@dataclass(frozen=True)
class _ParameterSpace:
    """The parameters a fit moves: ``free`` indices of the full vector (`_pack`), whose
    other entries stay at ``full0``, their bounds, starting point and prior scale."""

    full0: np.ndarray
    free: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    theta0: np.ndarray
    scale: np.ndarray

    @classmethod
    def of(cls, base: AeroModel, fixed: dict[str, float]) -> _ParameterSpace:
        """The space of ``base`` with the scalar parameters ``fixed`` held (checked)."""
        unknown = set(fixed) - set(_SCALARS)
        if unknown:
            raise ValueError(f"fixed: unknown parameter(s) {sorted(unknown)}; valid: {_SCALARS}")
        full0 = _pack(base)
        lo, hi = _bounds(base)
        for key, value in fixed.items():
            i = _SCALARS.index(key)
            if not (math.isfinite(value) and lo[i] <= value <= hi[i]):
                raise ValueError(f"fixed {key} must lie in [{lo[i]}, {hi[i]}], got {value!r}")
            full0[i] = value
        free = np.array([i for i in range(full0.size)
                         if i >= len(_SCALARS) or _SCALARS[i] not in fixed])
        lo, hi = lo[free], hi[free]
        return cls(full0, free, lo, hi, np.clip(full0[free], lo + 1e-9, hi - 1e-9),
                   np.where(free == 0, 2 * math.pi, 1.0))

    def full(self, theta: np.ndarray) -> np.ndarray:
        """The full parameter vector of the free parameters ``theta``."""
        out = self.full0.copy()
        out[self.free] = theta
        return out


def _normed(runs: Sequence[Response]) -> list[tuple[Response, float]]:
    """Each run with the norm of its lift after the reset (what its residual is scaled by)."""
    data = []
    for r in runs:
        norm = np.linalg.norm(r.cl[1:])
        if not norm > 0:
            raise ValueError(f"response {r.label!r} has zero lift after reset")
        data.append((r, norm))
    return data


def _residual(space: _ParameterSpace, base: AeroModel, name: str,
              data: list[tuple[Response, float]], prior: float, dt: float, substeps: int,
              nu: float) -> Callable[[np.ndarray], np.ndarray]:
    """The least-squares residual of `fit_model`: each run's relative lift error, then the
    Tikhonov pull towards the starting point."""
    i_gust = _SCALARS.index("gust_point")
    # the upwash depends only on the gust point: cache it per (run, point)
    upwash_cache: dict[tuple[int, float], np.ndarray] = {}

    def upwash(i: int, r: Response, x_g: float) -> np.ndarray:
        key = (i, x_g)
        if key not in upwash_cache:
            if len(upwash_cache) > 256:
                upwash_cache.clear()
            upwash_cache[key] = _upwash_samples(r.gusts, r.n_steps, dt, substeps, x_g, nu)
        return upwash_cache[key]

    def residual(theta: np.ndarray) -> np.ndarray:
        th = space.full(theta)
        p = _unpack(th, base, name)
        parts = []
        for i, (r, norm) in enumerate(data):
            w = upwash(i, r, float(th[i_gust]))
            cl = model_cl(p, r.pivot, r.applied, None, dt, substeps, nu, upwash=w)
            parts.append((cl[1:] - r.cl[1:]) / norm)
        parts.append(math.sqrt(prior) * (theta - space.theta0) / space.scale)
        return np.concatenate(parts)

    return residual


def record_runs(inputs: Sequence[FitRun], grid: Grid = PAPER_GRID, Re: float = 200.0,
                dt: float = 0.006, use_cache: bool = True, progress: bool = False
                ) -> list[Response]:
    """Run ``inputs`` on the IBPM plant (one plant per pivot), caching on disk."""
    from gustctrl.plant.ibpm import IBPMPlant

    plants: dict[float, IBPMPlant] = {}
    out = []
    for run in inputs:
        d = pivot_offset(run.pivot)
        if d not in plants:
            plants[d] = IBPMPlant(pivot=d, grid=grid, Re=Re, dt=dt, use_cache=use_cache)
        out.append(record(plants[d], run.actions, run.gusts, label=run.label,
                          use_cache=use_cache, progress=progress))
    return out


def fit_ibpm(grid: Grid = PAPER_GRID, Re: float = 200.0, dt: float = 0.006,
             start: str = "classical",
             prior: float = 1e-3, use_cache: bool = True, progress: bool = False) -> FitResult:
    """Record (or load from the cache) `fit_inputs` and `check_inputs` on the IBPM plant
    and fit ``start`` to the former; the latter are reported as held-out errors."""
    runs = record_runs(fit_inputs(), grid, Re, dt, use_cache, progress)
    check = record_runs(check_inputs(), grid, Re, dt, use_cache, progress)
    slope = settled_lift_slope(runs[0])
    res = fit_model(runs, start, prior, dt=5 * dt, nu=1.0 / Re, check=check,
                    fixed={"lift_slope": slope["lift_slope"]}, name=f"fitted-re{Re:g}")
    res.settings.update({"grid": grid.to_dict(), "Re": Re,
                         "solver_dt": dt, "settled": slope})
    return res


def settled_lift_slope(hold: Response, window: float = 3.0) -> dict[str, float]:
    """-C_L / alpha at the end of a step-and-hold run, and how settled it is.

    On the paper's box the IBPM lift of a held plate settles within about 6 time units
    (the starting vortex leaves the box at x = 2.175 and stops acting), so the end of a
    15-time-unit hold gives the plant's steady lift slope; ``change`` is its relative change
    over the last ``window`` time units.
    """
    n = round(window / (hold.t[1] - hold.t[0]))
    if hold.n_steps <= n or hold.alpha[-1] == 0:
        raise ValueError(f"run {hold.label!r} is too short or ends at alpha = 0")
    ratio = -hold.cl / np.where(hold.alpha == 0, np.nan, hold.alpha)
    end, before = float(ratio[-1]), float(ratio[-1 - n])
    return {"lift_slope": end, "change": abs(end - before) / abs(end), "t": float(hold.t[-1])}


def fitted_model(grid: Grid = PAPER_GRID, Re: float = 200.0, dt: float = 0.006,
                 start: str = "classical", prior: float = 1e-3, use_cache: bool = True,
                 progress: bool = False) -> AeroModel:
    """The `AeroModel` fitted to IBPM responses on ``grid`` (the paper grid by default).

    The IBPM runs are cached on disk, so after the first call (minutes on the paper grid,
    seconds on a coarse one) a refit costs only the least-squares solve.
    """
    return fit_ibpm(grid, Re, dt, start, prior, use_cache, progress).model


def load_fitted(path: str | Path = FITTED_PATH) -> AeroModel:
    """The fitted parameter set stored in the repository (`FITTED_PATH`)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"no fitted model at {path}; run benchmarks/fit_linear.py "
                                "to produce it") from None
    return AeroModel.from_dict(data["model"])
