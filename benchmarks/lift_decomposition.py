"""Lift decomposition and vorticity snapshots of quarter- against mid-chord control.

The paper's figures lift_decomp_quarter / lift_decomp_mid and vorticity_*_jump (Liu &
Eldredge, "Attention on flow control", Sec. III.C): one controller per pivot on the same
gust case of the IBPM plant; its lift split into added mass (the alpha_ddot and the
alpha_dot parts), gust (the uncontrolled run) and the circulatory remainder
(`gustctrl.plant.decomposition.decompose_lift`); its kinematics; and the vorticity with
the plate, the sensors and the pressure-jump arrows at four consecutive control steps
(the paper's t = 0.6, 0.63, 0.66, 0.69).

    python benchmarks/lift_decomposition.py \\
        --quarter onnx:path=exported/ibpm_quarter_single.onnx \\
        --mid onnx:path=exported/ibpm_mid_three_refined.onnx \\
        --case single-15:0 --out gustctrl-out/lift_decomposition

writes ``decomp_<pivot>.png``, ``vorticity_<pivot>.png`` and ``decomposition.json`` (the
norms of every component, the rewards and the run settings).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from gustctrl.controllers import controller_from_spec
from gustctrl.evaluation import parse_cases
from gustctrl.plant.decomposition import decompose_lift
from gustctrl.plant.factory import make_plant
from gustctrl.sim import simulate
from gustctrl.vorticity_plots import plot_vorticity

PARTS = (("cl", "$C_L$", "k"), ("added_mass_alpha_ddot", r"$C_{L,\ddot\alpha}$", "tab:blue"),
         ("added_mass_alpha_dot", r"$C_{L,\dot\alpha}$", "tab:cyan"),
         ("gust", "$C_{L,gust}$", "tab:red"), ("circulatory", "$C_{L,resp}$", "tab:green"))


def _norm(x: np.ndarray, dt: float) -> float:
    return float(math.sqrt(np.sum(np.asarray(x)[1:] ** 2) * dt))


def run_pivot(pivot: str, spec: str, gusts, snapshot_steps: list[int], cl_gust: np.ndarray,
              out: Path) -> dict:
    plant = make_plant("ibpm", pivot)
    fig, axes = plt.subplots(len(snapshot_steps), 1, figsize=(8, 3.2 * len(snapshot_steps)))
    vmax = None

    def grab(k, p, m):
        nonlocal vmax
        if k in snapshot_steps:
            i = snapshot_steps.index(k)
            if vmax is None:
                vmax = float(np.percentile(np.abs(p.solver.omega), 99.5)) or 1.0
            plot_vorticity(p.solver, ax=axes[i], vmax=vmax, sensors=p.sensor_positions,
                           pressure_arrows=True, title=f"{pivot} chord, t = {m.t:.2f}")

    traj = simulate(plant, controller_from_spec(spec), gusts, callback=grab)
    fig.tight_layout()
    fig.savefig(out / f"vorticity_{pivot}.png", dpi=110)
    plt.close(fig)
    # the acceleration acting at measurement k is the action held over step k - 1
    alpha_ddot = np.r_[0.0, traj.applied]
    parts = decompose_lift(traj.cl, traj.alpha, traj.alpha_dot, alpha_ddot,
                           cl_gust[: len(traj.cl)], plant.pivot)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    for key, label, color in PARTS:
        a1.plot(traj.t, parts[key], color=color, label=label, lw=2 if key == "cl" else 1.2)
    a2.plot(traj.t, traj.alpha, label=r"$\alpha$")
    a2.plot(traj.t, traj.alpha_dot, label=r"$\dot\alpha$")
    a2.plot(traj.t, alpha_ddot / 10, label=r"$\ddot\alpha / 10$")
    for ax in (a1, a2):
        for k in snapshot_steps:
            ax.axvline(k * traj.dt_control, color="0.6", lw=0.8, ls=":")
        ax.legend(loc="upper right", fontsize=8, ncol=3)
        ax.grid(alpha=0.3)
    m = traj.metrics()
    a1.set_title(f"{pivot} chord, {spec[:60]}: sum r_t = {m['reward']:.2f}")
    a1.set_ylabel("lift components")
    a2.set_xlabel("t U/c")
    a2.set_ylabel("kinematics")
    fig.tight_layout()
    fig.savefig(out / f"decomp_{pivot}.png", dpi=120)
    plt.close(fig)
    dt = traj.dt_control
    return {"controller": spec, "reward": m["reward"], "cl_norm": m["cl_norm"],
            "action_norm": m["action_norm"], "max_abs_alpha": float(np.max(np.abs(traj.alpha))),
            "max_abs_alpha_dot": float(np.max(np.abs(traj.alpha_dot))),
            "component_norms": {key: _norm(parts[key], dt) for key, _, _ in PARTS},
            "saturated_fraction": m["saturated_fraction"]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quarter", required=True, help="controller spec at quarter chord")
    ap.add_argument("--mid", required=True, help="controller spec at mid chord")
    ap.add_argument("--case", default="single-15:0", help="one case (default single-15:0)")
    ap.add_argument("--snapshots", default="0.6,0.63,0.66,0.69",
                    help="times of the vorticity snapshots (whole control steps)")
    ap.add_argument("--out", type=Path, default=Path("gustctrl-out/lift_decomposition"))
    args = ap.parse_args(argv)
    cases = parse_cases(args.case)
    if len(cases) != 1:
        ap.error(f"--case must name one case, got {len(cases)}")
    gusts = cases[0].gusts
    args.out.mkdir(parents=True, exist_ok=True)
    # the gust lift: the same gusts on the plate held at alpha = 0 (pivot plays no part)
    plain = simulate(make_plant("ibpm", "mid"), controller_from_spec("none"), gusts)
    dt = plain.dt_control
    steps = [round(float(t) / dt) for t in args.snapshots.split(",")]
    result = {"case": cases[0].name, "gusts": gusts.to_list(),
              "no_control": {"reward": plain.metrics()["reward"],
                             "cl_norm": plain.metrics()["cl_norm"]},
              "snapshot_times": [k * dt for k in steps]}
    for pivot, spec in (("quarter", args.quarter), ("mid", args.mid)):
        result[pivot] = run_pivot(pivot, spec, gusts, steps, plain.cl, args.out)
        print(f"{pivot}: sum r_t = {result[pivot]['reward']:.2f}, ||C_L||_2 = "
              f"{result[pivot]['cl_norm']:.4f}, ||alpha_ddot||_2 = "
              f"{result[pivot]['action_norm']:.3f}, max|alpha| = "
              f"{result[pivot]['max_abs_alpha']:.3f}, component norms "
              + ", ".join(f"{k} {v:.4f}" for k, v in result[pivot]["component_norms"].items()),
              flush=True)
    (args.out / "decomposition.json").write_text(json.dumps(result, indent=1))
    print(f"wrote {args.out}/decomp_*.png, vorticity_*.png, decomposition.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
