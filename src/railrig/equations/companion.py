"""Eigenvalues with left and right eigenvectors of a state matrix; for the plain second-order
companion form the left vectors follow from the right ones.

The state matrix of :func:`railrig.equations.statespace.state_space` (no sections that add
states) is the companion form of the second-order equations ``M q'' + C q' + K q = …`` in the
state ``x = [q; q']``::

    A = [[0, I], [−M⁻¹K, −M⁻¹C]]

(M mass, C damping, K stiffness, in independent coordinates).  A right eigenvector is
``x = [φ; λφ]`` with ``(λ²M + λC + K) φ = 0``.  A row vector ``yᵀ = [y₁ᵀ, y₂ᵀ]`` with
``yᵀ A = λ yᵀ`` satisfies ``−y₂ᵀ M⁻¹K = λ y₁ᵀ`` and ``y₁ᵀ − y₂ᵀ M⁻¹C = λ y₂ᵀ``; with
``y₂ = Mᵀψ`` the second gives ``y₁ = (λM + C)ᵀ ψ`` and the first ``ψᵀ (λ²M + λC + K) = 0``:
ψ is a left eigenvector of the quadratic problem.  When M, C and K are symmetric the quadratic
problem is its own transpose and ψ = φ, so::

    y = [(λM + C) φ ; M φ],     yᵀ A = λ yᵀ

(Tisseur & Meerbergen, The quadratic eigenvalue problem, SIAM Review 43 (2001) 235–286, §3: for
a symmetric quadratic problem the left and right eigenvectors coincide, and the left
eigenvectors of a linearisation are built from those of the quadratic problem).  The
biorthogonality ``yᵀ x = φᵀ (2λM + C) φ`` is the derivative of ``φᵀ (λ²M + λC + K) φ`` with
respect to λ, which vanishes only at a defective eigenvalue.  In matrix form ``y = G x`` with
the symmetriser ``G = [[C, M], [M, 0]]`` of the companion form (``G A`` is symmetric).
LAPACK's left vectors ``u`` (``uᴴ A = λ uᴴ``) are ``u = ȳ``, and for the balanced matrix
``A_b = S⁻¹ A S`` (S diagonal) the vectors are ``x_b = S⁻¹ x`` and ``u_b = S u``.

Computing the left vectors so, instead of by LAPACK geev, leaves geev the right vectors only
(CPU time measured 0.69 s against 0.78 s with both sets at 1 080 states, at load ~4); the
derivation is one real sparse product with M and C each and O(n²) scalings (~0.03 s).
``railrig.analysis.modal.modal_analysis`` uses it, and so does the modal frequency response by
default (see ``railrig.analysis.frequency.DERIVE_LEFT_VECTORS``).  It is taken only when the
state matrix is, to rounding, the companion form of symmetric M, C, K (:func:`companion_form`):
otherwise — actuator or other first-order states, speed-dependent creep forces or gyroscopic
terms (non-symmetric C, K), a matrix not built from the model's mechanics — geev computes both
sets.

Accuracy: the derived vectors are exact left vectors of the companion matrix of the model's
(symmetrised) M, C, K, which differs from the computed ``A`` only by the rounding of the
Cholesky solves ``M⁻¹K``, ``M⁻¹C`` (a perturbation of the order of geev's own backward error),
and they inherit the errors of the computed right vectors: with the products taken as in
:meth:`CompanionForm.left_vectors` their residual ``yᵀA − λyᵀ`` is ``[(C r₁ − M r₂)ᵀ, (M
r₁)ᵀ]`` for the right residual ``[r₁; r₂]``, i.e. the right residual times the symmetriser.  In
the balanced coordinates that can be larger than geev's left residual by the spread of ``S G
S`` (measured up to ~300× on the coach, whose mass matrix mixes tonnes and kg m²; the same
size as geev's on the random-coupled bodies).  Where this matters — the biorthogonality of
left and right vectors of nearly repeated eigenvalues — the modal route checks ``Uᴴ V`` and
inverts the coupled clusters (:mod:`railrig.analysis.frequency`), so ``V⁻¹ V = I`` holds to
rounding whichever left vectors it is given.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg  # noqa: F401  (sp.linalg.norm)

from .sparsity import sparse_copy
from .statespace import StateSpace

__all__ = ["CompanionForm", "companion_form", "eig_left_right", "eig_packed", "expand_packed"]

_EPS = np.finfo(float).eps


@dataclass(frozen=True, eq=False)
class CompanionForm:
    """The symmetric mass and damping matrices (scipy.sparse CSR, n × n over the independent
    coordinates) of a state matrix that is their companion form (see the module), and the
    balancing ``scale`` (the diagonal of S, length 2n) of the matrix whose vectors are given
    to :meth:`left_vectors` (``S⁻¹ A S``; ones for ``A`` itself)."""

    mass: sp.csr_matrix
    damping: sp.csr_matrix
    scale: np.ndarray

    @property
    def n(self) -> int:
        """Number of independent coordinates (half the states)."""
        return self.mass.shape[0]

    def with_scale(self, scale: np.ndarray) -> CompanionForm:
        """The same form for the vectors of ``S⁻¹ A S`` with ``S = diag(scale)``."""
        return CompanionForm(self.mass, self.damping, np.asarray(scale, dtype=float))

    def part(self, states: np.ndarray) -> CompanionForm | None:
        """The form of the diagonal block of ``A`` on the sorted state indices ``states`` (an
        independent part, :mod:`railrig.equations.decoupling`), or ``None`` when that block is
        not the companion form of the restricted M and C.

        The block is the companion form of ``M_pp``, ``C_pp`` (and ``K_pp``) when the part
        holds the position and the velocity state of each of its coordinates ``p`` (positions
        first, in the same order) and neither M nor C has an entry between ``p`` and the other
        coordinates: then ``K = −M A₂₁`` has none either (A has none between the parts), and
        ``A_pp = [[0, I], [−M_pp⁻¹K_pp, −M_pp⁻¹C_pp]]`` because the inverse of a
        block-diagonal M is block diagonal."""
        n = self.n
        idx = np.asarray(states, dtype=int)
        dofs = idx[idx < n]
        if not np.array_equal(idx[idx >= n] - n, dofs) or not len(dofs):
            return None
        rest = np.setdiff1d(np.arange(n), dofs)
        for X in (self.mass, self.damping):
            if len(rest) and X[dofs][:, rest].nnz:
                return None
        return CompanionForm(self.mass[dofs][:, dofs].tocsr(), self.damping[dofs][:, dofs].tocsr(),
                             self.scale[idx])

    def left_vectors(self, wi: np.ndarray, vr: np.ndarray) -> np.ndarray:
        """Unit-norm left eigenvectors of ``A_b = S⁻¹ A S`` (``u_kᴴ A_b = λ_k u_kᴴ``) in
        LAPACK geev's real packing (as its ``VL``), from its packed right vectors ``vr``
        (2n, 2n) and the imaginary parts ``wi`` of the eigenvalues.

        With ``S x_b = [v₁; v₂]`` (``v₂ = λ v₁`` for exact eigenvectors) the left vectors are
        ``u_b = S conj([M v₂ + C v₁ ; M v₁])``, i.e. ``y = [(λM + C) φ ; M φ]`` with each
        product taken from the half of the computed vector it multiplies: then the left
        residual is ``yᵀA − λyᵀ = [(C r₁ − M r₂)ᵀ, (M r₁)ᵀ]`` for the right residual ``A x − λ
        x = [r₁; r₂]`` (up to the rounding of ``M⁻¹K``, ``M⁻¹C`` in A) — no factor λ or K
        (reading φ from one half alone and multiplying by λ made residuals up to 10⁴ times
        geev's own on the coach).  The map is real and linear, so it acts on the packed real
        and imaginary parts alike (one real product per matrix for all 2n columns); the
        conjugate flips the sign of the imaginary column of every pair.  Each vector is
        normalised to unit 2-norm (a pair's two columns together)."""
        n, s = self.n, self.scale
        V1 = np.multiply(vr[:n], s[:n, None], order="C")
        V2 = np.multiply(vr[n:], s[n:, None], order="C")
        Y = np.empty((2 * n, vr.shape[1]), order="F")    # LAPACK's layout, as geev's VL
        Y[n:] = self.mass @ V1
        Y[:n] = self.mass @ V2
        Y[:n] += self.damping @ V1
        Y *= s[:, None]
        pairs = np.flatnonzero(wi > 0)
        Y[:, pairs + 1] *= -1.0              # u = ȳ: Im u = −Im y
        norm2 = np.einsum("ik,ik->k", Y, Y)
        if len(pairs):
            norm2[pairs] += norm2[pairs + 1]
            norm2[pairs + 1] = norm2[pairs]
        norm = np.sqrt(norm2)
        norm[~(norm > 0)] = 1.0
        Y /= norm[None, :]
        return Y


def _symmetric(X) -> np.ndarray | sp.csr_matrix | None:
    """The symmetric part of X (dense, or scipy.sparse: then CSR) when X is symmetric to
    rounding (``‖X − Xᵀ‖_F ≤ (3n + 1) eps ‖X‖_F``, the size of the rounding of the products
    that assemble it in independent coordinates), else ``None``."""
    n = X.shape[0]
    if sp.issparse(X):
        X = sp.csr_matrix(X, dtype=float)
        if sp.linalg.norm(X - X.T) > (3 * n + 1) * _EPS * sp.linalg.norm(X):
            return None
        return ((X + X.T) * 0.5).tocsr()
    X = np.asarray(X, dtype=float)
    if np.linalg.norm(X - X.T) > (3 * n + 1) * _EPS * np.linalg.norm(X):
        return None
    return 0.5 * (X + X.T)


def _norm(X) -> float:
    """Frobenius norm of a dense or scipy.sparse matrix."""
    return float(sp.linalg.norm(X)) if sp.issparse(X) else float(np.linalg.norm(X))


def companion_form(system: StateSpace, sparse_a: sp.csr_matrix | None = None
                   ) -> CompanionForm | None:
    """The :class:`CompanionForm` of ``system.A`` when it is the plain companion form of the
    model's symmetric mass, damping and stiffness matrices, else ``None``.

    Checked: the system carries its mechanics (a state space from a model), its states are the
    n positions then the n velocities (no added first-order states), ``A[:n, :n] = 0`` and
    ``A[:n, n:] = I`` exactly, M, C, K symmetric to rounding, and the lower blocks are
    ``−M⁻¹K`` and ``−M⁻¹C`` to the backward error of the Cholesky solves that formed them:
    ``‖M A₂₁ + K‖_F ≤ (3n + 1) eps ‖M‖_F ‖A₂₁‖_F`` (and the same for C; Higham, Accuracy and
    Stability of Numerical Algorithms, 2nd ed., SIAM 2002, Thm. 10.4, normwise).  Any other
    matrix — the state space of a stand with hydraulic actuators, a vehicle at speed with its
    creep forces, a matrix edited after assembly — fails one of these.

    ``sparse_a`` is a CSR copy of ``system.A`` (:func:`railrig.equations.sparsity.sparse_copy`)
    when the caller has one; for a sparse ``A`` (the usual case) the checks run over the
    non-zeros (11 → 3 ms on the 1 020-state train), with the same tests.
    """
    mech = system.mechanics
    if mech is None:
        return None
    n = len(mech.position_states)
    if (system.A.shape != (2 * n, 2 * n) or n == 0
            or not np.array_equal(mech.position_states, np.arange(n))
            or not np.array_equal(mech.velocity_states, np.arange(n, 2 * n))):
        return None
    S = sparse_copy(system.A) if sparse_a is None else sparse_a
    if S is None:
        A = np.asarray(system.A)
        if np.any(A[:n, :n]) or not np.array_equal(A[:n, n:], np.eye(n)):
            return None
        lower = (A[n:, :n], A[n:, n:])
    else:
        # rows 0 … n − 1 of [0, I]: one stored entry each, 1 in column n + i (a CSR copy
        # keeps no explicit zeros)
        if not (np.array_equal(np.diff(S.indptr[:n + 1]), np.ones(n, dtype=int))
                and np.array_equal(S.indices[:n], np.arange(n, 2 * n))
                and np.all(S.data[:n] == 1.0)):
            return None
        bottom = S[n:]
        lower = (bottom[:, :n], bottom[:, n:])
    red = mech.matrices.reduced
    if red.mass.shape != (n, n):
        return None
    mats = [_symmetric(sparse_copy(X, density=1.0) if S is not None else X)
            for X in (red.mass, red.damping, red.stiffness)]
    if any(X is None for X in mats):
        return None
    M, C, K = mats
    Ms = sp.csr_matrix(M)
    bound = (3 * n + 1) * _EPS * _norm(M)
    for block, X in zip(lower, (K, C), strict=True):
        if _norm(Ms @ block + X) > bound * _norm(block):
            return None
    return CompanionForm(Ms, sp.csr_matrix(C), np.ones(2 * n))


def eig_packed(A: np.ndarray, companion: CompanionForm | None = None):
    """Eigenvalues with unit-norm left and right eigenvectors of a real matrix in LAPACK
    geev's real packing, ``(wr, wi, vl, vr)``: for a conjugate pair ``λ, λ̄`` (``wi > 0`` in
    column k, its conjugate in column k + 1) the columns k and k + 1 hold the real and
    imaginary parts of the vector of λ, the vector of λ̄ being its conjugate; a real
    eigenvalue's column holds its real vector.  ``None`` when LAPACK fails or returns
    non-finite values.  geev is called directly, with its optimal workspace; with
    ``companion`` (the :class:`CompanionForm` of ``A``) it computes the right vectors only and
    the left ones are derived from them (see the module)."""
    A = np.asarray(A, dtype=float)
    geev, geev_lwork = sla.get_lapack_funcs(("geev", "geev_lwork"), (A,))
    want_left = companion is None
    # the optimal workspace (blocked Hessenberg reduction): the wrapper's default of 4n runs
    # the unblocked code, measured 1.5–2× slower at 1 080 states
    work, info = geev_lwork(A.shape[0], compute_vl=int(want_left), compute_vr=1)
    if info != 0:
        return None
    wr, wi, vl, vr, info = geev(A, compute_vl=int(want_left), compute_vr=1, lwork=int(work))
    if info != 0 or not np.all(np.isfinite(vr)):
        return None
    if not want_left:
        vl = companion.left_vectors(wi, vr)
    if not np.all(np.isfinite(vl)):
        return None
    return wr, wi, vl, vr


def expand_packed(wi: np.ndarray, packed: np.ndarray) -> np.ndarray:
    """The complex eigenvectors (columns) from LAPACK's real packing (see :func:`eig_packed`)
    and the imaginary parts ``wi`` of the eigenvalues."""
    pairs = np.flatnonzero(wi > 0)       # first column of each pair: v = re + i·im, then v̄
    full = packed.astype(complex)        # the order LAPACK (or the derivation) gave it
    if len(pairs):
        full[:, pairs] = packed[:, pairs] + 1j * packed[:, pairs + 1]
        full[:, pairs + 1] = full[:, pairs].conj()
    return full


def eig_left_right(A: np.ndarray, companion: CompanionForm | None = None):
    """Eigenvalues with unit-norm left and right eigenvectors of a real matrix, ``(lam, U,
    V)`` with ``A V = V diag(lam)`` and ``Uᴴ A = diag(lam) Uᴴ`` (:func:`eig_packed`, the
    real-packed vectors of a conjugate pair expanded to complex columns), or ``(None, None,
    None)`` when LAPACK fails or returns non-finite values.

    With ``companion`` (the :class:`CompanionForm` of ``A``, its ``scale`` the balancing that
    made ``A`` from the model's state matrix) geev computes the right vectors only, and the
    left ones are derived from them (see the module) in LAPACK's packing, the real and
    imaginary parts of one member of every conjugate pair (the other is its conjugate)."""
    packed = eig_packed(A, companion)
    if packed is None:
        return None, None, None
    wr, wi, vl, vr = packed
    return wr + 1j * wi, expand_packed(wi, vl), expand_packed(wi, vr)
