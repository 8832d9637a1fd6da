"""One definition of a zero eigenvalue, of a rigid-body mode and of stability.

Every analysis that has to decide whether an eigenvalue of the state matrix ``A`` is zero
(modal tables, Gramians, balanced truncation, stationary random response, stability scans,
the structure tests) asks this module, so that the same system gets the same answer
everywhere and on every CPU.  The definitions (restated with their sources in
``docs/theory/zero-eigenvalues.md``):

* **Rigid-body modes** come from the physics, not from the eigenvalues.  In the independent
  coordinates ``p`` (the constraints already eliminated, ``q = N p``) the stiffness is scaled
  by the mass, ``K̃ = L⁻¹ K L⁻ᵀ`` with ``M = L Lᵀ`` (units 1/s² in every coordinate, so
  rotations and translations compare), then to unit diagonal, ``K̂ = S K̃ S`` with
  ``S = diag(K̃)^(−1/2)`` (so that a soft part next to a stiff one is not lost below
  eps × the stiffest).  A singular value ``σ_k(K̂) ≤ 10 n eps σ_max(K̂)`` is a zero (a
  singular value is computed with an absolute error of at most ``p(n) eps ‖K̂‖₂``), and the
  count of such values is the number ``r`` of rigid-body modes.  Of those, the ones that a
  damper alone restrains (``rank(Wᵀ B̂ Z)``, ``Z``/``W`` the right/left null bases of ``K̂``,
  ``B̂`` the damping scaled the same way, same rank rule) have a single zero eigenvalue and a
  real one ``−c/m``; the others have a Jordan pair.  So the expected number of zero eigenvalues is
  ``2 (r − d) + d`` plus the **first-order zero states**: non-mechanical states whose row of
  ``A`` is identically zero (pure integrators of an input).
* **An eigenvalue is zero** when it cannot be told from zero by the accuracy with which it is
  computed: ``|λ_k| ≤ τ_k = 10 n eps ‖A_b‖_F κ_k``.  ``A_b = D⁻¹ A D`` is ``A`` balanced
  exactly (powers of two, LAPACK ``dgebal``, as the QR algorithm sees it), the computed
  eigenvalues are those of ``A_b + E`` with ``‖E‖ ≲ p(n) eps ‖A_b‖`` (backward stability of
  the QR algorithm) and a simple eigenvalue moves by at most ``κ_k ‖E‖`` to first order,
  ``κ_k = ‖x_k‖ ‖y_k‖ / |y_kᴴ x_k|`` its condition number (Wilkinson) in the balanced
  coordinates.  The rule needs no fraction of ``max|λ|``: a spectrum spanning 10⁸ keeps all its
  physical modes.  The Jordan pair of a rigid-body mode is computed as ``±√δ`` with
  ``δ ~ eps ‖A_b‖``, its computed condition is then ``~ 1/√δ`` and ``κ δ ~ |λ|``: the rule
  recognises it without a special case.
* **The consistency check**: the number of eigenvalues found zero must equal the number
  expected from the physics.  When they disagree (an eigenvalue so ill-conditioned that it is
  within rounding of zero, or a rigid-body mode missed by the null-space rule) the ``expected``
  eigenvalues smallest relative to their bound ``|λ_k| / τ_k`` are taken as the zero ones and a
  :class:`SpectrumWarning` says what disagreed (or :class:`~railrig.errors.AnalysisError` with
  ``check="raise"``).  Systems whose non-mechanical states feed back into the mechanics (a
  position-controlled actuator can ground a rigid-body mode) have no physical prediction; the
  backward-error rule alone decides there.
* **Stability**: an eigenvalue that is not zero is *stable* when ``Re λ_k < −τ_k``, *marginal*
  when ``|Re λ_k| ≤ τ_k`` (an undamped oscillation) and *unstable* when ``Re λ_k > τ_k``.  A
  system is asymptotically stable when every eigenvalue is stable; "stable apart from N
  rigid-body modes" when only the zero ones are not.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg as sla

from ..errors import AnalysisError, RailrigWarning
from .statespace import StateSpace

__all__ = ["RigidBodyCount", "Spectrum", "SpectrumWarning", "ZERO_FACTOR", "rigid_body_count",
           "eigenvalue_condition", "zero_tolerance", "zero_eigenvalues", "spectrum",
           "require_asymptotic_stability"]

ZERO_FACTOR = 10.0
"""Safety factor on the backward-error bound ``n eps ‖·‖`` (the realised backward error of the
QR algorithm and of a symmetric eigensolver is a small multiple of ``eps ‖·‖``; ``n`` is the
textbook worst case, the factor 10 the margin on top)."""

_EPS = float(np.finfo(float).eps)


class SpectrumWarning(RailrigWarning):
    """The zero eigenvalues found and the rigid-body modes of the physics disagree."""


@dataclass(frozen=True)
class RigidBodyCount:
    """What the physics says about the zero eigenvalues of a system.

    Attributes
    ----------
    rigid_body_modes : int
        ``r``: dimension of the null space of the mass-scaled stiffness (constraints already
        eliminated).
    damper_restrained : int
        ``d``: of those, the ones a damper restrains (one zero eigenvalue each, not a pair).
    first_order_zero_states : int
        Non-mechanical states whose row of ``A`` is zero (pure integrators).
    expected_zero_eigenvalues : int or None
        ``2 (r − d) + d + first_order_zero_states``; ``None`` when no physical prediction
        exists (no mechanics, or non-mechanical states in feedback with the mechanics).
    """

    rigid_body_modes: int
    damper_restrained: int
    first_order_zero_states: int
    expected_zero_eigenvalues: int | None


def _rank_deficiency(sv: np.ndarray, n: int, reference: float) -> int:
    """Number of singular values at or below the backward-error bound of ``reference``."""
    if sv.size == 0:
        return 0
    tol = ZERO_FACTOR * max(n, 1) * _EPS * reference
    return int(np.sum(sv <= tol))


def rigid_body_count(system: StateSpace) -> RigidBodyCount:
    """Rigid-body modes from the mass-scaled stiffness null space (see the module text).

    Parameters
    ----------
    system : StateSpace

    Returns
    -------
    RigidBodyCount
    """
    n = system.n_states
    mech = system.mechanics
    if mech is None or mech.position_states.size == 0:
        z1 = int(np.sum(~np.any(system.A != 0, axis=1))) if n else 0
        return RigidBodyCount(0, 0, z1, None)
    red = mech.matrices.reduced
    M, B, K = red.mass, red.damping, red.stiffness
    m = M.shape[0]
    L = np.linalg.cholesky(0.5 * (M + M.T))

    def scaled(X):                                     # L⁻¹ X L⁻ᵀ
        return sla.solve_triangular(L, sla.solve_triangular(L, X.T, lower=True,
                                                            check_finite=False).T,
                                    lower=True, check_finite=False)

    Ks = scaled(K)
    # Jacobi scaling (unit diagonal): decoupled or weakly coupled parts of very different
    # stiffness no longer hide each other below eps × the stiffest (a zero diagonal of a
    # positive semi-definite K is a zero row: scale 1)
    dk = np.abs(np.diag(Ks))
    dk = 1.0 / np.sqrt(np.where(dk > 0, dk, 1.0))
    Kh = dk[:, None] * Ks * dk[None, :]
    # the singular values alone first (half the cost of the full SVD); the null bases only
    # when there is a null space
    sk = np.linalg.svd(Kh, compute_uv=False)
    r = _rank_deficiency(sk, m, float(sk[0]) if sk.size else 0.0)
    d = 0
    if r:
        U, sk, Vt = np.linalg.svd(Kh)
        r = _rank_deficiency(sk, m, float(sk[0]) if sk.size else 0.0)
    if r:
        Bh = dk[:, None] * scaled(B) * dk[None, :]
        Z = Vt[m - r:].T            # right null basis of K̂
        W = U[:, m - r:]            # left null basis
        sb = np.linalg.svd(W.T @ Bh @ Z, compute_uv=False)
        bnorm = float(np.linalg.norm(Bh, 2)) if Bh.size else 0.0
        d = r - _rank_deficiency(sb, m, bnorm) if bnorm > 0 else 0
    mech_states = np.concatenate([mech.position_states, mech.velocity_states])
    other = np.setdiff1d(np.arange(n), mech_states)
    z1 = int(np.sum(~np.any(system.A[other] != 0, axis=1))) if other.size else 0
    expected: int | None = 2 * (r - d) + d + z1
    if other.size:
        into_mech = np.any(system.A[np.ix_(mech_states, other)] != 0)
        from_mech = np.any(system.A[np.ix_(other, mech_states)] != 0)
        if into_mech and from_mech:
            expected = None
    return RigidBodyCount(r, d, z1, expected)


def eigenvalue_condition(A: np.ndarray, left: np.ndarray, right: np.ndarray,
                         ) -> tuple[np.ndarray, float]:
    """Wilkinson condition numbers of the eigenvalues in the balanced coordinates.

    Parameters
    ----------
    A : ndarray (n, n)
    left, right : ndarray (n, n)
        Left and right eigenvectors of ``A`` (columns, as ``scipy.linalg.eig`` returns them).

    Returns
    -------
    kappa : ndarray (n,)
        ``‖x_k‖ ‖y_k‖ / |y_kᴴ x_k|`` with ``x = D⁻¹ right``, ``y = D left``; ``inf`` for a
        computed defective eigenvalue (``y_kᴴ x_k = 0``).
    norm : float
        ``‖D⁻¹ A D‖_F`` (1/s).
    """
    if A.size == 0:
        return np.zeros(0), 0.0
    # A_b = T⁻¹ A T with T = P D: column j of T holds s_j in row perm_j.  The balanced vectors
    # are x = T⁻¹ right and y = Tᴴ left, so ‖x_k‖² = Σ_i |right_ik|² / d_i² and ‖y_k‖² =
    # Σ_i |left_ik|² d_i² with d_(perm_j) = s_j, and yᴴ x = leftᴴ right (T cancels): three
    # weighted column sums over the vectors as they are, O(n²), no scaled copies
    Ab, (s, perm) = sla.matrix_balance(A, permute=True, scale=True, separate=True)
    d2 = np.empty(A.shape[0])
    d2[perm] = np.asarray(s, dtype=float) ** 2
    xx = _weighted_square_sums(right, 1.0 / d2)
    yy = _weighted_square_sums(left, d2)
    dots = np.abs(np.einsum("ik,ik->k", left.real, right.real)
                  + np.einsum("ik,ik->k", left.imag, right.imag)
                  + 1j * (np.einsum("ik,ik->k", left.real, right.imag)
                          - np.einsum("ik,ik->k", left.imag, right.real)))
    norms = np.sqrt(xx * yy)
    with np.errstate(divide="ignore", invalid="ignore"):
        kappa = np.where(dots > 0, norms / np.where(dots > 0, dots, 1.0), np.inf)
    return kappa, float(np.linalg.norm(Ab))


def _weighted_square_sums(V: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``Σ_i w_i |V_ik|²`` for every column k of a real or complex V."""
    V = np.asarray(V)
    if np.iscomplexobj(V):
        return (np.einsum("ik,ik,i->k", V.real, V.real, w)
                + np.einsum("ik,ik,i->k", V.imag, V.imag, w))
    return np.einsum("ik,ik,i->k", V, V, w)


def zero_tolerance(A: np.ndarray, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Per eigenvalue, ``τ_k = 10 n eps ‖A_b‖_F κ_k`` (1/s): how far rounding can move it."""
    kappa, norm = eigenvalue_condition(A, left, right)
    return ZERO_FACTOR * max(A.shape[0], 1) * _EPS * norm * kappa


def zero_eigenvalues(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eigenvalues of ``A``, which are zero by the backward-error rule alone, and ``τ``.

    For matrices without a mechanical model behind them (sub-blocks, first-order forms built
    on the fly); :func:`spectrum` adds the physical count and its check.
    """
    A = np.asarray(A, dtype=float)
    lam, vl, vr = sla.eig(A, left=True, right=True)
    tol = zero_tolerance(A, vl, vr)
    return lam, np.abs(lam) <= tol, tol


@dataclass(frozen=True, eq=False)
class Spectrum:
    """Eigenvalues of a system with their rounding bounds and classification.

    Attributes
    ----------
    eigenvalues, left, right : ndarray
        As ``scipy.linalg.eig(A, left=True, right=True)``.
    tolerance : ndarray (n,)
        ``τ_k`` (1/s), see :func:`zero_tolerance`.
    zero : ndarray (n,), bool
        The zero eigenvalues (after the consistency check).
    rigid : RigidBodyCount
    name : str
    """

    eigenvalues: np.ndarray
    left: np.ndarray
    right: np.ndarray
    tolerance: np.ndarray
    zero: np.ndarray
    rigid: RigidBodyCount
    name: str = ""

    @property
    def stable(self) -> np.ndarray:
        """Eigenvalues with ``Re λ < −τ`` (and not zero)."""
        return ~self.zero & (self.eigenvalues.real < -self.tolerance)

    @property
    def unstable(self) -> np.ndarray:
        """Eigenvalues with ``Re λ > τ`` (and not zero)."""
        return ~self.zero & (self.eigenvalues.real > self.tolerance)

    @property
    def marginal(self) -> np.ndarray:
        """Non-zero eigenvalues with ``|Re λ| ≤ τ`` (undamped oscillations)."""
        return ~self.zero & ~self.stable & ~self.unstable

    def nearest(self, z: complex) -> int:
        """Position of the eigenvalue nearest to ``z`` (to classify an eigenvalue that another
        routine, e.g. an ordered Schur form, computed again to rounding)."""
        return int(np.argmin(np.abs(self.eigenvalues - z)))

    @property
    def n_zero(self) -> int:
        return int(self.zero.sum())

    def is_asymptotically_stable(self) -> bool:
        """Every eigenvalue has ``Re λ < −τ`` (no zero, marginal or unstable one)."""
        return bool(np.all(self.stable))

    def is_stable_apart_from_rigid_body(self) -> bool:
        """Every eigenvalue that is not zero has ``Re λ < −τ``."""
        return bool(np.all(self.stable | self.zero))

    def describe(self) -> str:
        """One line: "asymptotically stable", "stable apart from N rigid-body modes", …"""
        nz, nm, nu = self.n_zero, int(self.marginal.sum()), int(self.unstable.sum())
        parts = []
        if nu:
            worst = self.eigenvalues[self.unstable][np.argmax(self.eigenvalues[self.unstable].real)]
            parts.append(f"{nu} unstable eigenvalue(s) (largest Re λ: "
                         f"{worst.real:.4g}{worst.imag:+.4g}j 1/s)")
        if nm:
            parts.append(f"{nm} undamped (marginal) eigenvalue(s)")
        if nz:
            rb = self.rigid.rigid_body_modes
            what = (f"{rb} rigid-body mode(s)" if self.rigid.expected_zero_eigenvalues == nz
                    and rb else "zero-eigenvalue motion")
            parts.append(f"{nz} zero eigenvalue(s) ({what})")
        if not parts:
            return "asymptotically stable"
        if not nu and not nm:
            return f"stable apart from {parts[0]}"
        return "not stable: " + ", ".join(parts)


def spectrum(system: StateSpace, eigen: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
             *, check: Literal["warn", "raise", "ignore"] = "warn") -> Spectrum:
    """Eigenvalues of ``system.A`` classified by the one definition of this module.

    Parameters
    ----------
    system : StateSpace
    eigen : (eigenvalues, left, right), optional
        A previous ``scipy.linalg.eig(A, left=True, right=True)`` of the same ``A``.
    check : {"warn", "raise", "ignore"}
        What to do when the zero eigenvalues found and those expected from the rigid-body
        modes disagree: a :class:`SpectrumWarning`, an :class:`~railrig.errors.AnalysisError`,
        or nothing.  In the first and last case the physics decides which are zero.

    Returns
    -------
    Spectrum
    """
    A = np.asarray(system.A, dtype=float)
    if eigen is None:
        lam, vl, vr = sla.eig(A, left=True, right=True)
    else:
        lam, vl, vr = eigen
    tol = zero_tolerance(A, vl, vr)
    rigid = rigid_body_count(system)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(tol > 0, np.abs(lam) / np.where(tol > 0, tol, 1.0),
                         np.where(lam == 0, 0.0, np.inf))
    zero = ratio <= 1.0
    expected = rigid.expected_zero_eigenvalues
    if expected is not None and int(zero.sum()) != expected and expected <= lam.size:
        found = int(zero.sum())
        order = np.argsort(ratio, kind="stable")
        msg = (f"system '{system.name}': {found} eigenvalue(s) are within rounding of zero "
               f"(|λ| ≤ 10 n eps ‖A‖ κ) but the stiffness null space and the constraints give "
               f"{rigid.rigid_body_modes} rigid-body mode(s) ({rigid.damper_restrained} "
               f"restrained by dampers only) and {rigid.first_order_zero_states} integrator "
               f"state(s), i.e. {expected} zero eigenvalue(s)")
        if found > expected:
            extra = lam[order[expected:found]]
            msg += ("; the smallest relative to their rounding bound are taken as zero, these "
                    "are ill-conditioned and kept as modes: "
                    + ", ".join(f"{z.real:.3g}{z.imag:+.3g}j" for z in extra[:6]))
        else:
            missed = lam[order[found:expected]]
            msg += ("; these are taken as zero although their rounding bound is smaller: "
                    + ", ".join(f"{z.real:.3g}{z.imag:+.3g}j" for z in missed[:6]))
        if check == "raise":
            raise AnalysisError(msg)
        if check == "warn":
            warnings.warn(msg, SpectrumWarning, stacklevel=2)
        zero = np.zeros(lam.size, dtype=bool)
        zero[order[:expected]] = True
    return Spectrum(lam, vl, vr, tol, zero, rigid, system.name)


def require_asymptotic_stability(system: StateSpace, purpose: str,
                                 spec: Spectrum | None = None) -> Spectrum:
    """The :class:`Spectrum` of ``system``, or an AnalysisError when it is not asymptotically
    stable (zero, undamped or unstable eigenvalues).

    ``purpose`` starts the message, e.g. ``"Gramians need an asymptotically stable system"``.
    """
    spec = spectrum(system, check="ignore") if spec is None else spec
    if not spec.is_asymptotically_stable():
        bad = ~spec.stable
        worst = spec.eigenvalues[bad][np.argmax(spec.eigenvalues[bad].real)]
        raise AnalysisError(
            f"{purpose}: '{system.name}' is not asymptotically stable ({spec.describe()}; "
            f"e.g. λ = {worst.real:.3g}{worst.imag:+.3g}j 1/s lies within its rounding bound "
            f"{spec.tolerance[bad][np.argmax(spec.eigenvalues[bad].real)]:.2g} 1/s of the "
            "imaginary axis or right of it); fix rigid-body motion to ground or add damping")
    return spec
