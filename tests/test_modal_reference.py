"""The all-modes-at-once computations of modal_analysis against straightforward per-mode ones.

``modal_analysis`` takes the energy shares, the label decisions and the eigenvalue condition
numbers of all modes together (array operations).  Here each is recomputed the plain way, one
mode at a time with dense matrices and dictionaries, straight from the definitions:

* condition numbers ``κ_k = ‖x_k‖ ‖y_k‖ / |y_kᴴ x_k|`` of the balanced matrix ``T⁻¹ A T``
  (Wilkinson, The Algebraic Eigenvalue Problem, Oxford 1965, §2.8), with the balanced
  vectors ``x = T⁻¹ v``, ``y = Tᴴ u`` formed explicitly;
* kinetic-energy shares ``Re(φ̄ ⊙ Mφ)`` per DOF, summed per body and direction in
  dictionaries, and strain shares ``k |Lφ|²`` per element;
* the labelling rules (module text of :mod:`railrig.analysis.modal`) applied to those
  dictionaries with ``sorted``/``max``.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
import scipy.linalg as sla

import railrig
from railrig.equations.spectrum import eigenvalue_condition

EPS = np.finfo(float).eps
DIRECTION_WORDS = {"x": "longitudinal", "y": "lateral", "z": "bounce", "rx": "roll",
                   "ry": "pitch", "rz": "yaw"}
GROUP = re.compile(r"^(.*?)_?(\d+)$")


def random_coupled(n_bodies: int = 12, n_elements: int = 40, seed: int = 3) -> railrig.Model:
    """Free rigid bodies on soft bushings to ground, coupled by random springs/dampers: most
    modes involve several bodies in several directions (the "coupled" and family labels)."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform([0.0, -2.0, 0.0], [20.0, 2.0, 2.0], size=(n_bodies, 3))
    bodies, elements = [], []
    for b in range(n_bodies):
        m = float(rng.uniform(200.0, 2000.0))
        bodies.append({"name": f"b{b}", "mass": m,
                       "inertia": (0.4 * m * rng.uniform(0.5, 1.5, 3)).tolist(),
                       "position": pos[b].tolist()})
        elements.append({"name": f"g{b}", "type": "bushing", "body_i": "ground",
                         "body_j": f"b{b}", "point": pos[b].tolist(),
                         "k": rng.uniform(1e4, 1e5, 3).tolist(),
                         "kr": rng.uniform(1e4, 1e5, 3).tolist(),
                         "c": rng.uniform(50.0, 500.0, 3).tolist(),
                         "cr": rng.uniform(50.0, 500.0, 3).tolist()})
    for e in range(n_elements):
        i, j = rng.choice(n_bodies, size=2, replace=False)
        elements.append({"name": f"e{e}", "body_i": f"b{i}",
                         "point_i": (pos[i] + rng.uniform(-0.5, 0.5, 3)).tolist(),
                         "body_j": f"b{j}",
                         "point_j": (pos[j] + rng.uniform(-0.5, 0.5, 3)).tolist(),
                         "k": float(10.0 ** rng.uniform(5.0, 7.0)),
                         "c": float(10.0 ** rng.uniform(2.0, 4.0))})
    return railrig.model_from_dict({"format": "railrig/1", "name": "random-coupled",
                                    "bodies": bodies, "elements": elements})


MODELS = {
    "coach-hydraulic-stand": lambda: railrig.load_model("coach-hydraulic-stand"),
    "coach-on-track": lambda: railrig.load_model("coach-on-track"),
    "bogie-on-track": lambda: railrig.load_model("bogie-on-track"),
    "freight-wagon-hydraulic-stand": lambda: railrig.load_model(
        "freight-wagon-hydraulic-stand"),
    "flexible coach": lambda: railrig.load_model("coach-on-stand", flexible_carbody=1),
    "rfe-beam": lambda: railrig.load_model("rfe-beam"),
    "random-coupled": random_coupled,
}


@pytest.fixture(scope="module", params=list(MODELS))
def analysed(request):
    sys_ = railrig.state_space(MODELS[request.param]())
    return sys_, railrig.modal_analysis(sys_)


# ------------------------------------------------------------------ per-mode references
def reference_condition(A, left, right):
    """κ_k one eigenvalue at a time, from explicitly balanced vectors."""
    Ab, T = sla.matrix_balance(A, permute=True, scale=True)
    Tinv = np.linalg.inv(T)          # a permuted diagonal of powers of two: exact
    kappa = np.empty(A.shape[0])
    for k in range(A.shape[0]):
        x = Tinv @ right[:, k]
        y = T.T @ left[:, k]
        dot = abs(np.vdot(y, x))
        kappa[k] = np.linalg.norm(x) * np.linalg.norm(y) / dot if dot > 0 else np.inf
    return kappa, float(np.linalg.norm(Ab))


def reference_shares(sys_, phi):
    """Kinetic shares per DOF, body and direction, strain shares per element: one mode."""
    mats = sys_.mechanics.matrices
    M = mats.mass.toarray()
    ke = np.clip(np.real(np.conj(phi) * (M @ phi)), 0.0, None)
    ke = ke / (ke.sum() or 1.0)
    by_dof = dict(zip(sys_.mechanics.dofs, ke.tolist(), strict=True))
    by_body: dict[str, float] = {}
    by_dir: dict[str, float] = {}
    for dof, v in by_dof.items():
        body, d = dof.rsplit(".", 1)
        by_body[body] = by_body.get(body, 0.0) + v
        by_dir[d] = by_dir.get(d, 0.0) + v
    se = mats.element_stiffness * np.abs(mats.deflection.toarray() @ phi) ** 2
    by_el: dict[str, float] = {}
    for name, v in zip(mats.element_names, (se[0::2] + se[1::2]).tolist(), strict=True):
        base = re.sub(r"\[\d\]$", "", name)
        by_el[base] = by_el.get(base, 0.0) + v
    total = sum(by_el.values()) or 1.0
    return by_dof, by_body, by_dir, {k: v / total for k, v in by_el.items()}


def natural(names):
    def key(name):
        m = GROUP.match(name)
        return (m.group(1), int(m.group(2))) if m else (name, -1)
    return sorted(names, key=key)


def body_motion(body, by_dof, shape):
    own = {d: by_dof.get(f"{body}.{d}", 0.0) for d in DIRECTION_WORDS}
    tot = sum(own.values()) or 1.0
    if own["y"] / tot >= 0.15 and own["rx"] / tot >= 0.15:
        sy, srx = shape.get(f"{body}.y", 0), shape.get(f"{body}.rx", 0)
        if abs(srx) > 0:
            return "lower sway" if np.real(sy / srx) < 0 else "upper sway"
    top = sorted(own, key=lambda d: -own[d])
    if own[top[0]] / tot >= 0.5:
        return DIRECTION_WORDS[top[0]]
    return f"{DIRECTION_WORDS[top[0]]}/{DIRECTION_WORDS[top[1]]}"


def structure_label(name, members, by_dof, shape, positions):
    share = {d: sum(by_dof.get(f"{m}.{d}", 0.0) for m in members) for d in ("x", "y", "z", "rx")}
    d_top = max(share, key=share.get)
    xs = np.array([positions[m][0] for m in members])
    order = np.argsort(xs)
    xs = xs[order]

    def values(d):
        return np.array([shape.get(f"{members[i]}.{d}", 0) for i in order])

    if d_top in ("z", "y"):
        vals = values(d_top)
        fit = np.vstack([np.ones_like(xs), xs - xs.mean()]).T
        coef, *_ = np.linalg.lstsq(fit, vals, rcond=None)
        if np.linalg.norm(vals - fit @ coef) / (np.linalg.norm(vals) or 1.0) < 0.1:
            if d_top == "y" and share["rx"] >= 0.15 * (share["y"] + share["rx"]):
                roll = values("rx").mean()
                if abs(roll) > 0:
                    return f"{name} {'lower sway' if np.real(coef[0] / roll) < 0 else 'upper sway'}"
            if abs(coef[1]) * (np.ptp(xs) / 2) > abs(coef[0]):
                return f"{name} {'pitch' if d_top == 'z' else 'yaw'}"
            return f"{name} {'bounce' if d_top == 'z' else 'lateral'}"
        crossings = int(np.sum(np.diff(np.sign(np.real(vals))) != 0))
        word = {1: "first", 2: "first", 3: "second", 4: "third"}.get(crossings, "higher")
        return f"{name} {word} {'vertical' if d_top == 'z' else 'lateral'} bending"
    if d_top == "rx":
        rx = values("rx")
        if np.all(np.real(rx) >= 0) or np.all(np.real(rx) <= 0):
            if share["y"] >= 0.15 * (share["y"] + share["rx"]) and abs(rx.mean()) > 0:
                h = np.real(values("y").mean() / rx.mean())
                return f"{name} {'lower sway' if h < 0 else 'upper sway'}"
            return f"{name} roll"
        return f"{name} torsion"
    return f"{name} {DIRECTION_WORDS[d_top]}"


def reference_label(mode, dofs, model):
    """The label of one mode by the rules, from its share dictionaries."""
    by_dof, by_body, by_dir = mode.kinetic_by_dof, dict(mode.kinetic_by_body), \
        mode.kinetic_by_direction
    shape = dict(zip(dofs, mode.shape, strict=True))
    positions = {b.name: np.asarray(b.position) for b in model.bodies}
    names = {b.name for b in model.bodies}
    raw = dict(model.metadata.get("structures", {})) if model.metadata else {}
    structures = {k: [b for b in v if b in names] for k, v in raw.items()}
    for g, members in structures.items():
        if len(members) >= 2 and sum(by_body.get(m, 0.0) for m in members) >= 0.6:
            return structure_label(g, members, by_dof, shape, positions)
    for g, members in structures.items():
        if len(members) >= 2:
            by_body[g] = sum(by_body.pop(m, 0.0) for m in members)
    ranked = sorted(by_body, key=lambda b: -by_body[b])
    top = ranked[0]
    if by_body[top] >= 0.6 or len(ranked) == 1:
        return f"{top} {body_motion(top, by_dof, shape)}"
    partners = [b for b in ranked if by_body[b] >= 0.15] or ranked[:4]
    d = max(by_dir, key=by_dir.get)
    groups = [GROUP.match(b) for b in partners]
    family = None
    if len(partners) >= 3 and all(groups) and len({g.group(1) for g in groups}) == 1:
        key = groups[0].group(1)
        members = [b for b in by_body if GROUP.match(b) and GROUP.match(b).group(1) == key]
        family = key, sorted(members, key=lambda b: int(GROUP.match(b).group(2)))
    if family is not None and by_dir[d] >= 0.5:
        name, members = family
        ref0 = shape.get(f"{members[0]}.{d}", 0)
        signs = []
        for b in members:
            v = shape.get(f"{b}.{d}", 0)
            ref = ref0 if abs(ref0) > 0 else v
            mark = "0" if by_body.get(b, 0.0) < 0.02 or abs(v) == 0 else (
                "+" if np.real(v * np.conj(ref)) > 0 else "−")
            signs.append(f"{GROUP.match(b).group(2)}{mark}")
        return f"{name}s {DIRECTION_WORDS[d]} ({' '.join(signs)})"
    shown = natural(partners[:3]) + ([f"+{len(partners) - 3}"] if len(partners) > 3 else [])
    phase = ""
    if len(shown) == 2:
        a, b = shape.get(f"{shown[0]}.{d}", 0), shape.get(f"{shown[1]}.{d}", 0)
        if abs(a) > 0 and abs(b) > 0:
            phase = " in phase" if np.real(a * np.conj(b)) > 0 else " in antiphase"
    if by_dir[d] < 0.5:
        if top in structures:
            return f"{structure_label(top, structures[top], by_dof, shape, positions)} (coupled)"
        return f"{top} {body_motion(top, by_dof, shape)} (coupled)"
    return f"{', '.join(shown)} {DIRECTION_WORDS[d]}{phase}"


# ------------------------------------------------------------------------------ tests
def test_condition_numbers_equal_the_per_eigenvalue_definition(analysed):
    sys_, res = analysed
    kappa, norm = eigenvalue_condition(sys_.A, res.left, res.right)
    ref, ref_norm = reference_condition(sys_.A, res.left, res.right)
    finite = np.isfinite(ref)
    assert np.array_equal(finite, np.isfinite(kappa))
    # both evaluate ‖x‖, ‖y‖ and yᴴx of the same vectors: a dot product of n terms is exact to
    # n eps ‖x‖‖y‖ (Higham, Accuracy and Stability of Numerical Algorithms, 2nd ed., §3.1),
    # i.e. to n eps κ relative; 20 n eps κ covers both computations with a margin of 10
    n = sys_.n_states
    tol = 20 * n * EPS * np.maximum(ref[finite], 1.0)
    assert np.all(np.abs(kappa[finite] / ref[finite] - 1.0) <= tol)
    # the Frobenius norm of the same balanced matrix, a sum of n² squares: n² eps relative
    assert norm == pytest.approx(ref_norm, rel=10 * n * n * EPS)


def test_energy_shares_equal_the_per_mode_sums(analysed):
    sys_, res = analysed
    n_dofs = len(res.dofs)
    # each share is a sum of at most n_dofs (or 2 n_el) products normalised by the total;
    # rounding is below (terms) eps relative to the total 1: 10 × that as the tolerance
    n_terms = max(n_dofs, len(sys_.mechanics.matrices.element_names) * 2)
    atol = 10 * n_terms * EPS
    for mode in res.modes:
        by_dof, by_body, by_dir, by_el = reference_shares(sys_, mode.shape)
        for got, want in ((mode.kinetic_by_dof, by_dof), (mode.kinetic_by_body, by_body),
                          (mode.kinetic_by_direction, by_dir),
                          (mode.strain_by_element, by_el)):
            assert list(got) == list(want)           # the same keys in the same order
            np.testing.assert_allclose(list(got.values()), list(want.values()), rtol=0,
                                       atol=atol)


def test_labels_equal_the_per_mode_rules(analysed):
    sys_, res = analysed
    model = sys_.mechanics.matrices.model
    want = [reference_label(m, res.dofs, model) for m in res.modes]
    assert [m.label for m in res.modes] == want
    # every branch of the rules is exercised by the set of models (checked on all together
    # by test_the_models_cover_every_label_rule)


def test_the_models_cover_every_label_rule():
    kinds = set()
    for build in MODELS.values():
        for m in railrig.modal_analysis(build()).modes:
            label = m.label
            if label.endswith("(coupled)"):
                kinds.add("coupled")
            elif re.search(r"s \w+ \(\d", label):
                kinds.add("family")
            elif "bending" in label or "torsion" in label:
                kinds.add("structure")
            elif "phase" in label:
                kinds.add("pair")
            elif ", " in label:
                kinds.add("partners")
            else:
                kinds.add("one body")
    assert kinds == {"coupled", "family", "structure", "pair", "partners", "one body"}


def test_subset_of_labels_and_lazy_shares():
    sys_ = railrig.state_space(railrig.load_model("coach-on-stand"))
    full = railrig.modal_analysis(sys_)
    part = railrig.modal_analysis(sys_, labels=[2, 5],
                                  eigen=(full.eigenvalues, full.left, full.right))
    for m, p in zip(full.modes, part.modes, strict=True):
        if p.number in (2, 5):
            assert p.label == m.label
            assert p.kinetic_by_body == m.kinetic_by_body
        else:
            assert p.label == f"mode {p.number}"
            assert p.kinetic_by_dof == {} and p.strain_by_element == {}
