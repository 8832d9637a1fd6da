"""Independent references used as test oracles by the tests and by ``benchmarks/``.

``extended_precision_response``
    ``C (sI − A)⁻¹ B`` at one complex frequency by Gaussian elimination with partial pivoting
    in ``numpy.clongdouble`` (64-bit significand on x86-64, 11 more bits than double):
    next to a nearly undamped pole, where every double-precision route (a dense LU solve
    included) is only good to ~1e-9 of the response's peak, this one is good to ~1e-12.

``extended_precision_foh``
    The exact first-order-hold recursion ``x_{k+1} = Φ x_k + Γ0 u_k + Γ1 (u_{k+1} − u_k)``,
    ``y_k = C x_k + D u_k`` evaluated in ``numpy.longdouble`` (64-bit significand on x86-64):
    the Van Loan block exponential ``expm([[A h, B h, 0], [0, 0, I], [0, 0, 0]])`` of the
    balanced realisation (an exact similarity by powers of two) by a 24-term Taylor series
    after scaling to 1-norm ≤ 1/4 and squaring back (Moler & Van Loan, SIAM Review 45 (2003)
    3–49, scaling and squaring).  Neither an eigendecomposition nor scipy's ``expm`` is used,
    so it is independent of railrig's modal route and of the peers.
"""

from __future__ import annotations

import numpy as np

from railrig.analysis.numerics import balanced


def extended_precision_foh(sys_, U: np.ndarray, h: float) -> np.ndarray:
    """Outputs (steps, p) of the exact FOH recursion in extended precision (see the module)."""
    ld = np.longdouble
    bal = balanced(sys_)
    n, m = bal.B.shape
    blk = np.zeros((n + 2 * m, n + 2 * m), dtype=ld)
    blk[:n, :n] = bal.A.astype(ld) * ld(h)
    blk[:n, n:n + m] = bal.B.astype(ld) * ld(h)
    blk[n:n + m, n + m:] = np.eye(m, dtype=ld)
    squarings = max(0, int(np.ceil(np.log2(float(np.abs(blk).sum(axis=0).max()) / 0.25))))
    X = blk / ld(2.0) ** squarings
    E = np.eye(n + 2 * m, dtype=ld)
    term = E.copy()
    for k in range(1, 25):          # remainder ≤ (1/4)^25 / 25! ≈ 1e-40: far below 1e-19
        term = term @ X / ld(k)
        E = E + term
    for _ in range(squarings):
        E = E @ E
    Phi, G0, G1 = E[:n, :n], E[:n, n:n + m], E[:n, n + m:]
    U = np.asarray(U).astype(ld)
    C, D = bal.C.astype(ld), bal.D.astype(ld)
    x = np.zeros(n, dtype=ld)
    Y = np.empty((len(U), C.shape[0]), dtype=ld)
    for k in range(len(U)):
        Y[k] = C @ x + D @ U[k]
        if k + 1 < len(U):
            x = Phi @ x + G0 @ U[k] + G1 @ (U[k + 1] - U[k])
    return Y.astype(float)


def extended_precision_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, s: complex
                                ) -> np.ndarray:
    """``C (sI − A)⁻¹ B`` (p, m) in extended precision (see the module), returned as complex."""
    ld = np.clongdouble
    n = A.shape[0]
    M = -np.asarray(A).astype(ld)
    M[np.diag_indices(n)] += ld(complex(s))
    X = np.asarray(B).astype(ld).copy()
    for j in range(n):                          # elimination with partial pivoting
        p = j + int(np.argmax(np.abs(M[j:, j])))
        if p != j:
            M[[j, p]] = M[[p, j]]
            X[[j, p]] = X[[p, j]]
        f = M[j + 1:, j] / M[j, j]
        M[j + 1:, j:] -= f[:, None] * M[j, j:][None, :]
        X[j + 1:] -= f[:, None] * X[j][None, :]
    for j in range(n - 1, -1, -1):              # back substitution
        X[j] = (X[j] - M[j, j + 1:] @ X[j + 1:]) / M[j, j]
    return (np.asarray(C).astype(ld) @ X).astype(complex)
