"""Where to put actuators and sensors: candidates ranked by the modal measures of chosen modes.

Each candidate actuator (an input column ``b``) is scored per mode by the modal controllability
``|wᴴ b| / (‖w‖ ‖b‖)`` (left eigenvector ``w``), each candidate sensor (an output row ``c``) by
the modal observability ``|c v| / (‖c‖ ‖v‖)`` (right eigenvector ``v``), both in the balanced
coordinates of :mod:`railrig.analysis.controllability`, whose per-mode verdict uses the same
measures; candidates are sorted by the weakest of the chosen modes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla

from ..equations.statespace import StateSpace, as_system
from ..errors import AnalysisError, InputError, check_labels
from ..model import Model
from .controllability import RANK_TOL
from .modal import modal_analysis
from .numerics import balancing_scale

__all__ = ["Ranking", "rank_actuators", "rank_sensors"]


@dataclass(frozen=True, eq=False)
class Ranking:
    """Candidate actuators or sensors ranked by how well they excite / see chosen modes.

    ``scores[name][mode_number]`` is the modal measure (0 … 1); candidates are sorted by the
    weakest of the chosen modes (``worst``; below :data:`RANK_TOL` counts as zero, a mode the
    candidate cannot reach), then by the mean.
    """

    kind: str  # "actuator" or "sensor"
    modes: tuple[int, ...]
    labels: tuple[str, ...]
    candidates: tuple[str, ...]
    scores: dict[str, dict[int, float]]

    def worst(self, name: str) -> float:
        return min(self.scores[name].values())

    def mean(self, name: str) -> float:
        return float(np.mean(list(self.scores[name].values())))

    def table(self) -> str:
        head = "  ".join(f"{f'mode {k}':>9}" for k in self.modes)
        lines = [f"{self.kind}s ranked by the weakest of modes "
                 + ", ".join(f"{k} ({lab})" for k, lab in zip(self.modes, self.labels,
                                                             strict=True)),
                 f"{'rank':>4}  {'candidate':30}  {'worst':>8}  {'mean':>8}  {head}"]
        for r, name in enumerate(self.candidates, start=1):
            vals = "  ".join(f"{self.scores[name][k]:9.2e}" for k in self.modes)
            lines.append(f"{r:4d}  {name:30}  {self.worst(name):8.2e}  {self.mean(name):8.2e}  "
                         f"{vals}")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "modes": list(self.modes), "labels": list(self.labels),
                "ranking": [{"candidate": c, "worst": self.worst(c), "mean": self.mean(c),
                             "scores": {str(k): v for k, v in self.scores[c].items()}}
                            for c in self.candidates]}


def _dof_candidates(system: StateSpace, kind: str) -> dict[str, np.ndarray]:
    mech = system.mechanics
    if mech is None:
        raise AnalysisError("candidates='dofs' needs a system built from a model")
    mats = mech.matrices
    red = mats.reduced
    N = red.null_space
    n = system.n_states
    out = {}
    chol = sla.cho_factor(red.mass)
    for i, dof in enumerate(mats.dofs):
        if kind == "actuator":
            col = np.zeros(n)
            col[mech.velocity_states] = sla.cho_solve(chol, N[i])
            unit = "moment" if dof.split(".")[-1].startswith("r") else "force"
            out[f"{unit} on {dof}"] = col
        else:
            row = np.zeros(n)
            row[mech.position_states] = N[i]
            out[f"displacement of {dof}"] = row
    return out


def _rank(system: StateSpace, modes, candidates, kind: str) -> Ranking:
    modal = modal_analysis(system)
    if modes is None:
        chosen = list(modal.modes)
    else:
        chosen = [modal.mode(k) for k in modes]
    if not chosen:
        raise AnalysisError(f"'{system.name}' has no oscillatory modes to rank {kind}s for")
    if candidates is None:
        if kind == "actuator":
            cand = {name: system.B[:, j] for j, name in enumerate(system.inputs)}
        else:
            cand = {name: system.C[i] for i, name in enumerate(system.outputs)}
    elif isinstance(candidates, str):
        if candidates != "dofs":
            raise InputError(f"candidates '{candidates}': expected 'dofs', a list of "
                             f"{'input' if kind == 'actuator' else 'output'} names or a dict")
        cand = _dof_candidates(system, kind)
    elif isinstance(candidates, dict):
        cand = {k: np.asarray(v, dtype=float) for k, v in candidates.items()}
    else:
        names = list(candidates)
        if kind == "actuator":
            pos = check_labels("input", names, system.inputs)
            cand = {nm: system.B[:, j] for nm, j in zip(names, pos, strict=True)}
        else:
            pos = check_labels("output", names, system.outputs)
            cand = {nm: system.C[i] for nm, i in zip(names, pos, strict=True)}
    s = balancing_scale(system.A)
    scores: dict[str, dict[int, float]] = {}
    for name, vec in cand.items():
        if vec.shape != (system.n_states,):
            raise InputError(f"candidate '{name}' has {vec.size} entries; expected one per "
                             f"state ({system.n_states})")
        vb = vec / s if kind == "actuator" else vec * s
        nv = np.linalg.norm(vb) or 1.0
        row = {}
        for m in chosen:
            if kind == "actuator":
                e = s * modal.left[:, m.index]
            else:
                e = modal.right[:, m.index] / s
            row[m.number] = float(abs(np.vdot(e, vb) if kind == "actuator" else vb @ e)
                                  / (np.linalg.norm(e) * nv))
        scores[name] = row
    def key(c):
        worst = min(scores[c].values())
        return (-(worst if worst > RANK_TOL else 0.0), -float(np.mean(list(scores[c].values()))))

    order = sorted(scores, key=key)
    return Ranking(kind, tuple(m.number for m in chosen), tuple(m.label for m in chosen),
                   tuple(order), scores)


def rank_actuators(source: Model | StateSpace, modes: list[int] | None = None,
                   candidates: list[str] | dict[str, np.ndarray] | str | None = None,
                   ) -> Ranking:
    """Rank candidate actuator locations by how well they excite chosen modes.

    Parameters
    ----------
    source : Model or StateSpace
    modes : list of int, optional
        Mode numbers (:func:`railrig.modal_analysis`); all oscillatory modes when ``None``.
    candidates : None, list of input names, dict or "dofs"
        ``None``: the system's inputs; a dict maps names to input columns ``b`` (one entry per
        state); ``"dofs"``: a unit force (moment) on each DOF of the model.

    Returns
    -------
    Ranking
        Score = modal controllability ``|wᴴ b| / (‖w‖ ‖b‖)`` in balanced coordinates.
    """
    return _rank(as_system(source), modes, candidates, "actuator")


def rank_sensors(source: Model | StateSpace, modes: list[int] | None = None,
                 candidates: list[str] | dict[str, np.ndarray] | str | None = None) -> Ranking:
    """Rank candidate sensor locations by how well they see chosen modes.

    As :func:`rank_actuators` with output rows ``c`` and the score ``|c v| / (‖c‖ ‖v‖)``;
    ``"dofs"`` means a displacement sensor on each DOF.
    """
    return _rank(as_system(source), modes, candidates, "sensor")
