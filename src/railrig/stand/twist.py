r"""Twist test: wheel unloading of a vehicle standing on a twisted set of wheel supports.

The stationary test on safety against derailment on twisted track (EN 14363 stationary tests,
UIC 530-2 for wagons): the vehicle stands with every wheel on a vertical support of a twist
rig; the rig raises or lowers chosen supports to impose a twist, and the wheel loads are
measured.  The quantity judged is the wheel unloading ratio

.. math::  \frac{\Delta Q}{Q_0} = \frac{Q_0 - Q}{Q_0}

of the unloaded wheel (``Q_0`` the static wheel load on level supports, ``Q`` the load under
twist), against the published limit 0.6.

How a wheel stands on a support comes from the model
----------------------------------------------------
A support is a vertical *displacement input* of the model that the wheel's contact element
joins (the library's ideal stand, :func:`railrig.library.stands.stand_document` with
``hydraulic=0``, names them ``rig_z_{axle}{L|R}``; the contact bushing carries the Hertz
normal stiffness to it).  A library vehicle standing on rigid ground (its ``contact_*``
bushings joined to ``ground``) is re-seated on such supports first, by that same function:
nothing about the wheel–support stiffness is invented here.  A servo-hydraulic stand has no
static stiffness of its own (the pistons are held by the position loop, a dynamic state) and
is refused with a pointer to the ideal stand.

The static solve
----------------
With ``K`` the stiffness over the independent coordinates ``p`` (``q = N p`` removes the
joints exactly, :mod:`railrig.equations.assembly`) and ``P`` the stiffness part of the displacement
inputs, the equilibrium under gravity ``f_g`` (each body's weight ``−m g`` at its CoG along
``z``) and support displacements ``u`` is

.. math::  N^T K N\, p = N^T (f_g + P u).

Every wheel is an element joining a body to a support; its deflection
``d = e·(u_B − u_A)`` gives the force ``k d e`` on side A, so the vertical force the support
exerts on the vehicle is ``Q = ±k d e_z`` (+ when the support is side B).  The static load
``Q_0`` solves the gravity case with ``u = 0`` — the stiffness decides how a statically
indeterminate vehicle (four or more wheels) shares its weight — and the change ``δQ`` the
twist case without gravity (the model is linear, the two superpose).  The sum of the static
loads equals the weight when nothing else carries the vehicle (checked and reported).

Twist patterns
--------------
A twist ``g`` (‰) over a base ``B`` (m) is a change of cross-level ``c = z_L − z_R`` of
``g B / 1000`` between the two ends of the base.  The ends are groups of axles found from the
support positions: the base ``wheelbase`` (``2a⁺``) joins the first two axles (single axles),
``centres`` (``2a*``) joins the leading and trailing half of the axles (the bogies of a bogie
vehicle, the two axles of a two-axle wagon); a number matches the first pair of equal-size
runs of consecutive axles whose mean positions are that far apart (to 1 mm), the longest runs
first (bogies before single axles), counted from the front.  Patterns, with ``h = g B / 1000``:

- ``wheel``: the supports on one side (``side``, default left, ``y > 0``) of one end
  (``end``, default front) move by ``h`` — one wheel when the end is an axle, one bogie side
  when it is a bogie;
- ``diagonal``: that side of that end and the opposite side of the other end move by ``h/2``.

Both give the same twist; on a linear model they differ only by a rigid motion.

Torsional stiffness implied by the test
---------------------------------------
The twist angle between the ends is ``θ = g B / (1000 · 2b)`` with ``2b`` the lateral distance
of the supports, and the twist moment is the roll moment of the load changes at the front end,
``M = Σ_front δQ_s y_s`` (the rear end carries ``−M``).  ``c_t = M/θ`` (N m/rad) is the
torsional stiffness the standards ask to derive from the rig: over ``2a*`` that of the vehicle
body on its suspension, over ``2a⁺`` that of the bogie.

Closed form used in the tests: a rigid body on four wheel springs ``k_i`` at the corners of a
rectangle, one support raised by ``h``: the support displacement splits into the three
rigid-body patterns (bounce, roll, pitch), which the body follows without a change of force,
and the twist pattern (+1, −1, −1, +1) (FL, FR, RL, RR); the load changes are
``±h / Σ_i (1/k_i)``, i.e. ``±k h / 4`` for equal springs, whatever the rectangle.

Linear scope: friction in the suspension (the hysteresis between the loading and unloading
branches a real twist test measures), wheel lift-off (``Q < 0``, flagged), and the
measurement tolerances of the real test are outside the model.
"""

from __future__ import annotations

import fnmatch
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import xarray as xr

from ..equations.assembly import Matrices, assemble
from ..errors import AnalysisError, InputError, LabelError, ModelError
from ..model import Model

__all__ = [
    "GRAVITY",
    "DEFAULT_LIMIT",
    "PATTERNS",
    "Support",
    "Supports",
    "TwistResult",
    "stand_supports",
    "static_wheel_loads",
    "twist_bases",
    "twist_test",
    "twist_sensitivity",
    "default_parameter_groups",
]

GRAVITY = 9.81
"""m/s², standard gravity as in the library's vehicle builders."""

DEFAULT_LIMIT = 0.6
"""Limit of the wheel unloading ratio ΔQ/Q₀ published for the twist test (EN 14363,
UIC 530-2)."""

PATTERNS = ("wheel", "diagonal")

_SAME_AXLE_TOL = 1e-6  # m: supports of one axle share x to the model's input precision
_MECHANISM_RTOL = 1e-10  # stiffness eigenvalues below this fraction of the largest: mechanisms
#   (the largest is a Hertz contact ~1e9-1e10 N/m; the softest genuine suspension stiffness of
#   a vehicle is > 1e3 N/m, i.e. > 1e-7 of it, far above the rounding level ~1e-16 cond)
_MECHANISM_LOAD_RTOL = 1e-8  # a mechanism is "not loaded" when the load's share on it is
#   at rounding level of the load assembly (~1e-16) with a wide margin
_TIE_RTOL = 1e-9  # ratios equal to this fraction are the same wheel load (rounding ~1e-15)
_BASE_TOL = 1e-3       # m: a base given as a number matches axle-group distances to 1 mm


@dataclass(frozen=True)
class Support:
    """One wheel support of the rig: a vertical displacement input of the model."""

    wheel: str          # label, e.g. "1L" (from the contact element) or the input name
    input: str          # the displacement input, m
    x: float            # m, mean position of the wheel contact point(s)
    y: float
    elements: tuple[tuple[str, float, int], ...]  # (one-axis component, e_z, sign)


@dataclass(frozen=True)
class Supports:
    """The model on its wheel supports, its assembled matrices and the supports in
    front-to-rear order (left wheel first on each axle)."""

    model: Model
    matrices: Matrices
    supports: tuple[Support, ...]
    axles: tuple[tuple[int, ...], ...]   # indices into supports, front axle first
    converted: bool                      # the vehicle was re-seated from rigid ground

    @property
    def wheels(self) -> tuple[str, ...]:
        return tuple(s.wheel for s in self.supports)

    def axle_x(self) -> np.ndarray:
        return np.array([np.mean([self.supports[i].x for i in ax]) for ax in self.axles])


def _on_supports(model: Model) -> tuple[Model, bool]:
    if model.extensions and model.extensions.get("actuators"):
        raise ModelError(
            f"model '{model.name}' stands on servo-hydraulic actuators, which have no static "
            "stiffness of their own; run the stationary tests on the ideal stand (library "
            "stand models with --set hydraulic=0) or on the vehicle itself")
    grounded = [e for e in model.elements
                if e.name.startswith("contact_") and getattr(e, "body_j", None) == "ground"]
    if not grounded:
        return model, False
    from ..library.stands import STAND, stand_document
    from ..model.modelfile import model_from_dict

    doc = stand_document(model.to_dict(), {**STAND, "hydraulic": 0.0, "exciters_per_axle": 0.0,
                                            "lateral_exciters": 0.0})
    return model_from_dict(doc, model.source or model.name), True


def stand_supports(model: Model, supports: Sequence[str] | None = None) -> Supports:
    """The wheel supports of ``model`` (see the module docstring).

    Parameters
    ----------
    model : Model
        A vehicle on rigid ground (``contact_*`` bushings to ``ground``; re-seated on ideal
        supports) or a model whose wheels stand on vertical displacement inputs.
    supports : list of str, optional
        The displacement inputs that are wheel supports; default every input of type
        ``displacement`` along ``z`` that an element joins.

    Raises
    ------
    ModelError
        A hydraulic stand, no supports, or a support carrying more than one wheel.
    """
    model, converted = _on_supports(model)
    m = assemble(model)
    vertical = [i.name for i in model.inputs if i.type == "displacement"
                and np.allclose(i.direction, (0.0, 0.0, 1.0))]
    if supports is None:
        names = vertical
    else:
        names = list(supports)
        bad = [s for s in names if s not in vertical]
        if bad:
            raise LabelError(f"supports {', '.join(map(repr, bad))} are not vertical "
                             f"displacement inputs of model '{model.name}'; expected some of "
                             + ", ".join(map(repr, vertical)))
    found: list[Support] = []
    for name in names:
        comps, xs, ys, wheels = [], [], [], []
        for el in model.elements:
            if name not in (el.body_i, el.body_j):
                continue
            sign = 1 if el.body_j == name else -1
            for c in el.components():
                comps.append((c.name, float(c.axis[2]), sign))
                point = c.point_i if sign == 1 else c.point_j
                xs.append(point[0])
                ys.append(point[1])
            wheels.append(el.name[len("contact_"):] if el.name.startswith("contact_")
                          else name)
        if not comps:
            continue
        if len(set(wheels)) > 1:
            raise ModelError(f"support '{name}' of model '{model.name}' carries "
                             f"{len(set(wheels))} wheels ({', '.join(sorted(set(wheels)))}); "
                             "the twist test needs one support per wheel (library stands: "
                             "exciters_per_axle=0)")
        found.append(Support(wheels[0], name, float(np.mean(xs)), float(np.mean(ys)),
                             tuple(comps)))
    if len(found) < 3:
        raise ModelError(f"model '{model.name}' has {len(found)} wheel support(s); the twist "
                         "test needs the wheels on vertical displacement inputs (or contact_* "
                         "bushings on ground)")
    order = sorted(range(len(found)), key=lambda k: (-round(found[k].x / _SAME_AXLE_TOL),
                                                     -found[k].y))
    found = [found[k] for k in order]
    axles: list[list[int]] = []
    for k, s in enumerate(found):
        if axles and abs(found[axles[-1][0]].x - s.x) <= _SAME_AXLE_TOL:
            axles[-1].append(k)
        else:
            axles.append([k])
    return Supports(model, m, tuple(found), tuple(tuple(a) for a in axles), converted)


def _gravity(m: Matrices) -> np.ndarray:
    f = np.zeros(m.n_dofs)
    for b, body in enumerate(m.model.bodies):
        col = m.index.columns(b)[2]
        if col < 0:
            raise ModelError(f"body '{body.name}' of model '{m.model.name}' has no vertical "
                             "freedom z: its weight would go to ground, not to the wheel "
                             "supports")
        f[col] = -body.mass * GRAVITY
    return f


def _static_solve(sup: Supports, force: np.ndarray, u: np.ndarray, *,
                  displacement: bool = False):
    """The wheel loads (N, up on the vehicle) for DOF forces ``force`` and inputs ``u`` (and
    the static displacement ``q`` over the free DOFs with ``displacement=True``)."""
    m = sup.matrices
    red = m.reduced
    rhs = red.null_space.T @ force + red.input_matrix @ u
    K = 0.5 * (red.stiffness + red.stiffness.T)
    w, V = np.linalg.eigh(K)
    scale = max(float(np.max(np.abs(w))), 1.0)
    free = np.abs(w) <= _MECHANISM_RTOL * scale
    if np.any(w < -_MECHANISM_RTOL * scale):
        raise AnalysisError(f"model '{m.model.name}': the stiffness is not positive "
                            f"semidefinite (eigenvalue {w.min():.3g}); no static solution")
    load = V.T @ rhs
    if np.any(free) and np.max(np.abs(load[free])) > _MECHANISM_LOAD_RTOL * np.linalg.norm(rhs):
        k = int(np.flatnonzero(free)[np.argmax(np.abs(load[free]))])
        q = red.null_space @ V[:, k]
        dof = m.dofs[int(np.argmax(np.abs(q)))]
        raise AnalysisError(
            f"model '{m.model.name}' is not statically supported on its wheel supports: a "
            f"mechanism (stiffness eigenvalue {w[k]:.3g}, mostly in '{dof}') is loaded")
    # rigid or rolling motions the loads do not excite (e.g. the vehicle rolling along x on
    # its wheels) are left out: the static solution is then the one without them
    keep = ~free
    p = V[:, keep] @ (load[keep] / w[keep])
    q = red.null_space @ p
    return (_loads(sup, q, u), q) if displacement else _loads(sup, q, u)


def _loads(sup: Supports, q: np.ndarray, u: np.ndarray) -> np.ndarray:
    m = sup.matrices
    d = m.deflection @ q + m.deflection_input @ u   # (translation, twist) per component
    kk = m.element_stiffness
    loads = np.zeros(len(sup.supports))
    for k, s in enumerate(sup.supports):
        for comp, ez, sign in s.elements:
            row = 2 * m.element_names.index(comp)
            loads[k] += sign * kk[row] * d[row] * ez
    return loads


def static_wheel_loads(model: Model | Supports) -> xr.DataArray:
    """Static wheel loads ``Q_0`` (N) under gravity on level supports.

    The vehicle's weight is shared through its stiffness: for four or more wheels the
    shares are those of the statically indeterminate linear structure, not an assumed equal
    split.  ``attrs`` carry the total weight and the sum of the loads (N).
    """
    sup = model if isinstance(model, Supports) else stand_supports(model)
    m = sup.matrices
    q0 = _static_solve(sup, _gravity(m), np.zeros(len(m.inputs)))
    weight = GRAVITY * sum(b.mass for b in m.model.bodies)
    return xr.DataArray(q0, dims=("wheel",), coords=_wheel_coords(sup), name="static_load",
                        attrs={"units": "N", "weight": weight, "sum_of_loads": float(q0.sum())})


def _wheel_coords(sup: Supports) -> dict[str, Any]:
    return {"wheel": list(sup.wheels),
            "support": ("wheel", [s.input for s in sup.supports]),
            "x": ("wheel", [s.x for s in sup.supports], {"units": "m"}),
            "y": ("wheel", [s.y for s in sup.supports], {"units": "m"})}


def twist_bases(model: Model | Supports) -> dict[str, float]:
    """The bases the model offers by name: ``wheelbase`` (2a⁺, first two axles) and
    ``centres`` (2a*, leading against trailing half of the axles), m."""
    sup = model if isinstance(model, Supports) else stand_supports(model)
    xa = sup.axle_x()
    n = len(xa)
    out = {}
    if n >= 2:
        out["wheelbase"] = float(xa[0] - xa[1])
        r = n // 2
        out["centres"] = float(xa[:r].mean() - xa[n - r:].mean())
    return out


def _ends(sup: Supports, base: float | str) -> tuple[tuple[int, ...], tuple[int, ...], float]:
    """Axle indices of the front and rear end of the base, and its length (m)."""
    xa = sup.axle_x()
    n = len(xa)
    if n < 2:
        raise ModelError(f"model '{sup.model.name}' has a single axle: no base to twist over")
    if base == "wheelbase":
        return (0,), (1,), float(xa[0] - xa[1])
    if base == "centres":
        r = n // 2
        front, rear = tuple(range(r)), tuple(range(n - r, n))
        return front, rear, float(xa[list(front)].mean() - xa[list(rear)].mean())
    if isinstance(base, str):
        try:
            base = float(base)
        except ValueError:
            raise InputError(f"base '{base}': expected a length in m, 'wheelbase' or "
                             "'centres'") from None
    if not base > 0:
        raise InputError(f"base must be > 0 m (got {base})")
    seen = []
    for r in range(n // 2, 0, -1):  # bogie groups before single axles
        front = tuple(range(r))
        for j in range(r, n - r + 1):
            rear = tuple(range(j, j + r))
            d = float(xa[list(front)].mean() - xa[list(rear)].mean())
            seen.append(f"{d:.4g} (axles {_axles_label(front)} to {_axles_label(rear)})")
            if abs(d - base) <= _BASE_TOL:
                return front, rear, d
    raise ModelError(f"base {base:g} m matches no pair of axle groups of model "
                     f"'{sup.model.name}' (to 1 mm); available: " + ", ".join(seen))


def _axles_label(axles: Sequence[int]) -> str:
    return "+".join(str(a + 1) for a in axles)


def _side_of(sup: Supports, k: int) -> str:
    return "L" if sup.supports[k].y > 0 else "R"


def _pattern(sup: Supports, front, rear, h: float, pattern: str, side: str, end: str):
    if pattern not in PATTERNS:
        raise InputError(f"twist pattern '{pattern}': expected one of {', '.join(PATTERNS)}")
    if side not in ("L", "R"):
        raise InputError(f"side '{side}': expected 'L' (left, y > 0) or 'R'")
    if end not in ("front", "rear"):
        raise InputError(f"end '{end}': expected 'front' or 'rear'")
    u_s = np.zeros(len(sup.supports))
    near, far = (front, rear) if end == "front" else (rear, front)
    other = "R" if side == "L" else "L"
    moves = [(near, side, h)] if pattern == "wheel" else [(near, side, h / 2),
                                                          (far, other, h / 2)]
    for axles, s, d in moves:
        for a in axles:
            for k in sup.axles[a]:
                if _side_of(sup, k) == s:
                    u_s[k] += d
    return u_s


def _cross_level(sup: Supports, axles, u_s: np.ndarray) -> float:
    """Mean cross-level z_L − z_R (m) of the supports of ``axles``."""
    levels = []
    for a in axles:
        zl = [u_s[k] for k in sup.axles[a] if _side_of(sup, k) == "L"]
        zr = [u_s[k] for k in sup.axles[a] if _side_of(sup, k) == "R"]
        levels.append(np.mean(zl) - np.mean(zr))
    return float(np.mean(levels))


def _input_vector(sup: Supports, u_s: np.ndarray) -> np.ndarray:
    u = np.zeros(len(sup.matrices.inputs))
    for k, s in enumerate(sup.supports):
        u[sup.matrices.inputs.index(s.input)] = u_s[k]
    return u


@dataclass(frozen=True)
class TwistResult:
    """Wheel loads of a twist test.

    ``data`` (dims ``("wheel",)``): ``static_load`` Q₀, ``load`` Q, ``load_change`` δQ = Q − Q₀,
    ``unloading`` ΔQ = Q₀ − Q (N), ``unloading_ratio`` ΔQ/Q₀ (1), ``support_displacement`` (m);
    coordinates ``support``, ``x``, ``y`` (m).  Scalars: ``twist`` (‰), ``base`` (m),
    ``twist_angle`` θ (rad), ``twist_moment`` M (N m), ``torsional_stiffness`` M/θ (N m/rad)
    and, for a segmented (flexible) carbody, ``carbody_torsional_stiffness`` M/Δφ with Δφ the
    carbody's own twist between the segments carrying the two ends (N m/rad).
    """

    data: xr.Dataset
    model_name: str
    pattern: str
    twist: float
    base: float
    base_name: str
    ends: tuple[tuple[str, ...], tuple[str, ...]]
    limit: float
    twist_angle: float
    twist_moment: float
    torsional_stiffness: float
    structure: str
    converted: bool
    carbody_torsional_stiffness: float | None = None
    notes: tuple[str, ...] = field(default=())

    @property
    def worst_wheel(self) -> str:
        """The wheel with the largest unloading ratio."""
        r = self.data["unloading_ratio"].values
        # ties (symmetric vehicles) go to the first wheel in front-to-rear order, whatever
        # the last bits of rounding say
        top = float(np.max(r))
        k = int(np.flatnonzero(r >= top - _TIE_RTOL * max(abs(top), 1e-300))[0])
        return str(self.data["wheel"].values[k])

    @property
    def worst_ratio(self) -> float:
        return float(self.data["unloading_ratio"].max())

    @property
    def passed(self) -> bool:
        """ΔQ/Q₀ ≤ limit on every wheel."""
        return self.worst_ratio <= self.limit

    @property
    def lifted(self) -> tuple[str, ...]:
        """Wheels whose load would be negative (lift-off: outside the linear model)."""
        q = self.data["load"]
        return tuple(str(w) for w, v in zip(q["wheel"].values, q.values, strict=True) if v < 0)

    def to_dict(self) -> dict[str, Any]:
        d = self.data
        wheels = []
        for k, w in enumerate(d["wheel"].values):
            wheels.append({"wheel": str(w), "support": str(d["support"].values[k]),
                           "x": float(d["x"].values[k]), "y": float(d["y"].values[k]),
                           "support_displacement": float(d["support_displacement"].values[k]),
                           "static_load": float(d["static_load"].values[k]),
                           "load": float(d["load"].values[k]),
                           "unloading": float(d["unloading"].values[k]),
                           "unloading_ratio": float(d["unloading_ratio"].values[k])})
        return {"test": "twist", "model": self.model_name, "pattern": self.pattern,
                "twist": self.twist, "base": self.base, "base_name": self.base_name,
                "ends": {"front": list(self.ends[0]), "rear": list(self.ends[1])},
                "limit": self.limit, "worst_wheel": self.worst_wheel,
                "worst_ratio": self.worst_ratio, "passed": self.passed,
                "lifted_wheels": list(self.lifted),
                "twist_angle": self.twist_angle, "twist_moment": self.twist_moment,
                "torsional_stiffness": self.torsional_stiffness, "structure": self.structure,
                "carbody_torsional_stiffness": self.carbody_torsional_stiffness,
                "units": {"twist": "1e-3 (per mille)", "base": "m", "x": "m", "y": "m",
                          "support_displacement": "m", "static_load": "N", "load": "N",
                          "unloading": "N", "unloading_ratio": "1", "limit": "1",
                          "twist_angle": "rad", "twist_moment": "N m",
                          "torsional_stiffness": "N m/rad",
                          "carbody_torsional_stiffness": "N m/rad"},
                "wheels": wheels, "notes": list(self.notes)}

    def table(self) -> str:
        """A plain-text table of the wheels and the verdict."""
        d = self.data
        lines = [f"twist test of '{self.model_name}': g = {self.twist:g} per mille over "
                 f"{self.base_name} {self.base:.4g} m, pattern '{self.pattern}'",
                 "", f"{'wheel':>6} {'x [m]':>8} {'y [m]':>7} {'lift [mm]':>10} "
                 f"{'Q0 [kN]':>9} {'Q [kN]':>9} {'dQ/Q0':>8}", "-" * 63]
        for k, w in enumerate(d["wheel"].values):
            flag = "  <- worst" if str(w) == self.worst_wheel else ""
            lines.append(f"{str(w):>6} {d['x'].values[k]:8.3f} {d['y'].values[k]:7.3f} "
                         f"{1e3 * d['support_displacement'].values[k]:10.2f} "
                         f"{1e-3 * d['static_load'].values[k]:9.2f} "
                         f"{1e-3 * d['load'].values[k]:9.2f} "
                         f"{d['unloading_ratio'].values[k]:8.4f}{flag}")
        verdict = "passed" if self.passed else "FAILED"
        lines += ["", f"worst wheel {self.worst_wheel}: dQ/Q0 = {self.worst_ratio:.4f} "
                  f"(limit {self.limit:g}): {verdict}",
                  f"twist angle {self.twist_angle:.4e} rad, twist moment "
                  f"{1e-3 * self.twist_moment:.3f} kN m, torsional stiffness of the "
                  f"{self.structure} {self.torsional_stiffness:.4e} N m/rad"]
        if self.carbody_torsional_stiffness is not None:
            lines.append(f"flexible carbody alone (its twist between the ends): "
                         f"{self.carbody_torsional_stiffness:.4e} N m/rad")
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)


def twist_test(model: Model | Supports, twist: float, base: float | str = "wheelbase", *,
               pattern: str = "wheel", side: str = "L", end: str = "front",
               limit: float = DEFAULT_LIMIT) -> TwistResult:
    """Wheel loads of a vehicle on a twist rig (see the module docstring).

    Parameters
    ----------
    model : Model or Supports
        The vehicle (on ground or on an ideal stand) or its :func:`stand_supports`.
    twist : float
        g, ‰ (mm of cross-level per m of base); negative lowers instead of raising.
    base : float or {"wheelbase", "centres"}
        B, m, or the model's bogie wheelbase 2a⁺ / bogie-centre distance 2a*.
    pattern : {"wheel", "diagonal"}
    side : {"L", "R"}
        Side moved at ``end`` (left: ``y > 0``).
    end : {"front", "rear"}
    limit : float
        Limit of ΔQ/Q₀ (default 0.6).

    Returns
    -------
    TwistResult
    """
    sup = model if isinstance(model, Supports) else stand_supports(model)
    if not math.isfinite(twist):
        raise InputError(f"twist must be a finite number in per mille (got {twist})")
    if not limit > 0:
        raise InputError(f"limit must be > 0 (got {limit})")
    base_name = base if isinstance(base, str) and base in ("wheelbase", "centres") else "base"
    front, rear, length = _ends(sup, base)
    h = twist * 1e-3 * length
    u_s = _pattern(sup, front, rear, h, pattern, side, end)
    m = sup.matrices
    q0 = static_wheel_loads(sup)
    dq, q_twist = _static_solve(sup, np.zeros(m.n_dofs), _input_vector(sup, u_s),
                                displacement=True)
    ys = np.array([s.y for s in sup.supports])
    front_wheels = [k for a in front for k in sup.axles[a]]
    left = [ys[k] for k in front_wheels if ys[k] > 0]
    right = [ys[k] for k in front_wheels if ys[k] < 0]
    if not left or not right:
        raise ModelError(f"the front end of the base (axles {_axles_label(front)}) needs wheels "
                         "on both sides")
    spacing = float(np.mean(left) - np.mean(right))
    angle = (_cross_level(sup, front, u_s) - _cross_level(sup, rear, u_s)) / spacing
    moment = float(sum(dq[k] * ys[k] for k in front_wheels))
    stiffness = moment / angle if angle != 0 else float("nan")
    body_stiffness = _carbody_stiffness(sup, q_twist, moment, front, rear)
    Q0 = q0.values
    notes = []
    if sup.converted:
        notes.append("wheels re-seated from rigid ground on ideal vertical supports through "
                     "their contact stiffness")
    if abs(q0.attrs["sum_of_loads"] - q0.attrs["weight"]) > 1e-6 * q0.attrs["weight"]:
        notes.append(f"the supports carry {q0.attrs['sum_of_loads']:.6g} N of the weight "
                     f"{q0.attrs['weight']:.6g} N: other connections to ground carry the rest")
    if np.any(Q0 <= 0):
        raise AnalysisError("a static wheel load is not positive: the vehicle does not stand "
                            "on all its wheels")
    Q = Q0 + dq
    if np.any(Q < 0):
        notes.append("a wheel load is negative under this twist: the wheel would lift off, "
                     "which the linear model does not follow")
    # over two neighbouring single axles of a vehicle with more than two: a bogie's twist
    bogie = len(sup.axles) > 2 and len(front) == 1 and tuple(rear) == (front[0] + 1,)
    structure = "bogie" if bogie else "vehicle body on its suspension"
    data = xr.Dataset(
        {"static_load": ("wheel", Q0, {"units": "N"}),
         "load": ("wheel", Q, {"units": "N"}),
         "load_change": ("wheel", dq, {"units": "N"}),
         "unloading": ("wheel", -dq, {"units": "N"}),
         "unloading_ratio": ("wheel", -dq / Q0, {"units": "1"}),
         "support_displacement": ("wheel", u_s, {"units": "m"})},
        coords=_wheel_coords(sup),
        attrs={"twist": twist, "twist_units": "1e-3", "base": length, "base_units": "m",
               "pattern": pattern, "limit": limit})
    names = sup.wheels
    return TwistResult(
        data=data, model_name=sup.model.name, pattern=pattern, twist=float(twist),
        base=length, base_name=base_name,
        ends=(tuple(names[k] for a in front for k in sup.axles[a]),
              tuple(names[k] for a in rear for k in sup.axles[a])),
        limit=float(limit), twist_angle=angle, twist_moment=moment,
        torsional_stiffness=stiffness, structure=structure, converted=sup.converted,
        carbody_torsional_stiffness=body_stiffness,
        notes=tuple(notes))


def _carbody_stiffness(sup: Supports, q: np.ndarray, moment: float, front, rear
                       ) -> float | None:
    """Torsional stiffness of a flexible carbody (``metadata.structures.carbody`` segments):
    the torsion moment inside it over its own twist Δφ, the roll difference of the segments
    that carry the two ends (where the suspension joins them, nearest to each end); None for
    a model without a segmented carbody."""
    structures = dict(sup.model.metadata or {}).get("structures") or {}
    segments = list(structures.get("carbody") or [])
    if len(segments) < 2:
        return None
    seg = set(segments)
    bodies = {b.name for b in sup.model.bodies}
    attach: list[tuple[str, float]] = []
    for el in sup.model.elements:
        sides = (el.body_i, el.body_j)
        inner = [s for s in sides if s in seg]
        outer = [s for s in sides if s not in seg and s in bodies]
        if len(inner) == 1 and outer:
            if hasattr(el, "point"):  # a bushing: one point
                point = el.point
            else:
                point = el.point_i if el.body_i in seg else el.point_j
            attach.append((inner[0], float(point[0])))
    if not attach:
        return None
    xa = sup.axle_x()
    ends = [float(np.mean(xa[list(front)])), float(np.mean(xa[list(rear)]))]
    chosen = [min(attach, key=lambda a, x=x: abs(a[1] - x))[0] for x in ends]
    m = sup.matrices
    rolls = []
    for name in chosen:
        col = m.index.columns(m.index.body(name))[3]
        rolls.append(float(q[col]) if col >= 0 else 0.0)
    twist = rolls[0] - rolls[1]
    if chosen[0] == chosen[1] or twist == 0.0:
        return None
    # the torsion moment inside the carbody: the x-moment of the elements joining the first
    # segment after the rear one to it (uniform between the load entries)
    k_f, k_r = segments.index(chosen[0]), segments.index(chosen[1])
    a, b = (segments[k_r], segments[k_r + 1]) if k_r < k_f else (segments[k_r - 1],
                                                                  segments[k_r])
    d = m.deflection @ q
    inner = 0.0
    for el in sup.model.elements:
        if {el.body_i, el.body_j} != {a, b}:
            continue
        sign = 1.0 if el.body_j == b else -1.0  # moment on the front-side segment b
        for c in el.components():
            row = 2 * m.element_names.index(c.name) + 1
            # generalised moment on side j is −k_r (twist) e: the rear part holds the front
            # part with −inner, which turns it by the (front − rear) twist
            inner += sign * m.element_stiffness[row] * d[row] * c.axis[0]
    del moment
    return inner / twist if inner != 0.0 else None


_TAG_RE = re.compile(r"_\d+[LR]?$|_[LR]$")


def default_parameter_groups(model: Model) -> dict[str, list[str]]:
    """Groups of stiffness parameters for twist sensitivities, by element family.

    Elements named ``family_{axle}{side}`` (``secondary_1L``, ``primary_3R``) form the
    family ``family``; each non-zero stiffness component of the family is one group
    (``elements.primary_*.k[2]``): a design change of all its springs together.  Support
    contacts (``contact_*``) are included (the rig's own stiffness enters through them).
    """
    groups: dict[str, list[str]] = {}
    for path, value in model.parameters(("elements",)).items():
        _, name, fname = path.split(".", 2)
        if not (fname.startswith("k") and value != 0.0):
            continue
        family = _TAG_RE.sub("", name)
        pattern = f"elements.{family}{'_*' if family != name else ''}.{fname}"
        groups.setdefault(pattern, []).append(path)
    return groups


def twist_sensitivity(model: Model, twist: float, base: float | str = "wheelbase", *,
                      parameters: Mapping[str, Sequence[str]] | Sequence[str] | None = None,
                      step: float = 1e-3, **kw: Any) -> xr.Dataset:
    r"""Sensitivity of the wheel unloading ratios to groups of model parameters.

    For each group (parameter paths scaled together by ``1 ± step``) the central difference

    .. math:: S = \frac{\partial (\Delta Q/Q_0)}{\partial \ln p}
              \approx \frac{r(p(1+h)) - r(p(1-h))}{2h}

    with truncation error O(h²) (h = ``step``, default 1e-3: relative error ~1e-6 of S,
    while rounding of the static solve stays ~1e-16 cond(K)/h).  Also ``elasticity``
    ``S / r`` (relative change of the ratio per relative change of the parameter).

    Parameters
    ----------
    parameters : dict or list, optional
        ``{label: [paths]}``, or a list of paths / glob patterns over
        :meth:`Model.parameters` (``elements.secondary_*.k[2]``); default
        :func:`default_parameter_groups`.
    step : float
        Relative step h.
    **kw
        ``pattern``, ``side``, ``end``, ``limit`` as in :func:`twist_test`.

    Returns
    -------
    xarray.Dataset
        ``ratio_sensitivity`` (dims ``("parameter", "wheel")``), ``worst_sensitivity`` and
        ``worst_elasticity`` (dim ``parameter``) for the nominal worst wheel; ``value`` of
        each group's first parameter.
    """
    if not 0 < step < 0.5:
        raise InputError(f"step must be a relative step in (0, 0.5) (got {step})")
    nominal = twist_test(model, twist, base, **kw)
    groups = _expand_groups(model, parameters)
    wheels = list(nominal.data["wheel"].values)
    worst = wheels.index(nominal.worst_wheel)
    sens = np.zeros((len(groups), len(wheels)))
    values = []
    for g, paths in enumerate(groups.values()):
        values.append(model.get_parameter(paths[0]))
        r = []
        for factor in (1 + step, 1 - step):
            changed = model.with_parameters({p: model.get_parameter(p) * factor for p in paths})
            res = twist_test(changed, twist, base, **kw)
            r.append(res.data["unloading_ratio"].values)
        sens[g] = (r[0] - r[1]) / (2 * step)
    ratio = nominal.data["unloading_ratio"].values
    with np.errstate(divide="ignore", invalid="ignore"):
        elasticity = sens[:, worst] / ratio[worst]
    return xr.Dataset(
        {"ratio_sensitivity": (("parameter", "wheel"), sens, {"units": "1"}),
         "worst_sensitivity": ("parameter", sens[:, worst], {"units": "1"}),
         "worst_elasticity": ("parameter", elasticity, {"units": "1"}),
         "value": ("parameter", np.array(values)),
         "members": ("parameter", [len(p) for p in groups.values()])},
        coords={"parameter": list(groups), "wheel": wheels},
        attrs={"worst_wheel": nominal.worst_wheel, "worst_ratio": nominal.worst_ratio,
               "step": step, "twist": twist, "base": nominal.base,
               "definition": "d(dQ/Q0)/d(ln p), central difference"})


def _expand_groups(model: Model, parameters) -> dict[str, list[str]]:
    if parameters is None:
        return default_parameter_groups(model)
    if isinstance(parameters, Mapping):
        out = {str(k): list(v) for k, v in parameters.items()}
        for paths in out.values():
            for p in paths:
                model.get_parameter(p)
        return out
    available = list(model.parameters())
    out = {}
    for item in parameters:
        if any(ch in item for ch in "*?["):
            # a glob over paths; '[' of an index is literal: escape it for fnmatch
            pattern = item.replace("[", "[[]")
            hits = [p for p in available if fnmatch.fnmatchcase(p, pattern)]
            if not hits:
                raise LabelError(f"parameter pattern '{item}' matches no parameter of model "
                                 f"'{model.name}'")
            out[item] = hits
        else:
            model.get_parameter(item)
            out[item] = [item]
    return out
