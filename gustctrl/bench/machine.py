"""What every timing of the package shares: pinning the threads, the machine's CPU name,
the peak resident memory, and the record of the machine a number was measured on."""

from __future__ import annotations

import os
import platform
import resource
from typing import Any

__all__ = ["THREAD_VARS", "cpu_name", "machine_info", "peak_rss_mb", "pin_threads"]

#: The environment variables that size the BLAS / OpenMP thread pools.
THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def pin_threads(threads: int = 1) -> None:
    """Run the BLAS / OpenMP pools on ``threads`` threads (unless the environment already
    says otherwise), so that a timing measures one core and not the machine's load."""
    for var in THREAD_VARS:
        os.environ.setdefault(var, str(threads))
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(threads)
    except ImportError:
        pass


def cpu_name() -> str:
    """The CPU's model name (``/proc/cpuinfo``), else what `platform` knows, else "cpu"."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "cpu"


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far, in MiB (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def machine_info() -> dict[str, Any]:
    """Cores, thread settings, CPU model, nice value and the load average now (and torch's
    version and threads): what a timing report records beside its numbers."""
    import torch

    return {"cpus": os.cpu_count(), "cpu_model": cpu_name(), "machine": platform.machine(),
            "python": platform.python_version(), "torch": torch.__version__,
            "torch_threads": torch.get_num_threads(),
            "threads_env": {v: os.environ.get(v) for v in THREAD_VARS},
            "nice": os.nice(0), "loadavg_start": list(os.getloadavg())}
