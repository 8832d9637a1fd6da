"""Weakly coupled subsystems of a model, each solved alone.

The independent coordinates are split into groups whose mutual coupling
``|X_ij| / sqrt(X_ii X_jj)`` (X = mass, damping, stiffness in independent coordinates) stays
below a threshold (the connected components of the graph of stronger couplings); each group is
solved alone and the eigenvalue shifts caused by dropping the coupling are reported, the full
and split eigenvalues matched one to one by an optimal assignment.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linear_sum_assignment
from scipy.sparse.csgraph import connected_components

from ..equations.spectrum import zero_eigenvalues
from ..model import Model

__all__ = ["Subsystem", "SubsystemResult", "subsystems"]


@dataclass(frozen=True, eq=False)
class Subsystem:
    """A group of independent coordinates, weakly coupled to the rest.

    ``coupling`` is the largest ``|X_ij| / sqrt(X_ii X_jj)`` (X = mass, damping, stiffness)
    between a coordinate of this group and one outside (dimensionless).  ``eigenvalues`` are
    those of the group solved alone (1/s).
    """

    dofs: tuple[str, ...]
    coupling: float
    eigenvalues: np.ndarray
    label: str


@dataclass(frozen=True, eq=False)
class SubsystemResult:
    """Weakly coupled subsystems of a model and what dropping the coupling does.

    ``full_eigenvalues`` (1/s, sorted by modulus) are matched one to one to the union of the
    subsystems' eigenvalues; ``shift`` is ``|λ_split − λ_full| / |λ_full|`` per eigenvalue.
    """

    subsystems: tuple[Subsystem, ...]
    threshold: float
    full_eigenvalues: np.ndarray
    split_eigenvalues: np.ndarray
    shift: np.ndarray

    @property
    def max_shift(self) -> float:
        return float(self.shift.max(initial=0.0))

    def table(self) -> str:
        lines = [f"{len(self.subsystems)} subsystem(s) with coupling below {self.threshold:g}; "
                 f"largest relative eigenvalue shift when the coupling is dropped "
                 f"{self.max_shift:.2e}", ""]
        for k, s in enumerate(self.subsystems, start=1):
            lines.append(f"{k:3d}  {len(s.dofs):3d} DOFs  coupling {s.coupling:9.2e}  {s.label}")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {"threshold": self.threshold, "max_shift": self.max_shift,
                "subsystems": [{"dofs": list(s.dofs), "coupling": s.coupling,
                                "label": s.label} for s in self.subsystems]}


def _quadratic_eigs(M, B, C) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues of the first-order form and which of them are zero
    (railrig.equations.spectrum)."""
    n = M.shape[0]
    if n == 0:
        return np.zeros(0, complex), np.zeros(0, bool)
    Mi = np.linalg.solve(M, np.hstack([C, B]))
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Mi[:, :n], -Mi[:, n:]]])
    lam, zero, _ = zero_eigenvalues(A)
    return lam, zero


def subsystems(model: Model, threshold: float = 1e-6, speed: float | None = None,
               ) -> SubsystemResult:
    """Split the independent coordinates into weakly coupled groups and solve each alone.

    Parameters
    ----------
    model : Model
    threshold : float
        Coordinates ``i, j`` are joined when ``|X_ij| / sqrt(X_ii X_jj) > threshold`` for any
        of mass, damping, stiffness (dimensionless; a diagonal of zero uses the largest
        diagonal of that matrix).  ``0`` finds exactly decoupled groups.
    speed : float, optional
        m/s.

    Returns
    -------
    SubsystemResult

    Examples
    --------
    >>> import railrig
    >>> from railrig.analysis.coupling import subsystems
    >>> res = subsystems(railrig.load_model("coach"))
    >>> len(res.subsystems)   # vertical–longitudinal–pitch and lateral–yaw–roll
    2
    """
    from ..equations.assembly import assemble

    mats = assemble(model, speed=speed)
    red = mats.reduced
    mats_ = (red.mass, red.damping, red.stiffness)
    n = red.mass.shape[0]
    strength = np.zeros((n, n))
    for X in mats_:
        d = np.abs(np.diag(X)).astype(float)
        dmax = float(d.max(initial=0.0)) or 1.0
        d = np.where(d > 0, d, dmax)
        strength = np.maximum(strength, np.abs(X) / np.sqrt(np.outer(d, d)))
    np.fill_diagonal(strength, 0.0)
    graph = sp.csr_array(strength > threshold)
    ncomp, comp = connected_components(graph, directed=False)
    dofs = red.dofs
    subs = []
    split, split_zero = [], []
    for g in range(ncomp):
        idx = np.flatnonzero(comp == g)
        rest = np.flatnonzero(comp != g)
        coup = float(strength[np.ix_(idx, rest)].max(initial=0.0))
        ev, ez = _quadratic_eigs(*(X[np.ix_(idx, idx)] for X in mats_))
        split.append(ev)
        split_zero.append(ez)
        subs.append(Subsystem(tuple(dofs[i] for i in idx), coup, ev,
                              _group_label([dofs[i] for i in idx])))
    full, full_zero = _quadratic_eigs(*mats_)
    o = np.argsort(np.abs(full), kind="stable")
    full, full_zero = full[o], full_zero[o]
    sp_all = np.concatenate(split) if split else np.zeros(0, complex)
    sp_zero = np.concatenate(split_zero) if split_zero else np.zeros(0, bool)
    cost = np.abs(full[:, None] - sp_all[None, :])
    r, c = linear_sum_assignment(cost)
    matched = np.empty_like(full)
    matched[r] = sp_all[c]
    matched_zero = np.zeros(full.size, bool)
    matched_zero[r] = sp_zero[c]
    scale = np.abs(full)
    scale[full_zero] = 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        shift = np.where(scale > 0, np.abs(matched - full) / np.where(scale > 0, scale, 1.0),
                         0.0)
    # rigid-body zeros (a Jordan block, computed only to ~sqrt(eps)‖A‖) stay zeros: no shift
    shift[full_zero & matched_zero] = 0.0
    order = sorted(range(len(subs)), key=lambda k: -len(subs[k].dofs))
    return SubsystemResult(tuple(subs[k] for k in order), threshold, full, matched, shift)


def _group_label(dofs: list[str]) -> str:
    words = {"x": "longitudinal", "y": "lateral", "z": "vertical", "rx": "roll", "ry": "pitch",
             "rz": "yaw"}
    kinds = []
    for d in dofs:
        w = words.get(d.split(".")[-1], d)
        if w not in kinds:
            kinds.append(w)
    bodies = []
    for d in dofs:
        b = d.rsplit(".", 1)[0]
        if b not in bodies:
            bodies.append(b)
    who = ", ".join(bodies[:3]) + (f" +{len(bodies) - 3}" if len(bodies) > 3 else "")
    return "–".join(kinds) + f" ({who})"
