"""Controllers evaluated on case sets: the plant recipe (`PlantSpec`, from
`gustctrl.plant.factory`), the runner (`gustctrl.runners`: this process, a worker pool,
Ray) of chunks of the cases on plant batches, and the on-disk cache of their metrics."""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import pickle
import platform
import time
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gustctrl import __version__, cache
from gustctrl.controllers.base import Controller
from gustctrl.controllers.spec import (
    OBJECT_TYPE,
    canonical_spec,
    controller_factory,
    controller_from_spec,
    describe_spec,
    format_spec,
)
from gustctrl.evaluation.cases import parse_cases
from gustctrl.flow.solver import SOLVER_REVISION
from gustctrl.gusts import GustSequence
from gustctrl.limits import check_limit
from gustctrl.plant.base import Plant, PlantBatch, PlantList
from gustctrl.plant.factory import PlantSpec
from gustctrl.reward import RewardConfig
from gustctrl.runners import InProcessRunner, ProcessPoolRunner, Runner
from gustctrl.sim import iter_batch, resolve_steps

PlantLike = PlantSpec | Mapping[str, Any] | str | Callable[[], Plant]


def plant_factory(plant: PlantLike) -> Callable[[], Plant]:
    """What builds the plant ``plant`` names: a `PlantSpec` as it is, a kind string or a
    ``{"kind", "pivot", ...}`` mapping as a `PlantSpec`, or a factory as it is."""
    if isinstance(plant, PlantSpec):
        return plant
    if isinstance(plant, str):
        return PlantSpec(plant)
    if isinstance(plant, Mapping):
        d = dict(plant)
        return PlantSpec(d.pop("kind", "ibpm"), d.pop("pivot", "mid"),
                         dict(d.pop("options", {}), **d))
    if callable(plant):
        return plant
    raise TypeError(f"plant must be a PlantSpec, dict, kind string or factory, got {plant!r}")


# == evaluation ===========================================================================
_NUMERIC = ("reward", "cl_norm", "action_norm", "iae", "ise", "peak_cl", "max_alpha",
            "saturated_fraction", "n_steps", "cut")


@dataclass
class EvaluationResult:
    """Per-case metrics of one controller on a list of cases, with their statistics.

    ``mean``/``std`` are over cases (population std, ddof = 0); for ``cut`` the mean is the
    fraction of cut runs.
    """

    controller: dict[str, Any]
    plant: dict[str, Any]
    cases: list[str]
    per_case: list[dict[str, Any]]
    n_simulated: int = 0
    wall_time: float = 0.0

    def values(self, metric: str = "reward") -> np.ndarray:
        return np.array([float(m[metric]) for m in self.per_case])

    @property
    def mean(self) -> dict[str, float]:
        return {k: float(np.mean(self.values(k))) for k in _NUMERIC}

    @property
    def std(self) -> dict[str, float]:
        return {k: float(np.std(self.values(k))) for k in _NUMERIC}

    @property
    def label(self) -> str:
        return format_spec(self.controller)

    def to_dict(self) -> dict[str, Any]:
        return {"controller": self.controller, "controller_string": self.label,
                "plant": self.plant, "cases": self.cases,
                "per_case": [dict(m, case=c) for m, c in zip(self.per_case, self.cases,
                                                            strict=True)],
                "mean": self.mean, "std": self.std, "n_simulated": self.n_simulated,
                "wall_time": self.wall_time}

    def summary(self) -> str:
        m, s = self.mean, self.std
        return (f"{describe_spec(self.controller)}: reward {m['reward']:.2f} ± {s['reward']:.2f}, "
                f"||C_L||_2 {m['cl_norm']:.4f}, ||alpha_ddot||_2 {m['action_norm']:.3f}, "
                f"cut {m['cut'] * 100:.0f}%, saturated {m['saturated_fraction'] * 100:.1f}% "
                f"({len(self.cases)} cases, {self.n_simulated} simulated)")


# Worker-process caches: one plant batch per plant key and slot count, one controller per
# spec.
_WORKER_PLANTS: dict[str, PlantBatch] = {}
_WORKER_CONTROLLERS: dict[str, Controller] = {}


def _worker_controller(ctrl_factory: Callable[..., Any], spec: dict[str, Any],
                       ctrl_key: str) -> Controller:
    """This process's controller for ``spec``, built once per key. ctrl_key also hashes
    the files the spec names, so an edited checkpoint is reloaded."""
    controller = _WORKER_CONTROLLERS.get(ctrl_key)
    if controller is None:
        params = {k: v for k, v in spec.items() if k != "type"}
        controller = _WORKER_CONTROLLERS[ctrl_key] = ctrl_factory(**params)
    return controller


_RECORD_METRICS = ("reward", "cl_norm", "action_norm", "n_steps", "cut")


def _decode_record(payload: bytes, key: str) -> dict[str, Any]:
    """The metrics of a cache record, after a schema check (raises on a foreign record)."""
    record = cache.decode_json(payload)
    if not isinstance(record, Mapping) or record.get("key") != key:
        raise ValueError("the record belongs to another key")
    metrics = record.get("metrics")
    if not isinstance(metrics, Mapping):
        raise ValueError("no 'metrics' object")
    bad = [k for k in _RECORD_METRICS
           if not isinstance(metrics.get(k), int | float) or not math.isfinite(metrics[k])]
    if bad:
        raise ValueError(f"metric(s) {bad} missing or not finite numbers")
    return dict(metrics)


def runtime_key(plant: Plant | None = None) -> dict[str, Any]:
    """What besides the inputs a result's last bits depend on (part of every cache key).

    Runs are bit-identical only on the same machine type with the same thread counts
    (BLAS and torch reductions split work by thread), and IBPM runs also depend on the
    exact developed flow they start from (a rebuilt one may differ by ~1e-13). The key
    therefore holds the CPU architecture, the thread-count settings and, for a plant
    with a developed flow, that flow's sha256.
    """
    threads = {v: os.environ.get(v) for v in _THREAD_VARS}
    key: dict[str, Any] = {"machine": platform.machine(), "system": platform.system(),
                           "cpus": os.cpu_count(), "threads": threads}
    report = getattr(plant, "warmup_report", None)
    if isinstance(report, Mapping) and report.get("state_sha256"):
        key["initial_flow"] = report["state_sha256"]
    return key


_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def deal_batches(items: Sequence[Any], batch: int, n_workers: int) -> list[list[Any]]:
    """``items`` split for ``n_workers`` workers running batches of ``batch``: as many
    chunks as there are workers with a whole batch to do (at least one), the items dealt
    round-robin so that the chunks take alike. `Evaluator` and ``gustctrl compare`` use it.
    """
    n = max(1, min(n_workers, -(-len(items) // batch)))
    return [list(items[c::n]) for c in range(n)]


def _file_digests(spec: Any) -> dict[str, str]:
    """sha256 of every existing file a spec names, so a changed checkpoint misses the cache."""
    out: dict[str, str] = {}

    def walk(v: Any) -> None:
        if isinstance(v, Mapping):
            for x in v.values():
                walk(x)
        elif isinstance(v, list | tuple):
            for x in v:
                walk(x)
        elif isinstance(v, str) and len(v) < 4096 and os.path.isfile(v):
            out[v] = hashlib.sha256(Path(v).read_bytes()).hexdigest()

    walk(spec)
    return out


class Evaluator:
    """Evaluates controllers on one plant; holds the worker pool and the cache.

    Parameters
    ----------
    plant : PlantSpec, dict, str or callable
        How to build the plant (in this process, for its config, and in every worker).
        A callable must be picklable (module level) when ``n_workers > 1``.
    n_workers : int
        Worker processes (spawned). 1 runs everything in this process.
    cache_dir : path, optional
        Directory of the per-case metrics cache; None disables caching.
    reward : RewardConfig
    progress : bool
        Show a tqdm bar while simulating.
    min_pool_work : float
        Seconds of estimated simulation below which the work runs in this process even
        with ``n_workers > 1``: the first unit of work (a case, or a chunk of ``batch``
        cases) is timed here when it is at most one worker's share, and starting spawned
        workers (a few seconds) only pays off for longer work. Set 0 to always use the
        pool. Results do not depend on where a case runs.
    runner : gustctrl.runners.Runner, optional
        Runs the cases instead of the pool: an object whose ``map(fn, items)`` yields
        ``(key, fn(*args))`` for each ``(key, args)``, such as `gustctrl.cluster.RayRunner`
        (cases as Ray tasks). Every evaluation runs through one runner
        (`gustctrl.runners`: in this process, the process pool, or this one) and one
        path: chunks of at most ``batch`` cases, each on a plant batch. The cache stays
        with this evaluator: hits are answered and new results written here, exactly as
        with the pool.
    batch : int
        Plates marched together (`gustctrl.sim.iter_batch`): the cases run in chunks of
        ``batch`` on one plant batch (`make_plant_batch`: one batched solver call per
        control step for the IBPM plant), in this process or spread over the workers;
        ``batch=1`` is a batch of one, with the numbers of `gustctrl.sim.simulate`. On
        the IBPM plant a batch costs about 0.4 of the per-case time in float32 (``plant
        options dtype="float32"``; 2.37x faster in docs/evaluation.md). Results agree
        with ``batch=1`` to the round-off of the batched solver (bit for bit on plants
        without a batched implementation); the batch size is part of the cache key, so a
        batched result never answers an unbatched query.
    """

    def __init__(self, plant: PlantLike = "ibpm", n_workers: int = 2,
                 cache_dir: str | Path | None = None, reward: RewardConfig | None = None,
                 progress: bool = True, min_pool_work: float = 5.0,
                 runner: Any = None, batch: int = 1) -> None:
        if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1:
            raise ValueError(f"n_workers must be a positive integer, got {n_workers!r}")
        if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
            raise ValueError(f"batch must be a positive integer, got {batch!r}")
        check_limit("workers", n_workers, "n_workers")
        check_limit("batch", batch, "batch")
        if batch > 1 and runner is not None:
            raise ValueError("batch > 1 runs the cases on batched plants here or in worker "
                             "processes; it cannot be combined with a runner")
        self.batch = batch
        self.factory = plant_factory(plant)
        self.plant = self.factory()
        self.plant_config = json.loads(json.dumps(self.plant.config(), default=str))
        self.plant_key = cache.cache_key(self.plant_config, length=64)
        self.runtime_key = runtime_key(self.plant)
        if batch > 1:
            # the key of an unbatched result stays what it was before batches existed:
            # a batch of one gives the same numbers (cache entries stay valid)
            self.runtime_key["batch"] = batch
        self.n_workers = n_workers
        self.cache_dir = Path(cache_dir) if cache_dir is not None else None
        self.reward = RewardConfig() if reward is None else reward
        self.progress = progress
        self.min_pool_work = float(min_pool_work)
        self.runner = runner
        self.n_simulated = 0
        self._pool: ProcessPoolRunner | None = None
        if n_workers > 1:
            try:
                pickle.dumps(self.factory)
            except Exception as exc:
                raise ValueError("with n_workers > 1 the plant factory must be picklable (a "
                                 f"PlantSpec or a module-level function): {exc}") from None
        # Work in this process shares the worker caches: this evaluator's plant is the
        # one-slot batch there (`tests/test_evaluation_engine.py`: the same numbers as
        # the one-slot batched plant a worker builds).
        _WORKER_PLANTS[_slot_key(self.plant_key, 1)] = PlantList([self.plant])

    # -- pool & cache ------------------------------------------------------------------
    def __enter__(self) -> Evaluator:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        """Shut the worker pool down (the evaluator can still be used; a new pool starts)."""
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def _runner_for(self, n_units: int, local: bool) -> Runner:
        """Where ``n_units`` units of work run: a controller object that workers could not
        rebuild (``local``) runs here; else the given ``runner``; else here for one
        worker or one unit, or in this evaluator's process pool."""
        if local:
            return InProcessRunner()
        if self.runner is not None:
            return self.runner
        if self.n_workers == 1 or n_units <= 1:
            return InProcessRunner()
        if self._pool is None:
            self._pool = ProcessPoolRunner(self.n_workers)
        return self._pool

    def _cache_path(self, key: str) -> Path | None:
        return None if self.cache_dir is None else self.cache_dir / key[:2] / f"{key}.json"

    def _cache_get(self, key: str, quiet: bool = False) -> dict[str, Any] | None:
        path = self._cache_path(key)
        if path is None:
            return None
        with warnings.catch_warnings():
            if quiet:  # a re-read under the lock: any damage was reported by the first read
                warnings.simplefilter("ignore", cache.CacheWarning)
            return cache.read_entry(path, lambda payload: _decode_record(payload, key))

    def _cache_put(self, key: str, metrics: dict[str, Any]) -> None:
        path = self._cache_path(key)
        if path is not None:
            cache.write_entry(path, cache.encode_json(
                {"key": key, "metrics": metrics, "version": __version__}))

    # -- evaluation --------------------------------------------------------------------
    def evaluate(self, controller: Any, cases: Any, n_steps: int | None = None
                 ) -> EvaluationResult:
        """Metrics of one controller (spec, spec string or controller) on ``cases``."""
        return self.evaluate_many([controller], cases, n_steps=n_steps)[0]

    def evaluate_many(self, controllers: Sequence[Any], cases: Any,
                      n_steps: int | None = None) -> list[EvaluationResult]:
        """Evaluate several controllers on the same cases in one parallel batch."""
        t_start = time.perf_counter()
        cases = parse_cases(cases)
        if not cases:
            raise ValueError("no cases to evaluate")
        dt = float(self.plant.dt_control)
        specs = [canonical_spec(c) for c in controllers]
        factories = [controller_factory(spec["type"]) for spec in specs]
        # a controller object that a spawned worker could not rebuild runs here
        local = any(s["type"] == OBJECT_TYPE and not s.get("portable") for s in specs)
        for spec, fac in zip(specs, factories, strict=True):
            # Refuse a mismatched plant here, once, rather than in every worker.
            controller_from_spec(spec).check_plant(self.plant)
            if self.n_workers > 1:
                try:
                    pickle.dumps(fac)
                except Exception as exc:
                    raise ValueError(f"controller type {spec['type']!r}: its factory must be "
                                     "importable (module level) to run in worker processes; "
                                     f"use n_workers=1 ({exc})") from None
        reward = self.reward.to_dict()
        grid: list[list[dict[str, Any] | None]] = [[None] * len(cases) for _ in specs]
        pending: dict[str, list[tuple[int, int]]] = {}
        tasks: dict[str, tuple[Any, ...]] = {}
        uncached: set[str] = set()
        for i, spec in enumerate(specs):
            files = _file_digests(spec)
            ctrl_key = cache.cache_key({"controller": spec, "files": files}, length=64)
            # an object known by reference only has no content to key a cache entry on
            cacheable = "ref" not in spec
            for j, case in enumerate(cases):
                n = resolve_steps(dt, len(case.gusts), None, case.n_steps or n_steps)
                gusts = case.gusts.to_list()
                key = cache.cache_key(
                    {"version": __version__, "plant": self.plant_config,
                     "runtime": self.runtime_key, "controller": spec, "files": files,
                     "gusts": gusts, "n_steps": n, "reward": reward},
                    solver_revision=SOLVER_REVISION, length=64)
                hit = self._cache_get(key) if cacheable else None
                if hit is not None:
                    grid[i][j] = hit
                    continue
                if not cacheable:
                    uncached.add(key)
                pending.setdefault(key, []).append((i, j))
                tasks[key] = (self.factory, self.plant_key, factories[i], spec, ctrl_key,
                              gusts, n, reward)
        simulated = {i: 0 for i in range(len(specs))}
        with contextlib.ExitStack() as locks:
            if self.cache_dir is not None and tasks:
                # Hold the lock of every entry this batch computes (in sorted order, so two
                # evaluations cannot deadlock); an entry another evaluation finished while
                # this one waited is read instead of simulated again.
                for key in sorted(set(tasks) - uncached):
                    locks.enter_context(cache.entry_lock(self._cache_path(key)))
                    hit = self._cache_get(key, quiet=True)
                    if hit is not None:
                        del tasks[key]
                        for i, j in pending.pop(key):
                            grid[i][j] = hit
            for key, metrics in self._run(tasks, label=", ".join(format_spec(s) for s in specs),
                                          local=local):
                if key not in uncached:
                    self._cache_put(key, metrics)
                for i, j in pending[key]:
                    grid[i][j] = metrics
                simulated[pending[key][0][0]] += 1
        self.n_simulated += len(tasks)
        wall = time.perf_counter() - t_start
        return [EvaluationResult(controller=spec, plant=self.plant_config,
                                 cases=[c.name for c in cases], per_case=list(grid[i]),
                                 n_simulated=simulated[i], wall_time=wall)
                for i, spec in enumerate(specs)]

    def _run(self, tasks: dict[str, tuple[Any, ...]], label: str, local: bool = False
             ) -> Iterable[tuple[str, dict[str, Any]]]:
        from gustctrl.progress import progress_bar as tqdm

        if not tasks:
            return
        bar = tqdm(total=len(tasks), disable=not self.progress, desc=f"evaluate {label[:40]}",
                   leave=False)
        try:
            for key, metrics in self._results(list(tasks.items()), local):
                yield key, metrics
                bar.update()
        finally:
            bar.close()

    def _results(self, items: list[tuple[str, tuple[Any, ...]]], local: bool
                 ) -> Iterable[tuple[str, dict[str, Any]]]:
        """``(key, metrics)`` of every task, through one runner chosen for them
        (`_runner_for`), on one path: chunks of cases, each marched on one plant batch of
        ``min(batch, len(items))`` slots (`_iter_batch_cases`; with ``batch=1`` a case at
        a time on a one-slot batch, as `gustctrl.sim.simulate` runs it).

        In this process the cases form one chunk, whose slots take the next case as a run
        ends; a pool or cluster gets chunks of at most ``batch`` cases, which balance
        across the workers. Starting spawned workers (a few seconds) pays off only for
        enough work: a first chunk of one case, or of less than one worker's share, runs
        here first, timed, and the rest stay here if they are short.
        """
        slots = min(self.batch, len(items))
        n_chunks = -(-len(items) // self.batch)
        runner = self._runner_for(n_chunks, local)
        if runner is self._pool and not self._pool.started:
            probe = deal_batches(items, self.batch, n_chunks)[0]
            if len(probe) == 1 or len(probe) * self.n_workers < len(items):
                t0 = time.perf_counter()
                yield from _iter_batch_cases(self.factory, self.plant_key, slots, probe)
                done = {key for key, _ in probe}
                items = [item for item in items if item[0] not in done]
                n_chunks -= 1
                if (time.perf_counter() - t0) * n_chunks < self.min_pool_work:
                    runner = InProcessRunner()
        spread = not isinstance(runner, InProcessRunner)
        chunks = deal_batches(items, self.batch, len(items) if spread else 1)
        work = [(c, (self.factory, self.plant_key, slots, chunk))
                for c, chunk in enumerate(chunks) if chunk]
        for _, done_chunk in runner.map(_iter_batch_cases, work):
            yield from done_chunk


def _slot_key(plant_key: str, slots: int) -> str:
    """Key of the plant batch of ``slots`` slots of the plant ``plant_key`` (`_WORKER_PLANTS`)."""
    return f"{plant_key}/batch{slots}"


def _plant_batch(factory: Callable[[], Plant], n: int) -> PlantBatch:
    if isinstance(factory, PlantSpec):
        return factory.batch(n)
    return PlantList([factory() for _ in range(n)])


def _iter_batch_cases(factory: Callable[[], Plant], plant_key: str, slots: int,
                      items: list[tuple[str, tuple[Any, ...]]]
                      ) -> Iterable[tuple[str, dict[str, Any]]]:
    """Simulate the cases of ``items`` (``(key, (factory, plant_key, controller factory,
    spec, controller key, gusts, n_steps, reward))``, in a worker or in this process) on
    one plant batch of ``slots`` slots, built once per process, yielding ``(key,
    metrics)`` as each run ends.

    The controller factories travel with the tasks (pickled by reference), so types that
    were registered in the parent after import are known in spawned workers too.
    """
    slot_key = _slot_key(plant_key, slots)
    plants = _WORKER_PLANTS.get(slot_key)
    if plants is None:
        plants = _WORKER_PLANTS[slot_key] = _plant_batch(factory, slots)
    controllers, gusts, steps = [], [], []
    reward = None
    for _, (_, _, ctrl_factory, spec, ctrl_key, g, n_steps, rew) in items:
        controllers.append(_worker_controller(ctrl_factory, spec, ctrl_key))
        gusts.append(GustSequence.from_list(g))
        steps.append(n_steps)
        reward = rew
    for i, traj in iter_batch(plants, controllers, gusts, n_steps=steps,
                              reward=RewardConfig(**reward)):
        yield items[i][0], traj.metrics()


def evaluate(controller: Any, cases: Any = "single-15", plant: PlantLike = "ibpm", *,
             n_workers: int = 2, cache_dir: str | Path | None = None,
             reward: RewardConfig | None = None, n_steps: int | None = None,
             progress: bool = True, batch: int = 1) -> EvaluationResult:
    """Evaluate one controller on a case set; see `Evaluator` for the parameters.

    Examples
    --------
    >>> res = evaluate("p:kp=60", "single-15", PlantSpec("linear", "mid"))  # doctest: +SKIP
    >>> res.mean["reward"], res.std["reward"]  # doctest: +SKIP
    """
    with Evaluator(plant, n_workers=n_workers, cache_dir=cache_dir, reward=reward,
                   progress=progress, batch=batch) as ev:
        return ev.evaluate(controller, cases, n_steps=n_steps)


def results_table(results: Sequence[EvaluationResult]) -> str:
    """A Markdown table of each result's mean ± std reward and mean norms, one row per
    controller (what ``gustctrl evaluate`` prints)."""
    rows = ["| controller | sum r_t | ||C_L||_2 | ||alpha_ddot||_2 | peak |C_L| | saturated "
            "| cut | simulated |", "|---|---|---|---|---|---|---|---|"]
    for r in results:
        m, s = r.mean, r.std
        rows.append(f"| {describe_spec(r.controller)} | {m['reward']:.2f} ± {s['reward']:.2f} | "
                    f"{m['cl_norm']:.4f} | {m['action_norm']:.3f} | {m['peak_cl']:.3f} | "
                    f"{100 * m['saturated_fraction']:.1f}% | {100 * m['cut']:.0f}% | "
                    f"{r.n_simulated} |")
    return "\n".join(rows)

