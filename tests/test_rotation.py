"""Bogie rotational resistance against closed forms.

- a bogie joined to the carbody by a single yaw spring k_ψ (and a yaw damper c_ψ): M = k_ψ ψ +
  c_ψ ψ', X = M / (2a⁺ Q₀) with Q₀ = (bogie + wheelsets + half the carbody) g / 4 for the
  symmetric test vehicle (written here from statics: two bogies share the carbody);
- the library coach: longitudinal secondary stiffness k_x at ±y_s and yaw dampers c at ±y_d
  give k_ψ = 2 k_x y_s² (+ the lateral k_y times the squared x-offset, zero here), c_ψ = 2 c y_d²;
- the loop: the area of the moment–angle ellipse, by the shoelace formula over the returned
  points, equals π ψ₀² ω c_ψ (energy dissipated per cycle by a viscous element).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import railrig
from railrig.errors import InputError, LabelError, ModelError
from railrig.model.modelfile import model_from_dict
from railrig.stand.rotation import rotation_loop, rotation_test
from railrig.stand.twist import GRAVITY

EXACT = 1e-10  # sums of a handful of products of the model's numbers: rounding ~1e-15


def _yaw_spring_vehicle(k_psi=2.5e5, c_psi=4e4, s=6.0, w=1.2, yc=0.75):
    bodies = [{"name": "carbody", "mass": 20e3, "inertia": [2e4, 4e5, 4e5],
               "position": [0.0, 0.0, 1.8]}]
    elements, inputs = [], []
    for n, xb in ((1, s), (2, -s)):
        bodies.append({"name": f"bogie_{n}", "mass": 2e3, "inertia": [1e3, 1.5e3, 2e3],
                       "position": [xb, 0.0, 0.6]})
        # the carbody on the bogie: a bushing stiff in z and y (carries load), soft in x
        elements.append({"name": f"pivot_{n}", "type": "bushing", "body_i": f"bogie_{n}",
                         "body_j": "carbody", "point": [xb, 0.0, 1.0],
                         "k": [0.0, 1e6, 2e6], "kr": [3e6, 3e6, 0.0]})
        elements.append({"name": f"yaw_{n}", "body_i": f"bogie_{n}", "point_i": [xb, 0.0, 1.0],
                         "body_j": "carbody", "axis": [0, 0, 1], "kr": k_psi, "cr": c_psi})
        elements.append({"name": f"anchor_{n}", "body_i": f"bogie_{n}",
                         "point_i": [xb, 0.0, 1.0], "body_j": "carbody",
                         "axis": [1, 0, 0], "k": 5e6})
        for a, xa in ((2 * n - 1, xb + w), (2 * n, xb - w)):
            bodies.append({"name": f"wheelset_{a}", "mass": 1.5e3, "inertia": [800, 100, 800],
                           "position": [xa, 0.0, 0.45]})
            elements.append({"name": f"primary_{a}", "type": "bushing", "body_i": f"wheelset_{a}",
                             "body_j": f"bogie_{n}", "point": [xa, 0.0, 0.45],
                             "k": [1e7, 5e6, 2e6], "kr": [4e6, 0.0, 2e6]})
            for side, sy in (("L", 1.0), ("R", -1.0)):
                name = f"rig_z_{a}{side}"
                inputs.append({"name": name, "type": "displacement", "direction": [0, 0, 1]})
                elements.append({"name": f"contact_{a}{side}", "type": "bushing",
                                 "body_i": f"wheelset_{a}", "body_j": name,
                                 "point": [xa, sy * yc, 0.0], "k": [5e8, 5e8, 1e9]})
    return model_from_dict({"format": "railrig/1", "name": "yaw spring", "bodies": bodies,
                            "elements": elements, "inputs": inputs})


def test_yaw_spring_closed_form():
    k_psi, c_psi, w = 2.5e5, 4e4, 1.2
    model = _yaw_spring_vehicle(k_psi, c_psi, w=w)
    psi, rate = 0.02, 0.01
    res = rotation_test(model, psi, rate)
    # pivot_1 has k[0] = 0 and kr[2] = 0, it is at the bogie centre: no yaw share;
    # anchor_1 acts along x through the bogie centre: no yaw share either
    assert res.stiffness == pytest.approx(k_psi, rel=EXACT)
    assert res.damping == pytest.approx(c_psi, rel=EXACT)
    assert res.moment == pytest.approx(k_psi * psi + c_psi * rate, rel=EXACT)
    assert res.wheelbase == pytest.approx(2 * w, rel=EXACT)
    # symmetric vehicle: each of the 8 wheels carries an eighth of the weight
    q0 = (20e3 + 2 * 2e3 + 4 * 1.5e3) * GRAVITY / 8
    # the static solve is exact to rounding of cond(K) ~ 1e10 (contacts 1e9 vs x 5e6...):
    # 1e-6 keeps a 1e3 margin over 1e-16 cond(K)
    assert res.static_load == pytest.approx(q0, rel=1e-6)
    assert res.x_factor == pytest.approx((k_psi * psi + c_psi * rate) / (2 * w * q0), rel=1e-6)
    assert set(res.group) == {"bogie_1", "wheelset_1", "wheelset_2"}
    assert rotation_test(model, psi, rate, limit=0.01).passed is False
    assert rotation_test(model, psi, rate, limit=1.0).passed is True


def test_coach_secondary_and_yaw_dampers():
    kx, yd, c = 160e3, 1.3, 300e3
    coach = railrig.load_model("coach", yaw_damper_c=c)
    res = rotation_test(coach, 0.01, 0.0, bogie="bogie_2")
    ys = 1.0  # secondary_semi_spacing of the Manchester coach
    assert res.stiffness == pytest.approx(2 * kx * ys**2, rel=EXACT)
    assert res.damping == pytest.approx(2 * c * yd**2, rel=EXACT)
    assert res.wheelbase == pytest.approx(2.56, rel=EXACT)


def test_loop_area_is_the_dissipated_energy():
    model = _yaw_spring_vehicle()
    res = rotation_test(model, 0.0)
    amp, f = 0.015, 0.2
    loop = rotation_loop(res, amp, f, n_points=721)
    psi, m = loop["angle"].values, loop["moment"].values
    # shoelace over the closed sample (first point = last): the polygon is the affine image
    # of a regular N-gon, whose area is the ellipse's times N sin(2π/N) / (2π), exactly
    area = 0.5 * abs(np.sum(psi[:-1] * m[1:] - psi[1:] * m[:-1]))
    expected = math.pi * amp**2 * 2 * math.pi * f * res.damping
    n = len(psi) - 1
    assert area == pytest.approx(expected * n * math.sin(2 * math.pi / n) / (2 * math.pi),
                                 rel=1e-9)  # a sum of 720 terms: rounding ~1e-13
    assert loop.attrs["dissipated_energy"] == pytest.approx(expected, rel=EXACT)
    # the extreme angle carries the stiffness part only
    assert m[0] == pytest.approx(res.stiffness * amp, rel=EXACT)


def test_bad_input():
    coach = railrig.load_model("coach")
    with pytest.raises(LabelError, match="bogie 'bogie_9' is not a body"):
        rotation_test(coach, 0.01, bogie="bogie_9")
    with pytest.raises(ModelError, match="no wheelsets on the wheel supports"):
        rotation_test(coach, 0.01, bogie="carbody")
    with pytest.raises(InputError, match="frequency and amplitude must be > 0"):
        rotation_loop(rotation_test(coach, 0.01), 0.01, 0.0)
