"""The one definition of zero / stable / rigid-body eigenvalues (railrig.equations.spectrum).

References: the free-free Euler-Bernoulli beam, f_k = (β_k L)² / (2π L²) √(EI/μ) with
β_1 L = 4.730040745 (Blevins, Formulas for Natural Frequency and Mode Shape, 1979, table 8-1);
the counts of zero eigenvalues from the rank of the stiffness (six rigid-body motions of a free
body in space), and the first-order perturbation bound |δλ| ≤ κ ‖E‖ (Wilkinson, The Algebraic
Eigenvalue Problem, 1965, §2.8) for the tolerance.
"""

import copy
import dataclasses
import math

import numpy as np
import pytest

import railrig
from gallery import free_pair, grounded_pair, single_dof
from matching import assert_same_spectrum
from railrig.analysis.gramians import gramians
from railrig.analysis.reduction import balanced_truncation
from railrig.equations.spectrum import (
    SpectrumWarning,
    require_asymptotic_stability,
    rigid_body_count,
    spectrum,
    zero_eigenvalues,
)
from railrig.errors import AnalysisError
from railrig.library.rfe import euler_bernoulli_free_free, rfe_beam

L, MU, EI_V, EI_L = 24.0, 1300.0, 5.0e9, 2.2e10


def free_free_carbody(n: int):
    """A 24 m carbody shell as a free-free RFE beam (1300 kg/m, EI 5e9 / 2.2e10 N m², ζ 0.02)."""
    m = MU * L
    b = rfe_beam("carbody", length=L, mass=m, inertia=[5.0e4, m * L**2 / 12, m * L**2 / 12],
                 position=[0.0, 0.0, 0.0], n_elements=n, EI_vertical=EI_V, EI_lateral=EI_L,
                 GJ=1.2e9, damping_ratio=0.02)
    doc = {"format": "railrig/1", "name": f"carbody-rfe-{n}",
           "metadata": {"structures": {"carbody": b.segments}},
           "bodies": b.bodies, "elements": b.elements, "constraints": b.constraints}
    return railrig.model_from_dict(doc)


@pytest.mark.parametrize("n", [32, 64])
def test_free_free_beam_keeps_its_first_bending_mode(n):
    # n = 64: stiff short segments give real eigenvalues up to ~3.5e7 1/s, 4.6e5 times the
    # first bending mode; a zero rule relative to max|λ| swallowed it
    res = railrig.modal_analysis(free_free_carbody(n))
    assert res.rigid_body_modes == 6          # a free body in space
    assert res.zero_eigenvalues == 12         # one Jordan pair each
    first = res.modes[0]
    assert first.label == "carbody first vertical bending"
    f1 = euler_bernoulli_free_free(EI_V, MU, L, 1)[0]
    assert f1 == pytest.approx(12.1239, abs=1e-4)  # the closed form itself
    # the RFE chain converges as O(Δ⁴) (tests/test_rfe.py): ~3e-7 at n = 32; 1e-5 is 30x that
    assert first.natural_frequency_hz == pytest.approx(f1, rel=1e-5)
    # stiffness-proportional damping set for ζ = 0.02 at the continuum's ω_1: ζ scales with
    # ω_mode / ω_1, equal to 1 within the same 1e-5
    assert first.damping_ratio == pytest.approx(0.02, rel=1e-5)
    lateral = [m for m in res.modes if m.label == "carbody first lateral bending"]
    assert len(lateral) == 1
    fl = euler_bernoulli_free_free(EI_L, MU, L, 1)[0]
    assert lateral[0].natural_frequency_hz == pytest.approx(fl, rel=1e-5)


def test_every_zero_eigenvalue_well_inside_and_every_mode_well_outside_its_bound():
    spec = spectrum(railrig.state_space(free_free_carbody(64)))
    ratio = np.abs(spec.eigenvalues) / spec.tolerance
    # the decision is not close on any kernel set: zeros at < 1e-4 of their bound (measured
    # ~5e-6), the lowest mode at > 1e2 times its bound (measured ~1e3)
    assert np.all(ratio[spec.zero] < 1e-4)
    assert np.all(ratio[~spec.zero] > 1e2)


def test_wide_spectrum_keeps_every_mode():
    # two uncoupled oscillators 1e8 apart in |λ|: 0.01 rad/s and 1e6 rad/s, ζ = 0.05 each
    doc = copy.deepcopy(single_dof(m=1000.0, k=1000.0 * 0.01**2, c=2 * 0.05 * 0.01 * 1000.0))
    stiff = copy.deepcopy(doc["bodies"][0])
    stiff.update(name="stiff", mass=1.0, position=[1.0, 0.0, 0.0])
    doc["bodies"].append(stiff)
    doc["elements"].append({"name": "stiff_spring", "body_i": "ground",
                            "point_i": [1.0, 0.0, 0.0], "body_j": "stiff", "axis": [0, 0, 1],
                            "k": 1.0e12, "c": 2 * 0.05 * 1.0e6})
    res = railrig.modal_analysis(railrig.model_from_dict(doc))
    assert res.zero_eigenvalues == 0 and res.rigid_body_modes == 0
    wn = sorted(2 * math.pi * m.natural_frequency_hz for m in res.modes)
    # simple, well-conditioned eigenvalues: relative accuracy ~eps κ; 1e-9 is far above that
    np.testing.assert_allclose(wn, [0.01, 1.0e6], rtol=1e-9)


def test_jordan_pair_and_well_conditioned_small_eigenvalue():
    rng = np.random.default_rng(14)
    Q, _ = np.linalg.qr(rng.standard_normal((4, 4)))
    # a rigid-body Jordan block [[0, 1], [0, 0]] next to two simple eigenvalues −1e-8, −1e4
    J = np.array([[0.0, 1.0, 0, 0], [0, 0, 0, 0], [0, 0, -1e-8, 0], [0, 0, 0, -1e4]])
    lam, zero, tol = zero_eigenvalues(Q @ J @ Q.T)
    assert zero.sum() == 2
    small = np.argmin(np.where(zero, np.inf, np.abs(lam)))
    # the bound τ = 10 n eps ‖A_b‖ κ ≈ 3e-10 guarantees |λ̂ − λ| ≤ τ: rel 1e-1 is 30x that
    assert lam[small].real == pytest.approx(-1e-8, rel=1e-1)
    # and −1e-8 is told apart from 0 with a margin of ≥ 10 (measured ~40 for ‖A‖ = 1e4)
    assert abs(lam[small]) > 10 * tol[small]


def test_rigid_body_count_from_stiffness_null_space():
    free = rigid_body_count(railrig.state_space(railrig.model_from_dict(free_pair())))
    assert (free.rigid_body_modes, free.damper_restrained, free.expected_zero_eigenvalues) == \
        (6, 0, 12)
    grounded = rigid_body_count(railrig.state_space(railrig.model_from_dict(grounded_pair())))
    assert grounded.expected_zero_eigenvalues == 0


def test_a_body_held_by_a_damper_alone_has_one_zero_eigenvalue():
    doc = single_dof(m=100.0, k=0.0, c=200.0)
    system = railrig.state_space(railrig.model_from_dict(doc))
    count = rigid_body_count(system)
    assert (count.rigid_body_modes, count.damper_restrained,
            count.expected_zero_eigenvalues) == (1, 1, 1)
    spec = spectrum(system, check="raise")
    assert spec.n_zero == 1
    other = spec.eigenvalues[~spec.zero]
    # the other eigenvalue is −c/m = −2 1/s exactly up to rounding (2x2 problem: 1e-12)
    np.testing.assert_allclose(other, [-2.0], rtol=1e-12)
    assert spec.describe().startswith("stable apart from 1 zero eigenvalue")


def test_consistency_check_flags_a_disagreement():
    system = railrig.state_space(railrig.model_from_dict(grounded_pair()))
    # the same mechanics, but a state matrix with a position state decoupled and frozen: the
    # physics says no zero eigenvalue, the matrix has one
    A = system.A.copy()
    A[:, 0] = 0.0
    A[0, :] = 0.0
    broken = dataclasses.replace(system, A=A)
    with pytest.raises(AnalysisError, match="stiffness null space"):
        spectrum(broken, check="raise")
    with pytest.warns(SpectrumWarning, match="0 zero eigenvalue"):
        spec = spectrum(broken, check="warn")
    assert spec.n_zero == 0  # the physics decides


@pytest.fixture(scope="module")
def stand():
    return railrig.state_space(railrig.load_model("coach-on-stand"))


def test_gramians_refuse_the_coach_on_stand(stand):
    # its rigid-body pair comes out at Re λ ~ ±1e-11 depending on the BLAS kernel set; the
    # rule decides by |λ| against the rounding bound, so the answer is the same on all
    with pytest.raises(AnalysisError, match=r"not asymptotically stable \(stable apart from 2 "
                                            r"zero eigenvalue\(s\) \(1 rigid-body mode"):
        gramians(stand)
    with pytest.raises(AnalysisError, match="not asymptotically stable"):
        require_asymptotic_stability(stand, "check")


def test_balanced_truncation_keeps_exactly_the_non_stable_eigenvalues(stand):
    sub = stand.select(outputs=["d_secondary_1L_z"])
    spec = spectrum(sub)
    red = balanced_truncation(sub, order=24)
    assert red.info["marginally_stable_states"] == int((~spec.stable).sum()) >= 2
    kept = red.system.A[:red.info["marginally_stable_states"], :red.info[
        "marginally_stable_states"]]
    lam_kept, _, _ = zero_eigenvalues(kept)
    # the kept block is T11 of an ordered Schur form: its eigenvalues are those of A moved by
    # ~eps ‖A_b‖ κ, within each one's bound τ = 10 n eps ‖A_b‖ κ (a factor 10 n = 840 to spare)
    assert_same_spectrum(lam_kept, spec.eigenvalues[~spec.stable],
                         atol=spec.tolerance[~spec.stable])
