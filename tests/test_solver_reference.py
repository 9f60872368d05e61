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

import numpy as np
import pytest
import solver_reference as ref
import torch

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def stored():
    with np.load(ref.PATH, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


@pytest.fixture(scope="module")
def current():
    threads = torch.get_num_threads()
    try:
        return ref.flatten(ref.cases())
    finally:
        torch.set_num_threads(threads)


def test_every_reference_array_is_reproduced(stored, current):
    assert set(current) == set(stored) - {"fingerprint"}
    exact = str(stored["fingerprint"]) == ref.fingerprint()
    for key, want in stored.items():
        if key == "fingerprint":
            continue
        got = current[key]
        if exact:
            assert np.array_equal(got, want), f"{key} differs from the reference"
        elif not key.endswith(("digest", "developed")):
            rtol = 1e-4 if "float32" in key else 1e-9
            np.testing.assert_allclose(got, want, rtol=rtol, atol=rtol * np.abs(want).max(),
                                       err_msg=key)
