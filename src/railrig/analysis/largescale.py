"""Large models (10⁴ DOF and more) without dense matrices: the lowest modes by a sparse
shift-invert eigensolver, frequency responses by sparse direct solves or by modal truncation
with a static-residual correction, time responses on the retained modes.

Everything works on the sparse second-order equations of :func:`railrig.assemble`::

    M q'' + C q' + K q = P u + Q u',    y = Y_q q + Y_v q' + Y_a q'' + Y_u u + Y_du u'

so that the transfer function is ``H(s) = Y(s) Z(s)⁻¹ (P + s Q) + Y_u + s Y_du`` with the
dynamic stiffness ``Z(s) = s² M + s C + K`` (n × n, sparse) and ``Y(s) = Y_q + s Y_v + s² Y_a``:
the same H as the state-space form ``C (sI − A)⁻¹ B + D + s D1`` of
:mod:`railrig.equations.statespace`,
whose 2n × 2n matrix A is never formed here.

Lowest modes (:func:`lowest_modes`)
    The quadratic eigenproblem ``(λ² M + λ C + K) φ = 0`` is linearised in first companion
    form ``[[0, I], [−K, −C]] x = λ [[I, 0], [0, M]] x``, ``x = [φ; λφ]`` (Tisseur &
    Meerbergen, The quadratic eigenvalue problem, SIAM Review 43 (2001) 235–286, section
    on linearisations), and
    ARPACK (implicitly restarted Arnoldi, scipy.sparse.linalg.eigs) finds the eigenvalues
    ν = 1/(λ − σ) of largest modulus of the shift-invert operator ``(A − σE)⁻¹ E``, i.e. the λ
    nearest the shift σ.  One application of the operator to ``[x₁; x₂]`` is one pair of
    triangular solves with the sparse LU of ``Z(σ)`` (n × n, not 2n)::

        y₁ = −Z(σ)⁻¹ (M x₂ + (C + σ M) x₁),    y₂ = x₁ + σ y₁

Modal expansion
    For semisimple eigenvalues ``Z(s)⁻¹ = Σ_k φ_k ψ_kᵀ / (a_k (s − λ_k))`` over all 2n
    eigenvalues, with left vectors ``ψ_kᵀ Z(λ_k) = 0`` and ``a_k = ψ_kᵀ Z'(λ_k) φ_k``,
    ``Z'(λ) = 2 λ M + C`` (Tisseur & Meerbergen 2001, the spectral decomposition of
    Q(λ)⁻¹ for semisimple eigenvalues).  For symmetric M, C, K the
    left vectors are the right ones (ψ_k = φ_k); otherwise a second ARPACK run on the
    transposed problem finds them.

Modal truncation with static residual (mode acceleration)
    Keeping the set R of modes nearest σ, the remainder ``Σ_{k∉R} φ_k ψ_kᵀ / (a_k (s − λ_k))``
    is replaced by its value at s = σ, computed exactly from the LU of Z(σ)::

        Z(s)⁻¹ ≈ Σ_{k∈R} φ_k ψ_kᵀ / (a_k (s − λ_k)) + E₀,
        E₀ = Z(σ)⁻¹ − Σ_{k∈R} φ_k ψ_kᵀ / (a_k (σ − λ_k))

    (the mode-acceleration or static-correction method; Craig & Kurdila, Fundamentals of
    Structural Dynamics, 2nd ed., Wiley 2006, mode-acceleration method; with σ = 0 it is
    ``K⁻¹`` minus the static part of the retained modes).  Its error is the rest of the
    remainder's expansion about σ,
    ``Σ_{k∉R} φ_k ψ_kᵀ (σ − s) / (a_k (s − λ_k)(σ − λ_k))``.  With ρ the distance from σ of the
    nearest omitted eigenvalue (at least the largest ``|λ_k − σ|`` retained, since ARPACK
    returns the nearest ones), the Taylor coefficients of the remainder about σ,
    ``E_j = E₀⁽ʲ⁾(σ)/j!``, give the error ``Σ_{j≥1} (s − σ)ʲ E_j``; the first two are
    computed exactly from the same LU (Z = Z(σ), Z' = 2σM + C, Z'' = 2M)::

        E₁ = −Z⁻¹ Z' Z⁻¹ F + Σ_{k∈R} φ_k ψ_kᵀ F / (a_k (σ − λ_k)²)
        E₂ = Z⁻¹ Z' Z⁻¹ Z' Z⁻¹ F − Z⁻¹ M Z⁻¹ F − Σ_{k∈R} φ_k ψ_kᵀ F / (a_k (σ − λ_k)³)

    Both are needed: for lightly damped modes the two members of a pair cancel in the odd
    coefficients (``1/(s² + ω²)`` is even in s), so E₁ alone underestimates the error by
    orders of magnitude (measured).  With ``d = |s − σ|`` and each further coefficient taken
    as at most the previous one over ρ::

        |error(s)| ≈ 2 (d |Y(s) E₁ (P + s Q)| + d² ρ / (ρ − d) · |Y(s) E₂ (P + s Q)|)  (d < ρ)

    doubled because the further terms are only estimated (without the factor 2 the estimate
    came within 0.96 of the true error on random chains: tight, not a guaranteed bound).

    Frequencies where that estimate exceeds ``tol`` times an output's largest |H| (and all
    with ``|s − σ| ≥ ρ``) are solved directly instead, so the accuracy fallback costs one
    sparse solve per frequency, never a dense one.

Sparse direct solves
    ``Z(s) X = P + s Q`` per frequency (or ``Z(s)ᵀ W = Y(s)ᵀ`` when there are fewer outputs than
    inputs): a banded LU (LAPACK gbsv, partial pivoting) after reverse Cuthill–McKee
    reordering when the half-bandwidth stays ≤ ``BAND_LIMIT`` (a train numbered along its
    length), else SuperLU.  ``method="auto"`` times one factorisation and one solve and takes
    the cheaper of ``F`` direct solves and the eigensolver plus truncation; when the modes
    found reach only part of the band, the count needed to cover it (``N ∝ r^α`` fitted to
    the modes found, with a 1.5× margin) and its cost (the measured eigensolver time × the
    square of the count ratio, Arnoldi's orthogonalisation) are weighed against direct
    solves of the frequencies beyond their reach.

Time responses (:func:`simulate`)
    Modal coordinates ``z_k' = λ_k z_k + ψ_kᵀ P u / a_k`` of the retained modes, each exactly
    discretised for piecewise-linear inputs (first-order hold; the gains of
    :func:`railrig.analysis.timeresp.modal_gains`), plus the quasi-static residual ``E₀ P u``::

        q   = Σ_{k∈R} φ_k z_k + E₀ P u
        q'  = Σ_{k∈R} φ_k (λ_k z_k + b_k u) + E₀ P u'                  (b_k = ψ_kᵀ P / a_k)
        q'' = Σ_{k∈R} φ_k (λ_k² z_k + λ_k b_k u + b_k u') + E₀ P u''

    (the time-domain form of ``s Z⁻¹`` and ``s² Z⁻¹`` of the truncated expansion, so the
    outputs agree with the truncated frequency response; u' and u'' are central differences
    of the samples, :func:`numpy.gradient`).  Acceleration through the equation of motion,
    ``M⁻¹ (P u − C q' − K q)``, would multiply the truncation error by ``(λ_k/s)²`` of the
    omitted modes.

Time-response error estimate
    The truncated response differs from the full one by ``e = Δh ∗ u``, the convolution of the
    input with the impulse response of the truncation error ``ΔH(s) = H(s) − H_R(s)``.  By the
    Fourier inversion integral and the triangle inequality, for every output o and every t
    (real signals, so the integral over negative frequencies equals the one over positive)::

        |e_o(t)| ≤ (1/π) ∫₀^∞ Σ_j |ΔH_oj(jω)| |U_j(jω)| dω

    (Papoulis, The Fourier Integral and its Applications, McGraw-Hill 1962, ch. 2: the
    inversion formula, and |∫ f| ≤ ∫ |f|).  ``U_j`` is taken as h times the discrete-time
    Fourier transform of the samples, on the bins of a 2L-point FFT up to the Nyquist
    frequency (causality: the outputs on the record depend only on the inputs on it, so the
    zero continuation is exact); the integral is the sum over the bins.  ``|ΔH|`` comes from
    two sources: below a quarter of the modes' reach ρ from the a-priori estimate above (which
    holds there), and from there to the Nyquist frequency from direct solves at
    ``check_points_per_decade`` logarithmically spaced frequencies (at least 96), interpolated
    linearly in log |ΔH| against log ω.  It is an estimate, not a guaranteed bound: an omitted
    resonance between two check frequencies can be under-sampled, and the input's content above
    the Nyquist frequency (the first-order hold's sinc² tail) is left out.  Measured on a
    540-DOF train of 10 coaches against :func:`scipy.signal.lsim` on the full state space
    (benchmarks/largescale.py ``--check-estimate``) with 50, 150 and 400 modes, the true
    largest error was 0.28–0.81 of the estimate on every output with 48 points a decade (with
    32 a decade one output reached 1.02, with 16 a decade 2.0).

Memory
    :func:`memory_limit` is the smaller of ``RAILRIG_MEMORY_LIMIT`` (bytes, when set) and the
    memory the operating system reports available; :func:`check_dense_fits` raises
    :class:`~railrig.AnalysisError` naming that limit when a dense route (the state matrix,
    its eigenvectors) would not fit.  The results report the bytes of the sparse matrices, the
    LU factors and the mode shapes (``attrs["memory_bytes"]``) and the peak resident size of
    the process.
"""

from __future__ import annotations

import os
import resource
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spl
import xarray as xr

from ..equations.assembly import Matrices, assemble
from ..errors import AnalysisError, InputError, ModelError, check_labels
from ..model import Model
from .frequency import FrequencyResponse, gemm_rate, label_response, structure
from .timeresp import TimeResponse, modal_gains

__all__ = ["SecondOrder", "LowModes", "second_order", "lowest_modes", "frequency_response",
           "simulate", "memory_limit", "check_dense_fits", "dense_bytes", "BAND_LIMIT"]

#: Half-bandwidth (after RCM) up to which the direct solves use a banded LU.
BAND_LIMIT = 200
#: Bytes per state² of the dense modal route: A, its two eigenvector sets (complex) and the
#: maps kept for refinement (complex) — 8 + 4 × 16 (see frequency.ModalForm).
DENSE_BYTES_PER_STATE2 = 72.0


# ----------------------------------------------------------------------------- memory
def memory_limit() -> int:
    """Bytes a computation may use: ``RAILRIG_MEMORY_LIMIT`` (an integer number of bytes)
    when set, else the memory available to new allocations (``MemAvailable`` of
    /proc/meminfo, or physical pages × page size), whichever is smaller."""
    avail = None
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    except OSError:
        pass
    if avail is None:
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            avail = 1 << 62
    env = os.environ.get("RAILRIG_MEMORY_LIMIT")
    if env:
        try:
            lim = int(float(env))
        except ValueError as err:
            raise InputError(f"RAILRIG_MEMORY_LIMIT must be a number of bytes, got {env!r}"
                             ) from err
        avail = min(avail, lim)
    return int(avail)


def dense_bytes(n_states: int) -> float:
    """Bytes of the dense modal route for ``n_states`` states (``DENSE_BYTES_PER_STATE2 n²``)."""
    return DENSE_BYTES_PER_STATE2 * float(n_states) ** 2


def check_dense_fits(n_states: int, what: str = "the dense modal route") -> None:
    """Raise :class:`~railrig.AnalysisError` naming the limit when ``what`` for
    ``n_states`` states would not fit in :func:`memory_limit`."""
    need, limit = dense_bytes(n_states), memory_limit()
    if need > limit:
        raise AnalysisError(
            f"{what} for {n_states} states needs about {need / 2**30:.1f} GiB (dense "
            f"{n_states} × {n_states} state matrix and eigenvectors), more than the memory "
            f"limit of {limit / 2**30:.1f} GiB (available memory, or RAILRIG_MEMORY_LIMIT); "
            "use railrig.analysis.largescale (sparse solves, lowest modes) instead")


def _peak_rss() -> int:
    """Peak resident set size of this process, bytes (Linux reports KiB)."""
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


# ----------------------------------------------------------------------------- equations
@dataclass(frozen=True, eq=False)
class SecondOrder:
    """The sparse second-order equations of a model in independent coordinates (see the
    module docstring); matrices CSC, output and input maps dense."""

    mass: sp.csc_matrix
    damping: sp.csc_matrix
    stiffness: sp.csc_matrix
    input_matrix: np.ndarray
    input_rate_matrix: np.ndarray
    output_q: np.ndarray
    output_v: np.ndarray
    output_a: np.ndarray
    output_u: np.ndarray
    output_du: np.ndarray
    dofs: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    input_units: tuple[str, ...]
    output_units: tuple[str, ...]
    name: str = ""

    @property
    def n_dofs(self) -> int:
        return len(self.dofs)

    @property
    def n_states(self) -> int:
        return 2 * len(self.dofs)

    def matrix_bytes(self) -> int:
        """Bytes of the three sparse matrices (data and indices)."""
        return int(sum(a.data.nbytes + a.indices.nbytes + a.indptr.nbytes
                       for a in (self.mass, self.damping, self.stiffness)))

    def select(self, inputs=None, outputs=None) -> SecondOrder:
        """The same equations with only the named inputs and outputs (all when ``None``)."""
        if isinstance(inputs, str):
            inputs = [inputs]
        if isinstance(outputs, str):
            outputs = [outputs]
        ii = check_labels("input", inputs, self.inputs) if inputs is not None else list(
            range(len(self.inputs)))
        oo = check_labels("output", outputs, self.outputs) if outputs is not None else list(
            range(len(self.outputs)))
        return SecondOrder(self.mass, self.damping, self.stiffness, self.input_matrix[:, ii],
                           self.input_rate_matrix[:, ii], self.output_q[oo],
                           self.output_v[oo], self.output_a[oo],
                           self.output_u[np.ix_(oo, ii)], self.output_du[np.ix_(oo, ii)],
                           self.dofs, tuple(self.inputs[i] for i in ii),
                           tuple(self.outputs[o] for o in oo),
                           tuple(self.input_units[i] for i in ii),
                           tuple(self.output_units[o] for o in oo), self.name)

    def symmetric(self) -> bool:
        """True when M, C and K are symmetric to rounding (then ψ_k = φ_k)."""
        for a in (self.mass, self.damping, self.stiffness):
            d = abs(a - a.T)
            if d.nnz and d.max() > 1e-12 * max(abs(a).max(), 1e-300):
                return False
        return True


def second_order(source: Model | Matrices | SecondOrder,
                 speed: float | None = None) -> SecondOrder:
    """The :class:`SecondOrder` equations of a model (assembled at ``speed``, m/s), sparse.

    With constraints the independent coordinates are ``q = N p`` (``N`` of
    :func:`railrig.assemble`, kept sparse here)."""
    if isinstance(source, SecondOrder):
        return source
    mats = source if isinstance(source, Matrices) else assemble(source, speed=speed)
    M, Cm, K = (sp.csc_matrix(a) for a in (mats.mass, mats.damping, mats.stiffness))
    P, Q = np.asarray(mats.input_matrix, float), np.asarray(mats.input_rate_matrix, float)
    Yq, Yv, Ya = mats.output_q, mats.output_v, mats.output_a
    dofs = tuple(mats.dofs)
    if mats.has_constraints:
        Nd = np.asarray(mats.null_space)
        Nd = np.where(np.abs(Nd) > 1e-15 * np.abs(Nd).max(), Nd, 0.0)
        N = sp.csc_matrix(Nd)
        M = sp.csc_matrix(N.T @ M @ N)
        M = (M + M.T) * 0.5
        Cm, K = sp.csc_matrix(N.T @ Cm @ N), sp.csc_matrix(N.T @ K @ N)
        P, Q = N.T @ P, N.T @ Q
        Yq, Yv, Ya = Yq @ N, Yv @ N, Ya @ N
        dofs = tuple(mats.reduced_dofs)
    units_in = tuple({"force": "N", "moment": "N m", "displacement": "m"}[t]
                     for t in mats.input_types)
    return SecondOrder(M, Cm, K, np.asarray(P), np.asarray(Q), np.asarray(Yq),
                       np.asarray(Yv), np.asarray(Ya), np.asarray(mats.output_u, float),
                       np.asarray(mats.output_du, float), dofs, tuple(mats.inputs),
                       tuple(mats.outputs), units_in, tuple(mats.output_units),
                       mats.model.name)


# ----------------------------------------------------------------------------- direct solves
class _DynamicStiffness:
    """Factorisations of ``Z(s) = s² M + s C + K``: banded LU after RCM when the
    half-bandwidth is ≤ BAND_LIMIT, else SuperLU.  ``factor_bytes`` is the size of the last
    factorisation."""

    def __init__(self, eq: SecondOrder):
        self.eq = eq
        pattern = (abs(eq.mass) + abs(eq.damping) + abs(eq.stiffness)).tocsr()
        st = structure(pattern)
        self.kl = self.ku = max(st.lower, st.upper)
        self.banded = self.kl <= BAND_LIMIT
        self.perm = st.perm
        self.factor_bytes = 0
        n = eq.n_dofs
        if self.banded:
            kl = ku = self.kl
            rows = 2 * kl + ku + 1
            # LAPACK band storage of M, C, K (rows kl … 2kl + ku; the first kl rows are the
            # LU's fill space), Fortran order, and one complex work array that Z(s) is formed
            # in for every frequency: no fresh allocation and no order conversion per solve
            # (allocating and converting the (rows, n) temporaries cost more than gbsv itself
            # on the 10⁴-DOF train, measured)
            self.bands = [self._band(a, self.perm) for a in (eq.mass, eq.damping, eq.stiffness)]
            self._bands_t: list[np.ndarray] | None = None
            self._work = np.zeros((rows, n), dtype=complex, order="F")
            self._tmp = np.empty((rows - kl, n), dtype=complex, order="F")
            self.factor_bytes = rows * n * 16
            self._gbsv = sla.get_lapack_funcs("gbsv", (np.zeros(1, complex),))

    def _band(self, a, perm) -> np.ndarray:
        """Rows kl … 2kl + ku of the LAPACK band storage of ``a[perm][:, perm]``, real."""
        kl = ku = self.kl
        c = a.tocsr()[perm][:, perm].tocoo()
        ab = np.zeros((kl + ku + 1, a.shape[0]), order="F")
        ab[ku + c.row - c.col, c.col] = c.data
        return ab

    def _form(self, s: complex, transpose: bool) -> np.ndarray:
        """``Z(s)`` (or ``Z(s)ᵀ``) in band storage, in the work array."""
        if transpose:
            if self._bands_t is None:
                eq = self.eq
                self._bands_t = [self._band(a.T, self.perm)
                                 for a in (eq.mass, eq.damping, eq.stiffness)]
            abM, abC, abK = self._bands_t
        else:
            abM, abC, abK = self.bands
        kl = self.kl
        work, tmp = self._work, self._tmp
        work[:kl] = 0.0
        body = work[kl:]
        np.multiply(abM, s * s, out=body)
        np.multiply(abC, s, out=tmp)
        body += tmp
        body += abK
        return work

    def solve(self, s: complex, rhs: np.ndarray, transpose: bool = False) -> np.ndarray:
        """``Z(s)⁻¹ rhs`` (or ``Z(s)⁻ᵀ rhs``), rhs (n, k)."""
        eq = self.eq
        if self.banded:
            ab = self._form(s, transpose)
            kl = ku = self.kl
            b = np.asarray(rhs, dtype=complex)[self.perm]
            _, _, x, info = self._gbsv(kl, ku, ab, b, overwrite_ab=True, overwrite_b=True)
            if info != 0:
                raise AnalysisError(f"model '{eq.name}': the dynamic stiffness s²M + sC + K "
                                    f"is singular at s = {s}")
            out = np.empty_like(x)
            out[self.perm] = x
            return out
        Z = ((s * s) * eq.mass + s * eq.damping + eq.stiffness).tocsc()
        lu = spl.splu(Z, permc_spec="MMD_AT_PLUS_A")
        self.factor_bytes = (lu.L.nnz + lu.U.nnz) * 16
        return lu.solve(np.asarray(rhs, dtype=complex), trans="T" if transpose else "N")


def _solve_time(Z: _DynamicStiffness, eq: SecondOrder, s: np.ndarray) -> float:
    """Seconds of one direct solve at the highest of the frequencies ``s`` (timed once)."""
    sk = s[int(np.argmax(np.abs(s)))]
    t0 = time.perf_counter()
    Z.solve(sk, np.ones((eq.n_dofs, min(len(eq.outputs), len(eq.inputs)))))
    return time.perf_counter() - t0


def _modes_to_cover(modes: LowModes, radius: float) -> tuple[int, float]:
    """(number of modes extrapolated to reach ``radius`` (1/s) from σ, estimated seconds).

    The counting function of the modes found, ``N(r) = #{k : |λ_k − σ| ≤ r}``, is fitted as
    ``N ∝ r^α`` over its upper half (least squares in logarithms, α ≥ 1/2) and extrapolated;
    the time is the measured eigensolver time scaled by the square of the count ratio."""
    r = np.sort(np.abs(modes.eigenvalues - modes.shift))
    k = len(r)
    counts = np.arange(1, k + 1, dtype=float)
    upper = slice(k // 2, k)
    rr, cc = r[upper], counts[upper]
    ok = rr > 0
    alpha = 1.0
    if ok.sum() >= 2 and np.ptp(np.log(rr[ok])) > 0:
        alpha = float(np.polyfit(np.log(rr[ok]), np.log(cc[ok]), 1)[0])
    alpha = max(alpha, 0.5)
    need = int(np.ceil(k * (radius / max(r[-1], 1e-300)) ** alpha)) if r[-1] < radius else k
    need = int(min(max(need, k), 1 << 30))
    t_eig = float(modes.attrs.get("seconds", 0.0))
    return need, t_eig * (need / max(k, 1)) ** 2


def _direct(eq: SecondOrder, Z: _DynamicStiffness, s: np.ndarray) -> np.ndarray:
    """(p, m, F) by one sparse solve per frequency."""
    p, m = len(eq.outputs), len(eq.inputs)
    out = np.empty((p, m, len(s)), dtype=complex)
    Yq, Yv, Ya = eq.output_q, eq.output_v, eq.output_a
    P, Q = eq.input_matrix, eq.input_rate_matrix
    for k, sk in enumerate(s):
        Ys = Yq + sk * Yv + (sk * sk) * Ya
        if p < m:
            W = Z.solve(sk, Ys.T, transpose=True)            # Z⁻ᵀ Yᵀ → H = Wᵀ (P + sQ)
            out[:, :, k] = W.T @ (P + sk * Q)
        else:
            X = Z.solve(sk, P + sk * Q)
            out[:, :, k] = Ys @ X
        out[:, :, k] += eq.output_u + sk * eq.output_du
    return out


# ----------------------------------------------------------------------------- eigenvalues
@dataclass(frozen=True, eq=False)
class LowModes:
    """The modes nearest the shift of a large model.

    Attributes
    ----------
    eigenvalues : ndarray (k,)
        λ_k, 1/s, sorted by modulus; complex pairs both present.
    shapes : ndarray (n_dofs, k)
        Right vectors φ_k (displacement part), complex, unit 2-norm.
    left : ndarray (n_dofs, k)
        Left vectors ψ_k (``ψ_kᵀ Z(λ_k) = 0``), equal to ``shapes`` for symmetric M, C, K.
    norms : ndarray (k,)
        ``a_k = ψ_kᵀ (2 λ_k M + C) φ_k``.
    shift : float
        σ, 1/s.
    radius : float
        ``max_k |λ_k − σ|``: every eigenvalue not returned is at least this far from σ.
    residuals : ndarray (k,)
        ``‖Z(λ_k) φ_k‖ / (|λ_k|² ‖M‖ + |λ_k| ‖C‖ + ‖K‖)`` (backward error of each pair, 1-norms).
    attrs : dict
        ``n_dofs``, ``seconds``, ``memory_bytes`` (sparse matrices + LU factors + vectors),
        ``peak_rss_bytes``, ``arpack_ncv``, ``symmetric``.
    """

    eigenvalues: np.ndarray
    shapes: np.ndarray
    left: np.ndarray
    norms: np.ndarray
    shift: float
    radius: float
    residuals: np.ndarray
    dofs: tuple[str, ...]
    attrs: dict[str, Any] = field(default_factory=dict)

    @property
    def natural_frequency_hz(self) -> np.ndarray:
        """``|λ|/2π`` of the modes with ``Im λ ≥ 0``, Hz."""
        lam = self.eigenvalues[self.eigenvalues.imag >= 0]
        return np.abs(lam) / (2 * np.pi)

    @property
    def damping_ratio(self) -> np.ndarray:
        """``−Re λ/|λ|`` of the modes with ``Im λ ≥ 0``."""
        lam = self.eigenvalues[self.eigenvalues.imag >= 0]
        return -lam.real / np.abs(lam)


def _factor_shift(eq: SecondOrder, shift: float | None):
    """(σ, SuperLU of Z(σ) real): σ = 0 unless K is singular, then a small negative σ."""
    candidates = [float(shift)] if shift is not None else [0.0]
    if shift is None:
        diag_k = np.abs(eq.stiffness.diagonal())
        diag_m = np.abs(eq.mass.diagonal())
        w = np.sqrt(np.max(diag_k) / max(np.max(diag_m), 1e-300)) if diag_k.size else 1.0
        candidates += [-1e-3 * w, -1e-2 * w]
    for sigma in candidates:
        Z = (sigma * sigma * eq.mass + sigma * eq.damping + eq.stiffness).tocsc()
        try:
            lu = spl.splu(Z, permc_spec="MMD_AT_PLUS_A")
        except RuntimeError:
            continue
        piv = np.abs(lu.U.diagonal())
        # a pivot below 1e-11 of the largest: Z(σ) is singular to working precision (a
        # rigid-body mode at σ = 0 leaves a pivot ~1e-16 of the others)
        if np.all(np.isfinite(piv)) and np.min(piv) > 1e-11 * np.max(piv):
            return sigma, lu
    raise AnalysisError(f"model '{eq.name}': s²M + sC + K is singular at every trial shift "
                        f"{candidates}; give shift= away from the eigenvalues")


def _arpack(eq: SecondOrder, lu, sigma: float, k: int, transpose: bool, rng, tol: float):
    """k eigenpairs nearest σ of the linearised problem (or of its transpose)."""
    n = eq.n_dofs
    M, Cm = (eq.mass, eq.damping) if not transpose else (eq.mass.T.tocsc(),
                                                         eq.damping.T.tocsc())
    CsM = (Cm + sigma * M).tocsc()
    trans = "T" if transpose else "N"

    def op(x):
        x = np.asarray(x).ravel()
        x1, x2 = x[:n], x[n:]
        y1 = -lu.solve(np.ascontiguousarray(M @ x2 + CsM @ x1), trans=trans)
        return np.concatenate([y1, x1 + sigma * y1])

    OP = spl.LinearOperator((2 * n, 2 * n), matvec=op, dtype=float)
    ncv = min(2 * n - 1, max(2 * k + 1, 20))
    v0 = rng.standard_normal(2 * n)
    nu, X = spl.eigs(OP, k=k, which="LM", ncv=ncv, v0=v0, tol=tol)
    return sigma + 1.0 / nu, X[:n], ncv


def lowest_modes(system: Model | SecondOrder, n_modes: int = 50, *, shift: float | None = None,
                 speed: float | None = None, tol: float = 0.0,
                 rng: np.random.Generator | None = None) -> LowModes:
    """The ``n_modes`` eigenvalues nearest ``shift`` (the lowest ones for the default shift
    0) of a large model, by ARPACK shift-invert on the linearised quadratic problem; the
    dense 2n × 2n state matrix is never formed.

    Parameters
    ----------
    system : Model or SecondOrder
    n_modes : int
        Number of eigenvalues (each complex pair counts two; a pair cut at the end is dropped).
    shift : float, optional
        σ, 1/s (real).  Default 0, or a small negative value when K is singular.
    tol : float
        ARPACK's relative accuracy (0: machine precision).
    rng : numpy.random.Generator, optional
        For ARPACK's start vector (seeded by default, so results repeat).

    Returns
    -------
    LowModes
    """
    t0 = time.perf_counter()
    eq = second_order(system, speed=speed)
    n = eq.n_dofs
    k = int(n_modes)
    if not 1 <= k < 2 * n - 1:
        raise InputError(f"n_modes must be between 1 and {2 * n - 2} for {n} DOFs, got {k}")
    rng = np.random.default_rng(16) if rng is None else rng
    sigma, lu = _factor_shift(eq, shift)
    lam, phi, ncv = _arpack(eq, lu, sigma, k, False, rng, tol)
    symmetric = eq.symmetric()
    if symmetric:
        psi = phi
    else:
        from scipy.optimize import linear_sum_assignment

        lam_l, psi, _ = _arpack(eq, lu, sigma, k, True, rng, tol)
        cost = np.abs(lam[:, None] - lam_l[None, :])
        r, c = linear_sum_assignment(cost)
        psi = psi[:, c[np.argsort(r)]]
    # keep complete conjugate pairs only (ARPACK may cut a pair at the k-th eigenvalue)
    scale = np.abs(lam).max(initial=1.0)
    keep = np.ones(len(lam), dtype=bool)
    for i, li in enumerate(lam):
        if abs(li.imag) > 1e-10 * scale and np.min(np.abs(lam - np.conj(li))) > 1e-8 * max(
                abs(li), 1e-300):
            keep[i] = False
    lam, phi, psi = lam[keep], phi[:, keep], psi[:, keep]
    order = np.lexsort((lam.imag, np.abs(lam)))
    lam, phi, psi = lam[order], phi[:, order], psi[:, order]
    phi = phi / np.linalg.norm(phi, axis=0)
    psi = psi / np.linalg.norm(psi, axis=0)
    norms = np.array([psi[:, j] @ ((2 * lam[j]) * (eq.mass @ phi[:, j])
                                   + eq.damping @ phi[:, j]) for j in range(len(lam))])
    res = np.empty(len(lam))
    nM, nC, nK = (spl.norm(a, 1) for a in (eq.mass, eq.damping, eq.stiffness))
    for j, lj in enumerate(lam):
        z = (lj * lj) * (eq.mass @ phi[:, j]) + lj * (eq.damping @ phi[:, j]) \
            + eq.stiffness @ phi[:, j]
        res[j] = np.linalg.norm(z, 1) / ((abs(lj) ** 2 * nM + abs(lj) * nC + nK)
                                         * np.linalg.norm(phi[:, j], 1))
    mem = eq.matrix_bytes() + (lu.L.nnz + lu.U.nnz) * 12 + phi.nbytes * (1 if symmetric
                                                                         else 2) \
        + 2 * n * ncv * 8
    attrs = {"n_dofs": n, "seconds": time.perf_counter() - t0, "memory_bytes": int(mem),
             "peak_rss_bytes": _peak_rss(), "arpack_ncv": ncv, "symmetric": symmetric,
             "lu_nonzeros": int(lu.L.nnz + lu.U.nnz)}
    out = LowModes(lam, phi, psi, norms, float(sigma),
                   float(np.max(np.abs(lam - sigma), initial=0.0)), res, eq.dofs, attrs)
    object.__setattr__(out, "_lu", lu)
    return out


# ----------------------------------------------------------------------------- truncation
class ModalTruncation:
    """The modal-truncation FRF with its static residual and error estimate (see the module
    docstring): every product is over (outputs, modes) or (modes, inputs), never n × n."""

    def __init__(self, eq: SecondOrder, modes: LowModes):
        lu = getattr(modes, "_lu", None)
        sigma = modes.shift
        if lu is None:
            _, lu = _factor_shift(eq, sigma)
        self.eq, self.modes, self.sigma = eq, modes, sigma
        lam, phi, psi, a = modes.eigenvalues, modes.shapes, modes.left, modes.norms
        P, Q = eq.input_matrix, eq.input_rate_matrix
        self.has_q = bool(np.any(Q))
        F = np.hstack([P, Q]) if self.has_q else P                       # (n, m or 2m)
        ZF = lu.solve(np.ascontiguousarray(F))                            # Z(σ)⁻¹ F
        psiF = (psi.T @ F) / a[:, None]                                   # (k, ·)
        E0F = ZF - (phi @ (psiF / (sigma - lam)[:, None])).real           # real: pairs
        dZ = (2 * sigma * eq.mass + eq.damping)
        W1 = lu.solve(np.ascontiguousarray(dZ @ ZF))                      # Z⁻¹ Z' Z⁻¹ F
        E1F = -W1 + (phi @ (psiF / ((sigma - lam) ** 2)[:, None])).real
        E2F = lu.solve(np.ascontiguousarray(dZ @ W1)) \
            - lu.solve(np.ascontiguousarray(eq.mass @ ZF)) \
            - (phi @ (psiF / ((sigma - lam) ** 3)[:, None])).real
        self.lam, self.psiF, self.E0F = lam, psiF, E0F
        Y = [eq.output_q, eq.output_v, eq.output_a]
        self.Yphi = [y @ phi for y in Y]                                  # (p, k) each
        self.YE0 = [y @ E0F for y in Y]                                   # (p, ·)
        self.YE1 = [y @ E1F for y in Y]
        self.YE2 = [y @ E2F for y in Y]
        self.m = P.shape[1]
        self.rho = modes.radius

    def _combine(self, parts: list[np.ndarray], s: np.ndarray) -> np.ndarray:
        """Σ_a s^a Y_a X (P + s Q) for X given as the three (p, ·) products → (p, m, F)."""
        m = self.m
        out = 0
        for a, YX in enumerate(parts):
            if not np.any(YX):
                continue
            XP = YX[:, :m]
            term = XP[:, :, None] * (s ** a)[None, None, :]
            if self.has_q:
                term = term + YX[:, m:, None] * (s ** (a + 1))[None, None, :]
            out = out + term
        if np.isscalar(out):
            return np.zeros((self.eq.output_q.shape[0], m, len(s)), dtype=complex)
        return out

    def evaluate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(H (p, m, F), error estimate (p, m, F), inf where |s − σ| ≥ ρ)."""
        eq, m = self.eq, self.m
        g = 1.0 / (s[None, :] - self.lam[:, None])                         # (k, F)
        h = np.zeros((len(eq.outputs), m, len(s)), dtype=complex)
        for a, Yp in enumerate(self.Yphi):
            if not np.any(Yp):
                continue
            sa = s ** a
            # Σ_k Yφ_k ψ_kᵀF_k g_k(s): (p, k) × (k, m) per frequency as one product
            GP = self.psiF[:, :m, None] * (g * sa)[:, None, :]            # (k, m, F)
            if self.has_q:
                GP = GP + self.psiF[:, m:, None] * (g * sa * s)[:, None, :]
            h += np.einsum("pk,kmf->pmf", Yp, GP, optimize=True)
        h += self._combine(self.YE0, s)
        h += eq.output_u[:, :, None] + eq.output_du[:, :, None] * s[None, None, :]
        d = np.abs(s - self.sigma)
        with np.errstate(divide="ignore", invalid="ignore"):
            factor = np.where(d < self.rho, d * self.rho / (self.rho - d), np.inf)
        # doubled for the terms beyond E₂ (module docstring; the undoubled sum came within
        # 0.96 of the true error on the test chains, so it is an estimate, not a bound)
        est = 2.0 * (d[None, None, :] * np.abs(self._combine(self.YE1, s)) + (d * factor)[
            None, None, :] * np.abs(self._combine(self.YE2, s)))
        return h, est


def frequency_response(system: Model | SecondOrder, frequency, *,
                       inputs: Sequence[str] | None = None,
                       outputs: Sequence[str] | None = None, method: str = "auto",
                       n_modes: int = 50, tol: float = 1e-9, speed: float | None = None,
                       modes: LowModes | None = None) -> FrequencyResponse:
    """``H(j2πf)`` of a large model by sparse solves or modal truncation (module docstring).

    Parameters
    ----------
    system : Model or SecondOrder
    frequency : array_like
        Hz.
    method : {"auto", "direct", "modal"}
        ``"direct"``: one sparse solve per frequency; ``"modal"``: the ``n_modes`` modes
        nearest σ with the static residual, frequencies where the error estimate exceeds
        ``tol`` (relative to each output's largest |H|) solved directly; ``"auto"``: the
        cheaper of the two by one timed factorisation, and when the ``n_modes`` modes reach
        only part of the band, either more modes (count extrapolated from those found,
        cost from the measured eigensolver time) or direct solves beyond their reach,
        whichever is estimated cheaper (``attrs["route_reason"]`` says which and why).
    tol : float
        Accuracy target of the modal route, relative.
    modes : LowModes, optional
        Reuse modes computed before (then ``n_modes`` is ignored).

    Returns
    -------
    FrequencyResponse
        ``attrs``: ``method``, ``route_reason``, ``n_direct`` (frequencies solved directly),
        ``error_estimate`` (largest estimated relative error of the truncated frequencies),
        ``error_estimate_by_frequency`` (modal route: the estimate at every frequency,
        relative to each output's largest |H|; NaN where the frequency was solved directly),
        ``memory_bytes``, ``peak_rss_bytes``, ``seconds``.
    """
    t0 = time.perf_counter()
    eq = second_order(system, speed=speed).select(inputs, outputs)
    f = np.atleast_1d(np.asarray(frequency, dtype=float))
    if f.ndim != 1:
        raise ValueError(f"frequency must be one-dimensional, got shape {f.shape}")
    if method not in ("auto", "direct", "modal"):
        raise ValueError(f"method must be 'auto', 'direct' or 'modal', got {method!r}")
    s = 2j * np.pi * f
    F = len(s)
    Z = _DynamicStiffness(eq)
    p, m = len(eq.outputs), len(eq.inputs)
    reason = f"method={method!r} requested"
    method_requested_auto = method == "auto"
    if method == "auto":
        if modes is not None:
            method, reason = "modal", "modes given"
        else:
            i_top = int(np.argmax(np.abs(s)))
            rhs = np.ones((eq.n_dofs, min(p, m)))
            Z.solve(s[i_top], rhs)                    # first call: lazy set-up, not timed
            t1 = time.perf_counter()
            Z.solve(s[i_top], rhs)
            t_solve = time.perf_counter() - t1
            t_direct = t_solve * F
            # ARPACK: about 3 ncv operator applications after one real factorisation; an
            # application is a pair of real triangular solves, taken as 0.3 of the timed
            # complex factorisation + solve; then a (k, p·m, F) product.  Frequencies the
            # truncation cannot cover fall back to direct solves, so the modal route costs at
            # most this plus the direct route.
            ncv = max(2 * n_modes + 1, 20)
            t_modal = t_solve * (1 + 3 * ncv * 0.3) + 8.0 * n_modes * p * m * F / gemm_rate()
            method = "direct" if t_direct <= t_modal else "modal"
            reason = (f"estimated direct {t_direct:.3g} s ({'banded' if Z.banded else 'SuperLU'}"
                      f" LU, timed at one frequency) against modal truncation {t_modal:.3g} s")
    attrs: dict[str, Any] = {"route_reason": reason, "n_dofs": eq.n_dofs}
    if method == "direct":
        h = _direct(eq, Z, s)
        used = "banded" if Z.banded else "sparse"
        attrs["n_direct"] = F
        mem = eq.matrix_bytes() + Z.factor_bytes
    else:
        given = modes is not None
        modes = modes if given else lowest_modes(eq, n_modes)
        # frequencies beyond the modes' reach (|s − σ| ≥ ρ) are solved directly.  When the
        # modes reach only part of the band, the measured eigensolver time decides whether
        # more modes are worth it: the count to reach the band top with a 1.5× margin is
        # extrapolated from the modes found (count ∝ |λ|^α, α fitted to them), and Arnoldi's
        # cost grows as the square of the count (orthogonalisation against ncv ≈ 2k vectors)
        reach = modes.radius
        outside = np.abs(s - modes.shift) >= reach
        if method_requested_auto and not given and outside.any():
            k_more, t_more = _modes_to_cover(modes, 1.5 * float(np.abs(s).max()))
            t_rest = _solve_time(Z, eq, s[outside]) * int(outside.sum())
            if k_more < 2 * eq.n_dofs - 2:
                more = f"~{k_more} modes to cover the band (~{t_more:.3g} s)"
            else:
                more = (f"covering the band, which would take more modes than the "
                        f"{2 * eq.n_dofs} eigenvalues there are by the extrapolation")
            note = (f"; the {len(modes.eigenvalues)} modes reach {reach / (2 * np.pi):.3g} Hz, "
                    f"{int(outside.sum())} of {F} frequencies beyond: direct solves there "
                    f"(~{t_rest:.3g} s) against {more}")
            if t_more < t_rest and k_more < 2 * eq.n_dofs - 2:
                modes = lowest_modes(eq, k_more, shift=modes.shift)
                note += ": more modes computed"
            else:
                note += ": direct solves taken"
            attrs["route_reason"] = reason + note
        tr = ModalTruncation(eq, modes)
        h, est = tr.evaluate(s)
        scale = np.abs(h).max(axis=(1, 2), keepdims=True)
        scale[~(scale > 0)] = 1.0
        rel = np.max(est / scale, axis=(0, 1))                             # per frequency
        bad = np.flatnonzero(~(rel <= tol))
        if len(bad):
            h[:, :, bad] = _direct(eq, Z, s[bad])
        good = np.setdiff1d(np.arange(F), bad)
        attrs["n_direct"] = int(len(bad))
        attrs["error_estimate"] = float(np.max(rel[good], initial=0.0))
        by_f = rel.astype(float).copy()
        by_f[bad] = np.nan
        attrs["error_estimate_by_frequency"] = by_f
        attrs["n_modes"] = len(modes.eigenvalues)
        used = "modal-truncation" + ("+direct" if len(bad) else "")
        mem = modes.attrs.get("memory_bytes", 0) + Z.factor_bytes
    attrs["memory_bytes"] = int(mem)
    attrs["peak_rss_bytes"] = _peak_rss()
    attrs["seconds"] = time.perf_counter() - t0
    sysl = _Labels(eq)
    da = label_response(sysl, np.ascontiguousarray(h), "frequency", f, used, attrs)
    return FrequencyResponse(da)


@dataclass(frozen=True)
class _Labels:
    """The label fields of a system that :func:`railrig.analysis.frequency.label_response` reads."""

    outputs: tuple[str, ...]
    inputs: tuple[str, ...]
    output_units: tuple[str, ...]
    input_units: tuple[str, ...]
    name: str

    def __init__(self, eq: SecondOrder):
        object.__setattr__(self, "outputs", eq.outputs)
        object.__setattr__(self, "inputs", eq.inputs)
        object.__setattr__(self, "output_units", eq.output_units)
        object.__setattr__(self, "input_units", eq.input_units)
        object.__setattr__(self, "name", eq.name)


# ----------------------------------------------------------------------------- time response
def simulate(system: Model | SecondOrder, time_s, inputs: Mapping[str, Any], *,
             n_modes: int = 50, modes: LowModes | None = None,
             speed: float | None = None, estimate_error: bool = True,
             check_points_per_decade: int = 48) -> TimeResponse:
    """Outputs of a large model for sampled force/moment inputs by the modal route on the
    retained modes plus the quasi-static residual (module docstring), first-order hold.

    Parameters
    ----------
    time_s : array_like
        Uniform time grid, s.
    inputs : mapping of input name to samples on the grid (inputs not named are zero).
    n_modes : int
        Modes kept (or ``modes`` computed before).
    estimate_error : bool
        Estimate the truncation error of every output (module docstring, "Time-response
        error estimate"): one sparse direct solve per check frequency.
    check_points_per_decade : int
        Check frequencies a decade between a quarter of the modes' reach and the Nyquist
        frequency (at least 96 in all).

    Returns
    -------
    TimeResponse
        One variable per output (``attrs["units"]``, and with ``estimate_error``
        ``attrs["truncation_error_estimate"]``, the estimated largest |error| over the record
        in the output's unit), coord ``time`` (s); dataset ``attrs`` ``n_modes``,
        ``memory_bytes``, ``seconds``, ``method`` and, with ``estimate_error``,
        ``truncation_error_estimate_relative`` (the largest estimate over the largest |output|
        of the record) and ``error_check_frequencies`` (their number).
    """

    t0 = time.perf_counter()
    eq = second_order(system, speed=speed)
    if np.any(eq.input_rate_matrix):
        raise ModelError(f"model '{eq.name}': the large-model time route takes force and "
                         "moment inputs only (a displacement input acts through its rate)")
    t = np.asarray(time_s, dtype=float).ravel()
    if len(t) < 2 or not np.all(np.diff(t) > 0):
        raise InputError("time must have at least 2 increasing samples")
    if int(check_points_per_decade) < 1:
        raise InputError(f"check_points_per_decade must be at least 1, got "
                         f"{check_points_per_decade!r}")
    h = (t[-1] - t[0]) / (len(t) - 1)
    if np.max(np.abs(np.diff(t) - h)) > 1e-9 * max(abs(h), abs(t[-1])):
        raise InputError("time must be uniformly spaced")
    pos = check_labels("input", list(inputs), eq.inputs)
    U = np.zeros((len(t), len(eq.inputs)))
    for j, (name, v) in zip(pos, inputs.items(), strict=True):
        arr = np.asarray(v, dtype=float)
        if arr.shape != t.shape:
            raise InputError(f"input '{name}': samples must match the time grid {t.shape}, "
                             f"got {arr.shape}")
        U[:, j] = arr
    dU = np.gradient(U, h, axis=0)
    modes = modes if modes is not None else lowest_modes(eq, n_modes)
    tr = ModalTruncation(eq, modes)
    lam = modes.eigenvalues
    keep = lam.imag >= 0                                     # one member of each pair ...
    weight = np.where(lam[keep].imag > 0, 2.0, 1.0)          # ... counted twice (2 Re)
    lk = lam[keep]
    a_, g0, g1 = modal_gains(lk, h, "foh")
    R = U @ tr.psiF[keep][:, :tr.m].T                        # (L, r): ψ_kᵀ P u / a_k
    Zm = np.empty((len(t), len(lk)), dtype=complex)
    for i in range(len(lk)):
        # FOH: z_{j+1} = a z_j + (g0 − g1) r_j + g1 r_{j+1}, at rest at t_0
        Zm[:, i] = _first_order_scan(a_[i], g0[i] - g1[i], g1[i], R[:, i])
    # q = Σ φ z + E₀P u,  q' = Σ φ (λ z + b u) + E₀P u',
    # q'' = Σ φ (λ² z + λ b u + b u') + E₀P u''   (z' = λ z + b u, b = ψᵀP/a; sums over the
    # kept member of each pair, weight 2, real part)
    phi = modes.shapes[:, keep] * weight[None, :]
    E0P = tr.E0F[:, :tr.m]
    dR = dU @ tr.psiF[keep][:, :tr.m].T
    ddU = np.gradient(dU, h, axis=0)
    Yq, Yv, Ya = eq.output_q, eq.output_v, eq.output_a
    y = (Zm @ (Yq @ phi).T).real + U @ (Yq @ E0P).T
    if np.any(Yv):
        y += ((Zm * lk[None, :] + R) @ (Yv @ phi).T).real + dU @ (Yv @ E0P).T
    if np.any(Ya):
        y += ((Zm * (lk ** 2)[None, :] + R * lk[None, :] + dR) @ (Ya @ phi).T).real \
            + ddU @ (Ya @ E0P).T
    y += U @ eq.output_u.T + dU @ eq.output_du.T
    ds = xr.Dataset({name: xr.DataArray(y[:, o], dims=("time",),
                                        attrs={"units": eq.output_units[o]})
                     for o, name in enumerate(eq.outputs)},
                    coords={"time": xr.DataArray(t, dims=("time",), attrs={"units": "s"})})
    ds.attrs.update({"outputs": list(eq.outputs), "n_modes": int(len(lam)),
                     "memory_bytes": int(modes.attrs.get("memory_bytes", 0) + Zm.nbytes),
                     "method": "modal-truncation"})
    if estimate_error:
        bound, n_check = _truncation_error_in_time(eq, tr, U, h, int(check_points_per_decade))
        for o, name in enumerate(eq.outputs):
            ds[name].attrs["truncation_error_estimate"] = float(bound[o])
        peak = float(np.abs(y).max())
        ds.attrs["truncation_error_estimate_relative"] = (
            float(bound.max() / peak) if peak > 0 else 0.0)
        ds.attrs["error_check_frequencies"] = n_check
    ds.attrs["seconds"] = time.perf_counter() - t0
    return TimeResponse(ds)


def _truncation_error_in_time(eq: SecondOrder, tr: ModalTruncation, U: np.ndarray, h: float,
                              per_decade: int) -> tuple[np.ndarray, int]:
    """(estimated largest |error| of every output over the record, number of check
    frequencies): ``(1/π) ∫ Σ_j |ΔH_oj| |U_j| dω`` on the bins of a 2L-point FFT (module
    docstring, "Time-response error estimate")."""
    used = np.flatnonzero(np.any(U != 0.0, axis=0))
    p = len(eq.outputs)
    if len(used) == 0:
        return np.zeros(p), 0
    L = U.shape[0]
    spectrum = h * np.abs(np.fft.rfft(U[:, used], 2 * L, axis=0)).T          # (m_used, bins)
    w = 2 * np.pi * np.fft.rfftfreq(2 * L, h)
    dw = w[1] - w[0]
    w_lo = max(w[1], 0.25 * tr.rho)
    mag = np.zeros((p, len(used), len(w)))
    low = w < w_lo
    if np.any(low):
        _, est = tr.evaluate(1j * w[low])
        mag[:, :, low] = est[:, used, :]
    n_check = 0
    if w_lo < w[-1]:
        decades = np.log10(w[-1] / w_lo)
        n_check = max(96, int(np.ceil(per_decade * decades)) + 1)
        wc = np.geomspace(w_lo, w[-1], n_check)
        Z = _DynamicStiffness(eq)
        dH = np.abs(_direct(eq, Z, 1j * wc) - tr.evaluate(1j * wc)[0])[:, used, :]
        tiny = np.finfo(float).tiny
        logw = np.log(w[~low])
        for o in range(p):
            for j in range(len(used)):
                mag[o, j, ~low] = np.exp(np.interp(logw, np.log(wc),
                                                   np.log(dH[o, j] + tiny)))
    return (mag * spectrum[None, :, :]).sum(axis=(1, 2)) * dw / np.pi, n_check


def _first_order_scan(a: complex, b0: complex, b1: complex, r: np.ndarray) -> np.ndarray:
    """z with z_0 = 0 and z_{j+1} = a z_j + b0 r_j + b1 r_{j+1} (one scipy.signal.lfilter)."""
    from scipy.signal import lfilter

    forcing = (b0 * r[:-1] + b1 * r[1:]).astype(complex)    # drives step j → j + 1
    return np.concatenate([[0.0], lfilter([1.0], [1.0, -a], forcing)])
