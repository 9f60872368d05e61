"""Timing benchmarks of the flow solver (used by ``gustctrl bench`` and benchmarks/)."""

from __future__ import annotations

import os
import resource
import statistics
import time

import numpy as np

__all__ = ["bench_solver"]


def _pin_threads() -> None:
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
    except ImportError:
        pass


def bench_solver(steps: int = 200, repeats: int = 5, warmup: int = 20) -> dict:
    """Median wall time per step on the paper grid for a fixed and a pitching plate.

    The two configurations are timed in alternating blocks in the same process, so
    machine noise affects both alike. Also reports the set-up time (cold, without the
    on-disk LGF cache, and warm) and the peak resident memory.
    """
    _pin_threads()
    from gustctrl.flow import FlowSolver, ZeroOrderHoldPitch
    from gustctrl.flow.lgf import lgf_table

    t0 = time.perf_counter()
    lgf_table(240, 240, use_cache=False)
    FlowSolver(use_cache=False)
    setup_cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    fixed = FlowSolver()
    setup_warm = time.perf_counter() - t0
    motion = ZeroOrderHoldPitch()
    pitching = FlowSolver(motion=motion, pivot=-0.25)
    fixed.step(warmup)
    pitching.step(warmup)
    rng = np.random.default_rng(0)
    per_step = {"fixed": [], "pitching": []}
    for _ in range(repeats):
        for name, solver in (("fixed", fixed), ("pitching", pitching)):
            times = []
            for k in range(steps):
                if name == "pitching" and k % 5 == 0:
                    motion.hold(solver.t, float(rng.uniform(-2, 2)))
                a = time.perf_counter()
                solver.step()
                times.append(time.perf_counter() - a)
            per_step[name].append(statistics.median(times))
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    fixed_ms = 1e3 * statistics.median(per_step["fixed"])
    pitch_ms = 1e3 * statistics.median(per_step["pitching"])
    return {
        "grid": fixed.grid.to_dict(),
        "body_points": fixed.body.n,
        "steps_per_block": steps,
        "blocks": repeats,
        "fixed_ms_per_step": fixed_ms,
        "pitching_ms_per_step": pitch_ms,
        "pitching_over_fixed": pitch_ms / fixed_ms,
        "fixed_block_medians_ms": [1e3 * v for v in per_step["fixed"]],
        "pitching_block_medians_ms": [1e3 * v for v in per_step["pitching"]],
        "setup_cold_s": setup_cold,
        "setup_warm_s": setup_warm,
        "peak_rss_mb": peak_mb,
    }


def profile_step(steps: int = 100) -> list[tuple[str, float]]:
    """Where a pitching-plate step spends its time (ms per step by component)."""
    _pin_threads()
    from gustctrl.flow import FlowSolver, ZeroOrderHoldPitch

    solver = FlowSolver(motion=ZeroOrderHoldPitch(), pivot=-0.25)
    solver.step(10)
    parts = {}

    def timed(name, fn):
        def wrapper(*a, **k):
            s = time.perf_counter()
            out = fn(*a, **k)
            parts[name] = parts.get(name, 0.0) + time.perf_counter() - s
            return out

        return wrapper

    solver.poisson.solve = timed("poisson (LGF FFT)", solver.poisson.solve)
    solver.half_if.apply = timed("integrating factor", solver.half_if.apply)
    solver._rates = timed("nonlinear term + forcing", solver._rates)
    b2 = solver.b2
    start = time.perf_counter()
    solver.step(steps)
    total = time.perf_counter() - start
    s = time.perf_counter()
    x = np.zeros(b2.shape[1])
    for _ in range(3 * steps):
        b2 @ x
    parts["constraint operator B2 (3 dense products)"] = time.perf_counter() - s
    known = sum(parts.values())
    parts["other (axpys, sparse products, checks)"] = max(total - known, 0.0)
    ranked = sorted(((k, 1e3 * v / steps) for k, v in parts.items()), key=lambda kv: -kv[1])
    return [*ranked, ("total", 1e3 * total / steps)]
