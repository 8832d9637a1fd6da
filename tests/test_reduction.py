"""Model reduction against analytic Guyan results, the balanced-truncation bound and
python-control/slycot (``balred``, ``hsvd``) as oracles."""

from __future__ import annotations

import json

import control
import numpy as np
import pytest
import scipy.linalg

import railrig
from gallery import two_mass_chain
from matching import assert_same_spectrum
from railrig.analysis.frequency import frequency_response
from railrig.analysis.reduction import (
    balanced_truncation,
    compare,
    guyan,
    lock,
    modal_truncation,
)
from railrig.cli import main
from railrig.errors import AnalysisError, InputError, LabelError


def _frf(system, f):
    """H(j2πf), dims (output, input, frequency): railrig's frequency response by one dense LU
    solve per frequency (the "direct" route)."""
    return frequency_response(system, f, method="direct").values



def damped_chain(n: int = 6) -> railrig.Model:
    """n masses in a chain to ground with dampers (stable), force at the first mass."""
    bodies = [{"name": f"m{i}", "mass": 50.0 + 10 * i, "inertia": [1.0, 1.0, 1.0],
               "position": [0.0, 0.0, float(i)], "dofs": ["z"]} for i in range(1, n + 1)]
    elements = [{"name": "k1", "body_i": "ground", "point_i": [0, 0, 0.5], "body_j": "m1",
                 "axis": [0, 0, 1], "k": 2.0e5, "c": 300.0}]
    for i in range(2, n + 1):
        elements.append({"name": f"k{i}", "body_i": f"m{i - 1}", "point_i": [0, 0, i - 0.5],
                         "body_j": f"m{i}", "axis": [0, 0, 1], "k": 1.0e5 * (1 + 0.3 * i),
                         "c": 120.0})
    return railrig.model_from_dict({
        "format": "railrig/1", "name": f"damped-chain-{n}", "bodies": bodies,
        "elements": elements,
        "inputs": [{"name": "F1", "type": "force", "body": "m1", "point": [0, 0, 1.0],
                    "direction": [0, 0, 1]}],
        "outputs": [{"name": f"z{n}", "type": "displacement", "body": f"m{n}",
                     "point": [0, 0, float(n)], "direction": [0, 0, 1]},
                    {"name": "z1", "type": "displacement", "body": "m1",
                     "point": [0, 0, 1.0], "direction": [0, 0, 1]}]})


def _hinf(system_a, system_b, f):
    Ha, Hb = _frf(system_a, f), _frf(system_b, f)
    return max(np.linalg.norm(Ha[:, :, k] - Hb[:, :, k], 2) for k in range(f.size))


# ----------------------------------------------------------------------- Guyan
def test_guyan_two_dof_analytic():
    m1, m2, k1, k2 = 200.0, 50.0, 8.0e4, 2.0e4
    model = railrig.model_from_dict(two_mass_chain(m1, m2, k1, k2))
    # master z1, slave z2: z2 = z1 statically → M_r = m1 + m2, K_r = k1
    r = guyan(model, ["m1.z"])
    np.testing.assert_allclose(r.mass, [[m1 + m2]], rtol=1e-14)
    np.testing.assert_allclose(r.stiffness, [[k1]], rtol=1e-12)
    # master z2, slave z1: z1 = k2/(k1+k2) z2 → K_r = k1 k2/(k1+k2), M_r = m2 + m1 (k2/(k1+k2))²
    r = guyan(model, ["m2.z"])
    a = k2 / (k1 + k2)
    np.testing.assert_allclose(r.stiffness, [[k1 * k2 / (k1 + k2)]], rtol=1e-12)
    np.testing.assert_allclose(r.mass, [[m2 + m1 * a**2]], rtol=1e-14)
    # the reduced frequency (Rayleigh quotient of the static shape) bounds the first one above
    f_r = np.sqrt(r.stiffness[0, 0] / r.mass[0, 0]) / (2 * np.pi)
    f_1 = railrig.modal_analysis(model).modes[0].natural_frequency_hz
    assert f_r >= f_1
    # static: Guyan is exact at zero frequency for forces on the master
    H0 = _frf(r.system, [0.0])
    H0_full = _frf(r.full, [0.0])
    np.testing.assert_allclose(H0[:, 1], H0_full[:, 1], rtol=1e-12)


def test_guyan_errors():
    model = railrig.model_from_dict(two_mass_chain())
    with pytest.raises(LabelError, match="unknown coordinate"):
        guyan(model, ["m3.z"])
    with pytest.raises(AnalysisError, match="make it a master"):
        guyan(railrig.load_model("coach-on-stand"), ["carbody.z"])


# ----------------------------------------------------------------------- balanced truncation
@pytest.mark.parametrize("order", [2, 4, 6, 8])
def test_balanced_truncation_bound_and_oracle(order):
    model = damped_chain(6)
    full = railrig.state_space(model)
    red = balanced_truncation(full, order=order)
    hsv = red.hankel_singular_values
    # Hankel singular values against SLICOT (control.hsvd → AB13AD): two routes, 1e-8 relative
    np.testing.assert_allclose(hsv, control.hsvd(control.ss(full.A, full.B, full.C, full.D)),
                               rtol=1e-8)
    f = np.concatenate([[0.0], np.geomspace(0.01, 1e3, 3000)])
    err = _hinf(full, red.system, f)
    # Glover's bounds: σ_{r+1} ≤ ‖H − H_r‖∞ ≤ 2 Σ_{k>r} σ_k; the grid can only under-estimate
    # the H∞ norm, so the upper bound is checked strictly and the lower one with 1 % slack
    assert err <= red.error_bound * (1 + 1e-9)
    assert err >= 0.99 * hsv[order]
    # same reduced transfer function as python-control's balred (slycot AB09AD, square root)
    ref = control.balred(control.ss(full.A, full.B, full.C, full.D), order, method="truncate")
    Hr = _frf(red.system, f[::100])
    Href = np.stack([np.asarray(ref(2j * np.pi * fk)) for fk in f[::100]], axis=-1)
    Href = Href.reshape(Hr.shape)
    # both are the same truncation of the same balanced form: agree to rounding amplified by the
    # conditioning of the balancing (σ_1/σ_r ≲ 1e6 here) → 1e-7 of the largest response
    np.testing.assert_allclose(Hr, Href, rtol=0, atol=1e-7 * np.abs(Href).max())


def test_balanced_keeps_unstable_part():
    stand = railrig.state_space(railrig.load_model("coach-on-stand")).select(
        outputs=["d_secondary_1L_z"])
    red = balanced_truncation(stand, order=24)
    ku = red.info["marginally_stable_states"]
    assert ku >= 2  # the rigid-body motion (and the undamped mode) are kept exactly
    lam_full = np.linalg.eigvals(stand.A)
    lam_red = np.linalg.eigvals(red.system.A)
    margin = 1e-8 * np.abs(lam_full).max()
    assert np.sum(lam_red.real >= -margin) == np.sum(lam_full.real >= -margin)
    with pytest.raises(InputError, match="exactly one"):
        balanced_truncation(stand)


def test_balanced_hankel_values_of_a_lightly_damped_weakly_observed_mode():
    """The coach on its stand seen through one secondary deflection: the bogies' and
    wheelsets' longitudinal mode (1.05 Hz, ζ = 4.6e-5) is nearly unobservable there, so in
    Schur coordinates the controllability Gramian reaches 9e10 while σ₁ ≈ 1.
    The Hankel singular values must still agree with SLICOT's Cholesky-factor route
    (control.hsvd → AB13AD, Hammarling's method) on the same stable part, and the bound
    must not depend on rounding (it scattered between 3.0e-2 and 7.1e-2 with the BLAS kernel
    set when the Gramians' square roots were taken in Schur coordinates)."""
    stand = railrig.state_space(railrig.load_model("coach-on-stand")).select(
        outputs=["d_secondary_1L_z"])
    red = balanced_truncation(stand, order=24)
    hsv = red.hankel_singular_values
    # the stable part railrig balanced, rebuilt from its reduced-and-kept split: the full
    # system minus the kept marginally stable states has the same Hankel singular values as
    # the stable part, which control.hsvd cannot take directly (it refuses unstable systems)
    A, B, C = stand.A, stand.B, stand.C
    lam, X = np.linalg.eig(A)
    # the free rolling pair sits at |λ| ~ 1e-5 rad/s, every other eigenvalue at |λ| > 1 rad/s
    keep = np.abs(lam) > 1e-2
    assert np.count_nonzero(~keep) == red.info["marginally_stable_states"]
    # real block-diagonal modal form (scipy.linalg.cdf2rdf), restricted to the stable modes
    wr, vr = scipy.linalg.cdf2rdf(lam, X)
    vri = np.linalg.inv(vr)
    As = wr[np.ix_(keep, keep)]
    sys_c = control.ss(As, vri[keep] @ B, C @ vr[:, keep], np.zeros((C.shape[0], B.shape[1])))
    ref = np.sort(np.abs(np.asarray(control.hsvd(sys_c))))[::-1]
    big = ref > 1e-3 * ref[0]
    # the singular values above 1e-3 σ₁ agree with SLICOT to 1e-7 σ₁ (measured ≤ 4e-10 σ₁ on
    # four kernel sets; below ~1e-5 σ₁ both routes are at the rounding level of the
    # Gramians and differ by up to 2e-5 σ₁, so those are not compared)
    np.testing.assert_allclose(hsv[big], ref[big], rtol=0, atol=1e-7 * ref[0])
    # the bound, 2 Σ_{k>r} σ_k, dominated by σ_23…σ_26 (≥ 2e-4 σ₁): within 2 % of SLICOT's
    # (the tail below 1e-5 σ₁ contributes ≤ 1e-4 σ₁ of rounding, 2.5 % of 4.2e-3 at most)
    r = red.info["balanced_states"]
    assert red.error_bound == pytest.approx(2 * ref[r:].sum(), rel=2e-2)
    f = np.geomspace(0.05, 200.0, 4000)
    err = _hinf(stand, red.system, f)
    assert err <= red.error_bound * (1 + 1e-9)


# ----------------------------------------------------------------------- modal truncation
def test_modal_truncation_keeps_eigenvalues_and_dc():
    model = damped_chain(6)
    full = railrig.state_space(model)
    modal = railrig.modal_analysis(full)
    fmax = modal.modes[2].natural_frequency_hz
    red = modal_truncation(full, max_frequency=fmax)
    assert red.n_states == 6
    kept = np.linalg.eigvals(red.system.A)
    want = np.concatenate([[m.eigenvalue, np.conj(m.eigenvalue)] for m in modal.modes[:3]])
    # the Schur/Sylvester split keeps the eigenvalues to rounding: each moves by ≤ τ = 10 n eps
    # ‖A_b‖ κ (railrig.equations.spectrum; κ ~ 1 for this chain, τ/|λ| ~ 1e-13); rtol 1e-10 is ≥ 1e3
    # that.
    # Matched as multisets (optimal assignment), not by sorted position
    assert_same_spectrum(kept, want, rtol=1e-10)
    # static correction restores the DC gain exactly; without it the DC gain is off
    red_c = modal_truncation(full, max_frequency=fmax, static_correction=True)
    H0 = _frf(full, [0.0])
    np.testing.assert_allclose(_frf(red_c.system, [0.0]), H0, rtol=1e-9)
    assert not np.allclose(_frf(red.system, [0.0]), H0, rtol=1e-3)
    # keeping everything reproduces the full FRF
    allm = modal_truncation(full, keep=[m.number for m in modal.modes])
    f = np.geomspace(0.1, 100, 50)
    np.testing.assert_allclose(_frf(allm.system, f),
                               _frf(full, f), rtol=1e-8, atol=1e-14)


def test_compare_table():
    model = damped_chain(6)
    full = railrig.state_space(model)
    fmax = railrig.modal_analysis(full).modes[2].natural_frequency_hz
    red = modal_truncation(full, max_frequency=fmax, static_correction=True)
    c = compare(red, band=(0.1, 1.02 * fmax))
    assert [r["number"] for r in c.modes] == [1, 2, 3]
    for r in c.modes:
        assert abs(r["frequency_change_percent"]) < 1e-8  # kept modes are exact
    assert c.full_states == 12 and c.reduced_states == 6
    # with static correction the dropped modes' residual grows like (f / f_4)²: below half the
    # first frequency (f/f_4 ≲ 0.1 for this chain) it stays under 1 %
    f1 = c.modes[0]["frequency_full_hz"]
    assert c.relative_error[c.frequency < 0.5 * f1].max() < 0.01
    assert c.max_error == c.relative_error.max() > 0
    assert "FRF error" in c.table()
    with pytest.raises(InputError, match="0 < f_lo < f_hi"):
        compare(red, band=(5.0, 1.0))


# ----------------------------------------------------------------------- lock
def test_lock_equals_model_without_those_dofs():
    doc = two_mass_chain()
    model = railrig.model_from_dict(doc)
    locked = lock(model, dofs=["m2.z"])
    doc2 = json.loads(json.dumps(doc))
    doc2["bodies"][1]["dofs"] = []
    ref = railrig.model_from_dict(doc2)
    np.testing.assert_allclose(railrig.modal_analysis(locked).modes[0].natural_frequency_hz,
                               railrig.modal_analysis(ref).modes[0].natural_frequency_hz,
                               rtol=1e-14)
    # m1 on k1 + k2 (m2 fixed): f = sqrt((k1 + k2)/m1) / 2π
    f = np.sqrt((8.0e4 + 2.0e4) / 200.0) / (2 * np.pi)
    np.testing.assert_allclose(railrig.modal_analysis(locked).modes[0].natural_frequency_hz, f,
                               rtol=1e-12)
    with pytest.raises(LabelError, match="unknown DOF"):
        lock(model, dofs=["m2.q"])
    with pytest.raises(InputError, match="without free DOFs"):
        lock(model, bodies=["m1", "m2"])


# ----------------------------------------------------------------------- CLI
def test_cli_reduce_writes_files(tmp_path, capsys):
    out = tmp_path / "red.npz"
    code = main(["reduce", "coach-on-stand", "--method", "balanced", "--order", "20",
                 "--outputs", "d_secondary_1L_z", "--output", str(out), "--band", "0.5", "20"])
    assert code == 0
    text = capsys.readouterr().out
    assert "Hankel singular values" in text and "84 → 20 states" in text
    data = np.load(out)
    assert data["A"].shape == (20, 20) and list(data["outputs"]) == ["d_secondary_1L_z"]
    y = tmp_path / "locked.yaml"
    assert main(["reduce", "coach-on-stand", "--method", "lock", "--lock-body", "wheelset_1",
                 "--output", str(y), "--format", "json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["reduced_states"] == 72
    assert railrig.load_model(str(y)).n_dofs == 36
    g = tmp_path / "g.yaml"
    assert main(["reduce", "single-dof-missing.yaml", "--method", "guyan", "--keep", "a",
                 "--output", str(g)]) == 2


def test_cli_reduce_bad_arguments(capsys):
    assert main(["reduce", "coach-on-stand", "--method", "guyan"]) == 2
    assert "needs --keep" in capsys.readouterr().err
    assert main(["reduce", "coach-on-stand", "--method", "modal", "--max-frequency", "20",
                 "-o", "x.txt"]) == 2
    assert "expected a .yaml or .npz" in capsys.readouterr().err


def test_comparison_plot(tmp_path):
    model = damped_chain(4)
    red = balanced_truncation(railrig.state_space(model), order=4)
    c = compare(red, band=(0.5, 30.0), n_frequencies=60)
    path = tmp_path / "cmp.png"
    c.plot(path, output="z1")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(LabelError, match="unknown output"):
        c.plot(path, output="nope")
