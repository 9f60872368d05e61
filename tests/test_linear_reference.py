"""The LQG design and the linear fit reproduce their stored reference outputs bit for bit.

The references (tests/data/linear_reference.npz, written by tests/linear_reference.py from
the code before `design_lqg` and `fit_model` were split into their steps) pin the
controller matrices and labels of several designs and the fitted parameters, costs and
errors of two fits. On the machine and library versions that wrote them the comparison
is exact; on another it falls back to a tolerance at round-off (the least-squares fit
amplifies the last bits, hence its looser one) and skips the labels.
"""

import linear_reference as ref
import solver_reference


def test_every_reference_array_is_reproduced():
    solver_reference.assert_reproduced(
        solver_reference.load(ref.PATH), solver_reference.compute(ref.cases),
        lambda key, _: 1e-6 if key.startswith("fit_") else 1e-10, inexact_skip=("labels",))
