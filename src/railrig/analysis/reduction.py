"""Model reduction: how small a model is enough.

Four routes, each returning a :class:`ReducedModel` (a labelled state-space system plus what the
method knows about itself), and :func:`compare` for a table of how each retained mode's
frequency and damping move and of the frequency-response error in a band.

* :func:`lock` — a new :class:`~railrig.Model` with chosen DOFs or whole bodies held fixed.
* :func:`guyan` — static (Guyan) condensation onto master coordinates ``m``; the slaves ``s``
  follow statically, ``q_s = −C_ss⁻¹ C_sm q_m``, so with ``T = [I; −C_ss⁻¹ C_sm]`` the reduced
  matrices are ``Tᵀ M T``, ``Tᵀ B T``, ``Tᵀ C T`` (Guyan 1965, AIAA J. 3(2):380).  Exact at
  zero frequency for forces on the masters.
* :func:`modal_truncation` — keep the modes up to a frequency (or chosen ones) through an ordered
  real Schur form and a Sylvester equation that decouples kept from dropped modes; optionally
  with the static correction of the dropped ones (exact DC gain).
* :func:`balanced_truncation` — square-root balanced truncation (Moore 1981; Tombs & Postlethwaite
  1987) of the stable part, the marginally stable part (rigid-body, undamped) kept exactly.
  Hankel singular values σ_k, and the bound ``‖H − H_r‖_∞ ≤ 2 Σ_{k>r} σ_k``.
"""

from __future__ import annotations

import dataclasses
import io
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla

from ..equations.assembly import assemble
from ..equations.spectrum import spectrum, zero_eigenvalues
from ..equations.statespace import StateSpace, as_system, state_space
from ..errors import AnalysisError, InputError, check_labels
from ..io.jsonable import to_plain
from ..model import Model
from .frequency import frequency_response
from .modal import modal_analysis

__all__ = [
    "Comparison",
    "ReducedModel",
    "balanced_truncation",
    "compare",
    "guyan",
    "lock",
    "modal_truncation",
]


@dataclass(frozen=True, eq=False)
class ReducedModel:
    """A reduced model.

    Attributes
    ----------
    method : str
        ``"lock"``, ``"guyan"``, ``"modal"`` or ``"balanced"``.
    system : StateSpace
        The reduced system (same inputs and outputs as the full one).
    full : StateSpace
        The full system it was made from.
    model : Model or None
        For ``lock``: the new model.
    dofs : tuple of str
        Retained coordinates (``lock``, ``guyan``), else empty.
    mass, damping, stiffness : ndarray or None
        Second-order reduced matrices (``guyan``).
    hankel_singular_values : ndarray or None
        ``balanced``: of the stable part, descending (output unit per input unit).
    error_bound : float or None
        ``balanced``: ``2 Σ`` of the discarded Hankel singular values (H∞ bound on ``H − H_r``).
    info : dict
        Method details (kept modes, counts).
    """

    method: str
    system: StateSpace
    full: StateSpace
    model: Model | None = None
    dofs: tuple[str, ...] = ()
    mass: np.ndarray | None = None
    damping: np.ndarray | None = None
    stiffness: np.ndarray | None = None
    hankel_singular_values: np.ndarray | None = None
    error_bound: float | None = None
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def n_states(self) -> int:
        return self.system.n_states

    def to_npz_bytes(self) -> bytes:
        """The reduced system as ``.npz`` (A, B, C, D, D1 and the labels)."""
        s = self.system
        arrays = {"A": s.A, "B": s.B, "C": s.C, "D": s.D, "D1": s.D1,
                  "states": np.array(s.states), "inputs": np.array(s.inputs),
                  "outputs": np.array(s.outputs), "method": np.array(self.method)}
        if self.hankel_singular_values is not None:
            arrays["hankel_singular_values"] = self.hankel_singular_values
        for key in ("mass", "damping", "stiffness"):
            value = getattr(self, key)
            if value is not None:
                arrays[key] = value
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        return buf.getvalue()

    def to_dict(self) -> dict[str, Any]:
        """JSON/YAML-ready description: labels, matrices, method details."""
        s = self.system
        out: dict[str, Any] = {
            "format": "railrig-statespace/1", "name": s.name, "method": self.method,
            "states": list(s.states), "inputs": list(s.inputs), "outputs": list(s.outputs),
            "input_units": list(s.input_units), "output_units": list(s.output_units),
            "A": s.A.tolist(), "B": s.B.tolist(), "C": s.C.tolist(), "D": s.D.tolist(),
            "D1": s.D1.tolist(), "info": to_plain(self.info)}
        if self.hankel_singular_values is not None:
            out["hankel_singular_values"] = self.hankel_singular_values.tolist()
            out["error_bound"] = self.error_bound
        if self.mass is not None:
            out["dofs"] = list(self.dofs)
            out["mass"] = self.mass.tolist()
            out["damping"] = self.damping.tolist()
            out["stiffness"] = self.stiffness.tolist()
        return out


# --------------------------------------------------------------------------- lock
def lock(model: Model, dofs: list[str] = (), bodies: list[str] = ()) -> Model:
    """A new model with the DOFs ``dofs`` (``"body.z"``) and all DOFs of ``bodies`` fixed.

    Raises
    ------
    LabelError
        Unknown DOF or body names (naming the valid ones).
    """
    check_labels("DOF", list(dofs), model.dofs)
    check_labels("body", list(bodies), [b.name for b in model.bodies])
    drop = set(dofs)
    new_bodies = []
    for b in model.bodies:
        if b.name in bodies:
            new_bodies.append(dataclasses.replace(b, dofs=()))
        else:
            new_bodies.append(dataclasses.replace(
                b, dofs=tuple(d for d in b.dofs if f"{b.name}.{d}" not in drop)))
    what = ", ".join([*dofs, *bodies])
    if sum(len(b.dofs) for b in new_bodies) == 0:
        raise InputError(f"locking {what} leaves model '{model.name}' without free DOFs")
    new = dataclasses.replace(model, bodies=tuple(new_bodies))
    from ..model.modelfile import check_model

    check_model(new)
    return new


def _lock_reduced(model: Model, dofs, bodies, speed=None) -> ReducedModel:
    new = lock(model, dofs, bodies)
    full = state_space(model, speed=speed)
    red = state_space(new, speed=speed)
    return ReducedModel("lock", red, full, model=new, dofs=tuple(assemble(new).dofs),
                        info={"locked_dofs": list(dofs), "locked_bodies": list(bodies)})


# --------------------------------------------------------------------------- second order
def _second_order_system(M, Bd, K, P, Q, Yq, Yv, Ya, Yu, Yud, dofs, template: StateSpace,
                         ) -> StateSpace:
    """State space of ``M p'' + B p' + K p = P u + Q u'`` as in :func:`railrig.state_space`."""
    n = M.shape[0]
    chol = sla.cho_factor(M)
    MiK, MiB = sla.cho_solve(chol, K), sla.cho_solve(chol, Bd)
    MiQ = sla.cho_solve(chol, Q)
    MiP = sla.cho_solve(chol, P - Bd @ MiQ)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-MiK, -MiB]])
    B = np.vstack([MiQ, MiP])
    C = np.hstack([Yq - Ya @ MiK, Yv - Ya @ MiB])
    D = Yv @ MiQ + Ya @ MiP + Yu
    D1 = Ya @ MiQ + Yud
    states = tuple(dofs) + tuple(f"{d}_dot" for d in dofs)
    return StateSpace(A, B, C, D, states, template.inputs, template.outputs, D1,
                      template.input_units, template.output_units, None, template.name,
                      dict(template.meta))


def guyan(model: Model, masters: list[str], speed: float | None = None) -> ReducedModel:
    """Static (Guyan) condensation onto the master coordinates.

    Parameters
    ----------
    model : Model
    masters : list of str
        Labels of the independent coordinates to keep (``"carbody.z"``; for models without
        constraints these are the DOF labels).
    speed : float, optional
        m/s.

    Returns
    -------
    ReducedModel
        ``mass``, ``damping``, ``stiffness`` are ``Tᵀ X T`` with ``T = [I; −C_ss⁻¹ C_sm]``.

    Raises
    ------
    LabelError
        Unknown master names.
    AnalysisError
        If the slave stiffness ``C_ss`` is singular (a slave free to move rigidly: make it a
        master).
    """
    mats = assemble(model, speed=speed)
    red = mats.reduced
    labels = tuple(red.dofs)
    mi = check_labels("coordinate", masters, labels)
    si = [i for i in range(len(labels)) if i not in set(mi)]
    K = red.stiffness
    T = np.zeros((len(labels), len(mi)))
    T[mi, np.arange(len(mi))] = 1.0
    if si:
        Kss = K[np.ix_(si, si)]
        Ksm = K[np.ix_(si, mi)]
        try:
            lu = sla.lu_factor(Kss)
            rc = 1.0 / np.linalg.cond(Kss)
        except (sla.LinAlgError, ValueError) as err:
            raise AnalysisError("Guyan condensation: the slave stiffness is singular") from err
        if rc < 1e-13:  # slaves that move rigidly when the masters are held (cond > 1e13)
            raise AnalysisError(
                f"Guyan condensation of '{model.name}': the stiffness of the slave coordinates "
                f"is singular (reciprocal condition {rc:.1e}); some slave can move without "
                "deforming a spring when the masters are held: make it a master")
        T[si] = -sla.lu_solve(lu, Ksm)
    N = red.null_space
    Mr, Br, Kr = T.T @ red.mass @ T, T.T @ red.damping @ T, T.T @ K @ T
    Mr = 0.5 * (Mr + Mr.T)
    full = state_space(mats)
    sys_r = _second_order_system(
        Mr, Br, Kr, T.T @ red.input_matrix, T.T @ red.input_rate_matrix,
        mats.output_q @ N @ T, mats.output_v @ N @ T, mats.output_a @ N @ T, mats.output_u,
        mats.output_du, [labels[i] for i in mi], full)
    return ReducedModel("guyan", sys_r, full, dofs=tuple(labels[i] for i in mi), mass=Mr,
                        damping=Br, stiffness=Kr,
                        info={"masters": [labels[i] for i in mi],
                              "slaves": [labels[i] for i in si], "transformation": T})


# --------------------------------------------------------------------------- state space split
def _split(A: np.ndarray, keep) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Block-diagonalise ``A`` into kept and dropped eigenvalues.

    Returns ``(V, Vinv, T, k)``: ``Vinv A V = diag(T11, T22)`` with ``T11`` (k × k) holding the
    eigenvalues for which ``keep(λ)`` is true.
    """
    T, Z, k = sla.schur(A, output="real", sort=lambda x, y: bool(keep(complex(x, y))))
    n = A.shape[0]
    if 0 < k < n:
        X = sla.solve_sylvester(T[:k, :k], -T[k:, k:], -T[:k, k:])
    else:
        X = np.zeros((k, n - k))
    Z1, Z2 = Z[:, :k], Z[:, k:]
    V = np.hstack([Z1, Z1 @ X + Z2])
    Vinv = np.vstack([Z1.T - X @ Z2.T, Z2.T])
    blocks = np.zeros_like(T)
    blocks[:k, :k] = T[:k, :k]
    blocks[k:, k:] = T[k:, k:]
    return V, Vinv, blocks, k


def modal_truncation(source: Model | StateSpace, *, max_frequency: float | None = None,
                     keep: list[int] | None = None, static_correction: bool = False,
                     speed: float | None = None) -> ReducedModel:
    """Keep the modes up to ``max_frequency`` (Hz, undamped ``|λ|/2π``) or the modes ``keep``.

    Real (over-damped) eigenvalues with ``|λ|/2π ≤ max_frequency`` and the rigid-body zero
    eigenvalues are kept as well.

    Parameters
    ----------
    source : Model or StateSpace
    max_frequency : float, optional
        Hz.
    keep : list of int, optional
        Mode numbers (:func:`railrig.modal_analysis`).
    static_correction : bool
        Add the dropped modes' static contribution ``−C₂ A₂⁻¹ B₂`` to ``D`` (exact DC gain).
    speed : float, optional

    Raises
    ------
    InputError
        If neither or both of ``max_frequency`` and ``keep`` are given, or nothing is kept.
    """
    full = as_system(source, speed)
    if (max_frequency is None) == (keep is None):
        raise InputError("modal truncation: give exactly one of max_frequency (Hz) or keep "
                         "(mode numbers)")
    modal = modal_analysis(full)
    spec = modal.spectrum
    if max_frequency is not None:
        wmax = 2 * np.pi * float(max_frequency)

        def keep_fn(z):
            return abs(z) <= wmax * (1 + 1e-9)  # 1e-9: a mode exactly at the limit stays

        kept_modes = [m.number for m in modal.modes if m.natural_frequency_hz <= max_frequency]
    else:
        chosen = [modal.mode(k) for k in keep]
        kept_modes = [m.number for m in chosen]
        targets = [m.eigenvalue for m in chosen]

        def keep_fn(z):
            if spec.zero[spec.nearest(z)]:  # the rigid-body zeros (railrig.equations.spectrum)
                return True
            return any(min(abs(z - t), abs(z - np.conj(t))) <= 1e-8 * abs(t) for t in targets)

    V, Vinv, T, k = _split(full.A, keep_fn)
    if k == 0:
        raise InputError("modal truncation keeps no mode; raise max_frequency or name modes")
    Ar = T[:k, :k]
    Br = Vinv[:k] @ full.B
    Cr = full.C @ V[:, :k]
    D = full.D.copy()
    if static_correction and k < full.n_states:
        A2 = T[k:, k:]
        B2 = Vinv[k:] @ full.B
        C2 = full.C @ V[:, k:]
        try:
            D = D - C2 @ np.linalg.solve(A2, B2)
        except np.linalg.LinAlgError as err:
            raise AnalysisError("static correction: a dropped mode has a zero eigenvalue") from err
    states = tuple(f"modal_{i + 1}" for i in range(k))
    sys_r = StateSpace(Ar, Br, Cr, D, states, full.inputs, full.outputs, full.D1,
                       full.input_units, full.output_units, None, full.name, dict(full.meta))
    return ReducedModel("modal", sys_r, full,
                        info={"kept_modes": kept_modes, "kept_states": k,
                              "static_correction": static_correction,
                              "max_frequency_hz": max_frequency})


def _sqrt_factor(W: np.ndarray) -> np.ndarray:
    e, U = np.linalg.eigh(0.5 * (W + W.T))
    return U * np.sqrt(np.clip(e, 0.0, None))[None, :]


#: Largest condition number of the real modal basis for which the Gramians are computed in
#: it; above it (nearly defective eigenvalues) they are computed in the Schur coordinates.
MODAL_BASIS_MAX_CONDITION = 1e8


def _scaled_modal_basis(A: np.ndarray, B: np.ndarray, C: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray] | None:
    """Real modal coordinates, each mode scaled so that its input and output weights are equal.

    Returns ``(R, R⁻¹)`` with ``R⁻¹ A R`` block diagonal (1 × 1 blocks for real eigenvalues,
    2 × 2 blocks ``[Re x, Im x]`` for complex pairs) and each block's rows of ``R⁻¹ B`` and
    columns of ``C R`` of equal Frobenius norm, or ``None`` when the basis is too ill-conditioned
    (``κ(R) > MODAL_BASIS_MAX_CONDITION``).  In these coordinates the diagonal entries of the
    two Gramians are of the size of the mode's Hankel singular value, so neither Gramian holds
    entries far larger than the products that decide the small singular values (see
    :func:`balanced_truncation`).
    """
    n = A.shape[0]
    lam, X = np.linalg.eig(A)
    cols, sizes = [], []
    used = np.zeros(n, dtype=bool)
    for k in np.argsort(-lam.imag, kind="stable"):
        if used[k]:
            continue
        used[k] = True
        if lam[k].imag > 0:
            free = np.flatnonzero(~used)
            j = free[np.argmin(np.abs(lam[free] - lam[k].conjugate()))]
            used[j] = True
            cols += [X[:, k].real, X[:, k].imag]
            sizes.append(2)
        else:
            cols.append(X[:, k].real)
            sizes.append(1)
    R = np.column_stack(cols)
    if len(cols) != n or not np.isfinite(R).all() or np.linalg.cond(R) > MODAL_BASIS_MAX_CONDITION:
        return None
    Ri = np.linalg.inv(R)
    Bm, Cm = Ri @ B, C @ R
    scale = np.ones(n)
    start = 0
    for size in sizes:
        nb = np.linalg.norm(Bm[start:start + size])
        nc = np.linalg.norm(Cm[:, start:start + size])
        if nb > 0.0 and nc > 0.0:
            scale[start:start + size] = np.sqrt(nc / nb)
        start += size
    return R / scale[None, :], scale[:, None] * Ri


def balanced_truncation(source: Model | StateSpace, *, order: int | None = None,
                        tol: float | None = None, speed: float | None = None,
                        ) -> ReducedModel:
    """Square-root balanced truncation with Hankel singular values and the error bound.

    Parameters
    ----------
    source : Model or StateSpace
    order : int, optional
        Number of states to keep in total (the marginally stable ones included).
    tol : float, optional
        Alternatively keep the stable states whose Hankel singular value exceeds ``tol × σ₁``.
    speed : float, optional

    The eigenvalues that are not asymptotically stable by :mod:`railrig.equations.spectrum` (zero
    ones
    of rigid-body motion, undamped and unstable ones: within their rounding bound of the
    imaginary axis or right of it) are kept exactly and not balanced (their Gramians do not
    exist); the Gramians of the rest are computed only once that part is confirmed stable.

    The Gramians are solved in real modal coordinates in which every mode's rows of ``B`` and
    columns of ``C`` have equal norm (Hankel singular values do not depend on the coordinates).
    In the Schur coordinates of a model with a lightly damped, weakly observed mode (the
    bogies' and wheelsets' longitudinal mode of the coach on its stand, 1.05 Hz, ζ = 4.6e-5,
    seen through one secondary deflection) the controllability Gramian reaches 9e10 while
    σ₁ ≈ 1: its eigenvalues below eps·‖W_c‖ ≈ 2e-5 are rounding, its square-root factor loses
    the directions that decide the small singular values, and these came out at that rounding
    level (the bound varied between 3.0e-2 and 7.1e-2 with the BLAS kernel set, against
    4.24e-3 from Cholesky factors computed directly by Hammarling's method; Hammarling, IMA J.
    Numer. Anal. 2 (1982)
    303–323).  In the scaled modal coordinates the two agree.  When the modal basis is
    ill-conditioned (``κ > MODAL_BASIS_MAX_CONDITION``, nearly defective eigenvalues) the Schur
    coordinates are used.

    Returns
    -------
    ReducedModel
        ``hankel_singular_values`` of the stable part and ``error_bound`` = ``2 Σ`` of the
        discarded ones: ``max_ω ‖H(jω) − H_r(jω)‖₂ ≤ error_bound`` (for the ``C(sI−A)⁻¹B``
        part; ``D`` and ``D1`` are kept).

    Raises
    ------
    InputError
        If neither or both of ``order`` and ``tol`` are given, or ``order`` is too small.
    """
    full = as_system(source, speed)
    if (order is None) == (tol is None):
        raise InputError("balanced truncation: give exactly one of order (states) or tol")
    spec = spectrum(full)

    def unstable(z):
        return not spec.stable[spec.nearest(z)]

    V, Vinv, T, ku = _split(full.A, unstable)
    if ku != int((~spec.stable).sum()):
        raise AnalysisError(f"balanced truncation of '{full.name}': the ordered Schur form "
                            f"separated {ku} states but {int((~spec.stable).sum())} "
                            "eigenvalues are not asymptotically stable (clustered eigenvalues "
                            "of both kinds)")
    A_s = T[ku:, ku:]
    B_s = Vinv[ku:] @ full.B
    C_s = full.C @ V[:, ku:]
    ns = A_s.shape[0]
    if ns == 0:
        raise AnalysisError(f"'{full.name}' has no asymptotically stable part to balance")
    lam_s, zero_s, tol_s = zero_eigenvalues(A_s)
    if np.any(zero_s | (lam_s.real >= -tol_s)):
        raise AnalysisError(f"balanced truncation of '{full.name}': the part to balance is not "
                            "asymptotically stable within rounding; its Gramians do not exist")
    basis = _scaled_modal_basis(A_s, B_s, C_s)
    if basis is not None:
        R, Ri = basis
        A_s, B_s, C_s = Ri @ A_s @ R, Ri @ B_s, C_s @ R
    Wc = sla.solve_continuous_lyapunov(A_s, -B_s @ B_s.T)
    Wo = sla.solve_continuous_lyapunov(A_s.T, -C_s.T @ C_s)
    Lc, Lo = _sqrt_factor(Wc), _sqrt_factor(Wo)
    U, hsv, Vt = np.linalg.svd(Lo.T @ Lc)
    if order is not None:
        r = int(order) - ku
        if r < 0 or int(order) > full.n_states:
            raise InputError(f"balanced truncation: order {order} must lie between the "
                             f"{ku} marginally stable states and {full.n_states}")
    else:
        r = int(np.sum(hsv > tol * hsv[0])) if hsv.size and hsv[0] > 0 else 0
    r = min(r, int(np.sum(hsv > 0)))
    S = hsv[:r] ** -0.5
    Tb = Lc @ Vt[:r].T * S[None, :]
    Tib = (S[:, None] * U[:, :r].T) @ Lo.T
    Ar_s, Br_s, Cr_s = Tib @ A_s @ Tb, Tib @ B_s, C_s @ Tb
    Au = T[:ku, :ku]
    Bu = Vinv[:ku] @ full.B
    Cu = full.C @ V[:, :ku]
    Ar = sla.block_diag(Au, Ar_s)
    Br = np.vstack([Bu, Br_s])
    Cr = np.hstack([Cu, Cr_s])
    k = ku + r
    states = tuple(f"kept_{i + 1}" for i in range(ku)) + tuple(
        f"balanced_{i + 1}" for i in range(r))
    sys_r = StateSpace(Ar, Br, Cr, full.D.copy(), states, full.inputs, full.outputs, full.D1,
                       full.input_units, full.output_units, None, full.name, dict(full.meta))
    bound = float(2.0 * np.sum(hsv[r:]))
    return ReducedModel("balanced", sys_r, full, hankel_singular_values=hsv, error_bound=bound,
                        info={"kept_states": k, "marginally_stable_states": ku,
                              "balanced_states": r})


# --------------------------------------------------------------------------- comparison
@dataclass(frozen=True, eq=False)
class Comparison:
    """How a reduced model differs from the full one.

    ``modes``: one row per oscillatory mode of the reduced model below the band's upper edge,
    matched to the nearest full mode (frequency Hz, damping ratio, relative changes).
    ``frequency`` (Hz), ``relative_error`` per frequency ``‖H − H_r‖₂ / ‖H‖₂`` (spectral
    norms over outputs × inputs); ``max_error``, ``rms_error`` summarise it.
    """

    method: str
    full_states: int
    reduced_states: int
    modes: tuple[dict[str, Any], ...]
    frequency: np.ndarray
    relative_error: np.ndarray
    error_bound: float | None
    response_full: np.ndarray | None = None  # outputs × inputs × frequencies, complex
    response_reduced: np.ndarray | None = None
    inputs: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    output_units: tuple[str, ...] = ()
    input_units: tuple[str, ...] = ()

    def plot(self, path, output: str | None = None, input: str | None = None) -> None:
        """Write a PNG: |H| of the full and reduced model for one output/input pair (first
        ones by default) and the relative FRF error over the band (Agg backend, atomic)."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from ..io import atomic_path

        if self.response_full is None or self.response_reduced is None:
            raise AnalysisError("this comparison holds no frequency responses to plot")
        o = check_labels("output", [output], self.outputs)[0] if output else 0
        i = check_labels("input", [input], self.inputs)[0] if input else 0
        fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7.5, 6.0), sharex=True,
                                       constrained_layout=True)
        ax1.loglog(self.frequency, np.abs(self.response_full[o, i]), lw=2.0, label="full "
                   f"({self.full_states} states)")
        ax1.loglog(self.frequency, np.abs(self.response_reduced[o, i]), "--", lw=1.5,
                   label=f"{self.method} ({self.reduced_states} states)")
        unit = ""
        if self.output_units and self.input_units:
            unit = f" [{self.output_units[o] or '-'}/{self.input_units[i] or '-'}]"
        ax1.set_ylabel(f"|H| {self.outputs[o]} / {self.inputs[i]}{unit}")
        ax1.legend()
        ax1.grid(True, which="both", alpha=0.3)
        ax2.loglog(self.frequency, np.maximum(self.relative_error, 1e-16), color="C3")
        ax2.set_ylabel("relative FRF error (all pairs)")
        ax2.set_xlabel("frequency [Hz]")
        ax2.grid(True, which="both", alpha=0.3)
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, format="png")
        plt.close(fig)

    @property
    def max_error(self) -> float:
        return float(self.relative_error.max(initial=0.0))

    @property
    def rms_error(self) -> float:
        return float(np.sqrt(np.mean(self.relative_error**2))) if self.relative_error.size else 0.0

    def table(self) -> str:
        band = (f"{self.frequency[0]:g}–{self.frequency[-1]:g} Hz" if self.frequency.size
                else "(no band)")
        lines = [f"{self.method} reduction: {self.full_states} → {self.reduced_states} states; "
                 f"FRF error in {band}: max {self.max_error:.3e}, rms {self.rms_error:.3e}"
                 + (f"; balanced-truncation bound {self.error_bound:.3e} (absolute)"
                    if self.error_bound is not None else ""), "",
                 f"{'mode':>4}  {'f full [Hz]':>11}  {'f red [Hz]':>11}  {'df [%]':>9}  "
                 f"{'zeta full':>9}  {'zeta red':>9}  {'dzeta':>9}  label"]
        for r in self.modes:
            lines.append(f"{r['number']:4d}  {r['frequency_full_hz']:11.4f}  "
                         f"{r['frequency_reduced_hz']:11.4f}  "
                         f"{_no_negative_zero(r['frequency_change_percent'], 4):9.4f}"
                         f"  {r['damping_full']:9.4f}  {r['damping_reduced']:9.4f}  "
                         f"{r['damping_change']:9.2e}  {r['label']}")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {"method": self.method, "full_states": self.full_states,
                "reduced_states": self.reduced_states, "modes": list(self.modes),
                "max_error": self.max_error, "rms_error": self.rms_error,
                "error_bound": self.error_bound,
                "frequency_hz": self.frequency.tolist(),
                "relative_error": self.relative_error.tolist()}


def compare(reduced: ReducedModel, band: tuple[float, float] = (0.1, 50.0),
            n_frequencies: int = 200) -> Comparison:
    """Compare a reduced model with its full model (see :class:`Comparison`).

    Parameters
    ----------
    reduced : ReducedModel
    band : (float, float)
        Hz, log-spaced frequencies for the FRF error (``0 < f_lo < f_hi``).
    n_frequencies : int
    """
    lo, hi = float(band[0]), float(band[1])
    if not 0 < lo < hi:
        raise InputError(f"band {band}: expected 0 < f_lo < f_hi (Hz)")
    full, red = reduced.full, reduced.system
    f = np.geomspace(lo, hi, int(n_frequencies))
    H = frequency_response(full, f).values
    Hr = frequency_response(red, f).values
    err = np.zeros(f.size)
    for k in range(f.size):
        nh = np.linalg.norm(H[:, :, k], 2) if H.size else 0.0
        err[k] = np.linalg.norm(H[:, :, k] - Hr[:, :, k], 2) / (nh or 1.0)
    mf = modal_analysis(full)
    lam_r, zero_r, tol_r = zero_eigenvalues(red.A)  # zero: railrig.equations.spectrum's rule
    osc = lam_r[(lam_r.imag > tol_r) & ~zero_r]
    osc = osc[(np.abs(osc) / (2 * np.pi) >= lo) & (np.abs(osc) / (2 * np.pi) <= hi)]  # in the band
    rows = []
    if osc.size and mf.modes:
        from scipy.optimize import linear_sum_assignment

        full_l = np.array([m.eigenvalue for m in mf.modes])
        cost = np.abs(osc[:, None] - full_l[None, :]) / np.abs(full_l)[None, :]
        ri, ci = linear_sum_assignment(cost)
        for a, b in zip(ri, ci, strict=True):
            lr, m = osc[a], mf.modes[b]
            fr = abs(lr) / (2 * np.pi)
            zr = float(-lr.real / abs(lr))
            rows.append({"number": m.number, "label": m.label,
                         "frequency_full_hz": m.natural_frequency_hz,
                         "frequency_reduced_hz": fr,
                         "frequency_change_percent": 100.0 * (fr - m.natural_frequency_hz)
                         / m.natural_frequency_hz,
                         "damping_full": m.damping_ratio, "damping_reduced": zr,
                         "damping_change": zr - m.damping_ratio})
    rows.sort(key=lambda r: r["number"])
    return Comparison(reduced.method, full.n_states, red.n_states, tuple(rows), f, err,
                      reduced.error_bound, H, Hr, tuple(full.inputs), tuple(full.outputs),
                      tuple(full.output_units), tuple(full.input_units))


def _no_negative_zero(value: float, decimals: int) -> float:
    """``value`` rounded to the digits shown, without a sign on zero (no ``-0.0000``)."""
    return round(float(value), decimals) + 0.0
