"""The balancing scale of railrig.analysis.numerics: gebal's sweeps over the non-zeros of a
sparse matrix against LAPACK gebal itself (``scipy.linalg.matrix_balance``, no permutation).

Both make the same decisions in the same order from the same norms, which differ only by the
rounding of the 2-norm (LAPACK ``dnrm2`` against a dot product, a few eps relative); a decision
changes only where a norm lies within that rounding of a power-of-two threshold, which random
continuous data reach with probability ~1e-15 per comparison.  So the scales, powers of two,
are compared for exact equality.
"""

from __future__ import annotations

from unittest import mock

import numpy as np
import pytest
import scipy.linalg as sla

import railrig
from railrig.analysis import numerics
from railrig.analysis.numerics import balanced, balancing_scale
from railrig.errors import AnalysisError


def _lapack_scale(A):
    _, (scale, _) = sla.matrix_balance(A, permute=False, separate=True)
    return scale


def _log2_spread(ratio):
    return np.max(np.abs(np.log2(ratio[np.isfinite(ratio) & (ratio > 0)])))


def _badly_scaled(n, density, rng, spread=12.0):
    """A sparse random matrix with entries of moduli spread over 10^±spread, rows and columns
    scaled by further powers of ten (as states in metres, radians and pascals are)."""
    A = rng.standard_normal((n, n)) * (rng.random((n, n)) < density)
    A *= 10.0 ** rng.uniform(-spread / 2, spread / 2, (n, n))
    d = 10.0 ** rng.uniform(-spread / 2, spread / 2, n)
    return A * d[:, None] / d[None, :]


@pytest.mark.parametrize("n, density, seed", [(1, 1.0, 0), (2, 1.0, 1), (7, 0.5, 2),
                                              (40, 0.2, 3), (200, 0.05, 4), (300, 0.02, 5)])
def test_sparse_sweeps_give_gebal_scale(n, density, seed):
    A = _badly_scaled(n, density, np.random.default_rng(seed))
    s = balancing_scale(A, route="sparse")
    assert np.array_equal(s, _lapack_scale(A))
    assert np.array_equal(balancing_scale(A, route="lapack"), _lapack_scale(A))
    assert np.all(np.log2(s) == np.round(np.log2(s)))       # powers of two: exact similarity


# scipy casts gebal's unused permutation output (NaN-filled without permutation) to int
@pytest.mark.filterwarnings("ignore:invalid value encountered in cast:RuntimeWarning")
def test_sparse_sweeps_zero_rows_columns_and_extreme_moduli():
    rng = np.random.default_rng(11)
    A = _badly_scaled(60, 0.1, rng)
    A[5, :] = 0.0                   # a zero row: gebal skips it (r = 0)
    A[:, 9] = 0.0                   # a zero column (c = 0)
    A[17, 3] = 1e200                # squares overflow: the scaled 2-norm
    A[3, 17] = 1e-200               # squares underflow
    A[20, 21], A[21, 20] = 1e-300, 1e300
    s = balancing_scale(A, route="sparse")
    assert np.array_equal(s, _lapack_scale(A))
    assert s[5] == 1.0 and s[9] == 1.0


def test_sparse_sweeps_on_a_vehicle_state_matrix():
    A = railrig.state_space(railrig.load_model("coach")).A
    assert np.array_equal(balancing_scale(A, route="sparse"), _lapack_scale(A))


def test_auto_route_runs_the_sparse_sweeps_on_large_sparse_matrices():
    n = 2000                    # the documented size from which "auto" takes the sweeps
    A = _badly_scaled(n, 0.01, np.random.default_rng(7))
    reference = _lapack_scale(A)
    with mock.patch.object(numerics.sla, "matrix_balance",
                           side_effect=AssertionError("gebal called")):
        s = balancing_scale(A)
    assert np.array_equal(s, reference)
    # below the size, or dense: gebal
    small = _badly_scaled(50, 0.1, np.random.default_rng(8))
    reference = _lapack_scale(small)
    with mock.patch.object(numerics.sla, "matrix_balance",
                           wraps=sla.matrix_balance) as gebal:
        assert np.array_equal(balancing_scale(small), reference)
    assert gebal.call_count == 1


def test_balanced_with_sparse_scale_is_the_similarity():
    sys_ = railrig.state_space(railrig.load_model("coach"))
    scale = balancing_scale(sys_.A, route="sparse")
    b = balanced(sys_, scale)
    # powers of two: S⁻¹ A S is formed without rounding
    assert np.array_equal(b.A, sys_.A / scale[:, None] * scale[None, :])
    assert np.array_equal(b.A * scale[:, None] / scale[None, :], sys_.A)
    # and balancing did balance: the largest ratio of column to row 2-norms falls
    ratio = np.linalg.norm(sys_.A, axis=0) / np.linalg.norm(sys_.A, axis=1)
    ratio_b = np.linalg.norm(b.A, axis=0) / np.linalg.norm(b.A, axis=1)
    assert _log2_spread(ratio_b) < _log2_spread(ratio)


def test_bad_route_and_non_finite_entries():
    with pytest.raises(AnalysisError, match="expected 'auto', 'lapack' or 'sparse'"):
        balancing_scale(np.eye(2), route="fast")
    with pytest.raises(AnalysisError, match="non-finite"):
        balancing_scale(np.array([[1.0, np.nan], [0.0, 1.0]]), route="sparse")
