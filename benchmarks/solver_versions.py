"""The flow solver of this tree against an older commit's, on the same inputs.

Runs a fixed set of cases with the current code and, in a subprocess, with the code of
``--old`` (extracted with ``git archive`` into a temporary folder, with its own solver
cache), and prints the largest difference of each recorded quantity, absolute and
relative to its peak. Used to show that the torch port left the float64 results
unchanged to round-off:

    python benchmarks/solver_versions.py --old bc727f3
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

CASES = r'''
import sys
import numpy as np
from gustctrl.flow import FlowSolver, Grid, ZeroOrderHoldPitch, PitchRamp, cylinder, OutflowSponge
from gustctrl.gusts import Gust, sample_gusts
from gustctrl.plant.ibpm import IBPMPlant

out = {}
m = ZeroOrderHoldPitch()
g = Gust(Dx=1.2, Dy=0.5, x0=-1.0, y0=0.1, sigma_x=0.07, sigma_y=0.07, t0=0.3, sigma_t=0.2,
         strength=0.177)
s = FlowSolver(motion=m, pivot=-0.25, forcing=[g])
rng = np.random.default_rng(0)
rows, cdp = [], []
for k in range(200):
    if k % 5 == 0:
        m.hold(s.t, float(rng.uniform(-5, 5)))
    o = s.step()
    rows.append([o.cl, o.cd, o.alpha, o.circulation])
    cdp.append(s.pressure_jump(np.array([-0.45, 0.0, 0.3])))
out["pitching plate: C_L, C_D, alpha, circulation"] = np.array(rows)
out["pitching plate: C_dp at 3 taps"] = np.array(cdp)
out["pitching plate: final vorticity"] = s.omega.copy()
s = FlowSolver(Grid((-1.395, 2.175), (-0.885, 0.885), 0.03), dt=0.012, motion=PitchRamp(1.0),
               pivot=-0.25, forcing=[Gust(Dx=1.0, Dy=-0.4, x0=-0.8, y0=0.0, sigma_x=0.1,
                                          sigma_y=0.06, t0=0.2, sigma_t=0.1, strength=0.1)])
out["elongated gust, pitching: C_L, C_D"] = np.array([[o.cl, o.cd] for o in
                                                     (s.step() for _ in range(60))])
gr = Grid((-1.0, 3.0), (-1.0, 1.0), 0.05)
s = FlowSolver(gr, body=cylinder(0.5, dx=0.05), Re=100.0, dt=0.02, sponge=OutflowSponge(1.0))
out["cylinder with sponge: C_L, C_D"] = np.array([[o.cl, o.cd] for o in
                                                 (s.step() for _ in range(100))])
s = FlowSolver(gr, body=None, Re=100.0, dt=0.02, freestream=0.0)
x, y = gr.node_coords()
s.set_vorticity(np.exp(-(x**2 + y**2) / 0.1))
s.step(30)
out["free vortex: vorticity"] = s.omega.copy()
for pivot, kp in (("mid", 50.0), ("quarter", 2.0)):
    p = IBPMPlant(pivot=pivot)
    meas = p.reset(sample_gusts(1, np.random.default_rng(7)))
    obs = []
    for _ in range(100):
        meas, _ = p.step(kp * meas.cl)
        obs.append(meas.observation())
    out[f"IBPM {pivot} P(Kp={kp:g}) episode: observations"] = np.array(obs)
np.savez(sys.argv[1], **{k.replace(":", ";"): v for k, v in out.items()})
'''

# Put a tree first on the import path ahead of an editable install's finder.
RUNNER = r'''
import sys, runpy
sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in repr(f).lower()]
sys.path.insert(0, sys.argv[1])
sys.argv = sys.argv[2:]
runpy.run_path(sys.argv[0], run_name="__main__")
'''


def run(tree: Path, script: Path, out: Path, cache: Path) -> None:
    env = {"GUSTCTRL_CACHE": str(cache), "OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"}
    subprocess.run([sys.executable, "-c", RUNNER, str(tree), str(script), str(out)],
                   check=True, env=env)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", required=True, help="git revision to compare against")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        old = tmp / "old"
        old.mkdir()
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.old, "gustctrl"],
                                 check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(old)], input=archive, check=True)
        script = tmp / "cases.py"
        script.write_text(CASES)
        run(old, script, tmp / "old.npz", tmp / "cache-old")
        run(ROOT, script, tmp / "new.npz", tmp / "cache-new")
        a, b = np.load(tmp / "old.npz"), np.load(tmp / "new.npz")
        print(f"{'quantity':58s} {'max |diff|':>11s} {'relative':>10s}")
        for key in a.files:
            d = float(np.abs(a[key] - b[key]).max())
            peak = float(np.abs(a[key]).max())
            print(f"{key.replace(';', ':'):58s} {d:11.3e} {d / peak:10.2e}")


if __name__ == "__main__":
    main()
