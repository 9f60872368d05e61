"""Reference outputs of the flow solver and the IBPM plant, for bit-for-bit regression tests.

`cases()` runs short, fixed scenarios through the public API only: pitching plates in
gusts (round gusts take the batched Gaussian path, elongated ones the general forcing
path) on a coarse and on the paper grid, in float64 and float32, one plate, three plates
and seven (the streamfunction-table projection); unbounded flow; a sponge; and the IBPM
plant under P control at each pivot (one slot, float64) and a three-slot float32 plant.
Each case gives small arrays (loads per step, pressure jumps) and the SHA-256 of its
final fields. Run as a script to (re)write ``tests/data/solver_reference.npz``; only do
that on purpose, from code whose outputs are the reference::

    OMP_NUM_THREADS=1 .venv/bin/python tests/solver_reference.py
"""

from __future__ import annotations

import hashlib
import platform
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from gustctrl.controllers.basic import P
from gustctrl.flow import FixedAngle, FlowSolver, Grid, OutflowSponge, ZeroOrderHoldPitch
from gustctrl.flow.solver import BatchedFlowSolver
from gustctrl.gusts import Gust, sample_gusts
from gustctrl.plant.ibpm import BatchedIBPMPlant, IBPMPlant

PATH = Path(__file__).resolve().parent / "data" / "solver_reference.npz"
COARSE = Grid((-1.395, 2.175), (-0.885, 0.885), 0.03)
TAPS = [-0.4, -0.1, 0.2, 0.45]


def fingerprint() -> str:
    """What the last bits of the arithmetic depend on besides the code."""
    return (f"torch {torch.__version__}, numpy {np.__version__}, {platform.machine()}, "
            f"cpu {torch.backends.cpu.get_cpu_capability()}, threads {torch.get_num_threads()}")


def _digest(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(np.asarray(a)).tobytes())
    return h.hexdigest()


def _plates(n: int):
    """Distinct kinematics and gusts per plate: plate k pitches from rest at
    alpha_ddot = 0.5 (2 - k), except every third (k = 1, 4, ...) held at 0.05 k; gusts of
    alternating shape (round: the batched Gaussian path; elongated: the general one)."""
    motions = [FixedAngle(0.05 * k) if k % 3 == 1 else ZeroOrderHoldPitch() for k in range(n)]
    for k, m in enumerate(motions):
        if isinstance(m, ZeroOrderHoldPitch):
            m.hold(0.0, 0.5 * (2 - k))
    forcings = [[Gust(Dx=1.0, Dy=0.3 * (k - 1), x0=-0.8, y0=0.05 * k,
                      sigma_x=(0.08, 0.1)[k % 2], sigma_y=0.08, t0=0.05, sigma_t=0.1,
                      strength=0.2)] for k in range(n)]
    return motions, forcings


def _batched(grid, dt, batch, dtype, steps, **kw) -> dict[str, np.ndarray]:
    motions, forcings = _plates(batch)
    s = BatchedFlowSolver(grid, dt=dt, batch=batch, motions=motions, pivot=-0.25,
                          forcings=forcings, dtype=dtype, **kw)
    rows, cdp = [], []
    for _ in range(steps):
        s.step()
        loads = s.loads()
        rows.append(np.stack([loads[k] for k in ("t", "cl", "cd", "alpha", "alpha_dot",
                                                 "circulation")], axis=1))
        if s.body is not None:
            cdp.append(s.pressure_jumps(TAPS))
    states = [s.get_state(b) for b in range(batch)]
    out = {"loads": np.array(rows),
           "digest": np.array(_digest(*[a for st in states for a in (st.omega, st.psi, st.f)])),
           "omega_sample": np.array([st.omega[::6, ::6] for st in states])}
    if cdp:
        out["cdp"] = np.array(cdp)
    return out


def _single(grid, dt, dtype, steps) -> dict[str, np.ndarray]:
    (m,), (f,) = _plates(1)
    s = FlowSolver(grid, dt=dt, motion=m, pivot=-0.25, forcing=f, dtype=dtype)
    rows = np.array([[getattr(s.step(), k) for k in ("t", "cl", "cd", "alpha", "alpha_dot",
                                                     "circulation")] for _ in range(steps)])
    return {"loads": rows, "cdp": s.pressure_jump(), "traction": s.traction(),
            "slip": s.slip(), "velocity": np.array(s.velocity())[:, ::6, ::6],
            "digest": np.array(_digest(s.omega, s.psi, s.f)),
            "omega_sample": s.omega[::6, ::6]}


def _plant(pivot: str) -> dict[str, np.ndarray]:
    plant = IBPMPlant(pivot=pivot)
    ctrl = P(kp=60.0)
    m = plant.reset(sample_gusts(1, np.random.default_rng(7)))
    obs = [m.observation()]
    for _ in range(30):
        m, cut = plant.step(ctrl(m))
        obs.append(m.observation())
        assert not cut
    st = plant.snapshot().flow
    return {"obs": np.array(obs), "digest": np.array(_digest(st.omega, st.psi, st.f)),
            "developed": np.array(plant.warmup_report["state_sha256"])}


def _plant_batch() -> dict[str, np.ndarray]:
    plant = BatchedIBPMPlant(3, pivot="quarter", dtype="float32")
    ctrl = P(kp=60.0)
    rng = np.random.default_rng(11)
    ms = plant.reset([sample_gusts(1, rng) for _ in range(3)])
    obs = [[m.observation() for m in ms]]
    for _ in range(30):
        res = plant.step([ctrl(m) for m in ms])
        ms = [res.measurements[b] for b in range(3)]
        obs.append([m.observation() for m in ms])
    states = [plant.slot_state(b).flow for b in range(3)]
    return {"obs": np.array(obs),
            "digest": np.array(_digest(*[a for st in states for a in (st.omega, st.psi, st.f)]))}


def cases() -> dict[str, dict[str, np.ndarray]]:
    """Every case by name: its arrays by name."""
    torch.set_num_threads(1)
    paper = Grid((-1.395, 2.175), (-0.885, 0.885), 0.015)
    out = {}
    for dtype in ("float64", "float32"):
        out[f"coarse_single_{dtype}"] = _single(COARSE, 0.012, dtype, 20)
        out[f"coarse_b3_{dtype}"] = _batched(COARSE, 0.012, 3, dtype, 20)
        out[f"coarse_b7_{dtype}"] = _batched(COARSE, 0.012, 7, dtype, 20)
        out[f"paper_single_{dtype}"] = _single(paper, 0.006, dtype, 20)
        out[f"paper_b3_{dtype}"] = _batched(paper, 0.006, 3, dtype, 20)
    out["coarse_unbounded"] = _batched(COARSE, 0.012, 2, "float64", 10, body=None)
    out["coarse_sponge"] = _batched(COARSE, 0.012, 2, "float64", 10,
                                    sponge=OutflowSponge(width=1.0, efolds=5.0))
    out["plant_mid"] = _plant("mid")
    out["plant_quarter"] = _plant("quarter")
    out["plant_b3_float32"] = _plant_batch()
    return out


def flatten(c: dict[str, dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {f"{case}/{key}": value for case, arrays in c.items() for key, value in arrays.items()}


def load(path: Path) -> dict[str, np.ndarray]:
    """The stored reference arrays of ``path`` by flattened name (and its fingerprint)."""
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def compute(make: Callable[[], dict[str, dict[str, np.ndarray]]]) -> dict[str, np.ndarray]:
    """``flatten(make())``, with torch's thread count put back afterwards."""
    threads = torch.get_num_threads()
    try:
        return flatten(make())
    finally:
        torch.set_num_threads(threads)


def assert_reproduced(stored: dict[str, np.ndarray], current: dict[str, np.ndarray],
                      rtol: Callable[[str, np.ndarray], float],
                      inexact_skip: tuple[str, ...] = ("digest",)) -> None:
    """Every stored array equals the current one: exactly on the machine and libraries
    that wrote them (same `fingerprint`), elsewhere to ``rtol(key, stored)`` (the last
    bits of FFTs and BLAS differ between CPU kernels), skipping the keys ending in
    ``inexact_skip`` (digests)."""
    assert set(current) == set(stored) - {"fingerprint"}
    exact = str(stored["fingerprint"]) == fingerprint()
    for key, want in stored.items():
        if key == "fingerprint":
            continue
        got = current[key]
        assert np.shape(got) == np.shape(want), key
        if exact:
            assert np.array_equal(got, want), f"{key} differs from the reference"
        elif not key.endswith(inexact_skip):
            tol = rtol(key, want)
            np.testing.assert_allclose(np.asarray(got, dtype=float),
                                       np.asarray(want, dtype=float), rtol=tol,
                                       atol=tol * max(1e-300, float(np.abs(want).max())),
                                       err_msg=key)


def write(path: Path, make: Callable[[], dict[str, dict[str, np.ndarray]]]) -> int:
    """Run ``make`` and store its arrays with this machine's `fingerprint` at ``path``."""
    data = flatten(make())
    data["fingerprint"] = np.array(fingerprint())
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **data)
    print(f"wrote {path} ({path.stat().st_size} bytes, {len(data)} arrays); {fingerprint()}")
    return 0


if __name__ == "__main__":
    sys.exit(write(PATH, cases))
