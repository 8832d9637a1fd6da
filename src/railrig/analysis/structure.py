"""Structure of a model: controllability, observability, Kalman decomposition, Gramians,
actuator and sensor ranking, weakly coupled subsystems.

The one place to import the structural analyses from; each is defined in its own module:

* :mod:`railrig.analysis.controllability`: the per-mode controllability/observability measure
  and verdict (:func:`structure_analysis`, :class:`StructureResult`), PBH, the Kalman
  decomposition and the orthogonal staircase;
* :mod:`railrig.analysis.gramians`: :func:`gramians` of a stable system;
* :mod:`railrig.analysis.placement`: :func:`rank_actuators`, :func:`rank_sensors`;
* :mod:`railrig.analysis.coupling`: :func:`subsystems`.
"""

from __future__ import annotations

from .controllability import (
    RANK_TOL,
    Balanced,
    KalmanDecomposition,
    ModeStructure,
    StructureResult,
    balance,
    combine_inputs,
    controllable_subspace,
    kalman_decomposition,
    pbh,
    staircase,
    structure_analysis,
)
from .coupling import Subsystem, SubsystemResult, subsystems
from .gramians import Gramians, gramians
from .placement import Ranking, rank_actuators, rank_sensors

__all__ = [
    "RANK_TOL",
    "Balanced",
    "ModeStructure",
    "KalmanDecomposition",
    "StructureResult",
    "Gramians",
    "Ranking",
    "Subsystem",
    "SubsystemResult",
    "balance",
    "combine_inputs",
    "controllable_subspace",
    "gramians",
    "kalman_decomposition",
    "pbh",
    "rank_actuators",
    "rank_sensors",
    "staircase",
    "structure_analysis",
    "subsystems",
]
