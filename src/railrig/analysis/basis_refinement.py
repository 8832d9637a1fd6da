"""One step of residual refinement of a block-diagonalising basis ``A = S diag(T11, Λ) S⁻¹``.

Why
---
A backward-stable eigensolver returns ``V``, ``Λ`` and ``W ≈ V⁻¹`` whose decomposition
reproduces ``A`` only to ``ε ‖A‖`` in norm; in the entries where ``A`` is small or zero the
reconstruction ``V Λ W`` is off by far more than the rounding of its own factors
(``ε |V| |Λ| |W|``: measured 1 300 times more on the servo-hydraulic coach stand).  A modal
time response simulates that reconstructed matrix exactly, so a small output that depends on
such entries (the longitudinal floor acceleration of the hydraulic stand, 1/300 of the largest
acceleration) carries a relative error of ~1e-9 that no arithmetic in the recursion removes.

The step
--------
With ``D = diag(T11, Λ)`` the block-diagonal form and the residual computed in extended
precision (``numpy.longdouble``: a 64-bit significand on x86-64)::

    R = A S − S D,      E = S⁻¹ R                 (E = 0 for an exact basis)

the first-order correction ``S' = S (I + F)`` makes ``S'⁻¹ A S'`` block diagonal up to
``O(|F| |E|)`` when ``D F − F D = −E`` off the diagonal blocks (the first-order perturbation
of an eigenbasis; Golub & Van Loan, *Matrix Computations*, 4th ed., 2013, §7.2.4;
iterative improvement of computed eigenpairs with residuals in higher precision: Dongarra,
Moler & Wilkinson, SIAM J. Numer. Anal. 20 (1983) 23–45):

* two diagonal modes i ≠ j: ``F_ij = E_ij / (λ_j − λ_i)``;
* block rows r and mode j: ``(T11 − λ_j I) F_rj = −E_rj``; mode i and block columns:
  ``F_ir (λ_i I − T11) = −E_ir``;
* the diagonal: ``λ_i ← λ_i + E_ii`` and ``T11 ← T11 + E_rr``.

Where a correction would exceed ``limit`` (nearly repeated eigenvalues: ``|E_ij|`` not small
next to ``|λ_j − λ_i|``, where the first-order formula does not hold) it is left out and that
pair keeps its coupling (as without refinement).  The inverse follows as
``W' = (I − F) S⁻¹`` and one Newton step for the inverse, ``W'' = W' + (I − W' S') W'``
(Schulz, ZAMM 13 (1933) 57–59).  Only ``A S`` needs the extended precision (its products are
the ones that cancel); its cost is ``nnz(A) · n`` extended multiply-adds, skipped above
``MAX_WORK``, and skipped where ``numpy.longdouble`` is no wider than float64.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["RefinedBasis", "refine_block_diagonal", "extended_product", "EXTENDED_PRECISION",
           "MAX_WORK"]

#: Whether numpy.longdouble carries more digits than float64 (x86-64 Linux: 64-bit significand)
EXTENDED_PRECISION = bool(np.finfo(np.longdouble).eps < np.finfo(np.float64).eps)
#: Largest ``nnz(A) · n`` (extended multiply-adds of the residual) refined; 3e7 is about
#: 0.3 s of numpy's extended-precision loops on the development machine (128 states, dense:
#: 0.012–0.05 s measured)
MAX_WORK = 3.0e7


@dataclass(frozen=True, eq=False)
class RefinedBasis:
    """The basis after the step (or the one given, with ``applied`` False and the reason).

    ``lam`` (k,), ``V`` (n, k), ``W`` (k, n) of the diagonal part; ``T11`` (q, q), ``Sr``
    (n, q), ``Sinv_r`` (q, n) of the split-off block (``None`` without one); ``left_coupled``
    counts the ordered pairs of diagonal modes whose correction was left out."""

    lam: np.ndarray
    V: np.ndarray
    W: np.ndarray
    T11: np.ndarray | None
    Sr: np.ndarray | None
    Sinv_r: np.ndarray | None
    applied: bool
    left_coupled: int
    reason: str


def extended_product(A: np.ndarray, S: np.ndarray) -> np.ndarray:
    """``A S`` for real A (n, n) and complex S (n, k), products and sums in numpy.longdouble;
    the dense product where A is dense, else only A's nonzeros (row segments summed)."""
    ld = np.longdouble
    Sre, Sim = S.real.astype(ld), S.imag.astype(ld)
    n = A.shape[0]
    rows, cols = np.nonzero(A)
    out = np.zeros(S.shape, dtype=np.clongdouble)
    if len(rows) > 0.3 * n * n:
        Al = A.astype(ld)
        out.real, out.imag = Al @ Sre, Al @ Sim
        return out
    vals = A[rows, cols].astype(ld)
    step = max(1, (1 << 20) // max(1, S.shape[1]))     # temporaries of ~16 MB per part
    for a in range(0, len(rows), step):
        r, c, v = rows[a:a + step], cols[a:a + step], vals[a:a + step][:, None]
        starts = np.flatnonzero(np.r_[True, r[1:] != r[:-1]])
        out.real[r[starts]] += np.add.reduceat(v * Sre[c], starts, axis=0)
        out.imag[r[starts]] += np.add.reduceat(v * Sim[c], starts, axis=0)
    return out


def refine_block_diagonal(A: np.ndarray, lam: np.ndarray, V: np.ndarray, W: np.ndarray,
                          T11: np.ndarray | None = None, Sr: np.ndarray | None = None,
                          Sinv_r: np.ndarray | None = None,
                          limit: float = 1.0e-3) -> RefinedBasis:
    """One refinement step of ``A = [Sr V] diag(T11, Λ) [Sinv_r; W]`` (see the module).

    Parameters
    ----------
    A : ndarray, shape (n, n)
        Real matrix (a balanced state matrix, 1/s).
    lam, V, W : ndarray
        Eigenvalues (k,), right vectors (n, k) and the rows of the inverse (k, n) of the
        diagonal part.
    T11, Sr, Sinv_r : ndarray, optional
        The real split-off block (q, q) and its right (n, q) and left (q, n) bases.
    limit : float
        Largest correction ``|F_ij|`` taken (the first-order formula's validity).

    Returns
    -------
    RefinedBasis

    Examples
    --------
    >>> import numpy as np
    >>> from railrig.analysis.basis_refinement import refine_block_diagonal
    >>> A = np.array([[0.0, 1.0], [-4.0e4, -2.0]])
    >>> lam, V = np.linalg.eig(A)
    >>> r = refine_block_diagonal(A, lam, V, np.linalg.inv(V))
    >>> bool(np.allclose(r.V @ np.diag(r.lam) @ r.W, A, rtol=0, atol=1e-10))
    True
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    q = 0 if T11 is None else T11.shape[0]
    given = RefinedBasis(lam, V, W, T11, Sr, Sinv_r, False, 0, "")
    if not EXTENDED_PRECISION:
        return RefinedBasis(**{**given.__dict__, "reason": "numpy.longdouble is float64 here"})
    work = float(np.count_nonzero(A)) * n
    if work > MAX_WORK:
        return RefinedBasis(**{**given.__dict__,
                               "reason": f"residual work {work:.1e} > {MAX_WORK:.0e}"})
    if V.shape[1] + q != n:
        return RefinedBasis(**{**given.__dict__, "reason": "basis is not square"})
    S = np.hstack([Sr.astype(complex), V]) if q else V.astype(complex)
    Sinv = np.vstack([Sinv_r.astype(complex), W]) if q else W.astype(complex)
    cl = np.clongdouble
    SD = np.empty((n, n), dtype=cl)
    if q:
        SD[:, :q] = Sr.astype(np.longdouble) @ T11.astype(np.longdouble)
    SD[:, q:] = V.astype(cl) * lam.astype(cl)[None, :]
    R = (extended_product(A, S) - SD).astype(complex)
    E = Sinv @ R
    F = np.zeros((n, n), dtype=complex)
    Edd = E[q:, q:]
    gap = lam[None, :] - lam[:, None]                    # λ_j − λ_i at (i, j)
    ok = np.abs(Edd) <= limit * np.abs(gap)
    np.fill_diagonal(ok, False)
    F[q:, q:] = np.where(ok, Edd / np.where(ok, gap, 1.0), 0.0)
    left = int(np.count_nonzero(~ok)) - len(lam)
    if q:
        I = np.eye(q)
        for j in range(len(lam)):
            col = -np.linalg.solve(T11 - lam[j] * I, E[:q, q + j])
            row = -np.linalg.solve((lam[j] * I - T11).T, E[q + j, :q])
            if np.abs(col).max() <= limit and np.abs(row).max() <= limit:
                F[:q, q + j], F[q + j, :q] = col, row
    if not np.all(np.isfinite(F)):
        return RefinedBasis(**{**given.__dict__, "reason": "non-finite correction"})
    lam2 = lam + np.diag(Edd)
    real = lam.imag == 0
    lam2[real] = lam2[real].real
    if np.any(np.sign(lam2.imag) != np.sign(lam.imag)):
        return RefinedBasis(**{**given.__dict__, "reason": "a correction moved an eigenvalue "
                                                           "across the real axis"})
    S2 = S + S @ F
    Sinv2 = Sinv - F @ Sinv
    Sinv2 = Sinv2 + (np.eye(n) - Sinv2 @ S2) @ Sinv2
    before = np.abs(Sinv @ S - np.eye(n)).max()
    after = np.abs(Sinv2 @ S2 - np.eye(n)).max()
    if not (np.isfinite(after) and after <= max(before, 1e-12)):
        return RefinedBasis(**{**given.__dict__, "reason": f"inverse residual {after:.1e} "
                                                           f"after, {before:.1e} before"})
    V2, W2 = S2[:, q:], Sinv2[q:]
    V2[:, real] = V2[:, real].real
    W2[real] = W2[real].real
    if q:
        return RefinedBasis(lam2, V2, W2, T11 + E[:q, :q].real, S2[:, :q].real,
                            Sinv2[:q].real, True, left, "")
    return RefinedBasis(lam2, V2, W2, None, None, None, True, left, "")
