"""``gustctrl compare``: several controllers on one gust case, as a figure and a table.

``gustctrl compare none p:kp=60 'pid:kp=40,ki=5,kd=1' --case single-15:3 --out DIR``
writes ``DIR/compare.png`` (the paper's lift and action histories), ``DIR/compare.csv``
and ``DIR/compare.md`` (metrics per controller) and each run's trajectory
(``DIR/<i>_<type>.npz``). A spec may end in ``@mid``, ``@quarter`` or ``@<d>`` to run it
at another pivot than ``--pivot``, as in the paper's mid- versus quarter-chord figures.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from gustctrl.cli.evaluate import add_common_args, plant_from_args

__all__ = ["register", "split_pivot"]


def split_pivot(spec: str) -> tuple[str, str | float | None]:
    """``"p:kp=2@quarter"`` -> ``("p:kp=2", "quarter")``; no suffix -> ``(spec, None)``."""
    head, sep, tail = spec.rpartition("@")
    if not sep or not head:
        return spec, None
    if tail in ("mid", "quarter"):
        return head, tail
    try:
        return head, float(tail)
    except ValueError:
        return spec, None


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "compare", help="compare controllers on one gust case (figure + table)",
        description="Simulate each controller on the same case and plot their lift and "
        "pitch-acceleration histories with their rewards and norms.")
    p.add_argument("controllers", nargs="+", metavar="SPEC",
                   help="controller specs, optionally SPEC@PIVOT")
    p.add_argument("--case", default="single-15:0",
                   help="one case: SET:INDEX such as single-15:3, or a gusts JSON file")
    p.add_argument("--labels", default=None, help="comma-separated legend labels")
    p.add_argument("--out", type=Path, default=Path("gustctrl-out/compare"),
                   help="output folder (default gustctrl-out/compare)")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON")
    add_common_args(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gustctrl.controllers import controller_from_spec
    from gustctrl.evaluation import parse_cases
    from gustctrl.plots import describe, plot_histories
    from gustctrl.sim import simulate

    try:
        cases = parse_cases(args.case)
        if len(cases) != 1:
            raise ValueError(f"--case must name one case (e.g. single-15:3), got {len(cases)}")
        case = cases[0]
        labels = args.labels.split(",") if args.labels else None
        if labels is not None and len(labels) != len(args.controllers):
            raise ValueError(f"--labels gives {len(labels)} labels for "
                             f"{len(args.controllers)} controllers")
        runs = {}
        plants: dict[str, object] = {}
        for i, text in enumerate(args.controllers):
            spec, pivot = split_pivot(text)
            plant_spec = plant_from_args(args, pivot)
            key = json.dumps(plant_spec.to_dict(), sort_keys=True, default=str)
            if key not in plants:
                plants[key] = plant_spec()
            controller = controller_from_spec(spec)
            traj = simulate(plants[key], controller, case.gusts, n_steps=args.steps,
                            progress=not args.no_progress)
            label = labels[i] if labels else describe(traj.meta["controller"])
            if pivot is not None and not labels:
                label += f" @{pivot}"
            runs[label] = traj
    except (ValueError, RuntimeError, TypeError) as exc:
        print(f"gustctrl compare: error: {exc}", file=sys.stderr)
        return 2

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    plot_histories(runs, title=f"{case.name}, plant {args.plant}", path=out / "compare.png")
    rows = []
    for i, (label, traj) in enumerate(runs.items()):
        m = traj.metrics()
        traj.save(out / f"{i}_{traj.meta['controller']['type']}.npz")
        rows.append({"label": label, **m, "controller": traj.meta["controller"]})
    keys = ["reward", "cl_norm", "action_norm", "iae", "peak_cl", "saturated_fraction", "cut"]
    csv = ["label," + ",".join(keys)]
    md = ["| controller | sum r_t | ||C_L||_2 | ||alpha_ddot||_2 | IAE | peak |C_L| | "
          "saturated | cut |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        csv.append(f'"{r["label"]}",' + ",".join(repr(r[k]) for k in keys))
        md.append(f"| {r['label']} | {r['reward']:.2f} | {r['cl_norm']:.4f} | "
                  f"{r['action_norm']:.3f} | {r['iae']:.4f} | {r['peak_cl']:.3f} | "
                  f"{100 * r['saturated_fraction']:.0f}% | {'yes' if r['cut'] else 'no'} |")
    (out / "compare.csv").write_text("\n".join(csv) + "\n")
    (out / "compare.md").write_text("\n".join(md) + "\n")
    if args.json:
        print(json.dumps({"case": case.name, "gusts": case.gusts.to_list(), "runs": rows},
                         indent=1))
    else:
        print(f"case {case.name}, plant {args.plant}")
        print("\n".join(md))
        print(f"wrote {out}/compare.png, compare.csv, compare.md and the trajectories")
    return 0
