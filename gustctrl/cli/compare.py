"""``gustctrl compare``: several controllers on one gust case, as a figure and a table.

``gustctrl compare none p:kp=60 'pid:kp=40,ki=5,kd=1' --case single-15:3 --out DIR``
writes ``DIR/compare.png`` (the paper's lift and action histories), ``DIR/compare.csv``
and ``DIR/compare.md`` (metrics per controller) and each run's trajectory
(``DIR/<i>_<type>.npz``). A spec may end in ``@mid``, ``@quarter`` or ``@<d>`` to run it
at another pivot than ``--pivot``, as in the paper's mid- versus quarter-chord figures.

With no SPEC it runs the built-in comparison, the package's main job: no control, the
best P and the best classical controller recorded in ``controllers/baselines.json`` and
the shipped transformers trained for the pivot on the plant (``controllers/registry.json``;
`gustctrl.deploy.registry.comparison_lineup`), at most five controllers, on the IBPM
plant, over ``DEFAULT_CASES``; ``--all`` adds every baseline and shipped controller of the
pivot. Several cases give one figure each (``DIR/<case>/``), one table of every run and a
summary (``DIR/summary.md``): one row per controller sorted by mean reward, with its
paired difference against the best classical controller and a flag for a controller that
saturates at every step, sits at a limit for much of an episode or lets its pitch run away.
With ``--ray local|auto|ADDRESS`` the runs are Ray tasks, all cases at once.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from gustctrl.cli import _args
from gustctrl.cli._common import (
    add_common_args,
    cases_from_args,
    check_batch_or_ray,
    plant_from_args,
    runner_from_args,
)
from gustctrl.errors import UsageError

if TYPE_CHECKING:
    from gustctrl.sim import Trajectory

__all__ = ["DEFAULT_CASES", "register", "split_pivot"]

#: Cases of the built-in comparison: two single-gust, one three-gust and one eight-gust
#: evaluation case (eight-15:11, whose no-control reward, -800, is the set's nearest to the
#: paper's representative eight-gust case, -755).
DEFAULT_CASES = "single-15:1,4+three-45:0+eight-15:11"


def split_pivot(spec: str) -> tuple[str, str | float | None]:
    """``"p:kp=2@quarter"`` -> ``("p:kp=2", "quarter")``; no suffix -> ``(spec, None)``."""
    head, sep, tail = spec.rpartition("@")
    if not sep or not head:
        return spec, None
    if tail in ("mid", "quarter"):
        return head, tail
    try:
        float(tail)
    except ValueError:
        return spec, None  # an '@' that is part of the spec (e.g. a file name)
    try:
        return head, _args.pivot(tail)
    except argparse.ArgumentTypeError as exc:
        raise UsageError(f"controller {spec!r}: pivot @{tail}: {exc}") from None


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "compare", help="compare controllers on one gust case (figure + table)",
        description="Simulate each controller on the same case and plot their lift and "
        "pitch-acceleration histories with their rewards and norms.")
    p.add_argument("controllers", nargs="*", metavar="SPEC",
                   help="controller specs, optionally SPEC@PIVOT; none: the built-in "
                   "comparison (baselines and shipped controllers on the IBPM plant)")
    p.add_argument("--case", default=None,
                   help="cases: SET:INDEX[,INDEX...] such as single-15:3, sets joined by '+', "
                   f"or a gusts JSON file (default single-15:0; {DEFAULT_CASES} for the "
                   "built-in comparison)")
    p.add_argument("--labels", default=None, help="comma-separated legend labels")
    p.add_argument("--out", type=Path, default=Path("gustctrl-out/compare"),
                   help="output folder (default gustctrl-out/compare)")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON")
    p.add_argument("--all", action="store_true", dest="everything",
                   help="built-in comparison: every recorded baseline and every shipped "
                   "controller of the pivot, not only the best of each kind")
    add_common_args(p)
    p.set_defaults(func=run, plant=None)


def _builtin_specs(args: argparse.Namespace) -> tuple[list[str], list[str], list[str]]:
    from gustctrl.deploy.registry import comparison_lineup

    lineup = comparison_lineup(args.pivot, args.plant, everything=args.everything)
    return ([json.dumps(e.spec) for e in lineup], [e.label for e in lineup],
            [e.role for e in lineup])


def run(args: argparse.Namespace) -> int:
    from gustctrl.controllers import controller_from_spec

    builtin = not args.controllers
    if args.plant is None:
        args.plant = "ibpm"
    if args.case is None:
        args.case = DEFAULT_CASES if builtin else "single-15:0"
    specs, labels, roles = (_builtin_specs(args) if builtin
                            else (args.controllers, None, None))
    if args.labels:
        labels = args.labels.split(",")
    cases = cases_from_args(args.case, "--case")
    if labels is not None and len(labels) != len(specs):
        raise UsageError(f"--labels gives {len(labels)} labels for {len(specs)} controllers")
    jobs = [split_pivot(text) for text in specs]
    for spec, _ in jobs:  # bad specs fail here, in one line, not inside a worker
        controller_from_spec(spec)
    _args.output_dir(args.out, "--out")
    trajectories = _simulate_all(args, cases, jobs)
    rows = []
    for j, case in enumerate(cases):
        out = args.out / case.name.replace(":", "_") if len(cases) > 1 else args.out
        runs = {}
        for i, (_, pivot) in enumerate(jobs):
            traj = trajectories[j, i]
            label = labels[i] if labels else describe_run(traj, pivot)
            runs[label] = traj
        rows.extend({"case": case.name, "index": i, **r}
                    for i, r in enumerate(_write_case(args, case, runs, out)))
    _write_tables(rows, args.out, args.json, args.plant)
    from gustctrl.comparison import summarize

    _write_summary(summarize(rows, roles), args.out, quiet=args.json)
    return 0


def describe_run(traj: Trajectory, pivot: str | float | None) -> str:
    """The default legend label of a run: its controller, and its pivot if not --pivot's."""
    from gustctrl.result_plots import describe

    label = describe(traj.meta["controller"])
    return label if pivot is None else f"{label} @{pivot}"


# Plants of this process, by spec: one per pivot, reused across controllers and cases (and,
# in a Ray worker, across tasks). A run resets its plant, so reuse does not change results.
_PLANTS: dict[str, object] = {}


def _plant_key(plant_spec) -> str:
    return json.dumps(plant_spec.to_dict(), sort_keys=True, default=str)


def _simulate_job(plant_spec, spec: str, gusts, n_steps: int | None, progress: bool):
    """One controller on one case (in this process or as a Ray task)."""
    from gustctrl.controllers import controller_from_spec
    from gustctrl.sim import simulate

    key = _plant_key(plant_spec)
    if key not in _PLANTS:
        _PLANTS[key] = plant_spec()
    return simulate(_PLANTS[key], controller_from_spec(spec), gusts, n_steps=n_steps,
                    progress=progress)


def _simulate_all(args, cases, jobs) -> dict:
    """Trajectories by (case index, controller index): as Ray tasks (``--ray``), in
    ``--workers`` processes, or here; with ``--batch`` on batched plants."""
    check_batch_or_ray(args)
    runner = runner_from_args(args)
    workers = 1 if runner is not None else max(1, int(args.workers))
    progress = runner is None and workers == 1 and not args.no_progress
    items = [((j, i), (plant_from_args(args, pivot), spec, case.gusts, args.steps, progress))
             for j, case in enumerate(cases) for i, (spec, pivot) in enumerate(jobs)]
    if runner is not None:
        return dict(runner.map(_simulate_job, items))
    if args.batch > 1:
        chunks = _batch_chunks(items, args.batch, workers)
        run_chunk = _simulate_chunk
    else:
        chunks = [([key], task) for key, task in items]
        run_chunk = _simulate_one
    if workers == 1 or len(chunks) == 1:
        try:
            return {k: t for keys, task in chunks
                    for k, t in zip(keys, run_chunk(*task), strict=True)}
        finally:
            _PLANTS.clear()
    return _in_pool(args, workers, chunks, run_chunk)


def _in_pool(args, workers: int, chunks: list, run_chunk) -> dict:
    """The chunks in a pool of ``workers`` processes, with one bar over the runs."""
    from gustctrl.progress import progress_bar as tqdm
    from gustctrl.runners import ProcessPoolRunner

    out = {}
    n_runs = sum(len(keys) for keys, _ in chunks)
    pool = ProcessPoolRunner(min(workers, len(chunks)))
    try:
        with tqdm(total=n_runs, disable=args.no_progress, desc="compare", leave=False) as bar:
            # a failed run or Ctrl-C: the runner starts none of the rest
            for keys, results in pool.map(run_chunk, chunks):
                out.update(zip(keys, results, strict=True))
                bar.update(len(keys))
    finally:
        pool.close()
    return out


def _simulate_one(plant_spec, spec: str, gusts, n_steps: int | None, progress: bool) -> list:
    return [_simulate_job(plant_spec, spec, gusts, n_steps, progress)]


def _batch_chunks(items, batch: int, workers: int) -> list:
    """The jobs grouped by plant, each group split into at most ``workers`` chunks of
    whole batches; a chunk is ``(keys, (plant_spec, specs, gusts, steps, batch, progress))``."""
    from gustctrl.evaluation.evaluator import deal_batches

    by_plant: dict[str, list] = {}
    for key, task in items:
        by_plant.setdefault(_plant_key(task[0]), []).append((key, task))
    chunks = []
    for group in by_plant.values():
        for part in deal_batches(group, batch, workers):
            keys = [k for k, _ in part]
            tasks = [t for _, t in part]
            chunks.append((keys, (tasks[0][0], [t[1] for t in tasks], [t[2] for t in tasks],
                                  [t[3] for t in tasks], batch, tasks[0][4])))
    return chunks


def _simulate_chunk(plant_spec, specs: list[str], gusts: list, n_steps: list, batch: int,
                    progress: bool) -> list:
    """Several runs on one batched plant of ``min(batch, runs)`` slots (here or in a worker)."""
    from gustctrl.controllers import controller_from_spec
    from gustctrl.sim import simulate_batch

    plants = plant_spec.batch(min(batch, len(specs)))
    return simulate_batch(plants, [controller_from_spec(s) for s in specs], gusts,
                          n_steps=n_steps, progress=progress)


def _write_case(args, case, runs: dict, out: Path) -> list[dict]:
    from gustctrl.result_plots import plot_histories

    out.mkdir(parents=True, exist_ok=True)
    plot_histories(runs, title=f"{case.name}, plant {args.plant}", path=out / "compare.png")
    rows = []
    for i, (label, traj) in enumerate(runs.items()):
        traj.save(out / f"{i}_{traj.meta['controller']['type']}.npz")
        rows.append({"label": label, **traj.metrics(), "controller": traj.meta["controller"]})
    print(f"case {case.name}: wrote {out}/compare.png", flush=True)
    return rows


def _write_tables(rows: list[dict], out: Path, as_json: bool, plant: str) -> None:
    keys = ["reward", "cl_norm", "action_norm", "iae", "peak_cl", "saturated_fraction", "cut"]
    csv = ["case,label," + ",".join(keys)]
    md = ["| case | controller | sum r_t | ||C_L||_2 | ||alpha_ddot||_2 | IAE | peak |C_L| | "
          "saturated | cut |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        csv.append(f'{r["case"]},"{r["label"]}",' + ",".join(repr(r[k]) for k in keys))
        md.append(f"| {r['case']} | {r['label']} | {r['reward']:.2f} | {r['cl_norm']:.4f} | "
                  f"{r['action_norm']:.3f} | {r['iae']:.4f} | {r['peak_cl']:.3f} | "
                  f"{100 * r['saturated_fraction']:.0f}% | {'yes' if r['cut'] else 'no'} |")
    out.mkdir(parents=True, exist_ok=True)
    (out / "compare.csv").write_text("\n".join(csv) + "\n")
    (out / "compare.md").write_text("\n".join(md) + "\n")
    if as_json:
        print(json.dumps({"plant": plant, "runs": rows}, indent=1, default=float))
    else:
        print(f"plant {plant}")
        print("\n".join(md))
        print(f"wrote {out}/compare.csv, compare.md, the figures and the trajectories")


def _write_summary(summary: list[dict], out: Path, quiet: bool) -> None:
    from gustctrl.comparison import summary_table

    md = summary_table(summary)
    (out / "summary.md").write_text(md + "\n")
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    if not quiet:
        print(f"summary over {summary[0]['cases'] if summary else 0} cases, sorted by mean "
              "reward (differences are case by case, against the best classical controller):")
        print(md)
