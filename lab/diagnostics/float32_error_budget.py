"""Where the float32 plant's lift error comes from: float64 runs rounded to float32 at one place.

`float32_accuracy.py` measures the whole float32 plant against float64. This diagnostic
splits that difference by emulation: the closed loop (P control, alpha_ddot = Kp C_L) runs
on the float64 plant, with the result of one kind of operation rounded to float32 (and
back) every time it is produced, everything else in float64:

- ``state``: the vorticity kept at the end of each step;
- ``state-rel``: the same, rounded as its difference from the developed flow (what a
  state stored relative to a float64 reference would keep);
- ``psi``: the streamfunction kept at the end of each step;
- ``if``: every output of the integrating factor (the half-step diffusion);
- ``poisson``: every output of the lattice Green's function transforms;
- ``rates``: every output of the nonlinear term (advection and gust forcing);
- ``outputs``: all of ``state``, ``if``, ``poisson`` and ``rates`` together.

The float32 plant itself also rounds inside each operation (the FFTs' own arithmetic);
``outputs`` against ``float32`` says how much of its error rounding the results alone
explains. The complementary modes run the float32 plant with one kind of operation
computed in float64 inside (its inputs cast up, its result cast back to float32):

- ``f64-if``: the integrating factor;
- ``f64-poisson``: the lattice Green's function transforms (forward, inverse, solve);
- ``f64-rates``: the nonlinear term, with float64 reference velocities;
- ``f64-slip``: the body slip of each projection (the forward transform, its partial
  inverse at the body and the interpolation; the multipliers are float64 anyway);
- ``f64-all``: all four; ``f64-if+slip`` and the like: the ones named.

Each line is the relative L2 difference of the lift history from the plain float64 run
over ``--steps`` control steps, the standard deviation of the lift difference and the
episode-reward difference. With ``--kp 0`` (open loop) the difference is white noise step
to step, so its standard deviation is each mode's share of the float32 lift noise that a
closed loop then amplifies (`float32_accuracy.py --noise-twin`).

This reaches into private methods of the solver on purpose (it is a diagnostic of how the
solver's arithmetic is composed, not a use of its API); it is not imported by the library.

    python lab/diagnostics/float32_error_budget.py [--cases single-15:3 --pivot mid --kp 50]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from float32_accuracy import _diff_std, _rel_l2, episode

from gustctrl.evaluation import parse_cases
from gustctrl.flow.lgf import LGFPoisson
from gustctrl.flow.operators import window_indices
from gustctrl.plant.ibpm import IBPMPlant

MODES = ("state", "state-rel", "psi", "if", "poisson", "rates", "outputs")
F64_PARTS = ("if", "poisson", "rates", "slip")
MODES64 = (*(f"f64-{p}" for p in F64_PARTS), "f64-all")


def _f64_parts(mode: str) -> set[str] | None:
    """The operations a ``f64-...`` mode computes in float64 (None: not such a mode)."""
    if not mode.startswith("f64-"):
        return None
    parts = set(F64_PARTS) if mode == "f64-all" else set(mode[4:].split("+"))
    return parts if parts <= set(F64_PARTS) else None


def _r32(x):
    """``x`` rounded to single precision and returned in double (complex as complex64)."""
    if not isinstance(x, torch.Tensor):
        return x
    if x.is_complex():
        return x.to(torch.complex64).to(torch.complex128)
    return x.float().double()


def _wrap(obj, name: str, fn) -> None:
    inner = getattr(obj, name)
    setattr(obj, name, lambda *a, **k: fn(inner(*a, **k)))


def rounded_plant(pivot: str, mode: str) -> IBPMPlant:
    """A float64 plant whose solver rounds the results of ``mode`` to float32."""
    plant = IBPMPlant(pivot=pivot, dtype="float64")
    batch = plant._batch
    solver = batch.solver
    parts = {"state", "if", "poisson", "rates"} if mode == "outputs" else {mode}
    if parts & {"state", "state-rel", "psi"}:
        ref = torch.as_tensor(batch._initial.omega, dtype=torch.float64)
        commit = solver._commit

        def rounded_commit(res):
            if "state" in parts:
                res.omega = _r32(res.omega)
            if "state-rel" in parts:
                res.omega = _r32(res.omega - ref) + ref
            if "psi" in parts:
                res.psi = _r32(res.psi)
            return commit(res)

        solver._commit = rounded_commit
    if "if" in parts:
        _wrap(solver.half_if, "apply", _r32)
    if "poisson" in parts:
        for name in ("forward", "inverse", "solve"):
            _wrap(solver.poisson, name, _r32)
    if "rates" in parts:
        _wrap(solver, "rates", lambda out: (_r32(out[0]), out[1]))
    return plant


def mixed_plant(pivot: str, mode: str) -> IBPMPlant:
    """A float32 plant whose solver computes ``mode``'s operations in float64 inside."""
    plant = IBPMPlant(pivot=pivot, dtype="float32")
    solver = plant._batch.solver
    parts = _f64_parts(mode)
    p64 = solver.poisson.astype(torch.float64)
    if "if" in parts:
        half_if = solver.half_if.apply
        solver.half_if.apply = lambda x: half_if(x.double()).float()
    if "poisson" in parts:
        solver.poisson.forward = lambda w: p64.forward(w.double()).to(torch.complex64)
        solver.poisson.inverse = lambda h: p64.inverse(h.to(torch.complex128)).float()
        solver.poisson.solve = lambda w: p64.solve(w.double()).float()
    if "rates" in parts:
        omega = np.asarray(plant._batch._initial.omega, dtype=float)
        u, v = solver.grid.velocity(LGFPoisson(solver.grid).solve(omega))
        wide = {"_y_xf": solver._y_xf.double(), "_x_yf": solver._x_yf.double()}
        uv64 = (torch.as_tensor(u), torch.as_tensor(v))
        rates = type(solver).rates

        def rates64(omega, psi, t, kin, check=False):
            # swap the solver's float32 constants for float64 ones for the call
            narrow = {k: getattr(solver, k) for k in wide}
            uv32 = solver.ref.u, solver.ref.v
            for k, x in wide.items():
                setattr(solver, k, x)
            solver.ref.u, solver.ref.v = uv64
            try:
                out, speed = rates(solver, omega.double(), psi.double(), t, kin, check)
            finally:
                for k, x in narrow.items():
                    setattr(solver, k, x)
                solver.ref.u, solver.ref.v = uv32
            return out.float(), speed

        solver.rates = rates64
    if "slip" in parts:
        ops, proj = solver.constraint, solver.projection
        if ops.psi_table is not None:
            raise SystemExit("f64-slip: written for the windowed-transform path (one plate)")
        window64 = p64.window_inverse(*ops.read_win)
        ec64 = torch.as_tensor(ops.ec[:, window_indices(solver.grid, ops.read_win)]
                               .toarray().T)

        def project64(y, kin, stage, ref):
            # `Projection.project` with the slip computed in float64
            s_inv_t, corr_op = ops.stage_ops[stage]
            psi_hat = p64.forward((y - ref.omega).double())
            slip = window64(psi_hat).reshape(y.shape[0], -1) @ ec64 + ref.slip
            z = (proj.rhs(*kin) - slip) @ s_inv_t
            corr = proj.correction(z, corr_op)
            y[(slice(None), *ops.corr_win)] += corr
            psi_hat = psi_hat.to(torch.complex64) + ops.corr_forward(corr)
            return z, corr, solver.poisson.inverse(psi_hat)

        proj.project = project64
    return plant


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default="single-15:3")
    parser.add_argument("--pivot", default="mid")
    parser.add_argument("--kp", type=float, default=50.0)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--modes", default=",".join(MODES + MODES64))
    args = parser.parse_args()
    modes = args.modes.split(",")
    if unknown := {m for m in modes if m not in MODES and _f64_parts(m) is None}:
        parser.error(f"--modes: unknown {sorted(unknown)}; choose from "
                     f"{', '.join(MODES + MODES64)}")
    # Built once: every episode starts with a reset to the developed flow.
    reference = IBPMPlant(pivot=args.pivot, dtype="float64")
    runs = [("float32", IBPMPlant(pivot=args.pivot, dtype="float32"))]
    runs += [(m, (mixed_plant if m.startswith("f64-") else rounded_plant)(args.pivot, m))
             for m in modes]
    for case in parse_cases(args.cases):
        ref, r_ref = episode(reference, case.gusts, args.kp, args.steps)
        for name, plant in runs:
            cl, r = episode(plant, case.gusts, args.kp, args.steps)
            print(f"{case.name:14s} {args.pivot} Kp={args.kp:g}  {name:10s} rel L2 of C_L "
                  f"{_rel_l2(ref, cl):.2e}  std of the C_L difference "
                  f"{_diff_std(ref, cl):.2e}  reward diff {r - r_ref:+.5f}", flush=True)


if __name__ == "__main__":
    main()
