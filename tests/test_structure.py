"""Controllability, observability, Kalman blocks, Gramians, rankings and subsystems.

References: hand-made cases whose answers follow from symmetry or algebra (a symmetric vehicle
on a stand driven in phase; a chain driven at one end, controllable for every length by the
tridiagonal structure; a sensor at a node of a mode), python-control / slycot as oracles for the
Gramians and for the failure of the Kalman-matrix rank.
"""

from __future__ import annotations

import json

import control
import numpy as np
import pytest
import scipy.linalg as sla

import railrig
from gallery import bounce_pitch, two_mass_chain
from railrig.analysis.controllability import (
    combine_inputs,
    controllable_subspace,
    kalman_decomposition,
    structure_analysis,
)
from railrig.analysis.coupling import subsystems
from railrig.analysis.gramians import gramians
from railrig.analysis.placement import rank_actuators, rank_sensors
from railrig.cli import main
from railrig.errors import AnalysisError, InputError, LabelError


def chain_document(n: int, m: float = 100.0, k: float = 1.0e5, c: float = 50.0) -> dict:
    """n masses in a vertical chain, ground –k– m_1 –k– m_2 … m_n, force on m_n (the far end)."""
    bodies = [{"name": f"m{i}", "mass": m, "inertia": [1.0, 1.0, 1.0],
               "position": [0.0, 0.0, float(i)], "dofs": ["z"]} for i in range(1, n + 1)]
    elements = [{"name": "k1", "body_i": "ground", "point_i": [0, 0, 0.5], "body_j": "m1",
                 "axis": [0, 0, 1], "k": k, "c": c}]
    for i in range(2, n + 1):
        elements.append({"name": f"k{i}", "body_i": f"m{i - 1}", "point_i": [0, 0, i - 0.5],
                         "body_j": f"m{i}", "axis": [0, 0, 1], "k": k, "c": c})
    return {"format": "railrig/1", "name": f"chain-{n}", "bodies": bodies, "elements": elements,
            "inputs": [{"name": "F_end", "type": "force", "body": f"m{n}",
                        "point": [0, 0, float(n)], "direction": [0, 0, 1]}],
            "outputs": [{"name": "z_end", "type": "displacement", "body": f"m{n}",
                         "point": [0, 0, float(n)], "direction": [0, 0, 1]}]}


@pytest.fixture(scope="module")
def stand():
    return railrig.load_model("coach-on-stand")


@pytest.fixture(scope="module")
def in_phase(stand):
    return structure_analysis(stand, input_combination="in-phase")


# ----------------------------------------------------------------------- the stand, in phase
def _lateral_share(mode) -> float:
    e = mode.kinetic_by_direction
    return e["y"] + e["rx"] + e["rz"]


def test_in_phase_stand_cannot_excite_roll_sway_yaw(in_phase):
    # symmetry: one signal on all eight vertical actuators is symmetric about the x–z plane, so
    # every mode whose motion is antisymmetric (lateral, roll, yaw) is uncontrollable exactly
    # the symmetric coach decouples exactly, so a mode is lateral–roll–yaw or not (share 1 or 0)
    lateral = [m for m in in_phase.modal.modes if _lateral_share(m) > 0.99]
    assert len(lateral) == 21  # 7 bodies × (y, rx, rz); the rigid-body motion is longitudinal
    for m in lateral:
        assert not in_phase.mode(m.number).controllable, m.label
    # the carbody bounce and the in-phase bogie bounce are driven
    assert in_phase.mode(in_phase.modal.mode("carbody bounce").number).controllable
    assert in_phase.mode(9).controllable  # bogies bounce in phase
    text = in_phase.verdict()
    assert "carbody lower sway" in text and "driven as given" in text


def test_in_phase_stand_cannot_excite_twist(stand):
    # twist (warp): diagonal wheels up, the others down; the in-phase drive is orthogonal to it.
    # Reference: drive the twist pattern itself — then bounce is not excited, twist-type modes are
    twist = np.array([1, -1, -1, 1, 1, -1, -1, 1], dtype=float)  # 1L 1R 2L 2R 3L 3R 4L 4R
    res_t = structure_analysis(stand, input_combination=twist)
    res_p = structure_analysis(stand, input_combination="in-phase")
    excited_by_twist = {m.number for m in res_t.modes if m.number and m.controllable}
    excited_in_phase = {m.number for m in res_p.modes if m.number and m.controllable}
    assert excited_by_twist, "the twist drive must excite some modes"
    assert not (excited_by_twist & excited_in_phase)  # disjoint symmetry classes
    assert not res_t.mode(res_t.modal.mode("carbody bounce").number).controllable


def test_in_phase_modal_measures_are_structural_zeros(in_phase):
    # exact zeros come out at rounding level (~1e-16), controllable modes far above the 1e-8 tol;
    # members of clusters of nearly equal eigenvalues (gap < 1e-6 |λ|) have eigenvectors mixed by
    # rounding and are judged through their common subspace instead (checked by the Kalman test)
    lams = np.array([m.eigenvalue for m in in_phase.modes])
    for m in in_phase.modes:
        if m.kind != "oscillatory":
            continue
        others = np.abs(lams - m.eigenvalue)
        if np.sum(others <= 1e-6 * abs(m.eigenvalue)) > 1:
            continue
        mc = max(m.modal_controllability.values())
        if m.controllable:
            assert mc > 1e-6
        else:
            assert mc < 1e-10


def test_kalman_blocks_reproduce_the_transfer_function(in_phase):
    kal = in_phase.kalman
    d = kal.dimensions
    assert sum(d.values()) == in_phase.n_states
    assert d["co"] + d["cno"] == in_phase.controllable_dimension
    assert kal.residual < 1e-9  # structural zeros of the pattern: rounding of QR and eigvecs
    A, B, C = kal.minimal()
    s = 2j * np.pi * 3.0
    sys = in_phase.system
    H_full = sys.C @ np.linalg.solve(s * np.eye(sys.n_states) - sys.A, sys.B)
    H_co = C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B)
    # the co block is a minimal realisation: same C(sI−A)⁻¹B up to the rounding of the
    # orthogonal transformations (~1e-12 relative of the largest entry)
    np.testing.assert_allclose(H_co, H_full, rtol=0, atol=1e-9 * np.abs(H_full).max())


def test_structure_json_keys(stand, capsys):
    code = main(["structure", "coach-on-stand", "--in-phase", "--format", "json"])
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    for key in ("controllable_dimension", "observable_dimension", "kalman_blocks",
                "uncontrollable_modes", "unobservable_modes"):
        assert key in data
    assert set(data["kalman_blocks"]) == {"co", "cno", "nco", "ncno"}
    first = data["uncontrollable_modes"][0]
    assert {"number", "eigenvalue", "label"} <= set(first)
    assert data["controllable_dimension"] == sum(
        data["kalman_blocks"][k] for k in ("co", "cno"))


def test_cli_bad_input_exit_2(capsys):
    assert main(["structure", "coach-on-stand", "--inputs", "rig_z_9L"]) == 2
    err = capsys.readouterr().err
    assert "unknown input 'rig_z_9L'" in err and "Traceback" not in err
    assert main(["structure", "coach-on-stand", "--signal", "rig_z_1L=x"]) == 2
    assert "is not a number" in capsys.readouterr().err


# ----------------------------------------------------------------------- chains
@pytest.mark.parametrize("n", [5, 20, 50])
def test_chain_driven_at_one_end_is_controllable(n):
    # a tridiagonal (Jacobi) chain with distinct frequencies, forced at its end mass: every
    # eigenvector has a non-zero end component, hence controllable for every n (Gladwell,
    # Inverse Problems in Vibration, 2nd ed. 2004, §4.3)
    model = railrig.model_from_dict(chain_document(n))
    res = structure_analysis(model)
    assert res.controllable_dimension == 2 * n
    assert res.is_controllable and res.is_observable
    assert not res.uncontrollable_modes
    if n >= 20:
        # python-control's Kalman-matrix rank fails on the same system
        sys = res.system
        rank = np.linalg.matrix_rank(control.ctrb(sys.A, sys.B))
        assert rank < 2 * n


def test_ctrb_rank_already_fails_at_ten_masses():
    model = railrig.model_from_dict(chain_document(10))
    sys = railrig.state_space(model)
    assert np.linalg.matrix_rank(control.ctrb(sys.A, sys.B)) < 20
    assert structure_analysis(model).controllable_dimension == 20


def test_staircase_on_chain():
    # the orthogonal staircase on a well-scaled chain agrees with the modal answer
    sys = railrig.state_space(railrig.model_from_dict(chain_document(30)))
    nc, _, _ = controllable_subspace(sys.A, sys.B)
    assert nc == 60


def test_uncontrollable_hand_case():
    # two identical, uncoupled masses on identical springs driven by one common force: the
    # difference motion is uncontrollable (a 2×2 Jordan-free repeated eigenvalue)
    A1 = np.array([[0.0, 1.0], [-100.0, -1.0]])
    A = sla.block_diag(A1, A1)
    B = np.array([[0.0], [1.0], [0.0], [1.0]])
    C = np.array([[1.0, 0.0, 0.0, 0.0]])
    kal = kalman_decomposition(A, B, C)
    assert kal.dimensions["co"] + kal.dimensions["cno"] == 2
    nc, _, _ = controllable_subspace(A, B)
    assert nc == 2


# ----------------------------------------------------------------------- sensor at a node
def test_sensor_at_node_does_not_observe_mode():
    # bounce–pitch beam with equal springs at ±a: the pitch mode is pure rotation about the
    # CoG (x = 0), so a vertical displacement sensor at the CoG sees only bounce
    doc = bounce_pitch(k1=2.0e5, k2=2.0e5, a=1.5, b=1.5)
    doc["outputs"] = [{"name": "z_cog", "type": "displacement", "body": "beam",
                       "point": [0.0, 0.0, 0.5], "direction": [0, 0, 1]},
                      {"name": "z_front", "type": "displacement", "body": "beam",
                       "point": [1.5, 0.0, 0.5], "direction": [0, 0, 1]}]
    doc["inputs"] = [{"name": "F_front", "type": "force", "body": "beam",
                      "point": [1.5, 0.0, 0.5], "direction": [0, 0, 1]}]
    model = railrig.model_from_dict(doc)
    res = structure_analysis(model, outputs=["z_cog"])
    pitch = next(m for m in res.modes if "pitch" in m.label)
    bounce = next(m for m in res.modes if "bounce" in m.label)
    assert not pitch.observable and bounce.observable
    assert res.kalman.dimensions["cno"] == 2
    res2 = structure_analysis(model, outputs=["z_front"])
    assert res2.is_observable
    # and a force at the node (CoG) cannot excite the pitch
    doc["inputs"][0]["point"] = [0.0, 0.0, 0.5]
    res3 = structure_analysis(railrig.model_from_dict(doc))
    assert not next(m for m in res3.modes if "pitch" in m.label).controllable


# ----------------------------------------------------------------------- Gramians
def test_gramians_against_python_control():
    model = railrig.model_from_dict(two_mass_chain(c1=300.0, c2=80.0))
    sys = railrig.state_space(model)
    g = gramians(sys)
    ss = control.ss(sys.A, sys.B, sys.C, sys.D)
    Wc = np.asarray(control.gram(ss, "c"))
    Wo = np.asarray(control.gram(ss, "o"))
    # two Lyapunov solvers (Bartels–Stewart in scipy, SLICOT SB03MD): agree to rounding
    # amplified by the Lyapunov condition number (~1e4 here) → 1e-9 relative
    np.testing.assert_allclose(g.controllability, Wc, rtol=1e-9, atol=1e-9 * np.abs(Wc).max())
    np.testing.assert_allclose(g.observability, Wo, rtol=1e-9, atol=1e-9 * np.abs(Wo).max())
    np.testing.assert_allclose(g.hankel_singular_values, control.hsvd(ss), rtol=1e-8)
    ds = g.to_dataset()
    assert ds["hankel_singular_values"].dims == ("order",)


def test_gramians_need_stability(stand):
    with pytest.raises(AnalysisError, match="asymptotically stable"):
        gramians(stand)


# ----------------------------------------------------------------------- rankings
def test_actuator_ranking_on_bounce_pitch():
    model = railrig.model_from_dict(bounce_pitch(k1=2.0e5, k2=2.0e5, a=1.5, b=1.5))
    rk = rank_actuators(model, candidates="dofs")
    # a pure moment cannot excite the bounce mode, a pure force not the pitch mode: both rank
    # "worst 0" and the table says so
    assert all(rk.worst(c) < 1e-10 for c in rk.candidates)
    modal = railrig.modal_analysis(model)
    bounce = modal.mode(next(m.number for m in modal.modes if "bounce" in m.label))
    rk_b = rank_actuators(model, modes=[bounce.number], candidates="dofs")
    assert rk_b.candidates[0] == "force on beam.z"
    rs = rank_sensors(model, modes=[bounce.number], candidates="dofs")
    assert rs.candidates[0] == "displacement of beam.z"
    assert "rank" in rk_b.table()


def test_ranking_bad_candidate(stand):
    with pytest.raises(LabelError, match="unknown input"):
        rank_actuators(stand, candidates=["rig_z_7X"])
    with pytest.raises(InputError, match="expected 'dofs'"):
        rank_actuators(stand, candidates="everywhere")


def test_combination_rows_checked(stand):
    sys = railrig.state_space(stand)
    with pytest.raises(InputError, match="one per selected input"):
        combine_inputs(sys, combination=np.ones((3, 1)))


# ----------------------------------------------------------------------- subsystems
def test_coach_splits_into_vertical_and_lateral():
    res = subsystems(railrig.load_model("coach"))
    assert len(res.subsystems) == 2
    words = {s.label.split(" ")[0] for s in res.subsystems}
    assert any("lateral" in w and "roll" in w and "yaw" in w for w in words)
    assert any("vertical" in w and "pitch" in w for w in words)
    for s in res.subsystems:
        assert s.coupling == 0.0
    # exactly decoupled: the split eigenvalues are the full ones up to rounding of two
    # eigen-solvers on the same numbers (1e-6 relative covers the near-repeated wheelset pairs)
    assert res.max_shift < 1e-6


def test_weak_coupling_is_reported():
    # bounce–pitch with unequal springs: bounce and pitch couple; a threshold above the coupling
    # splits them and the eigenvalue shift is what dropping the coupling costs
    model = railrig.model_from_dict(bounce_pitch(k1=2.0e5, k2=2.02e5, a=1.5, b=1.5))
    joined = subsystems(model, threshold=0.0)
    assert len(joined.subsystems) == 1
    split = subsystems(model, threshold=0.1)
    assert len(split.subsystems) == 2
    coupling = split.subsystems[0].coupling
    # C_zθ = −k1 a + k2 b = 3000 N; |C_zθ| / sqrt(C_zz C_θθ)
    czz, ctt = 4.02e5, (2.0e5 + 2.02e5) * 1.5**2
    assert coupling == pytest.approx(3000.0 / np.sqrt(czz * ctt), rel=1e-12)
    assert 0 < split.max_shift < 1e-3


def test_pbh_limit_skips_only_the_reported_distance():
    model = railrig.model_from_dict(chain_document(5))
    full = structure_analysis(model)
    cheap = structure_analysis(model, pbh_limit=4)
    assert all(np.isnan(m.pbh_controllability) for m in cheap.modes)
    assert [m.controllable for m in cheap.modes] == [m.controllable for m in full.modes]
    assert cheap.kalman.dimensions == full.kalman.dimensions


# ----------------------------------------------------------------------- hydraulic stands
HYDRAULIC = ["coach-hydraulic-stand", "freight-wagon-hydraulic-stand"]
SYMMETRY_BREAKING = ("roll", "sway", "yaw", "lateral", "longitudinal", "pitch", "antiphase",
                     "torsion", "twist")


@pytest.fixture(scope="module", params=HYDRAULIC)
def hydraulic(request):
    return railrig.state_space(railrig.load_model(request.param))


@pytest.fixture(scope="module")
def hydraulic_in_phase(hydraulic):
    return structure_analysis(hydraulic, input_combination="in-phase")


def _transfer(A, B, C, f_hz):
    s = 2j * np.pi * f_hz
    return C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B)


def test_hydraulic_stand_blocks_span_the_state_space(hydraulic):
    # regression: the union of the modal subspaces of these servo-valve/pressure/controller
    # systems used to count 65 of 64 (129 of 128) states
    res = structure_analysis(hydraulic)
    assert sum(res.kalman.dimensions.values()) == hydraulic.n_states
    Q = res.kalman.T
    # Q is orthogonal by construction (QR / SVD); 1e-12 = a few hundred eps on 128 states
    assert np.abs(Q.T @ Q - np.eye(hydraulic.n_states)).max() < 1e-12
    # structural zeros of the block pattern, relative to ‖A‖: invariant subspaces computed to
    # ~eps κ with κ up to ~1e5 on these stiff systems, so 1e-8 leaves a factor 100 margin
    assert res.kalman.residual < 1e-8


def test_hydraulic_in_phase_cannot_excite_antisymmetric_motion(hydraulic_in_phase):
    # one command signal to every actuator of a vehicle symmetric left–right and front–rear:
    # the input is symmetric in both planes, so no roll, sway, yaw, lateral, longitudinal,
    # pitch or antiphase motion can follow; only the doubly symmetric vertical modes can
    res = hydraulic_in_phase
    osc = [m for m in res.modes if m.kind == "oscillatory"]
    for m in osc:
        if any(word in m.label for word in SYMMETRY_BREAKING):
            assert not m.controllable, m.name
    ctrl = [m for m in osc if m.controllable]
    assert ctrl and all("bounce" in m.label for m in ctrl)
    assert res.mode(next(m.number for m in osc if m.label == "carbody bounce")).controllable
    # the rigid-body motion on the stand (longitudinal, free) cannot be excited vertically
    assert all(not m.controllable for m in res.modes if m.kind == "rigid")
    d = res.kalman.dimensions
    assert d["co"] + d["cno"] == sum(_states(m) for m in res.modes if m.controllable)


def test_hydraulic_in_phase_verdicts_agree_with_global_pbh(hydraulic_in_phase):
    # an independent route: the SVD of [A_b − λI, B_b] over the whole state space.  Structural
    # zeros come out at ~n eps ‖·‖ (≤ 5e-16 seen), controllable modes of these stiff systems
    # at ≥ 8e-9 (slow modes are small only through ‖A‖ of the stiff ones): the bounds 1e-13
    # and 1e-10 leave about two orders of magnitude to spare on either side
    for m in hydraulic_in_phase.modes:
        if m.kind != "oscillatory":
            continue
        if m.controllable:
            assert m.pbh_controllability > 1e-10, m.name
        else:
            assert m.pbh_controllability < 1e-13, m.name


def _states(m) -> int:
    return {"oscillatory": 2, "real": 1}.get(m.kind, 2)


def test_hydraulic_in_phase_needs_fewer_states_than_independent(hydraulic, hydraulic_in_phase):
    # driving the actuators with one signal can only lose controllable directions
    free = structure_analysis(hydraulic)
    assert hydraulic_in_phase.controllable_dimension < free.controllable_dimension
    for m in hydraulic_in_phase.modes:
        if m.controllable and m.number is not None:
            assert free.mode(m.number).controllable


def test_hydraulic_minimal_part_reproduces_transfer_function(hydraulic, hydraulic_in_phase):
    # an independent route: the full transfer function solved from (A, B, C) directly
    res = hydraulic_in_phase
    A, B, C = res.kalman.minimal()
    sys = res.system
    for f in (0.7, 3.0, 40.0):
        H = _transfer(sys.A, sys.B, sys.C, f)
        Hm = _transfer(A, B, C, f)
        # the discarded blocks carry the structural zeros (~1e-10 of ‖A‖ after QR); the
        # solve amplifies them by the condition of sI − A (~1e2 here), so 1e-6 relative
        assert np.abs(H - Hm).max() <= 1e-6 * np.abs(H).max()
    # and it is minimal: the stable controllable–observable part has nonsingular Gramians
    # (Hankel singular values 1e-3 … 4e-2 of the largest here; rank loss would be ~1e-15)
    Wc = sla.solve_continuous_lyapunov(A, -B @ B.T)
    Wo = sla.solve_continuous_lyapunov(A.T, -C.T @ C)
    hsv = np.sqrt(np.abs(np.linalg.eigvals(Wc @ Wo)))
    assert hsv.min() > 1e-6 * hsv.max()


def test_cli_structure_on_hydraulic_stand(capsys):
    code = main(["structure", "freight-wagon-hydraulic-stand", "--format", "json"])
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    assert sum(doc["kalman_blocks"].values()) == 64


# ----------------------------------------------------------------------- defective clusters
def _hand_system(A, B, C) -> railrig.StateSpace:
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    return railrig.StateSpace(A, B, C, np.zeros((p, m)), tuple(f"x{i}" for i in range(n)),
                              tuple(f"u{j}" for j in range(m)),
                              tuple(f"y{i}" for i in range(p)), name="hand")


@pytest.mark.parametrize("drive, expected", [("end", 4), ("eigenvector", 2)])
def test_nearly_defective_pair_judged_as_one_cluster(drive, expected):
    # two nearly defective oscillatory Jordan pairs: J = [[Λ, I], [0, Λ + δ]] with the 2×2
    # rotation Λ = [[-1, 10], [-10, -1]] and δ = 1e-10·I.  Driven at the end of the chain
    # (b in the second block) everything is controllable (Krylov: b, Jb span all 4 states);
    # driven along the eigenvector (b in the first block) only that pair is, the first block
    # being invariant: controllable dimension 2 (closed forms of the Jordan chain).
    Lam = np.array([[-1.0, 10.0], [-10.0, -1.0]])
    A = np.block([[Lam, np.eye(2)], [np.zeros((2, 2)), Lam + 1e-10 * np.eye(2)]])
    b = np.zeros((4, 1))
    b[3 if drive == "end" else 1, 0] = 1.0
    C = np.ones((1, 4))
    res = structure_analysis(_hand_system(A, b, C))
    assert res.controllable_dimension == expected
    assert sum(res.kalman.dimensions.values()) == 4


@pytest.mark.parametrize("n", [3, 12, 40])
def test_single_input_staircase_matches_householder_loop(n):
    # the one-input fast path (Hessenberg reduction) against the general Householder loop of
    # the same staircase (a second, zero input column forces the loop: it adds no direction)
    from railrig.analysis.controllability import balance, staircase

    sys = railrig.state_space(railrig.model_from_dict(chain_document(n)))
    bal = balance(sys.A, sys.B, sys.C)
    tol = 1e-8 * bal.norm_ab
    nc1, T1, A1, _ = staircase(bal.A, bal.B, tol)
    nc2, T2, _, _ = staircase(bal.A, np.hstack([bal.B, np.zeros_like(bal.B)]), tol)
    assert nc1 == nc2 == 2 * n  # a chain driven at one end: fully controllable
    # same Krylov subspaces: the first k columns agree up to sign for every k (orthonormal
    # bases of nested subspaces); rounding of ~n eps grows with the Krylov depth, so 1e-8
    for k in (1, 2, min(6, 2 * n)):
        P1 = T1[:, :k] @ T1[:, :k].T
        P2 = T2[:, :k] @ T2[:, :k].T
        assert np.abs(P1 - P2).max() < 1e-8
    # and it is an orthogonal similarity to upper Hessenberg form; 1e-13 ≈ n eps ‖A_b‖
    assert np.abs(T1.T @ bal.A @ T1 - A1).max() < 1e-13 * np.abs(bal.A).max() * n
    assert np.abs(np.tril(A1, -2)).max() == 0.0


@pytest.mark.parametrize("name", HYDRAULIC)
def test_cli_structure_in_phase_on_hydraulic_stands(name, capsys):
    # the reported failure: `railrig structure coach-hydraulic-stand` stopped with "the modal
    # subspaces span 129 of 128 states"
    assert main(["structure", name, "--in-phase", "--format", "json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["controllable_dimension"] < doc["n_states"]
    assert all("roll" not in m["label"] for m in doc["modes"] if m["controllable"])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_planted_uncontrollable_modes_and_repeated_pair(seed):
    # known answer by construction: damped modes in real modal form (2×2 blocks), two of them
    # not reached by B, plus an exactly repeated pair (two identical blocks) reached by one
    # combination only — then hidden by a random orthogonal similarity, which changes
    # neither the controllable dimension nor the eigenvalues
    rng = np.random.default_rng(seed)
    n_modes = 12
    freqs = np.sort(rng.uniform(1.0, 50.0, n_modes))
    freqs[-1] = freqs[-2]  # the repeated pair
    zeta = rng.uniform(0.01, 0.2, n_modes)
    blocks = [np.array([[-z * w, w * np.sqrt(1 - z * z)], [-w * np.sqrt(1 - z * z), -z * w]])
              for w, z in zip(2 * np.pi * freqs, zeta, strict=True)]
    blocks[-1] = blocks[-2]
    A0 = sla.block_diag(*blocks)
    B0 = rng.normal(size=(2 * n_modes, 2))
    B0[0:2] = 0.0  # mode 1 unreachable
    B0[6:8] = 0.0  # mode 4 unreachable
    B0[-2:] = B0[-4:-2]  # same input pattern on the two identical blocks: their difference
    # is unreachable, their sum reachable
    C0 = rng.normal(size=(3, 2 * n_modes))
    Q, _ = np.linalg.qr(rng.normal(size=(2 * n_modes, 2 * n_modes)))
    res = structure_analysis(_hand_system(Q @ A0 @ Q.T, Q @ B0, C0 @ Q.T))
    assert res.controllable_dimension == 2 * n_modes - 2 * 3
    assert res.observable_dimension == 2 * n_modes  # generic C sees everything
    unc = sorted(m.natural_frequency_hz for m in res.uncontrollable_modes)
    # the planted frequencies, recovered from eigenvalues of a well-conditioned matrix:
    # 1e-9 relative is far above the ~1e-14 eigenvalue error
    expected = sorted([freqs[0], freqs[3], freqs[-1]])
    assert np.allclose(unc, expected, rtol=1e-9)
