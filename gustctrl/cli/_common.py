"""Options and argument readers shared by the sub-commands that run controllers on a plant
(``gustctrl evaluate``, ``compare``, ``sweep``, ``train``, ...): the plant, parallelism and
cache options (`add_common_args`, `add_ray_arg`) and what they turn into (`plant_from_args`,
`evaluator_options`, `runner_from_args`, `cache_dir_from_args`, `cases_from_args`).

Each command module keeps only its own options and its ``run``; argument *types* and path
checks are in `gustctrl.cli._args`.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gustctrl.cli import _args
from gustctrl.controllers.spec import parse_value
from gustctrl.errors import UsageError

if TYPE_CHECKING:
    from gustctrl.cluster import RayRunner
    from gustctrl.evaluation import PlantSpec

__all__ = ["add_common_args", "add_ray_arg", "cache_dir_from_args", "cases_from_args",
           "check_batch_or_ray", "default_cache_dir", "evaluator_options", "plant_from_args",
           "runner_from_args"]


def default_cache_dir() -> Path:
    """The ``evaluation`` subfolder of the gustctrl cache root (`gustctrl.cache`)."""
    from gustctrl import cache

    return cache.cache_dir("evaluation", create=False)


def add_common_args(p: argparse.ArgumentParser,
                    pivot_help: str = "pitch axis: mid, quarter, or an offset d from mid-chord",
                    pivot_type: Callable[[str], Any] = _args.pivot) -> None:
    """Plant, parallelism and cache options."""
    g = p.add_argument_group("plant and run")
    g.add_argument("--plant", default="ibpm",
                   help="plant kind: ibpm (the viscous flow, paper grid), linear, or "
                   "module:factory (default ibpm)")
    g.add_argument("--pivot", default="mid", type=pivot_type, help=pivot_help)
    g.add_argument("--plant-opt", action="append", default=[], metavar="KEY=VALUE",
                   help="extra plant constructor option (repeatable), e.g. model=br")
    g.add_argument("--steps", type=_args.limited("episode_steps"), default=None,
                   help="control steps per episode (default: 100 up to 3 gusts, 200 for 8)")
    g.add_argument("--workers", type=_args.limited("workers"), default=2,
                   help="worker processes (default 2)")
    g.add_argument("--batch", type=_args.limited("batch"), default=1, metavar="B",
                   help="march B cases together on one batched plant per worker (IBPM: one "
                   "batched solver call per step; with --plant-opt dtype=float32 about 0.4 "
                   "of the per-case time); default 1, each case on its own plant")
    add_ray_arg(g, "run the cases as Ray tasks instead of worker processes")
    g.add_argument("--cache", type=Path, default=None,
                   help=f"results cache folder (default {default_cache_dir()})")
    g.add_argument("--no-cache", action="store_true", help="neither read nor write the cache")
    g.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def check_batch_or_ray(args: argparse.Namespace) -> None:
    """Refuse ``--batch B`` beside ``--ray`` before Ray starts (Ray runs one case per task)."""
    if args.ray is not None and args.batch > 1:
        raise UsageError("--batch and --ray: give one of them (Ray runs one case per task)")


def evaluator_options(args: argparse.Namespace) -> dict[str, Any]:
    """The `gustctrl.evaluation.Evaluator` options of `add_common_args` (all but the plant)."""
    check_batch_or_ray(args)
    return {"n_workers": args.workers, "cache_dir": cache_dir_from_args(args),
            "progress": not args.no_progress, "runner": runner_from_args(args),
            "batch": args.batch}


def add_ray_arg(p: argparse.ArgumentParser | argparse._ArgumentGroup, what: str) -> None:
    """The ``--ray local|auto|ADDRESS`` option (needs the ``cluster`` extra)."""
    p.add_argument("--ray", default=None, type=_args.ray_address, metavar="local|auto|ADDRESS",
                   help=f"{what}: 'local' starts Ray on this machine, 'auto' joins the "
                   "running cluster, or give its address (HOST:PORT, ray://HOST:PORT)")


def runner_from_args(args: argparse.Namespace) -> RayRunner | None:
    """A `gustctrl.cluster.RayRunner` for ``--ray``, or None (the process pool).

    Ray missing or a cluster that does not answer is a `gustctrl.cluster.ClusterError`
    naming ``--ray`` (reported by the command line in one line, exit status 2).
    """
    if getattr(args, "ray", None) is None:
        return None
    from gustctrl.cluster import RayRunner

    return RayRunner(args.ray, option="--ray")


def plant_from_args(args: argparse.Namespace,
                    pivot: str | float | None = None) -> PlantSpec:
    """The `PlantSpec` the options describe (``pivot`` overrides ``--pivot``)."""
    from gustctrl.evaluation import PlantSpec

    options: dict[str, Any] = {}
    for item in args.plant_opt:
        key, eq, value = item.partition("=")
        if not eq:
            raise UsageError(f"--plant-opt expects KEY=VALUE, got {item!r}")
        options[key.strip()] = parse_value(value.strip())
    piv = args.pivot if pivot is None else pivot
    return PlantSpec(args.plant, piv, options)


def cache_dir_from_args(args: argparse.Namespace) -> Path | None:
    """The results cache folder (created now, so a bad ``--cache`` fails before any work)."""
    if args.no_cache:
        return None
    return _args.output_dir(args.cache if args.cache is not None else default_cache_dir(),
                            "--cache")


def cases_from_args(text: str, option: str = "--cases") -> list:
    """The cases ``text`` names (`gustctrl.evaluation.parse_cases`); errors name ``option``."""
    from gustctrl.evaluation import parse_cases

    try:
        return parse_cases(text)
    except (ValueError, TypeError, OSError) as exc:
        from gustctrl.cli import _one_line

        raise UsageError(f"{option} {text}: {_one_line(exc)}") from None
