"""The float64 single-plate IBPM step on 1 and on 2 torch threads, with the second core busy.

Why the `gustctrl` command runs on one numerical thread by default (`GUSTCTRL_THREADS`):
torch's default is one thread per core, and an OpenMP pool that shares a core with a
busy process waits on it at every operation. A spinning process is started on the side,
then each thread count times ``--steps`` control steps (5 solver steps each) of the
paper's plant, in alternating blocks; medians are printed per solver step.

    python benchmarks/threads_contention.py [--steps 10 --repeats 3]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import statistics
import time


def _spin(stop) -> None:
    x = 0
    while not stop.is_set():
        x += 1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    import torch

    from gustctrl.plant.ibpm import IBPMPlant

    plant = IBPMPlant()
    stop = mp.get_context("spawn").Event()
    busy = mp.get_context("spawn").Process(target=_spin, args=(stop,), daemon=True)
    busy.start()
    times: dict[int, list[float]] = {1: [], 2: []}
    try:
        for _ in range(args.repeats):
            for threads in (1, 2):
                torch.set_num_threads(threads)
                plant.reset()
                start = time.perf_counter()
                for _ in range(args.steps):
                    plant.step(0.0)
                times[threads].append((time.perf_counter() - start)
                                      / (args.steps * plant.substeps))
    finally:
        stop.set()
        busy.join()
    for threads, ts in times.items():
        print(f"{threads} torch thread(s), second core busy: "
              f"{1e3 * statistics.median(ts):.1f} ms per solver step (median of "
              f"{args.repeats} blocks)")


if __name__ == "__main__":
    main()
