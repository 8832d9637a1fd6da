"""Model generators for the benchmark families (benchmark-only; not part of the library).

``random_bodies``
    ``n_bodies`` free rigid bodies (6 DOF each, masses 200–2 000 kg, inertias to match) at
    random positions in a 20 m × 4 m × 2 m box, each held to the ground by a soft six-axis
    bushing (so that there is no rigid-body mode), and coupled at random by ``n_elements``
    one-axis spring/damper elements between random points of random pairs of bodies (axis
    from one point to the other, stiffness 10⁵–10⁷ N/m, damping 10²–10⁴ N s/m).  A ``force``
    input acts on ``n_inputs`` random bodies along a random direction, an ``acceleration``
    output is read on ``n_outputs`` others.  The state matrix has no band structure: the
    numbering of the coupled bodies is random, and reverse Cuthill–McKee cannot make the
    band narrow.
``chain_model``
    The vertical chain ground–k–m1–k–m2–… of ``benchmarks/frequency.py``: a banded A.
"""

from __future__ import annotations

import numpy as np

import railrig


def random_bodies(n_bodies: int = 90, n_elements: int = 400, n_inputs: int = 4,
                  n_outputs: int = 6, rng: np.random.Generator | None = None, *,
                  damping_scale: float = 1.0, stiffness_exponents: tuple = (5.0, 7.0),
                  grounded: bool = True, mass_range: tuple = (200.0, 2000.0),
                  output_kinds: tuple = ("acceleration",)) -> railrig.Model:
    """A model of ``n_bodies`` rigid bodies coupled at random (see the module docstring);
    ``6 n_bodies`` DOFs, ``12 n_bodies`` states.

    The keywords give the variants of benchmarks/accuracy.py (their defaults give the
    benchmark family, the same random draws): every damping times ``damping_scale``; coupling
    stiffnesses ``10**uniform(*stiffness_exponents)`` N/m; ``grounded=False`` leaves out the
    ground bushings (a free-floating assembly: rigid-body modes, and mechanisms wherever the
    one-axis couplings do not hold a body in all six directions); masses uniform in
    ``mass_range`` kg; output ``k`` of kind ``output_kinds[k % len(output_kinds)]``."""
    rng = np.random.default_rng(16) if rng is None else rng
    pos = rng.uniform([0.0, -2.0, 0.0], [20.0, 2.0, 2.0], size=(n_bodies, 3))
    mass = rng.uniform(*mass_range, n_bodies)
    bodies, elements = [], []
    for b in range(n_bodies):
        radius = 0.5 + rng.random()          # inertia of a solid sphere-like body
        inertia = (0.4 * mass[b] * radius ** 2 * rng.uniform(0.7, 1.3, 3)).tolist()
        bodies.append({"name": f"b{b}", "mass": float(mass[b]), "inertia": inertia,
                       "position": pos[b].tolist()})
        if not grounded:
            continue
        elements.append({"name": f"g{b}", "type": "bushing", "body_i": "ground",
                         "body_j": f"b{b}", "point": pos[b].tolist(),
                         "k": (rng.uniform(1e4, 1e5, 3)).tolist(),
                         "kr": (rng.uniform(1e4, 1e5, 3)).tolist(),
                         "c": (damping_scale * rng.uniform(50.0, 500.0, 3)).tolist(),
                         "cr": (damping_scale * rng.uniform(50.0, 500.0, 3)).tolist()})
    for e in range(n_elements):
        i, j = rng.choice(n_bodies, size=2, replace=False)
        pi = pos[i] + rng.uniform(-0.5, 0.5, 3)
        pj = pos[j] + rng.uniform(-0.5, 0.5, 3)
        elements.append({"name": f"e{e}", "body_i": f"b{i}", "point_i": pi.tolist(),
                         "body_j": f"b{j}", "point_j": pj.tolist(),
                         "k": float(10.0 ** rng.uniform(*stiffness_exponents)),
                         "c": float(damping_scale * 10.0 ** rng.uniform(2.0, 4.0))})
    # distinct bodies for all channels when there are enough bodies
    share = n_inputs + n_outputs > n_bodies
    which = np.concatenate([rng.choice(n_bodies, size=n_inputs, replace=False),
                            rng.choice(n_bodies, size=n_outputs, replace=False)]) if share \
        else rng.choice(n_bodies, size=n_inputs + n_outputs, replace=False)
    inputs, outputs = [], []
    for k, b in enumerate(which[:n_inputs]):
        d = rng.standard_normal(3)
        inputs.append({"name": f"F{k}", "type": "force", "body": f"b{b}",
                       "point": pos[b].tolist(), "direction": (d / np.linalg.norm(d)).tolist()})
    for k, b in enumerate(which[n_inputs:]):
        d = rng.standard_normal(3)
        outputs.append({"name": f"a{k}", "type": output_kinds[k % len(output_kinds)],
                        "body": f"b{b}",
                        "point": pos[b].tolist(),
                        "direction": (d / np.linalg.norm(d)).tolist()})
    return railrig.model_from_dict({"format": "railrig/1", "name": f"random-{n_bodies}",
                                    "bodies": bodies, "elements": elements, "inputs": inputs,
                                    "outputs": outputs})


def chain_model(n_masses: int = 500) -> railrig.Model:
    """A vertical chain ground–k–m1–k–m2–…, masses and stiffnesses varied so that the modes
    are distinct; light viscous damping in every link; 4 force inputs, 6 displacement
    outputs; ``2 n_masses`` states."""
    bodies, elements = [], []
    rng = np.random.default_rng(7)
    for i in range(n_masses):
        z = float(i + 1)
        bodies.append({"name": f"m{i}", "mass": float(50.0 + 30.0 * rng.random()),
                       "inertia": [1.0, 1.0, 1.0], "position": [0.0, 0.0, z], "dofs": ["z"]})
        elements.append({"name": f"k{i}", "body_i": "ground" if i == 0 else f"m{i - 1}",
                         "point_i": [0.0, 0.0, z - 0.5], "body_j": f"m{i}", "axis": [0, 0, 1],
                         "k": float(1.0e6 * (1.0 + 0.5 * rng.random())),
                         "c": float(200.0 + 100.0 * rng.random())})
    in_at = [0, n_masses // 3, 2 * n_masses // 3, n_masses - 1]
    out_at = sorted({0, n_masses // 5, 2 * n_masses // 5, 3 * n_masses // 5,
                     4 * n_masses // 5, n_masses - 1})
    inputs = [{"name": f"F{i}", "type": "force", "body": f"m{i}", "point": [0, 0, i + 1.0],
               "direction": [0, 0, 1]} for i in sorted(set(in_at))]
    outputs = [{"name": f"z{i}", "type": "displacement", "body": f"m{i}",
                "point": [0, 0, i + 1.0], "direction": [0, 0, 1]} for i in out_at]
    return railrig.model_from_dict({"format": "railrig/1", "name": f"chain-{n_masses}",
                                    "bodies": bodies, "elements": elements, "inputs": inputs,
                                    "outputs": outputs})


# ------------------------------------------------------------------------------------ train
#: Coach data (a 24 m passenger coach in the spirit of the Manchester benchmark coach, with
#: a flexible carbody): masses kg, inertias kg m², stiffnesses N/m, N m/rad, N m², N.
COACH = {"length": 24.0, "mass": 32_000.0, "inertia": (56_800.0, 1.97e6, 1.96e6),
         "EI_vertical": 2.5e9, "EI_lateral": 1.0e10, "GJ": 1.5e9, "GA": 2.0e9,
         "damping_ratio": 0.02, "bogie_pitch": 17.0, "axle_base": 2.56,
         "frame_mass": 2_615.0, "frame_inertia": (1_722.0, 1_476.0, 3_067.0),
         "wheelset_mass": 1_813.0, "wheelset_inertia": (1_120.0, 112.0, 1_120.0),
         "primary_k": (3.0e7, 4.5e6, 1.2e6), "primary_kr": (2.0e6, 2.0e6, 2.0e6),
         "primary_c": (1.0e3, 1.0e3, 4.0e3), "secondary_k": (3.2e5, 3.2e5, 8.6e5),
         "secondary_kr": (1.7e6, 1.0e6, 1.0e6), "secondary_c": (3.0e4, 3.0e4, 4.0e4),
         "contact_k": (1.0e7, 1.0e7, 2.0e9), "contact_kr": (1.0e8, 1.0e6, 1.0e6),
         "contact_c": (2.0e4, 2.0e4, 1.0e5), "coupler_k": (1.0e7, 1.0e6, 1.0e6),
         "coupler_c": (5.0e4, 1.0e4, 1.0e4), "gap": 1.0}


def train_model(n_coaches: int = 10, n_segments: int = 162, rng=None) -> railrig.Model:
    """A train of ``n_coaches`` coaches with flexible carbodies, ``6 (n_segments + 6)`` DOFs a
    coach (``n_segments`` rigid finite elements of the carbody, two bogie frames, four
    wheelsets), no constraints (so that the equations stay sparse).

    Carbody: the rigid finite element method (Wittbrodt, Adamiec-Wójcik & Wojciech, Dynamics
    of Flexible Multibody Systems: Rigid Finite Element Method, Springer 2006, §2.1) with
    ``n_segments`` equal segments of length Δ = L/n joined at their common faces by six-axis
    spring–damper elements: bending ``E I/Δ``, torsion ``G J/Δ`` and, instead of a rigid joint,
    shear ``G A/Δ`` (a Timoshenko beam's shear flexibility; it keeps the matrices sparse — a
    joint would be eliminated through a dense null-space basis).  Mass and inertia are
    shared out per segment so that they add up to the rigid carbody's.  Damping is stiffness
    proportional (``c = 2 ζ k / ω₁`` with ω₁ the first bending frequency of the free–free
    Euler–Bernoulli beam).  Bogie frames and wheelsets are rigid; primary and secondary
    suspensions, the wheel–rail contact (a linear spring–damper to the ground) and couplers
    between neighbouring coaches are six-axis spring–dampers.

    Inputs: vertical forces at the four wheelsets of the leading coach (``F1`` … ``F4``).
    Outputs: vertical and lateral floor accelerations at the middle of the first, middle and
    last coaches (6 outputs)."""
    from railrig.library.rfe import euler_bernoulli_free_free

    c = COACH
    n_seg = int(n_segments)
    L = c["length"]
    dx = L / n_seg
    mu = c["mass"] / L
    w1 = 2 * np.pi * float(euler_bernoulli_free_free(c["EI_vertical"], mu, L, 1)[0])
    beta = 2 * c["damping_ratio"] / w1
    m_s = c["mass"] / n_seg
    Ix, Iy, Iz = c["inertia"]
    extra_y = Iy - c["mass"] * L ** 2 / 12
    extra_z = Iz - c["mass"] * L ** 2 / 12
    seg_inertia = [Ix / n_seg, m_s * dx ** 2 / 12 + extra_y / n_seg,
                   m_s * dx ** 2 / 12 + extra_z / n_seg]
    k_sde = [c["GA"] / dx, c["GA"] / dx, c["GA"] / dx]
    kr_sde = [c["GJ"] / dx, c["EI_vertical"] / dx, c["EI_lateral"] / dx]
    bodies, elements, inputs, outputs = [], [], [], []
    pitch = L + c["gap"]
    h_body, h_frame, h_ws = 1.8, 0.6, 0.46

    def bush(name, bi, bj, point, k, kr, cc, cr):
        elements.append({"name": name, "type": "bushing", "body_i": bi, "body_j": bj,
                         "point": [float(v) for v in point], "k": [float(v) for v in k],
                         "kr": [float(v) for v in kr], "c": [float(v) for v in cc],
                         "cr": [float(v) for v in cr]})

    for v in range(n_coaches):
        x0 = -v * pitch                       # coach centre; the train runs towards +x
        xs = x0 - L / 2 + dx * (np.arange(n_seg) + 0.5)
        seg = [f"c{v}_s{i}" for i in range(n_seg)]
        bogie_x = [x0 + c["bogie_pitch"] / 2, x0 - c["bogie_pitch"] / 2]
        # bodies in order along the coach, each bogie next to the segment above it
        above = [int(np.argmin(np.abs(xs - bx))) for bx in bogie_x]
        for i in range(n_seg):
            bodies.append({"name": seg[i], "mass": m_s, "inertia": seg_inertia,
                           "position": [float(xs[i]), 0.0, h_body]})
            for b, bx in enumerate(bogie_x):
                if above[b] != i:
                    continue
                frame = f"c{v}_b{b}"
                bodies.append({"name": frame, "mass": c["frame_mass"],
                               "inertia": list(c["frame_inertia"]),
                               "position": [float(bx), 0.0, h_frame]})
                for w, side in enumerate((+1, -1)):
                    ws = f"c{v}_b{b}_w{w}"
                    wx = bx + side * c["axle_base"] / 2
                    bodies.append({"name": ws, "mass": c["wheelset_mass"],
                                   "inertia": list(c["wheelset_inertia"]),
                                   "position": [float(wx), 0.0, h_ws]})
                    bush(f"{ws}_primary", frame, ws, [wx, 0.0, h_ws], c["primary_k"],
                         c["primary_kr"], c["primary_c"],
                         [0.05 * k for k in c["primary_kr"]])
                    bush(f"{ws}_contact", "ground", ws, [wx, 0.0, 0.0], c["contact_k"],
                         c["contact_kr"], c["contact_c"],
                         [1e-3 * k for k in c["contact_kr"]])
                    if v == 0:
                        inputs.append({"name": f"F{2 * b + w + 1}", "type": "force",
                                       "body": ws, "point": [float(wx), 0.0, h_ws],
                                       "direction": [0, 0, 1]})
                bush(f"{frame}_secondary", frame, seg[i], [bx, 0.0, 1.0],
                     c["secondary_k"], c["secondary_kr"], c["secondary_c"],
                     [0.05 * k for k in c["secondary_kr"]])
        for i in range(n_seg - 1):
            xf = xs[i] + dx / 2
            bush(f"c{v}_sde{i}", seg[i], seg[i + 1], [xf, 0.0, h_body], k_sde, kr_sde,
                 [beta * k for k in k_sde], [beta * k for k in kr_sde])
        if v > 0:   # coupler between the rear of coach v − 1 and the front of coach v
            xc = x0 + L / 2 + c["gap"] / 2
            bush(f"coupler{v}", f"c{v - 1}_s0", seg[-1], [xc, 0.0, 1.0], c["coupler_k"],
                 (1e5, 1e5, 1e5), c["coupler_c"], (1e3, 1e3, 1e3))
    for v in sorted({0, n_coaches // 2, n_coaches - 1}):
        mid = f"c{v}_s{n_seg // 2}"
        xm = -v * pitch - L / 2 + dx * (n_seg // 2 + 0.5)
        for d, vec in (("z", [0, 0, 1]), ("y", [0, 1, 0])):
            outputs.append({"name": f"a_c{v}_{d}", "type": "acceleration", "body": mid,
                            "point": [float(xm), 0.0, 1.2], "direction": vec})
    return railrig.model_from_dict({"format": "railrig/1",
                                    "name": f"train-{n_coaches}x{n_seg}",
                                    "bodies": bodies, "elements": elements,
                                    "inputs": inputs, "outputs": outputs})


# ----------------------------------------------------------------------------- references
def row_error(h, ref):
    """Largest error of ``h`` relative to each output's largest reference value."""
    scale = np.abs(ref).max(axis=(1, 2), keepdims=True)
    scale[scale == 0] = 1.0
    return float(np.max(np.abs(h - ref) / scale))


def dense(sys_, f, refine: bool = False):
    """H by one dense LU solve per frequency (the accuracy reference), (output, input, f);
    with ``refine`` one step of iterative refinement (a second solve with the residual)."""
    n = sys_.n_states
    out = np.empty((len(sys_.outputs), len(sys_.inputs), len(f)), dtype=complex)
    for k, fk in enumerate(f):
        s = 2j * np.pi * fk
        M = s * np.eye(n) - sys_.A
        X = np.linalg.solve(M, sys_.B)
        if refine:
            X = X + np.linalg.solve(M, sys_.B - M @ X)
        out[:, :, k] = sys_.C @ X + sys_.D + s * sys_.D1
    return out
