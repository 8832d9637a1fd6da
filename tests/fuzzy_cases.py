"""Hand-built fuzzy pattern diagnosers of known closed form, shared by the fuzzy tests."""

from __future__ import annotations

import numpy as np
import xarray as xr

from railrig.diagnosis import FuzzyDiagnoser


def one_fault_diagnoser(mu: np.ndarray, residuals: np.ndarray, metric: str,
                        shrinkage: float = 0.5) -> FuzzyDiagnoser:
    """A pattern diagnoser with unit scatter and zero baseline (z = x), one fault whose
    curve is the single point ``mu`` at every factor, and the healthy class at 0."""
    p = mu.size
    fz = FuzzyDiagnoser(inference="pattern", metric=metric, shrinkage=shrinkage)
    fz.feature_names = [f"f{j}" for j in range(p)]
    fz.baseline = np.zeros((3, p))
    fz.sigma = np.ones(p)
    fz.smooth = np.ones(p, bool)
    fz.factors = (0.7, 0.5, 0.2)
    fz.curves = np.repeat(mu[None, None, :], 3, axis=1)
    fz.rules = [{"label": "damper", "path": "elements.x.damper", "features": [], "terms": [],
                 "weights": [], "sensitivity": list(map(float, mu))}]
    fz.healthy_residuals = residuals
    return fz


def as_dataset(X: np.ndarray) -> xr.Dataset:
    n, p = X.shape
    return xr.Dataset({"features": (("case", "feature"), X),
                       "payload_kg": ("case", np.zeros(n)), "speed_m_s": ("case", np.zeros(n))},
                      coords={"feature": [f"f{j}" for j in range(p)]})
