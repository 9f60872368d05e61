"""Where independent units of work run: one interface, three implementations.

A runner maps a module-level function over keyed tasks: ``runner.map(fn, items)`` takes
``(key, args)`` pairs and yields ``(key, fn(*args))`` for each, in completion order.
`InProcessRunner` calls ``fn`` here, one task after another, lazily (a result is computed
when the consumer asks for it); `ProcessPoolRunner` runs the tasks in spawned worker
processes of one torch thread each; `gustctrl.cluster.RayRunner` runs them as Ray tasks.
`gustctrl.evaluation.Evaluator` chooses one per evaluation and runs single cases and
batched chunks of cases through it alike.

A result that is an iterator (``fn`` a generator function) is consumed where it is
produced: lazily in this process, so its items arrive as they are made; as a list in a
worker, since a generator cannot travel between processes (`materialised`).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing
from collections.abc import Callable, Iterable, Iterator
from typing import Any, Protocol

from gustctrl.errors import one_line_warnings

__all__ = ["InProcessRunner", "ProcessPoolRunner", "Runner", "cancel_on_error",
           "materialised", "process_pool"]

#: What a runner is given: ``(key, args)`` pairs; it yields ``(key, fn(*args))``.
Tasks = Iterable[tuple[Any, tuple[Any, ...]]]


class Runner(Protocol):
    """Runs ``fn(*args)`` for each ``(key, args)`` and yields ``(key, result)`` pairs as the
    calls finish (see the module docstring)."""

    def map(self, fn: Callable[..., Any], items: Tasks) -> Iterator[tuple[Any, Any]]: ...


def materialised(fn: Callable[..., Any], *args: Any) -> Any:
    """``fn(*args)``, an iterator result as a list: what a worker process returns."""
    out = fn(*args)
    return list(out) if isinstance(out, Iterator) else out


class InProcessRunner:
    """Runs every task in this process, in order, each when its result is asked for."""

    def map(self, fn: Callable[..., Any], items: Tasks) -> Iterator[tuple[Any, Any]]:
        for key, args in items:
            yield key, fn(*args)


def _one_thread() -> None:
    """Pool workers run one thread each: the pool already has a process per core, and
    torch's default of one thread per core would oversubscribe them (the solver's step is
    then several times slower: benchmarks/threads_contention.py). Their warnings take the
    command line's one-line form when it started them (``$GUSTCTRL_PROG``)."""
    import torch

    one_line_warnings()
    torch.set_num_threads(1)


def process_pool(n_workers: int) -> cf.ProcessPoolExecutor:
    """A pool of ``n_workers`` spawned processes, one torch thread each.

    Spawned, not forked: a forked child inherits torch's thread pool in whatever state the
    parent left it, which can deadlock. `ProcessPoolRunner` and ``gustctrl compare`` use it.
    """
    return cf.ProcessPoolExecutor(max_workers=n_workers,
                                  mp_context=multiprocessing.get_context("spawn"),
                                  initializer=_one_thread)


@contextlib.contextmanager
def cancel_on_error(futures: Iterable[cf.Future]) -> Iterator[None]:
    """Cancel the futures not yet started if the block fails, is interrupted (Ctrl-C) or,
    in a generator, is closed early: the pool then shuts down without running them.
    `ProcessPoolRunner` and ``gustctrl compare`` use it."""
    try:
        yield
    except BaseException:
        for fut in futures:
            fut.cancel()
        raise


class ProcessPoolRunner:
    """Runs the tasks in a pool of ``n_workers`` spawned processes (`process_pool`),
    started at the first `map` and kept until `close`, so the workers' caches (plants,
    controllers) serve later maps."""

    def __init__(self, n_workers: int) -> None:
        self.n_workers = int(n_workers)
        self._pool: cf.ProcessPoolExecutor | None = None

    @property
    def started(self) -> bool:
        """Whether the worker processes are running (from the first `map` to `close`)."""
        return self._pool is not None

    def map(self, fn: Callable[..., Any], items: Tasks) -> Iterator[tuple[Any, Any]]:
        if self._pool is None:
            self._pool = process_pool(self.n_workers)
        futures = {self._pool.submit(materialised, fn, *args): key for key, args in items}
        with cancel_on_error(futures):
            for fut in cf.as_completed(futures):
                yield futures[fut], fut.result()

    def close(self) -> None:
        """Shut the pool down, cancelling tasks not started (a later `map` starts anew)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
