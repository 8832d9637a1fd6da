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

import numpy as np
import scipy.linalg as sla

from ..equations.statespace import StateSpace
from ..errors import AnalysisError

__all__ = ["balancing_scale", "balanced", "schur_eigenvalues", "one_thread"]


def balancing_scale(A: np.ndarray) -> np.ndarray:
    """The diagonal ``S`` (powers of two) of the balancing similarity ``S⁻¹ A S``.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        A real square matrix with finite entries.

    Returns
    -------
    ndarray, shape (n,)
        The diagonal of ``S`` (dimensionless powers of two, so the similarity is exact).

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
    """
    A = np.asarray(A, dtype=float)
    if A.shape[0] == 0:
        return np.ones(0)
    _, (scale, _) = sla.matrix_balance(A, permute=False, separate=True)
    return np.asarray(scale, dtype=float)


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
