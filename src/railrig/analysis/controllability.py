"""Controllability and observability of a system: per-mode PBH measures, Kalman decomposition.

Before a test is simulated the paper asks whether the object is controllable and observable with
the given excitations and sensors, "by bringing the equations to Kalman's canonical form and
examining the ranks of the matrices".  This module does that in a way that stays right on models
of hundreds of states:

* **Never** from the rank of the Kalman matrix ``[B, AB, …, Aⁿ⁻¹B]``: its columns grow like
  ``‖A‖ᵏ`` and its numerical rank is meaningless beyond about ten states (Paige 1981;
  ``docs/theory/controllability.md``).
* The system is first balanced by a diagonal similarity (``scipy.linalg.matrix_balance``, no
  permutation), ``A_b = S⁻¹ A S``, ``B_b = S⁻¹ B``, ``C_b = C S``; every input column and
  output row is then scaled to unit norm (controllability does not depend on input units).
* **Modal measures** ``|wᴴ b_j| / (‖w‖ ‖b_j‖)`` (left eigenvector ``w``, input column ``b_j``)
  and ``|c_i v| / (‖c_i‖ ‖v‖)`` (right eigenvector ``v``, output row ``c_i``), in balanced
  coordinates: 0 means "cannot excite / cannot see", 1 the best possible alignment.  They are
  the PBH test restricted to each mode's invariant subspace and decide, per mode, against
  ``max(tol, 1000 eps κ)``.
* **Clusters** of nearly equal eigenvalues (:data:`CLUSTER_RTOL`, or closer than their rounding
  uncertainty ``1000 eps ‖A_b‖ κ``: nearly defective pairs) and the zero eigenvalues of
  rigid-body motion are judged through their invariant subspace: moved to the top of the real
  Schur form (LAPACK ``dtrsen``), split off by a Sylvester equation (``dtrsyl``), the small pair
  decided by orthogonal staircases (:func:`_cluster_pieces`).
* **PBH distance** per eigenvalue λ: ``σ_n([A_b − λI, B_b]) / ‖[A_b, B_b]‖_F`` (and the dual
  ``[A − λI; C]``), the scaled distance to losing controllability at λ, reported for every
  mode up to ``pbh_limit`` states (it does not decide: slow modes of stiff models show tiny
  values there only because ‖A‖ is dominated by the stiff ones).
* **Kalman blocks** (:class:`StructureResult`): from the invariant subspaces of the judged
  modes and clusters, in balanced coordinates, orthogonalised along the nested invariant
  subspaces ``cno ⊂ c ⊂ c + no ⊂ all`` (order ``cno, co, ncno, nco``), each block's dimension
  a rank decision on the union (pivoted QR, :data:`_UNION_TOL`), never a count of columns:
  ``QᵀAQ`` is block upper triangular, ``QᵀB`` vanishes on ``ncno, nco`` and ``CQ`` on ``cno``,
  so ``C(sI − A)⁻¹B = C_co (sI − A_co)⁻¹ B_co``.
* **Orthogonal staircase** (controllability form, Van Dooren 1981; the algorithm of SLICOT
  AB01ND), a cross-check and the route of :func:`kalman_decomposition`: orthogonal Householder
  transformations bring ``(A_b, B_b)`` to ``[[A_c, A_12], [0, A_nc]]``, ``[B_c; 0]``, each rank
  decision an SVD of a small block.  The dual staircase on the controllable and on the
  uncontrollable part gives the four Kalman blocks in the order ``co, cno, nco, ncno``::

        A = [[A_co  0     A_13   A_14 ]      B = [B_co ]     C = [C_co 0 C_nco 0]
             [A_21  A_cno A_23   A_24 ]          [B_cno]
             [0     0     A_nco  0    ]          [0    ]
             [0     0     A_43   A_ncno]]        [0    ]

  and ``C(sI − A)⁻¹B = C_co (sI − A_co)⁻¹ B_co``.  Its rank decisions lose accuracy when very
  slow and very stiff modes mix (the coach on its wheels), hence the modal route first.

"Driven as given": an ``input_combination`` matrix ``G`` (selected inputs × signals) makes the
inputs ``u = G s``; e.g. ``"in-phase"`` drives every selected actuator with one signal, the way a
stand often runs, and a symmetric vehicle then cannot be made to roll, sway or twist.

The Gramians are in :mod:`railrig.analysis.gramians`, the ranking of candidate actuators and
sensors in :mod:`railrig.analysis.placement`, the weakly coupled subsystems in
:mod:`railrig.analysis.coupling`; :mod:`railrig.analysis.structure` gathers them all.
"""

from __future__ import annotations

import dataclasses
import textwrap
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.optimize import linear_sum_assignment
from scipy.sparse.csgraph import connected_components

from ..equations.statespace import StateSpace, as_system
from ..errors import AnalysisError, InputError, LabelError
from ..model import Model
from .modal import ModalResult, modal_analysis
from .numerics import balancing_scale, one_thread, schur_eigenvalues

__all__ = [
    "RANK_TOL",
    "ModeStructure",
    "KalmanDecomposition",
    "StructureResult",
    "balance",
    "combine_inputs",
    "controllable_subspace",
    "kalman_decomposition",
    "pbh",
    "structure_analysis",
]

RANK_TOL = 1e-8
"""Default relative rank tolerance.  Structural zeros (symmetry, a sensor at a node) come out of
balanced, unit-scaled matrices at ~n·eps ≈ 1e-14 relative to ‖[A, B]‖; genuine weak coupling in
railway models (near-repeated symmetric pairs split by 1e-6 relative) is far above 1e-8, so this
value separates the two with orders of magnitude to spare on either side."""

_INTERSECTION_TOL = 1e-8  # 1 − cos θ below this (θ < 1.4e-4 rad): the subspaces share a direction


# --------------------------------------------------------------------------- helpers
def combine_inputs(system: StateSpace, inputs: list[str] | None = None,
                   combination: np.ndarray | str | None = None,
                   signal_names: list[str] | None = None, outputs: list[str] | None = None,
                   ) -> StateSpace:
    """The system with selected inputs driven by combined signals ``u = G s``.

    Parameters
    ----------
    system : StateSpace
    inputs, outputs : list of str, optional
        Names of the inputs (actuators) and outputs (sensors) to keep; all when ``None``.
    combination : (n_selected_inputs, n_signals) array, "in-phase" or None
        ``G``: column ``j`` gives the weight of each selected input in signal ``j``
        (dimensionless; +1 = same sign).  ``"in-phase"`` is one column of ones: every selected
        input follows one signal.  ``None`` keeps the inputs independent.
    signal_names : list of str, optional
        Names of the signals (default ``signal_1`` … or ``in-phase(rig_z_1L…rig_z_4R)``).

    Returns
    -------
    StateSpace
        Inputs are the signals; ``B ← B G``, ``D ← D G``, ``D1 ← D1 G``.

    Raises
    ------
    LabelError
        Unknown input or output names.
    InputError
        A combination matrix with the wrong number of rows.
    """
    sel = system.select(inputs=inputs, outputs=outputs)
    if combination is None:
        return sel
    m = len(sel.inputs)
    if isinstance(combination, str):
        if combination != "in-phase":
            raise InputError(f"input combination '{combination}': expected 'in-phase' or a "
                             "matrix (selected inputs × signals)")
        G = np.ones((m, 1))
        names = signal_names or [f"in-phase({_span(sel.inputs)})"]
    else:
        G = np.asarray(combination, dtype=float)
        if G.ndim == 1:
            G = G[:, None]
        if G.shape[0] != m:
            raise InputError(f"input combination has {G.shape[0]} rows; expected one per "
                             f"selected input ({m}: {', '.join(sel.inputs)})")
        names = signal_names or [f"signal_{j + 1}" for j in range(G.shape[1])]
    if len(names) != G.shape[1]:
        raise InputError(f"{len(names)} signal names for {G.shape[1]} signals")
    units = {u for u in sel.input_units}
    unit = units.pop() if len(units) == 1 else ""
    meta = dict(sel.meta)
    meta["input_combination"] = {"inputs": list(sel.inputs), "matrix": G.tolist()}
    return dataclasses.replace(sel, B=sel.B @ G, D=sel.D @ G, D1=sel.D1 @ G,
                               inputs=tuple(names), input_units=(unit,) * G.shape[1], meta=meta)


def _span(names) -> str:
    names = list(names)
    if len(names) <= 2:
        return ", ".join(names)
    return f"{names[0]}…{names[-1]}"


@dataclass(frozen=True, eq=False)
class Balanced:
    """A diagonally balanced, unit-scaled copy of ``(A, B, C)``: ``A_b = S⁻¹ A S``."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    scale: np.ndarray  # S (diagonal), state scaling
    input_scale: np.ndarray  # ‖B_b column‖ before normalising
    output_scale: np.ndarray  # ‖C_b row‖ before normalising
    norm_ab: float  # ‖[A_b, B_b]‖_F
    norm_ac: float  # ‖[A_b; C_b]‖_F


def balance(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> Balanced:
    """Balance ``A`` by a diagonal similarity and scale ``B`` columns and ``C`` rows to unit norm.

    Zero columns / rows stay zero (scale 1).  Powers of two are used, so the balancing is exact.
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    if n == 0:
        raise AnalysisError("the system has no states")
    s = balancing_scale(A)
    Ab = A * (1.0 / s)[:, None] * s[None, :]
    Bb = np.asarray(B, dtype=float) / s[:, None]
    Cb = np.asarray(C, dtype=float) * s[None, :]
    bs = np.linalg.norm(Bb, axis=0)
    bs[bs == 0] = 1.0
    cs = np.linalg.norm(Cb, axis=1)
    cs[cs == 0] = 1.0
    Bb = Bb / bs[None, :]
    Cb = Cb / cs[:, None]
    nab = float(np.sqrt(np.sum(Ab**2) + np.sum(Bb**2))) or 1.0
    nac = float(np.sqrt(np.sum(Ab**2) + np.sum(Cb**2))) or 1.0
    return Balanced(Ab, Bb, Cb, s, bs, cs, nab, nac)


def _reflect(M: np.ndarray, v: np.ndarray, k: int, side: str) -> None:
    """Apply the Householder reflector ``H = I − 2 v vᵀ`` acting on indices ``k:`` in place."""
    if side == "left":
        M[k:, :] -= 2.0 * np.outer(v, v @ M[k:, :])
    else:
        M[:, k:] -= 2.0 * np.outer(M[:, k:] @ v, v)


def _householder(x: np.ndarray) -> np.ndarray | None:
    nx = np.linalg.norm(x)
    if nx == 0.0:
        return None
    v = x.copy()
    v[0] += (np.sign(x[0]) or 1.0) * nx
    nv = np.linalg.norm(v)
    return v / nv if nv > 0 else None


def staircase(A: np.ndarray, B: np.ndarray, tol_abs: float):
    """Orthogonal controllability staircase of ``(A, B)``.

    Returns ``(nc, T, At, blocks)`` with ``At = Tᵀ A T = [[A_c, A_12], [0, A_nc]]`` (the first
    ``nc`` columns of ``T`` span the controllable subspace) and the sizes of the staircase
    blocks.  Each rank decision is an SVD of the current (tall, thin) block with singular values
    compared to ``tol_abs``.
    """
    n = A.shape[0]
    if B.ndim == 2 and B.shape[1] == 1 and n > 2:
        return _staircase_single(A, B[:, 0], tol_abs)
    At = np.array(A, dtype=float, copy=True)
    T = np.eye(n)
    k = 0
    blocks: list[int] = []
    blk = np.array(B, dtype=float, copy=True)
    while k < n and blk.size:
        U, s, _ = sla.svd(blk, full_matrices=False, lapack_driver="gesvd")
        r = int(np.sum(s > tol_abs))
        if r == 0:
            break
        Ur = U[:, :r].copy()
        # Householder QR of Ur: the first r columns of Q span range(Ur)
        for i in range(r):
            v = _householder(Ur[i:, i])
            if v is None:
                continue
            Ur[i:, :] -= 2.0 * np.outer(v, v @ Ur[i:, :])
            _reflect(At, v, k + i, "left")
            _reflect(At, v, k + i, "right")
            _reflect(T, v, k + i, "right")
        blocks.append(r)
        blk = At[k + r:, k:k + r]
        k += r
    return k, T, At, blocks


def _staircase_single(A: np.ndarray, b: np.ndarray, tol_abs: float):
    """The staircase of a single input: an orthogonal Hessenberg reduction started at ``b``.

    With one input every staircase block is one column, and the staircase is the Householder
    reduction to upper Hessenberg form of ``H₀ A H₀`` (``H₀`` the reflector taking ``b`` to
    ``∓‖b‖ e₁``; LAPACK ``dgehrd``, blocked, keeps ``e₁``): the k-th staircase decision is
    the subdiagonal ``|h_{k+1,k}|``, the norm of the column the Householder loop of
    :func:`staircase` would test.  The controllable dimension is the position of the first
    subdiagonal at or below ``tol_abs`` (``0`` when ``‖b‖`` is).
    """
    n = A.shape[0]
    A = np.asarray(A, dtype=float)
    v = _householder(np.asarray(b, dtype=float))
    if v is None or np.linalg.norm(b) <= tol_abs:
        return 0, np.eye(n), A.copy(), []
    A1 = A - 2.0 * np.outer(v, v @ A)
    A1 -= 2.0 * np.outer(A1 @ v, v)
    H, Q = sla.hessenberg(A1, calc_q=True)
    T = Q - 2.0 * np.outer(v, v @ Q)  # H₀ Q: first column ∝ b
    small = np.flatnonzero(np.abs(np.diag(H, -1)) <= tol_abs)
    nc = int(small[0]) + 1 if small.size else n
    return nc, T, H, [1] * nc


def controllable_subspace(A: np.ndarray, B: np.ndarray, tol: float = RANK_TOL):
    """Dimension and orthonormal basis (in balanced coordinates) of the controllable subspace.

    Returns ``(nc, T, balanced)``: ``T[:, :nc]`` spans the controllable subspace of
    ``(A_b, B_b)``; in the original coordinates it is spanned by ``S T[:, :nc]``.
    """
    bal = balance(A, B, np.zeros((0, A.shape[0])))
    nc, T, _, _ = staircase(bal.A, bal.B, tol * bal.norm_ab)
    return nc, T, bal


# --------------------------------------------------------------------------- PBH
def pbh(A: np.ndarray, M: np.ndarray, eigenvalue: complex, *, dual: bool = False) -> np.ndarray:
    """Singular values of ``[A − λI, M]`` (or ``[A − λI; M]`` with ``dual=True``), descending.

    The caller divides by ``‖[A, M]‖_F`` for the scaled PBH criterion; ``A``, ``M`` should be
    balanced (see :func:`balance`).  The last singular value measures the distance to losing
    controllability (observability) at λ; the number below the tolerance is the rank deficiency.
    """
    n = A.shape[0]
    shifted = A.astype(complex) - eigenvalue * np.eye(n)
    mat = np.vstack([shifted, M]) if dual else np.hstack([shifted, M])
    s = sla.svdvals(mat)
    return s[:n]


# --------------------------------------------------------------------------- results
@dataclass(frozen=True, eq=False)
class ModeStructure:
    """Controllability and observability of one mode (an eigenvalue pair, a real one, or λ = 0).

    Attributes
    ----------
    number : int or None
        Mode number of :func:`railrig.modal_analysis` (oscillatory modes), ``None`` otherwise.
    kind : {"oscillatory", "real", "rigid"}
    eigenvalue : complex
        1/s (``Im ≥ 0``).
    label : str
    natural_frequency_hz : float
    pbh_controllability, pbh_observability : float
        ``σ_n([A_b − λI, B_b]) / ‖[A_b, B_b]‖_F`` and the dual (dimensionless, 0 … ~1).
    controllability_deficiency, observability_deficiency : int
        How many singular values fall below the tolerance (≥ 2 only for repeated eigenvalues).
    modal_controllability : dict
        Input (signal) name → ``|wᴴ b_j| / (‖w‖ ‖b_j‖)``.
    modal_observability : dict
        Output name → ``|c_i v| / (‖c_i‖ ‖v‖)``.
    controllable, observable : bool
    block : {"co", "cno", "nco", "ncno"}
    """

    number: int | None
    kind: str
    eigenvalue: complex
    label: str
    natural_frequency_hz: float
    pbh_controllability: float
    pbh_observability: float
    controllability_deficiency: int
    observability_deficiency: int
    modal_controllability: dict[str, float]
    modal_observability: dict[str, float]
    controllable: bool
    observable: bool

    @property
    def block(self) -> str:
        return ("c" if self.controllable else "nc") + ("o" if self.observable else "no")

    @property
    def name(self) -> str:
        if self.number is not None:
            return f"mode {self.number} ({self.label})"
        return self.label

    def to_dict(self) -> dict[str, Any]:
        return {
            "number": self.number, "kind": self.kind,
            "eigenvalue": [float(self.eigenvalue.real), float(self.eigenvalue.imag)],
            "label": self.label, "natural_frequency_hz": self.natural_frequency_hz,
            "pbh_controllability": self.pbh_controllability,
            "pbh_observability": self.pbh_observability,
            "modal_controllability": self.modal_controllability,
            "modal_observability": self.modal_observability,
            "controllable": self.controllable, "observable": self.observable,
            "block": self.block,
        }


@dataclass(frozen=True, eq=False)
class KalmanDecomposition:
    """Orthogonal Kalman canonical form.

    ``x_b = T z`` with ``z`` ordered as :attr:`order`; ``A = Tᵀ A_b T`` … (see the module
    docstring for the block patterns).  The staircase route (:func:`kalman_decomposition`)
    and the modal route of :func:`structure_analysis` both work in balanced, unit-scaled
    coordinates, ``x = S T z`` (inputs and outputs scaled by ``input_scale``,
    ``output_scale``).

    Attributes
    ----------
    dimensions : dict
        ``{"co": n_co, "cno": …, "nco": …, "ncno": …}`` (states).
    A, B, C : ndarray
        The transformed balanced, unit-scaled matrices.
    T : ndarray
        Orthogonal (n × n).
    scale : ndarray
        ``S``: the diagonal balancing.
    block_eigenvalues : dict
        Eigenvalues (1/s) of each diagonal block.
    residual : float
        Largest structural zero of the pattern, relative to ‖A‖ (a check of the decomposition).
    """

    dimensions: dict[str, int]
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    T: np.ndarray
    scale: np.ndarray
    input_scale: np.ndarray
    output_scale: np.ndarray
    block_eigenvalues: dict[str, np.ndarray]
    residual: float
    order: tuple[str, ...] = ("co", "cno", "nco", "ncno")

    def slices(self) -> dict[str, slice]:
        """Where each block sits among the transformed states (in :attr:`order`)."""
        out, k = {}, 0
        for key in self.order:
            out[key] = slice(k, k + self.dimensions[key])
            k += self.dimensions[key]
        return out

    def minimal(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A_co, B_co, C_co)`` in the original input and output units.

        ``C_co (sI − A_co)⁻¹ B_co`` equals ``C (sI − A)⁻¹ B`` of the analysed system.
        """
        s = self.slices()["co"]
        return (self.A[s, s], self.B[s] * self.input_scale[None, :],
                self.C[:, s] * self.output_scale[:, None])


def kalman_decomposition(A: np.ndarray, B: np.ndarray, C: np.ndarray,
                         tol: float = RANK_TOL) -> KalmanDecomposition:
    """The four-block orthogonal Kalman decomposition of ``(A, B, C)``.

    Parameters
    ----------
    A, B, C : ndarray
        State, input and output matrices (SI units; any consistent set).
    tol : float
        Relative rank tolerance of every staircase decision (see :data:`RANK_TOL`).

    Returns
    -------
    KalmanDecomposition
    """
    bal = balance(A, B, C)
    n = bal.A.shape[0]
    nc, T1, A1, _ = staircase(bal.A, bal.B, tol * bal.norm_ab)
    C1 = bal.C @ T1
    tol_o = tol * bal.norm_ac
    parts = []
    dims = {}
    for key, sl in (("c", slice(0, nc)), ("nc", slice(nc, n))):
        Ap = A1[sl, sl]
        Cp = C1[:, sl]
        if Ap.shape[0] == 0:
            parts.append(np.zeros((0, 0)))
            dims[key + "o"], dims[key + "no"] = 0, 0
            continue
        no, To, _, _ = staircase(Ap.T, Cp.T, tol_o)
        parts.append(To)
        dims[key + "o"], dims[key + "no"] = no, Ap.shape[0] - no
    T = T1 @ sla.block_diag(*parts) if n else T1
    Ak = T.T @ bal.A @ T
    Bk = T.T @ bal.B
    Ck = bal.C @ T
    dimensions = {"co": dims["co"], "cno": dims["cno"], "nco": dims["nco"], "ncno": dims["ncno"]}
    dec = KalmanDecomposition(dimensions, Ak, Bk, Ck, T, bal.scale, bal.input_scale,
                              bal.output_scale, {}, 0.0)
    sl = dec.slices()
    zeros = [Ak[sl["nco"], sl["co"]], Ak[sl["nco"], sl["cno"]], Ak[sl["ncno"], sl["co"]],
             Ak[sl["ncno"], sl["cno"]], Ak[sl["co"], sl["cno"]], Ak[sl["nco"], sl["ncno"]],
             Bk[sl["nco"]], Bk[sl["ncno"]], Ck[:, sl["cno"]], Ck[:, sl["ncno"]]]
    scale = float(np.abs(Ak).max(initial=0.0)) or 1.0
    resid = max((float(np.abs(z).max(initial=0.0)) for z in zeros), default=0.0) / scale
    eigs = {key: np.linalg.eigvals(Ak[s, s]) if s.stop > s.start else np.zeros(0, complex)
            for key, s in sl.items()}
    return dataclasses.replace(dec, block_eigenvalues=eigs, residual=resid)


@dataclass(frozen=True, eq=False)
class StructureResult:
    """Controllability and observability of a system with given inputs and outputs.

    Attributes
    ----------
    system : StateSpace
        The analysed system (selected and combined inputs, selected outputs).
    modes : tuple of ModeStructure
        Oscillatory modes, real eigenvalues and (if any) the rigid-body eigenvalue λ = 0.
    controllable_dimension, observable_dimension : int
        States, from the orthogonal staircases.
    kalman : KalmanDecomposition
    tol : float
        Relative rank tolerance used.
    """

    system: StateSpace
    modes: tuple[ModeStructure, ...]
    controllable_dimension: int
    observable_dimension: int
    kalman: KalmanDecomposition
    tol: float
    modal: ModalResult = field(repr=False)
    staircase_controllable_dimension: int = -1
    staircase_observable_dimension: int = -1

    @property
    def n_states(self) -> int:
        return self.system.n_states

    @property
    def is_controllable(self) -> bool:
        return self.controllable_dimension == self.n_states

    @property
    def is_observable(self) -> bool:
        return self.observable_dimension == self.n_states

    @property
    def uncontrollable_modes(self) -> tuple[ModeStructure, ...]:
        return tuple(m for m in self.modes if not m.controllable)

    @property
    def unobservable_modes(self) -> tuple[ModeStructure, ...]:
        return tuple(m for m in self.modes if not m.observable)

    def mode(self, number: int) -> ModeStructure:
        for m in self.modes:
            if m.number == number:
                return m
        raise LabelError(f"no oscillatory mode {number}; modes are 1.."
                         f"{sum(m.number is not None for m in self.modes)}")

    def verdict(self) -> str:
        """Plain sentences for people."""
        ins = _span(self.system.inputs) or "(none)"
        outs = _span(self.system.outputs) or "(none)"
        given = " driven as given" if "input_combination" in self.system.meta else ""
        lines = []
        unc = self.uncontrollable_modes
        if unc:
            lines += _listed(unc, f"cannot be excited by the inputs {ins}{given}")
        else:
            lines.append(f"Every mode can be excited by the inputs {ins}{given}.")
        uno = self.unobservable_modes
        if uno:
            lines += _listed(uno, f"cannot be seen by the outputs {outs}")
        else:
            lines.append(f"Every mode can be seen by the outputs {outs}.")
        d = self.kalman.dimensions
        lines.append(f"Kalman decomposition of the {self.n_states} states:")
        lines.append(f"  controllable and observable {d['co']}, controllable unobservable "
                     f"{d['cno']}, uncontrollable observable {d['nco']}, neither {d['ncno']}.")
        sc = self.staircase_controllable_dimension
        if sc >= 0 and sc != self.controllable_dimension:
            lines.append(f"Cross-check: the orthogonal staircase finds {sc} controllable states "
                         f"(modal tests {self.controllable_dimension}); the staircase's rank "
                         "decisions lose accuracy when slow and very stiff modes mix "
                         f"(tolerance {self.tol:g}).")
        return "\n".join(w for line in lines
                         for w in (textwrap.wrap(line, 96, subsequent_indent="  ",
                                                 break_on_hyphens=False)
                                   if len(line) > 96 else [line]))

    def table(self) -> str:
        """Verdict and a per-mode table."""
        lines = [f"structure of '{self.system.name}': {self.n_states} states, "
                 f"{len(self.system.inputs)} input signal(s), {len(self.system.outputs)} "
                 f"output(s)", "", self.verdict(), "",
                 f"{'mode':>5}  {'f_n [Hz]':>9}  {'PBH ctrb':>9}  {'PBH obsv':>9}  "
                 f"{'modal c':>8}  {'modal o':>8}  block  label", "-" * 90]
        for m in self.modes:
            mc = max(m.modal_controllability.values(), default=0.0)
            mo = max(m.modal_observability.values(), default=0.0)
            num = str(m.number) if m.number is not None else "-"
            lines.append(f"{num:>5}  {m.natural_frequency_hz:9.4f}  {m.pbh_controllability:9.2e}"
                         f"  {m.pbh_observability:9.2e}  {mc:8.2e}  {mo:8.2e}  {m.block:5}  "
                         f"{m.label}")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (``railrig structure --format json``)."""

        def brief(m: ModeStructure) -> dict[str, Any]:
            return {"number": m.number, "eigenvalue": [float(m.eigenvalue.real),
                                                       float(m.eigenvalue.imag)],
                    "label": m.label, "natural_frequency_hz": m.natural_frequency_hz}

        return {
            "model": self.system.name,
            "n_states": self.n_states,
            "inputs": list(self.system.inputs),
            "outputs": list(self.system.outputs),
            "input_combination": self.system.meta.get("input_combination"),
            "tolerance": self.tol,
            "controllable_dimension": self.controllable_dimension,
            "observable_dimension": self.observable_dimension,
            "kalman_blocks": dict(self.kalman.dimensions),
            "kalman_residual": self.kalman.residual,
            "staircase_controllable_dimension": self.staircase_controllable_dimension,
            "staircase_observable_dimension": self.staircase_observable_dimension,
            "uncontrollable_modes": [brief(m) for m in self.uncontrollable_modes],
            "unobservable_modes": [brief(m) for m in self.unobservable_modes],
            "modes": [m.to_dict() for m in self.modes],
            "verdict": self.verdict(),
        }


def _states(m: ModeStructure) -> int:
    return 2 if m.kind == "oscillatory" else 1


def _listed(modes, what: str) -> list[str]:
    """A sentence about a few modes, or a heading and one line per mode for many (a verdict
    on 30 modes in one sentence is unreadable)."""
    if len(modes) <= 3:
        return [f"{_names(modes)} {what}."]
    n = sum(m.number is not None for m in modes)
    rest = len(modes) - n
    lines = [f"{n} modes" + (f" and {rest} non-oscillatory part(s)" if rest else "")
             + f" {what}:"]
    for m in modes:
        num = f"{m.number:>4}" if m.number is not None else "   -"
        lines.append(f"  {num}  {m.label}")
    return lines


def _names(modes) -> str:
    named = [m for m in modes if m.number is not None]
    other = [m for m in modes if m.number is None]
    parts = [f"{m.number} ({m.label})" for m in named]
    text = ""
    if parts:
        text = ("Mode " if len(parts) == 1 else "Modes ") + (
            parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " and " + parts[-1])
    if other:
        extra = ", ".join(m.label for m in other)
        text = f"{text} and {extra}" if text else extra[0].upper() + extra[1:]
    return text


# --------------------------------------------------------------------------- main entry
def structure_analysis(source: Model | StateSpace, *, inputs: list[str] | None = None,
                       outputs: list[str] | None = None,
                       input_combination: np.ndarray | str | None = None,
                       signal_names: list[str] | None = None, tol: float = RANK_TOL,
                       speed: float | None = None, pbh_limit: int = 300,
                       label_all: bool | None = None) -> StructureResult:
    """Which modes the chosen inputs can excite and the chosen outputs can see.

    Decision per mode: the modal measure ``μ = max_j |wᴴ b_j| / (‖w‖ ‖b_j‖)`` in balanced,
    unit-scaled coordinates is compared with ``max(tol, 1000 eps κ)``, ``κ`` the eigenvalue
    condition number (an eigenvector computed in floating point is accurate to ~eps κ, so a
    structural zero of μ comes out at that level).  For a simple eigenvalue this is the PBH
    test restricted to the mode's invariant subspace, free of the frequency spread that makes
    the global ratio ``σ_n([A_b − λI, B_b]) / ‖[A_b, B_b]‖_F`` (also reported, as the distance
    to uncontrollability) tiny for slow modes of stiff models.  Clusters of nearly equal
    eigenvalues and the zero eigenvalue of rigid-body motion (a Jordan block) are judged
    through their invariant subspaces (see the module docstring).  The Kalman blocks are then
    built from the invariant subspaces by rank decisions on their union; the orthogonal
    staircase dimension is given as a cross-check.

    Parameters
    ----------
    source : Model or StateSpace
    inputs, outputs : list of str, optional
        Names of the actuators and sensors to judge (all when ``None``).
    input_combination : array, "in-phase" or None
        Inputs driven as given, ``u = G s`` (see :func:`combine_inputs`).
    signal_names : list of str, optional
    tol : float
        Relative tolerance of the decisions (:data:`RANK_TOL`).
    speed : float, optional
        m/s, when ``source`` is a model with speed-dependent terms.
    pbh_limit : int
        The global PBH distance costs one SVD of an n × (n + m) matrix per mode, O(n⁴) in all;
        above this many states it is reported only for λ = 0 (``nan`` for the other modes).
        The decisions do not depend on it.
    label_all : bool, optional
        Label every oscillatory mode (:func:`railrig.modal_analysis`), or only those the verdict
        names (uncontrollable or unobservable; the others keep the label ``"mode K"``).  The
        default labels every mode up to ``pbh_limit`` states: the labelling of hundreds of
        modes costs about as much as the eigendecomposition.  Decisions do not depend on it.

    Returns
    -------
    StructureResult

    Examples
    --------
    >>> import railrig
    >>> from railrig.analysis.structure import structure_analysis
    >>> res = structure_analysis(railrig.load_model("coach-on-stand"),
    ...                          input_combination="in-phase")
    >>> res.mode(1).controllable          # lower sway: antisymmetric, no in-phase excitation
    False
    """
    base = as_system(source, speed)
    system = combine_inputs(base, inputs, input_combination, signal_names, outputs)
    with one_thread():
        return _analyse(base, system, tol, pbh_limit, label_all)


def _analyse(base: StateSpace, system: StateSpace, tol: float, pbh_limit: int,
             label_all: bool | None) -> StructureResult:
    if label_all is None:
        label_all = base.n_states <= pbh_limit
    modal = modal_analysis(base, labels=bool(label_all))
    bal = balance(system.A, system.B, system.C)
    nc_stair, _, _, _ = staircase(bal.A, bal.B, tol * bal.norm_ab)
    no_stair, _, _, _ = staircase(bal.A.T, bal.C.T, tol * bal.norm_ac)
    entries = _entries(modal)
    results, groups = _judge(entries, bal, modal, system, tol, system.n_states <= pbh_limit)
    if not label_all:
        named = {r.number for r in results
                 if r.number is not None and not (r.controllable and r.observable)}
        modal = modal_analysis(base, labels=named,
                               eigen=(modal.eigenvalues, modal.left, modal.right))
        results = [dataclasses.replace(r, label=modal.mode(r.number).label)
                   if r.number in named else r for r in results]
    kal = _flag_decomposition(bal, groups)
    nc = kal.dimensions["co"] + kal.dimensions["cno"]
    no = kal.dimensions["co"] + kal.dimensions["nco"]
    return StructureResult(system, tuple(results), nc, no, kal, tol, modal, nc_stair, no_stair)


CLUSTER_RTOL = 1e-6
"""Modes whose eigenvalues differ by less than this × |λ| are judged together: their individual
eigenvectors are mixed by rounding (by ~eps‖A‖/gap), only their common invariant subspace is
well defined.  Eigenvalues closer than ``1000 eps ‖A_b‖_F κ`` (κ the larger condition number) are
joined as well: that is their own rounding uncertainty, and it catches nearly defective pairs
(κ ~ 1/sqrt(eps)) whose split is far above ``CLUSTER_RTOL``."""

_UNION_TOL = 1e-10
"""Rank decision on the union of the unit-norm basis columns of all judged subspaces: a column
whose component outside the span of the previous ones is below this is not a new direction.
Eigenvectors are accurate to ~eps κ (1e-11 for κ = 1e5); genuinely independent modes of the
library models stay above 1e-6, nearly defective pairs not recognised as a cluster below 1e-8."""


@dataclass(frozen=True)
class _Entry:
    number: int | None
    kind: str
    eigenvalue: complex
    label: str
    natural_frequency_hz: float
    indices: tuple[int, ...]  # positions in ModalResult.eigenvalues (a pair: λ and its conjugate)

    @property
    def states(self) -> int:
        return len(self.indices)


def _entries(modal: ModalResult) -> list[_Entry]:
    """Oscillatory modes, real eigenvalues and the rigid-body zero cluster, each once."""
    lam = modal.eigenvalues
    zero = modal.spectrum.zero                      # the one rule of railrig.equations.spectrum
    neg = np.flatnonzero((lam.imag < -modal.spectrum.tolerance) & ~zero)  # as modal sorts them
    pos = np.array([m.index for m in modal.modes], dtype=int)
    partner: dict[int, int] = {}
    if pos.size and neg.size:
        cost = np.abs(lam[pos][:, None] - np.conj(lam[neg])[None, :])
        r, c = linear_sum_assignment(cost)
        partner = {int(pos[i]): int(neg[j]) for i, j in zip(r, c, strict=True)}
    out = []
    for m in modal.modes:
        idx = (m.index, partner[m.index]) if m.index in partner else (m.index,)
        out.append(_Entry(m.number, "oscillatory", complex(m.eigenvalue), m.label,
                          m.natural_frequency_hz, idx))
    for r_ in modal.real_modes:
        out.append(_Entry(None, "real", complex(r_.eigenvalue),
                          f"real eigenvalue {r_.eigenvalue:.4g} 1/s ({r_.label})", 0.0,
                          (r_.index,)))
    zero_idx = np.flatnonzero(zero)
    if zero_idx.size:
        out.append(_Entry(None, "rigid", 0j,
                          f"rigid-body motion (λ = 0, {zero_idx.size} states)", 0.0,
                          tuple(int(i) for i in zero_idx)))
    return out


def _clusters(entries: list[_Entry], kappa: np.ndarray, norm_a: float) -> list[np.ndarray]:
    """Groups of entries (positions into ``entries``) whose eigenvalues cannot be told apart."""
    k = len(entries)
    if k == 0:
        return []
    lam = np.array([e.eigenvalue for e in entries])
    kap = np.array([0.0 if e.kind == "rigid" else kappa[e.indices[0]] for e in entries])
    dist = np.abs(lam[:, None] - lam[None, :])
    big = np.maximum(np.abs(lam)[:, None], np.abs(lam)[None, :])
    eps = np.finfo(float).eps
    reach = np.maximum(CLUSTER_RTOL * big, 1e3 * eps * norm_a * np.maximum(kap[:, None],
                                                                           kap[None, :]))
    adj = dist <= reach  # the rigid entry holds every zero eigenvalue (railrig.equations.spectrum)
    _, comp = connected_components(sp.csr_array(adj), directed=False)
    return [np.flatnonzero(comp == g) for g in range(int(comp.max()) + 1)]


def _cluster_pieces(select: np.ndarray, schur, bal: Balanced, tol: float):
    """Kalman pieces of the invariant subspace of the selected Schur eigenvalues.

    The selected eigenvalues are moved to the top of the real Schur form (LAPACK ``dtrsen``),
    ``A_b Z = Z T`` with ``T = [[T11, T12], [0, T22]]``; the Sylvester equation
    ``T11 R − R T22 = −T12`` (``dtrsyl``) block-diagonalises it, so the right basis is
    ``X = Z[:, :m]`` and the left one ``Yᵀ = [I, −R] Zᵀ`` (``YᵀX = I``).  Controllability of
    the cluster's eigenvalues is that of the small pair ``(T11, YᵀB_b)`` (PBH: ``T22 − λI`` is
    invertible there), observability that of ``(T11, C_b X)``; both are decided by orthogonal
    staircases of the small pair.  Returns ``(m, pieces, dims)``: ``pieces[key]`` are basis
    columns in balanced coordinates for ``key`` in ``cno, co, ncno, nco`` whose nested sums
    are the cluster's ``c ∩ no``, ``c``, ``c + no`` and all of it.
    """
    from scipy.linalg.lapack import dtrsen, dtrsyl

    T, Z = schur
    ts, qs, _, _, m, _, _, info = dtrsen(select.astype(np.int32), T, Z, job="N")
    if info != 0:
        raise AnalysisError(f"reordering the Schur form for a cluster of {int(select.sum())} "
                            f"eigenvalues failed (LAPACK dtrsen info {info}): the cluster is "
                            "too close to the rest of the spectrum")
    m = int(m)
    n = ts.shape[0]
    X = qs[:, :m]
    T11 = ts[:m, :m]
    if m < n:
        Rs, scale, info = dtrsyl(T11, ts[m:, m:], -ts[:m, m:], isgn=-1)
        if info < 0:  # pragma: no cover - argument error
            raise AnalysisError(f"LAPACK dtrsyl failed (info {info})")
        Yt = X.T - (Rs / scale) @ qs[:, m:].T
    else:
        Yt = X.T
    kappa = float(np.linalg.norm(Yt, 2))  # ‖X‖ = 1: the norm of the spectral projector
    eps = np.finfo(float).eps
    floor = max(tol, 1e3 * eps * kappa)
    rho = float(np.linalg.norm(T11, 2)) or 1.0
    Ts = T11 / rho
    Bs = (Yt @ bal.B) / kappa  # a simple eigenvalue: the modal measure |wᴴb| / ‖w‖
    Cs = bal.C @ X  # a simple eigenvalue: |c v| / ‖v‖
    nc, Tc, _, _ = staircase(Ts, Bs, floor)
    nob, To, _, _ = staircase(Ts.T, Cs.T, floor)
    Vc, Vno = Tc[:, :nc], To[:, nob:]
    if nc and Vno.shape[1]:
        U, cos, Yh = np.linalg.svd(Vc.T @ Vno)
        k_int = int(np.sum(cos > 1.0 - _INTERSECTION_TOL))
        cno, co = Vc @ U[:, :k_int], Vc @ U[:, k_int:]
        ncno = Vno @ Yh.T[:, k_int:]
    else:
        cno, co, ncno = np.zeros((m, 0)), Vc, Vno
    span = np.hstack([cno, co, ncno])
    Uf, sv, _ = np.linalg.svd(span, full_matrices=True)
    r = int(np.sum(sv > 1.0 - _INTERSECTION_TOL)) if span.shape[1] else 0
    nco = Uf[:, r:]
    pieces = {"cno": cno, "co": co, "ncno": ncno, "nco": nco}
    dims = {k: v.shape[1] for k, v in pieces.items()}
    return m, {k: X @ v for k, v in pieces.items()}, dims


def _judge(entries: list[_Entry], bal: Balanced, modal: ModalResult, system: StateSpace,
           tol: float, full_pbh: bool = True):
    """Verdicts per entry and the invariant subspaces of each Kalman block.

    Modal measures for every eigenvalue in one product each (balanced coordinates: left
    vectors ``S w``, right vectors ``S⁻¹ v``); an isolated mode is decided by its measure, a
    cluster (and the rigid-body zero cluster) by :func:`_cluster_pieces`.
    """
    s = bal.scale
    eps = np.finfo(float).eps
    W = s[:, None] * modal.left
    V = modal.right / s[:, None]
    wn = np.linalg.norm(W, axis=0)
    vn = np.linalg.norm(V, axis=0)
    wn[wn == 0] = 1.0
    vn[vn == 0] = 1.0
    kappa = wn * vn / np.maximum(np.abs(np.sum(np.conj(W) * V, axis=0)), np.finfo(float).tiny)
    MC = np.abs(W.conj().T @ bal.B) / wn[:, None]  # eigenvalue × input
    MO = (np.abs(bal.C @ V) / vn[None, :]).T  # eigenvalue × output
    norm_a = float(np.linalg.norm(bal.A))
    clusters = _clusters(entries, kappa, norm_a)

    verdict: dict[int, tuple[bool, bool]] = {}
    groups: dict[str, list[np.ndarray]] = {"co": [], "cno": [], "nco": [], "ncno": []}
    schur = None
    schur_eig = owner = None
    for members in clusters:
        first = entries[members[0]]
        if len(members) == 1 and first.kind != "rigid":
            k0 = first.indices[0]
            floor = max(tol, 1e3 * eps * kappa[k0])
            c_ok = bool(MC[k0].max(initial=0.0) > floor)
            o_ok = bool(MO[k0].max(initial=0.0) > floor)
            verdict[members[0]] = (c_ok, o_ok)
            vec = V[:, k0]
            basis = (np.column_stack([vec.real, vec.imag]) if first.kind == "oscillatory"
                     else vec.real[:, None])
            groups[("c" if c_ok else "nc") + ("o" if o_ok else "no")].append(basis)
            continue
        if schur is None:
            schur = sla.schur(bal.A, output="real")
            schur_eig = schur_eigenvalues(schur[0])
            entry_of = np.full(len(modal.eigenvalues), -1)
            for pos, e in enumerate(entries):
                entry_of[list(e.indices)] = pos
            nearest = np.argmin(np.abs(schur_eig[:, None] - modal.eigenvalues[None, :]), axis=1)
            owner = entry_of[nearest]
        select = np.isin(owner, members)
        m, pieces, dims = _cluster_pieces(select, schur, bal, tol)
        for key, cols in pieces.items():
            if cols.shape[1]:
                groups[key].append(cols)
        # verdicts per member: only the counts are defined in a cluster; hand them to the
        # members in the order of their own modal measures
        mc_of = {p: float(MC[entries[p].indices[0]].max(initial=0.0)) for p in members}
        mo_of = {p: float(MO[entries[p].indices[0]].max(initial=0.0)) for p in members}
        if entries[members[0]].kind == "rigid" or any(entries[p].kind == "rigid"
                                                      for p in members):
            for p in members:  # the rigid Jordan block: its eigenvector tells nothing
                if entries[p].kind == "rigid":
                    mc_of[p], mo_of[p] = -1.0, -1.0
        budget_c = dims["cno"] + dims["co"]
        ctrl = []
        for p in sorted(members, key=lambda p: -mc_of[p]):
            st = entries[p].states
            ok = st <= budget_c
            budget_c -= st if ok else 0
            ctrl.append((p, ok))
        budget = {True: dims["co"], False: dims["nco"]}
        for p, ok in sorted(ctrl, key=lambda t: -mo_of[t[0]]):
            st = entries[p].states
            o_ok = st <= budget[ok]
            budget[ok] -= st if o_ok else 0
            verdict[p] = (ok, o_ok)

    results = []
    nan = np.array([np.nan])
    for pos, e in enumerate(entries):
        if full_pbh or e.kind == "rigid":
            sc = pbh(bal.A, bal.B, e.eigenvalue) / bal.norm_ab
            so = pbh(bal.A, bal.C, e.eigenvalue, dual=True) / bal.norm_ac
        else:
            sc = so = nan
        k0 = e.indices[0]
        mc = {name: float(MC[k0, j]) for j, name in enumerate(system.inputs)}
        mo = {name: float(MO[k0, i]) for i, name in enumerate(system.outputs)}
        c_ok, o_ok = verdict[pos]
        results.append(ModeStructure(e.number, e.kind, complex(e.eigenvalue), e.label,
                                     float(e.natural_frequency_hz), float(sc[-1]), float(so[-1]),
                                     int(np.sum(sc <= tol)), int(np.sum(so <= tol)), mc, mo,
                                     c_ok, o_ok))
    return results, groups


def _union(blocks: list[np.ndarray], Q: np.ndarray) -> np.ndarray:
    """Orthonormal directions of ``blocks`` outside ``range(Q)``, by a rank decision."""
    n = Q.shape[0]
    if not blocks:
        return np.zeros((n, 0))
    G = np.hstack(blocks)
    G = G / np.maximum(np.linalg.norm(G, axis=0), np.finfo(float).tiny)[None, :]
    for _ in range(2):  # twice is enough (Kahan–Parlett)
        G = G - Q @ (Q.T @ G)
    # rank-revealing QR (column pivoting, LAPACK geqp3): |R_kk| decreases, and is within a
    # modest factor of the singular values for these nearly orthogonal columns
    Qg, R, _ = sla.qr(G, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    return Qg[:, :int(np.sum(d > _UNION_TOL))]


def _flag_decomposition(bal: Balanced, groups) -> KalmanDecomposition:
    """Orthogonalise the nested invariant subspaces cno ⊂ cno+co ⊂ … + ncno ⊂ all.

    Each block's dimension is the rank of its subspaces outside the previous blocks (a rank
    decision on the union, :data:`_UNION_TOL`), never the count of columns handed in.  With the
    orthonormal ``Q = [Q_cno, Q_co, Q_ncno, Q_nco]`` the matrix ``QᵀAQ`` is block upper
    triangular, ``QᵀB`` vanishes in the last two blocks and ``CQ`` in the first, so that
    ``C(sI − A)⁻¹B = C_co (sI − A_co)⁻¹ B_co``.  All of it in the balanced, unit-scaled
    coordinates of ``bal`` (subspaces handed in there too): the states of a hydraulic stand
    differ by ten orders of magnitude in their units, and only there are unit-norm columns a
    fair basis for a rank decision.

    Raises
    ------
    AnalysisError
        If the union does not span the state space (a defective eigenvalue whose eigenvectors
        were not recognised as a cluster).
    """
    A, B, C = bal.A, bal.B, bal.C
    n = A.shape[0]
    order = ("cno", "co", "ncno", "nco")
    Q = np.zeros((n, 0))
    dims = {}
    for key in order:
        new = _union(groups[key], Q)
        dims[key] = new.shape[1]
        Q = np.hstack([Q, new])
    if Q.shape[1] != n:
        raise AnalysisError(
            f"the invariant subspaces of the judged modes span {Q.shape[1]} of {n} states "
            f"(rank decision at {_UNION_TOL:g}): a nearly defective eigenvalue was not "
            "recognised as a cluster; kalman_decomposition (orthogonal staircase) still applies")
    Ak, Bk, Ck = Q.T @ A @ Q, Q.T @ B, C @ Q
    dec = KalmanDecomposition({k: dims[k] for k in ("co", "cno", "nco", "ncno")}, Ak, Bk, Ck, Q,
                              bal.scale, bal.input_scale, bal.output_scale, {}, 0.0, order)
    sl = dec.slices()
    lower = []
    for i, ki in enumerate(order):
        for kj in order[:i]:
            lower.append(Ak[sl[ki], sl[kj]])
    zeros_b = [Bk[sl["ncno"]], Bk[sl["nco"]]]
    zeros_c = [Ck[:, sl["cno"]]]
    sa = float(np.abs(Ak).max(initial=0.0)) or 1.0
    sb = float(np.abs(Bk).max(initial=0.0)) or 1.0
    sc = float(np.abs(Ck).max(initial=0.0)) or 1.0
    resid = max([float(np.abs(z).max(initial=0.0)) / sa for z in lower]
                + [float(np.abs(z).max(initial=0.0)) / sb for z in zeros_b]
                + [float(np.abs(z).max(initial=0.0)) / sc for z in zeros_c] + [0.0])
    eigs = {k: np.linalg.eigvals(Ak[s, s]) if s.stop > s.start else np.zeros(0, complex)
            for k, s in sl.items()}
    return dataclasses.replace(dec, block_eigenvalues=eigs, residual=resid)
