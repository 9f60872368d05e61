"""Where linear superposition holds and where it fails: the same open-loop input run on the
IBPM plant and on linear models (classical and fitted), with error norms.

Inputs (`comparison_inputs`), in order of growing disturbance:

- ``manoeuvre``: the held-out smooth pitch manoeuvre (`fit.smooth_manoeuvre`, |alpha| <= 2
  degrees), no gust;
- ``weak``: the first requested case's gusts at a small strength (default 0.03 of eq. (1)),
  plate held at alpha = 0;
- each requested case (e.g. ``single-15:0``, ``three-45:0``, ``eight-15:0``) at the
  paper's calibrated strength, plate held at alpha = 0, over the paper's episode length.

For each input and linear model the error is ||C_L,lin - C_L,ibpm||_2 / ||C_L,ibpm||_2
(`responses.relative_error`). For the first case the IBPM plant's own linearity is also
measured: its weak-gust lift scaled up by the strength ratio against its strong-gust lift
(``ibpm-scaled``), which no linear model can beat.

`p_loop_growth` checks a predicted stability boundary of the P law on any plant: the loop
a_k = Kp C_L(m_k) without gusts, kicked by one command pulse, and the growth per step of
the period-2 part of the lift (its second difference), which the linear analysis predicts
as the spectral radius of the loop (`analysis.spectral_radius`).
"""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gustctrl.aero.models import resolve_model
from gustctrl.controllers.base import BaseController
from gustctrl.evaluation import parse_cases
from gustctrl.gusts import Gust, GustSequence
from gustctrl.plant.base import Measurement, Plant, pivot_offset
from gustctrl.sim import episode_duration, simulate
from gustctrl.studies.linear_fit import smooth_manoeuvre
from gustctrl.studies.responses import Response, record, relative_error

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["ComparisonInput", "ComparisonResult", "comparison_inputs", "p_loop_growth",
           "plot_comparison", "run_comparison", "write_comparison"]

#: Default strength of the weak version of a case (eq. (1) = 1; the paper's gusts 0.177).
WEAK_STRENGTH = 0.03


@dataclass(frozen=True)
class ComparisonInput:
    """One open-loop input: alpha_ddot per step and gusts."""

    label: str
    kind: str               # "manoeuvre", "weak" or "strong"
    actions: np.ndarray
    gusts: GustSequence = field(default_factory=GustSequence)


@dataclass
class ComparisonResult:
    """The lift histories of one input on every plant, and the linear models' errors."""

    input: ComparisonInput
    pivot: float
    responses: dict[str, Response]     # "ibpm" and one per linear model
    errors: dict[str, float]           # per linear model (and "ibpm-scaled")

    def row(self) -> dict[str, Any]:
        ib = self.responses["ibpm"]
        out: dict[str, Any] = {
            "input": self.input.label, "kind": self.input.kind, "pivot": self.pivot,
            "n_gusts": len(self.input.gusts), "n_steps": ib.n_steps,
            "peak_cl_ibpm": float(np.abs(ib.cl).max()),
        }
        for name, r in self.responses.items():
            if name != "ibpm":
                out[f"peak_cl_{name}"] = float(np.abs(r.cl).max())
        out.update({f"error_{k}": v for k, v in self.errors.items()})
        return out


def _rescaled(gusts: GustSequence, strength: float) -> GustSequence:
    return GustSequence(tuple(Gust(**{**g.to_dict(), "strength": strength}) for g in gusts))


def comparison_inputs(cases: Sequence[str] = ("single-15:0",),
                      weak_strength: float = WEAK_STRENGTH, dt: float = 0.03
                      ) -> list[ComparisonInput]:
    """The manoeuvre, the weak version of the first case, and the cases themselves."""
    if not (0 < weak_strength < 1):
        raise ValueError(f"weak_strength must lie in (0, 1), got {weak_strength!r}")
    strong = [c for text in cases for c in parse_cases(text)]
    if not strong:
        raise ValueError("comparison_inputs needs at least one case, e.g. 'single-15:0'")
    out = [ComparisonInput("manoeuvre", "manoeuvre", smooth_manoeuvre(dt=dt))]
    first = strong[0]
    out.append(ComparisonInput(f"{first.name} x{weak_strength:g}", "weak",
                               np.zeros(round(episode_duration(len(first.gusts)) / dt)),
                               _rescaled(first.gusts, weak_strength)))
    for c in strong:
        n = c.n_steps or round(episode_duration(len(c.gusts)) / dt)
        out.append(ComparisonInput(c.name, "strong", np.zeros(n), c.gusts))
    return out


def run_comparison(cases: Sequence[str] = ("single-15:0",), pivot: str | float = "mid",
                   models: Sequence[str] = ("classical", "fitted"), grid: Any = None,
                   weak_strength: float = WEAK_STRENGTH, use_cache: bool = True,
                   progress: bool = False) -> list[ComparisonResult]:
    """Run `comparison_inputs` on the IBPM plant (``grid``: default the paper grid; runs
    cached on disk) and on `LinearPlant` with each of ``models``."""
    from gustctrl.flow.grid import PAPER_GRID
    from gustctrl.plant.ibpm import IBPMPlant
    from gustctrl.plant.linear import LinearPlant

    d = pivot_offset(pivot)
    for m in models:
        resolve_model(m)  # fail before the expensive runs
    if not models:
        raise ValueError("models must name at least one linear model")
    inputs = comparison_inputs(cases, weak_strength)
    ibpm = IBPMPlant(pivot=d, grid=PAPER_GRID if grid is None else grid)
    linear = {m: LinearPlant(d, model=m, dt_control=ibpm.dt_control) for m in models}
    results = []
    for inp in inputs:
        resp = {"ibpm": record(ibpm, inp.actions, inp.gusts, label=inp.label,
                               use_cache=use_cache, progress=progress)}
        n = resp["ibpm"].n_steps  # a cut IBPM run is compared on its common part
        for m, plant in linear.items():
            resp[m] = record(plant, inp.actions[:n], inp.gusts, n, label=inp.label)
        errors = {m: relative_error(resp[m].cl[:n + 1], resp["ibpm"].cl) for m in models}
        results.append(ComparisonResult(inp, d, resp, errors))
    weak = next(r for r in results if r.input.kind == "weak")
    strong = next(r for r in results if r.input.kind == "strong")
    ratio = strong.input.gusts[0].strength / weak.input.gusts[0].strength
    n = min(weak.responses["ibpm"].n_steps, strong.responses["ibpm"].n_steps)
    strong.errors["ibpm-scaled"] = relative_error(ratio * weak.responses["ibpm"].cl[:n + 1],
                                                  strong.responses["ibpm"].cl[:n + 1])
    return results


_COLOURS = {"ibpm": "k", "classical": "#d62728", "fitted": "#1f4fd6"}
_OTHER = ("#2ca02c", "#ff7f0e", "#9467bd", "#8c564b")


def plot_comparison(results: Sequence[ComparisonResult], path: str | Path | None = None,
                    title: str | None = None) -> Figure:
    """One panel per input: C_L(t) of the IBPM plant and the linear models, with each
    model's relative error in the legend. Returns the matplotlib Figure."""
    from matplotlib.figure import Figure

    from gustctrl.result_plots import save_figure

    if not results:
        raise ValueError("plot_comparison needs at least one result")
    fig = Figure(figsize=(7.5, 2.0 * len(results) + 0.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(len(results), 1, squeeze=False)[:, 0])
    for ax, res in zip(axes, results, strict=True):
        other = iter(_OTHER)
        for name, r in res.responses.items():
            label = "IBPM" if name == "ibpm" else f"{name}: err {res.errors[name]:.3f}"
            ax.plot(r.t, r.cl, color=_COLOURS.get(name) or next(other),
                    lw=1.6 if name == "ibpm" else 1.2, ls="-" if name == "ibpm" else "--",
                    label=label + (" (cut)" if r.cut else ""))
        extra = f", IBPM vs its scaled weak run: err {res.errors['ibpm-scaled']:.3f}" \
            if "ibpm-scaled" in res.errors else ""
        ax.set_title(f"{res.input.label} ({res.input.kind}){extra}", fontsize=8)
        ax.set_ylabel("$C_L$")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.legend(fontsize=7, loc="best")
    axes[-1].set_xlabel("$t^*$")
    if title:
        fig.suptitle(title, fontsize=9)
    if path is not None:
        save_figure(fig, path)
    return fig


def write_comparison(results: Sequence[ComparisonResult], out_dir: str | Path,
                     stem: str = "compare") -> dict[str, Path]:
    """Write ``<stem>.png``, ``<stem>.csv`` (one row per input) and ``<stem>.json`` (the
    rows plus the lift histories) into ``out_dir``; returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = [r.row() for r in results]
    keys = list(dict.fromkeys(k for row in rows for k in row))
    paths = {"png": out / f"{stem}.png", "csv": out / f"{stem}.csv", "json": out / f"{stem}.json"}
    with open(paths["csv"], "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)
    histories = [{"input": r.input.label, "gusts": r.input.gusts.to_list(),
                  "t": r.responses["ibpm"].t.tolist(),
                  "cl": {k: v.cl.tolist() for k, v in r.responses.items()}} for r in results]
    paths["json"].write_text(json.dumps({"rows": rows, "histories": histories}, indent=1))
    plot_comparison(results, paths["png"], title=f"IBPM against linear models, pivot "
                                                 f"d = {results[0].pivot:+.2f}")
    return paths


class _KickedP(BaseController):
    """a_k = kp C_L(m_k), plus ``kick`` at step 0, unclipped (the plant saturates)."""

    type_name = "kicked_p"

    def __init__(self, kp: float, kick: float) -> None:
        self.kp, self.kick, self.dt_control = kp, kick, None
        self.reset()

    def reset(self) -> None:
        self._first = True

    def __call__(self, m: Measurement) -> float:
        a = self.kp * m.cl + (self.kick if self._first else 0.0)
        self._first = False
        return a

    def spec(self) -> dict[str, Any]:
        return {"type": self.type_name, "kp": self.kp, "kick": self.kick}


def p_loop_growth(plant: Plant, kp: float, n_steps: int = 60, kick: float = 1.0,
                  skip: int = 5) -> dict[str, Any]:
    """Growth per step of the period-2 lift oscillation of the kicked P loop on ``plant``.

    Runs a_k = Kp C_L(m_k) (+ ``kick`` at step 0) from the reset state without gusts, and
    fits |second difference of C_L| between step ``skip`` and the last step before the
    command first saturates (or the end): > 1 is an unstable loop, < 1 a stable one. Once
    the command saturates, an unstable loop settles into a bounded chatter.
    """
    if not (isinstance(n_steps, int) and n_steps > skip + 3 and skip >= 1):
        raise ValueError(f"need integers skip >= 1 and n_steps > skip + 3, got "
                         f"n_steps={n_steps!r}, skip={skip!r}")
    traj = simulate(plant, _KickedP(kp, kick), n_steps=n_steps)
    cl, applied = traj.cl, traj.applied
    lo, hi = plant.action_limits
    sat = np.flatnonzero((np.array(applied) <= lo) | (np.array(applied) >= hi))
    second = np.abs(np.diff(np.array(cl), 2))
    end = min(len(second) - 1, int(sat[0]) if sat.size else len(second) - 1)
    if end - skip < 3 or second[skip] == 0:
        growth = float("nan")
    else:
        # least-squares slope of log|second difference|: robust to the beat of two modes
        k = np.arange(skip, end + 1)
        growth = float(np.exp(np.polyfit(k, np.log(second[k] + 1e-300), 1)[0]))
    return {"kp": float(kp), "growth": growth, "window": [skip, end],
            "saturated_steps": int(sat.size), "steps": len(applied),
            "max_abs_cl": float(np.abs(cl).max()), "cut": bool(traj.cut)}
