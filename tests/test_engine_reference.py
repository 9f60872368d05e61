"""The closed-loop engine reproduces its stored reference outputs bit for bit.

The references (tests/data/engine_reference.npz, written by tests/engine_reference.py from
the code before its single and batched episode loops became one) pin the trajectories of
`gustctrl.simulate` (P, PID and the shipped ONNX controllers at each pivot, on the linear
plant and a coarse IBPM plant, a cut run, the callback), `GustLiftEnv` episodes, the
per-case metrics of `gustctrl.evaluate` (in-process, process pool, batched) and
pretraining's expert episodes. On the machine and library versions that wrote them the
comparison is exact; on another (the last bits of FFTs and BLAS differ between CPU
kernels) it falls back to a tolerance at round-off and skips the digests.
"""

import engine_reference as ref
import numpy as np
import pytest
import solver_reference

pytestmark = pytest.mark.slow


def test_every_reference_array_is_reproduced():
    # float32 parts: the observation windows and what pretraining records
    solver_reference.assert_reproduced(
        solver_reference.load(ref.PATH), solver_reference.compute(ref.cases),
        lambda _, want: 1e-5 if want.dtype == np.float32 else 1e-9)
