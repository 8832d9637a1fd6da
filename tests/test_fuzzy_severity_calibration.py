"""The calibration conditional on the diagnoser's own severity estimate: the fit against a
case whose conditional posterior is known in closed form, its convexity, the old
two-parameter fit as its constant design, and the fuzzy diagnoser applying and keeping it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fuzzy_cases import as_dataset, one_fault_diagnoser
from railrig.diagnosis import FuzzyDiagnoser
from railrig.diagnosis.protocol import (
    SLOPE_BOUNDS,
    design_log_confidence,
    fit_design_calibration,
    fit_temperature_offset,
    severity_design,
)
from railrig.errors import InputError

SPAN = (0.3, 0.8)
SLOPES = (0.5, 4.0)  # true slopes at the two ends of the span
OFFSET = np.log(0.6 / 0.4)  # healthy prior 0.6: b = ln(π_h / π_f)


def separating_classes(n: int, rng: np.random.Generator):
    """Fault (column 0) and healthy (column 1) with prior 0.4 / 0.6; given the covariate
    ``s`` (uniform on the span), ``x ~ N(±d(s)/2, 1)`` (fault +, healthy −) with the
    separation ``d(s)`` growing linearly from ``SLOPES[0]`` to ``SLOPES[1]``.

    The posterior log-odds fault : healthy are, in closed form (Bayes' rule with two
    Gaussians of unit variance), ``d(s) x − ln(π_h/π_f)``; with the logits
    ``L = [x, 0]`` they are exactly ``softmax(L · d(s) + b e_healthy)``, ``b = ln(π_h/π_f)``,
    ``d(s) = (1 − t) β_lo + t β_hi``: the conditional model with known parameters."""
    s = rng.uniform(*SPAN, n)
    t = (s - SPAN[0]) / (SPAN[1] - SPAN[0])
    d = (1 - t) * SLOPES[0] + t * SLOPES[1]
    healthy = rng.random(n) < 0.6
    x = rng.standard_normal(n) + np.where(healthy, -0.5, 0.5) * d
    L = np.column_stack([x, np.zeros(n)])
    return s, L, healthy.astype(int), d


def test_the_fit_recovers_a_posterior_known_in_closed_form():
    rng = np.random.default_rng(2017)
    s, L, cols, d = separating_classes(40_000, rng)
    X = severity_design(s, SPAN)
    w, b = fit_design_calibration(L, cols, X, offset_column=1)
    # asymptotic standard errors of the maximum-likelihood estimate: the inverse Fisher
    # information of this logistic model, features (x(1 − t), x t, −1) of the log-odds
    x = L[:, 0]
    phi = np.column_stack([x * X[:, 0], x * X[:, 1], -np.ones_like(x)])
    p = 1 / (1 + np.exp(-(d * x - OFFSET)))
    se = np.sqrt(np.diag(np.linalg.inv((phi * (p * (1 - p))[:, None]).T @ phi)))
    # five standard errors: a false failure has probability < 1e-6 per parameter, and the
    # optimiser's own error (gradient tolerance ~1e-5 relative) is far below one
    np.testing.assert_array_less(np.abs(np.append(w, b) - (*SLOPES, OFFSET)), 5 * se)
    # the check is sharp: 40 000 cases pin each parameter to better than 10 % (one s.e.)
    assert np.all(se < 0.1 * np.abs([*SLOPES, OFFSET]))
    # the global temperature cannot follow the growing separation: larger log-loss
    T, b1 = fit_temperature_offset(L, cols, 1)
    rows = np.arange(len(cols))
    glob = -design_log_confidence(L, np.ones((len(cols), 1)), [1 / T], 1, b1)[rows, cols]
    cond = -design_log_confidence(L, X, w, 1, b)[rows, cols]
    bayes = -design_log_confidence(L, X, SLOPES, 1, OFFSET)[rows, cols]
    # the conditional fit is within sampling noise of the Bayes posterior's log-loss (3
    # parameters fitted: optimism ~3/n = 1e-4, Akaike) and clearly better than the global
    assert cond.mean() <= bayes.mean() + 1e-12
    assert bayes.mean() - cond.mean() < 1e-3
    assert glob.mean() - cond.mean() > 10 * (bayes.mean() - cond.mean() + 1e-4)


def test_the_negative_log_likelihood_is_convex_in_the_parameters():
    rng = np.random.default_rng(5)
    s, L, cols, _ = separating_classes(500, rng)
    X = severity_design(s, SPAN)
    rows = np.arange(len(cols))

    def nll(v):
        return -np.mean(design_log_confidence(L, X, v[:2], 1, v[2])[rows, cols])

    for _ in range(200):
        a, c = rng.uniform([0, 0, -3], [6, 6, 3], (2, 3))
        # exact inequality of a convex function, up to the rounding of sums of ~500 terms
        assert nll((a + c) / 2) <= (nll(a) + nll(c)) / 2 + 1e-12


def test_a_constant_design_is_the_temperature_and_offset_fit():
    rng = np.random.default_rng(11)
    s, L, cols, _ = separating_classes(3000, rng)
    T, b = fit_temperature_offset(L, cols, 1)
    w, b2 = fit_design_calibration(L, cols, np.ones((len(cols), 1)), offset_column=1)
    # the same convex two-parameter optimum from the same start; the optimisers stop at
    # a gradient tolerance of ~1e-5, which moves the parameters by ~1e-4 relative at most
    assert w[0] == pytest.approx(1 / T, rel=1e-3)
    assert b2 == pytest.approx(b, rel=1e-3, abs=1e-4)
    # a design that cannot help (ŝ unrelated to the separation) keeps the slopes close
    X = severity_design(rng.uniform(*SPAN, len(cols)), SPAN)
    w3, _ = fit_design_calibration(L, cols, X, offset_column=1)
    assert np.all((w3 >= SLOPE_BOUNDS[0]) & (w3 <= SLOPE_BOUNDS[1]))
    # sampling spread of two slopes fitted on ~1500 cases each: a few per cent; 0.25
    assert abs(w3[0] - w3[1]) < 0.25 * w[0]
    with pytest.raises(InputError, match="design must be"):
        fit_design_calibration(L, cols, np.ones((3, 1)), offset_column=1)
    with pytest.raises(InputError, match="s_hi > s_lo"):
        severity_design(s, (0.5, 0.5))


def curved_diagnoser() -> FuzzyDiagnoser:
    """One fault whose curve grows along its factors (points at 0.7, 0.5, 0.2: severities
    0.3, 0.5, 0.8), unit scatter, healthy at 0."""
    mu = np.array([1.0, 2.0, -1.0])
    fz = one_fault_diagnoser(mu, np.eye(3), "diagonal")
    fz.curves = np.array([[mu * (1 - f) / 0.5 for f in fz.factors]])
    fz.severity_span = (0.3, 0.8)
    return fz


def test_the_diagnoser_applies_and_keeps_its_severity_calibration():
    fz = curved_diagnoser()
    fz.temperature, fz.healthy_offset, fz.severity_slopes = 3.0, -0.4, (0.2, 1.5)
    rng = np.random.default_rng(3)
    # cases on the curve's points: the nearest point is the point, ŝ = 1 − f exactly
    on = fz.curves[0]
    got = fz.estimated_severity(as_dataset(on))
    np.testing.assert_allclose(got, [0.3, 0.5, 0.8], atol=1e-12)  # exact arithmetic
    X = np.vstack([on, fz.curves[0, 1] + 0.5 * rng.standard_normal((20, 3))])
    ds = as_dataset(X)
    s_hat = fz.estimated_severity(ds)
    assert np.all((s_hat >= 0.3 - 1e-12) & (s_hat <= 0.8 + 1e-12))
    L, labels = fz.log_confidences(ds)
    t = (s_hat - 0.3) / 0.5
    slope = (1 - t) * 0.2 + t * 1.5  # the interpolation, by hand
    z = L * slope[:, None]
    z[:, labels.index("healthy")] -= 0.4
    want = np.exp(z - z.max(axis=1, keepdims=True))
    want /= want.sum(axis=1, keepdims=True)
    back = FuzzyDiagnoser.from_dict(json.loads(json.dumps(fz.to_dict())))
    assert back.severity_slopes == (0.2, 1.5) and back.severity_span == (0.3, 0.8)
    for diag in (fz, back):
        conf = np.array([[{s.label: s.confidence for s in d.suspects}[lb] for lb in labels]
                         for d in diag.diagnose_dataset(ds)])
        # exact formulas on both sides, values of order 1: rounding only, 1e-12
        np.testing.assert_allclose(conf, want, atol=1e-12)
    # without slopes, the global temperature
    fz.severity_slopes = None
    conf = np.array([[{s.label: s.confidence for s in d.suspects}[lb] for lb in labels]
                     for d in fz.diagnose_dataset(ds)])
    z = L / 3.0
    z[:, labels.index("healthy")] -= 0.4
    want = np.exp(z - z.max(axis=1, keepdims=True))
    np.testing.assert_allclose(conf, want / want.sum(axis=1, keepdims=True), atol=1e-12)


@pytest.mark.parametrize("field, value, message", [
    ("severity_slopes", [0.2, -1.0], "must be two numbers > 0"),
    ("severity_slopes", "ab", "must be two numbers or null"),
    ("severity_span", [0.8, 0.3], "0 <= s_lo < s_hi < 1"),
    ("severity_span", None, "'severity_slopes' needs 'severity_span'"),
])
def test_a_bad_severity_calibration_in_a_file_is_named(field, value, message):
    fz = curved_diagnoser()
    fz.severity_slopes = (0.2, 1.5)
    with pytest.raises(InputError, match=message):
        FuzzyDiagnoser.from_dict({**fz.to_dict(), field: value})
