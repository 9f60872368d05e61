"""The flow solver and the IBPM plant reproduce their stored reference outputs bit for bit.

The references (tests/data/solver_reference.npz, written by tests/solver_reference.py from
the solver before it was split into modules) pin every number a refactoring must keep:
loads per step, pressure jumps, tractions, slip, velocities, the plant's observations
under P control, and the SHA-256 of the final vorticity, streamfunction and constraint
force. On the machine and library versions that wrote them the comparison is exact; on
another (the last bits of FFTs and BLAS differ between CPU kernels) it falls back to a
tolerance at each precision's round-off, and compares samples of the final vorticity in
place of the digests.
"""

import pytest
import solver_reference as ref

pytestmark = pytest.mark.slow


def test_every_reference_array_is_reproduced():
    ref.assert_reproduced(ref.load(ref.PATH), ref.compute(ref.cases),
                          lambda key, _: 1e-4 if "float32" in key else 1e-9,
                          ("digest", "developed"))
