"""How far the last stage's constraint multiplier is from the momentum the step gives the fluid.

The solver reports as the force on the body the combination of all three stage
multipliers that enters the new vorticity (SOLVER_REVISION 2). Before, it reported the
last stage's multiplier alone. This script runs impulsively started cylinders (and the
paper's plate) at several viscous numbers a = nu dt / dx^2. For each it prints two
quantities over t in [0.5, 1]:

- the gap between the step force and -dP/dt of the vorticity impulse, which should be at
  round-off;
- the relative deficit of the last-stage drag (lift for the plate) with respect to the
  step force.

The gap is checked up to t = 1, before any vorticity reaches the box edge.

With --plant it also runs one gust episode of the IBPM plant (case single-15:0, 150
control steps) with either force and prints how much the lift and the pressure taps
differ, twice: under a smooth command, alpha_ddot = 0.5 sin(0.3 k), and under a command
that chatters at the Nyquist rate of the control loop, alpha_ddot = 5, -10, +10, -10, ...
(what a P loop past its stability edge does; the half first step keeps alpha from
drifting).

Usage: python benchmarks/force_balance.py [--plant]   (about 3 minutes on one core)
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from gustctrl.flow import FlowSolver, Grid
from gustctrl.flow.bodies import cylinder
from gustctrl.flow.motion import FixedAngle
from gustctrl.studies.validation import impulse_balance


def _deficit(make, component: int, t0: float = 0.5, t1: float = 1.0) -> float:
    """Relative deficit of the last-stage force against the step force over [t0, t1]:
    two copies of the same flow, one reporting each force (the flow does not depend on
    which one is reported)."""
    step, last = make(), make()
    last.force_definition = "last-stage"
    nb, ds = step.body.n, step.body.ds
    sl = slice(component * nb, (component + 1) * nb)
    old, new = [], []
    while step.t < t1 - 1e-12:
        step.step()
        last.step()
        if step.t > t0:
            old.append(last.f[sl] @ ds)
            new.append(step.f[sl] @ ds)
    return float(1.0 - np.mean(old) / np.mean(new))


def _smooth(k: int) -> float:
    return 0.5 * math.sin(0.3 * k)


def _chatter(k: int) -> float:
    return 5.0 if k == 0 else 10.0 * (-1) ** k


def plant_episode(command=_smooth, label: str = "smooth command") -> None:
    from gustctrl.evaluation import parse_cases
    from gustctrl.plant.ibpm import IBPMPlant

    case = parse_cases("single-15:0")[0]
    runs = {}
    for name in ("step", "last-stage"):
        plant = IBPMPlant()
        plant.solver.force_definition = name
        plant.reset(case.gusts)
        cl, cdp = [], []
        for k in range(150):
            m, _ = plant.step(command(k))
            cl.append(m.cl)
            cdp.append(m.cdp)
        runs[name] = np.array(cl), np.array(cdp)
    (cl_new, p_new), (cl_old, p_old) = runs["step"], runs["last-stage"]
    rel = np.linalg.norm(cl_new - cl_old) / np.linalg.norm(cl_new)
    scale = np.sum(cl_new * cl_old) / np.sum(cl_old**2)
    prel = np.linalg.norm(p_new - p_old) / np.linalg.norm(p_new)
    print(f"IBPM plant, single-15:0, {label}: max |C_L| {np.abs(cl_new).max():.3f}; "
          f"last-stage vs step "
          f"force: C_L differs by {rel:.2%} (rel. L2), least-squares scale {scale:.4f}; "
          f"pressure taps differ by {prel:.2%}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--plant", action="store_true", help="also compare a plant episode")
    args = ap.parse_args()
    if args.plant:
        plant_episode(_smooth, "smooth command")
        plant_episode(_chatter, "chattering command")
    cases = [  # (label, Re, dx, dt)
        ("cylinder", 100.0, 0.05, 0.02),
        ("cylinder", 100.0, 0.025, 0.005),
        ("cylinder", 100.0, 0.025, 0.01),
        ("cylinder", 100.0, 0.02, 0.008),
        ("cylinder", 100.0, 0.015, 0.006),
        ("cylinder", 100.0, 0.0125, 0.005),
        ("cylinder", 100.0, 0.01, 0.004),
        ("cylinder", 40.0, 0.05, 0.02),
        ("cylinder", 40.0, 0.02, 0.008),
        ("plate 10 deg", 200.0, 0.015, 0.006),
    ]
    print(f"{'body':>13} {'Re':>5} {'dx':>7} {'dt':>6} {'a':>6} {'|F+dP/dt|/|F|':>14} "
          f"{'last-stage deficit':>19}")
    for label, re, dx, dt in cases:
        if label == "cylinder":
            # wide enough that no vorticity reaches the edge by t = 1
            grid = Grid((-3.0, 3.9), (-2.4, 2.4), dx)
            make = lambda g=grid, d=dx, r=re, s=dt: FlowSolver(  # noqa: E731
                g, body=cylinder(0.5, dx=d), Re=r, dt=s)
            component = 0  # drag
        else:
            make = lambda r=re, s=dt: FlowSolver(  # noqa: E731
                Re=r, dt=s, motion=FixedAngle(math.radians(10.0)))
            component = 1  # body-normal force, ~ lift
        gap = impulse_balance(make(), round(1.0 / dt))
        deficit = _deficit(make, component)
        a = dt / re / dx**2
        print(f"{label:>13} {re:5g} {dx:7g} {dt:6g} {a:6.3f} {gap:14.1e} {deficit:19.2%}",
              flush=True)


if __name__ == "__main__":
    main()
