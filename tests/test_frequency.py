"""Tests of railrig.analysis.frequency: transfer functions, frequency responses, poles, zeros, H(0).

References (outside the code under test):
* closed-form receptances of the single-DOF oscillator, ``1/(k − mω² + jcω)``, and of the
  base-excited oscillator, ``(k + jcω)/(k − mω² + jcω)`` (Inman, Engineering Vibration, 4th ed.,
  2014, §2.3–2.4);
* the static compliance of a spring chain (series springs add compliance);
* Maxwell–Betti reciprocity of collocated force→displacement receptances (symmetric M, B, K);
* the second-order route ``(K − ω²M + jωB)⁻¹ (P + jωQ)`` in the model's own DOFs (an
  independent numerical path), python-control's ``frequency_response`` (slycot tb05ad).
"""

from __future__ import annotations

import copy
import json
import subprocess
import sys

import control
import numpy as np
import pytest
import scipy.linalg as sla

import gallery
import railrig
from railrig import library
from railrig.analysis.frequency import (
    frequency_response,
    poles,
    static_gain,
    transfer_function,
    transmission_zeros,
)
from railrig.analysis.numerics import balanced
from railrig.errors import AnalysisError, LabelError

M, K, C = 100.0, 4.0e4, 200.0  # gallery defaults


def sdof():
    return railrig.state_space(railrig.model_from_dict(gallery.single_dof(M, K, C)))


def base():
    return railrig.state_space(railrig.model_from_dict(gallery.base_excited_dof(M, K, C)))


F = np.concatenate([np.linspace(0.05, 5.0, 200), [np.sqrt(K / M) / (2 * np.pi)]])


@pytest.mark.parametrize("method", ["auto", "modal", "schur", "direct"])
def test_single_dof_receptance_closed_form(method):
    w = 2 * np.pi * F
    frf = frequency_response(sdof(), F, method=method)
    rec = 1.0 / (K - M * w ** 2 + 1j * C * w)
    # 2-state system: every route is exact to rounding (a few eps × condition ≈ 1e-12)
    np.testing.assert_allclose(frf.channel("z", "F"), rec, rtol=1e-11)
    np.testing.assert_allclose(frf.channel("a", "F"), -w ** 2 * rec, rtol=1e-11)
    np.testing.assert_allclose(frf.channel("f_spring", "F"), (K + 1j * C * w) * rec, rtol=1e-11)


def test_base_excited_rate_feedthrough_exact():
    """Outputs with D1 ≠ 0 (damper on a moving base): acceleration, damper force, rate."""
    sys_ = base()
    assert sys_.has_rate_feedthrough
    w = 2 * np.pi * F
    T = (K + 1j * C * w) / (K - M * w ** 2 + 1j * C * w)
    frf = frequency_response(sys_, F)
    np.testing.assert_allclose(frf.channel("z", "u"), T, rtol=1e-11)
    np.testing.assert_allclose(frf.channel("a", "u"), -w ** 2 * T, rtol=1e-11)
    # deflection d = z − u; rate jω(T − 1); element force k d + c d'
    np.testing.assert_allclose(frf.channel("defl_rate", "u"), 1j * w * (T - 1), rtol=1e-10)
    np.testing.assert_allclose(frf.channel("f_spring", "u"), (K + 1j * C * w) * (T - 1),
                               rtol=1e-10)


def test_transfer_function_complex_s():
    s = np.array([1.0 + 2.0j, -3.0 + 40.0j, 0.5 - 7.0j, 10.0])
    tf = transfer_function(base(), s)
    assert tf.dims == ("output", "input", "s")
    T = (K + C * s) / (M * s ** 2 + C * s + K)
    np.testing.assert_allclose(tf.sel(output="z", input="u").values, T, rtol=1e-12)
    np.testing.assert_allclose(tf.sel(output="a", input="u").values, s ** 2 * T, rtol=1e-11)


def test_views_and_dict():
    frf = frequency_response(sdof(), F[:-1], outputs=["z"])
    assert frf.data.dims == ("output", "input", "frequency")
    assert frf.data.coords["frequency"].attrs["units"] == "Hz"
    assert frf.data.attrs["units"] == "m/N"
    ph = frf.phase_deg.values[0, 0]
    # receptance phase −atan2(cω, k − mω²): 0 → −180 deg, continuous (unwrapped)
    w = 2 * np.pi * F[:-1]
    np.testing.assert_allclose(ph, -np.degrees(np.arctan2(C * w, K - M * w ** 2)), atol=1e-9)
    assert np.all(np.diff(ph) < 0)
    np.testing.assert_allclose(frf.db.values, 20 * np.log10(frf.magnitude.values), rtol=1e-14)
    d = frf.to_dict()
    assert set(d) == {"frequency_hz", "frequency_unit", "inputs", "input_units", "outputs",
                      "output_units", "units", "real", "imag"}
    assert (d["frequency_unit"], d["input_units"], d["output_units"], d["units"]) == \
        ("Hz", ["N"], ["m"], [["m/N"]])
    arr = np.array(d["real"]) + 1j * np.array(d["imag"])
    assert arr.shape == (1, 1, len(F) - 1)
    np.testing.assert_array_equal(arr, frf.values)
    json.dumps(d)


def test_unknown_labels_list_valid():
    with pytest.raises(LabelError, match="unknown input 'G'; expected one of 'F'"):
        frequency_response(sdof(), [1.0], inputs=["G"])
    with pytest.raises(LabelError, match="unknown output 'q'.*'z', 'a', 'f_spring'"):
        frequency_response(sdof(), [1.0], outputs=["q"])


def test_static_gain_equals_static_compliance():
    k1, k2 = 8.0e4, 2.0e4
    sys_ = railrig.state_space(railrig.model_from_dict(gallery.two_mass_chain(
        k1=k1, k2=k2, c1=300.0, c2=50.0)))
    g = static_gain(sys_)
    expected = np.array([[1 / k1, 1 / k1], [1 / k1, 1 / k1 + 1 / k2]])  # springs in series
    np.testing.assert_allclose(g.sel(output=["z1", "z2"], input=["F1", "F2"]).values,
                               expected, rtol=1e-12)
    # H(0) from the frequency response at f = 0 too
    np.testing.assert_allclose(frequency_response(sys_, [0.0]).values[..., 0], g.values,
                               rtol=1e-12)


def test_static_gain_singular_for_rigid_body():
    doc = gallery.single_dof()
    doc["elements"][0]["k"] = 0.0  # the mass floats on a damper: a free integrator
    sys_ = railrig.state_space(railrig.model_from_dict(doc))
    with pytest.raises(AnalysisError, match="A is singular.*static gain H\\(0\\) does not exist"):
        static_gain(sys_)


def test_poles_and_zeros_closed_form():
    wn = np.sqrt(K / M)
    zeta = C / (2 * np.sqrt(K * M))
    p = poles(sdof())
    expected = np.array([-zeta * wn - 1j * wn * np.sqrt(1 - zeta ** 2),
                         -zeta * wn + 1j * wn * np.sqrt(1 - zeta ** 2)])
    np.testing.assert_allclose(p, expected, rtol=1e-12)
    # receptance of one DOF: no finite zeros; base transmissibility: zero at −k/c
    assert transmission_zeros(sdof(), "F", "z").size == 0
    z = transmission_zeros(base(), "u", "z")
    np.testing.assert_allclose(z, [-K / C], rtol=1e-10)
    # with D1: acceleration a/u = s²(cs + k)/(ms² + cs + k): zeros 0, 0, −k/c
    za = transmission_zeros(base(), "u", "a")
    np.testing.assert_allclose(np.sort(np.abs(za)), [0, 0, K / C], atol=1e-6, rtol=1e-9)


def test_two_mass_antiresonance_zero():
    m2, k2 = 50.0, 2.0e4
    sys_ = railrig.state_space(railrig.model_from_dict(gallery.two_mass_chain(m2=m2, k2=k2)))
    z = transmission_zeros(sys_, "F1", "z1")
    # driving-point receptance of m1 vanishes where m2 on k2 resonates: s = ±j√(k2/m2)
    np.testing.assert_allclose(np.sort(z.imag), [-np.sqrt(k2 / m2), np.sqrt(k2 / m2)],
                               rtol=1e-10)
    np.testing.assert_allclose(z.real, 0.0, atol=1e-8)


def test_reciprocity_collocated():
    doc = copy.deepcopy(gallery.grounded_pair())
    pts = {"a": [0.2, 0.1, 0.4], "b": [1.0, 0.3, 1.1]}
    dirs = {"a": [0.0, 0.6, 0.8], "b": [1.0, 0.0, 0.0]}
    doc["inputs"] = [{"name": f"F_{b}", "type": "force", "body": b, "point": pts[b],
                      "direction": dirs[b]} for b in ("a", "b")]
    doc["outputs"] = [{"name": f"x_{b}", "type": "displacement", "body": b, "point": pts[b],
                       "direction": dirs[b]} for b in ("a", "b")]
    frf = frequency_response(railrig.model_from_dict(doc), np.linspace(0.5, 40, 120))
    hab, hba = frf.channel("x_a", "F_b"), frf.channel("x_b", "F_a")
    # Maxwell–Betti: symmetric M, B, K give H_ab = H_ba; rounding relative to |H| max
    np.testing.assert_allclose(hab, hba, rtol=0, atol=1e-11 * np.abs(hab).max())


def _second_order_reference(sys_, f):
    mats = sys_.mechanics.matrices
    red = mats.reduced
    N = red.null_space
    Yq, Yv, Ya = mats.output_q @ N, mats.output_v @ N, mats.output_a @ N
    out = []
    for fk in f:
        w = 2 * np.pi * fk
        dyn = red.stiffness - w ** 2 * red.mass + 1j * w * red.damping
        pq = np.linalg.solve(dyn, red.input_matrix + 1j * w * red.input_rate_matrix)
        out.append((Yq + 1j * w * Yv - w ** 2 * Ya) @ pq + mats.output_u
                   + 1j * w * mats.output_du)
    return np.stack(out, axis=-1)


def _row_error(h, ref):
    """max |ΔH| over inputs and frequencies, relative to the largest |H| of that output."""
    scale = np.abs(ref).max(axis=(1, 2), keepdims=True)
    scale[scale == 0] = 1.0
    return float(np.max(np.abs(h - ref) / scale))


SHIPPED = [n for n in library.names()]


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_models_routes_agree_with_dense(name):
    sys_ = railrig.state_space(railrig.load_model(name))
    if not sys_.inputs or not sys_.outputs or sys_.n_states > 600:
        pytest.skip(f"{name}: no input/output channel to test (or too large for a unit test)")
    f = np.geomspace(0.1, 50.0, 60)
    dense = frequency_response(sys_, f, method="direct").values
    for method in ("modal", "schur", "auto"):
        h = frequency_response(sys_, f, method=method).values
        # the accuracy the routes are held to: 1e-9 relative per output (see _row_error);
        # measured ~3e-11
        assert _row_error(h, dense) < 1e-9, method
    if sys_.mechanics is not None and sys_.n_states == 2 * len(sys_.mechanics.dofs):
        ref = _second_order_reference(sys_, f)
        assert _row_error(frequency_response(sys_, f).values, ref) < 1e-9


def test_python_control_oracle_coach_on_stand():
    sys_ = railrig.state_space(railrig.load_model("coach-on-stand"))
    f = np.geomspace(0.2, 30.0, 40)
    ours = frequency_response(sys_, f).values
    # python-control gets the same system balanced exactly (D⁻¹AD, D⁻¹B, CD with powers of
    # two, LAPACK dgebal): the same H(s), but its plain solve is then not limited by the raw
    # A's scaling (‖A‖₁ ≈ 9e6)
    Ab, T = sla.matrix_balance(sys_.A, permute=False)
    d = np.diag(T)
    ct = control.ss(Ab, sys_.B / d[:, None], sys_.C * d[None, :], sys_.D)
    resp = ct.frequency_response(2 * np.pi * f)
    theirs = resp.magnitude * np.exp(1j * resp.phase)
    n = Ab.shape[0]
    eps = np.finfo(float).eps
    Cb = sys_.C * d[None, :]
    for k, fk in enumerate(f):
        # a backward-stable solve of (jωI − A_b) X = B_b has ‖ΔX‖ ≤ n eps cond₂ ‖X‖ to first
        # order (Higham, Accuracy and Stability of Numerical Algorithms, 2nd ed., 2002,
        # Thm 7.2, p. 121), so |ΔH| ≤ n eps cond₂ ‖C_b‖ ‖X‖ per route; the two routes add.
        # Measured: ≤ 2e-4 of this bound on Prescott, Sandybridge, Haswell and SkylakeX.
        Mk = 2j * np.pi * fk * np.eye(n) - Ab
        X = np.linalg.solve(Mk, sys_.B / d[:, None])
        bound = 2 * n * eps * np.linalg.cond(Mk) * np.linalg.norm(Cb, 2) * np.linalg.norm(X, 2)
        assert np.abs(ours[:, :, k] - theirs[:, :, k]).max() <= bound, fk
    dense = frequency_response(sys_, f, method="direct").values
    # ours against a dense solve: the 1e-9 target, measured 1e-10 (modal route)
    assert _row_error(ours, dense) < 1e-9


def test_cli_frf_json_and_errors(tmp_path):
    png = tmp_path / "bode.png"
    cmd = [sys.executable, "-m", "railrig.cli", "frf", "coach-on-stand", "--input", "rig_z_1L",
           "--output", "a_floor_mid_z", "d_primary_1L_z", "--frequency", "0.5:20:7", "--log",
           "--format", "json", "--plot", "bode", str(png)]
    res = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr
    d = json.loads(res.stdout)
    assert d["inputs"] == ["rig_z_1L"] and d["outputs"] == ["a_floor_mid_z", "d_primary_1L_z"]
    assert np.array(d["real"]).shape == (2, 1, 7)
    np.testing.assert_allclose(d["frequency_hz"], np.geomspace(0.5, 20, 7), rtol=1e-15)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bad = subprocess.run(cmd[:6] + ["nope"], capture_output=True, text=True, check=False)
    assert bad.returncode == 2
    assert "unknown input 'nope'; expected one of 'rig_z_1L'" in bad.stderr
    assert "Traceback" not in bad.stderr


def _free_pair(directions):
    sys_ = railrig.state_space(railrig.model_from_dict(gallery.free_pair_axes(directions)))
    return (sys_, gallery.FREE_PAIR_MASSES[0], gallery.FREE_PAIR_MASSES[1],
            gallery.FREE_PAIR_K, gallery.FREE_PAIR_C)


@pytest.mark.parametrize("directions", ["z", "yz", "xyz"])
def test_rigid_body_jordan_blocks_split_off(directions):
    """q = 2, 4, 6 zero eigenvalues in Jordan pairs: the split-off block is folded into the
    modal GEMM (q ≤ 4) or solved separately (q = 6); both against the closed form."""
    from railrig.analysis.frequency import ModalForm

    sys_, m1, m2, k, c = _free_pair(directions)
    form = ModalForm(balanced(sys_))
    assert form.ok and form.q == 2 * len(directions)
    f = np.geomspace(0.05, 40.0, 300)
    w = 2 * np.pi * f
    frf = frequency_response(sys_, f)
    assert frf.method.startswith("modal")
    for d in directions:
        kc = k[d] + 1j * c[d] * w
        receptance = (kc - m2 * w ** 2) / (-w ** 2 * (-m1 * m2 * w ** 2 + (m1 + m2) * kc))
        # accelerance −ω² × receptance; 1e-10: a handful of eps × the eigenvalue
        # condition limit of the modal route (κ ≤ 1e4) on a 4–12-state system
        np.testing.assert_allclose(frf.channel(f"a{d}", f"F{d}"), -w ** 2 * receptance,
                                   rtol=1e-10)
        for other in directions.replace(d, ""):
            # decoupled directions: zero transfer up to the same rounding, relative to the
            # largest direct accelerance (measured ~5e-12)
            scale = np.max(np.abs(frf.channel(f"a{d}", f"F{d}")))
            assert np.max(np.abs(frf.channel(f"a{d}", f"F{other}"))) < 1e-10 * scale


def _non_normal_system():
    """12 states: six lightly damped pairs near 1 Hz, made non-normal by a random strictly
    upper coupling (eigenvalue condition numbers up to ~1.5e4), in a random orthogonal basis;
    input u2 is scaled by 1e-6 (a different unit) so its channels are a millionth of the
    others."""
    from railrig.equations.statespace import StateSpace

    rng = np.random.default_rng(1)
    n = 12
    T = np.zeros((n, n))
    for k in range(n // 2):
        a, w = -0.05 * (k + 1), 2 * np.pi * (1.0 + 0.002 * k)
        T[2 * k:2 * k + 2, 2 * k:2 * k + 2] = [[a, w], [-w, a]]
    T += np.triu(rng.standard_normal((n, n)), 2)
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    B = rng.standard_normal((n, 3))
    B[:, 2] *= 1e-6
    return StateSpace(Q @ T @ Q.T, B, rng.standard_normal((4, n)), np.zeros((4, 3)),
                      tuple(f"x{i}" for i in range(n)), ("u0", "u1", "u2"),
                      ("y0", "y1", "y2", "y3"))


def test_refinement_probe_triggers_and_improves(monkeypatch):
    """The probe of the modal route: when its tolerance is below the plain modal error the
    whole grid is refined, and the refined result is closer to a dense solve; an error
    confined to the channels of the small-unit input is still detected."""
    from railrig.analysis import frequency as fr

    sys_ = _non_normal_system()
    f = np.linspace(0.5, 1.5, 400)
    s = 2j * np.pi * f
    dense = frequency_response(sys_, f, method="direct").values  # D = 0
    form = fr.ModalForm(balanced(sys_))
    assert form.ok
    plain, refined = form.evaluate_auto(s)
    assert not refined  # plain modal error ~1e-11, under REFINE_TOL
    e_plain = _row_error(np.transpose(plain, (1, 2, 0)), dense)
    assert e_plain < 1e-9
    monkeypatch.setattr(fr, "REFINE_TOL", 1e-14)
    h, refined = form.evaluate_auto(s)
    assert refined
    # measured 1.2e-11 → 3.0e-12 (SkylakeX kernels).  A tolerance of 1e-14 is below what any
    # double-precision route reaches on this non-normal system, so the refinement stalls and
    # the frequencies are solved by dense LU: not worse than the plain sum beyond the rounding
    # in which two dense solves differ here (Haswell kernels: plain 5.43e-12, refined and
    # solved 5.53e-12 against the dense route's values; 1e-12 leaves a margin of 10)
    assert _row_error(np.transpose(h, (1, 2, 0)), dense) <= e_plain + 1e-12
    monkeypatch.setattr(fr, "REFINE_TOL", 3e-10)
    # corrupt only the u2 channels by 1e-8 of their own size (1e-14 of the largest |H|):
    # the per-input scaling of the probe's combinations must still see it
    good = fr.ModalForm.evaluate

    def corrupted(self, s_):
        out = good(self, s_).copy()
        out[:, :, 2] *= 1.0 + 1e-8
        return out

    monkeypatch.setattr(fr.ModalForm, "evaluate", corrupted)
    assert form.evaluate_auto(s)[1]


def test_lightly_damped_pole_refined_locally():
    """The coach's longitudinal mode at 1.05 Hz is almost undamped (ζ = 4.6e-5: the published
    secondary has no longitudinal damper).  Next to it the plain modal sum loses digits like
    1/|s − λ| (measured 8e-10 at 1 mHz from it); the probe at the grid point nearest to the pole
    catches that and refines the neighbourhood.  Reference: a dense solve of the balanced system
    with one step of iterative refinement."""

    sys_ = railrig.state_space(railrig.load_model("coach-on-stand"))
    lam = np.linalg.eigvals(sys_.A)
    lam = lam[lam.imag > 2 * np.pi * 0.1]
    pole = lam[np.argmin(-lam.real / np.abs(lam))]
    assert -pole.real / abs(pole) < 1e-4
    bal = balanced(sys_)
    eye = np.eye(sys_.n_states)
    for offset, tol in [(1e-3, 5e-10), (3e-4, None)]:
        f = np.concatenate([np.geomspace(0.2, 20.0, 100), [pole.imag / (2 * np.pi) + offset]])
        ref = []
        for fk in f:
            M = 2j * np.pi * fk * eye - bal.A
            X = np.linalg.solve(M, bal.B)
            X = X + np.linalg.solve(M, bal.B - M @ X)
            ref.append(bal.C @ X + bal.D)
        ref = np.stack(ref, axis=-1)
        frf = frequency_response(sys_, f)
        assert frf.method.startswith("modal")  # refined here ("modal+refined") on this machine
        err = _row_error(frf.values, ref)
        if tol is not None:
            # measured 1.6e-10 (plain modal sum 8.2e-10)
            assert err < tol
        else:
            # 0.3 mHz from the pole every route is limited by the conditioning of sI − A
            # (Schur route measured 7.7e-10, this one 8.0e-10): no worse than Schur
            err_schur = _row_error(frequency_response(sys_, f, method="schur").values, ref)
            assert err < 2.0 * err_schur + 1e-10


def test_modal_form_with_repeated_eigenvalues():
    """Two identical, uncoupled oscillators: every eigenvalue is double, LAPACK's left and
    right vectors inside each 2-D eigenspace are not biorthogonal, and the scaled left
    vectors are not V⁻¹; the modal form must still be exact (reference: dense solves)."""
    from railrig.analysis.frequency import ModalForm
    from railrig.equations.statespace import StateSpace

    k, m, c = 4.0e4, 100.0, 50.0
    A1 = np.array([[0.0, 1.0], [-k / m, -c / m]])
    # a random orthogonal change of coordinates mixes the two copies, so LAPACK's vectors
    # inside each eigenspace are arbitrary combinations
    Q, _ = np.linalg.qr(np.random.default_rng(11).standard_normal((4, 4)))
    A = Q.T @ np.kron(np.eye(2), A1) @ Q
    B = Q.T @ np.array([[0.0], [1.0 / m], [0.0], [2.0 / m]])
    C = np.array([[1.0, 0.0, 1.0, 0.0]]) @ Q
    sys_ = StateSpace(A, B, C, np.zeros((1, 1)), ("x1", "v1", "x2", "v2"), ("F",), ("y",))
    form = ModalForm(sys_)
    assert form.ok
    # V⁻¹ V = I to rounding (κ of each eigenvalue ~1 here, so ~1e-15 expected)
    assert np.max(np.abs(form.Wx @ form.Vx - np.eye(4))) < 1e-12
    s = 2j * np.pi * np.linspace(0.5, 60.0, 30)
    h = form.evaluate(s)
    ref = np.stack([C @ np.linalg.solve(sk * np.eye(4) - A, B) for sk in s])
    # plain modal sum, no refinement: rounding ~ eps κ |H|, so 1e-12 relative is wide
    assert np.max(np.abs(h - ref)) < 1e-12 * np.abs(ref).max()
