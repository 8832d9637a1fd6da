"""Residual refinement of a block-diagonalising basis (railrig.analysis.basis_refinement).

References are outside the code under test: residuals recomputed here in numpy.longdouble,
numpy.linalg.eig for the eigenvalues (matched by linear_sum_assignment), and the first-order
perturbation theory of an eigenbasis (Golub & Van Loan, Matrix Computations, 4th ed., 2013,
§7.2.4): one step takes a basis error δ to O(δ²/gap) plus rounding.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

import railrig.analysis.basis_refinement as br
from railrig.analysis.basis_refinement import refine_block_diagonal

needs_extended = pytest.mark.skipif(not br.EXTENDED_PRECISION,
                                    reason="needs an extended-precision numpy.longdouble")


def _offdiag_residual(A, S, Sinv, q):
    """max |Sinv A S − blockdiag| off the diagonal blocks, in extended precision."""
    cl = np.clongdouble
    M = Sinv.astype(cl) @ (A.astype(np.longdouble).astype(cl) @ S.astype(cl))
    n = len(M)
    off = np.ones((n, n), dtype=bool)
    off[:q, :q] = False
    off[q:, q:] = ~np.eye(n - q, dtype=bool)
    return float(np.abs(M[off]).max())


def _random_matrix(rng, n):
    """A real, non-normal matrix with distinct, well separated complex and real
    eigenvalues (a random similarity of a block-diagonal real form)."""
    blocks = np.zeros((n, n))
    k = 0
    while k + 1 < n:
        a, b = -rng.uniform(0.1, 5.0), rng.uniform(5.0, 200.0)
        blocks[k:k + 2, k:k + 2] = [[a, b], [-b, a]]
        k += 2
    if k < n:
        blocks[k, k] = -rng.uniform(1.0, 50.0)
    X = np.eye(n) + 0.3 * rng.standard_normal((n, n))
    return X @ blocks @ np.linalg.inv(X)


@needs_extended
def test_perturbed_eigenbasis_is_restored():
    """Eigenvectors perturbed by 1e-9 (relative): one step brings the off-diagonal residual
    of W A V down by first-order theory to O(1e-18/gap) plus float64 rounding of the
    factors (ε ‖A‖ κ ≈ 1e-13 here); measured 1.6e-6 → 1.9e-13 (ratio 1.2e-7); asserted: at
    most 1e-3 of the perturbed residual (the rounding floor alone allows ~1e-6, so a
    1000x margin), and eigenvalues equal to numpy's to 1e-12 relative."""
    rng = np.random.default_rng(11)
    A = _random_matrix(rng, 24)
    lam, V = np.linalg.eig(A)
    V1 = V * (1.0 + 1e-9 * rng.standard_normal(V.shape))
    W1 = np.linalg.inv(V1)
    before = _offdiag_residual(A, V1, W1, 0)
    r = refine_block_diagonal(A, lam * (1 + 1e-10), V1, W1)
    assert r.applied and r.left_coupled == 0
    after = _offdiag_residual(A, r.V, r.W, 0)
    assert after < 1e-3 * before
    # the inverse stays an inverse (one Newton step from I + O(δ²)): rounding level, 1e-12
    assert np.abs(r.W @ r.V - np.eye(24)).max() < 1e-12
    ref = np.linalg.eigvals(A)
    cost = np.abs(ref[:, None] - r.lam[None, :])
    i, j = linear_sum_assignment(cost)
    # eigenvalue errors after the step are second order in 1e-10 plus rounding ε‖A‖κ
    # (~1e-13 of |λ| ≈ 100): 1e-12 relative is a 10x margin over that rounding
    assert np.max(cost[i, j] / np.abs(ref[i])) < 1e-12


@needs_extended
def test_block_and_modes_decoupled():
    """A split-off real 2×2 Jordan-like block (eigenvalues ±1e-6, coupling 300) and diagonal
    modes: the exact basis is perturbed by 1e-9; after one step the block–mode couplings of
    Sinv A S are at least 1e-3 times smaller (theory: second order plus rounding; measured
    3.4e-7 → 2.1e-14, ratio 6e-8)."""
    rng = np.random.default_rng(12)
    n, q = 14, 2
    D = np.zeros((n, n))
    D[:q, :q] = [[1e-6, 300.0], [0.0, -1e-6]]
    mu = -np.linspace(2.0, 80.0, n - q)
    D[q:, q:] = np.diag(mu)
    X = np.eye(n) + 0.2 * rng.standard_normal((n, n))
    A = X @ D @ np.linalg.inv(X)
    pert = 1.0 + 1e-9 * rng.standard_normal((n, n))
    S1 = X * pert                                      # the modes are real here
    Sinv1 = np.linalg.inv(S1)
    before = _offdiag_residual(A, S1, Sinv1, q)
    r = refine_block_diagonal(A, mu.astype(complex), S1[:, q:].astype(complex),
                              Sinv1[q:].astype(complex), D[:q, :q].copy(), S1[:, :q],
                              Sinv1[:q])
    assert r.applied
    S2 = np.hstack([r.Sr, r.V])
    Sinv2 = np.vstack([r.Sinv_r, r.W])
    after = _offdiag_residual(A, S2, Sinv2, q)
    assert after < 1e-3 * before
    assert r.T11.dtype == float and r.Sr.dtype == float


def test_skipped_without_extended_precision_or_above_the_work_limit(monkeypatch):
    """Where the refinement cannot help (no wider longdouble) or would cost too much, the
    basis comes back unchanged with the reason."""
    rng = np.random.default_rng(13)
    A = _random_matrix(rng, 8)
    lam, V = np.linalg.eig(A)
    W = np.linalg.inv(V)
    monkeypatch.setattr(br, "EXTENDED_PRECISION", False)
    r = refine_block_diagonal(A, lam, V, W)
    assert not r.applied and r.V is V and "longdouble" in r.reason
    monkeypatch.setattr(br, "EXTENDED_PRECISION", True)
    monkeypatch.setattr(br, "MAX_WORK", 10.0)
    r = refine_block_diagonal(A, lam, V, W)
    assert not r.applied and r.W is W and "work" in r.reason


@needs_extended
def test_sparse_and_dense_residual_products_agree():
    """The extended product over A's nonzeros equals the dense extended product (same
    products, sums in another order: within a few longdouble roundings, 1e-17 relative)."""
    rng = np.random.default_rng(14)
    n = 40
    A = rng.standard_normal((n, n)) * (rng.random((n, n)) < 0.1)
    S = rng.standard_normal((n, 7)) + 1j * rng.standard_normal((n, 7))
    sparse = br.extended_product(A, S)
    dense = A.astype(np.longdouble) @ S.real.astype(np.longdouble)
    scale = np.abs(A) @ np.abs(S)
    assert np.all(np.abs(sparse.real - dense) <= 1e-17 * scale + 1e-300)
