"""Paired comparison of two controllers' evaluations on the same cases.

Two controllers run on the same seeded case set face the same gusts, so the question
"is A better than B" is about the per-case differences, not about two means whose
case-to-case spread (often 5-20 in reward) swamps a gain of a few tenths. `paired`
reports the mean and median of the differences, how many cases each side wins, a
bootstrap confidence interval of the mean difference and the Wilcoxon signed-rank test,
and the cases with the largest gain and loss. `load_results` reads what ``gustctrl
evaluate --out`` and ``gustctrl sweep --out`` write.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gustctrl.controllers.spec import canonical_spec, format_spec
from gustctrl.evaluation.evaluator import _NUMERIC, EvaluationResult

__all__ = ["METRICS", "PairedComparison", "load_results", "paired", "select_result"]

#: The per-case metrics an evaluation records (and `paired` can compare).
METRICS: tuple[str, ...] = _NUMERIC


def _result_from_dict(d: dict[str, Any], where: str) -> EvaluationResult:
    try:
        per_case = [{k: v for k, v in m.items() if k != "case"} for m in d["per_case"]]
        return EvaluationResult(controller=dict(d["controller"]), plant=dict(d["plant"]),
                                cases=[str(c) for c in d["cases"]], per_case=per_case,
                                n_simulated=int(d.get("n_simulated", 0)),
                                wall_time=float(d.get("wall_time", 0.0)))
    except (KeyError, TypeError, AttributeError, ValueError) as exc:
        raise ValueError(f"{where}: not an evaluation result (missing or bad {exc})") from None


def load_results(path: str | Path) -> list[EvaluationResult]:
    """The evaluation results in a JSON file of ``gustctrl evaluate --out`` (one result or
    a list) or ``gustctrl sweep --out`` (one per swept value)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
    if isinstance(data, dict) and "per_value" in data:
        data = data["per_value"]
    items = data if isinstance(data, list) else [data]
    if not items or not all(isinstance(d, dict) for d in items):
        raise ValueError(f"{path}: expected an evaluation result, a list of them or a sweep")
    return [_result_from_dict(d, str(path)) for d in items]


def select_result(results: Sequence[EvaluationResult], controller: str | None,
                  where: str) -> EvaluationResult:
    """The result of ``controller`` (a spec string, matched canonically) among
    ``results``; None is allowed when there is only one."""
    if controller is None:
        if len(results) != 1:
            labels = ", ".join(r.label for r in results)
            raise ValueError(f"{where} holds {len(results)} controllers ({labels}): name one")
        return results[0]
    # The stored specs are canonical already; only the request may need building (which
    # reads a policy's file), so the exact string is tried first.
    for r in results:
        if r.label == controller:
            return r
    try:
        want = canonical_spec(controller)
    except (ValueError, TypeError, OSError, KeyError):
        want = None
    for r in results:
        if want is not None and r.controller == want:
            return r
    labels = ", ".join(r.label for r in results)
    raise ValueError(f"{where} has no controller {controller!r} (it holds {labels})")


@dataclass(frozen=True)
class PairedComparison:
    """Per-case differences ``metric(controller) - metric(baseline)`` and their statistics.

    ``ci`` is the percentile bootstrap interval of the mean difference at ``confidence``
    (``n_boot`` resamples of the cases, seeded: the same inputs give the same interval);
    ``wilcoxon_p`` the two-sided p-value of the Wilcoxon signed-rank test (NaN when every
    difference is zero). ``better`` / ``worse`` / ``equal`` count cases (``equal``: within
    ``tie`` in absolute value).
    """

    controller: str
    baseline: str
    metric: str
    n: int
    mean_diff: float
    median_diff: float
    std_diff: float
    better: int
    worse: int
    equal: int
    ci: tuple[float, float]
    confidence: float
    wilcoxon_p: float
    best_case: str
    best_diff: float
    worst_case: str
    worst_diff: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def row(self) -> str:
        """One Markdown table row (see `table_header`)."""
        return (f"| {self.controller} | {self.mean_diff:+.2f} | [{self.ci[0]:+.2f}, "
                f"{self.ci[1]:+.2f}] | {self.median_diff:+.2f} | {self.better} / {self.worse}"
                f" / {self.equal} | {self.wilcoxon_p:.3g} | {self.best_case} "
                f"({self.best_diff:+.2f}) | {self.worst_case} ({self.worst_diff:+.2f}) |")

    @staticmethod
    def table_header(baseline: str, metric: str = "reward", confidence: float = 0.95) -> str:
        return (f"| against {baseline} ({metric}) | mean diff | {100 * confidence:g} % CI | "
                "median diff | better / worse / equal | Wilcoxon p | largest gain | "
                "largest loss |\n|---|---|---|---|---|---|---|---|")


def paired(result: EvaluationResult, baseline: EvaluationResult, metric: str = "reward", *,
           n_boot: int = 10_000, confidence: float = 0.95, tie: float = 1e-9,
           seed: int = 0) -> PairedComparison:
    """Compare ``result`` with ``baseline`` case by case (see `PairedComparison`).

    Raises ValueError unless both were evaluated on the same cases, in the same order,
    on the same plant: a difference between other cases or plants is not paired.
    """
    if result.cases != baseline.cases:
        raise ValueError(f"{result.label} and {baseline.label} were evaluated on different "
                         f"cases ({len(result.cases)} and {len(baseline.cases)}; first "
                         f"{result.cases[:1]} and {baseline.cases[:1]})")
    revisions = [r.plant.get("solver_revision") for r in (result, baseline)]
    if None not in revisions and revisions[0] != revisions[1]:
        raise ValueError(f"{result.label} and {baseline.label} were evaluated with different "
                         f"revisions of the flow solver ({revisions[0]} and {revisions[1]}); "
                         "evaluate both with the same one")
    # Results saved before the plant recorded its solver revision lack the key; they are
    # compared on the rest of the description.
    ignore = {"solver_revision"} if None in revisions else set()
    a, b = ({k: v for k, v in r.plant.items() if k not in ignore} for r in (result, baseline))
    if a != b:
        keys = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
        raise ValueError(f"{result.label} and {baseline.label} were evaluated on different "
                         f"plants (differing in {', '.join(keys)})")
    if metric not in METRICS:
        raise ValueError(f"unknown metric {metric!r}; choose from {', '.join(METRICS)}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be between 0 and 1, got {confidence!r}")
    if n_boot < 1:
        raise ValueError(f"n_boot must be at least 1, got {n_boot!r}")
    d = result.values(metric) - baseline.values(metric)
    n = len(d)
    if n == 0:
        raise ValueError("no cases to compare")
    rng = np.random.default_rng(seed)
    boot = d[rng.integers(0, n, size=(n_boot, n))].mean(axis=1)
    alpha = 1.0 - confidence
    lo, hi = np.quantile(boot, [alpha / 2, 1 - alpha / 2])
    if np.all(np.abs(d) <= tie):
        p = math.nan
    else:
        from scipy.stats import wilcoxon

        p = float(wilcoxon(d, zero_method="wilcox").pvalue)
    i_best, i_worst = int(np.argmax(d)), int(np.argmin(d))
    return PairedComparison(
        controller=format_spec(result.controller), baseline=format_spec(baseline.controller),
        metric=metric, n=n, mean_diff=float(d.mean()), median_diff=float(np.median(d)),
        std_diff=float(d.std()), better=int(np.sum(d > tie)), worse=int(np.sum(d < -tie)),
        equal=int(np.sum(np.abs(d) <= tie)), ci=(float(lo), float(hi)),
        confidence=confidence, wilcoxon_p=p,
        best_case=result.cases[i_best], best_diff=float(d[i_best]),
        worst_case=result.cases[i_worst], worst_diff=float(d[i_worst]))
