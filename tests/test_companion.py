"""Left eigenvectors of the second-order companion form from the right ones
(railrig.equations.companion), against LAPACK geev's own left vectors, and the routes that use
them (the modal frequency response, modal_analysis).

References outside the code under test: LAPACK geev with both vector sets (called here
directly through scipy.linalg.lapack), ``scipy.linalg.eig``, dense LU solves of
``(sI − A) X = B`` (numpy), ``numpy.linalg.inv`` of the eigenvector matrix.  Eigenvalue sets
are matched by an optimal assignment (scipy.optimize.linear_sum_assignment).

Tolerances come from first-order perturbation theory (Golub & Van Loan, Matrix Computations,
4th ed., §7.2.2–7.2.4): a backward-stable eigensolver returns the eigenpairs of ``A + E`` with
``‖E‖ ≲ n eps ‖A‖_F``; the unit eigenvector ``v_k`` then moves by at most ``δ_k = ‖E‖ Σ_{j≠k}
κ_j / |λ_k − λ_j|`` and a left vector alike, so ``κ_k = 1/|u_kᴴ v_k|`` moves by at most ``κ_k
(δ_k^left + δ_k^right)``.  Both routes make such errors independently.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import linear_sum_assignment

import railrig
from railrig.analysis import frequency as fr
from railrig.analysis.frequency import frequency_response, modal_form
from railrig.analysis.modal import modal_analysis
from railrig.analysis.numerics import balanced, balancing_scale
from railrig.equations.companion import companion_form, eig_left_right
from railrig.equations.statespace import StateSpace

EPS = np.finfo(float).eps



@pytest.fixture(scope="module")
def train(benchmark_models):
    """Three identical flexible coaches (benchmarks/models.py): nearly repeated eigenvalues of
    the identical coaches, 324 states."""
    return railrig.state_space(benchmark_models.train_model(3, 3))


@pytest.fixture(scope="module")
def random_bodies(benchmark_models):
    """Twelve rigid bodies coupled at random (no symmetry, no band), 144 states."""
    return railrig.state_space(benchmark_models.random_bodies(12, 50))


def _geev_both(A):
    """LAPACK geev with both vector sets, as unit complex columns (the reference)."""
    work, info = sla.lapack.dgeev_lwork(A.shape[0], compute_vl=1, compute_vr=1)
    wr, wi, vl, vr, info = sla.lapack.dgeev(A, compute_vl=1, compute_vr=1, lwork=int(work))
    assert info == 0
    lam = wr + 1j * wi
    out = []
    for packed in (vl, vr):
        full = packed.astype(complex)
        first = np.flatnonzero(wi > 0)
        full[:, first] = packed[:, first] + 1j * packed[:, first + 1]
        full[:, first + 1] = full[:, first].conj()
        out.append(full)
    return lam, out[0], out[1]


def _kappa(U, V):
    return np.linalg.norm(U, axis=0) * np.linalg.norm(V, axis=0) / np.abs(
        np.einsum("ij,ij->j", U.conj(), V))


@pytest.mark.parametrize("which", ["random", "train", "coach", "freight-wagon", "rfe-beam"])
def test_left_vectors_from_right_ones_agree_with_geev(which, train, random_bodies):
    sys_ = {"random": random_bodies, "train": train}.get(which)
    if sys_ is None:
        sys_ = railrig.state_space(railrig.load_model(which))
    companion = companion_form(sys_)
    assert companion is not None, "a purely mechanical model is in plain companion form"
    scale = balancing_scale(sys_.A)
    Ab = balanced(sys_, scale).A
    lam, U, V = eig_left_right(Ab, companion.with_scale(scale))
    lam_ref, U_ref, V_ref = _geev_both(Ab)
    r, c = linear_sum_assignment(np.abs(lam[:, None] - lam_ref[None, :]))
    k_ref = _kappa(U_ref, V_ref)[c]
    # two backward-stable runs (their workspaces differ, so their rounding does): each
    # eigenvalue within κ_k n eps ‖A‖_F of the exact one (Golub & Van Loan §7.2.2), twice
    assert np.all(np.abs(lam[r] - lam_ref[c])
                  <= 2.0 * k_ref * len(lam) * EPS * np.linalg.norm(Ab))
    # unit vectors, as ModalForm and the condition numbers assume
    assert np.allclose(np.linalg.norm(U, axis=0), 1.0, rtol=0, atol=1e-14)  # a few eps
    # the derived vectors are u = S conj(G v) with the symmetriser G = [[C, M], [M, 0]] of
    # the companion form (G A symmetric); their residual is G (or G with −M) times the right
    # residual r (railrig.equations.companion), so ρ_k ≤ ‖|G_b| |r_k|‖ / ‖G_b v_k‖ with
    # G_b = S G S; plus the rounding of the products, n eps ‖|G_b| |v_k|‖ ‖A_b‖ of it; ×10
    red = sys_.mechanics.matrices.reduced
    n = red.mass.shape[0]
    G = np.block([[red.damping, red.mass], [red.mass, np.zeros((n, n))]])
    Gb = np.abs(scale[:, None] * G * scale[None, :])
    r_right = np.abs(Ab @ V - V * lam[None, :])
    rho = np.linalg.norm(U.conj().T @ Ab - lam[:, None] * U.conj().T, axis=1)
    size = np.linalg.norm((scale[:, None] * G * scale[None, :]) @ V, axis=0)
    allowed = (np.linalg.norm(Gb @ r_right, axis=0) + 2 * n * EPS * np.linalg.norm(
        Gb @ np.abs(V), axis=0) * np.linalg.norm(Ab)) / size
    assert np.all(rho <= 10.0 * allowed)
    # condition numbers: a unit left vector with residual ρ is exact for A + E with ‖E‖ = ρ
    # (its backward error), and moves by δ_k = ρ_k Σ_{j≠k} κ_j / |λ_k − λ_j| to first order;
    # wherever the three vectors' bounds (geev's left and right, the derived left) keep κ_k
    # within 10 %, κ_k agrees within 10 × that bound
    rho_ref = np.linalg.norm(U_ref.conj().T @ Ab - lam_ref[:, None] * U_ref.conj().T, axis=1)
    rho_right = np.linalg.norm(r_right, axis=0)
    k_new = _kappa(U, V)[r]
    lr = lam_ref[c]
    with np.errstate(divide="ignore"):
        inv_gap = 1.0 / np.abs(lr[:, None] - lr[None, :])
    np.fill_diagonal(inv_gap, 0.0)
    spread = inv_gap @ k_ref
    bound = 10.0 * k_ref * (rho[r] + rho_ref[c] + rho_right[r]) * spread
    judged = bound < 0.1
    assert judged.sum() >= 0.5 * len(lam), "most eigenvalues are well separated here"
    assert np.all(np.abs(k_new - k_ref)[judged] <= bound[judged] * k_ref[judged])


@pytest.mark.parametrize("which", ["train", "coach-on-roller-rig", "rfe-beam", "random"])
def test_modal_form_with_derived_left_vectors_inverts_v(which, train, random_bodies):
    """The rows of V⁻¹ from the derived left vectors (scaled, clusters of repeated eigenvalues
    of the identical coaches and the symmetric halves inverted block by block) against
    numpy.linalg.inv of the same right vectors."""
    sys_ = {"random": random_bodies, "train": train}.get(which)
    if sys_ is None:
        sys_ = railrig.state_space(railrig.load_model(which))
    form, _ = modal_form(sys_, derive_left=True)
    assert form.ok
    assert form.q == 0 or which != "random"
    W, V = form.Wx, form.Vx
    # W V = I to eps κ_max (Higham, Accuracy and Stability of Numerical Algorithms, 2nd ed.,
    # §14: an inverse is accurate to κ(V) eps; κ(V) ≤ Σ κ_k for unit columns), margin 10
    kappa_v = float(np.sum(form.kappa_modes))
    assert np.max(np.abs(W @ V - np.eye(V.shape[1]))) <= 10.0 * kappa_v * EPS
    # and W is V⁻¹ (numpy's inverse, same bound on both sides)
    if form.q == 0:
        Vinv = np.linalg.inv(V)
        assert np.max(np.abs(W - Vinv)) <= 10.0 * kappa_v * EPS * np.abs(Vinv).max() * 10


def _dense_error(sys_, f, h, points=12):
    s = 2j * np.pi * f
    sub = np.linspace(0, len(f) - 1, points).astype(int)
    n = sys_.n_states
    ref = np.stack([sys_.C @ np.linalg.solve(s[k] * np.eye(n) - sys_.A, sys_.B)
                    + sys_.D + s[k] * sys_.D1 for k in sub], -1)
    scale = np.abs(ref).max(axis=(1, 2), keepdims=True)
    scale[scale == 0] = 1.0
    return float(np.max(np.abs(h[:, :, sub] - ref) / scale))


@pytest.mark.parametrize("derive", [True, False])
@pytest.mark.parametrize("method", ["auto", "modal"])
def test_frequency_response_of_the_train_matches_dense_lu(train, method, derive, monkeypatch):
    """Both ways of getting the left vectors (derived, geev's) on the identical coaches."""
    monkeypatch.setattr(fr, "DERIVE_LEFT_VECTORS", derive)
    f = np.linspace(0.1, 60.0, 400)
    frf = frequency_response(train, f, method=method)
    assert frf.method.startswith("modal")
    # the accuracy goal of every route: 1e-9 of each output's largest |H| against a dense
    # LU solve (the modal route's probes refine where it would miss 3e-10)
    assert _dense_error(train, f, frf.values) <= 1e-9


def test_fallback_to_geev_with_both_sets_where_not_companion():
    """The hydraulic stand (actuator states after the mechanical ones), a vehicle at speed
    (creep forces: non-symmetric damping and stiffness) and a state matrix edited after
    assembly are not the plain companion form: geev computes both vector sets."""
    stand = railrig.state_space(railrig.load_model("coach-hydraulic-stand"))
    assert stand.mechanics is not None and companion_form(stand) is None
    at_speed = railrig.state_space(railrig.load_model("bogie-on-track"), speed=30.0)
    assert companion_form(at_speed) is None
    coach = railrig.state_space(railrig.load_model("coach"))
    assert companion_form(coach) is not None
    A = coach.A.copy()
    n = A.shape[0] // 2
    i, j = np.unravel_index(np.argmax(np.abs(A[n:, :n])), (n, n))
    A[n + i, j] *= 1.0 + 1e-6            # far above the rounding of the Cholesky solves
    edited = StateSpace(A, coach.B, coach.C, coach.D, coach.states, coach.inputs,
                        coach.outputs, coach.D1, coach.input_units, coach.output_units,
                        coach.mechanics, coach.name, coach.meta)
    assert companion_form(edited) is None
    # the fallback gives geev's own left vectors (identical to a direct geev call)
    Ab = balanced(stand).A
    lam, U, V = eig_left_right(Ab)
    lam_ref, U_ref, V_ref = _geev_both(Ab)
    assert np.array_equal(lam, lam_ref) and np.array_equal(U, U_ref)
    # and the modal route takes that path: its left vectors are geev's
    form, bal = modal_form(stand, derive_left=True)
    assert form.ok and np.array_equal(form._VL, eig_left_right(bal.A)[1])


@pytest.mark.parametrize("which", ["coach", "power-car", "freight-wagon", "rfe-beam",
                                   "coach-hydraulic-stand"])
def test_companion_checks_over_non_zeros_decide_as_the_dense_ones(which, monkeypatch):
    """The checks of the companion form over the non-zeros of a CSR copy of A (the usual
    path) decide as the dense checks and give the same M and C, entry for entry (the same
    symmetric parts), on accepted models, on a state matrix edited after assembly and on one
    that is not a companion form."""
    import railrig.equations.companion as cp
    from railrig.equations.sparsity import sparse_copy

    sys_ = railrig.state_space(railrig.load_model(which))
    systems = [sys_]
    if sys_.mechanics is not None and len(sys_.mechanics.position_states) * 2 == sys_.n_states:
        A = sys_.A.copy()
        n = A.shape[0] // 2
        i, j = np.unravel_index(np.argmax(np.abs(A[n:, :n])), (n, n))
        A[n + i, j] *= 1.0 + 1e-6            # far above the rounding of the Cholesky solves
        systems.append(StateSpace(A, sys_.B, sys_.C, sys_.D, sys_.states, sys_.inputs,
                                  sys_.outputs, sys_.D1, sys_.input_units,
                                  sys_.output_units, sys_.mechanics, sys_.name, sys_.meta))
        A = sys_.A.copy()
        A[0, n] = 1.0 + 2.0 ** -40           # the identity block not exactly I
        systems.append(StateSpace(A, sys_.B, sys_.C, sys_.D, sys_.states, sys_.inputs,
                                  sys_.outputs, sys_.D1, sys_.input_units,
                                  sys_.output_units, sys_.mechanics, sys_.name, sys_.meta))
    for system in systems:
        assert sparse_copy(system.A) is not None      # the sparse path is the one tested
        over_non_zeros = companion_form(system)
        with monkeypatch.context() as m:
            m.setattr(cp, "sparse_copy", lambda A, density=None: None)
            dense = companion_form(system)
        assert (over_non_zeros is None) == (dense is None)
        if dense is not None:
            for a, b in ((over_non_zeros.mass, dense.mass),
                         (over_non_zeros.damping, dense.damping)):
                assert np.array_equal(a.toarray(), b.toarray())
    assert (companion_form(systems[0]) is None) == (which == "coach-hydraulic-stand")
    if len(systems) > 1:
        assert companion_form(systems[1]) is None and companion_form(systems[2]) is None


def test_sparse_copy_of_dense_and_sparse_matrices():
    """A CSR copy with sorted indices and no stored zeros, equal to the matrix, from a dense
    array (C- or Fortran-ordered) or a scipy.sparse matrix; ``None`` above the density."""
    import scipy.sparse as sp

    from railrig.equations.sparsity import sparse_copy

    rng = np.random.default_rng(7)
    A = rng.standard_normal((40, 30)) * (rng.random((40, 30)) < 0.1)
    for source in (A, np.asfortranarray(A), sp.coo_matrix(A)):
        S = sparse_copy(source)
        assert S.has_sorted_indices and np.all(S.data != 0)
        assert np.array_equal(S.toarray(), A) and S.nnz == np.count_nonzero(A)
    assert sparse_copy(np.ones((3, 3))) is None
    assert sparse_copy(np.ones((3, 3)), density=1.0).nnz == 9


@pytest.mark.parametrize("which", ["coach", "power-car", "freight-wagon", "rfe-beam",
                                   "bogie-on-track", "coach-on-roller-rig"])
def test_modal_analysis_with_derived_left_vectors(which):
    """modal_analysis now derives the left vectors: the zero eigenvalues, the mode frequencies
    and damping ratios are those from scipy.linalg.eig with both sets."""
    sys_ = railrig.state_space(railrig.load_model(which))
    assert companion_form(sys_) is not None
    res = modal_analysis(sys_)
    lam, vl, vr = sla.eig(sys_.A, left=True, right=True)
    ref = modal_analysis(sys_, eigen=(lam, vl, vr))
    assert res.zero_eigenvalues == ref.zero_eigenvalues
    assert res.rigid_body_modes == ref.rigid_body_modes
    assert len(res.modes) == len(ref.modes)
    got = np.array([m.eigenvalue for m in res.modes])
    want = np.array([m.eigenvalue for m in ref.modes])
    r, c = linear_sum_assignment(np.abs(got[:, None] - want[None, :]))
    # the same geev right vectors and eigenvalues either way (see above): identical
    assert np.array_equal(got[r], want[c])
    assert [res.modes[i].label for i in r] == [ref.modes[j].label for j in c]
