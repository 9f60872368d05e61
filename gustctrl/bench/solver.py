"""Timings of the flow solver and the IBPM plant: per solver step (fixed and pitching
plate), a step's profile, per plant episode, and the batched plant's plate-steps per second
(``gustctrl bench solver|plant|batched-plant``, benchmarks/)."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import ParamSpec, TypeVar

import numpy as np

from gustctrl.bench.machine import cpu_name, peak_rss_mb, pin_threads

__all__ = ["bench_batched_plant", "bench_plant", "bench_solver", "profile_step"]

_P = ParamSpec("_P")
_R = TypeVar("_R")


def bench_solver(steps: int = 200, repeats: int = 5, warmup: int = 20) -> dict:
    """Median wall time per step on the paper grid for a fixed and a pitching plate.

    The two configurations are timed in alternating blocks in the same process, so
    machine noise affects both alike. Also reports the set-up time (cold, without the
    on-disk LGF cache, and warm) and the peak resident memory.
    """
    pin_threads()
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
    peak_mb = peak_rss_mb()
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
    pin_threads()
    from gustctrl.flow import FlowSolver, ZeroOrderHoldPitch

    solver = FlowSolver(motion=ZeroOrderHoldPitch(), pivot=-0.25)
    solver.step(10)
    parts = {}

    def timed(name: str, fn: Callable[_P, _R]) -> Callable[_P, _R]:
        def wrapper(*a: _P.args, **k: _P.kwargs) -> _R:
            s = time.perf_counter()
            out = fn(*a, **k)
            parts[name] = parts.get(name, 0.0) + time.perf_counter() - s
            return out

        return wrapper

    solver.poisson.forward = timed("LGF transforms (forward)", solver.poisson.forward)
    solver.poisson.inverse = timed("LGF transforms (inverse)", solver.poisson.inverse)
    ops = solver.constraint
    ops.psi_window = timed("slip at the body (partial inverse)", ops.psi_window)
    ops.corr_forward = timed("correction transform (windowed)", ops.corr_forward)
    solver.half_if.apply = timed("integrating factor", solver.half_if.apply)
    solver.rates = timed("nonlinear term + forcing", solver.rates)
    start = time.perf_counter()
    solver.step(steps)
    total = time.perf_counter() - start
    known = sum(parts.values())
    parts["other (axpys, Schur products, checks)"] = max(total - known, 0.0)
    ranked = sorted(((k, 1e3 * v / steps) for k, v in parts.items()), key=lambda kv: -kv[1])
    return [*ranked, ("total", 1e3 * total / steps)]


def _one_episode(seed: int = 0) -> float:
    """Wall time of reset + 100 uncontrolled steps of a single-gust episode (paper grid)."""
    pin_threads()
    from gustctrl.gusts import sample_gusts
    from gustctrl.plant.ibpm import IBPMPlant

    plant = _plant_cache.get("mid") or _plant_cache.setdefault("mid", IBPMPlant())
    gusts = sample_gusts(1, np.random.default_rng(seed))
    start = time.perf_counter()
    plant.reset(gusts)
    for _ in range(100):
        plant.step(0.0)
    return time.perf_counter() - start


_plant_cache: dict = {}


def _timed_episode_in_worker(seed: int) -> float:
    _one_episode(seed)  # first call builds the plant and warms the caches
    return _one_episode(seed)


def bench_plant(repeats: int = 5) -> dict:
    """Median time of a 100-step single-gust episode including reset, one core; and the
    wall time of two such episodes run at once in two processes."""
    import multiprocessing as mp

    _one_episode(0)  # plant set-up (and the developed-flow cache) outside the timing
    times = [_one_episode(k) for k in range(repeats)]
    ctx = mp.get_context("spawn")
    with ctx.Pool(2) as pool:
        start = time.perf_counter()
        pair = pool.map(_timed_episode_in_worker, [0, 1])
        pair_wall = time.perf_counter() - start
    return {
        "episode_s_median": statistics.median(times),
        "episode_s_all": times,
        "two_processes_episode_s": pair,
        "two_processes_wall_s_incl_setup": pair_wall,
        "ratio_parallel_over_single": max(pair) / statistics.median(times),
    }


def bench_batched_plant(batches: tuple[int, ...] = (24,), dtype: str = "float32",
                        device: str = "cpu", steps: int = 20, repeats: int = 5) -> dict:
    """Plate-steps per second of the batched IBPM plant against the float64 single plate.

    Every configuration runs the paper's task (single gust from Table I, P control at
    mid chord, Kp = 50) for ``steps`` control steps (5 solver steps each) per block; the
    blocks of the batched plants and of the float64 single-plate `IBPMPlant` (today's
    path) alternate in the same process, so the ratio is measured, not remembered.
    Reports the median block of each, and the peak resident memory of the process.
    """
    pin_threads()
    import torch

    from gustctrl.gusts import sample_gusts
    from gustctrl.plant.ibpm import BatchedIBPMPlant, IBPMPlant

    torch.set_num_threads(1)
    single = IBPMPlant()
    plants = {b: BatchedIBPMPlant(batch=b, dtype=dtype, device=device) for b in batches}
    rng = np.random.default_rng(0)

    def block(plant: IBPMPlant | BatchedIBPMPlant, n: int) -> float:
        gusts = [sample_gusts(1, rng) for _ in range(n)]
        if isinstance(plant, IBPMPlant):
            m = plant.reset(gusts[0])
            start = time.perf_counter()
            for _ in range(steps):
                m, _ = plant.step(50.0 * m.cl)
            return time.perf_counter() - start
        ms = plant.reset(gusts)
        cl = np.array([m.cl for m in ms])
        if device != "cpu":
            torch.cuda.synchronize()
        start = time.perf_counter()
        for _ in range(steps):
            res = plant.step(50.0 * cl)
            cl = np.array([res.measurements[b].cl for b in range(n)])
        return time.perf_counter() - start

    block(single, 1)
    for b, p in plants.items():
        block(p, b)
    times: dict[str, list[float]] = {"single": [], **{str(b): [] for b in batches}}
    for _ in range(repeats):
        times["single"].append(block(single, 1))
        for b, p in plants.items():
            times[str(b)].append(block(p, b))
    plate_steps = steps * single.substeps
    single_ms = 1e3 * statistics.median(times["single"]) / plate_steps
    rows = []
    for b in batches:
        per_plate = 1e3 * statistics.median(times[str(b)]) / (plate_steps * b)
        rows.append({"batch": b, "ms_per_plate_step": per_plate,
                     "plate_steps_per_s": 1e3 / per_plate,
                     "ratio_to_single_float64": per_plate / single_ms,
                     "block_s": times[str(b)]})
    return {
        "dtype": dtype, "device": device,
        "device_name": (torch.cuda.get_device_name(torch.device(device))
                        if device != "cpu" else cpu_name()),
        "torch_threads": torch.get_num_threads(),
        "control_steps_per_block": steps, "blocks": repeats,
        "single_float64_ms_per_step": single_ms,
        "single_float64_block_s": times["single"],
        "batched": rows,
        "peak_rss_mb": peak_rss_mb(),
    }
