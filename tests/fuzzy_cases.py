"""Hand-built fuzzy pattern diagnosers of known closed form, shared by the fuzzy tests."""

from __future__ import annotations

import functools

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


DAMPERS = [f"elements.secondary_{s}.c[2]" for s in ("1L", "1R", "2L", "2R")]


@functools.cache
def coach_on_stand():
    import railrig

    return railrig.load_model("coach-on-stand")


@functools.cache
def coach_damper_set() -> xr.Dataset:
    """A small dataset of the coach on its stand: the four secondary vertical dampers, 8
    operating conditions, 30–80 % lost, scatter on every healthy element; built once per
    test session (read-only: the tests select from it, never change it)."""
    from gallery import corner_feature_set
    from railrig import diagnosis as D

    coach = coach_on_stand()
    return D.build_dataset(coach, candidates=DAMPERS, n_conditions=8, severities=(0.3, 0.8),
                           healthy=3, seed=41, feature_set=corner_feature_set(coach),
                           tolerance=0.03, damper_drift=(-0.05, 0.05), gain_error=0.01)
