"""Closed-loop parity of an exported ONNX controller with the torch policy it came from.

Runs the checkpoint's policy (``policy:checkpoint=...``) and the ONNX file
(``onnx:path=...``) on the same cases of a plant (default the IBPM plant on the paper
grid) and prints, per case, the largest difference of their actions and of the lift over
the whole episode, and the largest difference on the *same* inputs: the ONNX controller
replayed on the measurements of the torch run. The deployment bar is actions within 1e-5
of each other on the same inputs (the exporter's own error); the closed-loop difference
is reported beside it, since the loop amplifies round-off (by the gain of a P law, for a
residual policy) and on a hard case can exceed the bar without any export error.

    python benchmarks/onnx_parity.py controllers/ibpm_quarter_single/policy.pt \\
        exported/ibpm_quarter_single.onnx --pivot quarter --cases single-15:0,7 \\
        --json docs/results/onnx_parity_quarter.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from gustctrl.controllers import controller_from_spec
from gustctrl.evaluation import parse_cases
from gustctrl.plant.factory import make_plant
from gustctrl.sim import replay, simulate


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("onnx", type=Path)
    ap.add_argument("--plant", default="ibpm")
    ap.add_argument("--pivot", default="quarter")
    ap.add_argument("--cases", default="single-15:0")
    ap.add_argument("--tol", type=float, default=1e-5)
    ap.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = ap.parse_args(argv)
    plant = make_plant(args.plant, args.pivot)
    torch_ctrl = controller_from_spec(f"policy:checkpoint={args.checkpoint}")
    onnx_ctrl = controller_from_spec(f"onnx:path={args.onnx}")
    rows = []
    for case in parse_cases(args.cases):
        a = simulate(plant, torch_ctrl, case.gusts)
        b = simulate(plant, onnx_ctrl, case.gusts)
        n = min(a.n_steps, b.n_steps)
        same = replay(plant, onnx_ctrl, a)
        rows.append({"case": case.name, "n_steps": [a.n_steps, b.n_steps],
                     "max_action_diff_same_inputs": float(np.max(np.abs(same - a.commanded))),
                     "max_action_diff": float(np.max(np.abs(a.commanded[:n] - b.commanded[:n]))),
                     "max_cl_diff": float(np.max(np.abs(a.cl[: n + 1] - b.cl[: n + 1]))),
                     "reward": [a.metrics()["reward"], b.metrics()["reward"]]})
        r = rows[-1]
        print(f"{case.name}: max |action diff| same inputs {r['max_action_diff_same_inputs']:.2e}, "
              f"closed loop {r['max_action_diff']:.2e}, max |C_L diff| "
              f"{r['max_cl_diff']:.2e}, reward torch {r['reward'][0]:.4f} onnx "
              f"{r['reward'][1]:.4f}", flush=True)
    worst = max(r["max_action_diff_same_inputs"] for r in rows)
    loop = max(r["max_action_diff"] for r in rows)
    ok = worst <= args.tol and all(r["n_steps"][0] == r["n_steps"][1] for r in rows)
    print(f"{'PASS' if ok else 'FAIL'}: largest action difference on the same inputs "
          f"{worst:.2e} (bar {args.tol:g}); in closed loop {loop:.2e}")
    if args.json is not None:
        args.json.write_text(json.dumps({"checkpoint": str(args.checkpoint),
                                         "onnx": str(args.onnx), "plant": args.plant,
                                         "pivot": args.pivot, "tol": args.tol, "pass": ok,
                                         "cases": rows}, indent=1))
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
