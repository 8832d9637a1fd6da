"""The top-label calibration of the fuzzy diagnoser (a logistic map of the top confidence
with a covariate, the order of the suspects kept): recovery of a known logistic law, the
identity, the exact order, the bounds, the choice on held folds, files."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.special import expit, log_softmax

from fuzzy_cases import as_dataset, one_fault_diagnoser
from railrig.diagnosis import FuzzyDiagnoser
from railrig.diagnosis.protocol import (
    calibrated_log_confidence,
    choose_top_label,
    fit_top_label,
    top_label_design,
    top_label_log_odds,
    top_label_map,
)
from railrig.errors import InputError

IDENTITY = np.array([0.0, 1.0, 0.0, 0.0])


def logistic_cases(n: int, w: np.ndarray, rng: np.random.Generator):
    """Log-odds ``ℓ``, covariate ``t`` and outcomes drawn with ``P(right) = σ(x·w)``."""
    ell = rng.normal(1.5, 1.5, n)
    t = rng.uniform(-1.0, 1.0, n)
    right = rng.random(n) < expit(top_label_design(ell, t) @ w)
    return ell, t, right


def standard_errors(ell: np.ndarray, t: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Asymptotic standard errors of the maximum-likelihood logistic weights: the square
    roots of the diagonal of the inverse Fisher information ``(Xᵀ diag(p(1 − p)) X)⁻¹``
    (D. W. Hosmer, S. Lemeshow, R. X. Sturdivant, *Applied Logistic Regression*, 3rd ed.,
    Wiley 2013, §2.4)."""
    X = top_label_design(ell, t)
    p = expit(X @ w)
    return np.sqrt(np.diag(np.linalg.inv(X.T @ (X * (p * (1 - p))[:, None]))))


def test_the_fit_recovers_a_known_logistic_law():
    rng = np.random.default_rng(11)
    w_true = np.array([0.5, 0.7, 0.4, 0.3])
    ell, t, right = logistic_cases(200_000, w_true, rng)
    w = fit_top_label(ell, t, right)
    se = standard_errors(ell, t, w_true)
    # the prior pulls by about inv(Fisher) (w - w0) / s^2, below 1e-4 here (Fisher ~ 2e4 per
    # weight on 200 000 cases, s = 2.5); the estimate is then within a few standard errors
    # (0.004-0.01 here): 5 of them, a 6e-7 chance per weight of a false failure
    np.testing.assert_array_less(np.abs(w - w_true), 5 * se)
    # and the standard errors are small enough for the check to mean something
    assert se.max() < 0.02


def test_calibrated_top_confidences_give_back_the_identity():
    # outcomes drawn with P(right) = c exactly: the fitted map is the identity within its
    # statistical error, and the identity weights map every confidence onto itself
    rng = np.random.default_rng(12)
    ell, t, right = logistic_cases(200_000, IDENTITY, rng)
    w = fit_top_label(ell, t, right)
    se = standard_errors(ell, t, IDENTITY)
    np.testing.assert_array_less(np.abs(w - IDENTITY), 5 * se)  # as above: 5 standard errors
    Q = log_softmax(rng.normal(0.0, 3.0, (500, 7)), axis=1)
    # the identity map only re-adds and re-subtracts the same log-sum-exp: rounding of
    # numbers of size ~20, 1e-13 absolute; 1e-10 is a thousand times that
    np.testing.assert_allclose(top_label_map(Q, rng.uniform(-1, 1, 500), IDENTITY, 0.999), Q,
                               atol=1e-10)


@pytest.mark.parametrize("w", [np.array([0.8, 0.6, 0.5, 1.2]),
                               np.array([-40.0, 0.0, 0.0, 0.0]),   # every c' at the floor
                               np.array([40.0, 0.0, 0.0, 0.0]),    # every c' at the cap
                               np.array([0.0, -1.0, 3.0, -2.0])])
def test_the_map_keeps_the_order_and_the_ratios_of_the_suspects(w):
    rng = np.random.default_rng(13)
    n, k = 3000, 6
    Q = log_softmax(rng.normal(0.0, 2.5, (n, k)) * rng.uniform(0.1, 4.0, (n, 1)), axis=1)
    t = rng.uniform(-1.0, 1.0, n)
    cap = 0.99
    M = top_label_map(Q, t, w, cap)
    rows = np.arange(n)
    top = np.argmax(Q, axis=1)
    # rows still sum to one (rounding of a log-sum-exp of six terms: 1e-15; 1e-12)
    np.testing.assert_allclose(np.exp(M).sum(axis=1), 1.0, atol=1e-12)
    # the top suspect stays at least as likely as every other one (at the floor the two
    # are equal, to rounding: 1e-12 in log)
    others = M.copy()
    others[rows, top] = -np.inf
    assert np.all(M[rows, top] >= others.max(axis=1) - 1e-12)
    # the others keep their log-ratios exactly (one common shift per row; rounding 1e-12)
    D = (M - Q)
    D[rows, top] = np.nan
    np.testing.assert_allclose(np.nanmax(D, axis=1), np.nanmin(D, axis=1), atol=1e-12)
    # so the order of the suspects after the top one is the one before
    rest_before = np.argsort(-np.where(np.arange(k) == top[:, None], np.inf, Q), axis=1,
                             kind="stable")
    rest_after = np.argsort(-np.where(np.arange(k) == top[:, None], np.inf, M), axis=1,
                            kind="stable")
    np.testing.assert_array_equal(rest_before, rest_after)
    # a raised confidence never exceeds the cap (or the confidence before, when higher)
    c, c_new = np.exp(Q[rows, top]), np.exp(M[rows, top])
    assert np.all(c_new <= np.maximum(c, cap) * (1 + 1e-12))


def test_the_floor_and_the_cap_are_the_stated_confidences():
    # one case, c = 0.5, p2 = 0.3, p3 = 0.2: the floor p2/(1 - c + p2) = 0.375 and the cap
    Q = np.log(np.array([[0.5, 0.3, 0.2]]))
    low = top_label_map(Q, np.zeros(1), np.array([-40.0, 0, 0, 0]), 0.9)
    # closed forms of two ratios of the three numbers: rounding only, 1e-12
    np.testing.assert_allclose(np.exp(low[0]), [0.375, 0.375, 0.25], atol=1e-12)
    high = top_label_map(Q, np.zeros(1), np.array([40.0, 0, 0, 0]), 0.9)
    np.testing.assert_allclose(np.exp(high[0]), [0.9, 0.06, 0.04], atol=1e-12)


def sharpness_cases(n: int, calibrated: bool, rng: np.random.Generator):
    """Untempered logits of 4 classes (healthy the last); the true class drawn from
    ``softmax(L)`` (calibrated) or from ``softmax(L (1 + 0.9 t))``, sharper with the
    covariate ``t``, which no single temperature can calibrate."""
    L = rng.normal(0.0, 1.5, (n, 4))
    t = rng.uniform(-1.0, 1.0, n)
    sharp = np.ones(n) if calibrated else 1.0 + 0.9 * t
    P = np.exp(log_softmax(L * sharp[:, None], axis=1))
    truth = (P.cumsum(axis=1) < rng.random(n)[:, None]).sum(axis=1)
    folds = np.array_split(rng.permutation(n), 3)
    return L, truth, t, folds


def test_the_map_is_chosen_where_it_helps_on_held_folds_and_not_elsewhere():
    rng = np.random.default_rng(14)
    L, truth, t, folds = sharpness_cases(6000, False, rng)
    w, loss = choose_top_label(L, truth, t, folds, 3)
    assert w is not None
    assert loss["top_label"] < loss["global"] - loss["standard_error"]
    # a sharpness growing with t: the weight of t·ℓ is clearly positive (0.9-1.2 on six
    # seeds tried, standard error ~0.05 on 6000 cases; 0.3 is far below any of them)
    assert w["weights"][3] > 0.3 and w["cap"] == pytest.approx(6001 / 6002, abs=1e-15)
    L, truth, t, folds = sharpness_cases(6000, True, rng)
    w, loss = choose_top_label(L, truth, t, folds, 3)
    # calibrated already: the four weights cannot beat the global calibration on held folds
    # (on six seeds the held-fold gain was -0.002 to +0.0002, each below its standard error)
    assert w is None
    assert loss["top_label"] > loss["global"] - loss["standard_error"]


def diagnoser_with_top_label(weights) -> tuple[FuzzyDiagnoser, np.ndarray]:
    rng = np.random.default_rng(15)
    mu = np.array([3.0, -2.0, 1.0])
    fz = one_fault_diagnoser(mu, rng.standard_normal((40, 3)), "diagonal")
    fz.temperature, fz.healthy_offset = 1.7, 0.4
    fz.top_label = None if weights is None else {"weights": list(weights), "cap": 0.98}
    X = rng.standard_normal((60, 3)) + rng.uniform(0, 1.2, (60, 1)) * mu
    return fz, X


def test_the_diagnoser_applies_the_map_and_keeps_its_order(tmp_path):
    w = [0.9, 0.8, 0.0, 0.0]
    plain, X = diagnoser_with_top_label(None)
    mapped, _ = diagnoser_with_top_label(w)
    ds = as_dataset(X)
    before, after = plain.diagnose_dataset(ds), mapped.diagnose_dataset(ds)
    for b, a in zip(before, after, strict=True):
        assert [s.label for s in b.suspects] == [s.label for s in a.suspects]
    # the top confidence is the map's, from the calibrated logits (one formula, two routes:
    # rounding only, 1e-12)
    z = plain.normalised(X, np.zeros(60), np.zeros(60))
    logits, _, _ = plain._pattern_logits(z)
    Q = calibrated_log_confidence(logits, 1.7, np.array([0.0, 0.4]))
    M = top_label_map(Q, plain.calibration_covariate(ds)[:, 0], np.array(w), 0.98)
    np.testing.assert_allclose([d.best.confidence for d in after], np.exp(M.max(axis=1)),
                               atol=1e-12)
    _, ell, _ = top_label_log_odds(Q)
    assert np.any(np.abs(np.exp(M.max(axis=1)) - expit(ell)) > 0.01)  # it did change them
    path = tmp_path / "fz.json"
    mapped.save(path)
    back = FuzzyDiagnoser.from_dict(json.loads(path.read_text()))
    assert back.top_label == mapped.top_label
    again = back.diagnose_dataset(ds)
    np.testing.assert_allclose([d.best.confidence for d in again],
                               [d.best.confidence for d in after], atol=1e-12)


@pytest.mark.parametrize("bad", [{"weights": [1, 2, 3], "cap": 0.9},
                                 {"weights": [0, 1, 0, float("nan")], "cap": 0.9},
                                 {"weights": [0, 1, 0, 0], "cap": 1.0},
                                 {"weights": "0 1 0 0", "cap": 0.9},
                                 {"weights": [0, 1, 0, 0]}, [0, 1, 0, 0]])
def test_a_bad_top_label_field_is_a_clear_error(bad):
    fz, _ = diagnoser_with_top_label([0, 1, 0, 0])
    doc = fz.to_dict()
    doc["top_label"] = bad
    with pytest.raises(InputError, match="'top_label' must be null or"):
        FuzzyDiagnoser.from_dict(doc)


def test_the_fit_rejects_bad_input():
    with pytest.raises(InputError, match="no prediction"):
        fit_top_label(np.zeros(0), np.zeros(0), np.zeros(0, bool))
    with pytest.raises(InputError, match="prior_scale"):
        fit_top_label(np.zeros(3), np.zeros(3), np.ones(3, bool), prior_scale=0.0)
    rng = np.random.default_rng(18)
    L, truth, t, folds = sharpness_cases(300, True, rng)
    with pytest.raises(InputError, match="prior scales must be > 0"):
        choose_top_label(L, truth, t, folds, 3, prior_scales=(2.5, -1.0))


def test_every_answer_right_still_gives_a_bounded_map():
    # separable data (every top answer right): the likelihood alone has no finite optimum;
    # with the prior the weights are finite and the cap bounds every raised confidence
    rng = np.random.default_rng(16)
    L = rng.normal(0.0, 1.0, (900, 3))
    truth = np.argmax(L, axis=1)
    t = rng.uniform(-1.0, 1.0, 900)
    folds = np.array_split(rng.permutation(900), 3)
    w, loss = choose_top_label(L, truth, t, folds, None)
    # without a healthy column: the global calibration and one map at the default prior
    assert set(loss) == {"global", "top_label", "standard_error", "prior_scale", "split",
                         "healthy_covariate", "pooled 2.5"}
    assert loss["split"] == 0.0 and loss["prior_scale"] == 2.5
    assert all(np.isfinite(v) for v in loss.values())
    Q = log_softmax(L, axis=1)
    _, ell, _ = top_label_log_odds(Q)
    w_all = fit_top_label(ell, t, np.ones(900, bool))
    assert np.all(np.isfinite(w_all))
    cap = 901.0 / 902.0
    M = top_label_map(Q, t, w_all, cap)
    # nothing raised above Laplace's (n + 1)/(n + 2) for n = 900 (rounding: 1e-12)
    assert np.all(np.exp(M.max(axis=1)) <= np.maximum(np.exp(Q.max(axis=1)), cap) + 1e-12)


def test_a_new_calibration_drops_a_top_label_map_fitted_on_the_old_one():
    from railrig.diagnosis.protocol import calibrate

    fz, X = diagnoser_with_top_label([0.9, 0.8, 0.0, 0.0])
    ds = as_dataset(X)
    ds["label"] = ("case", np.array(["damper"] * 40 + ["healthy"] * 20))
    calibrate(fz, ds)
    assert fz.top_label is None


def test_answers_of_classes_not_mapped_keep_their_confidences():
    rng = np.random.default_rng(17)
    Q = log_softmax(rng.normal(0.0, 2.0, (2000, 5)), axis=1)
    mapped = np.array([True, True, True, False, False])  # e.g. two pair classes last
    M = top_label_map(Q, rng.uniform(-1, 1, 2000), np.array([1.0, 1.5, 0.5, 0.5]), 0.99,
                      mapped)
    top = np.argmax(Q, axis=1)
    kept = ~mapped[top]
    assert kept.any() and (~kept).any()
    # untouched rows are returned as they are (bit for bit); a mapped row is changed unless
    # its confidence is already above the cap (which never lowers it)
    np.testing.assert_array_equal(M[kept], Q[kept])
    same = np.abs(M - Q).max(axis=1) < 1e-12
    assert np.all(np.exp(Q.max(axis=1))[~kept & same] >= 0.99)
    assert np.mean(same[~kept]) < 0.5
