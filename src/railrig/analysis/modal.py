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

from ..equations.companion import companion_form, eig_left_right
from ..equations.decoupling import Parts, components
from ..equations.spectrum import Spectrum, spectrum
from ..equations.statespace import StateSpace, as_system
from ..errors import LabelError
from ..model import Model

__all__ = ["Mode", "RealMode", "EnergyShares", "ModalResult", "energy_shares", "modal_analysis",
           "undamped_modes", "format_damping_ratio"]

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
class EnergyShares:
    """Shares of modal kinetic and strain energy of several modes of a mechanical model.

    Kinetic ``Re(φ̄ ⊙ Mφ)`` per DOF (φ the mode shape over the model's DOFs, M the mass
    matrix), normalised to sum 1 over the DOFs and summed per body and per direction; strain
    ``k |Lφ|²`` per element (``L`` the deflection matrix, ``k`` the element stiffnesses; the
    translation and twist rows and the ``[i]`` parts of one element summed together),
    normalised to sum 1.  All shares are dimensionless; the arrays have one column per mode.

    Attributes
    ----------
    dofs, bodies, directions, elements : tuple of str
        The row labels of the four arrays (bodies and directions in order of first
        appearance among the DOFs, elements in model order).
    kinetic_by_dof, kinetic_by_body, kinetic_by_direction, strain_by_element : ndarray
        Shares, shape (rows, modes).
    """

    dofs: tuple[str, ...]
    bodies: tuple[str, ...]
    directions: tuple[str, ...]
    elements: tuple[str, ...]
    kinetic_by_dof: np.ndarray
    kinetic_by_body: np.ndarray
    kinetic_by_direction: np.ndarray
    strain_by_element: np.ndarray

    def column(self, which: str, c: int) -> dict[str, float]:
        """The shares ``which`` (an attribute name of the arrays) of mode column ``c`` as a
        dictionary, label → share."""
        names = {"kinetic_by_dof": self.dofs, "kinetic_by_body": self.bodies,
                 "kinetic_by_direction": self.directions,
                 "strain_by_element": self.elements}[which]
        return dict(zip(names, getattr(self, which)[:, c].tolist(), strict=True))


@dataclass(frozen=True, eq=False)
class Mode:
    """One oscillatory mode (a complex-conjugate pair of eigenvalues, ``Im λ > 0``).

    The energy shares (``kinetic_by_body``, ``kinetic_by_direction``, ``kinetic_by_dof``,
    ``strain_by_element``: dictionaries label → share, empty for an unlabelled mode) are
    column ``column`` of the modes' common :class:`EnergyShares` table, turned into a
    dictionary when first asked for (hundreds of modes of a large model have ~10⁶ shares).
    """

    number: int
    eigenvalue: complex
    natural_frequency_hz: float
    damped_frequency_hz: float
    damping_ratio: float
    label: str
    shape: np.ndarray  # complex, over ModalResult.dofs
    index: int  # position of the eigenvalue in ModalResult.eigenvalues
    shares: EnergyShares | None = field(default=None, repr=False)
    column: int = 0  # column of this mode in ``shares``

    def _shares(self, which: str) -> dict[str, float]:
        return {} if self.shares is None else self.shares.column(which, self.column)

    @functools.cached_property
    def kinetic_by_body(self) -> dict[str, float]:
        """Share of kinetic energy per body."""
        return self._shares("kinetic_by_body")

    @functools.cached_property
    def kinetic_by_direction(self) -> dict[str, float]:
        """Share of kinetic energy per direction (``x`` … ``rz``)."""
        return self._shares("kinetic_by_direction")

    @functools.cached_property
    def kinetic_by_dof(self) -> dict[str, float]:
        """Share of kinetic energy per DOF."""
        return self._shares("kinetic_by_dof")

    @functools.cached_property
    def strain_by_element(self) -> dict[str, float]:
        """Share of strain energy per element."""
        return self._shares("strain_by_element")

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
        none (label ``"mode K"``, empty energy dicts), or only for the mode numbers given.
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

    Notes
    -----
    The energy shares of all labelled modes are computed at once (one product with the mass
    and the deflection matrices, sums per body and direction), and the decisions of the
    labels — the bodies in order of their share, the leading direction, the shares of the
    declared structures — are taken for all modes together on those arrays; only the words
    of each label are put together mode by mode.

    Examples
    --------
    >>> import railrig
    >>> res = railrig.modal_analysis(railrig.load_model("wheelset"))
    >>> res.rigid_body_modes
    0
    """
    system = as_system(source)
    if eigen is None:
        lam, vl, vr = _eigen(system)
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
        undamped = _undamped_frequencies(system)
        dofs = mech.dofs
        N = mech.null_space
        pos = mech.position_states
    else:
        dofs = system.states
    order = np.flatnonzero(osc)
    order = order[np.argsort(np.abs(lam[order]), kind="stable")]
    nums = np.arange(1, len(order) + 1)
    if mech is not None:
        shapes = _expand(N, vr[np.ix_(pos, order)])                 # (n_dofs, modes)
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
    shares = None
    if wanted.any():
        sel = shapes if wanted.all() else shapes[:, wanted]
        shares = energy_shares(mech, sel)
        mode_labels = _Labeller(mech).labels(shares, sel)
    col = np.cumsum(wanted) - 1
    modes = []
    for j, (num, k) in enumerate(zip(nums.tolist(), order.tolist(), strict=True)):
        # scalar by scalar: numpy's vectorised |λ| can differ from the scalar one in the last
        # bit, and the frequencies place the grids of the reports
        lk = lam[k]
        wn = abs(lk)
        numbers = (num, complex(lk), wn / (2 * np.pi), lk.imag / (2 * np.pi),
                   float(-lk.real / wn))
        if wanted[j]:
            modes.append(Mode(*numbers, mode_labels[col[j]], shapes[:, j], int(k), shares,
                              int(col[j])))
        else:
            modes.append(Mode(*numbers, f"mode {num}", shapes[:, j], int(k)))
    reals = []
    ridx = np.flatnonzero(is_real)[np.argsort(-lam[is_real].real)]
    rlabels = _real_labels(mech, dofs, vr, ridx) if len(ridx) else []
    for k, label in zip(ridx.tolist(), rlabels, strict=True):
        lr = float(lam[k].real)
        reals.append(RealMode(lr, -1.0 / lr if lr != 0 else np.inf, label, int(k)))
    return ModalResult(lam, vr, vl, tuple(modes), tuple(reals), int(zero.sum()), rigid,
                       tuple(dofs), undamped, system, spec)


def _eigen(system: StateSpace) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eigenvalues, unit left and right eigenvectors of ``system.A`` (one LAPACK geev with
    its optimal workspace): when ``A`` is the plain companion form of the model's symmetric
    M, C, K, geev computes the right vectors only and the left ones are derived from them
    (:mod:`railrig.equations.companion`); else geev computes both sets.  ``scipy.linalg.eig``
    when the direct call fails.  A state matrix with independent parts
    (:func:`railrig.equations.decoupling.components`) is decomposed part by part where that
    pays (:func:`railrig.analysis.frequency.parts_pay`), the vectors zero outside their part
    (exact: the eigenvalues of a block-diagonal matrix are its blocks', and an eigenvector of
    a block, padded with zeros, is one of the whole)."""
    from .frequency import parts_pay

    parts = components(system.A)
    if parts.split and parts_pay(parts):
        return _eigen_by_parts(system, parts)
    lam, vl, vr = eig_left_right(system.A, companion_form(system))
    if lam is None:
        lam, vl, vr = sla.eig(system.A, left=True, right=True)
    return lam, vl, vr


def _eigen_by_parts(system: StateSpace, parts: Parts
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_eigen` of each independent part, assembled: the eigenvalues part after part
    (LAPACK's order inside each), unit left and right vectors zero outside their part; the
    left ones derived from the right ones where the part keeps the companion form of the
    model's M, C, K (:meth:`railrig.equations.companion.CompanionForm.part`)."""
    n = system.n_states
    A = np.asarray(system.A)
    whole = companion_form(system)
    lam = np.empty(n, dtype=complex)
    VL = np.zeros((n, n), dtype=complex)
    VR = np.zeros((n, n), dtype=complex)
    start = 0
    for idx in parts.active:
        block = A[np.ix_(idx, idx)]
        lp, vl, vr = eig_left_right(block, None if whole is None else whole.part(idx))
        if lp is None:
            lp, vl, vr = sla.eig(block, left=True, right=True)
        cols = np.arange(start, start + len(idx))
        lam[cols] = lp
        VL[np.ix_(idx, cols)] = vl
        VR[np.ix_(idx, cols)] = vr
        start += len(idx)
    return lam, VL, VR


def _undamped_frequencies(system: StateSpace) -> np.ndarray:
    """The frequencies of :func:`undamped_modes` (Hz) without its shapes (the eigenvalues of
    the symmetric generalised problem alone: two thirds of the cost at 540 DOFs, measured)."""
    red = system.mechanics.matrices.reduced
    K = 0.5 * (red.stiffness + red.stiffness.T)
    w2 = sla.eigh(K, red.mass, eigvals_only=True)
    return np.sqrt(np.clip(w2, 0.0, None)) / (2 * np.pi)


def _expand(N: np.ndarray, V: np.ndarray) -> np.ndarray:
    """``N V`` for the real null-space basis N of the constraints and complex V: V itself
    when N is the identity (no constraints), else two real products (half the operations of
    the complex product numpy would make)."""
    if N.shape[0] == N.shape[1] and np.array_equal(N, np.eye(N.shape[0])):
        return V.copy()
    out = np.empty((N.shape[0], V.shape[1]), dtype=complex)
    np.matmul(N, V.real, out=out.real)
    np.matmul(N, V.imag, out=out.imag)
    return out


def energy_shares(mech, shapes: np.ndarray) -> EnergyShares:
    """The :class:`EnergyShares` of the mode shapes ``shapes`` (n_dofs, k; complex, over the
    DOFs of ``mech``, a state space's ``mechanics``), all modes at once: two real products
    with the (sparse) mass and deflection matrices, sums per body, direction and element."""
    M = mech.matrices.mass
    L = mech.matrices.deflection
    kk = mech.matrices.element_stiffness
    el_names = mech.matrices.element_names
    dofs = mech.dofs
    pr, pi = np.ascontiguousarray(shapes.real), np.ascontiguousarray(shapes.imag)
    # Re(φ̄ ⊙ Mφ) = φr ⊙ Mφr + φi ⊙ Mφi for real M: two real products
    ke = np.clip(pr * (M @ pr) + pi * (M @ pi), 0.0, None)
    tot = ke.sum(axis=0)
    tot[tot == 0] = 1.0
    ke = ke / tot[None, :]
    body_of, dir_of = zip(*(d.rsplit(".", 1) for d in dofs), strict=True)
    body_names, body_idx = np.unique(np.array(body_of), return_inverse=True)
    dir_names, dir_idx = np.unique(np.array(dir_of), return_inverse=True)
    # first-appearance order
    body_order = np.argsort([body_of.index(b) for b in body_names], kind="stable")
    dir_order = np.argsort([dir_of.index(d) for d in dir_names], kind="stable")
    ke_body = np.zeros((len(body_names), ke.shape[1]))
    np.add.at(ke_body, body_idx, ke)
    ke_dir = np.zeros((len(dir_names), ke.shape[1]))
    np.add.at(ke_dir, dir_idx, ke)
    Lr, Li = L @ pr, L @ pi
    se = kk[:, None] * (Lr * Lr + Li * Li)                            # (2 n_el, modes)
    bases = [re.sub(r"\[\d\]$", "", nm) for nm in el_names]
    base_names = list(dict.fromkeys(bases))
    where = {b: i for i, b in enumerate(base_names)}
    base_idx = np.array([where[b] for b in bases], dtype=int)
    se_el = np.zeros((len(base_names), se.shape[1]))
    if len(base_idx):
        np.add.at(se_el, base_idx, se[0::2] + se[1::2])
    s_tot = se_el.sum(axis=0)
    s_tot[s_tot == 0] = 1.0
    se_el = se_el / s_tot[None, :]
    return EnergyShares(tuple(dofs), tuple(str(body_names[i]) for i in body_order),
                        tuple(str(dir_names[i]) for i in dir_order), tuple(base_names),
                        ke, ke_body[body_order], ke_dir[dir_order], se_el)


class _Labeller:
    """The labels of many modes of one mechanical model (see :func:`modal_analysis`).

    The rules, for the kinetic-energy shares of a mode:

    1. a declared structure (``metadata.structures``, two or more segment bodies) holding
       at least 60 % of the energy: the structure's rigid, bending or torsion label;
    2. otherwise, with the segments of every structure merged under its name: one body
       holding ≥ 60 % (or the only body) gives ``"<body> <motion>"`` (the motion from the
       body's own shares per direction, the sway from its roll centre);
    3. else the partners are the bodies holding ≥ 15 % (or the four largest); the leading
       direction is the one of the largest share; three or more numbered members of one
       family with a leading direction ≥ 50 % give ``"<family>s <direction> (1+ 2− …)"``
       with the phase of each member; a leading direction below 50 % gives the largest
       body's motion ``"(coupled)"``; else ``"<partners> <direction>[ in (anti)phase]"``.

    The name tables (body of every DOF, merged structures, families) are built once; the
    orderings and thresholds are evaluated for all modes at once.
    """

    def __init__(self, mech):
        model = mech.matrices.model
        self.positions = {b.name: np.asarray(b.position) for b in model.bodies}
        self.structures = _declared_structures(model)
        self.dofs = tuple(mech.dofs)
        self.dof_index = {d: i for i, d in enumerate(self.dofs)}

    def labels(self, energies: EnergyShares, shapes: np.ndarray) -> list[str]:
        """One label per column of ``shapes`` (the modes of ``energies``)."""
        ke, kb, kd = (energies.kinetic_by_dof, energies.kinetic_by_body,
                      energies.kinetic_by_direction)
        bodies, directions = energies.bodies, energies.directions
        body_row = {b: i for i, b in enumerate(bodies)}
        k = ke.shape[1]
        zeros = np.zeros(k)
        # shares of the declared structures, summed in their members' order (as Python's
        # sum over the members would), and the first structure holding ≥ 60 % of each mode
        groups = [(g, mem) for g, mem in self.structures.items() if len(mem) >= 2]
        first_structure = np.full(k, -1)
        for gi, (_, members) in enumerate(groups):
            share = 0.0 + zeros
            for mname in members:
                share = share + (kb[body_row[mname]] if mname in body_row else zeros)
            first_structure[(first_structure < 0) & (share >= 0.6)] = gi
        # the bodies with every structure merged under its name (merge_structures)
        merged: dict[str, np.ndarray] = {b: kb[i] for i, b in enumerate(bodies)}
        for name, members in groups:
            total = 0.0 + zeros
            for mname in members:
                total = total + merged.pop(mname, zeros)
            merged[name] = total
        names = list(merged)
        row = {b: i for i, b in enumerate(names)}
        ms = np.array(list(merged.values())).reshape(len(names), k)
        # descending shares, ties in the merged order (a stable sort, as sorted() with the
        # key −share); the leading direction is the first largest (as max() of a dict)
        ranks = np.argsort(-ms, axis=0, kind="stable")
        n_partners = np.sum(ms >= 0.15, axis=0)
        d_top = np.argmax(kd, axis=0)
        families = _families(names)
        out = []
        for c in range(k):
            phi, kc = shapes[:, c], ke[:, c]
            if first_structure[c] >= 0:
                gname, members = groups[first_structure[c]]
                out.append(_structure_label(gname, members, self._share(kc),
                                            self._value(phi), self.positions))
                continue
            rank = ranks[:, c]
            top = names[rank[0]]
            if ms[rank[0], c] >= 0.6 or len(names) == 1:
                out.append(f"{top} {_body_motion(top, self._share(kc), self._value(phi))}")
                continue
            npart = int(n_partners[c])
            partners = [names[i] for i in rank[:npart if npart else 4]]
            d = directions[d_top[c]]
            dir_share = kd[d_top[c], c]
            words = DIRECTION_WORDS[d]
            family = _family(partners, families)
            value = self._value(phi)
            if family is not None and dir_share >= 0.5:
                fname, fmembers = family
                ref0 = value(f"{fmembers[0]}.{d}")
                signs = []
                for b in fmembers:
                    v = value(f"{b}.{d}")
                    ref = ref0 if abs(ref0) > 0 else v
                    share = ms[row[b], c] if b in row else 0.0
                    mark = "0" if share < 0.02 or abs(v) == 0 else (
                        "+" if np.real(v * np.conj(ref)) > 0 else "−")
                    signs.append(f"{_GROUP_RE.match(b).group(2)}{mark}")
                out.append(f"{fname}s {words} ({' '.join(signs)})")
                continue
            more = [f"+{len(partners) - 3}"] if len(partners) > 3 else []
            partners = natural_order(partners[:3]) + more
            phase = ""
            if len(partners) == 2:
                a, b = value(f"{partners[0]}.{d}"), value(f"{partners[1]}.{d}")
                if abs(a) > 0 and abs(b) > 0:
                    phase = " in phase" if np.real(a * np.conj(b)) > 0 else " in antiphase"
            if dir_share < 0.5:
                if top in self.structures:
                    what = _structure_label(top, self.structures[top], self._share(kc), value,
                                            self.positions)
                    out.append(f"{what} (coupled)")
                else:
                    out.append(f"{top} {_body_motion(top, self._share(kc), value)} (coupled)")
                continue
            out.append(f"{', '.join(partners)} {words}{phase}")
        return out

    def _share(self, column: np.ndarray):
        """The kinetic-energy share of a DOF by name (0 for a name that is no DOF)."""
        index = self.dof_index

        def share(name: str) -> float:
            i = index.get(name)
            return 0.0 if i is None else float(column[i])
        return share

    def _value(self, phi: np.ndarray):
        """The mode-shape component of a DOF by name (0 for a name that is no DOF)."""
        index = self.dof_index

        def value(name: str):
            i = index.get(name)
            return 0 if i is None else phi[i]
        return value


def _real_labels(mech, dofs, vr: np.ndarray, ridx: np.ndarray) -> list[str]:
    """Labels of the real (over-damped) eigenvalues ``ridx``: the DOF with the largest share
    of kinetic energy of the real shape, all at once."""
    if mech is None:
        return ["real"] * len(ridx)
    phi = np.real(_expand(mech.null_space, vr[np.ix_(mech.position_states, ridx)]))
    ke = np.clip(phi * (mech.matrices.mass @ phi), 0, None)
    tot = ke.sum(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        top = np.argmax(ke / np.where(tot > 0, tot, 1.0)[None, :], axis=0)
    return [f"{dofs[t]} (over-damped)" if s > 0 else "non-mechanical state"
            for t, s in zip(top.tolist(), tot.tolist(), strict=True)]


def _declared_structures(model: Model) -> dict[str, list[str]]:
    """Segmented (rigid-finite-element) structures declared in ``metadata.structures``:
    ``{name: [segment bodies in order]}`` (written by the library's RFE builder)."""
    raw = model.metadata.get("structures", {}) if model.metadata else {}
    names = {b.name for b in model.bodies}
    return {k: [b for b in v if b in names] for k, v in dict(raw).items()
            if isinstance(v, list | tuple)}


def _families(names: list[str]) -> dict[str, list[str]]:
    """Numbered bodies by family, each family's members in number order (stable)."""
    out: dict[str, list[str]] = {}
    for b in names:
        g = _group_of(b)
        if g is not None:
            out.setdefault(g[0], []).append(b)
    for members in out.values():
        members.sort(key=lambda b: _group_of(b)[1])
    return out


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


def _family(partners: list[str], families: dict[str, list[str]]):
    """``("wheelset", [wheelset_1, …])`` when three or more partners are numbered members of
    one family of bodies (all members listed, in number order; ``families`` from
    :func:`_families`), else ``None``."""
    if len(partners) < 3:
        return None
    keys = {(_group_of(b)[0] if _group_of(b) else None) for b in partners}
    if len(keys) != 1 or None in keys:
        return None
    (key,) = keys
    return key, families[key]


def _body_motion(body: str, share, value) -> str:
    """The motion of one body from its own shares per direction (``share(dof)``) and, for
    sway, the roll centre from its shape (``value(dof)``)."""
    own = {d: share(f"{body}.{d}") for d in DIRECTION_WORDS}
    tot = sum(own.values()) or 1.0
    y, rx = own["y"] / tot, own["rx"] / tot
    if y >= 0.15 and rx >= 0.15:
        # roll centre height above the CoG: u_y(h) = y − h·rx vanishes at h = y / rx.
        # Lower sway rolls about a centre below the CoG, upper sway about one above it
        # (Iwnicki (ed.), Handbook of Railway Vehicle Dynamics, CRC 2006, ch. 10).
        sy, srx = value(f"{body}.y"), value(f"{body}.rx")
        if abs(srx) > 0:
            h = float(np.real(sy / srx))
            return "lower sway" if h < 0 else "upper sway"
    top = sorted(own, key=lambda d: -own[d])
    if own[top[0]] / tot >= 0.5:
        return DIRECTION_WORDS[top[0]]
    return f"{DIRECTION_WORDS[top[0]]}/{DIRECTION_WORDS[top[1]]}"


def _structure_label(name, members, share_of, value, positions) -> str:
    """Label a mode of a segmented structure from the segments' translations and roll.

    The segments' own pitch and yaw rotations belong to bending, so they do not choose the
    direction; a motion linear along x is rigid (bounce/pitch, lateral/yaw, sway), anything
    else is bending (order from the number of nodes of a free–free beam) or torsion.
    """
    share = {d: sum(share_of(f"{m}.{d}") for m in members) for d in ("x", "y", "z", "rx")}
    d_top = max(share, key=share.get)
    xs = np.array([positions[m][0] for m in members])
    order = np.argsort(xs)
    xs = xs[order]

    def values(d):
        return np.array([value(f"{members[i]}.{d}") for i in order])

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
