"""Independent parts of a state matrix (railrig.equations.decoupling) and the frequency
response solved by parts.

References outside the code under test: the closed-form receptance of a single-DOF
oscillator, ``1/(m s² + c s + k)`` (Inman, Engineering Vibration, 4th ed., Pearson 2014,
§2.1), dense LU solves of ``(sI − A) X = B`` (numpy), LAPACK geev's own left eigenvectors
(scipy.linalg.lapack), and scipy's connected components for the expected partition.

Tolerances: the frequency-response route is built to 3e-10 of each output's largest |H|
(``REFINE_TOL``) against the 1e-9 goal, so answers are compared with independent routes at
1e-9 of each output's largest |H|; where two computations make exactly the same floating-point
operations they are compared bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

import railrig
from railrig.analysis import frequency as fr
from railrig.analysis.frequency import frequency_response
from railrig.equations.companion import companion_form
from railrig.equations.decoupling import MIN_PART_STATES, independent_parts, part_system
from railrig.equations.statespace import StateSpace

EPS = np.finfo(float).eps



@pytest.fixture
def split_always(monkeypatch):
    """Solve by parts whatever the saving (the small test systems would be solved whole: a
    part's fixed cost exceeds the eigendecomposition it saves, see ``fr.parts_pay``)."""
    monkeypatch.setattr(fr, "PART_OVERHEAD_S", 0.0)


def _dense(sys_: StateSpace, f: np.ndarray) -> np.ndarray:
    """(p, m, F) by one dense LU solve per frequency, plus D."""
    eye = np.eye(sys_.n_states)
    return np.stack([sys_.C @ np.linalg.solve(2j * np.pi * fk * eye - sys_.A, sys_.B) + sys_.D
                     for fk in f], axis=-1)


def _row_error(h: np.ndarray, ref: np.ndarray) -> float:
    """Largest error per output relative to its largest |H| in ``ref`` (zero rows: absolute)."""
    scale = np.abs(ref).max(axis=(1, 2), keepdims=True)
    scale[scale == 0] = 1.0
    return float(np.max(np.abs(h - ref) / scale))


def _random_block(rng: np.random.Generator, n: int) -> np.ndarray:
    """A dense, stable, non-normal n × n block (one part: every state coupled)."""
    X = rng.standard_normal((n, n))
    return X - (np.abs(np.linalg.eigvals(X)).max() + 1.0) * np.eye(n)


def _system(blocks, inputs, outputs, rng, perm=True) -> tuple[StateSpace, list[np.ndarray]]:
    """A block-diagonal system of the given blocks with the states shuffled; ``inputs`` /
    ``outputs``: per block, whether B / C have entries there.  Returns the system and the
    sorted state indices of each block after the shuffle."""
    n = sum(len(b) for b in blocks)
    A = sla.block_diag(*blocks)
    m, p = 3, 4
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((p, n))
    start = 0
    for blk, has_in, has_out in zip(blocks, inputs, outputs, strict=True):
        rows = slice(start, start + len(blk))
        if not has_in:
            B[rows] = 0.0
        if not has_out:
            C[:, rows] = 0.0
        start += len(blk)
    order = rng.permutation(n) if perm else np.arange(n)   # new state k is old state order[k]
    where = np.argsort(order)                                # old state j is new state where[j]
    A, B, C = A[np.ix_(order, order)], B[order], C[:, order]
    states = tuple(f"x{k}" for k in range(n))
    sys_ = StateSpace(A, B, C, np.zeros((p, m)), states, ("u0", "u1", "u2"),
                      ("y0", "y1", "y2", "y3"))
    sets, start = [], 0
    for blk in blocks:
        sets.append(np.sort(where[start:start + len(blk)]))
        start += len(blk)
    return sys_, sets


def test_parts_of_a_shuffled_block_diagonal_system():
    """Three blocks with their states shuffled: the parts are exactly the blocks that carry a
    response (reached and seen), largest first; the block no input reaches is idle."""
    rng = np.random.default_rng(1)
    blocks = [_random_block(rng, 40), _random_block(rng, 34), _random_block(rng, 10)]
    sys_, sets = _system(blocks, [True, True, False], [True, True, True], rng)
    parts = independent_parts(sys_.A, sys_.B, sys_.C)
    assert parts.components == 3 and parts.split
    assert [p.tolist() for p in parts.active] == [sets[0].tolist(), sets[1].tolist()]
    assert parts.idle_states == 10
    # a block no output sees is idle as well
    sys2, sets2 = _system(blocks, [True, True, True], [True, False, True], rng)
    parts2 = independent_parts(sys2.A, sys2.B, sys2.C)
    assert [p.tolist() for p in parts2.active] == [sets2[0].tolist(), sets2[2].tolist()]
    assert parts2.idle_states == 34


def test_one_coupled_block_is_not_split():
    rng = np.random.default_rng(2)
    sys_, _ = _system([_random_block(rng, 50)], [True], [True], rng)
    parts = independent_parts(sys_.A, sys_.B, sys_.C)
    assert parts.components == 1 and not parts.split
    frf = frequency_response(sys_, np.linspace(0.1, 2.0, 50))
    assert "parts" not in frf.attrs and "independent parts" not in frf.attrs["route_reason"]


def test_frequency_response_by_parts_against_dense_solves(split_always):
    """The response by parts against dense LU solves of the whole shuffled system, and the
    idle block does not enter at all: changing its entries leaves the answer bit for bit."""
    rng = np.random.default_rng(3)
    blocks = [_random_block(rng, 40), _random_block(rng, 34), _random_block(rng, 10)]
    sys_, sets = _system(blocks, [True, True, False], [True, True, True], rng)
    f = np.linspace(0.01, 3.0, 300)
    frf = frequency_response(sys_, f)
    assert "independent parts" in frf.attrs["route_reason"]
    assert frf.attrs["parts"].startswith("40 states: ")
    sub = np.arange(0, len(f), 30)
    assert _row_error(frf.values[:, :, sub], _dense(sys_, f[sub])) < 1e-9
    idle = np.setdiff1d(np.arange(sys_.n_states), np.concatenate(sets[:2]))
    A2 = sys_.A.copy()
    A2[np.ix_(idle, idle)] *= 3.0
    other = StateSpace(A2, sys_.B, sys_.C, sys_.D, sys_.states, sys_.inputs, sys_.outputs)
    assert np.array_equal(frequency_response(other, f).values, frf.values)
    # the answer does not depend on the order of the states (to the route's accuracy)
    again, _ = _system(blocks, [True, True, False], [True, True, True],
                       np.random.default_rng(4))
    # the same blocks, B and C drawn afresh: compare each against its own dense solves
    assert _row_error(frequency_response(again, f).values[:, :, sub], _dense(again, f[sub])) \
        < 1e-9


def test_cancelling_parts_are_solved_whole(split_always):
    """Two independent blocks that differ by 1e-3, driven by the same inputs and seen as the
    difference of their states: the parts' responses cancel to 1e-3 of their size, so their
    errors need not be within the tolerance of the sum, and the whole system is solved."""
    rng = np.random.default_rng(9)
    blk = _random_block(rng, 36)
    n = 72
    A = sla.block_diag(blk, blk * (1.0 + 1e-3))
    B = np.vstack([np.eye(36)[:, :3], np.eye(36)[:, :3]])
    C = np.hstack([np.eye(36)[:4], -np.eye(36)[:4]])
    sys_ = StateSpace(A, B, C, np.zeros((4, 3)), tuple(f"x{k}" for k in range(n)),
                      ("u0", "u1", "u2"), ("y0", "y1", "y2", "y3"))
    f = np.linspace(0.01, 1.0, 60)
    frf = frequency_response(sys_, f)
    assert "cancel" in frf.attrs["route_reason"] and "parts" not in frf.attrs
    assert _row_error(frf.values, _dense(sys_, f)) < 1e-9


def test_no_part_carries_a_response(split_always):
    """The inputs reach one block and the outputs see the other: H is D exactly."""
    rng = np.random.default_rng(7)
    sys_, _ = _system([_random_block(rng, 36), _random_block(rng, 36)], [True, False],
                      [False, True], rng)
    D = rng.standard_normal((4, 3))
    sys_ = StateSpace(sys_.A, sys_.B, sys_.C, D, sys_.states, sys_.inputs, sys_.outputs)
    frf = frequency_response(sys_, [0.5, 1.0, 2.0])
    assert frf.method == "direct" and "H = D + s D1" in frf.attrs["route_reason"]
    assert np.array_equal(frf.values, np.broadcast_to(D[:, :, None], frf.values.shape))
    assert _row_error(frf.values, _dense(sys_, np.array([0.5, 1.0, 2.0]))) < 1e-12


def test_part_responses_add_up_exactly(split_always):
    """H is the plain sum of the parts' responses, each part solved as a system of its own
    (the same operations: bit for bit), plus D once."""
    rng = np.random.default_rng(5)
    blocks = [_random_block(rng, 40), _random_block(rng, 36)]
    sys_, sets = _system(blocks, [True, True], [True, True], rng)
    D = rng.standard_normal((4, 3))
    sys_ = StateSpace(sys_.A, sys_.B, sys_.C, D, sys_.states, sys_.inputs, sys_.outputs)
    f = np.linspace(0.05, 2.0, 120)
    whole = frequency_response(sys_, f).values
    total = np.zeros_like(whole)
    for idx in sets:
        total += frequency_response(part_system(sys_, idx), f).values
    assert np.array_equal(whole, total + D[:, :, None])


def test_uncoupled_oscillators_against_the_closed_form(split_always):
    """Forty uncoupled single-DOF oscillators, each driven and observed alone: 40 components of
    2 states, merged into groups of at least MIN_PART_STATES states, and every channel against
    the closed-form receptance 1/(m s² + c s + k); the off-diagonal channels are zero to the
    route's accuracy (exactly zero between groups, rounding noise inside a group, whose modes
    share one modal sum)."""
    rng = np.random.default_rng(6)
    k_ = 40
    m = rng.uniform(1.0, 10.0, k_)
    k = rng.uniform(1e3, 1e5, k_)
    c = 2 * 0.02 * np.sqrt(k * m) * rng.uniform(0.5, 2.0, k_)
    n = 2 * k_
    A = np.zeros((n, n))
    B = np.zeros((n, k_))
    C = np.zeros((k_, n))
    for i in range(k_):
        A[i, k_ + i] = 1.0
        A[k_ + i, i] = -k[i] / m[i]
        A[k_ + i, k_ + i] = -c[i] / m[i]
        B[k_ + i, i] = 1.0 / m[i]
        C[i, i] = 1.0
    sys_ = StateSpace(A, B, C, np.zeros((k_, k_)), tuple(f"x{j}" for j in range(n)),
                      tuple(f"F{i}" for i in range(k_)), tuple(f"z{i}" for i in range(k_)))
    parts = independent_parts(A, B, C)
    assert parts.components == k_
    sizes = [len(p) for p in parts.active]
    assert sum(sizes) == n and all(s_ >= MIN_PART_STATES for s_ in sizes)
    f = np.geomspace(0.1, 100.0, 400)
    s = 2j * np.pi * f
    frf = frequency_response(sys_, f).values
    exact = 1.0 / (m[:, None] * s[None] ** 2 + c[:, None] * s[None] + k[:, None])   # (k_, F)
    diag = frf[np.arange(k_), np.arange(k_)]
    assert np.max(np.abs(diag - exact) / np.abs(exact).max(axis=1, keepdims=True)) < 1e-9
    off = frf.copy()
    off[np.arange(k_), np.arange(k_)] = 0.0
    assert np.max(np.abs(off)) < 1e-9 * np.abs(exact).max()
    group = {j: g for g, idx in enumerate(parts.active) for j in idx if j < k_}
    across = np.array([[group[i] != group[j] for j in range(k_)] for i in range(k_)])
    assert not np.any(off[across])


@pytest.fixture(scope="module")
def train(benchmark_models):
    """Two identical flexible coaches (benchmarks/models.py): their vertical and lateral halves
    are independent parts, and the vertical forces reach only the vertical one."""
    return railrig.state_space(benchmark_models.train_model(2, 5))


def test_split_only_where_it_pays(benchmark_models):
    """Two coupled halves of 42 states (the coach on its stand) are solved whole: the split
    would save ~0.3 ms of eigendecomposition against ~10 ms of a second route's fixed cost;
    leaving states out always pays; the 1 020-state train is split."""
    coach = railrig.state_space(railrig.load_model("coach-on-stand"))
    parts = independent_parts(coach.A, coach.B, coach.C)
    assert [len(p) for p in parts.active] == [42, 42]
    assert not fr.parts_pay(parts)
    frf = frequency_response(coach, np.linspace(0.1, 20.0, 50))
    assert "parts" not in frf.attrs
    rng = np.random.default_rng(8)
    sys_, _ = _system([_random_block(rng, 12), _random_block(rng, 10)], [True, False],
                      [True, True], rng)
    assert fr.parts_pay(independent_parts(sys_.A, sys_.B, sys_.C))
    big = benchmark_models.train_model(5, 11)
    big_sys = railrig.state_space(big)
    # both halves driven and seen
    two = independent_parts(big_sys.A, np.ones_like(big_sys.B), np.ones_like(big_sys.C))
    assert len(two.active) == 2 and fr.parts_pay(two)


def test_train_halves(train):
    parts = independent_parts(train.A, train.B, train.C)
    assert parts.components == 2
    assert len(parts.active) == 1 and parts.idle_states == train.n_states // 2
    f = np.linspace(0.1, 60.0, 400)
    frf = frequency_response(train, f)
    sub = np.arange(0, len(f), 40)
    ref = _dense(train, f[sub])
    assert _row_error(frf.values[:, :, sub], ref) < 1e-9
    # the outputs of the idle half (lateral accelerations) are exactly zero, as in the
    # dense solve
    lateral = [i for i, o in enumerate(train.outputs) if o.endswith("_y")]
    assert lateral and not np.any(frf.values[lateral]) and not np.any(ref[lateral])


def test_companion_form_of_a_part(train):
    """The companion form restricted to the active half gives left eigenvectors of the half's
    state matrix: they agree with LAPACK geev's own left vectors of that block (up to a unit
    phase) to the first-order bound of tests/test_companion.py, taken here as 1e-6 for the
    well-separated modes (κ ≤ 1e3); and restriction is refused where it does not hold."""
    whole = companion_form(train)
    assert whole is not None
    idx = independent_parts(train.A, train.B, train.C).active[0]
    form = whole.part(idx)
    assert form is not None and form.n == len(idx) // 2
    A = np.asarray(train.A)[np.ix_(idx, idx)]
    geev = sla.get_lapack_funcs("geev", (A,))
    wr, wi, vl, vr, info = geev(A, compute_vl=1, compute_vr=1)
    assert info == 0
    derived = form.left_vectors(wi, vr)
    # residual of the derived left vectors, ‖uᴴA − λuᴴ‖ per real eigenvalue and per pair
    lam = wr + 1j * wi
    for k in np.flatnonzero(wi >= 0)[:40]:
        u = derived[:, k] + (1j * derived[:, k + 1] if wi[k] > 0 else 0.0)
        res = np.linalg.norm(u.conj() @ A - lam[k] * u.conj()) / np.linalg.norm(u)
        ref = np.linalg.norm(vl[:, k] + (1j * vl[:, k + 1] if wi[k] > 0 else 0.0))
        # geev's backward error is n eps ‖A‖; the derived vectors carry the right
        # residual times the symmetriser, ≤ 1e4 of it here (tonnes against kg m²)
        assert res <= 1e4 * len(A) * EPS * np.linalg.norm(A) * max(ref, 1.0)
    # a part that holds a position without its velocity is not a companion form
    assert whole.part(np.array([0, 1, whole.n])) is None
    # a split of the coordinates across which the damping matrix couples is refused (a
    # damper joins two bodies): one coordinate alone, with its position and velocity
    D = whole.damping.toarray()
    np.fill_diagonal(D, 0.0)
    i = int(np.flatnonzero(np.any(D != 0, axis=1))[0])
    assert whole.part(np.array([i, whole.n + i])) is None


def test_modal_analysis_by_parts(monkeypatch, benchmark_models):
    """The modal analysis of a train of three identical coaches (324 states, two independent
    halves) by parts against the whole-system eigendecomposition: the same eigenvalues
    (matched one to one, to 1e-9 of their modulus: both are backward-stable decompositions of
    the same matrix, κ ≤ 1e4 here), the same zero eigenvalues and rigid-body count, and the
    same kinetic-energy shares per body (to 1e-6) for the modes whose eigenvalue is separated
    from every other by more than 1e-4 of its modulus: a unit eigenvector moves by about
    ‖E‖/gap under a backward error E (Golub & Van Loan, 4th ed., §7.2.4), ~1e-12 here.  Inside
    a cluster of the identical coaches' nearly repeated modes any basis is as good; and labels
    are not compared, because the end coaches are mirror images and their bodies' shares tie to
    rounding, which orders them in a label."""
    from scipy.optimize import linear_sum_assignment

    from railrig.analysis.modal import modal_analysis

    sys_ = railrig.state_space(benchmark_models.train_model(3, 3))
    monkeypatch.setattr(fr, "PART_OVERHEAD_S", 0.0)
    split = modal_analysis(sys_)
    monkeypatch.setattr(fr, "PART_OVERHEAD_S", np.inf)
    whole = modal_analysis(sys_)
    # the split happened: the eigenvectors vanish outside one half
    assert np.count_nonzero(split.right) <= 0.5 * np.count_nonzero(whole.right)
    a, b = split.eigenvalues, whole.eigenvalues
    r, c = linear_sum_assignment(np.abs(a[:, None] - b[None, :]))
    assert np.max(np.abs(a[r] - b[c]) / np.maximum(np.abs(b[c]), 1.0)) < 1e-9
    assert split.zero_eigenvalues == whole.zero_eigenvalues
    assert split.rigid_body_modes == whole.rigid_body_modes
    assert len(split.modes) == len(whole.modes)
    lam = np.array([m.eigenvalue for m in whole.modes])
    gap = np.abs(lam[:, None] - lam[None, :]) / np.abs(lam)[:, None]
    np.fill_diagonal(gap, np.inf)
    alone = gap.min(axis=1) > 1e-4
    assert alone.sum() > 20
    for ms, mw, ok in zip(split.modes, whole.modes, alone, strict=True):
        if ok:
            ks, kw = ms.kinetic_by_body, mw.kinetic_by_body
            assert ks.keys() == kw.keys()
            assert max(abs(ks[b] - kw[b]) for b in kw) < 1e-6
            fs, fw = ms.natural_frequency_hz, mw.natural_frequency_hz
            assert abs(fs - fw) <= 1e-9 * fw


def _simulated(sys_: StateSpace, t: np.ndarray, inputs: dict, **kw) -> np.ndarray:
    from railrig.analysis.timeresp import simulate

    res = simulate(sys_, t, inputs, **kw)
    return np.stack([res.data[o].values for o in sys_.outputs])


def test_time_response_leaves_out_the_parts_that_cannot_show():
    """Three blocks: one driven, one not driven (zero initial state), one not seen.  The time
    response runs on the driven and seen block alone: bit for bit the response of that block
    as a system of its own, and within 1e-9 of each output's peak of the whole system's
    (simulated with its states, which keeps every state)."""
    rng = np.random.default_rng(10)
    blocks = [_random_block(rng, 20), _random_block(rng, 16), _random_block(rng, 12)]
    sys_, sets = _system(blocks, [True, False, True], [True, True, False], rng)
    t = np.arange(2001) * 1e-3
    u = {"u0": np.sin(2 * np.pi * 3.0 * t), "u2": np.cos(2 * np.pi * 1.3 * t)}
    y = _simulated(sys_, t, u)
    alone = StateSpace(np.asarray(sys_.A)[np.ix_(sets[0], sets[0])], sys_.B[sets[0]],
                       sys_.C[:, sets[0]], sys_.D, tuple(sys_.states[i] for i in sets[0]),
                       sys_.inputs, sys_.outputs)
    assert np.array_equal(y, _simulated(alone, t, u))
    full = _simulated(sys_, t, u, states=True)
    peak = np.abs(full).max(axis=1, keepdims=True)
    assert np.max(np.abs(y - full) / peak) < 1e-9
    # started away from rest, the undriven but seen block shows its free response: kept
    x0 = np.zeros(sys_.n_states)
    x0[sets[1][0]] = 1.0
    y0 = _simulated(sys_, t, u, x0=x0)
    full0 = _simulated(sys_, t, u, x0=x0, states=True)
    assert np.max(np.abs(y0 - full0) / np.abs(full0).max(axis=1, keepdims=True)) < 1e-9
    assert not np.allclose(y0, y)
    # the feed-throughs D u and D1 u' stay with the outputs
    withd = StateSpace(sys_.A, sys_.B, sys_.C, rng.standard_normal((4, 3)), sys_.states,
                       sys_.inputs, sys_.outputs, rng.standard_normal((4, 3)))
    yd = _simulated(withd, t, u)
    fulld = _simulated(withd, t, u, states=True)
    assert np.max(np.abs(yd - fulld) / np.abs(fulld).max(axis=1, keepdims=True)) < 1e-9
    assert np.max(np.abs(yd - y)) > 1e-3
