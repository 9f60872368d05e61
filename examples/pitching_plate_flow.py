"""The flow solver on its own: a plate pitching about quarter chord through a vortex gust.

    python examples/pitching_plate_flow.py --out gustctrl-out/pitching_plate

Builds a `FlowSolver` on the paper grid (Re = 200, dx = 0.015, dt = 0.006) with a plate
pitching sinusoidally about quarter chord and one Table-I gust, marches it, and writes the
lift/drag history (CSV and PNG), the pressure jump at the ten sensor positions, and a
vorticity snapshot with the plate, pivot and sensors. Halfway through it saves the flow
state, reloads it into a fresh solver, and checks that the restored run continues bit for
bit. About 10 s on one core for the default 2 time units.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from gustctrl.flow import FlowSolver, FlowState, PrescribedPitch
from gustctrl.gusts import PAPER_GUST_STRENGTH, Gust
from gustctrl.plant.base import DEFAULT_SENSORS
from gustctrl.vorticity_plots import save_vorticity


def build(amplitude_deg: float, frequency: float) -> FlowSolver:
    amp, w = math.radians(amplitude_deg), 2 * math.pi * frequency
    # alpha > 0 is counter-clockwise: nose down for a flow along +x (README, "Conventions")
    motion = PrescribedPitch(alpha=lambda t: amp * math.sin(w * t),
                             alpha_dot=lambda t: amp * w * math.cos(w * t),
                             alpha_ddot=lambda t: -amp * w * w * math.sin(w * t))
    gust = Gust(Dx=1.2, Dy=0.8, x0=-1.0, y0=0.1, sigma_x=0.08, sigma_y=0.08, t0=0.5,
                sigma_t=0.2, strength=PAPER_GUST_STRENGTH)
    return FlowSolver(motion=motion, pivot=-0.25, forcing=[gust])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--t-end", type=float, default=2.0, help="time units to simulate")
    p.add_argument("--amplitude", type=float, default=5.0, help="pitch amplitude, degrees")
    p.add_argument("--frequency", type=float, default=0.5, help="pitch frequency, U/c")
    p.add_argument("--out", type=Path, default=Path("gustctrl-out/pitching_plate"))
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)

    solver = build(args.amplitude, args.frequency)
    n = round(args.t_end / solver.dt)
    rows = [solver.step() for _ in range(n // 2)]
    state_file = solver.get_state().save(args.out / "halfway_state.npz")
    rows += [solver.step() for _ in range(n - n // 2)]

    # a fresh solver with the same settings, restored from the file, must continue exactly
    restored = build(args.amplitude, args.frequency)
    restored.set_state(FlowState.load(state_file))
    for _ in range(n - n // 2):
        restored.step()
    assert np.array_equal(restored.omega, solver.omega), "restored run diverged"

    t = np.array([r.t for r in rows])
    cl, cd = np.array([r.cl for r in rows]), np.array([r.cd for r in rows])
    alpha = np.degrees([r.alpha for r in rows])
    np.savetxt(args.out / "forces.csv", np.column_stack([t, cl, cd, alpha]), delimiter=",",
               header="t,cl,cd,alpha_deg", comments="")
    cdp = solver.pressure_jump(np.array(DEFAULT_SENSORS))

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    # the impulsive start's added-mass spike (|C_L| ~ 20 in the first steps) would set the scale
    late = t > 0.1
    a1.plot(t[late], cl[late], label="$C_L$")
    a1.plot(t[late], cd[late], label="$C_D$")
    a1.set_ylabel("coefficient")
    a1.set_title("impulsive start at t = 0 (t < 0.1 not shown)", fontsize=9)
    a1.legend()
    a2.plot(t, alpha, color="k")
    a2.set_ylabel(r"$\alpha$ (deg, + counter-clockwise)")
    a2.set_xlabel("t U/c")
    fig.tight_layout()
    fig.savefig(args.out / "forces.png", dpi=120)
    save_vorticity(solver, args.out / "vorticity.png", sensors=DEFAULT_SENSORS,
                   pressure_arrows=True)

    print(f"{n} steps to t = {solver.t:.3f}; final C_L = {cl[-1]:+.4f}, C_D = {cd[-1]:+.4f}")
    print("pressure jump at the sensors (x from mid-chord):")
    for x, v in zip(DEFAULT_SENSORS, cdp, strict=True):
        print(f"  x = {x:+.2f}: {v:+.4f}")
    print(f"restart from {state_file.name}: continues bit for bit")
    print(f"wrote {args.out}/forces.csv, forces.png, vorticity.png")


if __name__ == "__main__":
    main()
