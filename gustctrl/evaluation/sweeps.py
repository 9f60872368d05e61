"""Parameter sweeps over a case set: `sweep` (any one-parameter family of controllers),
`sweep_kp` (the paper's P-gain sweep) and `tune_pid`, the budgeted PID gain search."""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gustctrl.controllers.spec import format_spec
from gustctrl.evaluation.cases import parse_cases
from gustctrl.evaluation.evaluator import EvaluationResult, Evaluator, PlantLike
from gustctrl.limits import LIMITS, check_limit


@dataclass
class SweepResult:
    """Mean/std of a metric over cases as one controller parameter varies."""

    parameter: str
    values: np.ndarray
    results: list[EvaluationResult]
    metric: str = "reward"

    @property
    def matrix(self) -> np.ndarray:
        """(n_values, n_cases) array of the metric."""
        return np.array([r.values(self.metric) for r in self.results])

    @property
    def mean(self) -> np.ndarray:
        return self.matrix.mean(axis=1)

    @property
    def std(self) -> np.ndarray:
        return self.matrix.std(axis=1)

    @property
    def best(self) -> tuple[float, float]:
        """(value, mean metric) of the best value."""
        i = int(np.argmax(self.mean))
        return float(self.values[i]), float(self.mean[i])

    @property
    def plant(self) -> dict[str, Any]:
        return self.results[0].plant if self.results else {}

    def to_dict(self) -> dict[str, Any]:
        return {"parameter": self.parameter, "metric": self.metric,
                "values": self.values.tolist(), "mean": self.mean.tolist(),
                "std": self.std.tolist(), "best": self.best, "plant": self.plant,
                "cases": self.results[0].cases if self.results else [],
                "per_value": [r.to_dict() for r in self.results]}

    def to_csv(self) -> str:
        lines = [f"{self.parameter},mean_{self.metric},std_{self.metric},cut_fraction"]
        for v, m, s, r in zip(self.values, self.mean, self.std, self.results, strict=True):
            # repr of a plain float round-trips exactly (numpy scalars would print np.float64)
            lines.append(f"{float(v)!r},{float(m)!r},{float(s)!r},{float(r.mean['cut'])!r}")
        return "\n".join(lines) + "\n"


def sweep(make_spec: Callable[[float], Any], values: Iterable[float], cases: Any,
          plant: PlantLike = "ibpm", *, parameter: str = "value",
          evaluator: Evaluator | None = None, **kw: Any) -> SweepResult:
    """Evaluate ``make_spec(v)`` for every value ``v``, all in one parallel batch."""
    most = int(LIMITS["sweep_values"].maximum)
    values = np.asarray(list(itertools.islice(values, most + 1)), dtype=float)
    if values.size == 0:
        raise ValueError("sweep needs at least one value")
    check_limit("sweep_values", values.size, "values",
                detail="counted up to the limit + 1" if values.size > most else "")
    own = evaluator is None
    ev = Evaluator(plant, **kw) if own else evaluator
    try:
        results = ev.evaluate_many([make_spec(float(v)) for v in values], cases)
    finally:
        if own:
            ev.close()
    return SweepResult(parameter=parameter, values=values, results=results)


def sweep_kp(values: Iterable[float], cases: Any = "single-15", plant: PlantLike = "ibpm",
             **kw: Any) -> SweepResult:
    """The paper's P-gain sweep: alpha_ddot = Kp C_L for each Kp in ``values``."""
    return sweep(lambda kp: {"type": "p", "kp": kp}, values, cases, plant, parameter="kp", **kw)


@dataclass
class TuneResult:
    """Outcome of `tune_pid`: the best spec found and what the search cost."""

    spec: dict[str, Any]
    mean_reward: float
    std_reward: float
    n_evaluations: int
    n_simulations: int
    wall_time: float
    history: list[dict[str, float]]
    method: str
    cases: list[str]
    stable_on: str | None = None
    n_rejected: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {"spec": self.spec, "spec_string": format_spec(self.spec),
                "mean_reward": self.mean_reward, "std_reward": self.std_reward,
                "n_evaluations": self.n_evaluations, "n_simulations": self.n_simulations,
                "wall_time": self.wall_time, "method": self.method, "cases": self.cases,
                "stable_on": self.stable_on, "n_rejected": self.n_rejected,
                "history": self.history}


class _BudgetSpent(Exception):
    """The search has used its evaluations (rejected points are free, so the optimiser's
    own call count cannot stop it)."""


_LOG_FLOOR = -4.0  # log10 gain below which a term counts as off (10^-4 ~ 0)
_START_KP = (1.0, 3.0, 10.0, 30.0, 100.0)
_START_KI = (0.1, 3.0, 30.0)  # ki / kp of the start grid


def tune_pid(cases: Any = "train:single-30", plant: PlantLike = "ibpm", *,
             x0: Sequence[float] | None = None, tf: float | None = None,
             method: str = "nelder-mead", max_evals: int = 60, seed: int = 0,
             stable_on: str | None = None, evaluator: Evaluator | None = None,
             **kw: Any) -> TuneResult:
    """Tune PID gains (kp, ki, kd) to maximise the mean episode reward over ``cases``.

    The search runs on log10 of the gains, so gains stay positive and scales from 0.01
    to 1000 are equally easy to reach; a gain below 10^-4 is taken as 0.

    Parameters
    ----------
    cases
        A TRAINING case set (default ``"train:single-30"``); report the tuned controller
        on an evaluation set separately.
    plant
        As for `evaluate`.
    x0 : (kp, ki, kd), optional
        Start point. Default: the best of a 15-point grid, kp in {1, 3, 10, 30, 100} times
        ki / kp in {0.1, 3, 30}, kd = kp / 100 (evaluated in one parallel batch and
        counted in the cost).
    tf : float, optional
        Derivative filter time constant (fixed during the search; default one step).
    method : {"nelder-mead", "random"}
        scipy's Nelder-Mead from ``x0`` with a half-decade initial simplex, or a seeded
        log-uniform random search within one decade of ``x0``.
    max_evals : int
        Budget of objective evaluations (each is one run per case); points the search
        revisits are answered from memory and not counted in ``n_evaluations``.
    seed : int
        Seed of the random search.
    stable_on : str, optional
        A linear plate model (``"classical"``, ``"br"``, ``"fitted"``; see
        `gustctrl.aero.models.PRESETS`). Gains whose loop with it, at the plant's pivot and
        control step, is not asymptotically stable (`gustctrl.linear.analysis.
        loop_spectral_radius` >= 1) are rejected without a simulation. Episodes of 100
        steps cannot see an instability that grows by a factor of e only every half time
        unit, yet it wrecks longer runs; the quarter-chord PID tuned without this check
        was such a loop.
    evaluator : Evaluator, optional
        Reuse a pool and cache; otherwise one is made from ``plant`` and ``kw``.
    """
    if method not in ("nelder-mead", "random"):
        raise ValueError(f"method must be 'nelder-mead' or 'random', got {method!r}")
    if isinstance(max_evals, bool) or not isinstance(max_evals, int) or max_evals < 1:
        raise ValueError(f"max_evals must be a positive integer, got {max_evals!r}")
    check_limit("epochs", max_evals, "max_evals")
    t_start = time.perf_counter()
    own = evaluator is None
    ev = Evaluator(plant, **kw) if own else evaluator
    try:
        search = _PidSearch(ev, parse_cases(cases), tf, max_evals, stable_on)
        u0 = search.start(x0)
        try:
            if method == "nelder-mead":
                search.nelder_mead(u0)
            else:
                search.random(u0, seed)
        except _BudgetSpent:
            pass
    finally:
        if own:
            ev.close()
    return search.result(method, time.perf_counter() - t_start)


class _PidSearch:
    """The state of one `tune_pid` search: the evaluations so far (``history``), the best
    point, the points already answered (``seen``) and the count of rejected ones."""

    def __init__(self, ev: Evaluator, cases: list, tf: float | None, max_evals: int,
                 stable_on: str | None) -> None:
        self.ev, self.cases, self.tf, self.max_evals = ev, cases, tf, max_evals
        self.stable_on = stable_on
        self.sims_before = ev.n_simulated
        self.history: list[dict[str, float]] = []
        self.best: dict[str, Any] = {"reward": -math.inf}
        self.seen: dict[tuple[float, float, float], float] = {}
        self.stable = _stability_check(ev, stable_on, tf)
        self.rejected = 0

    @staticmethod
    def gains(u: np.ndarray) -> tuple[float, float, float]:
        return tuple(0.0 if ui <= _LOG_FLOOR else float(10.0**ui) for ui in u)

    def spec_of(self, g: tuple[float, float, float]) -> dict[str, Any]:
        s = {"type": "pid", "kp": g[0], "ki": g[1], "kd": g[2]}
        if self.tf is not None:
            s["tf"] = self.tf
        return s

    def record(self, g: tuple[float, float, float], res: EvaluationResult) -> float:
        """Keep the evaluation ``res`` of the gains ``g``; return its mean reward."""
        r = res.mean["reward"]
        self.history.append({"kp": g[0], "ki": g[1], "kd": g[2], "reward": r,
                             "std": res.std["reward"]})
        if r > self.best["reward"]:
            self.best.update(reward=r, std=res.std["reward"], spec=res.controller)
        self.seen[g] = -r
        return r

    def objective(self, u: np.ndarray) -> float:
        """Minus the mean reward of the log-gains ``u`` (`_BudgetSpent` once the budget is
        used; rejected and revisited points are free)."""
        g = self.gains(np.asarray(u))
        if g in self.seen:  # Nelder-Mead revisits points; they cost nothing
            return self.seen[g]
        if not self.stable(g):
            self.rejected += 1
            self.seen[g] = _REJECTED
            return _REJECTED
        if len(self.history) >= self.max_evals:
            raise _BudgetSpent
        return -self.record(g, self.ev.evaluate(self.spec_of(g), self.cases))

    def start(self, x0: Sequence[float] | None) -> np.ndarray:
        """The log-gains to start from: ``x0``, or the best of the start grid."""
        if x0 is None:
            # One parallel batch over a coarse grid; integral-dominant points matter at the
            # quarter chord, where the proportional loop alone goes unstable near Kp = 2.5.
            grid = [(kp, ratio * kp, kp / 100.0) for kp in _START_KP for ratio in _START_KI]
            grid = [g for g in grid if self.stable(g)]
            self.rejected += len(_START_KP) * len(_START_KI) - len(grid)
            if not grid:
                raise ValueError(f"no point of the start grid is stable on the "
                                 f"{self.stable_on} model; give x0")
            coarse = self.ev.evaluate_many([self.spec_of(g) for g in grid], self.cases)
            rewards = [self.record(g, res) for g, res in zip(grid, coarse, strict=True)]
            x0 = grid[int(np.argmax(rewards))]
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (3,) or not np.all(np.isfinite(x0)) or np.any(x0 < 0):
            raise ValueError(f"x0 must be three non-negative gains (kp, ki, kd), got {x0!r}")
        u0 = np.log10(np.maximum(x0, 10.0**_LOG_FLOOR))
        if not self.stable(self.gains(u0)):
            raise ValueError(f"x0 = {tuple(x0)} is not a stable loop on the {self.stable_on} "
                             "model; start from stable gains")
        if self.left < 1:
            raise ValueError(f"max_evals = {self.max_evals} leaves no budget after the "
                             f"{len(self.history)} start-point evaluations")
        return u0

    @property
    def left(self) -> int:
        return self.max_evals - len(self.history)

    @property
    def tries(self) -> int:
        """Objective calls allowed after the start: rejected points cost no simulation,
        so they get their own, generous allowance."""
        return self.left + 10 * self.max_evals

    def nelder_mead(self, u0: np.ndarray) -> None:
        import scipy.optimize

        simplex = np.vstack([u0] + [u0 + 0.5 * np.eye(3)[i] for i in range(3)])
        scipy.optimize.minimize(self.objective, u0, method="Nelder-Mead",
                                options={"maxfev": self.left if self.stable_on is None
                                         else self.tries,
                                         "initial_simplex": simplex,
                                         "xatol": 0.01, "fatol": 0.01})

    def random(self, u0: np.ndarray, seed: int) -> None:
        rng = np.random.default_rng(seed)
        tries = self.tries
        self.objective(u0)
        for _ in range(tries - 1):  # ends with _BudgetSpent once max_evals are spent
            self.objective(u0 + rng.uniform(-1.0, 1.0, size=3))

    def result(self, method: str, wall_time: float) -> TuneResult:
        return TuneResult(spec=self.best["spec"], mean_reward=float(self.best["reward"]),
                          std_reward=float(self.best["std"]),
                          n_evaluations=len(self.history),
                          n_simulations=self.ev.n_simulated - self.sims_before,
                          wall_time=wall_time, history=self.history, method=method,
                          cases=[c.name for c in self.cases], stable_on=self.stable_on,
                          n_rejected=self.rejected)


# The objective of a rejected (unstable) point: worse than any simulated reward.
_REJECTED = 1e12


def _stability_check(ev: Evaluator, model: str | None,
                     tf: float | None) -> Callable[[tuple[float, float, float]], bool]:
    """``gains -> bool``: is the PID loop stable on the linear ``model`` (always True
    without a model)?"""
    if model is None:
        return lambda g: True
    from gustctrl.linear.analysis import loop_spectral_radius, pid_statespace

    plant = ev.plant
    pivot, dt = float(plant.pivot), float(plant.dt_control)
    loop_spectral_radius(pid_statespace(0.0, dt=dt), pivot, model)  # a bad model name fails now

    def stable(g: tuple[float, float, float]) -> bool:
        return loop_spectral_radius(pid_statespace(*g, tf=tf, dt=dt), pivot, model) < 1.0

    return stable
