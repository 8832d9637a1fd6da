"""Large-model routes (railrig.analysis.largescale) and the route choice of
railrig.analysis.frequency, checked
against dense references: numpy/scipy eigenvalues matched by optimal assignment, dense LU
solves per frequency, scipy.signal.lsim."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as sps
from scipy.optimize import linear_sum_assignment

import railrig
from railrig.analysis import largescale as ls
from railrig.analysis.frequency import frequency_response, route_costs
from railrig.errors import AnalysisError


def _chain(n: int, rng: np.random.Generator, outputs: str = "acceleration") -> railrig.Model:
    """A grounded lateral–vertical chain of n two-DOF masses with force inputs at both ends,
    random masses, stiffnesses and (non-proportional) dampings."""
    bodies, elements = [], []
    for i in range(n):
        bodies.append({"name": f"m{i}", "mass": float(rng.uniform(20, 80)),
                       "inertia": [1.0, 1.0, 1.0], "position": [float(i), 0.0, 0.0],
                       "dofs": ["y", "z"]})
        prev = "ground" if i == 0 else f"m{i - 1}"
        elements.append({"name": f"e{i}", "type": "bushing", "body_i": prev,
                         "body_j": f"m{i}", "point": [i - 0.5, 0.0, 0.0],
                         "k": rng.uniform(1e5, 1e6, 3).tolist(),
                         "c": rng.uniform(10, 300, 3).tolist()})
    inputs = [{"name": "Fz0", "type": "force", "body": "m0", "point": [0, 0, 0],
               "direction": [0, 0, 1]},
              {"name": "Fy1", "type": "force", "body": f"m{n - 1}",
               "point": [n - 1.0, 0, 0], "direction": [0, 1, 0]}]
    outs = [{"name": f"o{i}{d}", "type": outputs, "body": f"m{i}", "point": [float(i), 0, 0],
             "direction": v} for i in (0, n // 2, n - 1)
            for d, v in (("y", [0, 1, 0]), ("z", [0, 0, 1]))]
    return railrig.model_from_dict({"format": "railrig/1", "name": f"chain{n}",
                                    "bodies": bodies, "elements": elements,
                                    "inputs": inputs, "outputs": outs})


def _rel(h, ref):
    """Largest error per output relative to that output's largest |H| (rows of zeros: abs)."""
    scale = np.abs(ref).max(axis=(1, 2), keepdims=True)
    scale[scale == 0] = 1.0
    return float(np.max(np.abs(h - ref) / scale))


def test_lowest_modes_match_dense_eigenvalues():
    model = _chain(60, np.random.default_rng(1))
    A = railrig.state_space(model).A
    dense = np.linalg.eigvals(A)
    low = ls.lowest_modes(model, 30)
    k = len(low.eigenvalues)
    assert k >= 29                         # a conjugate pair cut at the 30th may be dropped
    near = dense[np.argsort(np.abs(dense - low.shift))[:k]]
    cost = np.abs(low.eigenvalues[:, None] - near[None, :])
    r, c = linear_sum_assignment(cost)
    # ARPACK at tol=0 converges ν = 1/(λ − σ) to machine precision; the dense eigenvalues
    # of this well-conditioned chain carry ~1e-14 relative error: 1e-9 is a wide margin
    assert np.max(cost[r, c] / np.abs(near[c])) < 1e-9
    assert np.max(low.residuals) < 1e-10  # backward error of each pair, ~1e-16 expected
    # every eigenvalue not returned lies at least `radius` from the shift
    rest = np.setdiff1d(np.arange(len(dense)), np.argsort(np.abs(dense - low.shift))[:k])
    assert np.min(np.abs(dense[rest] - low.shift)) >= low.radius * (1 - 1e-9)
    assert low.attrs["memory_bytes"] > 0


def test_lowest_modes_singular_stiffness_uses_a_shift():
    # the coach on its stand has a free longitudinal rigid-body mode: K is singular
    model = railrig.load_model("coach-on-stand")
    dense = np.linalg.eigvals(railrig.state_space(model).A)
    low = ls.lowest_modes(model, 20)
    assert low.shift < 0
    near = dense[np.argsort(np.abs(dense - low.shift))[:len(low.eigenvalues)]]
    cost = np.abs(low.eigenvalues[:, None] - near[None, :])
    r, c = linear_sum_assignment(cost)
    # relative to the spectral scale: the rigid-body pair's eigenvalues are ~1e-8·‖A‖
    # (rounding of a defective pair); others agree to ~1e-12 of |λ|
    assert np.max(cost[r, c]) < 1e-6 * np.max(np.abs(near))


def test_direct_frequency_response_matches_dense_solve():
    model = _chain(40, np.random.default_rng(2))
    f = np.linspace(0.2, 40.0, 50)
    ref = frequency_response(model, f, method="direct").values
    out = ls.frequency_response(model, f, method="direct")
    # both are backward-stable LU solves of the same H: 1e-9, the accuracy target
    # (measured ~1e-12)
    assert _rel(out.values, ref) < 1e-9
    assert out.method in ("banded", "sparse")
    assert out.attrs["n_direct"] == len(f)


def test_modal_truncation_estimate_bounds_true_error():
    model = _chain(50, np.random.default_rng(3))
    f = np.linspace(0.1, 30.0, 120)
    s = 2j * np.pi * f
    ref = frequency_response(model, f, method="direct").values
    eq = ls.second_order(model)
    checked = 0
    for k in (20, 40, 80):
        modes = ls.lowest_modes(model, k)
        h, est = ls.ModalTruncation(eq, modes).evaluate(s)
        err = np.abs(h - ref)
        # where the estimate is finite it must bound the true error, apart from the
        # rounding of the dense reference itself (1e-12 of each output's scale); the
        # estimate carries a factor 2 over its two computed terms, which alone came within
        # 0.96 of the error here, so the worst ratio is about 0.5
        floor = np.broadcast_to(1e-12 * np.abs(ref).max(axis=(1, 2), keepdims=True),
                                err.shape)
        finite = np.isfinite(est)
        worst = np.max(err[finite] / (est[finite] + floor[finite]), initial=0.0)
        assert worst <= 1.0, (k, worst)
        checked += int(finite.sum())
    assert checked > 1000
    # with the fallback, the result meets its tolerance everywhere
    out = ls.frequency_response(model, f, method="modal", n_modes=80, tol=1e-6)
    # truncated frequencies have estimate ≤ 1e-6 of the output scale, and the estimate
    # bounds the error (above); the rest are direct solves (~1e-12)
    assert _rel(out.values, ref) < 1e-6
    assert 0 < out.attrs["n_direct"] < len(f)
    assert out.attrs["error_estimate"] <= 1e-6
    # the per-frequency estimate: NaN exactly where a frequency was solved directly, else
    # within the tolerance, and it bounds the true error there (as above, 1e-12 floor)
    by_f = out.attrs["error_estimate_by_frequency"]
    assert by_f.shape == f.shape
    assert int(np.isnan(by_f).sum()) == out.attrs["n_direct"]
    truncated = ~np.isnan(by_f)
    assert np.all(by_f[truncated] <= 1e-6)
    scale = np.abs(ref).max(axis=(1, 2))
    true = np.max(np.abs(out.values - ref) / scale[:, None, None], axis=(0, 1))
    assert np.all(true[truncated] <= by_f[truncated] + 1e-12)


def test_large_simulate_matches_lsim():
    model = _chain(30, np.random.default_rng(4))
    sys_ = railrig.state_space(model)
    t = np.arange(6000) * 1e-3
    u = 100.0 * np.sin(2 * np.pi * 3.0 * t) * np.sin(np.pi * t / 3.0) ** 2 * (t < 3.0)
    out = ls.simulate(model, t, {"Fz0": u}, n_modes=100)
    j = sys_.inputs.index("Fz0")
    _, y, _ = sps.lsim((sys_.A, sys_.B[:, [j]], sys_.C, sys_.D[:, [j]]), u, t, interp=True)
    for o, name in enumerate(sys_.outputs):
        peak = np.abs(y[:, o]).max()
        if peak == 0:
            continue
        # 100 of 120 modes and the static residual: the omitted modes lie above 5x the
        # excitation band; measured 1e-6 of the peak; the difference quotients u', u'' add
        # O(h²) = 1e-6 relative at 3 Hz and 1 ms
        assert np.abs(out[name] - y[:, o]).max() < 1e-4 * peak, name


@pytest.mark.parametrize("n_modes, pulse_s", [(16, 0.5), (40, 0.2)])
def test_simulate_error_estimate_covers_the_true_truncation_error(n_modes, pulse_s):
    """Few modes and a pulse whose u'' jumps at the start: the truncation error is large
    (accelerations), and the estimate (Fourier inversion bound with |ΔH| from direct solves)
    must cover the true error against lsim on every output, without being uselessly loose."""
    model = _chain(30, np.random.default_rng(4))
    sys_ = railrig.state_space(model)
    t = np.arange(4000) * 1e-3
    u = 100.0 * np.where(t < pulse_s, np.sin(np.pi * t / pulse_s) ** 2, 0.0)
    out = ls.simulate(model, t, {"Fz0": u}, n_modes=n_modes)
    j = sys_.inputs.index("Fz0")
    _, y, _ = sps.lsim((sys_.A, sys_.B[:, [j]], sys_.C, sys_.D[:, [j]]), u, t, interp=True)
    peak = np.abs(y).max()
    assert 0 < out.data.attrs["truncation_error_estimate_relative"]
    for o, name in enumerate(sys_.outputs):
        err = np.abs(out[name] - y[:, o]).max()
        est = out.data[name].attrs["truncation_error_estimate"]
        # lsim's own error (exact discretisation, O(eps) per step) and the O(h²) difference
        # quotients of u', u'' (1e-6 relative at these pulse lengths) are far below the
        # truncation error of 16/40 modes (measured 1e-3 … 1e-1 of the peak), so ``err`` is the
        # truncation's; the estimate is a triangle-inequality bound up to the sampling of
        # |ΔH| (measured err/est 0.2–0.8 on trains and chains), so it must cover err, with
        # 1e-6 of the peak for the other errors
        assert err <= est + 1e-6 * peak, (name, err, est)
        # and it must say something: not more than 30x the true error where the error is
        # well above the other errors (measured at most ~5x)
        if err > 1e-4 * peak:
            assert est <= 30 * err, (name, err, est)


def test_route_choice_is_reported_and_follows_the_structure():
    # the chain's lateral and vertical halves are independent parts of 600 states each
    # (railrig.equations.decoupling); at that size a banded LU per frequency (half-bandwidth a
    # few entries) is an order of magnitude below the eigendecomposition (~0.2 s)
    chain = railrig.state_space(_chain(300, np.random.default_rng(5), "displacement"))
    f = np.linspace(0.1, 50.0, 400)
    out = frequency_response(chain, f)
    assert out.method == "banded"
    assert "cheapest" in out.attrs["route_reason"]
    assert "banded" in out.attrs["route_estimates"]
    ref = frequency_response(chain, f[::40], method="direct").values
    assert _rel(out.values[:, :, ::40], ref) < 1e-9   # the accuracy target
    coach = railrig.state_space(railrig.load_model("coach-on-stand"))
    choice = route_costs(coach, 2000)
    assert choice.method in choice.estimates
    assert choice.estimates[choice.method] == min(choice.estimates.values())


def test_memory_limit_is_named(monkeypatch):
    monkeypatch.setenv("RAILRIG_MEMORY_LIMIT", str(10 * 2**20))     # 10 MiB
    assert ls.memory_limit() == 10 * 2**20
    with pytest.raises(AnalysisError, match="memory limit of 0.0 GiB"):
        ls.check_dense_fits(2000)
    ls.check_dense_fits(100)                                          # 0.7 MB fits
    # the automatic frequency-response route leaves the dense routes out and says so
    chain = railrig.state_space(_chain(300, np.random.default_rng(6), "displacement"))
    out = frequency_response(chain, [1.0, 2.0])
    assert out.method in ("banded", "sparse")
    assert "memory limit" in out.attrs["route_reason"]
    monkeypatch.setenv("RAILRIG_MEMORY_LIMIT", "lots")
    with pytest.raises(railrig.InputError, match="RAILRIG_MEMORY_LIMIT"):
        ls.memory_limit()


def _random_banded_equations(n: int, band: int, p: int, m: int,
                             rng: np.random.Generator) -> ls.SecondOrder:
    """SecondOrder equations with non-symmetric banded C and K (half-bandwidth ``band``,
    diagonally dominant so that Z(s) is well conditioned), positive diagonal M, random
    displacement/velocity/acceleration outputs and force inputs."""
    import scipy.sparse as sp

    def banded(scale):
        diags = [rng.uniform(-1, 1, n - abs(d)) * scale for d in range(-band, band + 1)]
        a = sp.diags(diags, list(range(-band, band + 1)), format="csc")
        return (a + sp.identity(n, format="csc") * (2 * band + 2) * scale).tocsc()

    M = sp.diags(rng.uniform(1.0, 3.0, n), format="csc")
    C, K = banded(5.0), banded(1.0e4)
    return ls.SecondOrder(M, C, K, rng.standard_normal((n, m)), np.zeros((n, m)),
                          rng.standard_normal((p, n)), rng.standard_normal((p, n)),
                          rng.standard_normal((p, n)), np.zeros((p, m)), np.zeros((p, m)),
                          tuple(f"q{i}" for i in range(n)), tuple(f"u{j}" for j in range(m)),
                          tuple(f"y{i}" for i in range(p)), ("N",) * m, ("m",) * p, "banded")


@pytest.mark.parametrize("p, m", [(5, 2), (2, 5)])
def test_banded_direct_solves_match_dense_solves_both_orientations(p, m):
    # p < m takes the transposed solve Z(s)ᵀ W = Y(s)ᵀ; the matrices are not symmetric, so
    # a wrong transpose of the band storage would show
    eq = _random_banded_equations(60, 3, p, m, np.random.default_rng(11))
    f = np.linspace(0.5, 30.0, 7)
    out = ls.frequency_response(eq, f, method="direct")
    assert out.method == "banded"
    M, C, K = (a.toarray() for a in (eq.mass, eq.damping, eq.stiffness))
    ref = np.empty((p, m, len(f)), dtype=complex)
    for k, fk in enumerate(f):
        s = 2j * np.pi * fk
        ref[:, :, k] = (eq.output_q + s * eq.output_v + s * s * eq.output_a) @ np.linalg.solve(
            s * s * M + s * C + K, eq.input_matrix)
    # both are backward-stable LU solves of a diagonally dominant (condition ~10) Z(s):
    # differences at rounding level ~1e-15; 1e-12 leaves a 100x margin
    assert _rel(out.values, ref) < 1e-12


def test_auto_with_modes_short_of_the_band_says_so_and_stays_accurate():
    """10 modes of a 100-DOF chain reach a few Hz of a 0.1–30 Hz band: the automatic choice
    either computes more modes or solves the frequencies beyond their reach directly (by
    the measured costs, so either may run here), says which in route_reason, and meets
    the accuracy target either way."""
    model = _chain(50, np.random.default_rng(3))
    f = np.linspace(0.1, 30.0, 120)
    ref = frequency_response(model, f, method="direct").values
    out = ls.frequency_response(model, f, method="auto", n_modes=10)
    reason = out.attrs["route_reason"]
    if out.method.startswith("modal"):
        assert "modes reach" in reason
        assert ("more modes computed" in reason) != ("direct solves taken" in reason)
        if "direct solves taken" in reason:
            assert out.attrs["n_direct"] > 0
    # truncated frequencies meet tol = 1e-9 by their estimate (which bounds the error, see
    # the test above); the others are backward-stable direct solves (~1e-12)
    assert _rel(out.values, ref) < 1e-8
