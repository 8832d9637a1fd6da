"""Modal analysis: eigenvalues, eigenvectors, natural frequencies, damping, energy, labels.

For each eigenvalue λ of the state matrix: the undamped natural frequency ``|λ|/2π`` (Hz),
the damped frequency ``Im λ/2π`` (Hz) and the damping ratio ``ζ = −Re λ/|λ|``.  Eigenvalues
are sorted into oscillatory pairs (reported once, ``Im λ > 0``), real (over-damped) ones with
their time constant ``−1/Re λ`` (s), and zero ones (rigid-body motion), recognised by the one
definition of :mod:`railrig.equations.spectrum`: an eigenvalue is zero when it lies within its
rounding
bound ``10 n eps ‖A_b‖ κ`` of zero, and the count is checked against the rigid-body modes of the
mass-scaled stiffness null space.

Mode shapes are the displacement part of the right eigenvectors, expanded to the model's DOFs
(through the constraints' null space), normalised so that the largest component is 1.  The
share of modal kinetic energy per body and per direction, ``Re(φ̄ ⊙ Mφ)``, and of strain energy
per element, ``k |Lφ|²``, give an automatic engineering label ("carbody bounce", "lower sway",
"bogie_1 yaw", "carbody vertical bending", …).
"""

from __future__ import annotations

import functools
import re
from collections.abc import Collection
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla

from ..equations.spectrum import Spectrum, spectrum
from ..equations.statespace import StateSpace, as_system
from ..errors import LabelError
from ..model import Model

__all__ = ["Mode", "RealMode", "ModalResult", "modal_analysis", "undamped_modes",
           "format_damping_ratio"]

DIRECTION_WORDS = {"x": "longitudinal", "y": "lateral", "z": "bounce", "rx": "roll",
                   "ry": "pitch", "rz": "yaw"}

#: Damping ratios smaller in size than this are rounding noise of an undamped mode: the real
#: part of a computed eigenvalue is exact to ~ eps ‖A‖ / |λ| (backward-stable QR), i.e.
#: 1e-16 … 1e-13 for the models here, so ζ = −Re λ / |λ| below 1e-12 is shown as 0.
ZETA_ZERO = 1e-12


def format_damping_ratio(zeta: float, percent: bool = False, digits: int = 3) -> str:
    """A damping ratio for people: ``digits`` significant digits (0.0046 % stays 0.0046 %, not
    0.00 %), exactly ``0`` for |ζ| ≤ :data:`ZETA_ZERO` (never ``-0.0000``); ``percent``:
    in per cent with the sign ``%``."""
    z = float(zeta)
    if not np.isfinite(z):
        return str(z)
    if abs(z) <= ZETA_ZERO:
        return "0 %" if percent else "0"
    text = f"{100 * z if percent else z:.{digits}g}"
    return f"{text} %" if percent else text


@dataclass(frozen=True, eq=False)
class Mode:
    """One oscillatory mode (a complex-conjugate pair of eigenvalues, ``Im λ > 0``)."""

    number: int
    eigenvalue: complex
    natural_frequency_hz: float
    damped_frequency_hz: float
    damping_ratio: float
    label: str
    shape: np.ndarray  # complex, over ModalResult.dofs
    kinetic_by_body: dict[str, float]
    kinetic_by_direction: dict[str, float]
    kinetic_by_dof: dict[str, float]
    strain_by_element: dict[str, float]
    index: int  # position of the eigenvalue in ModalResult.eigenvalues

    def energy(self) -> dict[str, Any]:
        """Shares of kinetic energy per body and direction and of strain energy per element."""
        top = dict(sorted(self.strain_by_element.items(), key=lambda kv: -kv[1])[:8])
        return {"kinetic_by_body": self.kinetic_by_body,
                "kinetic_by_direction": self.kinetic_by_direction,
                "strain_by_element": top}

    def to_dict(self) -> dict[str, Any]:
        return {
            "number": self.number,
            "eigenvalue": [float(self.eigenvalue.real), float(self.eigenvalue.imag)],
            "natural_frequency_hz": self.natural_frequency_hz,
            "damped_frequency_hz": self.damped_frequency_hz,
            "damping_ratio": self.damping_ratio,
            "label": self.label,
            "energy": self.energy(),
        }


@dataclass(frozen=True, eq=False)
class RealMode:
    """A real (over-damped) eigenvalue: ``x ∝ exp(λt)``, time constant ``−1/λ`` (s)."""

    eigenvalue: float
    time_constant_s: float
    label: str
    index: int


@dataclass(frozen=True, eq=False)
class ModalResult:
    """All eigenvalues and eigenvectors of a system, sorted and labelled."""

    eigenvalues: np.ndarray  # all 2n, in the order of `right`/`left` columns
    right: np.ndarray
    left: np.ndarray
    modes: tuple[Mode, ...]
    real_modes: tuple[RealMode, ...]
    zero_eigenvalues: int
    rigid_body_modes: int
    dofs: tuple[str, ...]
    undamped_frequencies_hz: np.ndarray | None
    system: StateSpace = field(repr=False)
    spectrum: Spectrum | None = field(default=None, repr=False)

    @property
    def n_modes(self) -> int:
        return len(self.modes)

    def mode(self, key: int | str) -> Mode:
        """A mode by number (1-based) or by label."""
        for m in self.modes:
            if m.number == key or m.label == key:
                return m
        raise LabelError(f"no mode {key!r}; modes are 1..{len(self.modes)}: "
                         + ", ".join(f"{m.number} ({m.label})" for m in self.modes[:40]))

    def is_stable(self) -> bool:
        """True when stable apart from the zero (rigid-body) eigenvalues: every other
        eigenvalue has ``Re λ < −τ`` (its rounding bound, :mod:`railrig.equations.spectrum`)."""
        if self.spectrum is not None:
            return self.spectrum.is_stable_apart_from_rigid_body()
        return all(m.eigenvalue.real < 0 for m in self.modes) and all(
            r.eigenvalue < 0 for r in self.real_modes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (see ``railrig modal --format json``)."""
        return {
            "model": self.system.name,
            "eigenvalues": [[float(v.real), float(v.imag)] for v in self.eigenvalues],
            "modes": [m.to_dict() for m in self.modes],
            "real_modes": [{"eigenvalue": r.eigenvalue, "time_constant_s": r.time_constant_s,
                            "label": r.label} for r in self.real_modes],
            "rigid_body_modes": self.rigid_body_modes,
            "zero_eigenvalues": self.zero_eigenvalues,
        }

    def table(self) -> str:
        """The mode table for people."""
        lines = [f"{'mode':>4}  {'f_n [Hz]':>10}  {'f_d [Hz]':>10}  {'zeta [-]':>9}  label",
                 "-" * 64]
        for m in self.modes:
            lines.append(f"{m.number:4d}  {m.natural_frequency_hz:10.4f}  "
                         f"{m.damped_frequency_hz:10.4f}  "
                         f"{format_damping_ratio(m.damping_ratio, digits=4):>9}  {m.label}")
        if self.real_modes:
            lines.append("")
            lines.append(f"{len(self.real_modes)} real (over-damped) eigenvalues, time constants "
                         + ", ".join(f"{r.time_constant_s:.4g} s" for r in self.real_modes[:8])
                         + (" ..." if len(self.real_modes) > 8 else ""))
        if self.rigid_body_modes or self.zero_eigenvalues:
            lines.append(f"{self.rigid_body_modes} rigid-body mode(s) "
                         f"({self.zero_eigenvalues} zero eigenvalues)")
        return "\n".join(lines)

    def to_rows(self) -> list[dict[str, Any]]:
        """One flat row per oscillatory mode (for CSV)."""
        return [{"number": m.number, "natural_frequency_hz": m.natural_frequency_hz,
                 "damped_frequency_hz": m.damped_frequency_hz,
                 "damping_ratio": m.damping_ratio, "eigenvalue_real": m.eigenvalue.real,
                 "eigenvalue_imag": m.eigenvalue.imag, "label": m.label} for m in self.modes]

    def to_dataset(self):
        """The modes as an :class:`xarray.Dataset` (dims ``mode``, ``dof``)."""
        import xarray as xr

        shapes = np.array([m.shape for m in self.modes]).reshape(len(self.modes), len(self.dofs))
        return xr.Dataset(
            {
                # the names of Mode and to_dict (one name per quantity across the package)
                "natural_frequency_hz": ("mode", [m.natural_frequency_hz for m in self.modes],
                                         {"units": "Hz"}),
                "damped_frequency_hz": ("mode", [m.damped_frequency_hz for m in self.modes],
                                        {"units": "Hz"}),
                "damping_ratio": ("mode", [m.damping_ratio for m in self.modes], {"units": "1"}),
                "eigenvalue": ("mode", [m.eigenvalue for m in self.modes], {"units": "1/s"}),
                "shape": (("mode", "dof"), shapes),
            },
            coords={"mode": [m.number for m in self.modes], "dof": list(self.dofs),
                    "label": ("mode", [m.label for m in self.modes])},
            attrs={"model": self.system.name, "rigid_body_modes": self.rigid_body_modes},
        )


def undamped_modes(source: Model | StateSpace):
    """Undamped natural frequencies (Hz) and mass-normalised shapes, from the symmetric
    generalised problem ``C φ = ω² M φ`` (independent coordinates)."""
    system = as_system(source)
    if system.mechanics is None:
        raise LabelError("undamped modes need a mechanical system (from a model)")
    red = system.mechanics.matrices.reduced
    K = 0.5 * (red.stiffness + red.stiffness.T)
    w2, phi = sla.eigh(K, red.mass)
    return np.sqrt(np.clip(w2, 0.0, None)) / (2 * np.pi), phi


def modal_analysis(source: Model | StateSpace, *,
                   labels: bool | Collection[int] = True,
                   eigen: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                   ) -> ModalResult:
    """Eigenvalues, eigenvectors and labelled modes of a model or state-space system.

    Parameters
    ----------
    source : Model or StateSpace
    labels : bool or collection of int
        ``True`` (default): energy shares and a label for every oscillatory mode.  ``False``:
        none (label ``"mode K"``, empty energy dicts), or only for the mode numbers given; the
        labelling costs more than the eigendecomposition for hundreds of modes.
    eigen : (eigenvalues, left, right), optional
        A previous ``scipy.linalg.eig(A, left=True, right=True)`` of the same ``A`` (e.g. a
        result's ``(eigenvalues, left, right)``), to label further modes without solving again.

    Returns
    -------
    ModalResult
        ``zero_eigenvalues`` and ``rigid_body_modes`` by
        :func:`railrig.equations.spectrum.spectrum`.

    Warns
    -----
    railrig.equations.spectrum.SpectrumWarning
        When the eigenvalues within rounding of zero and the rigid-body modes of the stiffness
        null space disagree (the physics then decides which are zero).

    Examples
    --------
    >>> import railrig
    >>> res = railrig.modal_analysis(railrig.load_model("wheelset"))
    >>> res.rigid_body_modes
    0
    """
    system = as_system(source)
    A = system.A
    if eigen is None:
        lam, vl, vr = sla.eig(A, left=True, right=True)
    else:
        lam, vl, vr = eigen
    spec = spectrum(system, (lam, vl, vr))
    zero = spec.zero
    # dgeev returns real eigenvalues with Im exactly 0; a pair whose Im is within rounding of 0
    # (a nearly critically damped pair) is listed as two real eigenvalues
    is_real = (np.abs(lam.imag) <= spec.tolerance) & ~zero
    osc = (lam.imag > spec.tolerance) & ~zero

    mech = system.mechanics
    undamped = None
    rigid = spec.rigid.rigid_body_modes
    if mech is not None:
        f_und, _ = undamped_modes(system)
        undamped = f_und
        dofs = mech.dofs
        N = mech.null_space
        M = mech.matrices.mass
        L = mech.matrices.deflection
        kk = mech.matrices.element_stiffness
        el_names = mech.matrices.element_names
        positions = {b.name: np.asarray(b.position) for b in mech.matrices.model.bodies}
        structures = _declared_structures(mech.matrices.model)
    else:
        dofs = system.states
    modes = []
    order = np.flatnonzero(osc)
    order = order[np.argsort(np.abs(lam[order]), kind="stable")]
    nums = np.arange(1, len(order) + 1)
    if mech is not None:
        shapes = N @ vr[mech.position_states][:, order]          # (n_dofs, modes)
    else:
        shapes = vr[:, order].copy()
    if shapes.size:
        big = np.argmax(np.abs(shapes), axis=0)
        pivot = shapes[big, np.arange(shapes.shape[1])]
        pivot[np.abs(pivot) == 0] = 1.0
        shapes = shapes / pivot[None, :]
    wanted = np.zeros(len(order), dtype=bool)
    if mech is not None and labels is not False:
        wanted = np.ones(len(order), dtype=bool) if labels is True else np.isin(nums,
                                                                               list(labels))
    if wanted.any():
        # energy shares of all labelled modes at once: kinetic Re(φ̄ ⊙ Mφ) per DOF, summed
        # per body and direction by 0/1 grouping matrices; strain k |Lφ|² per element
        # (translation and twist rows, and the [i] parts of one element, summed together)
        sel = shapes[:, wanted]
        ke = np.clip(np.real(np.conj(sel) * (M @ sel)), 0.0, None)
        tot = ke.sum(axis=0)
        tot[tot == 0] = 1.0
        ke = ke / tot[None, :]
        body_of, dir_of = zip(*(d.rsplit(".", 1) for d in dofs), strict=True)
        body_names, body_idx = np.unique(np.array(body_of), return_inverse=True)
        dir_names, dir_idx = np.unique(np.array(dir_of), return_inverse=True)
        # first-appearance order, as the per-mode dictionaries had
        body_order = np.argsort([body_of.index(b) for b in body_names], kind="stable")
        dir_order = np.argsort([dir_of.index(d) for d in dir_names], kind="stable")
        ke_body = np.zeros((len(body_names), ke.shape[1]))
        np.add.at(ke_body, body_idx, ke)
        ke_dir = np.zeros((len(dir_names), ke.shape[1]))
        np.add.at(ke_dir, dir_idx, ke)
        se = kk[:, None] * np.abs(L @ sel) ** 2                     # (2 n_el, modes)
        bases = [re.sub(r"\[\d\]$", "", nm) for nm in el_names]
        base_names = list(dict.fromkeys(bases))
        base_idx = np.array([base_names.index(b) for b in bases], dtype=int)
        se_el = np.zeros((len(base_names), se.shape[1]))
        if len(base_idx):
            np.add.at(se_el, base_idx, se[0::2] + se[1::2])
        s_tot = se_el.sum(axis=0)
        s_tot[s_tot == 0] = 1.0
        se_el = se_el / s_tot[None, :]
        bn = [str(body_names[i]) for i in body_order]
        dn = [str(dir_names[i]) for i in dir_order]
        ke_body, ke_dir = ke_body[body_order], ke_dir[dir_order]
    col = np.cumsum(wanted) - 1
    for j, (num, k) in enumerate(zip(nums.tolist(), order.tolist(), strict=True)):
        lk = lam[k]
        wn = abs(lk)
        phi = shapes[:, j]
        if wanted[j]:
            c = col[j]
            by_dof = dict(zip(dofs, ke[:, c].tolist(), strict=True))
            by_body = dict(zip(bn, ke_body[:, c].tolist(), strict=True))
            by_dir = dict(zip(dn, ke_dir[:, c].tolist(), strict=True))
            by_el = dict(zip(base_names, se_el[:, c].tolist(), strict=True))
            label = _label(by_dof, by_body, by_dir, phi, dofs, positions, structures)
        else:
            by_dof, by_body, by_dir, by_el = {}, {}, {}, {}
            label = f"mode {num}"
        modes.append(Mode(num, complex(lk), wn / (2 * np.pi), lk.imag / (2 * np.pi),
                          float(-lk.real / wn), label, phi, by_body, by_dir, by_dof, by_el, int(k)))
    reals = []
    for k in np.flatnonzero(is_real)[np.argsort(-lam[is_real].real)]:
        lr = float(lam[k].real)
        if mech is not None:
            phi = np.real(N @ vr[mech.position_states, k])
            ke = np.clip(phi * (M @ phi), 0, None)
            if ke.sum() > 0:
                by_dof = {d: float(v / ke.sum()) for d, v in zip(dofs, ke, strict=True)}
                _, by_dir = _group(by_dof)
                top = max(by_dof, key=by_dof.get)
                label = f"{top} (over-damped)"
            else:
                label = "non-mechanical state"
        else:
            label = "real"
        reals.append(RealMode(lr, -1.0 / lr if lr != 0 else np.inf, label, int(k)))
    return ModalResult(lam, vr, vl, tuple(modes), tuple(reals), int(zero.sum()), rigid,
                       tuple(dofs), undamped, system, spec)


def _group(by_dof: dict[str, float]):
    by_body: dict[str, float] = {}
    by_dir: dict[str, float] = {}
    for label, v in by_dof.items():
        body, d = label.rsplit(".", 1)
        by_body[body] = by_body.get(body, 0.0) + v
        by_dir[d] = by_dir.get(d, 0.0) + v
    return by_body, by_dir


def _declared_structures(model: Model) -> dict[str, list[str]]:
    """Segmented (rigid-finite-element) structures declared in ``metadata.structures``:
    ``{name: [segment bodies in order]}`` (written by the library's RFE builder)."""
    raw = model.metadata.get("structures", {}) if model.metadata else {}
    names = {b.name for b in model.bodies}
    return {k: [b for b in v if b in names] for k, v in dict(raw).items()
            if isinstance(v, list | tuple)}


def _label(by_dof, by_body, by_dir, phi, dofs, positions, structures) -> str:
    shape = dict(zip(dofs, phi, strict=True))
    bodies_sorted = sorted(by_body, key=lambda b: -by_body[b])
    top = bodies_sorted[0]
    # a segmented (rigid-finite-element) structure: several bodies make one carbody
    for gname, members in structures.items():
        if len(members) >= 2:
            share = sum(by_body.get(m, 0.0) for m in members)
            if share >= 0.6:
                return _structure_label(gname, members, by_dof, shape, positions)
    by_body = merge_structures(by_body, structures)
    bodies_sorted = sorted(by_body, key=lambda b: -by_body[b])
    top = bodies_sorted[0]
    if by_body[top] >= 0.6 or len(bodies_sorted) == 1:
        return f"{top} {_body_motion(top, by_dof, shape, positions)}"
    partners = [b for b in bodies_sorted if by_body[b] >= 0.15] or bodies_sorted[:4]
    d_top = max(by_dir, key=by_dir.get)
    words = DIRECTION_WORDS[d_top]
    family = _family(partners, list(by_body))
    if family is not None and by_dir[d_top] >= 0.5:
        # like bodies (wheelset_1 … wheelset_4) moving together: name the family and give the
        # phase of each member, in their numbering order
        name, members = family
        signs = []
        for b in members:
            v = shape.get(f"{b}.{d_top}", 0)
            ref = shape.get(f"{members[0]}.{d_top}", 0) if abs(shape.get(
                f"{members[0]}.{d_top}", 0)) > 0 else v
            share = by_body.get(b, 0.0)
            mark = "0" if share < 0.02 or abs(v) == 0 else ("+" if np.real(v * np.conj(ref)) > 0
                                                           else "−")
            signs.append(f"{_GROUP_RE.match(b).group(2)}{mark}")
        return f"{name}s {words} ({' '.join(signs)})"
    more = [f"+{len(partners) - 3}"] if len(partners) > 3 else []
    partners = natural_order(partners[:3]) + more
    phase = ""
    if len(partners) == 2:
        a = shape.get(f"{partners[0]}.{d_top}", 0)
        b = shape.get(f"{partners[1]}.{d_top}", 0)
        if abs(a) > 0 and abs(b) > 0:
            phase = " in phase" if np.real(a * np.conj(b)) > 0 else " in antiphase"
    if by_dir[d_top] < 0.5:
        if top in structures:
            return f"{_structure_label(top, structures[top], by_dof, shape, positions)} (coupled)"
        return f"{top} {_body_motion(top, by_dof, shape, positions)} (coupled)"
    return f"{', '.join(partners)} {words}{phase}"


_GROUP_RE = re.compile(r"^(.*?)_?(\d+)$")


@functools.lru_cache(maxsize=65536)
def _group_of(name: str) -> tuple[str, int] | None:
    """``(family, number)`` of a numbered body name (``wheelset_2`` → ``("wheelset", 2)``),
    else ``None``; cached: the labels of hundreds of modes ask for the same names (93 000
    regular-expression matches for the 540 modes of a 90-body model, measured)."""
    m = _GROUP_RE.match(name)
    return (m.group(1), int(m.group(2))) if m else None


def merge_structures(by_body: dict[str, float],
                     structures: dict[str, list[str]]) -> dict[str, float]:
    """Kinetic-energy shares per body, the segments of every declared structure (rigid
    finite elements of one flexible body, ``metadata.structures``) summed under the
    structure's name: a mode is labelled by the bodies a user declared, not by segments."""
    merged = dict(by_body)
    for name, members in structures.items():
        if len(members) >= 2:
            merged[name] = sum(merged.pop(m, 0.0) for m in members)
    return merged


def natural_order(names: list[str]) -> list[str]:
    """Body names in a stable reading order: by family and then number (``bogie_1`` before
    ``bogie_2``, ``wheelset_2`` before ``wheelset_10``), so that a symmetric pair is always
    named the same way whichever member carries a little more energy."""
    def key(name: str):
        m = _GROUP_RE.match(name)
        return (m.group(1), int(m.group(2))) if m else (name, -1)
    return sorted(names, key=key)


def _family(partners: list[str], bodies: list[str]):
    """``("wheelset", [wheelset_1, …])`` when three or more partners are numbered members of
    one family of bodies (all members listed, in number order), else ``None``."""
    if len(partners) < 3:
        return None
    keys = {(_group_of(b)[0] if _group_of(b) else None) for b in partners}
    if len(keys) != 1 or None in keys:
        return None
    (key,) = keys
    members = [b for b in bodies if _group_of(b) and _group_of(b)[0] == key]
    members.sort(key=lambda b: _group_of(b)[1])
    return key, members


def _body_motion(body: str, by_dof, shape, positions) -> str:
    own = {d: by_dof.get(f"{body}.{d}", 0.0) for d in DIRECTION_WORDS}
    tot = sum(own.values()) or 1.0
    y, rx = own["y"] / tot, own["rx"] / tot
    if y >= 0.15 and rx >= 0.15:
        # roll centre height above the CoG: u_y(h) = y − h·rx vanishes at h = y / rx.
        # Lower sway rolls about a centre below the CoG, upper sway about one above it
        # (Iwnicki (ed.), Handbook of Railway Vehicle Dynamics, CRC 2006, ch. 10).
        sy, srx = shape.get(f"{body}.y", 0), shape.get(f"{body}.rx", 0)
        if abs(srx) > 0:
            h = float(np.real(sy / srx))
            return "lower sway" if h < 0 else "upper sway"
    top = sorted(own, key=lambda d: -own[d])
    if own[top[0]] / tot >= 0.5:
        return DIRECTION_WORDS[top[0]]
    return f"{DIRECTION_WORDS[top[0]]}/{DIRECTION_WORDS[top[1]]}"


def _structure_label(name, members, by_dof, shape, positions) -> str:
    """Label a mode of a segmented structure from the segments' translations and roll.

    The segments' own pitch and yaw rotations belong to bending, so they do not choose the
    direction; a motion linear along x is rigid (bounce/pitch, lateral/yaw, sway), anything
    else is bending (order from the number of nodes of a free–free beam) or torsion.
    """
    share = {d: sum(by_dof.get(f"{m}.{d}", 0.0) for m in members) for d in ("x", "y", "z", "rx")}
    d_top = max(share, key=share.get)
    xs = np.array([positions[m][0] for m in members])
    order = np.argsort(xs)
    xs = xs[order]

    def values(d):
        return np.array([shape.get(f"{members[i]}.{d}", 0) for i in order])

    if d_top in ("z", "y"):
        vals = values(d_top)
        # rigid motion is linear in x: fit and see what is left
        Afit = np.vstack([np.ones_like(xs), xs - xs.mean()]).T
        coef, *_ = np.linalg.lstsq(Afit, vals, rcond=None)
        resid = np.linalg.norm(vals - Afit @ coef) / (np.linalg.norm(vals) or 1.0)
        if resid < 0.1:
            if d_top == "y" and share["rx"] >= 0.15 * (share["y"] + share["rx"]):
                roll = values("rx").mean()
                if abs(roll) > 0:
                    h = float(np.real(coef[0] / roll))  # roll centre height above the CoG line
                    return f"{name} {'lower sway' if h < 0 else 'upper sway'}"
            if abs(coef[1]) * (np.ptp(xs) / 2) > abs(coef[0]):
                return f"{name} {'pitch' if d_top == 'z' else 'yaw'}"
            return f"{name} {'bounce' if d_top == 'z' else 'lateral'}"
        crossings = int(np.sum(np.diff(np.sign(np.real(vals))) != 0))
        kind = "vertical" if d_top == "z" else "lateral"
        order_word = {1: "first", 2: "first", 3: "second", 4: "third"}.get(crossings, "higher")
        return f"{name} {order_word} {kind} bending"
    if d_top == "rx":
        rx = values("rx")
        vals = np.real(rx)
        if np.all(vals >= 0) or np.all(vals <= 0):
            if share["y"] >= 0.15 * (share["y"] + share["rx"]) and abs(rx.mean()) > 0:
                h = float(np.real(values("y").mean() / rx.mean()))
                return f"{name} {'lower sway' if h < 0 else 'upper sway'}"
            return f"{name} roll"
        return f"{name} torsion"
    return f"{name} {DIRECTION_WORDS[d_top]}"
