"""Several controllers on the same gust cases: trajectories, a table, a ranked summary.

`compare` is the Python form of ``gustctrl compare``: it runs each controller (a spec, or
any object that follows the `Controller` protocol) on each case of one plant, here in this
process, and returns the trajectories with the metrics of every run and a `summarize`d
ranking, optionally writing the paper-style figure of each case. `summarize` ranks
controllers by their mean reward over the cases, pairs each with a reference controller
case by case, and flags runs that saturate at every step, sit at an actuation limit for
much of an episode, or let the pitch run away.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gustctrl.controllers.spec import controller_from_spec, describe_spec
from gustctrl.evaluation import PlantLike, parse_cases, plant_factory
from gustctrl.sim import Trajectory, simulate

__all__ = ["SATURATION_FLAG", "Comparison", "compare", "summarize"]

#: A run is flagged when it sits at an actuation limit on more than this share of its
#: steps (a chattering policy, or a loop at its stability edge); 1.0 means every step.
SATURATION_FLAG = 0.10


@dataclass
class Comparison:
    """What `compare` returns.

    Attributes
    ----------
    trajectories : dict
        ``{case name: {label: Trajectory}}``.
    rows : list of dict
        One per run: ``case``, ``index`` (the controller's position), ``label`` and the
        run's `Trajectory.metrics`.
    summary : list of dict
        `summarize` of ``rows``.
    """

    trajectories: dict[str, dict[str, Trajectory]]
    rows: list[dict[str, Any]]
    summary: list[dict[str, Any]]


def compare(controllers: Mapping[str, Any] | Sequence[Any], cases: Any = "single-15:0",
            plant: PlantLike = "ibpm", *, reference: str | None = None,
            n_steps: int | None = None, out: str | Path | None = None) -> Comparison:
    """Run every controller on every case of ``plant`` and rank them.

    Parameters
    ----------
    controllers : mapping label -> controller, or sequence of controllers
        Specs (``"p:kp=60"``, dicts) or controller objects; without labels each is
        labelled by its spec.
    cases : case-set spec, optional
        As for `gustctrl.evaluate` (``"single-15:1,4+three-45:0"``).
    plant : PlantSpec, kind string, mapping or factory
        As for `gustctrl.evaluate`; default the IBPM plant at mid chord.
    reference : str, optional
        The label the summary pairs the others against (e.g. the best classical one).
    n_steps : int, optional
        Control steps per run (default: the episode length of each case).
    out : path, optional
        Write ``<out>/<case>/compare.png`` per case and ``<out>/summary.md``.
    """
    items = (list(controllers.items()) if isinstance(controllers, Mapping)
             else [(None, c) for c in controllers])
    built = []
    for label, c in items:
        ctrl = c if callable(c) and hasattr(c, "reset") else controller_from_spec(c)
        built.append((label or describe_spec(ctrl.spec()), ctrl))
    labels = [label for label, _ in built]
    if len(set(labels)) != len(labels):
        raise ValueError(f"controller labels must differ, got {labels}")
    if reference is not None and reference not in labels:
        raise ValueError(f"reference {reference!r} is not one of the labels {labels}")
    the_plant = plant_factory(plant)()
    trajectories: dict[str, dict[str, Trajectory]] = {}
    rows = []
    for case in parse_cases(cases):
        runs = {}
        for i, (label, ctrl) in enumerate(built):
            runs[label] = simulate(the_plant, ctrl, case.gusts, n_steps=case.n_steps or n_steps)
            rows.append({"case": case.name, "index": i, "label": label,
                         **runs[label].metrics()})
        trajectories[case.name] = runs
    roles = ["best classical" if label == reference else "" for label in labels]
    summary = summarize(rows, roles if reference is not None else None)
    if out is not None:
        from gustctrl.result_plots import plot_histories

        out = Path(out)
        for name, runs in trajectories.items():
            plot_histories(runs, title=name, path=out / name.replace(":", "_") / "compare.png")
        (out / "summary.md").write_text(summary_table(summary) + "\n")
    return Comparison(trajectories, rows, summary)


def summarize(rows: list[dict], roles: list[str] | None = None) -> list[dict]:
    """One row per controller over all cases of a comparison, sorted by mean reward.

    ``rows`` are runs with ``index`` (the controller), ``case``, ``label``, ``reward``,
    ``saturated_fraction`` and ``cut``. Each summary row has the controller's ``label``,
    ``role``, ``mean_reward``, ``min_reward``, the number of ``cases``, the largest
    ``saturated_fraction``, ``flags`` (text; empty when none) and, when one of ``roles``
    is ``"best classical"``, ``vs_classical``: the mean of its case-by-case reward
    differences against that controller and the number of cases it wins.
    """
    by_index: dict[int, list[dict]] = {}
    for r in rows:
        by_index.setdefault(r["index"], []).append(r)
    reference = None
    if roles and "best classical" in roles:
        ref_runs = by_index.get(roles.index("best classical"), [])
        reference = {r["case"]: r["reward"] for r in ref_runs}
    out = []
    for i, runs in by_index.items():
        rewards = [r["reward"] for r in runs]
        sat = max(r["saturated_fraction"] for r in runs)
        flags = []
        if any(r["cut"] for r in runs):
            flags.append("pitch runaway (" + ", ".join(r["case"] for r in runs if r["cut"]) + ")")
        if sat >= 1.0 - 1e-12:
            flags.append("saturated at every step")
        elif sat > SATURATION_FLAG:
            worst = max(runs, key=lambda r: r["saturated_fraction"])
            flags.append(f"at a limit on {100 * sat:.0f}% of steps ({worst['case']})")
        role = roles[i] if roles else ""
        row = {"label": runs[0]["label"], "role": role,
               "mean_reward": float(np.mean(rewards)), "min_reward": float(min(rewards)),
               "cases": len(runs), "saturated_fraction": sat, "flags": "; ".join(flags)}
        if reference is not None and role != "best classical":
            diffs = [r["reward"] - reference[r["case"]] for r in runs if r["case"] in reference]
            row["vs_classical"] = {"mean": float(np.mean(diffs)),
                                   "wins": int(sum(d > 0 for d in diffs)), "of": len(diffs)}
        out.append(row)
    return sorted(out, key=lambda r: -r["mean_reward"])


def summary_table(summary: list[dict]) -> str:
    """`summarize`'s rows as a Markdown table."""
    md = ["| controller | mean sum r_t | worst case | against the best classical | "
          "most saturated | flags |", "|---|---|---|---|---|---|"]
    for r in summary:
        vs = r.get("vs_classical")
        vs_text = ("(reference)" if r["role"] == "best classical" else
                   f"{vs['mean']:+.2f} (better on {vs['wins']} of {vs['of']})" if vs else "")
        md.append(f"| {r['label']} | {r['mean_reward']:.2f} | {r['min_reward']:.2f} | {vs_text} "
                  f"| {100 * r['saturated_fraction']:.0f}% | {r['flags'] or '-'} |")
    return "\n".join(md)
