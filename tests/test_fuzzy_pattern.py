"""The fuzzy diagnoser's pattern inference: fault curves over the training severity range, the
distance whitened by the healthy scatter, and its confidences against closed forms."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fuzzy_cases import as_dataset, coach_damper_set, coach_on_stand, one_fault_diagnoser
from railrig.diagnosis import FuzzyDiagnoser
from railrig.diagnosis.fuzzy import PATTERN_FACTORS, curve_factors, healthy_whitener
from railrig.diagnosis.protocol import expected_calibration_error, fit_temperature
from railrig.errors import InputError


def ledoit_wolf_by_hand(X: np.ndarray) -> np.ndarray:
    """Ledoit & Wolf, J. Multivariate Analysis 88 (2004) 365-411, Lemma 3.2 and eq. 14, with
    their norm ||A||^2 = tr(A A^T)/p: S the (1/n) sample covariance of the centred rows,
    m = <S, I>, d^2 = ||S - m I||^2, b^2 = min(d^2, (1/n^2) sum_k ||x_k x_k^T - S||^2),
    Sigma = (b^2/d^2) m I + (1 - b^2/d^2) S."""
    n, p = X.shape
    Xc = X - X.mean(axis=0)
    S = Xc.T @ Xc / n
    m = np.trace(S) / p
    d2 = np.sum((S - m * np.eye(p)) ** 2) / p
    b2 = sum(np.sum((np.outer(x, x) - S) ** 2) / p for x in Xc) / n ** 2
    b2 = min(b2, d2)
    return b2 / d2 * m * np.eye(p) + (1 - b2 / d2) * S


def correlated_covariance(p: int, rng: np.random.Generator) -> np.ndarray:
    A = rng.standard_normal((p, p))
    return A @ A.T / p + 0.2 * np.eye(p)


def test_whitened_distance_is_the_mahalanobis_distance_of_the_shrinkage_covariance():
    rng = np.random.default_rng(3)
    p = 12
    Sigma = correlated_covariance(p, rng)
    # fewer cases than features would do too; 30 cases give a shrinkage strictly in (0, 1)
    R = rng.multivariate_normal(np.zeros(p), Sigma, size=30)
    W = healthy_whitener(R)
    ref = ledoit_wolf_by_hand(R)
    a, b = rng.standard_normal((2, 5, p))
    d2 = np.sum(((a - b) @ W) ** 2, axis=1)
    d2_ref = np.einsum("ij,ij->i", a - b, np.linalg.solve(ref, (a - b).T).T)
    # the inverse square root comes from a symmetric eigendecomposition of a matrix of
    # condition number < 1e3: rounding error ~ cond * 1e-16 = 1e-13, checked to 1e-9
    np.testing.assert_allclose(d2, d2_ref, rtol=1e-9)
    np.testing.assert_allclose(W, W.T, atol=1e-12)
    with pytest.raises(InputError, match="at least 2 healthy residuals"):
        healthy_whitener(R[:1])


def test_fault_curves_cover_the_training_severity_range():
    # 30-80 % lost: factors 0.7 down to 0.2, the reference 0.5 and the inner points
    assert curve_factors([0.3, 0.8]) == (0.7, 0.6, 0.5, 0.35, 0.2)
    assert curve_factors([0.5]) == (0.5,)
    assert curve_factors(None) == PATTERN_FACTORS
    with pytest.raises(InputError, match=r"candidate severities must lie in \(0, 1\)"):
        curve_factors([0.0, 0.8])


def test_whitened_confidences_are_the_bayes_posterior_of_two_gaussian_classes(tmp_path):
    # two classes N(0, S) (healthy) and N(mu, S) (fault), S correlated: with equal priors the
    # posterior log-odds is mu^T S^-1 x - mu^T S^-1 mu / 2 (linear discriminant; R. O. Duda,
    # P. E. Hart, D. G. Stork, Pattern Classification, 2nd ed., Wiley 2001, sec. 2.6.2,
    # the case of equal covariance matrices). The whitened rules fire with exp(-r^2/2), r
    # the Mahalanobis distance under the shrinkage estimate S_hat of the healthy residuals:
    # their log-odds must be that closed form with S_hat
    rng = np.random.default_rng(11)
    p = 8
    Sigma = correlated_covariance(p, rng)
    mu = rng.standard_normal(p)
    mu *= 2.5 / np.sqrt(mu @ np.linalg.solve(Sigma, mu))  # Mahalanobis separation 2.5
    R = rng.multivariate_normal(np.zeros(p), Sigma, size=4000)
    fz = one_fault_diagnoser(mu, R, "whitened")
    y = rng.integers(0, 2, 400)
    X = rng.multivariate_normal(np.zeros(p), Sigma, size=400) + y[:, None] * mu
    L, labels = fz.log_confidences(as_dataset(X))
    assert labels == ["damper", "healthy"]
    S_hat = ledoit_wolf_by_hand(R)
    w = np.linalg.solve(S_hat, mu)
    log_odds = X @ w - 0.5 * mu @ w
    # both routes are exact up to rounding (eigendecomposition against a solve of a matrix
    # of condition number < 1e3, values of order 10): 1e-9 absolute is > 1e3 x that
    np.testing.assert_allclose(L[:, 0] - L[:, 1], log_odds, atol=1e-9)
    # saved and loaded, the whitened diagnoser answers the same
    fz.save(tmp_path / "fz.json")
    back = FuzzyDiagnoser.from_dict(json.loads((tmp_path / "fz.json").read_text()))
    assert back.metric == "whitened"
    np.testing.assert_allclose(back.log_confidences(as_dataset(X))[0], L, atol=1e-9)


def test_a_diagnoser_file_with_a_bad_metric_is_refused():
    rng = np.random.default_rng(5)
    doc = one_fault_diagnoser(np.ones(3), rng.standard_normal((10, 3)), "whitened").to_dict()
    with pytest.raises(InputError,
                       match="'metric' must be diagonal, whitened or shrunk, got 'auto'"):
        FuzzyDiagnoser.from_dict({**doc, "metric": "auto"})
    with pytest.raises(InputError, match="a whitened fuzzy diagnoser needs 'healthy_residuals'"):
        FuzzyDiagnoser.from_dict({**doc, "healthy_residuals": None})
    # a file written before the metric existed is read as the diagonal distance
    old = {k: v for k, v in doc.items() if k not in ("metric", "healthy_residuals")}
    assert FuzzyDiagnoser.from_dict(old).metric == "diagonal"


def test_whitening_calibrates_where_the_diagonal_distance_does_not():
    # the same two classes, 4000 labelled draws: the temperature fitted by maximum likelihood
    # is 1 for the exact posterior (whitened), far from 1 for the distance that ignores the
    # correlation of the features (diagonal); at T = 1 the whitened confidences are
    # calibrated, the diagonal ones are not
    rng = np.random.default_rng(12)
    p = 8
    Sigma = correlated_covariance(p, rng)
    mu = rng.standard_normal(p)
    mu *= 2.0 / np.sqrt(mu @ np.linalg.solve(Sigma, mu))
    R = rng.multivariate_normal(np.zeros(p), Sigma, size=4000)
    y = rng.integers(0, 2, 4000)
    X = rng.multivariate_normal(np.zeros(p), Sigma, size=4000) + y[:, None] * mu
    truth = np.where(y == 1, 0, 1)  # column of the true label: damper 0, healthy 1
    found = {}
    for metric in ("whitened", "diagonal"):
        L, _ = one_fault_diagnoser(mu, R, metric).log_confidences(as_dataset(X))
        T = fit_temperature(L, truth)
        P = np.exp(L - L.max(axis=1, keepdims=True))
        P /= P.sum(axis=1, keepdims=True)
        ece, _ = expected_calibration_error(P.max(axis=1), np.argmax(P, axis=1) == truth)
        found[metric] = (T, ece)
    # maximum-likelihood T of a correctly specified logistic model on 4000 cases: standard
    # error ~ 1/sqrt(N I) with I of order 0.3 per case, about 0.03; 0.15 is 5 of them, and
    # the covariance estimate from 4000 residuals moves the log-odds by ~sqrt(p/N) = 4 %
    assert abs(found["whitened"][0] - 1.0) < 0.15, found
    # a calibrated classifier's ECE on 4000 cases in 10 bins is ~0.01 by sampling alone
    assert found["whitened"][1] < 0.03, found
    # measured while writing the test: whitened T 1.01, ECE 0.004; diagonal T 0.48 (its
    # squared distances are too small along the directions of small variance), ECE 0.11,
    # ten times the sampling level
    assert abs(found["diagonal"][0] - 1.0) > 0.3 and found["diagonal"][1] > 0.06, found


# ------------------------------------------------------------ on a dataset of the coach model

@pytest.fixture(scope="module")
def coach():
    return coach_on_stand()


@pytest.fixture(scope="module")
def damper_set():
    return coach_damper_set()


def test_the_metric_choice_follows_the_cross_validated_log_likelihood(coach, damper_set):
    fz = FuzzyDiagnoser(inference="pattern", metric="auto").fit(damper_set, coach)
    nll = fz.metric_nll
    assert set(nll) == {"diagonal", "whitened", "standard_error"}
    assert all(np.isfinite(v) and v >= 0 for v in nll.values())
    # the one-standard-error rule
    expected = ("whitened" if nll["diagonal"] - nll["whitened"] > nll["standard_error"]
                else "diagonal")
    assert fz.metric == expected
    # the fault curves span the data card's 30-80 % lost, not more
    assert fz.factors == (0.7, 0.6, 0.5, 0.35, 0.2) and fz.curves.shape[1] == 5
    # each metric ranks the training set's faulty cases: severity read at the nearest curve
    # point lies in the curve's range
    for metric in ("diagonal", "whitened", "shrunk"):
        f = FuzzyDiagnoser(inference="pattern", metric=metric).fit(damper_set, coach)
        d = f.diagnose_dataset(damper_set.isel(case=slice(0, 12)))
        sev = [s.severity for x in d for s in x.suspects if s.label != "healthy"
               and "+" not in s.label]
        assert min(sev) >= 0.3 - 1e-12 and max(sev) <= 0.8 + 1e-12
    with pytest.raises(InputError, match="metric must be one of auto, diagonal, whitened, shrunk"):
        FuzzyDiagnoser(inference="pattern", metric="cosine")


def test_cli_evaluate_keeps_one_metric_and_saves_it(damper_set, tmp_path, capsys):
    from railrig import diagnosis as D
    from railrig.cli import main

    a = tmp_path / "a.nc"
    D.save_dataset(damper_set, a)
    for metric in ("whitened", "auto"):
        out = tmp_path / metric
        code = main(["evaluate", str(a), "--test", str(a), "--diagnoser", "fuzzy", "--folds",
                     "3", "--fuzzy-metric", metric, "--save", str(out)])
        assert code == 0, capsys.readouterr().err
        doc = json.loads((out / "fuzzy.json").read_text())
        assert doc["metric"] in ("diagonal", "whitened")
        if metric == "whitened":
            assert doc["metric"] == "whitened" and len(doc["healthy_residuals"]) == 24
        else:
            assert set(doc["metric_nll"]) == {"diagonal", "whitened", "standard_error"}
    capsys.readouterr()
    assert main(["evaluate", str(a), "--test", str(a), "--fuzzy-metric", "cosine"]) == 2
