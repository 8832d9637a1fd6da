"""Tests of the large-model parts of railrig.analysis.frequency: the rows of V⁻¹ from the left
eigenvectors (clusters of repeated eigenvalues), the a-priori rounding bound that decides
where the modal sum is probed, outputs that are zero to rounding, and the timed route choice.

References (outside the code under test): dense LU solves of ``(sI − A) X = B`` (numpy), with
one step of iterative refinement where the reference has to be more accurate than the modal
sum (Golub & Van Loan, Matrix Computations, 4th ed., §3.5.3); ``numpy.linalg.inv`` of the
eigenvector matrix; the closed-form receptance ``1/(k − mω² + jcω)`` of a single-DOF
oscillator (Inman, Engineering Vibration, 4th ed., Pearson 2014, eq. 2.76).
"""

from __future__ import annotations

import numpy as np
import pytest

import railrig
from railrig.analysis import frequency as fr
from railrig.analysis.frequency import ModalForm, frequency_response, route_costs
from railrig.analysis.numerics import balanced
from railrig.equations.statespace import StateSpace

EPS = np.finfo(float).eps


def _oscillators(k, m, c):
    """Block diagonal state matrix of uncoupled oscillators, position/velocity per block."""
    blocks = [np.array([[0.0, 1.0], [-ki / mi, -ci / mi]]) for ki, mi, ci in zip(k, m, c,
                                                                                   strict=True)]
    n = 2 * len(blocks)
    A = np.zeros((n, n))
    for i, b in enumerate(blocks):
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = b
    return A


def _system(A, B, C, name="test"):
    n = A.shape[0]
    return StateSpace(A, B, C, np.zeros((C.shape[0], B.shape[1])),
                      tuple(f"x{i}" for i in range(n)),
                      tuple(f"u{j}" for j in range(B.shape[1])),
                      tuple(f"y{i}" for i in range(C.shape[0])), name=name)


def _dense(sys_, s, refine=False):
    """(F, p, m) by dense LU solves (one step of iterative refinement when asked)."""
    eye = np.eye(sys_.n_states)
    out = []
    for sk in s:
        M = sk * eye - sys_.A
        X = np.linalg.solve(M, sys_.B)
        if refine:
            X = X + np.linalg.solve(M, sys_.B - M @ X)
        out.append(sys_.C @ X)
    return np.stack(out)


def _triple_in_random_basis(rng):
    """Three identical oscillators (100 kg, 4e4 N/m, 50 N s/m) among twelve random ones: their
    masses, state matrix, and a random orthogonal basis to hide the block structure in."""
    k = np.r_[[4.0e4] * 3, rng.uniform(1e4, 1e5, 12)]
    m = np.r_[[100.0] * 3, rng.uniform(50.0, 150.0, 12)]
    c = np.r_[[50.0] * 3, rng.uniform(20.0, 80.0, 12)]
    A0 = _oscillators(k, m, c)
    Q, _ = np.linalg.qr(rng.standard_normal((A0.shape[0],) * 2))
    return m, A0, Q


def test_left_vectors_of_repeated_eigenvalues_inverted_by_cluster():
    """Three identical oscillators (every eigenvalue triple) among twelve distinct ones, in a
    random orthogonal basis: LAPACK's left and right vectors are not biorthogonal inside the
    triple eigenspaces; the form must invert those clusters (and only them), and its V⁻¹ must
    be the inverse of V (reference: numpy.linalg.inv)."""
    rng = np.random.default_rng(41)
    m, A0, Q = _triple_in_random_basis(rng)
    n = A0.shape[0]
    B0 = np.zeros((n, 2))
    B0[1::2, 0] = 1.0 / m
    B0[1::2, 1] = rng.standard_normal(len(m)) / m
    C0 = np.zeros((3, n))
    C0[:, 0::2] = rng.standard_normal((3, len(m)))
    sys_ = _system(Q.T @ A0 @ Q, Q.T @ B0, C0 @ Q)
    form = ModalForm(sys_)
    assert form.ok and form.q == 0
    sizes = sorted(len(J) for J, _ in form._clusters)
    assert sizes == [3, 3], sizes       # the two triple eigenvalues (λ and its conjugate)
    assert "_Wx" not in form.__dict__   # the modal sum did not need V⁻¹ itself
    # V⁻¹ V = I: off the diagonal to _BIORTH_TOL (1e-12) plus the rounding n eps κ of the
    # products (κ ≤ ~10 here): 1e-10 leaves a margin of 30
    assert np.abs(form.Wx @ form.Vx - np.eye(n)).max() < 1e-10
    # against an independent inverse of V: cond(V) ~ 10 here, so 1e-10 relative is wide
    inv = np.linalg.inv(form.Vx)
    assert np.abs(form.Wx - inv).max() < 1e-10 * np.abs(inv).max()
    # condition numbers: 1/|uᴴv| outside the clusters, ‖w‖‖v‖ inside; both are ‖w‖ ‖v‖ of the
    # rows of the independent inverse (unit v), to the same rounding
    np.testing.assert_allclose(form.kappa, np.linalg.norm(inv, axis=1), rtol=1e-8)
    s = 2j * np.pi * np.linspace(1.0, 6.0, 50)
    h = form.evaluate(s)
    ref = _dense(sys_, s)
    # plain modal sum, no refinement: the couplings left out of the clusters (each below
    # 1e-12 of its row, 30 per row) times κ ≤ ~10 and the cancellation among the residues
    # bound it near 1e-10; measured 1.4e-11 (Prescott kernels) and below elsewhere; 1e-9 (the
    # accuracy target) leaves a margin of ~70 over the largest measured
    assert np.abs(h - ref).max() < 1e-9 * np.abs(ref).max()


def test_refinement_products_over_real_pair_bases():
    """The two n × n products of the refinement step run over real bases of the conjugate
    eigenvector pairs (``v y₁ + v̄ y₂ = (Re v)(y₁ + y₂) + (Im v) i(y₁ − y₂)``, ``w R, w̄ R =
    (Re w) R ± i (Im w) R``).  References: the complex product with V, and ``V⁻¹ R`` by an
    independent LU solve (numpy.linalg.solve) — with clusters of repeated eigenvalues, then
    with V⁻¹ formed; and on the coach on the servo-hydraulic stand (a split-off block, V⁻¹ of
    the diagonal part formed) against the complex product with it."""
    rng = np.random.default_rng(44)
    m, A0, Q = _triple_in_random_basis(rng)
    n = A0.shape[0]
    form = ModalForm(_system(Q.T @ A0 @ Q, rng.standard_normal((n, 2)),
                             rng.standard_normal((3, n))))
    assert form.ok and form.q == 0 and form._clusters
    R = rng.standard_normal((n, 7)) + 1j * rng.standard_normal((n, 7))
    Y = rng.standard_normal((n, 7)) + 1j * rng.standard_normal((n, 7))
    ref = np.linalg.solve(form.Vx, R)
    # V Y: the same sums in another order, n eps relative (measured ~1e-16); 1e-12 is wide.
    # V⁻¹ R: cond(V) ~ 10 and the cluster couplings left below 1e-12 of their rows (see the
    # test above): 1e-10 leaves a margin of 30
    assert np.abs(form._right_times(Y) - form.Vx @ Y).max() < 1e-12 * np.abs(form.Vx @ Y).max()
    assert np.abs(form._left_times_pairs(R) - ref).max() < 1e-10 * np.abs(ref).max()
    assert not form._pair_bases()[-1]                  # Uᴴ's rows, V⁻¹ not formed
    assert form.Wx.shape == (n, n)                     # V⁻¹ formed: its rows are used now
    assert form._pair_bases()[-1]
    assert np.abs(form._left_times_pairs(R) - ref).max() < 1e-10 * np.abs(ref).max()
    stand = ModalForm(balanced(railrig.state_space(railrig.load_model(
        "coach-hydraulic-stand"))))
    assert stand.ok and stand.q == 2
    r, N = len(stand.lam), stand.A.shape[0]
    Rs = rng.standard_normal((N, 5)) + 1j * rng.standard_normal((N, 5))
    Ys = rng.standard_normal((r, 5)) + 1j * rng.standard_normal((r, 5))
    # the same sums in another order: n eps relative, measured 2e-15; 1e-12 is wide
    want = stand.Wx @ Rs
    assert np.abs(stand._left_times_pairs(Rs) - want).max() < 1e-12 * np.abs(want).max()
    want = stand.Vx @ Ys
    assert np.abs(stand._right_times(Ys) - want).max() < 1e-12 * np.abs(want).max()


def test_products_over_geev_packed_vectors():
    """The modal route keeps geev's eigenvectors in LAPACK's real packing and takes every
    product over the packed real columns; references: the complex U and V expanded from the
    packing (railrig.equations.companion.eig_left_right, checked against A itself here:
    ``A V = V Λ``, ``Uᴴ A = Λ Uᴴ``) multiplied as complex matrices.  On a matrix with
    conjugate pairs and real eigenvalues interleaved, a plain frequency response forms
    neither complex U nor V."""
    rng = np.random.default_rng(81)
    sys_ = _coupled_chain(40, rng, 30)
    n = sys_.n_states
    A = sys_.A.copy()
    # a damping rate far above the natural frequencies (~60 rad/s) at five masses: overdamped,
    # real eigenvalues among the pairs
    for i in range(0, 40, 8):
        A[40 + i, 40 + i] -= 1e4
    sys_ = _system(A, sys_.B, sys_.C)
    form = ModalForm(sys_)
    vec = form._vectors
    assert form.ok and form.q == 0 and len(vec.real) and len(vec.first)
    lam, U, V = fr.eig_left_right(A)
    assert np.array_equal(lam, form.lam)
    # A V = V Λ and Uᴴ A = Λ Uᴴ to the backward error of geev (~n eps ‖A‖); 1e-10 ‖A‖ wide
    size = np.abs(A).max()
    assert np.abs(A @ V - V * lam).max() < 1e-10 * size
    assert np.abs(U.conj().T @ A - lam[:, None] * U.conj().T).max() < 1e-10 * size
    Y = rng.standard_normal((n, 5)) + 1j * rng.standard_normal((n, 5))
    R = rng.standard_normal((n, 3))
    J = np.array([0, 1, int(vec.real[0]), int(vec.second[-1])])
    # each product: the same real operations in another order, ~n eps relative (measured
    # below 1e-15); 1e-13 relative to the largest entry is a margin of 100 and more
    checks = [(vec.dots(), np.einsum("ij,ij->j", U.conj(), V)),
              (vec.right(Y), V @ Y),
              (vec.left(Y), U.conj().T @ Y),
              (vec.left(R), U.conj().T @ R),
              (vec.times_real(sys_.C), sys_.C @ V),
              (vec.columns(vec.vl, J), U[:, J]),
              (vec.columns(vec.vr, J), V[:, J]),
              (vec.left_rows_times_v(J), (U.conj().T @ V)[J])]
    cols, absv = vec.abs_halves()
    checks.append((absv, np.abs(V[:, cols])))
    for got, want in checks:
        assert got.shape == want.shape
        assert np.abs(got - want).max() <= 1e-13 * np.abs(want).max()
    assert sorted(np.concatenate([cols, vec.second]).tolist()) == list(range(n))
    f = np.linspace(0.1, 20.0, 300)
    h, _ = form.evaluate_auto(2j * np.pi * f)
    assert "U" not in vec.__dict__ and "V" not in vec.__dict__       # never expanded
    ref = _dense(sys_, 2j * np.pi * f[::30])
    # the accuracy target of the route: 1e-9 of each output's largest |H|
    scale = np.abs(ref).max(axis=(0, 2))
    assert (np.abs(h[::30] - ref) / scale[None, :, None]).max() < 1e-9
    assert np.array_equal(form.Vx, V)                 # formed when asked for: V itself


def test_distinct_eigenvalues_need_no_inverse():
    """Distinct eigenvalues: the rows of V⁻¹ are the scaled left vectors, no cluster and no
    inverse is formed, and κₖ = 1/|uₖᴴ vₖ| equals ‖wₖ‖‖vₖ‖ from an independent inverse."""
    rng = np.random.default_rng(42)
    k, m, c = rng.uniform(1e4, 1e5, 20), rng.uniform(50.0, 150.0, 20), rng.uniform(5, 80, 20)
    A0 = _oscillators(k, m, c)
    n = A0.shape[0]
    A0 += 1e-6 * np.triu(rng.standard_normal((n, n)), 2) * np.abs(A0).max()  # non-normal
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    sys_ = _system(Q.T @ A0 @ Q, rng.standard_normal((n, 2)), rng.standard_normal((2, n)))
    form = ModalForm(sys_)
    assert form.ok and form.q == 0 and form._clusters == []
    assert "_Wx" not in form.__dict__
    inv = np.linalg.inv(form.Vx)
    # κ up to ~1e2 here; the inverse is accurate to eps cond(V) ≈ 1e-13 relative: 1e-8 wide
    np.testing.assert_allclose(form.kappa, np.linalg.norm(inv, axis=1), rtol=1e-8)
    assert np.abs(form.Wx - inv).max() < 1e-10 * np.abs(inv).max()


def test_rounding_bound_covers_the_plain_modal_error():
    """The a-priori bound decides which grid points are probed: wherever the plain modal sum
    misses a dense solve (refined once: the reference) by more than a tenth of REFINE_TOL,
    BOUND_SAFETY × the bound must reach that error.  The coach on the servo-hydraulic stand:
    error/bound up to 17 where the error exceeds 3e-11 (measured; 9.7 in an earlier round), so
    BOUND_SAFETY = 100 leaves a margin of 6 here (the power car on the same stand: 78, the
    freight wagon 378 from its residue errors, which the peak probes find; docs/performance.md)."""
    sys_ = balanced(railrig.state_space(railrig.load_model("coach-hydraulic-stand")))
    form = ModalForm(sys_)
    assert form.ok
    f = np.linspace(0.1, 60.0, 1200)
    s = 2j * np.pi * f
    h = form.evaluate(s)
    ref = _dense(sys_, s, refine=True)
    scale = form._scales(s, ref)
    err = (np.abs(h - ref) / scale[None, :, None]).max(axis=(1, 2))
    bound = form.rounding_bound(s, scale)
    big = err > fr.REFINE_TOL / 10
    assert big.any()              # the case is a real test: the plain sum does miss here
    assert np.all(fr.BOUND_SAFETY * bound[big] >= err[big])
    # and the automatic route refines those points: within the 1e-9 target everywhere
    frf = frequency_response(sys_, f)
    assert frf.method == "modal+refined"
    out = np.transpose(frf.values, (2, 0, 1)) - sys_.D[None] - s[:, None, None] * sys_.D1[None]
    assert (np.abs(out - ref) / scale[None, :, None]).max() < 1e-9


def test_output_zero_to_rounding_does_not_force_refinement():
    """Two uncoupled oscillators (x and y) in a random orthogonal basis, forced in x only: the
    y output is exactly zero, and ~eps of the x output in a modal sum.  It is judged on that
    absolute size, not relative to itself, so the plain modal sum stands (no refinement), and
    the x output is the closed-form receptance."""
    kx, ky, m, c = 4.0e4, 9.0e4, 100.0, 40.0
    A0 = _oscillators([kx, ky], [m, m], [c, c])
    rng = np.random.default_rng(43)
    Q, _ = np.linalg.qr(rng.standard_normal((4, 4)))
    B0 = np.array([[0.0], [1.0 / m], [0.0], [0.0]])
    C0 = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    sys_ = _system(Q.T @ A0 @ Q, Q.T @ B0, C0 @ Q)
    f = np.linspace(0.5, 10.0, 300)
    w = 2 * np.pi * f
    frf = frequency_response(sys_, f)
    assert frf.method == "modal"
    hx = frf.values[0, 0]
    # the 1e-9 target relative to the largest |H| (measured 2e-12 of it next to the ζ = 0.01
    # resonance, where the plain sum's rounding grows like eps |λ| / |s − λ|)
    exact = 1.0 / (kx - m * w ** 2 + 1j * c * w)
    assert np.abs(hx - exact).max() < 1e-9 * np.abs(exact).max()
    # y: rounding noise of the x response only, grown next to the ζ = 0.01 resonance like
    # eps |λ| / |s − λ| (measured 1.1e-13 of the largest |H_x|; 1e-11 leaves a margin of 90)
    assert np.abs(frf.values[1, 0]).max() < 1e-11 * np.abs(hx).max()


def _coupled_chain(n_dof, rng, extra):
    """A chain of n_dof masses with ``extra`` springs between random pairs: the bandwidth of A
    after reordering grows with ``extra``."""
    K = np.zeros((n_dof, n_dof))
    kk = rng.uniform(1e5, 2e5, n_dof)
    for i in range(n_dof):
        K[i, i] += kk[i]
        if i:
            K[i, i] += kk[i]
            K[i - 1, i - 1] += 0.0
            K[i, i - 1] -= kk[i]
            K[i - 1, i] -= kk[i]
            K[i - 1, i - 1] += kk[i]
    for _ in range(extra):
        i, j = rng.choice(n_dof, 2, replace=False)
        kij = rng.uniform(1e4, 1e5)
        K[i, i] += kij
        K[j, j] += kij
        K[i, j] -= kij
        K[j, i] -= kij
    m = rng.uniform(50.0, 100.0, n_dof)
    Cd = 1e-3 * K
    n = 2 * n_dof
    A = np.zeros((n, n))
    A[:n_dof, n_dof:] = np.eye(n_dof)
    A[n_dof:, :n_dof] = -K / m[:, None]
    A[n_dof:, n_dof:] = -Cd / m[:, None]
    B = np.zeros((n, 2))
    B[n_dof, 0] = 1.0 / m[0]
    B[n_dof + n_dof // 2, 1] = 1.0 / m[n_dof // 2]
    C = np.zeros((3, n))
    C[0, 0] = C[1, n_dof // 3] = C[2, n_dof - 1] = 1.0
    return _system(A, B, C, name=f"chain-{n_dof}+{extra}")


@pytest.mark.parametrize("extra", [0, 400])
def test_route_choice_times_close_routes_and_runs_the_cheapest(extra):
    """A plain chain (banded after reordering) and the same chain with 400 random couplings
    (no band): the per-frequency routes are timed when their estimate comes close to the
    dense routes, the route run is the cheapest estimate, it is named with its reason, and
    the result matches dense solves to the 1e-9 target."""
    sys_ = _coupled_chain(150, np.random.default_rng(44 + extra), extra)
    f = np.linspace(0.5, 40.0, 600)
    s = 2j * np.pi * f
    choice = route_costs(sys_, len(f), s=s)
    assert choice.estimates[choice.method] == min(choice.estimates.values())
    if extra == 0:
        assert choice.estimates["banded"] < np.inf
        assert "timed at 3 frequencies" in choice.reason
    else:
        # either reordered (half-bandwidth above BAND_MAX) or ruled out before the reordering
        # by the lower bounds of the per-frequency routes, at 3× the best dense route or more
        best_dense = min(choice.estimates["modal"], choice.estimates["schur"])
        assert ((choice.estimates["banded"] == np.inf and "half-bandwidth" in choice.reason)
                or ("ruled out by lower bounds" in choice.reason
                    and choice.estimates["banded"] >= 3.0 * best_dense))
        assert choice.method == "modal"
    frf = frequency_response(sys_, f)
    assert frf.attrs["route_reason"].startswith("cheapest estimated route")
    sub = slice(None, None, 60)
    ref = np.transpose(_dense(sys_, s[sub]), (1, 2, 0))
    scale = np.abs(ref).max(axis=(1, 2), keepdims=True)
    # the accuracy target of every route: 1e-9 relative to each output's largest |H|
    assert (np.abs(frf.values[:, :, sub] - ref) / scale).max() < 1e-9


def _bandwidth_and_envelope(P, order):
    """Half-bandwidth and envelope Σᵢ wᵢ² of the symmetric boolean pattern P in ``order``,
    by their definitions (row by row)."""
    Q = P[np.ix_(order, order)]
    n = len(order)
    half, env = 0, 0.0
    for i in range(n):
        cols = np.flatnonzero(Q[i])
        if len(cols):
            half = max(half, int(np.max(np.abs(cols - i))))
        first = min(int(cols.min()) if len(cols) else i, i)
        env += float(i - first + 1) ** 2
    return half, env


def test_pattern_bounds_hold_for_every_ordering():
    """The lower bounds of the half-bandwidth and envelope hold for every ordering: checked
    exhaustively against all 5 040 orderings of random 7-node patterns (the bounds are
    minima over no ordering, so the smallest over all orderings must not be below them), and
    against the reverse Cuthill–McKee ordering of larger random patterns; exact for a path
    (tridiagonal: half-bandwidth 1, envelope 1 + 4(n − 1) against (2n − 1)²/n)."""
    import itertools

    rng = np.random.default_rng(71)
    for _ in range(4):
        P = rng.random((7, 7)) < 0.35
        P = P | P.T
        np.fill_diagonal(P, True)
        half, env = fr.pattern_bounds(P.astype(float))
        sizes = [_bandwidth_and_envelope(P, np.array(o))
                 for o in itertools.permutations(range(7))]
        assert min(h for h, _ in sizes) >= half
        assert min(e for _, e in sizes) >= env
    for density in (0.01, 0.05, 0.2):
        P = rng.random((120, 120)) < density
        A = np.where(P | P.T, rng.standard_normal((120, 120)), 0.0)
        half, env = fr.pattern_bounds(A)
        st = fr.structure(A)
        assert st.lower >= half and st.upper >= half and st.envelope >= env
        import scipy.sparse as sp

        assert fr.pattern_bounds(sp.csr_matrix(A)) == (half, env)
    n = 50
    path = np.eye(n) + np.eye(n, k=1) + np.eye(n, k=-1)
    half, env = fr.pattern_bounds(path)
    assert half == 1
    # (n + E)²/n with E = n − 1 edges, below the envelope 4n − 3 of the natural order by 1 − 1/n
    assert env == pytest.approx((2 * n - 1) ** 2 / n, rel=1e-15)  # rounding of one division
    assert _bandwidth_and_envelope(path > 0, np.arange(n)) == (1, 4 * n - 3)


def test_route_choice_skips_the_reordering_only_where_it_cannot_change_the_choice(monkeypatch):
    """On the chain with 400 random couplings the lower bounds of the per-frequency routes
    rule them out: no reordering is computed (and the reason says so); the route is the one
    the full estimate (reordering, and timing where close) picks."""
    sys_ = _coupled_chain(150, np.random.default_rng(444), 400)
    f = np.linspace(0.5, 40.0, 2000)
    calls = []
    original = fr.structure
    monkeypatch.setattr(fr, "structure", lambda A: calls.append(1) or original(A))
    quick = route_costs(sys_, len(f), s=2j * np.pi * f)
    assert not calls and "ruled out by lower bounds" in quick.reason
    monkeypatch.setattr(fr, "pattern_bounds", lambda A: (0, 0.0))    # no bound: full estimate
    full = route_costs(sys_, len(f), s=2j * np.pi * f)
    assert calls and "ruled out" not in full.reason
    assert quick.method == full.method == "modal"
    for key in ("banded", "sparse"):
        assert quick.estimates[key] <= full.estimates[key]      # lower bounds of the estimates
    # a plain chain (600 frequencies, as above) is not ruled out: it is reordered and the
    # banded route timed
    chain = _coupled_chain(150, np.random.default_rng(445), 0)
    calls.clear()
    monkeypatch.setattr(fr, "pattern_bounds", original_bounds)
    f = np.linspace(0.5, 40.0, 600)
    choice = route_costs(chain, len(f), s=2j * np.pi * f)
    assert calls and "ruled out" not in choice.reason and "timed" in choice.reason


original_bounds = fr.pattern_bounds


def test_trial_timing_gives_up_on_a_route_that_cannot_win():
    """A per-frequency route whose first step, times the number of frequencies, already
    exceeds the limit is not timed further (the trial costs one step)."""
    calls = []

    def setup():
        def step(sk):
            calls.append(sk)
            return np.zeros((1, 1))
        return step

    s = np.array([1j, 2j, 3j])
    est = fr.time_per_frequency(setup, s, 10 ** 9, give_up=1e-12)
    assert len(calls) == 1 and est > 0
    calls.clear()
    est = fr.time_per_frequency(setup, s, 10, give_up=np.inf)
    assert len(calls) == 1 + 3 * fr.TRIAL_REPEATS and np.isfinite(est)


@pytest.mark.parametrize("name", ["coach-hydraulic-stand", "power-car-hydraulic-stand"])
def test_hydraulic_stand_low_frequency_within_goal(name):
    """The vehicles on the servo-hydraulic stand, 300 frequencies from 0.1 Hz: far below every
    elastic mode the plain modal sum's error is flat in frequency (the eigenvector errors of
    all modes, ``eps κₖ ‖cₒ‖ |wₖ bᵢ| / |s − λₖ|``, add up in channels such as the longitudinal
    floor acceleration under a vertical actuator, 1e-3 of their peak there) at 1–3.5e-10 of
    the output's largest |H| depending on the BLAS kernels.  The probe at 0.1 Hz must measure
    that error in every channel (two random combinations of the 8 input columns saw 1.2e-10
    where it was 3.4e-10), and the automatic route must meet the 1e-9 goal against dense LU
    solves of the unbalanced system everywhere."""
    sys_ = railrig.state_space(railrig.load_model(name))
    f = np.linspace(0.1, 60.0, 300)
    s = 2j * np.pi * f
    ref = _dense(sys_, s)
    scale = np.abs(ref).max(axis=(0, 2))                 # each output's largest |H|
    frf = frequency_response(sys_, f)
    assert frf.method.startswith("modal")
    out = np.transpose(frf.values, (2, 0, 1)) - sys_.D[None] - s[:, None, None] * sys_.D1[None]
    err = (np.abs(out - ref) / scale[None, :, None]).max(axis=(1, 2))
    # the accuracy goal of the frequency response, 1e-9 of each output's largest |H| (the
    # route refines wherever a probe changes by more than REFINE_TOL = 3e-10; measured at
    # most 3.1e-10 on the four kernel sets, the dense reference itself within 5e-11)
    assert err.max() <= 1e-9
    # what a probe accepts is bounded by what it measured: the plain sum's error at a passing
    # probe, relative to the output's largest |H|, is at most its probe error (measured
    # against a yardstick no larger than that) plus the refined value's own error (~1e-12 of
    # it against a refined dense solve; 2e-11 leaves a margin of 10 over the dense LU
    # reference's rounding, 2–5e-12 at 0.1 Hz)
    form, bal = fr.modal_form(sys_)
    plain = form.evaluate(s)
    form.evaluate_auto(s)
    assert form.probes[0] == 0                           # 0.1 Hz is always probed
    passing = form.probes[form.probe_errors <= fr.REFINE_TOL]
    actual = (np.abs(plain[passing] - _dense(bal, s[passing], refine=True))
              / np.abs(_dense(bal, s, refine=True)).max(axis=(0, 2))[None, :, None]).max(
        axis=(1, 2))
    assert np.all(actual <= form.probe_errors[np.isin(form.probes, passing)] + 2e-11)


def test_peak_probes_find_the_residue_errors_next_to_damped_modes():
    """The freight wagon on the servo-hydraulic stand, 2 000 frequencies 0.1–60 Hz: next to
    its 6.4 and 6.7 Hz modes (damping ratio 0.07, not lightly damped, so not pole
    candidates) the plain modal sum is off by 5.7e-10 of the longitudinal floor
    acceleration's largest |H| (its residues' errors, δKₖ/(s − λₖ)), where the a-priori
    bound of the eigenvalue errors says 3e-12: no probe ran there and the result kept that
    error.  The peak probes (the poles of the largest terms relative to an output's scale,
    within PEAK_PROBE_SHARE of the sum's cost) probe those modes and refine around them."""
    sys_ = railrig.state_space(railrig.load_model("freight-wagon-hydraulic-stand"))
    f = np.linspace(0.1, 60.0, 2000)
    s = 2j * np.pi * f
    ref = _dense(sys_, s, refine=True)
    scale = np.abs(ref).max(axis=(0, 2))
    frf = frequency_response(sys_, f)
    out = np.transpose(frf.values, (2, 0, 1)) - sys_.D[None] - s[:, None, None] * sys_.D1[None]
    err = (np.abs(out - ref) / scale[None, :, None]).max(axis=(1, 2))
    # half the 1e-9 goal: the route refines where a probe changes by more than REFINE_TOL =
    # 3e-10 (measured 2.2e-10 with the peak probes, 5.7e-10 without them; the refined dense
    # reference is within ~1e-12)
    assert err.max() <= 5e-10
    band = (f > 5.8) & (f < 7.4)
    form, _ = fr.modal_form(sys_)
    form.evaluate_auto(s)
    probed = f[form.probes]
    assert np.any((probed > 6.2) & (probed < 6.9))      # a probe next to the two modes
    assert err[band].max() <= 5e-10


def _next_to_longitudinal_mode(offset_hz):
    """The coach on its stand, 600 frequencies 0.1–60 Hz plus one ``offset_hz`` above its
    nearly undamped 1.05 Hz mode (ζ = 5e-5): ``(sys_, f, k)`` with ``k`` that point's index."""
    sys_ = railrig.state_space(railrig.load_model("coach-on-stand"))
    form, _ = fr.modal_form(sys_)
    lam = form.lam[(form.lam.imag > 0) & (-form.lam.real < 1e-3 * np.abs(form.lam))]
    mode = lam[np.argmin(np.abs(lam.imag / (2 * np.pi) - 1.05))]
    fk = mode.imag / (2 * np.pi) + offset_hz
    f = np.sort(np.r_[np.linspace(0.1, 60.0, 600), fk])
    return sys_, f, int(np.argmin(np.abs(f - fk)))


def test_refinement_iterates_next_to_a_nearly_undamped_mode():
    """0.3 mHz from the coach's 1.05 Hz mode one refinement step leaves about 1e-9 of the
    output's largest |H| (the plain sum 5e-9): the relative error of the modal factors there
    makes refinement converge slowly.  The automatic route refines on until the change stops
    halving, and solves directly where it stalls above REFINE_TOL/10: within the 1e-9 goal.
    Reference: the response in extended precision (tests/oracles.py) — at that point a dense
    LU solve in double precision, refined once, is itself 4e-10 to 1e-9 off it depending on
    the BLAS kernels (measured against 40-digit arithmetic), so it cannot judge 1e-9 there."""
    from oracles import extended_precision_response

    sys_, f, k = _next_to_longitudinal_mode(3e-4)
    s = 2j * np.pi * f
    ref = np.stack([extended_precision_response(sys_.A, sys_.B, sys_.C, sk) for sk in s])
    scale = np.abs(ref).max(axis=(0, 2))
    frf = frequency_response(sys_, f)
    out = np.transpose(frf.values, (2, 0, 1)) - sys_.D[None] - s[:, None, None] * sys_.D1[None]
    err = (np.abs(out - ref) / scale[None, :, None]).max(axis=(1, 2))
    # the goal (measured 1.6e-10 at that point with the SkylakeX kernels, 6.3e-10 with
    # Prescott's: the direct solve's own rounding there)
    assert err.max() <= 1e-9
    # the case is a real test: one step alone misses there by more than the refinement
    # tolerance (measured 1.1e-9, 3.7 times REFINE_TOL)
    form, _ = fr.modal_form(sys_)
    one = form.evaluate_refined(s[k:k + 1])[0]
    assert (np.abs(one - ref[k]) / scale[:, None]).max() > fr.REFINE_TOL


def test_stalled_refinement_falls_back_to_direct_solves(monkeypatch):
    """Steps that make no progress (each changing the outputs by as much as the one before)
    stop after the second, and where the change is still above REFINE_TOL/10 the frequency is
    solved by a dense LU factorisation with extended-precision residuals instead;
    frequencies whose first change is below it are left as they are."""
    from oracles import extended_precision_response

    sys_, f, k = _next_to_longitudinal_mode(3e-4)
    s = 2j * np.pi * f
    form, bal = fr.modal_form(sys_)
    scale = form._scales(s, form.evaluate(s))
    at = np.array([k, k - 1, int(np.argmin(np.abs(f - 30.0)))])
    real_step = fr.ModalForm._refinement_step

    def no_progress(self, *args):
        dH, dY, dZ = real_step(self, *args)
        return dH, np.zeros_like(dY), None if dZ is None else np.zeros_like(dZ)

    monkeypatch.setattr(fr.ModalForm, "_refinement_step", no_progress)
    first = form.evaluate_refined(s[at]) - form.evaluate(s[at])
    change = (np.abs(first) / scale[None, :, None]).max(axis=(1, 2))
    out = form.evaluate_refined(s[at], scale=scale)
    stalled = np.flatnonzero(change > fr.REFINE_TOL / 10)
    assert 0 in stalled and 2 not in stalled          # next to the pole, and 30 Hz
    np.testing.assert_array_equal(form.direct, stalled)
    ref = np.stack([extended_precision_response(bal.A, bal.B, bal.C, sk) for sk in s[at]])
    # LU with extended-precision residuals: measured 7–9e-13 of the output's largest |H| next
    # to the pole on four BLAS kernel sets (a double-precision dense solve: 4e-10–1e-9)
    assert (np.abs(out[stalled] - ref[stalled]) / scale[None, :, None]).max() <= 1e-11
    # the others keep the refined value of the steps
    kept = np.setdiff1d(np.arange(len(at)), stalled)
    np.testing.assert_allclose(out[kept], (form.evaluate(s[at]) + first)[kept], rtol=0,
                               atol=1e-9 * scale.max())


def test_route_reason_names_the_direct_solves():
    """The automatic route's reason says where the refinement stalled and dense LU solves
    ran (0.3 mHz from the coach's 1.05 Hz mode: there, measured)."""
    sys_, f, _ = _next_to_longitudinal_mode(3e-4)
    frf = frequency_response(sys_, f)
    assert frf.method == "modal+refined"
    assert "dense LU solves at" in frf.attrs["route_reason"]
    frf = frequency_response(sys_, np.linspace(0.1, 60.0, 600))     # no point that close
    assert "dense LU solves" not in frf.attrs["route_reason"]
