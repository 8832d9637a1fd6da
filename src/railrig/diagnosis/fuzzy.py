"""Fuzzy-logic diagnoser: membership functions and a readable rule base built from the model.

How it is built
---------------
1. *Normal behaviour.*  For every feature, the healthy training cases give a baseline that
   depends on the known operating condition (least squares in ``1, p, v`` with the payload
   ``p`` in 10 t and the speed ``v`` in 50 m/s; a quadratic baseline over-fits the few healthy
   cases of a small dataset) and the residual scatter ``σ_j``
   (operating variability, tolerances, noise and test error that the condition does not
   explain), measured on leave-one-condition-out residuals.  An observation becomes
   ``z_j = (x_j − baseline_j(p, v)) / σ_j``.
2. *Sensitivities from the model.*  For each fault candidate ``e`` the model is evaluated at the
   middle operating condition, healthy and with ``e`` at half its value:
   ``s_ej = Δx_j / σ_j`` is the expected shift of feature ``j`` in units of its scatter.
3. *Rules.*  Each candidate's rule uses its ``n_terms`` most sensitive features (symptoms
   present) and up to ``n_terms`` features that stay normal under it (``|s_ej| < 1``) but move
   by more than 3 σ under another candidate (symptoms absent, which tell similar faults
   apart)::

       IF energy:a_bogie_1_L_z:4-8Hz IS increased AND … AND energy:a_bogie_2_L_z:4-8Hz IS
       normal … THEN secondary_1L.c[2] IS faulty

   with the term ``increased`` if ``s_ej > 0``, else ``decreased``; a term's weight is
   ``|s_ej|`` (or the other candidate's shift for ``normal`` terms), capped at 10 σ.  One more
   rule says ``IF every rule feature IS normal THEN healthy``.
4. *Membership functions* on ``z`` (trapezoid shoulders, in σ): ``decreased`` 0 at ``z ≥ −1``,
   1 at ``z ≤ −3``; ``increased`` the mirror image; ``normal`` 1 for ``|z| ≤ 1``, 0 for
   ``|z| ≥ 3``.
5. *Inference.*  A rule's firing degree is the sensitivity-weighted mean of its terms'
   memberships (a compensatory AND: one noisy feature does not veto a rule); the confidences are
   the firing degrees normalised to sum 1.  The severity of a suspect is read from the
   projection ``α = Σ z_j s_ej / Σ s_ej²`` of the observation on its sensitivity pattern
   (``α = 1`` for the reference half loss), assuming the features are linear in
   ``ln(factor)``: ``severity = 1 − 0.5^α``, clipped to [0, 0.99].

Pattern inference (``inference="pattern"``)
-------------------------------------------
The rules above look at a few features each.  With many candidates (every spring and damper
of a vehicle) a few terms do not tell them apart, so the pattern inference uses every smooth
feature: the model gives each candidate's *fault curve* ``z_e(f)`` — the expected normalised
shift at the factors ``f`` of :func:`curve_factors` (exact features at the middle condition,
joined by straight segments) — and the rule of candidate ``e`` reads ``IF every feature j IS
about z_ej(f) THEN e IS faulty at severity 1 − f``, with Gaussian membership functions and
the product as AND.  Its firing degree is ``exp(−r_e²/2)``, ``r_e = min_f d(z, z_e(f))`` (the
distance from the observation to the nearest point of the curve; the severity is read at that
point); the healthy rule has ``r = d(z, 0)``.

*The curves cover the training set's candidate severity range* (its data card's
``severities``, ``[s_lo, s_hi]``: ``f`` from ``1 − s_lo`` to ``1 − s_hi``).  A curve
reaching milder faults than the training set holds (formerly from 25 % lost, against a
training range from 30 %) sits where drifted healthy elements are.

*The distance* (``metric``):

* ``"diagonal"``: ``d² = Σ_j (z_j − z_ej)²``, memberships ``exp(−(z_j − z_ej)²/2)`` per
  feature: the features taken as independent, each with its healthy scatter ``σ_j``.
* ``"whitened"``: ``d² = (z − z_e)ᵀ Σ⁻¹ (z − z_e)``, the Mahalanobis distance (P. C.
  Mahalanobis, Proc. Nat. Inst. Sci. India 2 (1936) 49–55) under ``Σ``, the Ledoit–Wolf
  shrinkage estimate (J. Multivariate Analysis 88 (2004) 365–411, eq. 14) of the covariance
  of the healthy cases' leave-one-condition-out residuals ``z`` (:func:`healthy_whitener`;
  computed as ``‖W z − W z_e‖`` with ``W = Σ^(−1/2)``, so the curves and the pairs below are
  the same geometry in whitened coordinates).  For Gaussian classes with a common covariance
  and equal priors, ``exp(−d²/2)`` normalised is the Bayes posterior (R. O. Duda, P. E.
  Hart, D. G. Stork, *Pattern Classification*, 2nd ed., Wiley 2001, §2.6.2).  The features
  of a test are strongly correlated (the healthy residuals of the coach's 832 features have
  a participation ratio ``(Σλ)²/Σλ²`` of their correlation eigenvalues of 7.4): the diagonal
  distance counts one deviation many times, its ``r²`` differences are far too large, and one
  common drift of every damper moves a healthy vehicle most of the way towards a mild
  primary-damper fault, which the whitened distance knows as healthy scatter.
* ``"shrunk"``: the Mahalanobis distance under the healthy residuals' second-moment matrix
  shrunk towards its diagonal, ``Σ(λ) = (1 − λ) S + λ diag(S)`` (J. Schäfer, K. Strimmer,
  Stat. Appl. Genet. Mol. Biol. 4 (2005) art. 32, target "D"; :func:`shrunk_whitener`),
  ``λ`` = ``shrinkage`` given (``λ = 1`` is the diagonal distance).  Not chosen by
  ``"auto"``: measured on two vehicles, no ``λ`` located or calibrated better than the two
  above in the cross-fitting, though the metric choice's own folds favoured it.
* ``"auto"``: the one of diagonal and whitened with the smaller cross-validated negative
  log-likelihood of the training cases' labels (single faults and healthy, each distance at
  its best calibration, temperature and healthy offset as below;
  :data:`METRIC_FOLDS` folds by operating condition, the normal behaviour
  refitted without the fold), with the one-standard-error rule (T. Hastie, R. Tibshirani,
  J. Friedman, *The Elements of Statistical Learning*, 2nd ed., Springer 2009, §7.10):
  whitened only where it is better than diagonal by more than the standard error of the
  paired difference.  A covariance from few healthy conditions does not hold for the fault
  classes (their shifts change with the operating condition, which the curves at one
  condition do not model), which the log-likelihood shows.

*Double faults*: for every pair ``(a, b)`` the features are modelled as ``α s_a + β s_b``
(the shifts at half value, added: the linearisation), ``α, β ≥ 0`` by least squares in the
same distance, and the rule ``a+b`` fires with ``exp(−(r_ab² + P)/2)``.  The penalty ``P``
keeps a pair from explaining a single fault's scatter; it is fitted on the training set: the
largest gain ``r_true² − min_ab r_ab²`` of the best pair over the true single-fault rule
among the training set's single-fault cases, and at least 9 (one 3-σ feature).  A pair
therefore wins only where it explains more than a second pattern ever explained of a single
fault in training.  The confidences are the firing degrees normalised to sum 1; their
calibration (:func:`railrig.diagnosis.calibrate`, or the protocol's cross-fitting) turns
``−r²/2`` into ``−r²/(2T)`` and adds a log-prior offset ``b`` to the healthy rule only
(:func:`railrig.diagnosis.protocol.fit_temperature_offset`; C. Guo, G. Pleiss, Y. Sun,
K. Q. Weinberger, ICML 2017, §4.2, vector scaling with one bias): the healthy rule's
distance is to a point (``‖z‖``), each fault's to the nearest point of a curve fitted along
it, so the two kinds of distance have different offsets, which one temperature cannot
absorb.

*The rule likelihood* (``tail``, ``ν`` in σ²): with ``ν`` finite the rules fire with the
Student-t likelihood instead of the Gaussian one, log firing degree ``−g_ν(r²)/2``,
``g_ν(r²) = ν ln(1 + r²/ν)`` (:func:`tail_distance`), and the pair rules with
``−(g_ν(r_ab²) + P_ν)/2``, the penalty ``P_ν`` fitted as above in ``g_ν`` units (at least
``g_ν(9)``).  The multivariate t density with identity scale has ``ln p = const −
((ν + d)/2) ln(1 + r²/ν)`` (K. L. Lange, R. J. A. Little, J. M. G. Taylor, "Robust
statistical modeling using the t distribution", JASA 84 (1989) 881–896;
:func:`student_t_log_density`), which is ``−((ν + d)/(2ν)) g_ν(r²)``: the factor, one for
every rule, is absorbed by the calibration's temperature, so ``d`` need not be known;
``ν → ∞`` gives back ``−r²/2``.  ``g_ν`` grows like ``ν ln r²`` for ``r² ≫ ν``: a misfit
dominated by model error (scatter, nonlinearity) weighs less than in the Gaussian rule.
``ν`` is chosen by the protocol's cross-fitting (:func:`fuzzy_trainer`, ``tail="auto"``):
each ``ν`` of :data:`TAIL_GRID` and ∞ at its own calibration (temperature and healthy
offset) and pair penalty, the out-of-fold log-loss compared with the one-standard-error
rule towards ``ν = ∞`` (:func:`choose_tail`).

*Top-label calibration* (pattern inference, set by the protocol's cross-fitting): after the
temperature and healthy offset, the top confidence ``c`` alone is mapped to
``c' = σ(w·[1, ℓ, t, t ℓ])``, ``ℓ = ln(c/(1 − c))``, ``t`` the diagnoser's own severity
estimate ``ŝ`` (the lost fraction at the nearest point of the best-scoring single-fault
curve) mapped linearly from the curves' severity range ``[s_lo, s_hi]`` to ``[−1, 1]`` and
clipped; the other suspects are rescaled by ``(1 − c')/(1 − c)`` and the order of the
suspects is kept exactly; an answer naming a pair keeps its confidence (``ŝ`` is a
single-fault severity) (:func:`railrig.diagnosis.protocol.top_label_map`; fitted and
chosen by :func:`railrig.diagnosis.protocol.choose_top_label`).  Where the held folds support
it, the answers naming healthy have a map of their own, ``σ(v·[1, ℓ, u, u ℓ])`` with ``u`` the
severity at the nearest point of the best single-fault curve *extended to the healthy point*
(``z = 0`` at severity 0), mapped from ``[0, s_lo]`` to ``[−1, 1]`` and clipped: how far the
case has gone from healthy towards that fault (``t`` is at the mildest end of the curve for
nearly every case called healthy and says nothing of them).  Measured reason: one
temperature fitted on a 30–80 % severity mixture leaves the top confidence of the
mid-severity and healthy cases too low, and a calibration of all logits by ``ŝ`` changes
the order of the suspects.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ..errors import InputError
from ..model import Model
from .evaluation import FORMAT, Diagnosis, RecordingDiagnoser, Suspect, temper
from .faults import HEALTHY, Fault, OperatingCondition, Scenario
from .features import FeatureSet, expected_features

__all__ = ["FuzzyDiagnoser", "trapezoid", "membership", "curve_factors",
           "healthy_whitener", "shrunk_whitener", "fuzzy_trainer", "METRICS",
           "tail_distance", "student_t_log_density", "choose_tail", "TAIL_GRID"]

REFERENCE_FACTOR = 0.5  # the sensitivities are shifts at half the nominal value
PATTERN_FACTORS = (0.75, 0.6, 0.5, 0.35, 0.2, 0.1)  # points of each fault curve
METRICS = ("auto", "diagonal", "whitened", "shrunk")  # distance of the pattern inference
METRIC_FOLDS = 3  # folds by operating condition of the metric choice (metric="auto")
PAIR_PENALTY = 9.0  # σ²: the least a second fault must explain more than one (a 3-σ feature)
WEIGHT_CAP = 10.0  # σ: no single (e.g. a peak that jumps between modes) feature dominates a rule
TERMS = ("decreased", "normal", "increased")
TAIL_DEFAULT: float | str = "auto"  # fuzzy_trainer's ν: searched by the cross-fitting
# ν (σ²) of the Student-t rule likelihood searched by the cross-fitting (a log grid, 1 to
# 10⁴ in steps of √10) and ∞, the Gaussian rule
TAIL_GRID = (*(float(10 ** (k / 2)) for k in range(8, -1, -1)),)


def tail_distance(r2: np.ndarray, nu: float) -> np.ndarray:
    """``g_ν(r²) = ν ln(1 + r²/ν)``, the squared distance of the Student-t rule likelihood
    (``g_∞(r²) = r²``, the Gaussian rule; ``g_ν(r²) ≤ r²``, growing like ``ν ln r²`` for
    ``r² ≫ ν``).  ``r²`` = ∞ stays ∞."""
    r2 = np.asarray(r2, float)
    if not nu > 0:
        raise InputError(f"the tail parameter nu must be > 0 (inf: Gaussian), got {nu}")
    if np.isinf(nu):
        return r2.copy()
    with np.errstate(invalid="ignore"):
        return np.where(np.isinf(r2), np.inf, nu * np.log1p(r2 / nu))


def student_t_log_density(r2: np.ndarray, nu: float, dim: int) -> np.ndarray:
    """Log density of the ``dim``-variate Student-t distribution with ``ν`` degrees of
    freedom and identity scale at squared distance ``r²`` from its centre,
    ``ln Γ((ν + d)/2) − ln Γ(ν/2) − (d/2) ln(νπ) − ((ν + d)/2) ln(1 + r²/ν)``
    (K. L. Lange, R. J. A. Little, J. M. G. Taylor, JASA 84 (1989) 881–896, eq. 1);
    ``ν = ∞``: the Gaussian ``−(d/2) ln 2π − r²/2``."""
    from scipy.special import gammaln

    r2 = np.asarray(r2, float)
    d = float(dim)
    if np.isinf(nu):
        return -0.5 * d * np.log(2 * np.pi) - 0.5 * r2
    return (gammaln(0.5 * (nu + d)) - gammaln(0.5 * nu) - 0.5 * d * np.log(nu * np.pi)
            - 0.5 * (nu + d) * np.log1p(r2 / nu))


def trapezoid(x: np.ndarray, a: float, b: float, c: float, d: float) -> np.ndarray:
    """Trapezoidal membership: 0 below ``a``, rising to 1 at ``b``, 1 to ``c``, 0 at ``d``
    (``a ≤ b ≤ c ≤ d``; infinite ends make shoulders)."""
    x = np.asarray(x, float)
    up = np.ones_like(x) if b == a else np.clip((x - a) / (b - a), 0, 1)
    down = np.ones_like(x) if d == c else np.clip((d - x) / (d - c), 0, 1)
    return np.minimum(up, down)


def membership(term: str, z: np.ndarray) -> np.ndarray:
    """Membership of the normalised deviation ``z`` (in σ) in a linguistic term."""
    inf = np.inf
    if term == "decreased":
        return trapezoid(-np.asarray(z), 1.0, 3.0, inf, inf)
    if term == "increased":
        return trapezoid(z, 1.0, 3.0, inf, inf)
    if term == "normal":
        return trapezoid(np.abs(z), -inf, -inf, 1.0, 3.0)
    raise InputError(f"unknown fuzzy term '{term}'; expected one of {', '.join(TERMS)}")


def _design(payload_kg: np.ndarray, speed_m_s: np.ndarray) -> np.ndarray:
    p = np.atleast_1d(np.asarray(payload_kg, float)) / 1e4
    v = np.atleast_1d(np.asarray(speed_m_s, float)) / 50.0
    return np.column_stack([np.ones_like(p), p, v])


def curve_factors(severities: Sequence[float] | None) -> tuple[float, ...]:
    """Points ``f`` (remaining fraction of the nominal value) of the fault curves: the
    candidate severity range ``[s_lo, s_hi]`` of the training set gives ``f`` from
    ``1 − s_lo`` down to ``1 − s_hi``, with the points of :data:`PATTERN_FACTORS` and
    :data:`REFERENCE_FACTOR` that lie inside; no range given: :data:`PATTERN_FACTORS`."""
    if not severities:
        return PATTERN_FACTORS
    s = [float(v) for v in severities]
    if not all(0.0 < v < 1.0 for v in s):
        raise InputError(f"candidate severities must lie in (0, 1), got {list(severities)}")
    lo, hi = round(1.0 - max(s), 12), round(1.0 - min(s), 12)
    inner = [f for f in (*PATTERN_FACTORS, REFERENCE_FACTOR) if lo + 1e-9 < f < hi - 1e-9]
    return tuple(float(f) for f in sorted({hi, lo, *inner}, reverse=True))


def healthy_whitener(residuals: np.ndarray) -> np.ndarray:
    """Symmetric inverse square root ``Σ^(−1/2)`` of the Ledoit–Wolf shrinkage estimate
    ``Σ = (1 − δ) S + δ μ I`` of the covariance of ``residuals`` (cases × features; O.
    Ledoit, M. Wolf, J. Multivariate Analysis 88 (2004) 365–411, eq. 14): with
    ``W = Σ^(−1/2)``, ``‖W (a − b)‖² = (a − b)ᵀ Σ⁻¹ (a − b)``, the squared Mahalanobis
    distance."""
    from sklearn.covariance import LedoitWolf

    R = np.atleast_2d(np.asarray(residuals, float))
    if R.shape[0] < 2:
        raise InputError("the whitened distance needs at least 2 healthy residuals")
    cov = LedoitWolf().fit(R).covariance_
    w, V = np.linalg.eigh(0.5 * (cov + cov.T))
    return (V / np.sqrt(np.maximum(w, w.max() * 1e-12))) @ V.T


def shrunk_whitener(residuals: np.ndarray, shrinkage: float) -> np.ndarray:
    """Whitener ``W`` (``W Wᵀ = Σ(λ)⁻¹``, so ``‖(a − b) W‖² = (a − b) Σ⁻¹ (a − b)ᵀ`` for
    row vectors) of the healthy residual second-moment matrix shrunk towards its diagonal,
    ``Σ(λ) = (1 − λ) S + λ diag(S)``, ``S = RᵀR/n`` (J. Schäfer, K. Strimmer, Stat. Appl.
    Genet. Mol. Biol. 4 (2005) art. 32, target "D": the correlations shrunk towards 0, the
    variances kept).  The residuals are in units of their own rms ``σ_j``, so
    ``diag(S) = 1`` and ``λ = 1`` is the diagonal distance.

    With ``D = diag(S)``, ``Σ = D^(1/2) A D^(1/2)``, ``A = λ I + (1 − λ) Ṽ s̃² Ṽᵀ`` from the
    thin SVD ``R D^(−1/2)/√n = Ũ s̃ Ṽᵀ``, and ``A^(−1/2) = λ^(−1/2) (I − Ṽ Ṽᵀ) + Ṽ diag((λ +
    (1 − λ) s̃²)^(−1/2)) Ṽᵀ`` (outside the span of the residuals ``A`` has eigenvalue
    ``λ``); ``W = D^(−1/2) A^(−1/2)``."""
    R = np.atleast_2d(np.asarray(residuals, float))
    lam = float(shrinkage)
    if not 0.0 < lam <= 1.0:
        raise InputError(f"shrinkage must be in (0, 1], got {shrinkage}")
    if R.shape[0] < 2:
        raise InputError("the shrunk distance needs at least 2 healthy residuals")
    d = np.maximum(np.mean(R ** 2, axis=0), 1e-300)
    _, sv, Vt = np.linalg.svd(R / np.sqrt(d) / np.sqrt(R.shape[0]), full_matrices=False)
    keep = sv > sv.max() * 1e-10
    V, sv = Vt[keep].T, sv[keep]
    root = np.eye(R.shape[1]) / np.sqrt(lam) + (V * ((lam + (1 - lam) * sv ** 2) ** -0.5
                                                    - lam ** -0.5)) @ V.T
    return root / np.sqrt(d)[:, None]


def _normal_behaviour(X: np.ndarray, D: np.ndarray, groups: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Baseline coefficients, scatter ``σ`` and the leave-one-group-out residuals of the
    healthy cases ``X`` (design ``D``, operating-condition groups ``groups``)."""
    coef, *_ = np.linalg.lstsq(D, X, rcond=None)
    # scatter from leave-one-group-out residuals: the baseline is judged on operating
    # conditions it was not fitted to, as it will be used
    resid = np.empty_like(X)
    for g in np.unique(groups):
        out = groups == g
        c_g, *_ = np.linalg.lstsq(D[~out], X[~out], rcond=None)
        resid[out] = X[out] - D[out] @ c_g
    sigma = np.sqrt(np.mean(resid ** 2, axis=0))
    floor = 1e-3 * np.maximum(np.abs(X).mean(axis=0), 1e-12)  # no division by ~0
    return coef, np.maximum(sigma, floor), resid


def _nearest_on_curves(zs: np.ndarray, C: np.ndarray, facs: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Squared distance of each row of ``zs`` to each polyline ``C[r]`` (points at the
    factors ``facs``) and the severity ``1 − f`` at the nearest point, (cases, curves)."""
    n_case, n_rule = zs.shape[0], C.shape[0]
    r2 = np.full((n_case, n_rule), np.inf)
    sev = np.zeros((n_case, n_rule))
    if len(facs) == 1:  # one severity: the curve is a point
        r2 = np.sum((zs[:, None, :] - C[None, :, 0, :]) ** 2, axis=2)
        return r2, np.full((n_case, n_rule), 1.0 - facs[0])
    for r in range(n_rule):
        for k in range(len(facs) - 1):
            a, b = C[r, k], C[r, k + 1]
            d = b - a
            dd = float(d @ d)
            t = np.clip(((zs - a) @ d) / dd, 0.0, 1.0) if dd > 0 else np.zeros(n_case)
            pt = a[None, :] + t[:, None] * d[None, :]
            q = np.sum((zs - pt) ** 2, axis=1)
            better = q < r2[:, r]
            r2[:, r] = np.where(better, q, r2[:, r])
            sev[:, r] = np.where(better, 1 - (facs[k] + t * (facs[k + 1] - facs[k])),
                                 sev[:, r])
    return r2, sev


class FuzzyDiagnoser(RecordingDiagnoser):
    """Rule-based diagnoser (see the module docstring).

    Parameters
    ----------
    n_terms : int
        Features per rule.
    temperature : float
        Calibration temperature of the confidences (1: none).
    inference : {"rules", "pattern"}
        A few terms per rule, or every smooth feature against each fault curve.
    metric : {"diagonal", "whitened", "shrunk", "auto"}
        Distance of the pattern inference (see the module docstring); ``"auto"`` chooses
        diagonal or whitened in :meth:`fit` by cross-validation on the training set.
    shrinkage : float
        Intensity ``λ`` in (0, 1] of the ``"shrunk"`` distance (:func:`shrunk_whitener`).
    """

    kind = "fuzzy"
    _built = "built on"

    def __init__(self, n_terms: int = 3, temperature: float = 1.0, inference: str = "rules",
                 metric: str = "diagonal", shrinkage: float = 0.5):
        if inference not in ("rules", "pattern"):
            raise InputError(f"inference must be 'rules' or 'pattern', got {inference!r}")
        if metric not in METRICS:
            raise InputError(f"metric must be one of {', '.join(METRICS)}, got {metric!r}")
        if not 0.0 < float(shrinkage) <= 1.0:
            raise InputError(f"shrinkage must be in (0, 1], got {shrinkage}")
        self.inference = inference
        self.metric = metric  # after fit(): "diagonal", "whitened" or "shrunk"
        self.shrinkage = float(shrinkage)  # λ of the "shrunk" distance
        self.metric_nll: dict[str, float] = {}  # cross-validated NLL of each (metric="auto")
        self.curves: np.ndarray | None = None  # (n_rules, n_factors, n_features), pattern
        self.factors: tuple[float, ...] = PATTERN_FACTORS  # points of the fault curves
        self.healthy_residuals: np.ndarray | None = None  # (cases, smooth features), in σ
        self._whitener: np.ndarray | None = None
        self._curves_t: np.ndarray | None = None
        self.n_terms = int(n_terms)
        self.temperature = float(temperature)  # calibration, see railrig.diagnosis.calibrate
        # log-prior offset of the healthy class after the temperature (calibration)
        self.healthy_offset = 0.0
        # top-label calibration (pattern inference): {"weights": w (4), "cap": c_max[,
        # "healthy": the healthy answers' map]} of railrig.diagnosis.protocol.apply_top_label,
        # or None; and the held-fold log-losses of its choice
        self.top_label: dict[str, Any] | None = None
        self.top_label_loss: dict[str, float] = {}
        self.feature_names: list[str] = []
        self.feature_set: dict[str, Any] | None = None
        self.baseline: np.ndarray | None = None  # (3, n_features)
        self.sigma: np.ndarray | None = None
        self.rules: list[dict[str, Any]] = []
        self.reference: dict[str, float] = {}
        self.pair_penalty = PAIR_PENALTY  # σ², fitted by fit() for the pattern inference
        self.tail = np.inf  # ν (σ²) of the Student-t rule likelihood; ∞: Gaussian rules
        self.tail_nll: dict[str, float] = {}  # out-of-fold log-loss of each ν searched
        # (r_true², min_pair r_ab²) of the training single faults: the penalty at any ν
        self._pair_gains: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def labels(self) -> list[str]:
        return [r["label"] for r in self.rules] + [HEALTHY]

    @property
    def supports_top_label(self) -> bool:
        """Whether the cross-fitting may fit a top-label calibration (pattern inference)."""
        return self.inference == "pattern"

    def calibration_covariate(self, ds: xr.Dataset) -> np.ndarray:
        """The covariates ``[t, u]`` in ``[−1, 1]`` of the top-label calibration of each case
        of ``ds`` (module docstring), from the diagnoser's output only, shape (cases, 2)."""
        if self.inference != "pattern":
            raise InputError("the top-label calibration needs the pattern inference")
        z = self._dataset_z(ds)
        logit, sev, _ = self._pattern_logits(z)
        return self._covariates(z, logit, sev)

    def _covariates(self, z: np.ndarray, logit: np.ndarray, sev: np.ndarray) -> np.ndarray:
        """``[t, u]`` of each case (:meth:`calibration_covariate`), both taken on the
        best-scoring single-fault curve."""
        n = len(self.rules)
        if n == 0:
            return np.zeros((logit.shape[0], 2))
        best = np.argmax(logit[:, :n], axis=1)
        return np.column_stack([self._severity_covariate(best, sev),
                                self._departure_covariate(z, best)])

    def _departure_covariate(self, z: np.ndarray, best: np.ndarray) -> np.ndarray:
        """``u``: the severity ``ŝ₀`` at the nearest point of the best-scoring single-fault
        curve extended to the healthy point (``z = 0`` at severity 0, the baseline), mapped
        from ``[0, s_lo]`` to ``[−1, 1]`` and clipped; how far the case has gone from healthy
        towards that fault, the covariate of the healthy answers; ``best`` the column of the
        best-scoring single fault of each case."""
        n = len(self.rules)
        zs, C = self._coordinates(z)
        C0 = np.concatenate([np.zeros((n, 1, C.shape[2])), C], axis=1)
        _, s0 = _nearest_on_curves(zs, C0, np.array([1.0, *self.factors]))
        lo = 1.0 - max(self.factors)
        return np.clip(2.0 * s0[np.arange(best.size), best] / lo - 1.0, -1.0, 1.0)

    def _severity_covariate(self, best: np.ndarray, sev: np.ndarray) -> np.ndarray:
        """``t``: the severity estimate ``ŝ`` of the best-scoring single fault ``best``,
        mapped from the curves' range ``[s_lo, s_hi]`` to ``[−1, 1]`` and clipped."""
        if len(self.factors) < 2:
            return np.zeros(best.size)
        s_hat = sev[np.arange(sev.shape[0]), best]
        lo, hi = 1.0 - max(self.factors), 1.0 - min(self.factors)
        return np.clip(2.0 * (s_hat - 0.5 * (lo + hi)) / (hi - lo), -1.0, 1.0)

    def fit(self, train: xr.Dataset, model: Model,
            candidates: Sequence[str] | None = None) -> FuzzyDiagnoser:
        """Build baseline, scatter and rules from healthy training cases and the model.

        Parameters
        ----------
        train : xarray.Dataset
            Labelled dataset (only its healthy cases and its data card are used).
        model : Model
            The nominal model the dataset was made from (for the sensitivities).
        candidates : sequence of str, optional
            Fault paths; default the data card's candidates.
        """
        from .dataset import card_of

        card = card_of(train)
        fs = FeatureSet.from_dict(card["feature_set"])
        self.feature_set = card["feature_set"]
        self.feature_names = [str(v) for v in train["feature"].values]
        healthy = np.array([str(v) == HEALTHY for v in train["label"].values])
        if healthy.sum() < 8:
            raise InputError(f"the fuzzy diagnoser needs at least 8 healthy training cases to "
                             f"learn normal behaviour, got {int(healthy.sum())}")
        X = train["features"].values[healthy]
        D = _design(train["payload_kg"].values[healthy], train["speed_m_s"].values[healthy])
        groups = train["group"].values[healthy]
        self.baseline, self.sigma, resid = _normal_behaviour(X, D, groups)
        p_mid = float(np.median(train["payload_kg"].values))
        v_mid = float(np.median(train["speed_m_s"].values))
        self.reference = {"payload_kg": p_mid, "speed_m_s": v_mid}
        cond = OperatingCondition(payload_kg=p_mid, speed_m_s=v_mid)
        inst = fs.instrument(model)
        f0 = expected_features(inst, Scenario((), cond), fs).values
        # the fault curves cover the candidate severity range the training set was drawn
        # from: a curve reaching milder faults than trained on sits on drifted healthy cases
        self.factors = curve_factors(card.get("severities")) if self.inference == "pattern" \
            else PATTERN_FACTORS
        paths = list(candidates or card["candidates"])
        sens = []
        curves = []
        for path in paths:
            f1 = expected_features(inst, Scenario((Fault(path, REFERENCE_FACTOR),), cond),
                                   fs).values
            sens.append((path, (f1 - f0) / self.sigma))
            if self.inference == "pattern":
                curves.append([(f1 - f0) / self.sigma if f == REFERENCE_FACTOR else
                               (expected_features(inst, Scenario((Fault(path, f),), cond),
                                                  fs).values - f0) / self.sigma
                               for f in self.factors])
        self.curves = np.array(curves) if curves else None
        S = np.abs(np.array([s for _, s in sens]))
        self.rules = []
        # identified peaks can jump from one mode to the next as the condition changes: they
        # are left to the neural network and kept out of the rules
        smooth = np.array([not n.startswith("peak_") for n in self.feature_names])
        S[:, ~smooth] = 0.0
        for k, (path, s) in enumerate(sens):
            s = np.where(smooth, s, 0.0)
            top = [int(j) for j in np.argsort(-np.abs(s), kind="stable")[: self.n_terms]]
            # symptoms that stay normal under this fault but move under another one
            others = np.max(np.delete(S, k, axis=0), axis=0) if len(sens) > 1 else 0 * s
            quiet = np.flatnonzero((np.abs(s) < 1.0) & (others > 3.0))
            quiet = [int(j) for j in quiet[np.argsort(-others[quiet], kind="stable")]
                     [: self.n_terms]]
            self.rules.append({
                "label": path.split(".", 1)[1], "path": path,
                "features": top + quiet,
                "terms": ["increased" if s[j] > 0 else "decreased" for j in top]
                + ["normal"] * len(quiet),
                "weights": [float(min(abs(s[j]), WEIGHT_CAP)) for j in top]
                + [float(min(others[j], WEIGHT_CAP)) for j in quiet],
                "sensitivity": [float(v) for v in s]})
        self.smooth = smooth
        self.pair_penalty = PAIR_PENALTY
        self.healthy_residuals = (resid / self.sigma)[:, smooth]
        self._whitener = self._curves_t = None
        if self.inference == "rules" and self.metric == "auto":
            self.metric = "diagonal"  # the rules use no distance: nothing to choose
        if self.inference == "pattern":
            if self.metric == "auto":
                self.metric, self.metric_nll = self._choose_metric(train)
            self.pair_penalty = self._fitted_pair_penalty(train)
        return self

    def set_tail(self, nu: float) -> FuzzyDiagnoser:
        """Use the Student-t rule likelihood with ``ν = nu`` (σ²; ∞: Gaussian) and refit the
        pair penalty in its units (needs the fitted diagnoser's training gains)."""
        nu = float(nu)
        tail_distance(np.zeros(1), nu)  # checks ν > 0
        self.tail = nu
        if self._pair_gains is not None:
            self.pair_penalty = self._penalty_at(nu)
        return self

    def _penalty_at(self, nu: float) -> float:
        """The pair penalty at ``ν``: ``max(g_ν(9), max (g_ν(r_true²) − g_ν(min r_ab²)))``
        over the training single faults (module docstring)."""
        floor = float(tail_distance(np.array(PAIR_PENALTY), nu))
        if self._pair_gains is None:
            return floor
        rt, rp = self._pair_gains
        gain = tail_distance(rt, nu) - tail_distance(rp, nu)
        gain = gain[np.isfinite(gain)]
        return float(max(floor, gain.max())) if gain.size else floor

    def _choose_metric(self, train: xr.Dataset) -> tuple[str, dict[str, float]]:
        """The distance (diagonal or whitened) with the smaller cross-validated negative
        log-likelihood of the training cases' true labels (single faults and healthy), each
        at its best calibration (temperature and healthy offset,
        :func:`~railrig.diagnosis.protocol.fit_temperature_offset`, as the cross-fitting
        calibrates): the operating-condition groups are split into :data:`METRIC_FOLDS`
        folds; per fold the normal behaviour (baseline, σ, healthy residual covariance) is
        refitted without the fold, the model's fault shifts are rescaled to the fold's σ,
        and the fold's cases are scored.  Fewer than two groups of healthy cases per fold:
        diagonal."""
        from .protocol import calibrated_log_confidence, fit_temperature_offset

        labels = [str(v) for v in train["label"].values]
        known = self.labels
        rows = np.array([k for k, lb in enumerate(labels) if lb in known])
        truth = np.array([known.index(labels[k]) for k in rows])
        groups = train["group"].values[rows]
        F = train["features"].values[rows]
        Dall = _design(train["payload_kg"].values[rows], train["speed_m_s"].values[rows])
        healthy = truth == len(known) - 1
        ug = np.unique(groups)
        hg = np.unique(groups[healthy])
        if len(hg) < 2 * METRIC_FOLDS:
            return "diagonal", {}
        order = np.sort(ug)
        shifts = self.curves * self.sigma  # physical feature shifts of the model
        L = {m: np.empty((rows.size, len(known))) for m in ("diagonal", "whitened")}
        for fold in np.array_split(order, METRIC_FOLDS):
            held = np.isin(groups, fold)
            h = healthy & ~held
            coef, sigma, resid = _normal_behaviour(F[h], Dall[h], groups[h])
            z = (F[held] - Dall[held] @ coef) / sigma
            curves = shifts / sigma
            W = healthy_whitener((resid / sigma)[:, self.smooth])
            for m in L:
                L[m][held] = -0.5 * self._single_r2(z, curves, W if m == "whitened" else None)
        per_case = {}
        for m, Lm in L.items():
            T, b = fit_temperature_offset(Lm, truth, len(known) - 1)
            off = np.zeros(len(known))
            off[-1] = b
            q = calibrated_log_confidence(Lm, T, off)
            per_case[m] = -q[np.arange(truth.size), truth]
        gain = per_case["diagonal"] - per_case["whitened"]
        se = float(np.std(gain, ddof=1) / np.sqrt(gain.size))
        nll = {m: float(v.mean()) for m, v in per_case.items()}
        nll["standard_error"] = se
        # the one-standard-error rule: the whitened distance (a covariance estimated from
        # the healthy cases) only where it is better by more than the standard error of the
        # paired difference
        return ("whitened" if gain.mean() > se else "diagonal"), nll

    def _single_r2(self, z: np.ndarray, curves: np.ndarray, W: np.ndarray | None
                   ) -> np.ndarray:
        """Squared distances to the fault curves and to healthy (last column)."""
        zs = z[:, self.smooth]
        C = curves[:, :, self.smooth]
        if W is not None:
            zs, C = zs @ W, C @ W
        r2, _ = _nearest_on_curves(zs, C, np.asarray(self.factors))
        return np.hstack([r2, np.sum(zs ** 2, axis=1)[:, None]])

    def _coordinates(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The smooth features of ``z`` and the fault curves in the coordinates of the
        distance: as they are (diagonal) or whitened by the healthy residual covariance."""
        smooth = np.asarray(self.smooth, bool)
        zs = np.atleast_2d(z)[:, smooth]
        if self.metric == "diagonal":
            return zs, self.curves[:, :, smooth]
        if self._whitener is None:
            self._whitener = healthy_whitener(self.healthy_residuals) \
                if self.metric == "whitened" else shrunk_whitener(self.healthy_residuals,
                                                                  self.shrinkage)
            self._curves_t = self.curves[:, :, smooth] @ self._whitener
        return zs @ self._whitener, self._curves_t

    def _fitted_pair_penalty(self, train: xr.Dataset) -> float:
        """The largest gain of the best double-fault rule over the true single-fault rule,
        ``max (r_true² − min_pair r_ab²)``, over the training set's single-fault cases of the
        candidates, and at least :data:`PAIR_PENALTY` (see the module docstring)."""
        labels = [str(v) for v in train["label"].values]
        single = np.array([lab in self.labels[:-1] for lab in labels])
        self._pair_gains = None
        if not single.any():
            return self._penalty_at(self.tail)
        z = self.normalised(train["features"].values[single], train["payload_kg"].values[single],
                            train["speed_m_s"].values[single])
        dist, _ = self._pattern(z)
        names, pd, _ = self._pairs(z)
        if not names:
            return self._penalty_at(self.tail)
        true = np.array([self.labels.index(lab) for lab, s in zip(labels, single, strict=True)
                         if s])
        self._pair_gains = (dist[np.arange(true.size), true] ** 2, np.min(pd ** 2, axis=1))
        return self._penalty_at(self.tail)

    def _check(self) -> None:
        if not self.rules:
            raise InputError("the fuzzy diagnoser is not built; call fit() or load one")

    def normalised(self, features: np.ndarray, payload_kg: np.ndarray, speed_m_s: np.ndarray
                   ) -> np.ndarray:
        """``z = (x − baseline(p, v)) / σ``, shape (n_cases, n_features)."""
        self._check()
        F = np.atleast_2d(np.asarray(features, float))
        if F.shape[1] != len(self.feature_names):
            raise InputError(f"expected {len(self.feature_names)} features, got {F.shape[1]}")
        return (F - _design(payload_kg, speed_m_s) @ self.baseline) / self.sigma

    def firing(self, z: np.ndarray) -> np.ndarray:
        """Firing degree of every rule (last column: healthy), shape (n_cases, n_rules + 1)."""
        z = np.atleast_2d(z)
        out = np.empty((z.shape[0], len(self.rules) + 1))
        used = sorted({j for r in self.rules for j in r["features"]})
        for k, r in enumerate(self.rules):
            w = np.asarray(r["weights"])
            mu = np.column_stack([membership(t, z[:, j]) for t, j in
                                  zip(r["terms"], r["features"], strict=True)])
            out[:, k] = mu @ w / w.sum()
        out[:, -1] = np.mean([membership("normal", z[:, j]) for j in used], axis=0)
        return out

    def _pattern(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance of each observation to each fault curve (last column: healthy) and the
        severity at the nearest point, shapes (n_cases, n_rules + 1)."""
        zs, C = self._coordinates(z)
        r2, sev = _nearest_on_curves(zs, C, np.asarray(self.factors))
        dist = np.hstack([np.sqrt(r2), np.linalg.norm(zs, axis=1)[:, None]])
        return dist, np.hstack([sev, np.zeros((zs.shape[0], 1))])

    def _pairs(self, z: np.ndarray) -> tuple[list[str], np.ndarray, np.ndarray]:
        """Labels ``a+b``, residual distances (n_cases, n_pairs) and the two severities
        (n_cases, n_pairs, 2) of the double-fault rules."""
        zs, _ = self._coordinates(z)
        S = np.array([r["sensitivity"] for r in self.rules])[:, np.asarray(self.smooth, bool)]
        if self.metric != "diagonal":
            S = S @ self._whitener  # the shifts at half value, (R, n)
        names = [r["label"] for r in self.rules]
        G = S @ S.T
        Y = zs @ S.T  # (cases, R)
        zz = np.sum(zs ** 2, axis=1)
        labels, dist, sev = [], [], []
        for i in range(len(names)):
            for j in range(i + 1, len(names)):
                det = G[i, i] * G[j, j] - G[i, j] ** 2
                if det <= 1e-12 * G[i, i] * G[j, j]:
                    continue
                a = (G[j, j] * Y[:, i] - G[i, j] * Y[:, j]) / det
                b = (G[i, i] * Y[:, j] - G[i, j] * Y[:, i]) / det
                r2 = zz - 2 * (a * Y[:, i] + b * Y[:, j]) + (a * a * G[i, i] + 2 * a * b
                                                            * G[i, j] + b * b * G[j, j])
                r2 = np.where((a > 0) & (b > 0), np.maximum(r2, 0.0), np.inf)
                labels.append(f"{names[i]}+{names[j]}")
                dist.append(np.sqrt(r2))
                sev.append(np.column_stack([1 - REFERENCE_FACTOR ** np.maximum(a, 0),
                                            1 - REFERENCE_FACTOR ** np.maximum(b, 0)]))
        if not labels:
            return [], np.zeros((z.shape[0], 0)), np.zeros((z.shape[0], 0, 2))
        return labels, np.array(dist).T, np.moveaxis(np.array(sev), 0, 1)

    def _pattern_logits(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[str]]:
        """Untempered log firing degrees, severities (of the first element for a pair) and
        labels: single faults, healthy, then pairs."""
        dist, sev = self._pattern(z)
        names, pd, ps = self._pairs(z)
        logit = self._logits_at(dist ** 2, pd ** 2, self.tail, self.pair_penalty)
        severity = np.hstack([sev, ps[:, :, 0] if names else np.zeros((z.shape[0], 0))])
        return logit, severity, self.labels + names

    @staticmethod
    def _logits_at(r2: np.ndarray, pair_r2: np.ndarray, nu: float, penalty: float
                   ) -> np.ndarray:
        """Log firing degrees ``−g_ν(r²)/2`` of the single rules and healthy and
        ``−(g_ν(r_ab²) + P)/2`` of the pairs (module docstring)."""
        return np.hstack([-0.5 * tail_distance(r2, nu),
                          -0.5 * (tail_distance(pair_r2, nu) + penalty)])

    def _rank_many(self, F, payload, speed) -> list[Diagnosis]:
        z = self.normalised(F, payload, speed)
        if self.inference == "pattern":
            return self._rank_pattern(z)
        deg = self.firing(z)
        labels = self.labels
        out = []
        for zi, d in zip(z, deg, strict=True):
            total = d.sum()
            conf = d / total if total > 0 else np.full(d.shape, 1.0 / d.size)
            conf = temper(conf[None, :], self.temperature)[0]
            if self.healthy_offset:
                conf[-1] *= np.exp(self.healthy_offset)
                conf /= conf.sum()
            sev = []
            for r in self.rules:
                s = np.asarray(r["sensitivity"])
                alpha = float(zi @ s / (s @ s)) if s @ s > 0 else 0.0
                sev.append(float(np.clip(1 - REFERENCE_FACTOR ** alpha, 0.0, 0.99)))
            sev.append(0.0)
            order = np.argsort(-conf, kind="stable")
            out.append(Diagnosis(tuple(Suspect(labels[i], float(conf[i]), sev[i])
                                       for i in order), self.kind))
        return out

    def log_confidences(self, ds: xr.Dataset) -> tuple[np.ndarray, list[str]]:
        """Untempered log confidences (cases × :attr:`labels`, up to a constant per case)."""
        z = self._dataset_z(ds)
        if self.inference == "pattern":
            logit, _, labels = self._pattern_logits(z)
            # up to a constant per case: the best rule at 0, so that a floor on very
            # unlikely classes (cross-fitting) never reaches the likely ones
            return logit - logit.max(axis=1, keepdims=True), labels
        deg = self.firing(z)
        with np.errstate(divide="ignore"):
            return np.log(deg / deg.sum(axis=1, keepdims=True)), self.labels

    def _dataset_z(self, ds: xr.Dataset) -> np.ndarray:
        """:meth:`normalised` features of the cases of a dataset."""
        return self.normalised(ds["features"].values, ds["payload_kg"].values,
                               ds["speed_m_s"].values)

    def _squared_distances(self, ds: xr.Dataset) -> tuple[np.ndarray, np.ndarray, list[str]]:
        """Squared distances ``r²`` to the single rules and healthy, ``r_ab²`` to the pairs
        (no penalty) and the labels, for the Student-t search of the cross-fitting."""
        z = self._dataset_z(ds)
        dist, _ = self._pattern(z)
        names, pd, _ = self._pairs(z)
        return dist ** 2, pd ** 2, self.labels + names

    def _rank_pattern(self, z: np.ndarray) -> list[Diagnosis]:
        from .protocol import apply_top_label, calibrated_log_confidence

        logits, sev, labels = self._pattern_logits(z)
        offset = np.zeros(logits.shape[1])
        offset[len(self.rules)] = self.healthy_offset  # the healthy column
        Q = calibrated_log_confidence(logits, self.temperature, offset)
        orders = np.argsort(-Q, axis=1, kind="stable")  # the top-label map keeps it
        if self.top_label is not None:  # answers naming one element or none
            mapped = np.arange(Q.shape[1]) <= len(self.rules)
            Q = apply_top_label(Q, self._covariates(z, logits, sev), self.top_label,
                                mapped, len(self.rules))
        conf = np.exp(Q)
        return [Diagnosis(tuple(Suspect(labels[i], float(c[i]), float(sv[i])) for i in order),
                          self.kind) for c, sv, order in zip(conf, sev, orders, strict=True)]

    def rank(self, features: np.ndarray, payload_kg: float, speed_m_s: float) -> Diagnosis:
        """Ranked suspects for one feature vector under a known operating condition."""
        return self._rank_many(features, np.array([payload_kg]), np.array([speed_m_s]))[0]

    def rules_text(self) -> str:
        """The rule base and membership functions, for people."""
        self._check()
        lines = ["membership functions of z = (feature - baseline(payload, speed)) / sigma:",
                 "  decreased: 0 at z >= -1, 1 at z <= -3;  increased: 0 at z <= 1, 1 at z >= 3;",
                 "  normal: 1 for |z| <= 1, 0 for |z| >= 3", "rules (sensitivity weights = "
                 f"expected |z| at {REFERENCE_FACTOR:.0%} of the nominal value):"]
        for k, r in enumerate(self.rules, start=1):
            conds = [f"{self.feature_names[j]} IS {t} ({w:.1f})" for j, t, w in
                     zip(r["features"], r["terms"], r["weights"], strict=True)]
            lines.append(f"  R{k}: IF " + "\n        AND ".join(conds)
                         + f"\n      THEN {r['label']} IS faulty")
        lines.append(f"  R{len(self.rules) + 1}: IF every feature above IS normal THEN "
                     "healthy")
        return "\n".join(lines)

    # ------------------------------------------------------------------ files
    def to_dict(self) -> dict[str, Any]:
        from .. import __version__

        self._check()
        return {"format": FORMAT, "kind": self.kind, "railrig": __version__,
                "n_terms": self.n_terms, "feature_names": self.feature_names,
                "feature_set": self.feature_set, "baseline": self.baseline.tolist(),
                "sigma": self.sigma.tolist(), "rules": self.rules,
                "reference": self.reference, "temperature": self.temperature,
                "healthy_offset": self.healthy_offset, "top_label": self.top_label,
                "top_label_loss": self.top_label_loss, "shrinkage": self.shrinkage,
                "inference": self.inference, "smooth": [bool(v) for v in self.smooth],
                "pair_penalty": self.pair_penalty, "metric": self.metric,
                "tail": None if np.isinf(self.tail) else self.tail,
                "tail_nll": self.tail_nll,
                "metric_nll": self.metric_nll, "factors": list(self.factors),
                "healthy_residuals": None if self.healthy_residuals is None
                else self.healthy_residuals.tolist(),
                "curves": None if self.curves is None else self.curves.tolist(),
                "novelty": None if self.novelty is None else self.novelty.to_dict()}

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> FuzzyDiagnoser:
        out = cls(int(doc["n_terms"]), float(doc.get("temperature", 1.0)),
                  doc.get("inference", "rules"))
        if doc.get("curves") is not None:
            out.curves = np.asarray(doc["curves"], float)
        out.smooth = np.asarray(doc.get("smooth", [not n.startswith("peak_") for n in
                                                   doc["feature_names"]]), bool)
        out.feature_names = list(doc["feature_names"])
        out.feature_set = doc["feature_set"]
        out.baseline = np.asarray(doc["baseline"], float)
        out.sigma = np.asarray(doc["sigma"], float)
        out.rules = list(doc["rules"])
        out.reference = dict(doc.get("reference", {}))
        out.pair_penalty = float(doc.get("pair_penalty", PAIR_PENALTY))
        out.healthy_offset = float(doc.get("healthy_offset", 0.0))
        out.top_label = _top_label_from(doc.get("top_label"))
        if out.top_label is not None and out.inference != "pattern":
            raise InputError("diagnoser file: 'top_label' needs the pattern inference")
        out.top_label_loss = {str(k): float(v)
                              for k, v in (doc.get("top_label_loss") or {}).items()}
        tail = doc.get("tail")
        try:
            out.tail = np.inf if tail is None else float(tail)
        except (TypeError, ValueError) as err:
            raise InputError(f"diagnoser file: 'tail' must be a number > 0 or null, got "
                             f"{tail!r}") from err
        if not out.tail > 0:
            raise InputError(f"diagnoser file: 'tail' must be a number > 0 or null, got "
                             f"{tail!r}")
        out.tail_nll = {str(k): float(v) for k, v in (doc.get("tail_nll") or {}).items()}
        metric = doc.get("metric", "diagonal")
        if metric not in METRICS[1:]:
            raise InputError(f"diagnoser file: 'metric' must be diagonal, whitened or shrunk, "
                             f"got {metric!r}")
        out.metric = metric
        out.shrinkage = float(doc.get("shrinkage", 0.5))
        if not 0.0 < out.shrinkage <= 1.0:
            raise InputError(f"diagnoser file: 'shrinkage' must be in (0, 1], got "
                             f"{out.shrinkage}")
        out.metric_nll = {str(k): float(v) for k, v in (doc.get("metric_nll") or {}).items()}
        out.factors = tuple(float(f) for f in doc.get("factors", PATTERN_FACTORS))
        if doc.get("healthy_residuals") is not None:
            out.healthy_residuals = np.asarray(doc["healthy_residuals"], float)
        if metric != "diagonal" and out.healthy_residuals is None:
            raise InputError(f"diagnoser file: a {metric} fuzzy diagnoser needs "
                             "'healthy_residuals'")
        if doc.get("novelty") is not None:
            from .novelty import NoveltyTest

            out.novelty = NoveltyTest.from_dict(doc["novelty"])
        return out

    def save(self, path: str | Path) -> None:
        """Write the diagnoser as JSON (readable, version-independent), atomically."""
        from ..io import atomic_write_text

        atomic_write_text(path, json.dumps(self.to_dict(), indent=1) + "\n")


def _top_label_from(value: Any) -> dict[str, Any] | None:
    """The ``top_label`` field of a diagnoser file, checked: null, or ``weights`` (four
    finite numbers) and ``cap`` (a number in (0, 1)), and optionally ``healthy`` (the map of
    the answers naming healthy: ``weights``, two or four finite numbers, and ``cap``)."""
    if value is None:
        return None
    expected = ("diagnoser file: 'top_label' must be null or {\"weights\": four finite "
                "numbers, \"cap\": a number in (0, 1)[, \"healthy\": {\"weights\": two or "
                "four finite numbers, \"cap\": a number in (0, 1)}]}")

    def checked(part: Any, keys: set[str], n_weights: tuple[int, ...]) -> dict[str, Any]:
        if not isinstance(part, dict) or set(part) - {"healthy"} != keys:
            raise InputError(f"{expected}, got {value!r}")
        try:
            w = [float(v) for v in part["weights"]]
            cap = float(part["cap"])
        except (TypeError, ValueError) as err:
            raise InputError(f"{expected}, got {value!r}") from err
        if len(w) not in n_weights or not np.all(np.isfinite(w)) or not 0.0 < cap < 1.0:
            raise InputError(f"{expected}, got {value!r}")
        return {"weights": w, "cap": cap}

    out = checked(value, {"weights", "cap"}, (4,))
    if "healthy" in value:
        if not isinstance(value["healthy"], dict) or "healthy" in value["healthy"]:
            raise InputError(f"{expected}, got {value!r}")
        out["healthy"] = checked(value["healthy"], {"weights", "cap"}, (2, 4))
    return out


def fuzzy_trainer(train: xr.Dataset, model: Model, inference: str = "pattern",
                  metric: str = "auto", shrinkage: float = 0.5, *, n_folds: int = 0,
                  seed: int = 0, tail: float | str = TAIL_DEFAULT):
    """Trainer ``t -> FuzzyDiagnoser`` for the cross-fitting
    (:func:`railrig.diagnosis.protocol.cross_fit`) of ``railrig train`` and ``railrig
    evaluate``.

    With ``metric="auto"`` (pattern inference) the distance is chosen once, on the whole
    training set ``train``, and every fold's diagnoser uses the same (a fold choosing
    otherwise would calibrate another predictor than the final one).  With ``n_folds ≥ 2``
    the choice is made on the cross-fitting itself: the out-of-fold predictions of the
    ``n_folds`` folds (seed ``seed``, the folds the caller's cross-fitting will use) are
    made with each distance, each calibrated (temperature and healthy offset), and the
    whitened distance is taken only where its mean out-of-fold log-loss is smaller than the
    diagonal one's by more than the standard error of the paired difference (the
    one-standard-error rule, Hastie, Tibshirani, Friedman, 2nd ed., §7.10); the folds'
    diagnosers are kept, so the caller's cross-fitting refits nothing.  The measured
    reason: the quicker choice inside :meth:`FuzzyDiagnoser.fit` (the model's curves at
    the whole set's reference condition rescaled to each fold) is over-optimistic for the
    whitened distance on the freight wagon.  ``n_folds = 0``: that quicker choice.

    ``tail``: ``ν`` (σ²) of the Student-t rule likelihood of every diagnoser (``inf``: the
    Gaussian rules), or ``"auto"`` (with ``n_folds ≥ 2``, pattern inference and
    ``metric="auto"``): ``ν`` searched on :data:`TAIL_GRID` and ∞ by the same out-of-fold
    log-loss, each ``ν`` at its own calibration and pair penalty, with the
    one-standard-error rule towards the Gaussian rule (module docstring)."""
    search = tail == "auto" and inference == "pattern" and n_folds >= 2
    nu = np.inf if tail == "auto" else float(tail)
    if search:
        return _trainer_chosen_by_cross_fitting(
            train, model, inference, n_folds, seed,
            ("diagonal", "whitened") if metric == "auto" else (metric,), shrinkage)

    def with_tail(d: FuzzyDiagnoser) -> FuzzyDiagnoser:
        return d.set_tail(nu) if d.inference == "pattern" else d

    if metric != "auto" or inference != "pattern":
        return lambda t: with_tail(FuzzyDiagnoser(inference=inference, metric=metric,
                                                  shrinkage=shrinkage).fit(t, model))
    if n_folds < 2:
        final = with_tail(FuzzyDiagnoser(inference=inference, metric="auto").fit(train, model))

        def trainer(t: xr.Dataset) -> FuzzyDiagnoser:
            if t is train:
                return final
            return with_tail(FuzzyDiagnoser(inference=inference,
                                            metric=final.metric).fit(t, model))

        return trainer
    return _trainer_chosen_by_cross_fitting(train, model, inference, n_folds, seed,
                                            ("diagonal", "whitened"), shrinkage, nu)


def choose_tail(loss_at, grid: Sequence[float] = TAIL_GRID) -> tuple[float, dict[str, float]]:
    """``ν`` of the Student-t rule likelihood from per-case out-of-fold log-losses.

    Parameters
    ----------
    loss_at : callable
        ``loss_at(nu) -> array`` of the per-case negative log-likelihoods of the true
        labels, each ``ν`` at its own best calibration (``np.inf``: the Gaussian rule).
    grid : sequence of float
        Finite ``ν`` (σ²) searched besides ∞.

    Returns
    -------
    (nu, mean log-loss by ν)
        The largest ``ν`` (∞ first: the Gaussian rule is the simpler one, no parameter)
        whose mean log-loss is within one standard error of the paired difference from the
        smallest (:func:`railrig.diagnosis.protocol.one_standard_error`)."""
    from .protocol import one_standard_error

    by_nu = {np.inf: np.asarray(loss_at(np.inf), float)}
    by_nu.update({float(v): np.asarray(loss_at(float(v)), float) for v in grid})
    nu, _ = one_standard_error(by_nu, sorted(by_nu, reverse=True))
    return float(nu), {("inf" if np.isinf(v) else f"{v:g}"): float(lv.mean())
                       for v, lv in by_nu.items()}


def _trainer_chosen_by_cross_fitting(train: xr.Dataset, model: Model, inference: str,
                                     n_folds: int, seed: int,
                                     metrics: Sequence[str] = ("diagonal", "whitened"),
                                     shrinkage: float = 0.5, tail: float | None = None):
    """See :func:`fuzzy_trainer` (``n_folds ≥ 2``): the distance among ``metrics`` and,
    with ``tail=None``, ``ν`` chosen by the out-of-fold log-loss of the folds' diagnosers;
    a given ``tail`` is used as it is."""
    import hashlib

    from .protocol import (
        LOG_ZERO,
        calibrated_log_confidence,
        condition_folds,
        fit_temperature_offset,
        one_standard_error,
        paired_standard_error,
    )

    def key(t: xr.Dataset) -> str:
        return hashlib.sha256(np.ascontiguousarray(t["features"].values).tobytes()
                              + repr(t.sizes["case"]).encode()).hexdigest()

    folds = condition_folds(train, n_folds, seed)
    truth = [str(v) for v in train["label"].values]
    fitted: dict[str, dict[str, FuzzyDiagnoser]] = {}
    held_r2: dict[str, list[tuple[FuzzyDiagnoser, np.ndarray, np.ndarray, np.ndarray,
                                  list[str]]]] = {}
    labels: dict[str, list[str]] = {}
    for m in metrics:
        full = FuzzyDiagnoser(inference=inference, metric=m, shrinkage=shrinkage).fit(train,
                                                                                      model)
        fitted[m] = {key(train): full}
        # every answer the diagnoser gives, pairs included, as the cross-fitting calibrates
        labels[m] = full._squared_distances(train.isel(case=slice(0, 1)))[2]
        held_r2[m] = []
        for held in folds:
            rest = train.isel(case=np.setdiff1d(np.arange(len(truth)), held))
            sub = FuzzyDiagnoser(inference=inference, metric=m, shrinkage=shrinkage).fit(
                rest, model)
            fitted[m][key(rest)] = sub
            held_r2[m].append((sub, held, *sub._squared_distances(train.isel(case=held))))

    def out_of_fold_loss(m: str, nu: float) -> np.ndarray:
        """Per-case log-loss of the calibrated out-of-fold predictions at ``ν``."""
        col = {lb: i for i, lb in enumerate(labels[m])}
        L = np.full((len(truth), len(col)), LOG_ZERO)
        for sub, held, r2, pr2, lab_k in held_r2[m]:
            Lk = FuzzyDiagnoser._logits_at(r2, pr2, nu, sub._penalty_at(nu))
            Lk = Lk - Lk.max(axis=1, keepdims=True)  # as log_confidences
            for j, lb in enumerate(lab_k):
                if lb in col:
                    L[held, col[lb]] = np.maximum(Lk[:, j], LOG_ZERO)
        rows = np.array([k for k, t in enumerate(truth) if t in col])
        cols = np.array([col[truth[k]] for k in rows])
        T, b = fit_temperature_offset(L[rows], cols, col[HEALTHY])
        off = np.zeros(len(col))
        off[col[HEALTHY]] = b
        q = calibrated_log_confidence(L[rows], T, off)
        return -q[np.arange(rows.size), cols]

    nu0 = np.inf if tail is None else float(tail)
    loss = {m: out_of_fold_loss(m, nu0) for m in metrics}
    if len(metrics) == 2:
        # whitened only where better than diagonal by more than the paired standard error
        chosen, _ = one_standard_error(loss, metrics)
        se = paired_standard_error(loss[metrics[0]], loss[metrics[1]])
    else:
        chosen, se = metrics[0], 0.0
    nll = {m: float(v.mean()) for m, v in loss.items()}
    nll["standard_error"] = se
    nu, tail_nll = nu0, {}
    if tail is None:
        nu, tail_nll = choose_tail(lambda v: loss[chosen] if np.isinf(v)
                                   else out_of_fold_loss(chosen, v))
    for d in fitted[chosen].values():
        d.metric_nll = dict(nll)
        d.tail_nll = dict(tail_nll)
        d.set_tail(nu)

    def trainer(t: xr.Dataset) -> FuzzyDiagnoser:
        done = fitted[chosen].get(key(t))
        return done if done is not None else FuzzyDiagnoser(
            inference=inference, metric=chosen, shrinkage=shrinkage).fit(t, model).set_tail(nu)

    return trainer
