"""Evaluation protocol on held-out sets: calibration, top-k location accuracy, severity error,
confusion, reliability, an "unknown" outcome and faults the sensors cannot tell apart.

The protocol
------------
1. The diagnosers are trained on one dataset (one seed family, its own parameter scatter) and
   scored on *held-out* datasets made with other seeds, other scatter (tolerance classes,
   damper drift, sensor gain errors), other severities than the training range, and double
   faults not seen in training.  Held-out sets are passed in, never split from the training
   set.
2. **Calibration by cross-fitting** (:func:`cross_fit`).  The operating-condition groups of
   the training set are split into ``K`` folds (:func:`condition_folds`); for each fold the
   same trainer is run on the other folds and predicts the fold's cases.  The temperature
   ``T`` of the confidences (:func:`railrig.diagnosis.evaluation.temper`) is fitted on all
   these out-of-fold predictions by minimising the negative log-likelihood of the true
   labels (:func:`fit_temperature`, Guo et al., ICML 2017, §4.2); for an ensemble these are
   its averaged probabilities.  For the fuzzy diagnoser (a diagnoser with a
   ``healthy_offset``) a log-prior offset ``b`` of the healthy class is fitted with ``T``
   (:func:`fit_temperature_offset`: ``softmax(L/T + b e_healthy)``, two parameters).  The
   diagnoser trained on the whole set keeps ``T`` (and ``b``).  For a diagnoser that offers
   it (the fuzzy pattern diagnoser) the top confidence alone is then recalibrated with a
   covariate of the case, the order of the suspects kept (:func:`choose_top_label`,
   :func:`top_label_map`; top-label calibration, Gupta and Ramdas, ICLR 2022), where that
   lowers the held-fold log-loss by more than its standard error: one map for all answers,
   or one for the fault answers and one for the healthy answers, with or without a
   covariate of their own (:func:`fit_top_label_maps`, :func:`apply_top_label`), chosen
   by the same rule.  The
   same folds set the threshold of the "unknown" distance test
   (:class:`~railrig.diagnosis.novelty.NoveltyTest`): the ``1 − α`` quantile of the
   out-of-fold distances to the class each fold's diagnoser named, ``α`` the stated
   false-alarm rate.
3. **Scores** per held-out set (:func:`score`): top-1 and top-3 location accuracy of single
   faults, severity error (mean absolute lost fraction over the located faults), top-2
   location of double faults (the first two suspects name both elements), the confusion
   matrix, the expected calibration error with its reliability table (10 equal-width
   confidence bins; ECE = ``Σ_b (n_b/N) |acc_b − conf_b|``, M. P. Naeini, G. Cooper,
   M. Hauskrecht, AAAI 2015, eq. 1) and its binomial uncertainty (:func:`ece_sampling`),
   the largest confidence given to a wrong answer, and the fraction of answers ``unknown``
   (the distance test, or best confidence below ``unknown_below``).  Sets of faults
   outside the candidate set are scored by the share called unknown (:func:`score_novel`).
4. **Indistinguishable faults** (:func:`distinguishability`): from the model, each
   candidate's feature shift at half its value, in units of the healthy scatter σ
   (``s_e = Δx/σ``, the fuzzy diagnoser's sensitivities).  A candidate with ``‖s_e‖ < 3`` is
   *undetectable* (its whole pattern is within the scatter: it groups with ``healthy``); two
   candidates are *indistinguishable* when ``min_α≥0 ‖s_a − α s_b‖ < 3`` in both directions
   (one fault at some severity produces the other's pattern to within the scatter).  A
   prediction inside the truth's group is counted apart (``indistinguishable``), not as a
   miss, and the groups are printed.  **Pairs** (:func:`pair_distinguishability`): the
   exact shift ``s_ab`` of both elements at half their value; a pair is indistinguishable
   from a single fault ``c`` when ``min_α≥0 ‖s_ab − α s_c‖ < 3`` (``c`` at some severity
   produces the pair's pattern to within the scatter, e.g. one element hidden by the
   other).  A double fault whose first two suspects miss it but whose first suspect is
   such a ``c`` is counted apart (``double_indistinguishable``), and ``double_top2*`` is
   the top-2 share over the others.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import xarray as xr

from ..errors import InputError
from .evaluation import Diagnosis, faulty_elements
from .faults import HEALTHY
from .novelty import FALSE_ALARM, NoveltyTest

__all__ = ["calibrate", "fit_temperature", "fit_temperature_offset",
           "calibrated_log_confidence", "cross_fit", "CrossFit", "condition_folds",
           "expected_calibration_error", "ece_sampling", "distinguishability",
           "distinguishability_line", "score",
           "score_novel", "HeldOutScore", "NovelScore", "run_protocol", "ProtocolResult",
           "plot_reliability", "DISTINGUISH_SIGMAS", "pair_distinguishability",
           "fit_top_label", "top_label_map", "top_label_design", "top_label_log_odds",
           "choose_top_label", "TOP_LABEL_PRIOR", "one_standard_error",
           "paired_standard_error", "fit_top_label_maps", "apply_top_label",
           "split_covariate"]

DISTINGUISH_SIGMAS = 3.0  # pattern distance (in σ) below which two faults look alike


def _softmax(logit: np.ndarray, temperature: float) -> np.ndarray:
    z = np.asarray(logit, float) / float(temperature)
    z = z - np.max(z, axis=1, keepdims=True)
    q = np.exp(z)
    return q / q.sum(axis=1, keepdims=True)


AT_BOUND = 1e-3  # ln T this close to the search's lower end: the likelihood has no minimum


def fit_temperature(log_confidence: np.ndarray, truth_column: np.ndarray) -> float:
    """The temperature ``T`` minimising the mean negative log-likelihood of the true labels,
    ``−mean ln softmax(L / T)[truth]`` (Guo et al., ICML 2017, §4.2), over
    ``0.05 ≤ T ≤ 10⁴`` (bounded scalar search on ``ln T``).

    Where the likelihood has no interior minimum towards sharp confidences — every answer
    right, so sharper is always more likely and the search would stop at its lower end, a
    property of the search and not of the data — ``T`` is instead the one at which the
    mean best confidence equals ``(k + 1)/(n + 2)``, k of the n best answers right (all of
    them, here).  That is Laplace's rule of succession, the posterior mean of the accuracy
    under a uniform prior (E. T. Jaynes, *Probability Theory: The Logic of Science*,
    Cambridge UP 2003, ch. 18), and a calibrated diagnoser's mean confidence is its
    accuracy: n right answers support a confidence of ``(n + 1)/(n + 2)``, not 1.
    """
    from scipy.optimize import brentq, minimize_scalar

    L = np.asarray(log_confidence, float)
    cols = np.asarray(truth_column, int)
    if L.shape[0] == 0:
        raise InputError("no prediction to fit a temperature on")
    rows = np.arange(len(cols))

    def nll(log_t: float) -> float:
        Q = _softmax(L, math.exp(log_t))
        return float(-np.mean(np.log(np.maximum(Q[rows, cols], 1e-300))))

    lo, hi = math.log(0.05), math.log(1e4)
    best = minimize_scalar(nll, bounds=(lo, hi), method="bounded").x
    if best - lo < AT_BOUND:
        right = int(np.sum(np.argmax(L, axis=1) == cols))
        cap = (right + 1.0) / (len(cols) + 2.0)

        def excess(log_t: float) -> float:  # mean best confidence over the cap; falls with T
            return float(_softmax(L, math.exp(log_t)).max(axis=1).mean()) - cap

        sharpest = math.log(1e-6)
        if excess(sharpest) > 0 > excess(hi):
            best = brentq(excess, sharpest, hi, xtol=1e-10)
    return float(math.exp(best))


OFFSET_BOUND = 50.0  # |b| of the healthy offset: e^50 is beyond any confidence we print


def calibrated_log_confidence(log_confidence: np.ndarray, temperature: float,
                              offset: np.ndarray | None = None) -> np.ndarray:
    """``ln softmax(L / T + b)`` row by row: temperature ``T`` and a per-class log-prior
    offset ``b`` (vector scaling with the weights tied to ``1/T``: C. Guo, G. Pleiss, Y.
    Sun, K. Q. Weinberger, ICML 2017, §4.2, "vector scaling"; ``b = 0``: temperature
    scaling)."""
    z = np.asarray(log_confidence, float) / float(temperature)
    if offset is not None:
        z = z + np.asarray(offset, float)[None, :]
    z = z - np.max(z, axis=1, keepdims=True)
    return z - np.log(np.exp(z).sum(axis=1, keepdims=True))


def fit_temperature_offset(log_confidence: np.ndarray, truth_column: np.ndarray,
                           offset_column: int) -> tuple[float, float]:
    """Temperature ``T`` and one log-prior offset ``b`` of the class ``offset_column``
    minimising the mean negative log-likelihood of the true labels,
    ``−mean ln softmax(L / T + b e_h)[truth]`` (two parameters; Guo et al., ICML 2017,
    §4.2, vector scaling restricted to one bias): for the fuzzy diagnoser, ``h`` is the
    healthy class, whose distance ``‖z‖`` to the origin has another scale than the
    distances to the fault curves (the nearest point of a curve, fitted along it).

    The negative log-likelihood is convex in ``(1/T, b)`` (a log-sum-exp of functions
    linear in them minus a linear one), so the minimum found from the temperature-only fit
    (:func:`fit_temperature`, which also handles the sharp limit of an all-right set) is the
    global one.  ``b`` is bounded by :data:`OFFSET_BOUND`.  Two parameters on hundreds of
    out-of-fold cases cannot over-fit (about ``1/n`` of optimism in the log-loss per
    parameter: Akaike's correction, Hastie, Tibshirani, Friedman, *The Elements of
    Statistical Learning*, 2nd ed., Springer 2009, §7.5, AIC).

    Returns
    -------
    (temperature, offset)
    """
    from scipy.optimize import minimize

    L = np.asarray(log_confidence, float)
    cols = np.asarray(truth_column, int)
    T0 = fit_temperature(L, cols)
    if not np.any(cols == offset_column) or np.all(cols == offset_column):
        return T0, 0.0  # the offset of a class absent (or alone) is not identified
    if np.all(np.argmax(L, axis=1) == cols):
        return T0, 0.0  # every answer right: no finite optimum, T0 is the Laplace cap
    rows = np.arange(len(cols))
    e = np.zeros(L.shape[1])

    def nll(x: np.ndarray) -> float:
        e[offset_column] = x[1]
        Q = calibrated_log_confidence(L, 1.0 / x[0], e)
        return float(-np.mean(np.maximum(Q[rows, cols], -690.0)))

    lo = 1.0 / 1e4
    res = minimize(nll, np.array([1.0 / T0, 0.0]), method="L-BFGS-B",
                   bounds=[(lo, 1.0 / 0.05), (-OFFSET_BOUND, OFFSET_BOUND)])
    beta, b = (float(v) for v in res.x)
    if nll(res.x) > nll(np.array([1.0 / T0, 0.0])):
        return T0, 0.0
    return 1.0 / beta, b


def calibrate(diagnoser, ds: xr.Dataset) -> float:
    """Fit the temperature of ``diagnoser``'s confidences on ``ds`` (a calibration set of
    conditions it was not trained on) by minimising the negative log-likelihood of the true
    labels; sets ``diagnoser.temperature`` and returns it.  Cases whose label the diagnoser
    does not know are left out.  :func:`cross_fit` is the protocol's calibration: this one
    holds for the very diagnoser it is fitted on, not for one retrained on more data."""
    L, labels = diagnoser.log_confidences(ds)
    truth = [str(v) for v in ds["label"].values]
    rows = [k for k, t in enumerate(truth) if t in labels]
    if not rows:
        raise InputError("calibration set has no case with a label the diagnoser knows")
    cols = np.array([labels.index(truth[k]) for k in rows])
    _set_calibration(diagnoser, L[rows], cols, labels)
    return diagnoser.temperature


def _set_calibration(diagnoser, L: np.ndarray, cols: np.ndarray, labels) -> None:
    """The temperature, and for a diagnoser with a ``healthy_offset`` (the fuzzy one) also
    that offset (:func:`fit_temperature_offset`)."""
    if hasattr(diagnoser, "healthy_offset") and HEALTHY in labels:
        diagnoser.temperature, diagnoser.healthy_offset = fit_temperature_offset(
            L, cols, list(labels).index(HEALTHY))
    else:
        diagnoser.temperature = fit_temperature(L, cols)
    if hasattr(diagnoser, "top_label"):
        diagnoser.top_label = None  # fitted on the earlier calibration: not valid with this


TOP_LABEL_PRIOR = 2.5  # prior sd of each top-label weight about the identity map


def top_label_design(log_odds: np.ndarray, covariate: np.ndarray) -> np.ndarray:
    """Inputs ``x = [1, ℓ, t, t ℓ]`` of the top-label recalibration: ``ℓ = ln(c/(1 − c))``
    the log-odds of the top confidence ``c`` and ``t`` a covariate of the case (for the
    fuzzy diagnoser its own severity estimate mapped to ``[−1, 1]``), shape (cases, 4)."""
    ell = np.asarray(log_odds, float)
    t = np.asarray(covariate, float)
    return np.column_stack([np.ones_like(ell), ell, t, t * ell])


def _top_split(Q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(top, others, log-odds, ln(1 − c))`` of each row of ``Q`` (:func:`top_label_log_odds`;
    ``others`` is ``Q`` with the top entry set to −∞)."""
    from scipy.special import logsumexp

    top = np.argmax(Q, axis=1)
    rows = np.arange(Q.shape[0])
    others = Q.copy()
    others[rows, top] = -np.inf
    rest = logsumexp(others, axis=1) if Q.shape[1] > 1 else np.full(Q.shape[0], -np.inf)
    return top, others, Q[rows, top] - rest, rest


def top_label_log_odds(log_confidence: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                            np.ndarray]:
    """Per case of calibrated log confidences (rows normalised): the top column, the
    log-odds ``ln c − ln(1 − c)`` of the top confidence and ``ln(1 − c)`` (the log-sum-exp
    of the other columns, so that ``c`` near 1 loses no digits)."""
    top, _, ell, rest = _top_split(np.asarray(log_confidence, float))
    return top, ell, rest


def fit_top_label(log_odds: np.ndarray, covariate: np.ndarray, correct: np.ndarray, *,
                  prior_scale: float = TOP_LABEL_PRIOR) -> np.ndarray:
    """Weights ``w`` of the top-label recalibration ``c' = σ(x·w)``
    (:func:`top_label_design`) by the binary log-likelihood of "the top answer is right"
    (Platt's logistic map of a score, J. Platt, in *Advances in Large Margin Classifiers*,
    MIT Press 1999, with a covariate of the case as in the calibration of the top label
    alone, C. Gupta, A. Ramdas, "Top-label calibration and multiclass-to-binary
    reductions", ICLR 2022), with a Gaussian prior ``w ~ N(w₀, s² I)`` about the identity
    map ``w₀ = [0, 1, 0, 0]`` (maximum a posteriori; ``s`` = ``prior_scale``, the scale
    A. Gelman, A. Jakulin, M. G. Pittau, Y.-S. Su, "A weakly informative default prior
    distribution for logistic and other regression models", Ann. Appl. Stat. 2 (2008)
    1360–1383, propose for logistic coefficients).  The prior keeps the weights finite
    where the cases are separable (a region of all-right answers), which the likelihood
    alone would send to confidence 1.  The objective is convex (a sum of log-partition
    functions of affine scores plus a quadratic), so the minimum found is the global one.

    Returns
    -------
    numpy.ndarray
        ``w``, shape (4,).
    """
    from scipy.optimize import minimize
    from scipy.special import expit

    X = top_label_design(log_odds, covariate)
    y = np.asarray(correct, float)
    if X.shape[0] == 0:
        raise InputError("no prediction to fit a top-label calibration on")
    if not prior_scale > 0:
        raise InputError(f"prior_scale must be > 0, got {prior_scale}")
    lam = 1.0 / float(prior_scale) ** 2
    w0 = np.array([0.0, 1.0, 0.0, 0.0])

    def objective(w: np.ndarray) -> tuple[float, np.ndarray]:
        s = X @ w
        d = w - w0
        value = float(np.sum(np.logaddexp(0.0, s) - y * s) + 0.5 * lam * d @ d)
        return value, X.T @ (expit(s) - y) + lam * d

    res = minimize(objective, w0, jac=True, method="L-BFGS-B")
    return np.asarray(res.x, float)


def top_label_map(log_confidence: np.ndarray, covariate: np.ndarray, weights: np.ndarray,
                  cap: float, mapped: np.ndarray | None = None) -> np.ndarray:
    """Recalibrated log confidences: the top confidence ``c`` becomes ``c' = σ(x·w)``
    (:func:`fit_top_label`), the others are rescaled by ``(1 − c')/(1 − c)``, so they keep
    their ratios and sum to ``1 − c'``.

    Two bounds keep the map honest: ``c' ≥ p₂/(1 − c + p₂)`` (``p₂`` the second
    confidence; then ``c' ≥ p₂'`` and the order of the suspects is the one before), and
    ``c' ≤ max(c, cap)``, ``cap = (n + 1)/(n + 2)`` for ``n`` fitted cases (Laplace's rule
    of succession: ``n`` right answers support no more than that), so that the map never
    raises a confidence beyond what the fitted cases support.  Both bounds are applied on
    the log-odds.

    Parameters
    ----------
    log_confidence : numpy.ndarray
        Calibrated log confidences, (cases, classes), each row normalised.
    covariate : numpy.ndarray
        ``t`` of each case, (cases,).
    weights : numpy.ndarray
        ``w`` of :func:`fit_top_label`.
    cap : float
        Upper bound of a raised confidence, in (0, 1).
    mapped : numpy.ndarray of bool, optional
        Per class, whether a case whose top answer is that class is mapped (default all);
        the other cases are returned as they are.
    """
    Q = np.asarray(log_confidence, float)
    top, others, ell, rest = _top_split(Q)
    finite = np.isfinite(ell)  # a case with one possible class keeps confidence 1
    if mapped is not None:
        finite &= np.asarray(mapped, bool)[top]
    e = np.where(finite, ell, 0.0)
    s = top_label_design(e, covariate) @ np.asarray(weights, float)
    rows = np.arange(Q.shape[0])
    second = others.max(axis=1) if Q.shape[1] > 1 else np.full(Q.shape[0], -np.inf)
    low = second - np.where(finite, rest, 0.0)  # logit of p2 / (1 - c + p2)
    high = np.maximum(e, math.log(cap / (1.0 - cap)))
    s = np.clip(s, low, high)
    out = Q - np.where(finite, rest, 0.0)[:, None] - np.logaddexp(0.0, s)[:, None]
    out[rows, top] = -np.logaddexp(0.0, -s)
    return np.where(finite[:, None], out, Q)


def paired_standard_error(a: np.ndarray, b: np.ndarray) -> float:
    """Standard error of the mean of the paired difference ``a − b`` of per-case losses
    (0 for a single case)."""
    gain = np.asarray(a, float) - np.asarray(b, float)
    return float(np.std(gain, ddof=1) / math.sqrt(gain.size)) if gain.size > 1 else 0.0


def one_standard_error(loss: Mapping[Any, np.ndarray], simplest_first: Sequence
                       ) -> tuple[Any, float]:
    """The first key of ``simplest_first`` whose mean per-case loss exceeds the smallest
    mean by at most the standard error of the paired difference (the one-standard-error
    rule, Hastie, Tibshirani, Friedman, 2nd ed., §7.10), and that standard error."""
    best = min(loss, key=lambda k: float(np.mean(loss[k])))
    for k in simplest_first:
        se = paired_standard_error(loss[k], loss[best])
        if np.mean(np.asarray(loss[k]) - np.asarray(loss[best])) <= se:
            return k, se
    return best, 0.0


def split_covariate(covariate: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """The covariates of the top-label maps: ``t`` of the fault answers and, where
    ``covariate`` has a second column, ``u`` of the healthy answers (else None)."""
    c = np.asarray(covariate, float)
    if c.ndim == 1:
        return c, None
    if c.ndim == 2 and c.shape[1] == 2:
        return c[:, 0], c[:, 1]
    raise InputError(f"top-label covariate must have shape (cases,) or (cases, 2), got "
                     f"{c.shape}")


def fit_top_label_maps(log_confidence: np.ndarray, truth_column: np.ndarray,
                       covariate: np.ndarray, rows: np.ndarray, mapped: np.ndarray,
                       healthy_column: int | None = None, *,
                       prior_scale: float = TOP_LABEL_PRIOR,
                       healthy_covariate: bool = False) -> dict[str, Any] | None:
    """The top-label map(s) fitted on the cases ``rows`` of calibrated log confidences.

    Without ``healthy_column``: one map (:func:`fit_top_label`) of every case whose top answer
    is a ``mapped`` class, ``{"weights": w, "cap": (n + 1)/(n + 2)}`` for its ``n`` cases,
    with the covariate ``t`` (:func:`split_covariate`).  With it: that map of the answers
    naming another mapped class, and a second one of the answers naming the class
    ``healthy_column``, under ``"healthy"`` with Laplace's cap for its own number of cases:
    ``c' = σ(v₀ + v₁ ℓ)`` (``weights`` ``[v₀, v₁]``) or, with ``healthy_covariate``, ``c' =
    σ(v·[1, ℓ, u, u ℓ])`` with the second covariate ``u`` (four weights).  Both at the prior
    scale ``prior_scale``.  Top-label calibration is conditional on the answer given (C.
    Gupta, A. Ramdas, ICLR 2022, their definition of top-label calibration,
    ``P(Y = ĉ | ĉ, c)``); the healthy answer is the one class whose covariate ``t`` says
    nothing of it (the fuzzy diagnoser's ``t`` is a severity on a *fault* curve, at its
    mildest end for nearly every case called healthy).  None: no case to fit a map on.
    """
    Q = np.asarray(log_confidence, float)
    cols = np.asarray(truth_column, int)
    t, u = split_covariate(covariate)
    if healthy_covariate and u is None:
        raise InputError("a healthy map with a covariate needs a second covariate column")
    rows = np.asarray(rows, int)
    fits = np.asarray(mapped, bool).copy()
    if healthy_column is not None:
        fits[healthy_column] = False
    top, ell, _ = top_label_log_odds(Q)
    right = top == cols
    use = rows[fits[top[rows]]]
    if use.size == 0:
        return None
    # (all right: the prior keeps the weights finite, the cap the map)
    w = fit_top_label(ell[use], t[use], right[use], prior_scale=prior_scale)
    out: dict[str, Any] = {"weights": [float(v) for v in w],
                           "cap": (use.size + 1.0) / (use.size + 2.0)}
    if healthy_column is not None:
        said = rows[top[rows] == healthy_column]
        if said.size == 0:
            return None
        v = fit_top_label(ell[said], u[said] if healthy_covariate else np.zeros(said.size),
                          right[said], prior_scale=prior_scale)
        out["healthy"] = {"weights": [float(x) for x in (v if healthy_covariate else v[:2])],
                          "cap": (said.size + 1.0) / (said.size + 2.0)}
    return out


def apply_top_label(log_confidence: np.ndarray, covariate: np.ndarray,
                    top_label: Mapping[str, Any], mapped: np.ndarray,
                    healthy_column: int | None = None) -> np.ndarray:
    """The map(s) of :func:`fit_top_label_maps` applied with :func:`top_label_map`: the
    answers naming a ``mapped`` class by ``weights`` and ``cap`` with the covariate ``t``
    and, where ``top_label`` has a ``"healthy"`` map, the answers naming ``healthy_column``
    by that one instead (two weights: without a covariate; four: with ``u``, the second
    column of ``covariate``).  The order of the suspects is kept."""
    t, u = split_covariate(covariate)
    fits = np.asarray(mapped, bool).copy()
    healthy = top_label.get("healthy")
    if healthy is not None:
        if healthy_column is None:
            raise InputError("a top-label map of the healthy answers needs the healthy column")
        fits[healthy_column] = False
    out = top_label_map(log_confidence, t, np.asarray(top_label["weights"], float),
                        float(top_label["cap"]), fits)
    if healthy is not None:
        only = np.zeros(fits.size, bool)
        only[healthy_column] = True
        v = np.asarray(healthy["weights"], float)
        if v.size == 4 and u is None:
            raise InputError("this top-label map of the healthy answers needs the second "
                             "covariate")
        v, uu = (v, u) if v.size == 4 else (np.array([v[0], v[1], 0.0, 0.0]),
                                             np.zeros(out.shape[0]))
        out = top_label_map(out, uu, v, float(healthy["cap"]), only)
    return out


def choose_top_label(log_confidence: np.ndarray, truth_column: np.ndarray,
                     covariate: np.ndarray, folds: Sequence[np.ndarray],
                     offset_column: int | None, mapped: np.ndarray | None = None,
                     prior_scales: Sequence[float] = (TOP_LABEL_PRIOR,)
                     ) -> tuple[dict[str, Any] | None, dict[str, float]]:
    """Whether to recalibrate the top label, and how, from the out-of-fold predictions alone.

    The candidates, simplest first: the global calibration alone; one top-label map of
    every answer of a mapped class (``pooled``, four weights); and, where ``offset_column``
    (the fuzzy diagnoser's healthy class) is mapped, one map of the fault answers and one of
    the healthy answers (``split``, six weights, :func:`fit_top_label_maps`) and, where
    ``covariate`` has a second column ``u``, the healthy map with ``u`` (``split+u``, eight
    weights); each map at
    every prior scale of ``prior_scales`` (the strongest prior, the simplest, first within
    each; by default the one scale :data:`TOP_LABEL_PRIOR`).  For each fold, the
    temperature (and offset, :func:`fit_temperature_offset`) and the map(s) are fitted on
    the other folds' out-of-fold predictions and score the fold's cases (binary log-loss of
    "top answer right"); the simplest candidate whose mean held-fold log-loss exceeds the
    smallest by at most the standard error of the paired difference is taken (the
    one-standard-error rule, Hastie, Tibshirani, Friedman, 2nd ed., §7.10;
    :func:`one_standard_error`), then fitted on all cases at the calibration fitted on all
    of them.  Only the cases whose top answer is a ``mapped`` class are fitted and mapped
    (for the fuzzy diagnoser the single faults and healthy: its covariate, a severity on
    the best single-fault curve, says nothing of an answer naming a pair); each cap is
    Laplace's for the number of cases of its map.  (Measured on the coach's out-of-fold
    predictions, a grid of prior scales from 1 to 100 ends at its weakest: the held-fold
    log-loss falls as the prior weakens while the weights grow, 3.7 to 58, where the answers
    are nearly separable, so that the cap and not the prior then bounds the map; on the
    freight wagon it ends at its strongest. Such a choice is set by the ends of the grid,
    not by the data: the default is the one scale.)

    Parameters
    ----------
    log_confidence : numpy.ndarray
        Untempered out-of-fold log confidences, (cases, classes).
    truth_column : numpy.ndarray
        Column of each case's true class.
    covariate : numpy.ndarray
        ``t`` of each case, (cases,), or ``[t, u]``, (cases, 2) (:func:`split_covariate`).
    folds : sequence of numpy.ndarray
        Row indices of each fold (every row in one fold).
    offset_column : int or None
        Column of the class with a log-prior offset (the fuzzy diagnoser's healthy class).
    mapped : numpy.ndarray of bool, optional
        Per class, whether top answers of that class are mapped (default all).
    prior_scales : sequence of float
        Prior standard deviations of the weights searched (:func:`fit_top_label`),
        strongest first.

    Returns
    -------
    (top_label or None, held-fold log-losses)
        ``top_label`` for :func:`apply_top_label` (:func:`fit_top_label_maps`); the
        record of the choice (mean binary log-losses over all cases): ``global``,
        ``top_label`` (the candidate map of smallest log-loss), ``standard_error`` (of the
        paired difference global − that map), ``prior_scale``, ``split`` and
        ``healthy_covariate`` (1 or 0) of the map chosen (of the best one when none is
        kept), and the log-loss of every candidate, ``pooled s``, ``split s`` and
        ``split+u s`` for each prior scale ``s``.
    """
    L = np.asarray(log_confidence, float)
    cols = np.asarray(truth_column, int)
    t = np.asarray(covariate, float)
    has_u = split_covariate(t)[1] is not None
    fits = np.ones(L.shape[1], bool) if mapped is None else np.asarray(mapped, bool)

    def calibrated(rows: np.ndarray) -> np.ndarray:
        if offset_column is None:
            return calibrated_log_confidence(L, fit_temperature(L[rows], cols[rows]))
        T, b = fit_temperature_offset(L[rows], cols[rows], offset_column)
        off = np.zeros(L.shape[1])
        off[offset_column] = b
        return calibrated_log_confidence(L, T, off)

    def binary_loss(Qx: np.ndarray, truth: np.ndarray) -> np.ndarray:
        tp, lo, _ = top_label_log_odds(Qx)
        # -ln c for a right top answer, -ln(1 - c) for a wrong one, from the log-odds
        return np.where(tp == truth, np.logaddexp(0.0, -lo), np.logaddexp(0.0, lo))

    scales = [float(v) for v in prior_scales]
    if not scales or not all(v > 0 for v in scales):
        raise InputError(f"prior scales must be > 0, got {list(prior_scales)}")
    kinds: dict[str, tuple[int | None, bool]] = {"pooled": (None, False)}
    if offset_column is not None and fits[offset_column]:
        kinds["split"] = (offset_column, False)
        if has_u:
            kinds["split+u"] = (offset_column, True)
    everyone = np.arange(L.shape[0])
    loss = {"global": np.zeros(L.shape[0])}
    loss.update({(k, v): np.zeros(L.shape[0]) for k in kinds for v in scales})
    for held in folds:
        rest = np.setdiff1d(everyone, held)
        Q = calibrated(rest)
        loss["global"][held] = binary_loss(Q[held], cols[held])
        for key in [k for k in loss if k != "global"]:
            kind, scale = key
            column, with_u = kinds[kind]
            maps = fit_top_label_maps(Q, cols, t, rest, fits, column, prior_scale=scale,
                                      healthy_covariate=with_u)
            if maps is None:
                if kind == "pooled":
                    return None, {}  # no answer of a mapped class to fit on
                del loss[key]  # a fold without a healthy answer: no split
                continue
            loss[key][held] = binary_loss(apply_top_label(Q[held], t[held], maps, fits,
                                                          column), cols[held])
    order = ["global", *(key for kind in kinds for key in ((kind, v) for v in scales)
                         if key in loss)]
    chosen, _ = one_standard_error(loss, order)
    best = min(order[1:], key=lambda k: float(np.mean(loss[k])))
    record = chosen if chosen != "global" else best
    losses = {"global": float(loss["global"].mean()), "top_label": float(loss[best].mean()),
              "standard_error": paired_standard_error(loss["global"], loss[best]),
              "prior_scale": record[1], "split": float(record[0] != "pooled"),
              "healthy_covariate": float(record[0] == "split+u")}
    losses.update({f"{k} {v:g}": float(loss[(k, v)].mean()) for k, v in order[1:]})
    if chosen == "global":
        return None, losses
    column, with_u = kinds[chosen[0]]
    return fit_top_label_maps(calibrated(everyone), cols, t, everyone, fits, column,
                              prior_scale=chosen[1], healthy_covariate=with_u), losses


LOG_ZERO = math.log(1e-300)  # log confidence of a class a fold's diagnoser never saw


def condition_folds(ds: xr.Dataset, n_folds: int, seed: int = 0) -> list[np.ndarray]:
    """Case indices of ``n_folds`` folds by operating-condition group (each group in one fold,
    groups shuffled by ``seed``, fold sizes differing by at most one group)."""
    groups = np.unique(ds["group"].values)
    if not 2 <= n_folds <= len(groups):
        raise InputError(f"cross-fitting needs 2 <= folds <= {len(groups)} (the operating "
                         f"conditions of the training set), got {n_folds}")
    order = np.random.default_rng([int(seed), 17]).permutation(groups)
    return [np.flatnonzero(np.isin(ds["group"].values, g))
            for g in np.array_split(order, n_folds)]


@dataclass(frozen=True)
class CrossFit:
    """Out-of-fold predictions of one diagnoser type (see :func:`cross_fit`).

    ``log_confidence`` (cases × ``labels``, untempered), ``truth`` and ``distance`` (the
    out-of-fold novelty distance to the class the fold's diagnoser named) are in the training
    set's case order."""

    labels: tuple[str, ...]
    log_confidence: np.ndarray
    truth: tuple[str, ...]
    distance: np.ndarray
    temperature: float
    threshold: float
    n_folds: int


def cross_fit(trainer: Callable[[xr.Dataset], Any], train: xr.Dataset, *, n_folds: int = 5,
              seed: int = 0, false_alarm: float = FALSE_ALARM) -> tuple[Any, CrossFit]:
    """Train the diagnoser on all of ``train`` and calibrate it on out-of-fold predictions
    of the same trainer.

    The operating-condition groups are split into ``n_folds`` folds
    (:func:`condition_folds`); for each fold, ``trainer`` is run on the other folds and the
    result predicts the fold's cases (untempered log confidences; for an ensemble the log of
    its averaged probabilities), and a :class:`~railrig.diagnosis.novelty.NoveltyTest` fitted
    on the other folds gives each case's distance to the class that diagnoser named.  The
    temperature is then fitted on all out-of-fold predictions (:func:`fit_temperature`), the
    novelty threshold is the ``1 − false_alarm`` quantile of the out-of-fold distances, and
    the diagnoser trained on the whole set keeps both (``temperature``, ``novelty``).

    Returns
    -------
    (diagnoser, CrossFit)
    """
    folds = condition_folds(train, n_folds, seed)
    final = trainer(train)
    F = train["features"].values
    p, v = train["payload_kg"].values, train["speed_m_s"].values
    truth = [str(x) for x in train["label"].values]
    _, labels = final.log_confidences(train.isel(case=slice(0, 1)))
    col = {lb: i for i, lb in enumerate(labels)}
    L = np.full((len(truth), len(labels)), LOG_ZERO)
    dist = np.full(len(truth), np.nan)
    # the top-label calibration's covariate(s) of each case, from its fold's diagnoser
    top_label = getattr(final, "supports_top_label", False)
    covariate = None
    for k, held in enumerate(folds, start=1):
        rest = np.setdiff1d(np.arange(len(truth)), held)
        try:
            sub = trainer(train.isel(case=rest))
        except InputError as err:
            n_out = len(np.unique(train["group"].values[held]))
            raise InputError(f"cross-fitting, fold {k} of {len(folds)} (trained without "
                             f"{n_out} of the operating conditions): {err}; give fewer folds "
                             "or a larger training set") from err
        Lk, lab_k = sub.log_confidences(train.isel(case=held))
        for j, lb in enumerate(lab_k):
            if lb in col:
                L[held, col[lb]] = np.maximum(Lk[:, j], LOG_ZERO)
        named = [lab_k[j] for j in np.argmax(Lk, axis=1)]
        if top_label:
            c_k = np.asarray(sub.calibration_covariate(train.isel(case=held)), float)
            if covariate is None:
                covariate = np.zeros((len(truth), *c_k.shape[1:]))
            covariate[held] = c_k
        test = NoveltyTest().fit(F[rest], p[rest], v[rest], [truth[k] for k in rest])
        dist[held] = test.distance(F[held], p[held], v[held], named)
    rows = np.array([k for k, t in enumerate(truth) if t in col])
    cols = np.array([col[truth[k]] for k in rows])
    _set_calibration(final, L[rows], cols, labels)
    if covariate is not None:
        where = {r: i for i, r in enumerate(rows)}
        fold_rows = [np.array([where[r] for r in held if r in where], int) for held in folds]
        final.top_label, final.top_label_loss = choose_top_label(
            L[rows], cols, covariate[rows], fold_rows,
            list(labels).index(HEALTHY) if HEALTHY in labels else None,
            np.array([len(faulty_elements(lb)) <= 1 for lb in labels]))
    temperature = final.temperature
    novelty = NoveltyTest().fit(F, p, v, truth)
    threshold = novelty.set_threshold(dist, false_alarm)
    final.novelty = novelty
    return final, CrossFit(tuple(labels), L, tuple(truth), dist, temperature, threshold,
                           len(folds))


def expected_calibration_error(confidence: np.ndarray, correct: np.ndarray, n_bins: int = 10
                               ) -> tuple[float, xr.Dataset]:
    """ECE over ``n_bins`` equal-width confidence bins and the reliability table.

    Returns
    -------
    (ece, table)
        ``table`` has dim ``bin`` with ``lower``, ``upper``, ``count``, ``confidence`` (mean
        confidence in the bin) and ``accuracy`` (fraction correct; NaN for an empty bin).
    """
    c = np.asarray(confidence, float)
    ok = np.asarray(correct, bool)
    edges = np.linspace(0.0, 1.0, n_bins + 1)
    which = np.clip(np.digitize(c, edges[1:-1], right=True), 0, n_bins - 1)
    count = np.bincount(which, minlength=n_bins)
    conf = np.full(n_bins, np.nan)
    acc = np.full(n_bins, np.nan)
    for b in range(n_bins):
        m = which == b
        if m.any():
            conf[b], acc[b] = c[m].mean(), ok[m].mean()
    ece = float(np.nansum(count / max(len(c), 1) * np.abs(acc - conf)))
    table = xr.Dataset({"lower": ("bin", edges[:-1]), "upper": ("bin", edges[1:]),
                        "count": ("bin", count), "confidence": ("bin", conf),
                        "accuracy": ("bin", acc)}, coords={"bin": np.arange(n_bins)})
    return ece, table


def ece_sampling(table: xr.Dataset) -> tuple[float, float]:
    """Binomial uncertainty of an ECE from its reliability table.

    Returns
    -------
    (sd, null)
        ``sd``: standard deviation of the ECE estimate, delta method on the bins' binomial
        accuracies, ``sd² = Σ_b (n_b/N)² p_b (1 − p_b) / n_b`` with ``p_b = (k_b + 1) /
        (n_b + 2)`` (``k_b`` correct of ``n_b``; the add-one estimate keeps a bin with all
        answers right or all wrong from claiming no spread).  ``null``: the ECE a perfectly
        calibrated diagnoser would show on the same bins by sampling alone,
        ``Σ_b (n_b/N) E|K_b/n_b − c_b|`` with ``K_b ~ Binomial(n_b, c_b)``, ``c_b`` the bin's
        mean confidence (exact sum over ``K_b``): an ECE near ``null`` is as small as the set
        size can show.
    """
    from scipy.stats import binom

    n = np.asarray(table["count"].values, int)
    N = max(int(n.sum()), 1)
    var, null = 0.0, 0.0
    for n_b, a_b, c_b in zip(n, table["accuracy"].values, table["confidence"].values,
                             strict=True):
        if n_b == 0:
            continue
        k_b = round(float(a_b) * n_b)
        p_b = (k_b + 1.0) / (n_b + 2.0)
        var += (n_b / N) ** 2 * p_b * (1 - p_b) / n_b
        k = np.arange(n_b + 1)
        null += n_b / N * float(np.sum(binom.pmf(k, n_b, c_b) * np.abs(k / n_b - c_b)))
    return math.sqrt(var), null


def distinguishability(fuzzy, *, threshold: float = DISTINGUISH_SIGMAS) -> dict[str, Any]:
    """Which candidates the features cannot tell apart, from a fitted
    :class:`~railrig.diagnosis.FuzzyDiagnoser`'s model sensitivities (see the module
    docstring, 4).

    Returns
    -------
    dict
        ``norm`` {label: ‖s_e‖}, ``undetectable`` (labels), ``groups`` {label: frozenset of
        labels it cannot be told from, itself included; ``healthy`` for undetectable ones}.
    """
    labels = [r["label"] for r in fuzzy.rules]
    smooth = np.asarray(getattr(fuzzy, "smooth", np.ones(len(fuzzy.feature_names), bool)))
    S = np.array([np.where(smooth, r["sensitivity"], 0.0) for r in fuzzy.rules])
    norm = np.linalg.norm(S, axis=1)

    def residual(a: np.ndarray, b: np.ndarray) -> float:
        bb = float(b @ b)
        alpha = max(float(a @ b) / bb, 0.0) if bb > 0 else 0.0
        return float(np.linalg.norm(a - alpha * b))

    undetectable = [lb for lb, n in zip(labels, norm, strict=True) if n < threshold]
    groups: dict[str, frozenset[str]] = {HEALTHY: frozenset({HEALTHY, *undetectable})}
    for i, a in enumerate(labels):
        if a in undetectable:
            groups[a] = groups[HEALTHY]
            continue
        same = {a}
        for j, b in enumerate(labels):
            if i != j and b not in undetectable and residual(S[i], S[j]) < threshold \
                    and residual(S[j], S[i]) < threshold:
                same.add(b)
        groups[a] = frozenset(same)
    return {"norm": dict(zip(labels, map(float, norm), strict=True)),
            "undetectable": undetectable, "groups": groups, "threshold": float(threshold)}


def distinguishability_line(groups: Mapping[str, frozenset[str]]) -> str:
    """One line for people: the groups of candidates the model says the features cannot tell
    apart (``groups`` as :func:`distinguishability` returns them), or that there are none."""
    same = sorted({tuple(sorted(g)) for g in groups.values() if len(g) > 1})
    if same:
        return ("groups the model says the features cannot tell apart (pattern distance < "
                f"{DISTINGUISH_SIGMAS:g} sigma): "
                + "; ".join("{" + ", ".join(g) + "}" for g in same))
    return ("the model says every candidate is distinguishable with these features (pattern "
            f"distances >= {DISTINGUISH_SIGMAS:g} sigma)")


def pair_distinguishability(fuzzy, model, pairs: Sequence[str], *,
                            threshold: float = DISTINGUISH_SIGMAS) -> dict[str, Any]:
    """Which double faults the features cannot tell from a single fault, from the model
    (see the module docstring, 4): the exact features of each pair ``a+b`` at half the
    value of both elements, at the fitted :class:`~railrig.diagnosis.FuzzyDiagnoser`'s
    reference condition, in units of its healthy scatter σ, against every candidate's
    fault curve (the pattern inference's shifts at 25 to 90 % lost, each scaled by the
    best ``α ≥ 0``; with the rule inference, its sensitivity at half its value).  The
    curve matters: on the centre line of a symmetric vehicle two mirror dampers at half
    their value look like one of them lost almost entirely, which a scaled half-value
    sensitivity does not reach (the features are not linear over that range).

    Parameters
    ----------
    fuzzy : FuzzyDiagnoser
        Fitted (its ``rules``, ``sigma``, ``reference``, ``feature_set``).
    model : Model
        The nominal model.
    pairs : sequence of str
        Pair labels ``"a+b"`` of candidates of ``fuzzy``.

    Returns
    -------
    dict
        ``groups`` {pair: frozenset of single-fault labels within ``threshold``},
        ``nearest`` {pair: (label, residual in σ)} (the closest single fault),
        ``threshold``.
    """
    from .evaluation import faulty_elements as elements_of
    from .faults import Fault, OperatingCondition, Scenario
    from .features import FeatureSet, expected_features
    from .fuzzy import PATTERN_FACTORS, REFERENCE_FACTOR

    labels = [r["label"] for r in fuzzy.rules]
    path = {r["label"]: r["path"] for r in fuzzy.rules}
    smooth = np.asarray(getattr(fuzzy, "smooth", np.ones(len(fuzzy.feature_names), bool)))
    S = np.array([np.where(smooth, r["sensitivity"], 0.0) for r in fuzzy.rules])
    fs = FeatureSet.from_dict(fuzzy.feature_set)
    cond = OperatingCondition(payload_kg=float(fuzzy.reference["payload_kg"]),
                              speed_m_s=float(fuzzy.reference["speed_m_s"]))
    inst = fs.instrument(model)  # as the fuzzy diagnoser's sensitivities are computed
    f0 = expected_features(inst, Scenario((), cond), fs).values
    if getattr(fuzzy, "curves", None) is None:
        patterns = S[:, None, :]
    else:
        # the whole curve from 25 to 90 % lost, whatever severity range the diagnoser was
        # trained on (its own curves cover that range only): whether the sensors can tell a
        # pair from a single fault at any severity is a property of the model
        patterns = np.array([[np.where(smooth, (expected_features(
            inst, Scenario((Fault(path[lb], f),), cond), fs).values - f0) / fuzzy.sigma, 0.0)
            for f in PATTERN_FACTORS] for lb in labels])
    groups, nearest = {}, {}
    for pair in sorted(set(pairs)):
        members = sorted(elements_of(pair))
        unknown = [m for m in members if m not in path]
        if len(members) != 2 or unknown:
            raise InputError(f"pair '{pair}': expected two candidates of the diagnoser, "
                             f"unknown: {', '.join(unknown) or pair}")
        scen = Scenario(tuple(Fault(path[m], REFERENCE_FACTOR) for m in members), cond)
        s_ab = np.where(smooth, (expected_features(inst, scen, fs).values - f0)
                        / fuzzy.sigma, 0.0)
        res = []
        for curve in patterns:
            best = math.inf
            for s_c in curve:
                cc = float(s_c @ s_c)
                alpha = max(float(s_ab @ s_c) / cc, 0.0) if cc > 0 else 0.0
                best = min(best, float(np.linalg.norm(s_ab - alpha * s_c)))
            res.append(best)
        groups[pair] = frozenset(lb for lb, r in zip(labels, res, strict=True)
                                 if r < threshold)
        k = int(np.argmin(res))
        nearest[pair] = (labels[k], res[k])
    return {"groups": groups, "nearest": nearest, "threshold": float(threshold)}


@dataclass(frozen=True)
class HeldOutScore:
    """One diagnoser on one held-out set (see the module docstring, 3).

    Accuracies are fractions of the single-fault (and healthy) cases; ``indistinguishable``
    counts the answers that named another member of the truth's group (not counted correct,
    not counted as a miss in ``top1_distinguishable``).  ``unknown`` is the share of those
    cases called unknown (on an in-set set: false unknowns), ``unknown_wrong`` the share of
    the wrong answers called unknown; ``ece_sd`` and ``ece_null`` are the ECE's binomial
    standard deviation and the ECE a calibrated diagnoser shows on the same bins
    (:func:`ece_sampling`).  All dimensionless.
    """

    name: str
    set_name: str
    n_single: int
    top1: float
    top3: float
    top1_distinguishable: float
    indistinguishable: int
    n_double: int
    double_top2: float
    severity_mae: float
    ece: float
    reliability: xr.Dataset
    max_wrong_confidence: float
    unknown: float
    confusion: xr.DataArray
    temperature: float
    ece_sd: float = float("nan")
    ece_null: float = float("nan")
    unknown_wrong: float = float("nan")
    double_indistinguishable: int = 0
    double_top2_distinguishable: float = float("nan")

    def line(self) -> str:
        dbl = (f"{self.double_top2:6.3f} ({self.n_double})" if self.n_double else
               f"{'-':>6s}     ")
        return (f"{self.set_name:18s} {self.name:7s} {self.n_single:5d} {self.top1:6.3f} "
                f"{self.top3:6.3f} {self.top1_distinguishable:6.3f} {self.indistinguishable:4d}"
                f"  {dbl:12s} {self.severity_mae:6.3f} {self.ece:6.3f} {self.ece_sd:5.3f} "
                f"{self.ece_null:5.3f} {self.max_wrong_confidence:6.2f} {self.unknown:6.3f} "
                f"{self.unknown_wrong:6.3f} {self.temperature:6.2f}")


HEADER = (f"{'held-out set':18s} {'diag.':7s} {'cases':>5s} {'top-1':>6s} {'top-3':>6s} "
          f"{'top-1*':>6s} {'ind.':>4s}  {'double top-2':12s} {'sevMAE':>6s} {'ECE':>6s} "
          f"{'+-':>5s} {'null':>5s} {'maxwr':>6s} {'unkn.':>6s} {'unkwr':>6s} {'T':>6s}")


@dataclass(frozen=True)
class NovelScore:
    """One diagnoser on a set of faults outside its candidate set: every answer naming a
    candidate (or ``healthy``) is wrong, ``unknown`` is the right one.

    ``unknown`` is the share of the faulty cases called unknown, ``called_healthy`` the share
    answered ``healthy`` and not unknown (a fault the features barely see),
    ``max_confidence`` the largest confidence of an answer not called unknown (0 if none).
    """

    name: str
    set_name: str
    n_cases: int
    unknown: float
    called_healthy: float
    max_confidence: float
    median_novelty: float

    def line(self) -> str:
        return (f"{self.set_name:18s} {self.name:7s} {self.n_cases:5d} {self.unknown:8.3f} "
                f"{self.called_healthy:8.3f} {self.max_confidence:8.2f} "
                f"{self.median_novelty:8.2f}")


NOVEL_HEADER = (f"{'novel set':18s} {'diag.':7s} {'cases':>5s} {'unknown':>8s} "
                f"{'healthy':>8s} {'maxconf':>8s} {'d/d* med':>8s}")


def score_novel(diagnoser, ds: xr.Dataset, name: str, set_name: str, *,
                unknown_below: float = 0.0) -> NovelScore:
    """Score one diagnoser on faults outside its candidate set (see :class:`NovelScore`);
    the set's healthy cases and cases of a label the diagnoser knows are left out."""
    truth = [str(v) for v in ds["label"].values]
    known = set(getattr(diagnoser, "labels", []))
    rows = [k for k, t in enumerate(truth) if t != HEALTHY and t not in known]
    if not rows:
        raise InputError(f"novel set '{set_name}' has no fault outside the candidate set "
                         f"({', '.join(sorted(known))})")
    diags = diagnoser.diagnose_dataset(ds.isel(case=rows))
    unk = np.array([d.unknown or d.best.confidence < unknown_below for d in diags], bool)
    healthy = np.array([d.best.label == HEALTHY for d in diags], bool)
    conf = np.array([d.best.confidence for d in diags])
    ratio = np.array([d.novelty for d in diags])
    return NovelScore(name, set_name, len(rows), float(unk.mean()),
                      float((healthy & ~unk).mean()),
                      float(conf[~unk].max()) if (~unk).any() else 0.0,
                      float(np.median(ratio)) if np.isfinite(ratio).all() else float("nan"))


def _in_group(pred: str, truth: str, groups: Mapping[str, frozenset[str]]) -> bool:
    return pred != truth and pred in groups.get(truth, frozenset({truth}))


def score(diagnoser, ds: xr.Dataset, name: str, set_name: str, *,
          groups: Mapping[str, frozenset[str]] | None = None,
          unknown_below: float = 0.0,
          pair_groups: Mapping[str, frozenset[str]] | None = None) -> HeldOutScore:
    """Score one diagnoser on one held-out set (see :class:`HeldOutScore`); ``groups`` and
    ``pair_groups`` as :func:`distinguishability` and :func:`pair_distinguishability`
    return them."""
    truth = [str(v) for v in ds["label"].values]
    diags: list[Diagnosis] = diagnoser.diagnose_dataset(ds)
    groups = groups or {}
    single = [k for k, t in enumerate(truth) if len(faulty_elements(t)) <= 1]
    double = [k for k, t in enumerate(truth) if len(faulty_elements(t)) == 2]
    best = [diags[k].best for k in range(len(diags))]
    hit1 = np.array([best[k].label == truth[k] for k in single], bool)
    hit3 = np.array([truth[k] in [s.label for s in diags[k].suspects[:3]] for k in single],
                    bool)
    ind = np.array([_in_group(best[k].label, truth[k], groups) for k in single], bool)
    conf = np.array([best[k].confidence for k in single])
    unk = np.array([diags[k].unknown or best[k].confidence < unknown_below for k in single],
                   bool)
    ece, table = expected_calibration_error(conf, hit1)
    ece_sd, ece_null = ece_sampling(table)
    wrong = conf[~hit1]
    sev = [abs(best[k].severity - float(ds["severity"].values[k])) for k in single
           if truth[k] != HEALTHY and best[k].label == truth[k]]
    dbl, dbl_ind = [], []
    for k in double:
        want = faulty_elements(truth[k])
        named: set[str] = set()
        for s in diags[k].suspects[:2]:
            named |= faulty_elements(s.label)
        dbl.append(want <= named)
        alike = _pair_group(truth[k], pair_groups or {})
        dbl_ind.append(not dbl[-1] and best[k].label in alike)
    dbl_ind_arr = np.array(dbl_ind, bool)
    dbl_arr = np.array(dbl, bool)
    labels = sorted({truth[k] for k in single} | {best[k].label for k in single})
    idx = {lb: i for i, lb in enumerate(labels)}
    C = np.zeros((len(labels), len(labels)), int)
    for k in single:
        C[idx[truth[k]], idx[best[k].label]] += 1
    n_dist = int((~ind).sum())
    return HeldOutScore(
        name=name, set_name=set_name, n_single=len(single),
        top1=float(hit1.mean()) if single else float("nan"),
        top3=float(hit3.mean()) if single else float("nan"),
        top1_distinguishable=float(hit1[~ind].mean()) if n_dist else float("nan"),
        indistinguishable=int(ind.sum()), n_double=len(double),
        double_top2=float(np.mean(dbl)) if dbl else float("nan"),
        severity_mae=float(np.mean(sev)) if sev else float("nan"), ece=ece,
        reliability=table, max_wrong_confidence=float(wrong.max()) if wrong.size else 0.0,
        unknown=float(np.mean(unk)) if single else float("nan"),
        confusion=xr.DataArray(C, dims=("true", "predicted"),
                               coords={"true": labels, "predicted": labels},
                               attrs={"units": "cases"}),
        temperature=float(getattr(diagnoser, "temperature", 1.0)), ece_sd=ece_sd,
        ece_null=ece_null,
        unknown_wrong=float(unk[~hit1].mean()) if (~hit1).any() else float("nan"),
        double_indistinguishable=int(dbl_ind_arr.sum()),
        double_top2_distinguishable=float(dbl_arr[~dbl_ind_arr].mean())
        if (~dbl_ind_arr).any() else float("nan"))


def _pair_group(label: str, pair_groups: Mapping[str, frozenset[str]]) -> frozenset[str]:
    want = faulty_elements(label)
    for pair, alike in pair_groups.items():
        if faulty_elements(pair) == want:
            return alike
    return frozenset()


@dataclass(frozen=True)
class ProtocolResult:
    """Scores of every diagnoser on every held-out set, with the distinguishability groups."""

    scores: tuple[HeldOutScore, ...]
    groups: Mapping[str, frozenset[str]]
    undetectable: tuple[str, ...]
    n_train: int
    n_calibration: int
    diagnosers: Mapping[str, Any] = field(default_factory=dict)
    novel: tuple[NovelScore, ...] = ()
    n_folds: int = 0
    false_alarm: float = float("nan")
    thresholds: Mapping[str, float] = field(default_factory=dict)
    pair_nearest: Mapping[str, tuple[str, float]] = field(default_factory=dict)

    def table(self, confusion: bool = False) -> str:
        lines = [f"trained on {self.n_train} cases; temperature and unknown threshold fitted "
                 f"on the {self.n_calibration} out-of-fold predictions of {self.n_folds} "
                 "folds by operating condition (cross-fitting), kept by the diagnosers "
                 f"trained on all; stated false-unknown rate {self.false_alarm:g}",
                 HEADER]
        lines += [s.line() for s in self.scores]
        lines.append("top-1*: top-1 over the answers that did not name a fault the sensors "
                     "cannot tell from the true one; ind.: such answers; ECE +-: its binomial "
                     "standard deviation; null: the ECE a calibrated diagnoser shows on these "
                     "bins by sampling alone; maxwr: largest confidence of a wrong answer; "
                     "unkn.: answers called unknown (false unknowns: these are in-set "
                     "cases); unkwr: share of the wrong answers called unknown; T: "
                     "calibration temperature")
        if self.novel:
            lines.append(NOVEL_HEADER)
            lines += [s.line() for s in self.novel]
            lines.append("novel sets: faults outside the candidate set; unknown: share "
                         "called unknown (the right answer); healthy: share answered healthy "
                         "and not unknown; maxconf: largest confidence of an answer not "
                         "called unknown; d/d* med: median distance to the named class over "
                         "the threshold")
        lines.append(distinguishability_line(self.groups))
        if self.pair_nearest:
            alike = {p: n for p, n in self.pair_nearest.items() if n[1] < DISTINGUISH_SIGMAS}
            closest = min(self.pair_nearest.items(), key=lambda kv: kv[1][1])
            lines.append(
                f"double faults of the held-out sets ({len(self.pair_nearest)} pairs): "
                + ("; ".join(f"{p} looks like {n[0]} ({n[1]:.1f} sigma)"
                             for p, n in sorted(alike.items())) if alike else
                   "the model says each is distinguishable from every single fault")
                + f" (pattern distance to the nearest single fault, smallest {closest[1][1]:.1f}"
                f" sigma: {closest[0]} from {closest[1][0]})")
            ind = [s for s in self.scores if s.double_indistinguishable]
            for s in ind:
                lines.append(f"  {s.name} on {s.set_name}: {s.double_indistinguishable} double "
                             "faults answered by a single fault the model cannot tell from "
                             f"them; top-2 over the others {s.double_top2_distinguishable:.3f}")
        if confusion:
            for s in self.scores:
                lines.append(f"confusion, {s.name} on {s.set_name} (rows true, columns "
                             "predicted):")
                lab = [str(v) for v in s.confusion["true"].values]
                lines.append(" " * 26 + " ".join(f"{x[:10]:>10s}" for x in lab))
                for lb, row in zip(lab, s.confusion.values, strict=True):
                    lines.append(f"  {lb[:24]:24s}" + " ".join(f"{int(v):10d}" for v in row))
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        out = []
        for s in self.scores:
            d = {k: getattr(s, k) for k in ("name", "set_name", "n_single", "top1", "top3",
                                            "top1_distinguishable", "indistinguishable",
                                            "n_double", "double_top2", "severity_mae", "ece",
                                            "max_wrong_confidence", "unknown", "temperature",
                                            "ece_sd", "ece_null", "unknown_wrong",
                                            "double_indistinguishable",
                                            "double_top2_distinguishable")}
            d["reliability"] = {k: s.reliability[k].values.tolist()
                                for k in s.reliability.data_vars}
            d["confusion"] = {"labels": [str(v) for v in s.confusion["true"].values],
                              "counts": s.confusion.values.tolist()}
            out.append(d)
        return {"scores": out, "undetectable": list(self.undetectable),
                "groups": sorted({tuple(sorted(g)) for g in self.groups.values()
                                  if len(g) > 1}),
                "n_train": self.n_train, "n_calibration": self.n_calibration,
                "n_folds": self.n_folds, "false_alarm": self.false_alarm,
                "thresholds": {k: float(v) for k, v in self.thresholds.items()},
                "pair_nearest": {k: [v[0], float(v[1])] for k, v in self.pair_nearest.items()},
                "novel": [{k: getattr(s, k) for k in ("name", "set_name", "n_cases",
                                                      "unknown", "called_healthy",
                                                      "max_confidence", "median_novelty")}
                          for s in self.novel],
                "units": {"severity_mae": "lost fraction (1)", "ece": "1",
                          "confidence": "1"}}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "evaluation") -> ProtocolResult:
        """The result back from :meth:`to_dict` (as ``railrig evaluate --format json``
        writes it; ``null`` numbers are NaN).  The trained diagnosers are not part of it.

        Raises
        ------
        InputError
            A missing or mistyped field, named by ``source`` and its path
            (``scores[1].confusion.counts``).
        """
        def get(d, key, where, kind):
            if not isinstance(d, Mapping) or key not in d:
                raise InputError(f"{source}: {where}{key}: missing (expected the result "
                                 "'railrig evaluate --format json' writes)")
            value = d[key]
            ok = (value is None or isinstance(value, int | float)) if kind is float else \
                isinstance(value, kind) and not (kind is int and isinstance(value, bool))
            if not ok:
                raise InputError(f"{source}: {where}{key}: expected {kind.__name__}, got "
                                 f"{type(value).__name__}")
            return float("nan") if kind is float and value is None else value

        scores = []
        for k, s in enumerate(get(data, "scores", "", list)):
            w = f"scores[{k}]."
            rel = get(s, "reliability", w, dict)
            table = xr.Dataset({name: ("bin", np.array(get(rel, name, w + "reliability.", list),
                                                       dtype=float))
                                for name in ("lower", "upper", "count", "confidence",
                                             "accuracy")})
            table = table.assign(count=table["count"].astype(int)).assign_coords(
                bin=np.arange(table.sizes["bin"]))
            conf = get(s, "confusion", w, dict)
            labels = [str(v) for v in get(conf, "labels", w + "confusion.", list)]
            counts = np.array(get(conf, "counts", w + "confusion.", list), dtype=int).reshape(
                len(labels), len(labels))
            numbers = {key: get(s, key, w, float) for key in (
                "top1", "top3", "top1_distinguishable", "double_top2", "severity_mae", "ece",
                "max_wrong_confidence", "unknown", "temperature")}
            numbers.update({key: get(s, key, w, float) for key in (
                "ece_sd", "ece_null", "unknown_wrong", "double_top2_distinguishable")
                if key in s})   # optional fields
            if "double_indistinguishable" in s:
                numbers["double_indistinguishable"] = get(s, "double_indistinguishable", w,
                                                          int)
            scores.append(HeldOutScore(
                name=get(s, "name", w, str), set_name=get(s, "set_name", w, str),
                n_single=get(s, "n_single", w, int), n_double=get(s, "n_double", w, int),
                indistinguishable=get(s, "indistinguishable", w, int), reliability=table,
                confusion=xr.DataArray(counts, dims=("true", "predicted"),
                                       coords={"true": labels, "predicted": labels},
                                       attrs={"units": "cases"}), **numbers))
        groups = {str(m): frozenset(map(str, g)) for g in get(data, "groups", "", list)
                  for m in g}
        novel = []
        for k, s in enumerate(data.get("novel", []) if isinstance(data, Mapping) else []):
            w = f"novel[{k}]."
            novel.append(NovelScore(
                name=get(s, "name", w, str), set_name=get(s, "set_name", w, str),
                n_cases=get(s, "n_cases", w, int),
                **{key: get(s, key, w, float) for key in (
                    "unknown", "called_healthy", "max_confidence", "median_novelty")}))
        optional = {}
        if "n_folds" in data:
            optional["n_folds"] = get(data, "n_folds", "", int)
        if "false_alarm" in data:
            optional["false_alarm"] = get(data, "false_alarm", "", float)
        if "pair_nearest" in data:
            optional["pair_nearest"] = {str(k): (str(v[0]), float(v[1])) for k, v in
                                        get(data, "pair_nearest", "", dict).items()}
        if "thresholds" in data:
            optional["thresholds"] = {str(k): float(v) for k, v in
                                      get(data, "thresholds", "", dict).items()}
        return cls(tuple(scores), groups, tuple(map(str, get(data, "undetectable", "", list))),
                   get(data, "n_train", "", int), get(data, "n_calibration", "", int),
                   novel=tuple(novel), **optional)


def run_protocol(train: xr.Dataset, heldout: Mapping[str, xr.Dataset], model, *,
                 trainers: Mapping[str, Callable[[xr.Dataset], Any]] | None = None,
                 n_folds: int = 5, seed: int = 0, unknown_below: float = 0.0,
                 false_alarm: float = FALSE_ALARM,
                 novel: Mapping[str, xr.Dataset] | None = None) -> ProtocolResult:
    """Train, calibrate by cross-fitting and score (see the module docstring).

    Parameters
    ----------
    train : xarray.Dataset
        The training set.
    heldout : mapping of name to dataset
        Held-out sets (other seeds, scatter, severities, combinations).
    model : Model
        The nominal model (fuzzy rules and distinguishability).
    trainers : mapping of name to callable, optional
        ``trainer(train_set) -> diagnoser``; default a neural ensemble of five networks and
        the fuzzy rule base.
    n_folds : int
        Folds by operating condition of the cross-fitting (:func:`cross_fit`).
    seed : int
        Seed of the folds and of the networks.
    unknown_below : float
        Best confidence below which an answer also counts as ``unknown`` (0: only the
        distance test decides).
    false_alarm : float
        Stated share of in-set cases of new conditions the distance test calls unknown.
    novel : mapping of name to dataset, optional
        Sets of faults outside the candidate set (:func:`score_novel`).
    """
    from .fuzzy import FuzzyDiagnoser
    from .neural import NeuralDiagnoser

    if not heldout:
        raise InputError("run_protocol: give at least one held-out set")
    known = {str(v) for v in train["label"].values}
    for set_name, ds in (novel or {}).items():
        if all(str(v) == HEALTHY or str(v) in known for v in ds["label"].values):
            raise InputError(f"novel set '{set_name}' has no fault outside the candidate "
                             f"set ({', '.join(sorted(known))})")
    if trainers is None:
        trainers = {"neural": lambda t: NeuralDiagnoser(seed=seed, n_members=5).fit(t),
                    "fuzzy": lambda t: FuzzyDiagnoser(inference="pattern").fit(t, model)}
    fitted, thresholds, n_folds_used = {}, {}, 0
    for name, trainer in trainers.items():
        diag, cf = cross_fit(trainer, train, n_folds=n_folds, seed=seed,
                             false_alarm=false_alarm)
        fitted[name] = diag
        thresholds[name] = cf.threshold
        n_folds_used = cf.n_folds
    fz = fitted.get("fuzzy") or FuzzyDiagnoser().fit(train, model)
    dist = distinguishability(fz)
    pairs = sorted({"+".join(sorted(faulty_elements(str(v)))) for ds in heldout.values()
                    for v in ds["label"].values if len(faulty_elements(str(v))) == 2})
    if pairs and getattr(fz, "curves", None) is None:  # the fault curves of every candidate
        fz = FuzzyDiagnoser(inference="pattern").fit(train, model)
    pair_dist = pair_distinguishability(fz, model, pairs) if pairs else {"groups": {},
                                                                          "nearest": {}}
    scores = []
    for set_name, ds in heldout.items():
        for name, diag in fitted.items():
            scores.append(score(diag, ds, name, set_name, groups=dist["groups"],
                                unknown_below=unknown_below,
                                pair_groups=pair_dist["groups"]))
    novel_scores = tuple(score_novel(diag, ds, name, set_name, unknown_below=unknown_below)
                         for set_name, ds in (novel or {}).items()
                         for name, diag in fitted.items())
    return ProtocolResult(tuple(scores), dist["groups"], tuple(dist["undetectable"]),
                          int(train.sizes["case"]), int(train.sizes["case"]), fitted,
                          novel=novel_scores, n_folds=n_folds_used,
                          false_alarm=float(false_alarm), thresholds=thresholds,
                          pair_nearest=pair_dist["nearest"])


def plot_reliability(scores: Sequence[HeldOutScore], path):
    """Reliability diagrams (accuracy against confidence per bin, with the bin counts and the
    binomial standard deviation of each bin's accuracy as error bars), one panel per
    diagnoser and held-out set, titled with the ECE, its standard deviation and the ECE of a
    calibrated diagnoser on the same bins (:func:`ece_sampling`); written atomically.
    Returns the figure."""
    from ..plotting import plt, save_figure

    scores = list(scores)
    if not scores:
        raise InputError("plot_reliability: nothing to draw")
    fig, axes = plt.subplots(1, len(scores), figsize=(2.8 * len(scores) + 0.6, 3.2),
                             squeeze=False)
    for ax, s in zip(axes[0], scores, strict=True):
        t = s.reliability
        mid = 0.5 * (t["lower"].values + t["upper"].values)
        ax.bar(mid, np.nan_to_num(t["accuracy"].values), width=0.09, color="tab:blue",
               alpha=0.7, label="accuracy")
        n_b = t["count"].values
        acc = t["accuracy"].values
        with np.errstate(invalid="ignore", divide="ignore"):
            p_b = (np.round(np.nan_to_num(acc) * n_b) + 1.0) / (n_b + 2.0)
            err = np.where(n_b > 0, np.sqrt(p_b * (1 - p_b) / np.maximum(n_b, 1)), np.nan)
        ax.errorbar(mid, acc, yerr=err, fmt="none", ecolor="k", elinewidth=0.8, capsize=2,
                    label="binomial sd")
        ax.plot([0, 1], [0, 1], "k--", lw=0.8, label="perfect calibration")
        for x, n in zip(mid, t["count"].values, strict=True):
            if n:
                ax.text(x, 0.02, str(int(n)), ha="center", fontsize=6, color="white")
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_xlabel("confidence")
        ax.set_ylabel("accuracy")
        ax.set_title(f"{s.name}, {s.set_name}\nECE {s.ece:.3f} ± {s.ece_sd:.3f} (calibrated: "
                     f"{s.ece_null:.3f}), T {s.temperature:.2f}", fontsize=8)
    axes[0][0].legend(fontsize=6, loc="upper left")
    fig.tight_layout()
    save_figure(fig, path)
    return fig
