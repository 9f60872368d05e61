"""Timings of the package, in one home: what ``gustctrl bench`` runs and benchmarks/ reuses.

- `gustctrl.bench.machine`: what every timing shares: the thread pinning, the CPU's name,
  the peak resident memory and a record of the machine a number was measured on;
- `gustctrl.bench.solver`: the flow solver per step (fixed and pitching plate), its profile,
  the IBPM plant per episode, and the batched plant's plate-steps per second;
- `gustctrl.bench.controllers`: per-decision latency of the deployable controllers (ONNX,
  the torch policy, PID, P).

The command line (`gustctrl.cli.bench`) holds the options, the bars and the printing; the
scripts in benchmarks/ import from here rather than measure the machine themselves.
"""
