"""Stored reference outputs that refactorings must reproduce bit for bit.

Each reference was written from the code before a refactoring by its generator module
(run as a script to rewrite its file; only do so for an intended change of results):

- the flow solver and the IBPM plant (tests/data/solver_reference.npz,
  tests/solver_reference.py, from the solver before it was split into modules): loads per
  step, pressure jumps, tractions, slip, velocities, the plant's observations under P
  control, and the SHA-256 of the final vorticity, streamfunction and constraint force;
- the closed-loop engine (tests/data/engine_reference.npz, tests/engine_reference.py, from
  the code before its single and batched episode loops became one): trajectories of
  `gustctrl.simulate` (P, PID and the shipped ONNX controllers at each pivot, on the
  linear plant and a coarse IBPM plant, a cut run, the callback), `GustLiftEnv` episodes,
  the per-case metrics of `gustctrl.evaluate` (in-process, process pool, batched) and
  pretraining's expert episodes;
- the LQG design and the linear fit (tests/data/linear_reference.npz,
  tests/linear_reference.py, from the code before `design_lqg` and `fit_model` were split
  into their steps): controller matrices and labels of several designs, the fitted
  parameters, costs and errors of two fits.

On the machine and library versions that wrote them the comparison is exact; on another
(the last bits of FFTs and BLAS differ between CPU kernels) it falls back to a tolerance
at each precision's round-off and skips the digests and labels.
"""

import engine_reference
import linear_reference
import numpy as np
import pytest
import solver_reference as ref


@pytest.mark.slow
def test_the_solver_reference_is_reproduced():
    ref.assert_reproduced(ref.load(ref.PATH), ref.compute(ref.cases),
                          lambda key, _: 1e-4 if "float32" in key else 1e-9,
                          ("digest", "developed"))


@pytest.mark.slow
def test_the_engine_reference_is_reproduced():
    # float32 parts: the observation windows and what pretraining records
    ref.assert_reproduced(
        ref.load(engine_reference.PATH), ref.compute(engine_reference.cases),
        lambda _, want: 1e-5 if want.dtype == np.float32 else 1e-9)


def test_the_linear_reference_is_reproduced():
    # the least-squares fit amplifies the last bits, hence its looser tolerance
    ref.assert_reproduced(
        ref.load(linear_reference.PATH), ref.compute(linear_reference.cases),
        lambda key, _: 1e-6 if key.startswith("fit_") else 1e-10, inexact_skip=("labels",))
