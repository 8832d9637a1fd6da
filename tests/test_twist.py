"""Twist test: wheel loads against closed forms and an independent static solve.

References (all written here, none taken from railrig.stand.twist):
- rigid body on four wheel springs: the support displacement (h, 0, 0, 0) is three rigid
  patterns (followed without force) plus the twist pattern (+1, −1, −1, +1); the spring forces
  of a rigid body must be a self-equilibrated set, so δQ_i = s_i h / Σ(1/k_i), = k h/4 for equal
  springs, for any rectangle;
- torsionally flexible body (two halves joined by a torsion spring k_t) on four springs:
  roll stiffnesses of the two wheel pairs (2 k b² each) and k_t in series;
- a bogie vehicle (vertical freedoms only) assembled here by the direct stiffness method from
  its spring list and solved with numpy.
"""

from __future__ import annotations

import numpy as np
import pytest

import railrig
from railrig.errors import InputError, LabelError, ModelError
from railrig.model.modelfile import model_from_dict
from railrig.stand.twist import (
    GRAVITY,
    default_parameter_groups,
    stand_supports,
    static_wheel_loads,
    twist_bases,
    twist_sensitivity,
    twist_test,
)

# Static solves of well-conditioned stiffness matrices (cond ~1e4 for these models): the
# results are exact to ~1e-16 cond; 1e-9 relative leaves > 1e3 margin.
EXACT = 1e-9


def _plate(a=3.0, b=0.8, cog=(0.0, 0.0), ks=(1e6, 1e6, 1e6, 1e6), mass=20e3, dofs=None):
    """A rigid plate on four vertical wheel springs at (±a, ±b), each on its own support."""
    body = {"name": "body", "mass": mass, "inertia": [1e4, 5e4, 5e4],
            "position": [cog[0], cog[1], 1.0]}
    if dofs:
        body["dofs"] = dofs
    corners = {"FL": (a, b), "FR": (a, -b), "RL": (-a, b), "RR": (-a, -b)}
    elements, inputs = [], []
    for (tag, (x, y)), k in zip(corners.items(), ks, strict=True):
        inputs.append({"name": f"z_{tag}", "type": "displacement", "direction": [0, 0, 1]})
        elements.append({"name": f"wheel_{tag}", "body_i": "body", "point_i": [x, y, 0.0],
                         "body_j": f"z_{tag}", "axis": [0, 0, 1], "k": k})
    return model_from_dict({"format": "railrig/1", "name": "plate", "bodies": [body],
                            "elements": elements, "inputs": inputs})


@pytest.mark.parametrize("a,b,cog", [(3.0, 0.8, (0.0, 0.0)), (4.5, 0.75, (0.7, -0.1)),
                                     (1.0, 1.6, (-0.3, 0.2))])
@pytest.mark.parametrize("dofs", [["z", "rx", "ry"], None])
def test_rigid_plate_one_wheel_lifted_changes_every_load_by_kh_over_4(a, b, cog, dofs):
    # dofs=None: all six freedoms, x/y/rz unsupported (mechanisms the loads do not excite)
    k, g = 1.2e6, 5.0
    model = _plate(a, b, cog, (k,) * 4, dofs=dofs)
    res = twist_test(model, g, 2 * a)
    h = g * 1e-3 * 2 * a
    dq = res.data["load_change"].values
    wheels = list(res.data["wheel"].values)
    assert wheels == ["z_FL", "z_FR", "z_RL", "z_RR"]
    np.testing.assert_allclose(dq, k * h / 4 * np.array([1, -1, -1, 1]), rtol=EXACT)
    # diagonal pattern: same twist, same load changes (differs by a rigid motion)
    dd = twist_test(model, g, 2 * a, pattern="diagonal").data["load_change"].values
    np.testing.assert_allclose(dd, dq, rtol=EXACT)
    # twist angle h/(2b), moment of the front pair 2 b (k h/4)
    assert res.twist_angle == pytest.approx(h / (2 * b), rel=EXACT)
    assert res.twist_moment == pytest.approx(2 * b * k * h / 4, rel=EXACT)
    assert res.torsional_stiffness == pytest.approx(k * b**2, rel=EXACT)


def test_unequal_springs_offset_cog_against_independent_solve():
    a, b, xg, yg, mass = 3.5, 0.9, 0.6, -0.15, 18e3
    ks = np.array([0.8e6, 1.3e6, 1.1e6, 0.6e6])
    xy = np.array([(a, b), (a, -b), (-a, b), (-a, -b)])
    model = _plate(a, b, (xg, yg), tuple(ks), mass=mass, dofs=["z", "rx", "ry"])
    # independent statically indeterminate solve: w_i = z + rx (y_i − yg) − ry (x_i − xg)
    A = np.column_stack([np.ones(4), xy[:, 1] - yg, -(xy[:, 0] - xg)])
    K = A.T @ (ks[:, None] * A)
    q = np.linalg.solve(K, np.array([-mass * GRAVITY, 0.0, 0.0]))
    Q0_ref = -ks * (A @ q)
    Q0 = static_wheel_loads(model)
    np.testing.assert_allclose(Q0.values, Q0_ref, rtol=EXACT)
    assert Q0.attrs["sum_of_loads"] == pytest.approx(mass * GRAVITY, rel=EXACT)
    g = -4.0  # lowered: the loads change sign
    res = twist_test(model, g, 2 * a)
    h = g * 1e-3 * 2 * a
    F = h / np.sum(1.0 / ks)
    np.testing.assert_allclose(res.data["load_change"].values, F * np.array([1, -1, -1, 1]),
                               rtol=EXACT)
    ratio = -F * np.array([1, -1, -1, 1]) / Q0_ref
    np.testing.assert_allclose(res.data["unloading_ratio"].values, ratio, rtol=EXACT)
    assert res.worst_wheel == ["z_FL", "z_FR", "z_RL", "z_RR"][int(np.argmax(ratio))]


def test_sensitivity_matches_closed_form_derivative():
    a, b = 3.0, 0.8
    ks = np.array([0.8e6, 1.3e6, 1.1e6, 0.6e6])
    model = _plate(a, b, (0.0, 0.0), tuple(ks), dofs=["z", "rx", "ry"])
    g = 6.0
    h = g * 1e-3 * 2 * a
    S = np.sum(1.0 / ks)
    Q0 = static_wheel_loads(model).values
    sens = twist_sensitivity(model, g, 2 * a,
                             parameters={"k_FL": ["elements.wheel_FL.k"],
                                         "all": ["elements.wheel_FL.k", "elements.wheel_FR.k",
                                                 "elements.wheel_RL.k", "elements.wheel_RR.k"]})
    s = np.array([1, -1, -1, 1])
    # δQ_i = s_i h/S ; d/d ln k_1 of h/S = h/(k_1 S²); Q0 depends on k_1 too: by d(ratio)
    # written out: ratio_i = −s_i (h/S)/Q0_i.  For the "all" group h/S scales with k and
    # Q0 does not change (equal scaling keeps the load shares), so S_all = ratio exactly.
    ratio = -s * (h / S) / Q0
    np.testing.assert_allclose(sens["ratio_sensitivity"].sel(parameter="all").values, ratio,
                               rtol=1e-5)  # central difference, O(h²) = 1e-6 truncation
    # single spring: numerical derivative of the closed form (independent of railrig)
    def closed(k1):
        kk = ks.copy()
        kk[0] = k1
        A = np.column_stack([np.ones(4), [b, -b, b, -b], [-a, -a, a, a]])
        q = np.linalg.solve(A.T @ (kk[:, None] * A), [-20e3 * GRAVITY, 0, 0])
        q0 = -kk * (A @ q)
        return -s * (h / np.sum(1.0 / kk)) / q0

    eps = 1e-6
    ref = (closed(ks[0] * (1 + eps)) - closed(ks[0] * (1 - eps))) / (2 * eps)
    # both are O(h²) central differences (truncation 1e-6 and 1e-12 relative); the
    # reference's rounding is ~1e-16/eps = 1e-10 absolute on ratios ~0.1, hence atol 1e-8
    np.testing.assert_allclose(sens["ratio_sensitivity"].sel(parameter="k_FL").values, ref,
                               rtol=1e-5, atol=1e-8)


def test_flexible_body_in_series():
    """Two half-bodies joined by a torsion spring k_t: c = 1 / (2/(2 k b²) + 1/k_t)."""
    a, b, k, kt, g = 4.0, 0.75, 1.5e6, 6e5, 5.0
    bodies, elements, inputs = [], [], []
    for half, x0 in (("front", a / 2), ("rear", -a / 2)):
        bodies.append({"name": half, "mass": 8e3, "inertia": [5e3, 1e4, 1e4],
                       "position": [x0, 0.0, 1.0], "dofs": ["z", "rx", "ry"]})
    for tag, (x, y) in {"FL": (a, b), "FR": (a, -b), "RL": (-a, b), "RR": (-a, -b)}.items():
        inputs.append({"name": f"z_{tag}", "type": "displacement", "direction": [0, 0, 1]})
        elements.append({"name": f"wheel_{tag}", "body_i": "front" if x > 0 else "rear",
                         "point_i": [x, y, 0.0], "body_j": f"z_{tag}", "axis": [0, 0, 1],
                         "k": k})
    elements.append({"name": "torsion", "body_i": "rear", "point_i": [0.0, 0.0, 1.0],
                     "body_j": "front", "axis": [1, 0, 0], "kr": kt})
    constraints = [{"name": "hinge", "type": "joint", "body_i": "rear", "body_j": "front",
                    "point": [0.0, 0.0, 1.0], "locked": ["z", "ry"]}]
    model = model_from_dict({"format": "railrig/1", "name": "flexible", "bodies": bodies,
                             "elements": elements, "inputs": inputs,
                             "constraints": constraints})
    res = twist_test(model, g, 2 * a)
    k_roll = 2 * k * b**2
    c = 1.0 / (2.0 / k_roll + 1.0 / kt)
    theta = g * 1e-3 * 2 * a / (2 * b)
    assert res.torsional_stiffness == pytest.approx(c, rel=EXACT)
    dq = c * theta / (2 * b)
    np.testing.assert_allclose(res.data["load_change"].values, dq * np.array([1, -1, -1, 1]),
                               rtol=EXACT)
    # weight shared equally (symmetric)
    np.testing.assert_allclose(res.data["static_load"].values, 16e3 * GRAVITY / 4, rtol=EXACT)


def _bogie_vehicle():
    """A bogie vehicle with vertical freedoms only; springs as (name, i, j, x, y, k)."""
    s, w, ys, yp, yc = 9.5, 1.28, 1.0, 1.0, 0.75
    ks, kp, kc = 0.43e6, 1.22e6, 1.5e9
    bodies = [("carbody", 32e3, (0.0, 0.0), ["z", "rx", "ry"])]
    bodies += [(f"bogie_{n}", 2.6e3, (x, 0.0), ["z", "rx", "ry"])
               for n, x in ((1, s), (2, -s))]
    axles = [s + w, s - w, -s + w, -s - w]
    bodies += [(f"wheelset_{n}", 1.8e3, (x, 0.0), ["z", "rx"])
               for n, x in enumerate(axles, start=1)]
    springs = []
    for n, x in ((1, s), (2, -s)):
        for side, sy in (("L", 1), ("R", -1)):
            springs.append((f"secondary_{n}{side}", f"bogie_{n}", "carbody", x, sy * ys,
                            ks * (1.1 if (n, side) == (1, "L") else 1.0)))
    for n, x in enumerate(axles, start=1):
        for side, sy in (("L", 1), ("R", -1)):
            springs.append((f"primary_{n}{side}", f"wheelset_{n}", f"bogie_{1 if n <= 2 else 2}",
                            x, sy * yp, kp))
            springs.append((f"contact_{n}{side}", f"wheelset_{n}", f"rig_z_{n}{side}", x,
                            sy * yc, kc))
    doc = {"format": "railrig/1", "name": "bogie vehicle", "bodies": [], "elements": [],
           "inputs": []}
    for name, m, (x, y), dofs in bodies:
        doc["bodies"].append({"name": name, "mass": m, "inertia": [1e3, 1e4, 1e4],
                              "position": [x, y, 1.0], "dofs": dofs})
    for name, i, j, x, y, k in springs:
        if j.startswith("rig_"):
            doc["inputs"].append({"name": j, "type": "displacement", "direction": [0, 0, 1]})
        doc["elements"].append({"name": name, "body_i": i, "point_i": [x, y, 0.5],
                                "body_j": j, "axis": [0, 0, 1], "k": k})
    return model_from_dict(doc), bodies, springs


def test_bogie_vehicle_against_independent_static_solve():
    model, bodies, springs = _bogie_vehicle()
    # direct stiffness method, written here: coordinates per body (z, rx, ry) or (z, rx)
    index, pos = {}, {}
    n = 0
    for name, _, (x, y), dofs in bodies:
        index[name] = list(range(n, n + len(dofs)))
        pos[name] = (x, y)
        n += len(dofs)

    def row(body, x, y):
        r = np.zeros(n)
        if body in index:
            cols = index[body]
            xc, yc = pos[body]
            coeff = [1.0, y - yc, -(x - xc)][: len(cols)]  # w = z + rx Δy − ry Δx
            r[cols] = coeff
        return r

    K = np.zeros((n, n))
    supports = [sp for sp in springs if sp[2].startswith("rig_")]
    Ku = np.zeros((n, len(supports)))
    for name, i, j, x, y, k in springs:
        d = row(j, x, y) - row(i, x, y)  # extension = w_j − w_i
        K += k * np.outer(d, d)
        if j.startswith("rig_"):
            # energy ½ k (dᵀq + u)²: K q = −k d u on the support displacement u
            Ku[:, supports.index((name, i, j, x, y, k))] += -k * d
    f = np.zeros(n)
    for name, m, _, _ in bodies:
        f[index[name][0]] = -m * GRAVITY

    def loads(q, u):
        out = []
        for (_name, i, _j, x, y, k), uj in zip(supports, u, strict=True):
            out.append(k * (uj - row(i, x, y) @ q))  # support pushes up: k (u − w_wheel)
        return np.array(out)

    Q0_ref = loads(np.linalg.solve(K, f), np.zeros(len(supports)))
    g = 5.0
    h = g * 1e-3 * 2 * 1.28
    u = np.zeros(len(supports))
    u[[sp[2] for sp in supports].index("rig_z_1L")] = h
    dQ_ref = loads(np.linalg.solve(K, Ku @ u), u)
    res = twist_test(model, g, "wheelbase")
    order = [f"rig_z_{w}" for w in res.data["wheel"].values]
    perm = [[sp[2] for sp in supports].index(o) for o in order]
    np.testing.assert_allclose(res.data["static_load"].values, Q0_ref[perm], rtol=EXACT)
    np.testing.assert_allclose(res.data["load_change"].values, dQ_ref[perm],
                               rtol=EXACT, atol=EXACT * np.abs(dQ_ref).max())
    assert twist_bases(model) == pytest.approx({"wheelbase": 2.56, "centres": 19.0}, rel=EXACT)


def test_library_coach_and_wagon():
    coach = railrig.load_model("coach")
    weight = GRAVITY * sum(b.mass for b in coach.bodies)
    q0 = static_wheel_loads(coach)
    # the symmetric coach shares its weight equally over its 8 wheels
    np.testing.assert_allclose(q0.values, weight / 8, rtol=EXACT)
    res = twist_test(coach, 5.0, "wheelbase")
    assert res.structure == "bogie" and res.converted
    # a length: bogie groups first (19 m: the bogie centres), then single axles (21.56 m:
    # the outer axles, not neighbours: not a bogie twist)
    centres = twist_test(coach, 5.0, 19.0)
    assert centres.ends == (("1L", "1R", "2L", "2R"), ("3L", "3R", "4L", "4R"))
    outer = twist_test(coach, 5.0, 21.56)
    assert outer.ends == (("1L", "1R"), ("4L", "4R")) and outer.structure.startswith("vehicle")
    assert res.limit == 0.6 and res.passed
    # linear in g: double the twist, double the ratios
    res2 = twist_test(coach, 10.0, "wheelbase")
    np.testing.assert_allclose(res2.data["unloading_ratio"].values,
                               2 * res.data["unloading_ratio"].values, rtol=EXACT)
    # the ideal stand model (coach-on-stand) is the same vehicle on the same supports
    on_stand = twist_test(railrig.load_model("coach-on-stand"), 5.0, "wheelbase")
    np.testing.assert_allclose(on_stand.data["load"].values, res.data["load"].values,
                               rtol=EXACT)
    # a limit below the worst ratio fails
    assert not twist_test(coach, 5.0, "wheelbase", limit=0.1).passed
    # rear end, right side lifted: mirror image, same worst ratio
    mirror = twist_test(coach, 5.0, "wheelbase", side="R", end="front")
    assert mirror.worst_ratio == pytest.approx(res.worst_ratio, rel=EXACT)
    wagon = twist_test(railrig.load_model("freight-wagon"), 3.0, "centres")
    assert wagon.base == pytest.approx(9.0, rel=EXACT) and wagon.structure.startswith("vehicle")
    d = wagon.to_dict()
    assert d["units"]["unloading_ratio"] == "1" and len(d["wheels"]) == 4


def test_flexible_carbody_own_torsional_stiffness():
    """RFE carbody: the segments carrying the axles are joined by j torsion springs GJ/Δ in
    series, so the carbody's own stiffness is GJ / (j Δ) exactly (uniform moment between the
    load entries)."""
    wagon = railrig.load_model("freight-wagon", flexible_carbody=1)
    res = twist_test(wagon, 3.0, "centres")
    p = wagon.metadata["parameters"]
    n, length, gj = int(p["carbody_elements"]), p["carbody_length"], p["carbody_GJ"]
    segments = wagon.metadata["structures"]["carbody"]
    carriers = [e.body_j for e in wagon.elements if e.name in ("primary_1L", "primary_2L")]
    joints = abs(segments.index(carriers[0]) - segments.index(carriers[1]))
    assert res.carbody_torsional_stiffness == pytest.approx(gj / (joints * length / n),
                                                            rel=EXACT)
    # in series with the suspension: the overall stiffness is below both
    assert res.torsional_stiffness < min(res.carbody_torsional_stiffness,
                                         twist_test(railrig.load_model("freight-wagon"), 3.0,
                                                    "centres").torsional_stiffness)
    assert twist_test(railrig.load_model("freight-wagon"), 3.0,
                      "centres").carbody_torsional_stiffness is None


def test_default_groups_and_sensitivity_on_coach():
    coach = railrig.load_model("coach")
    groups = default_parameter_groups(coach)
    assert "elements.primary_*.k[2]" in groups and len(groups["elements.primary_*.k[2]"]) == 8
    sens = twist_sensitivity(coach, 5.0, "wheelbase",
                             parameters=["elements.primary_*.k[2]", "elements.secondary_*.k[2]"])
    # the bogie twist is carried by the primary springs: they dominate the secondary ones
    e = sens["worst_elasticity"]
    assert abs(float(e.sel(parameter="elements.primary_*.k[2]"))) > 10 * abs(
        float(e.sel(parameter="elements.secondary_*.k[2]")))


def test_bad_input():
    coach = railrig.load_model("coach")
    with pytest.raises(ModelError, match=r"base 2.5 m matches no pair of axle groups.*2.56"):
        twist_test(coach, 5.0, 2.5)
    with pytest.raises(InputError, match="twist pattern 'zigzag': expected one of wheel"):
        twist_test(coach, 5.0, pattern="zigzag")
    with pytest.raises(ModelError, match="servo-hydraulic actuators"):
        stand_supports(railrig.load_model("freight-wagon-hydraulic-stand"))
    with pytest.raises(ModelError, match="carries 2 wheels"):
        stand_supports(railrig.load_model("coach-hydraulic-stand", hydraulic=0,
                                          exciters_per_axle=1))
    with pytest.raises(LabelError, match="matches no parameter"):
        twist_sensitivity(coach, 5.0, parameters=["elements.nothing_*.k"])
