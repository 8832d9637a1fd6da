r"""Bogie rotational resistance: yaw moment against angle and rate, the X-factor.

The stationary test (EN 14363 stationary tests, "bogie rotational resistance"): the carbody is
held, the bogie stands with its wheels on a turntable of the rig, and the turntable turns the
bogie about the vertical axis through the bogie centre.  The yaw moment ``M_z`` is measured
against the angle ``ψ`` and the angular rate ``ψ'``; the judged quantity is

.. math::  X = \frac{M_z}{2a^+ \, Q_0}

(``2a⁺`` the bogie wheelbase, ``Q₀`` the mean static wheel load of the bogie), compared with
a limit of the acceptance rules (a user input here: no default is published with a source
railrig can cite).

The moment from the model's elements
------------------------------------
The turntable carries the bogie frame and its wheelsets (the *turned group*: the bogie and
every body joined to it that stands on a wheel support) as one rigid body turned by ``ψ``
about the vertical axis through the bogie centre ``c``: each body of the group gets
``rz = ψ`` and its CoG moves by ``ψ e_z × (r_G − c)``; everything else is held.  The elements
that join the group to the rest (secondary springs, yaw dampers, anti-roll bars, traction
links) deflect by ``d = L q`` (:mod:`railrig.equations.assembly`'s deflection operator, translation
and
twist rows); the wheel contacts turn with the table and do not deflect.  The moment the
table must apply is the generalised force of the group's yaw,

.. math::  M_z = T^T L_s^T (K_e L_s T)\,ψ + T^T L_s^T (C_e L_s T)\,ψ'
           = k_ψ ψ + c_ψ ψ'

with ``T`` the yaw pattern above, ``L_s`` the rows of the joining elements and ``K_e, C_e``
their stiffnesses and dampings: the yaw stiffness ``k_ψ`` (N m/rad) and damping ``c_ψ``
(N m s/rad).  For a slow harmonic rotation ``ψ = ψ₀ cos ωt`` (the bogie motion is imposed, so
no inertia enters the moment at the interface) the frequency response is
``H(f) = k_ψ + i ω c_ψ`` and the moment–angle loop is the ellipse
``M(t) = Re(H ψ₀ e^{iωt})``, enclosing the energy ``π ψ₀² ω c_ψ`` dissipated per cycle.

Linear scope: friction of the secondary (side bearers, friction dampers) gives a
rate-independent hysteresis the linear model does not have; the X-factor of a friction bogie
is measured, not predicted, by this model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import xarray as xr

from ..equations.assembly import Matrices
from ..errors import InputError, LabelError, ModelError
from ..model import Model
from .twist import Supports, stand_supports, static_wheel_loads

__all__ = ["RotationResult", "yaw_pattern", "rotation_test", "rotation_loop"]


def _group(sup: Supports, bogie: str) -> tuple[list[str], list[str]]:
    model = sup.model
    names = [b.name for b in model.bodies]
    if bogie not in names:
        raise LabelError(f"bogie '{bogie}' is not a body of model '{model.name}'; expected one "
                         "of " + ", ".join(repr(n) for n in names))
    supports = {s.input for s in sup.supports}
    standing = set()
    for el in model.elements:
        for a, b in ((el.body_i, el.body_j), (el.body_j, el.body_i)):
            if b in supports or b == "ground":
                standing.add(a)
    group = [bogie]
    for el in model.elements:
        for a, b in ((el.body_i, el.body_j), (el.body_j, el.body_i)):
            if a == bogie and b in standing and b not in group and b in names:
                group.append(b)
    if len(group) == 1:
        raise ModelError(f"body '{bogie}' of model '{model.name}' has no wheelsets on the wheel "
                         "supports joined to it: it is not a bogie")
    joining = []
    for el in model.elements:
        sides = {el.body_i, el.body_j}
        inside = sides & set(group)
        outside = sides - set(group)
        if inside and outside and not (outside & (supports | {"ground"})):
            joining.append(el.name)
    for con in model.constraints:
        sides = {con.body_i, con.body_j}
        if (sides & set(group)) and (sides - set(group)):
            raise ModelError(f"constraint '{con.name}' joins the turned group "
                             f"({', '.join(group)}) to the rest: the bogie cannot be turned "
                             "against the carbody")
    if not joining:
        raise ModelError(f"no element joins the bogie '{bogie}' to the carbody")
    return group, joining


def yaw_pattern(matrices: Matrices, group: list[str], centre: np.ndarray) -> np.ndarray:
    """Free-DOF displacement of the bodies of ``group`` turned by 1 rad about the vertical
    axis through ``centre`` (m); other bodies held."""
    T = np.zeros(matrices.n_dofs)
    for name in group:
        b = matrices.index.body(name)
        cols = matrices.index.columns(b)
        r = np.asarray(matrices.model.body(name).position, dtype=float) - centre
        motion = np.array([-r[1], r[0], 0.0, 0.0, 0.0, 1.0])  # e_z × r, then rz = 1
        for c, v in zip(cols, motion, strict=True):
            if c >= 0:
                T[c] = v
            elif v != 0.0:
                raise ModelError(f"body '{name}' lacks the freedom needed to turn with the "
                                 "turntable (x, y and rz)")
    return T


@dataclass(frozen=True)
class RotationResult:
    """Yaw moment of the bogie turned against the carbody.

    Scalars (SI): ``angle`` ψ (rad), ``rate`` ψ' (rad/s), ``stiffness`` k_ψ (N m/rad),
    ``damping`` c_ψ (N m s/rad), ``moment`` M_z = k_ψ ψ + c_ψ ψ' (N m), ``wheelbase`` 2a⁺
    (m), ``static_load`` Q₀ mean over the bogie's wheels (N), ``x_factor`` (1); ``elements``
    (dim ``element``): each joining element's share of k_ψ and c_ψ.
    """

    model_name: str
    bogie: str
    group: tuple[str, ...]
    angle: float
    rate: float
    stiffness: float
    damping: float
    wheelbase: float
    static_load: float
    limit: float | None
    elements: xr.Dataset

    @property
    def moment(self) -> float:
        return self.stiffness * self.angle + self.damping * self.rate

    @property
    def x_factor(self) -> float:
        return self.moment / (self.wheelbase * self.static_load)

    @property
    def passed(self) -> bool | None:
        """X ≤ limit (None without a limit)."""
        return None if self.limit is None else abs(self.x_factor) <= self.limit

    def to_dict(self) -> dict[str, Any]:
        e = self.elements
        return {"test": "bogie rotational resistance", "model": self.model_name,
                "bogie": self.bogie, "turned_group": list(self.group),
                "angle": self.angle, "rate": self.rate, "yaw_stiffness": self.stiffness,
                "yaw_damping": self.damping, "moment": self.moment,
                "wheelbase": self.wheelbase, "static_load": self.static_load,
                "x_factor": self.x_factor, "limit": self.limit, "passed": self.passed,
                "elements": [{"element": str(n), "yaw_stiffness": float(k),
                              "yaw_damping": float(c)}
                             for n, k, c in zip(e["element"].values, e["stiffness"].values,
                                                e["damping"].values, strict=True)],
                "units": {"angle": "rad", "rate": "rad/s", "yaw_stiffness": "N m/rad",
                          "yaw_damping": "N m s/rad", "moment": "N m", "wheelbase": "m",
                          "static_load": "N", "x_factor": "1", "limit": "1"}}

    def table(self) -> str:
        lines = [f"bogie rotational resistance of '{self.model_name}', {self.bogie} turned "
                 f"against the carbody ({', '.join(self.group)} on the turntable)", "",
                 f"{'element':>24} {'k_psi [N m/rad]':>16} {'c_psi [N m s/rad]':>18}",
                 "-" * 60]
        e = self.elements
        for n, k, c in zip(e["element"].values, e["stiffness"].values, e["damping"].values,
                           strict=True):
            lines.append(f"{str(n):>24} {k:16.5g} {c:18.5g}")
        lines += ["-" * 60, f"{'total':>24} {self.stiffness:16.5g} {self.damping:18.5g}", "",
                  f"angle {self.angle:g} rad ({math.degrees(self.angle):.4g} deg), rate "
                  f"{self.rate:g} rad/s: M_z = {self.moment:.5g} N m",
                  f"X = M_z / (2a+ Q0) = {self.moment:.5g} / ({self.wheelbase:.4g} m x "
                  f"{self.static_load:.5g} N) = {self.x_factor:.5g}"]
        if self.limit is not None:
            lines.append(f"limit {self.limit:g}: {'passed' if self.passed else 'FAILED'}")
        return "\n".join(lines)


def rotation_test(model: Model | Supports, angle: float, rate: float = 0.0, *,
                  bogie: str = "bogie_1", limit: float | None = None) -> RotationResult:
    """Yaw moment and X-factor of ``bogie`` turned by ``angle`` at ``rate``.

    Parameters
    ----------
    model : Model or Supports
        A bogie vehicle (on ground or an ideal stand).
    angle : float
        ψ, rad, positive anticlockwise seen from above (about +z).
    rate : float
        ψ', rad/s.
    bogie : str
        The bogie frame body.
    limit : float, optional
        Limit of |X|; without one no verdict is given.
    """
    if not (math.isfinite(angle) and math.isfinite(rate)):
        raise InputError(f"angle and rate must be finite (got {angle}, {rate})")
    if limit is not None and not limit > 0:
        raise InputError(f"limit must be > 0 (got {limit})")
    sup = model if isinstance(model, Supports) else stand_supports(model)
    group, joining = _group(sup, bogie)
    m = sup.matrices
    centre = np.asarray(sup.model.body(bogie).position, dtype=float)
    T = yaw_pattern(m, group, centre)
    d = m.deflection @ T
    kk, cc = m.element_stiffness, m.element_damping
    per_k, per_c, labels = [], [], []
    for el_name in joining:
        comps = [c.name for c in sup.model.element(el_name).components()]
        rows = np.concatenate([np.arange(2 * m.element_names.index(c),
                                         2 * m.element_names.index(c) + 2) for c in comps])
        per_k.append(float(np.sum(kk[rows] * d[rows] ** 2)))
        per_c.append(float(np.sum(cc[rows] * d[rows] ** 2)))
        labels.append(el_name)
    wheelsets = set(group[1:])
    wheels = [s for s in sup.supports if any(
        {el.body_i, el.body_j} & wheelsets for el in sup.model.elements
        if s.input in (el.body_i, el.body_j))]
    xs = sorted({round(s.x, 6) for s in wheels})
    if len(xs) < 2:
        raise ModelError(f"bogie '{bogie}' has fewer than two axles on the supports")
    q0 = static_wheel_loads(sup)
    idx = [sup.supports.index(s) for s in wheels]
    elements = xr.Dataset({"stiffness": ("element", per_k, {"units": "N m/rad"}),
                           "damping": ("element", per_c, {"units": "N m s/rad"})},
                          coords={"element": labels})
    return RotationResult(
        model_name=sup.model.name, bogie=bogie, group=tuple(group), angle=float(angle),
        rate=float(rate), stiffness=float(sum(per_k)), damping=float(sum(per_c)),
        wheelbase=float(xs[-1] - xs[0]), static_load=float(np.mean(q0.values[idx])),
        limit=limit, elements=elements)


def rotation_loop(result: RotationResult, amplitude: float, frequency: float, *,
                  n_points: int = 181) -> xr.Dataset:
    """The moment–angle loop of a harmonic rotation ``ψ = ψ₀ cos(2π f t)``.

    From the frequency response ``H(f) = k_ψ + i 2π f c_ψ`` of the imposed rotation (the
    ellipse of the linear model).

    Parameters
    ----------
    amplitude : float
        ψ₀, rad.
    frequency : float
        f, Hz (> 0).
    n_points : int
        Points over one period.

    Returns
    -------
    xarray.Dataset
        ``angle`` (rad), ``moment`` (N m), ``x_factor`` (1) over ``time`` (s); attrs ``frf``
        magnitude/phase, ``dissipated_energy`` per cycle (J).
    """
    if not (frequency > 0 and amplitude > 0):
        raise InputError(f"frequency and amplitude must be > 0 (got {frequency} Hz, "
                         f"{amplitude} rad)")
    omega = 2 * math.pi * frequency
    H = complex(result.stiffness, omega * result.damping)
    t = np.linspace(0.0, 1.0 / frequency, n_points)
    angle = amplitude * np.cos(omega * t)
    moment = np.real(H * amplitude * np.exp(1j * omega * t))
    x = moment / (result.wheelbase * result.static_load)
    return xr.Dataset(
        {"angle": ("time", angle, {"units": "rad"}),
         "moment": ("time", moment, {"units": "N m"}),
         "x_factor": ("time", x, {"units": "1"})},
        coords={"time": ("time", t, {"units": "s"})},
        attrs={"frequency": frequency, "amplitude": amplitude,
               "frf_magnitude": abs(H), "frf_phase_deg": math.degrees(math.atan2(H.imag, H.real)),
               "dissipated_energy": math.pi * amplitude**2 * H.imag,
               "model": result.model_name, "bogie": result.bogie})
