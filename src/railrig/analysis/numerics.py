"""Linear-algebra helpers shared by the analyses: balancing, Schur eigenvalues, BLAS threads.

Balancing
---------
A diagonal similarity ``A_b = S⁻¹ A S`` with ``S`` a diagonal of powers of two (LAPACK
``gebal`` without permutation, Parlett & Reinsch 1969) makes the row and column norms of ``A``
nearly equal; powers of two make the scaling exact in floating point, so eigenvalues, transfer
functions and time responses of the balanced system ``(S⁻¹ A S, S⁻¹ B, C S, D)`` are those of
the original one.  Mechanical state matrices mix translations and rotations, contact stiffnesses
of 1e9 N/m and masses of tonnes, and servo-hydraulic actuators reach ``|A| ~ 1e12``; unbalanced,
the Schur route of the frequency response loses about six digits on the coach.

LAPACK ``gebal`` (3.5 and later, job ``'S'``) sweeps ``i = 1 … n`` until a whole sweep changes
nothing: with ``c`` and ``r`` the 2-norms of column and row ``i`` of the current matrix (the
diagonal included) it finds the power of two ``f`` with ``c f`` and ``r / f`` closest (the
loops ``c < r/2: f ← 2f`` and ``c/2 ≥ r: f ← f/2``, guarded against over- and underflow with the
column's and the row's largest moduli), and scales row ``i`` by ``1/f`` and column ``i`` by ``f``
only when ``c f + r / f < 0.95 (c + r)`` (Parlett & Reinsch 1969; LAPACK ``dgebal.f``).  Each
step uses the scaling of the steps before it (Gauss–Seidel order), and every scaling is exact,
so the current matrix is ``A_ji s_i / s_j`` entry by entry.  gebal reads every row with a stride
of ``n`` (column-major storage) three times a sweep: at 3 000 states (72 MB) that is 0.7 s of
the frequency response on one thread.  State matrices of vehicles are sparse (2 % non-zeros at
3 000 states), so for large sparse ``A`` :func:`balancing_scale` runs the same sweeps over the
non-zeros of each row and column (CSR and CSC copies) with the norms taken from the unscaled
entries and the current scale, the same decisions in the same order: the same scale as gebal
whenever no norm falls within rounding of a decision threshold (measured: identical on the
1 020-, 1 080- and 3 000-state benchmark models; 0.75 → 0.16 s at 3 000 states, while at about
1 000 states gebal's 12–23 ms beat the sparse sweeps' 30–49 ms of Python per-row work).

Schur eigenvalues
-----------------
A real Schur form ``A = Z T Zᵀ`` has ``T`` quasi-triangular: 1×1 diagonal blocks (real
eigenvalues) and 2×2 blocks ``[[a, b], [c, d]]`` whose eigenvalues are
``(a + d)/2 ± √(((a − d)/2)² + b c)`` (Golub & Van Loan, *Matrix Computations*, 4th ed., 2013,
§7.4.1).

BLAS threads
------------
Most railrig kernels are many small products (tens of states), for which threaded BLAS only
waits for its threads on a shared, loaded machine (a 502-state structure analysis measured 18 s
threaded against 2.7 s on one thread; the time-response chunks 1.5–2× faster on one thread).
:func:`one_thread` limits the thread pools for the duration of a ``with`` block.
"""

from __future__ import annotations

import contextlib
import math

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from ..equations.statespace import StateSpace
from ..errors import AnalysisError

__all__ = ["balancing_scale", "balanced", "schur_eigenvalues", "one_thread"]


#: Smallest state count for which :func:`balancing_scale` runs the sweeps over the non-zeros
#: (with at most ``_SPARSE_BALANCE_DENSITY`` of the entries non-zero): gebal took 12–23 ms at
#: 1 020–1 080 states against 30–49 ms of the sparse sweeps (about 10 µs of Python per row and
#: sweep), 0.75 s at 3 000 states against 0.16 s, one BLAS thread (see the module)
_SPARSE_BALANCE_STATES = 2000
_SPARSE_BALANCE_DENSITY = 0.1
#: Largest moduli between which the plain sum of squares is safe: below 2⁴⁸⁰ a sum of up to
#: 2⁴⁰ squares stays below 2¹⁰⁰⁰ (no overflow); above 2⁻⁵⁰⁰ the largest square is a normal
#: number, and the squares that underflow are below 2⁻⁷⁴ of it (under the sum's rounding)
_SQUARE_SAFE = (2.0 ** -500, 2.0 ** 480)


def balancing_scale(A: np.ndarray, route: str = "auto") -> np.ndarray:
    """The diagonal ``S`` (powers of two) of the balancing similarity ``S⁻¹ A S``.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        A real square matrix with finite entries.
    route : {"auto", "lapack", "sparse"}
        ``"lapack"``: LAPACK gebal (``scipy.linalg.matrix_balance`` without permutation);
        ``"sparse"``: gebal's sweeps over the non-zeros of ``A`` (see the module);
        ``"auto"``: the sparse sweeps at 2 000 states and more with at most 10 % non-zeros.

    Returns
    -------
    ndarray, shape (n,)
        The diagonal of ``S`` (dimensionless powers of two, so the similarity is exact).

    Raises
    ------
    AnalysisError
        When ``route`` is unknown, or (sparse sweeps) ``A`` has non-finite entries.

    Examples
    --------
    >>> import numpy as np
    >>> from railrig.analysis.numerics import balancing_scale
    >>> A = np.array([[1.0, 1e6], [1e-6, 1.0]])
    >>> s = balancing_scale(A)
    >>> bool(np.all(np.log2(s) == np.round(np.log2(s))))
    True
    >>> Ab = A / s[:, None] * s[None, :]
    >>> bool(abs(Ab[0, 1]) < 1e3)
    True
    >>> bool(np.array_equal(balancing_scale(A, route="sparse"), s))
    True
    """
    if route not in ("auto", "lapack", "sparse"):
        raise AnalysisError(f"balancing route '{route}': expected 'auto', 'lapack' or 'sparse'")
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    if n == 0:
        return np.ones(0)
    if route == "auto":
        sparse = (n >= _SPARSE_BALANCE_STATES
                  and np.count_nonzero(A) <= _SPARSE_BALANCE_DENSITY * A.size)
        route = "sparse" if sparse else "lapack"
    if route == "sparse":
        return _sparse_balancing_scale(A)
    _, (scale, _) = sla.matrix_balance(A, permute=False, separate=True)
    return np.asarray(scale, dtype=float)


def _norm(x: np.ndarray, largest: float) -> float:
    """The 2-norm of the non-negative ``x`` whose largest entry is ``largest``."""
    lo, hi = _SQUARE_SAFE
    if lo < largest < hi:
        return math.sqrt(float(np.dot(x, x)))
    if largest == 0.0:
        return 0.0
    y = x / largest
    return largest * math.sqrt(float(np.dot(y, y)))


def _sparse_balancing_scale(A: np.ndarray) -> np.ndarray:
    """LAPACK gebal's scale (job 'S', no permutation) by its sweeps over the non-zeros."""
    if not np.all(np.isfinite(A)):
        raise AnalysisError("balancing: the matrix has non-finite entries")
    n = A.shape[0]
    R = sp.csr_matrix(A)
    K = R.tocsc()
    rows = np.split(np.abs(R.data), R.indptr[1:-1])
    row_cols = np.split(R.indices, R.indptr[1:-1])
    cols = np.split(np.abs(K.data), K.indptr[1:-1])
    col_rows = np.split(K.indices, K.indptr[1:-1])
    # LAPACK's thresholds: sfmin1 = safe minimum / precision (dlamch 'S' / 'P'), radix 2
    sfmin1 = np.finfo(float).tiny / np.finfo(float).eps
    sfmax1 = 1.0 / sfmin1
    sfmin2 = 2.0 * sfmin1
    sfmax2 = 1.0 / sfmin2
    d = np.ones(n)
    changed = True
    while changed:
        changed = False
        for i in range(n):
            if not len(cols[i]) or not len(rows[i]):
                continue            # c = 0 or r = 0: gebal skips the row
            di = float(d[i])
            x = cols[i] / d[col_rows[i]]            # column i of the current matrix, / d_i
            y = rows[i] * d[row_cols[i]]            # row i of the current matrix, · d_i
            ca, ra = float(x.max()), float(y.max())
            c, r = _norm(x, ca) * di, _norm(y, ra) / di
            ca, ra = ca * di, ra / di
            if c == 0.0 or r == 0.0:
                continue
            g, f, total = r / 2.0, 1.0, c + r
            while c < g and max(f, c, ca) < sfmax2 and min(r, g, ra) > sfmin2:
                f, c, ca, r, g, ra = 2.0 * f, 2.0 * c, 2.0 * ca, r / 2.0, g / 2.0, ra / 2.0
            g = c / 2.0
            while g >= r and max(r, ra) < sfmax2 and min(f, c, g, ca) > sfmin2:
                f, c, g, ca, r, ra = f / 2.0, c / 2.0, g / 2.0, ca / 2.0, 2.0 * r, 2.0 * ra
            if c + r >= 0.95 * total:
                continue
            if f < 1.0 and di < 1.0 and f * di <= sfmin1:
                continue
            if f > 1.0 and di > 1.0 and di >= sfmax1 / f:
                continue
            d[i] = di * f
            changed = True
    return d


def balanced(system: StateSpace, scale: np.ndarray | None = None) -> StateSpace:
    """The same system after the balancing similarity ``A_b = S⁻¹ A S`` (see the module).

    ``scale`` is the diagonal of S when already computed (:func:`balancing_scale` of
    ``system.A``).

    ``B_b = S⁻¹ B`` and ``C_b = C S``; ``D``, ``D1``, labels, units, name and metadata are
    unchanged, ``mechanics`` is dropped (the states are scaled).  Transfer functions and
    outputs are exactly those of ``system``.

    Raises
    ------
    AnalysisError
        When ``A`` has non-finite entries.
    """
    if not np.all(np.isfinite(system.A)):
        raise AnalysisError(f"system '{system.name}': A has non-finite entries")
    scale = balancing_scale(system.A) if scale is None else np.asarray(scale, dtype=float)
    A = system.A * (1.0 / scale)[:, None] * scale[None, :]
    return StateSpace(A, system.B / scale[:, None], system.C * scale[None, :], system.D,
                      system.states, system.inputs, system.outputs, system.D1,
                      system.input_units, system.output_units, None, system.name, system.meta)


def schur_eigenvalues(T: np.ndarray) -> np.ndarray:
    """The eigenvalues on the diagonal of a real quasi-triangular (Schur) matrix.

    One per diagonal position, in diagonal order: each 2×2 block gives its conjugate pair on
    its two rows (``+`` root first).

    Parameters
    ----------
    T : ndarray, shape (n, n)
        Real quasi-triangular, as returned by ``scipy.linalg.schur(A, output="real")``.

    Returns
    -------
    ndarray, shape (n,), complex
        Eigenvalues, in the units of ``T`` (1/s for a state matrix).

    Examples
    --------
    >>> import numpy as np
    >>> from railrig.analysis.numerics import schur_eigenvalues
    >>> T = np.array([[-1.0, 2.0, 5.0], [-2.0, -1.0, 1.0], [0.0, 0.0, -3.0]])
    >>> schur_eigenvalues(T)
    array([-1.+2.j, -1.-2.j, -3.+0.j])
    """
    T = np.asarray(T, dtype=float)
    ev = np.diag(T).astype(complex)
    i = np.flatnonzero(np.diag(T, -1) != 0)      # first rows of the 2×2 blocks
    if len(i):
        a, b, c, d = T[i, i], T[i, i + 1], T[i + 1, i], T[i + 1, i + 1]
        mid = 0.5 * (a + d)
        root = np.sqrt((0.25 * (a - d) ** 2 + b * c).astype(complex))
        ev[i], ev[i + 1] = mid + root, mid - root
    return ev


_CONTROLLER: list = []


def one_thread(blas_only: bool = True):
    """A context manager limiting the thread pools to one thread (see the module).

    Parameters
    ----------
    blas_only : bool
        Limit only the BLAS libraries (the default; the libraries are inspected once per
        process, not at every call), or every thread pool threadpoolctl finds, OpenMP included
        (inspected at every call, so libraries loaded later, e.g. by scikit-learn, are seen).

    Returns
    -------
    context manager
        A no-op where threadpoolctl is not installed.

    Examples
    --------
    >>> import numpy as np
    >>> from railrig.analysis.numerics import one_thread
    >>> with one_thread():
    ...     x = np.linalg.solve(np.eye(3), np.ones(3))
    >>> x.tolist()
    [1.0, 1.0, 1.0]
    """
    try:
        from threadpoolctl import ThreadpoolController, threadpool_limits
    except ImportError:  # pragma: no cover - optional
        return contextlib.nullcontext()
    if not blas_only:
        return threadpool_limits(limits=1)
    if not _CONTROLLER:
        _CONTROLLER.append(ThreadpoolController())
    return _CONTROLLER[0].limit(limits=1, user_api="blas")
