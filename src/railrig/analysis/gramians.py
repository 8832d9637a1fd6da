"""Controllability and observability Gramians of a stable system.

For an asymptotically stable system the infinite-horizon Gramians solve the Lyapunov equations
``A W_c + W_c Aᵀ + B Bᵀ = 0`` and ``Aᵀ W_o + W_o A + Cᵀ C = 0``
(``scipy.linalg.solve_continuous_lyapunov``); the Hankel singular values are
``sqrt(eig(W_c W_o))``.  The equations and their source are restated in
``docs/theory/controllability.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..equations.spectrum import require_asymptotic_stability
from ..equations.statespace import StateSpace, as_system
from ..model import Model

__all__ = ["Gramians", "gramians"]


@dataclass(frozen=True, eq=False)
class Gramians:
    """Controllability and observability Gramians of a stable system.

    ``A W_c + W_c Aᵀ + B Bᵀ = 0``, ``Aᵀ W_o + W_o A + Cᵀ C = 0``; units follow the states,
    inputs and outputs.  ``hankel_singular_values`` = ``sqrt(eig(W_c W_o))``, descending
    (invariant under state transformations).  ``states`` labels rows and columns.
    """

    controllability: np.ndarray
    observability: np.ndarray
    hankel_singular_values: np.ndarray
    states: tuple[str, ...]

    def to_dataset(self):
        import xarray as xr

        return xr.Dataset(
            {"controllability": (("state", "state_"), self.controllability),
             "observability": (("state", "state_"), self.observability),
             "hankel_singular_values": ("order", self.hankel_singular_values,
                                        {"units": "output units per input unit"})},
            coords={"state": list(self.states), "state_": list(self.states),
                    "order": np.arange(1, len(self.hankel_singular_values) + 1)})


def gramians(source: Model | StateSpace) -> Gramians:
    """Gramians of a stable system (see :class:`Gramians`).

    Raises
    ------
    AnalysisError
        If the system is not asymptotically stable by :mod:`railrig.equations.spectrum` (rigid-body,
        undamped or unstable modes; an eigenvalue within its rounding bound of the imaginary
        axis counts as on it): the infinite-horizon Gramians do not exist.
    """
    system = as_system(source)
    require_asymptotic_stability(system, "Gramians need an asymptotically stable system")
    A, B, C = system.A, system.B, system.C
    Wc = sla.solve_continuous_lyapunov(A, -B @ B.T)
    Wo = sla.solve_continuous_lyapunov(A.T, -C.T @ C)
    Wc, Wo = 0.5 * (Wc + Wc.T), 0.5 * (Wo + Wo.T)
    hsv = np.sqrt(np.clip(np.sort(np.linalg.eigvals(Wc @ Wo).real)[::-1], 0.0, None))
    return Gramians(Wc, Wo, hsv, system.states)
