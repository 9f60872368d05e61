"""Per-decision latency of the deployable controllers: ONNX vs torch policy vs PID vs P.

The same measurement as ``gustctrl bench controller`` (`gustctrl.bench.controllers`, options in
`gustctrl.cli.bench`):
median and p99 microseconds per ``controller(measurement)`` call, batch 1, one thread,
for the first shipped ONNX controller and its torch checkpoint; the bar is an ONNX
median of at most 100 microseconds, shown against the 300 microsecond control period of
a 0.1 m plate at 10 m/s.

    OMP_NUM_THREADS=1 python benchmarks/bench_controller.py [--decisions 5000] [--json]
    OMP_NUM_THREADS=1 python benchmarks/bench_controller.py --onnx M.onnx --checkpoint C.pt
"""

from __future__ import annotations

import argparse
import sys

from gustctrl.cli.bench import register


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench_controller.py", description=__doc__)
    register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["bench", "controller", *(sys.argv[1:] if argv is None else argv)])
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
