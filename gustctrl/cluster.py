"""Ray for gustctrl: joining a cluster, and running independent cases as Ray tasks.

Ray is an optional dependency (``pip install "gustctrl[cluster]"``). This module and
`gustctrl.rl.distributed` (rollouts on Ray actors) are the only ones that import it, and
they do so only when called, so the rest of the package works without it.

- `connect` initialises Ray in this process from an address: ``"local"`` starts a Ray
  instance on this machine, ``"auto"`` joins the cluster this machine is part of (or the
  one ``RAY_ADDRESS`` names, as under ``ray job submit``), anything else is a cluster
  address (``host:port`` of the head's GCS, or ``ray://host:port`` for Ray Client).
  Problems become a `ClusterError` with a one-line message naming the option.
- `RayRunner` maps a module-level function over tasks as Ray tasks and yields the results
  as they finish (a `gustctrl.runners.Runner`, as the in-process and process-pool ones
  are); `gustctrl.evaluation.Evaluator` and ``gustctrl compare`` use it in place of their
  process pool (``--ray``). The results do not depend on where a task
  runs; the caller keeps its disk cache, so hits and writes happen where it runs.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from gustctrl.errors import PROG_ENV, TRUST_ENV, GustctrlError
from gustctrl.runners import materialised

__all__ = ["ClusterError", "RayRunner", "connect", "require_ray", "valid_address"]

#: Seconds a TCP connection to a cluster address may take before it counts as unreachable.
#: ``ray.init`` itself retries for minutes against an address where no cluster answers.
PROBE_TIMEOUT_S = 5.0


class ClusterError(GustctrlError, RuntimeError):
    """Ray is missing, or the cluster cannot be reached; the message is one line."""


def require_ray(option: str = "--ray") -> Any:
    """The ``ray`` module, or a `ClusterError` saying how to install it."""
    try:
        import ray
    except ImportError as exc:
        raise ClusterError(f"{option} needs Ray, which is not installed ({exc}); install it "
                           "with pip install 'gustctrl[cluster]'") from None
    return ray


def _host_port(address: str) -> tuple[str, int] | None:
    """``(host, port)`` of ``host:port`` or ``ray://host:port``; None if it is neither."""
    rest = address.removeprefix("ray://")
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit():
        return None
    return host.strip("[]"), int(port)


def valid_address(address: str) -> bool:
    """Whether ``address`` has the form `connect` takes (it may still not answer)."""
    return address in ("local", "auto") or _host_port(address) is not None


def connect(address: str = "local", option: str = "--ray", **init_kwargs: Any) -> None:
    """Initialise Ray in this process for ``address`` (nothing if it already is).

    Parameters
    ----------
    address : str
        ``"local"``, ``"auto"``, ``"host:port"`` or ``"ray://host:port"``.
    option : str
        The option the address came from, named in error messages.
    **init_kwargs
        Passed to ``ray.init`` (e.g. ``num_cpus`` for a local instance).

    Raises
    ------
    ClusterError
        Ray is not installed, the address is malformed, or no cluster answers there.
    """
    ray = require_ray(option)
    if address not in ("local", "auto"):
        # Checked even when Ray is already up, so a wrong address is never silently ignored.
        where = _host_port(address)
        if where is None:  # the command line's --ray type refuses it before this
            raise ClusterError(f"{option} {address}: expected local, auto, HOST:PORT or "
                               "ray://HOST:PORT")
        try:
            socket.create_connection(where, timeout=PROBE_TIMEOUT_S).close()
        except OSError as exc:
            raise ClusterError(f"{option} {address}: no Ray cluster answers there "
                               f"({exc.strerror or exc})") from None
    if ray.is_initialized():
        return
    if address == "local":
        # No dashboard: it is only needed for job submission, which runs against a cluster
        # started with `ray start --head`, and it would slow every local start.
        init_kwargs.setdefault("include_dashboard", False)
    # What the command line tells its workers (--trust-unsigned, its name) reaches Ray's too.
    shared = {v: os.environ[v] for v in (PROG_ENV, TRUST_ENV) if v in os.environ}
    if shared:
        runtime_env = dict(init_kwargs.pop("runtime_env", None) or {})
        runtime_env["env_vars"] = {**shared, **(runtime_env.get("env_vars") or {})}
        init_kwargs["runtime_env"] = runtime_env
    try:
        ray.init(address=address, **init_kwargs)
    except (ConnectionError, ValueError, RuntimeError, TimeoutError) as exc:
        message = " ".join(str(exc).split())
        raise ClusterError(f"{option} {address}: cannot join the Ray cluster: {message}") \
            from None


class RayRunner:
    """Runs calls of a module-level function as Ray tasks, results in completion order.

    Parameters
    ----------
    address : str
        Where to run (see `connect`); used only if Ray is not initialised yet.
    num_cpus, num_gpus : float
        Resources each task reserves.
    option : str
        The option the address came from, for error messages.

    Notes
    -----
    Ray reuses its worker processes, so module-level caches of a function (such as the
    plants `gustctrl.evaluation` keeps per worker) survive from task to task, as in a
    process pool. A task whose worker dies is retried by Ray (its ``max_retries``).
    """

    def __init__(self, address: str = "local", num_cpus: float = 1.0, num_gpus: float = 0.0,
                 option: str = "--ray") -> None:
        connect(address, option=option)
        self.address = address
        self.num_cpus, self.num_gpus = float(num_cpus), float(num_gpus)

    def map(self, fn: Callable[..., Any], items: Iterable[tuple[Any, tuple[Any, ...]]]
            ) -> Iterator[tuple[Any, Any]]:
        """``(key, fn(*args))`` for every ``(key, args)`` of ``items``, as tasks finish."""
        import ray

        # an iterator result comes back as a list (`gustctrl.runners.materialised`)
        remote = ray.remote(num_cpus=self.num_cpus, num_gpus=self.num_gpus)(materialised)
        keys = {remote.remote(fn, *args): key for key, args in items}
        try:
            while keys:
                done, _ = ray.wait(list(keys), num_returns=1)
                for ref in done:
                    yield keys.pop(ref), ray.get(ref)
        finally:
            for ref in keys:  # an error, or the caller stopped early: drop the rest
                ray.cancel(ref)
