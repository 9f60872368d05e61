"""Set-up time and memory of the flow solver on the large cylinder-wake grids.

Builds a `FlowSolver` for the ``cylinder100`` box (x in [-2, 40], y in [-3, 3], a cylinder
of D = 1 with points 1.4 dx apart, dt = 0.4 dx) at each requested dx, in a fresh process
per grid so that peak figures do not mix. For each it prints the grid, the set-up wall time
(with the LGF table cached on disk, or ``--cold`` to recompute it), the peak of
Python-traced allocations during the set-up, and the process's peak resident memory. The
dense (2 x points) x nodes operators that the windowed set-up avoids would have taken the
"dense" column.

Usage: python benchmarks/setup_memory.py [--dx 0.05,0.025,0.015] [--cold]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import time

from gustctrl.bench.machine import peak_rss_mb


def _measure(dx: float, cold: bool) -> dict:
    import tracemalloc

    from gustctrl.flow import FlowSolver, Grid, cylinder

    grid = Grid((-2.0, 40.0), (-3.0, 3.0), dx)
    body = cylinder(0.5, dx=dx, spacing=1.4)
    tracemalloc.start()
    start = time.perf_counter()
    FlowSolver(grid, body=body, Re=100.0, dt=0.4 * dx, use_cache=not cold)
    seconds = time.perf_counter() - start
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    nodes = grid.node_shape[0] * grid.node_shape[1]
    return {"dx": dx, "nodes": list(grid.node_shape), "points": body.n, "seconds": seconds,
            "traced_peak_mb": peak / 1e6,
            "max_rss_mb": peak_rss_mb(),
            "dense_mb": 3 * 2 * body.n * nodes * 8 / 1e6}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dx", default="0.05,0.025,0.015")
    ap.add_argument("--cold", action="store_true", help="recompute the LGF table")
    ap.add_argument("--json", default=None, help="also write the rows to this file")
    args = ap.parse_args()
    ctx = mp.get_context("spawn")
    rows = []
    print(f"{'dx':>6} {'nodes':>11} {'points':>6} {'set-up s':>8} {'traced MB':>9} "
          f"{'max RSS MB':>10} {'dense MB':>9}")
    for dx in (float(v) for v in args.dx.split(",")):
        with ctx.Pool(1) as pool:
            r = pool.apply(_measure, (dx, args.cold))
        rows.append(r)
        print(f"{dx:6g} {r['nodes'][0]:>5}x{r['nodes'][1]:<5} {r['points']:6d} "
              f"{r['seconds']:8.1f} {r['traced_peak_mb']:9.0f} {r['max_rss_mb']:10.0f} "
              f"{r['dense_mb']:9.0f}", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)


if __name__ == "__main__":
    main()
