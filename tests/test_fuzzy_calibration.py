"""The fuzzy diagnoser's calibration (temperature and healthy-class offset) and its distance
shrunk towards the diagonal, against closed forms and direct formulas."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fuzzy_cases import as_dataset, coach_damper_set, coach_on_stand, one_fault_diagnoser
from railrig.diagnosis import FuzzyDiagnoser
from railrig.diagnosis.fuzzy import shrunk_whitener
from railrig.diagnosis.protocol import (
    calibrated_log_confidence,
    fit_temperature,
    fit_temperature_offset,
)
from railrig.errors import InputError


def two_gaussians(n: int, mu: float, prior_healthy: float, scale: float,
                  rng: np.random.Generator):
    """Draws ``x`` of two classes, fault ``N(mu, 1)`` (column 0) and healthy ``N(0, 1)``
    (column 1), healthy with probability ``prior_healthy``; the logits a distance diagnoser
    gives with its squared distances on a wrong scale and no prior,
    ``L = −(x − centre)²/(2 scale)``; and the column of the true class."""
    healthy = rng.random(n) < prior_healthy
    x = rng.standard_normal(n) + np.where(healthy, 0.0, mu)
    L = np.column_stack([-(x - mu) ** 2, -x ** 2]) / (2 * scale)
    return x, L, healthy.astype(int)


def test_temperature_and_healthy_offset_recover_the_bayes_posterior():
    # the exact posterior log-odds of healthy over fault is ln(pi/(1-pi)) - mu x + mu^2/2
    # (Bayes' rule with two unit-variance Gaussians; R. O. Duda, P. E. Hart, D. G. Stork,
    # Pattern Classification, 2nd ed., Wiley 2001, sec. 2.6.1). The logits' log-odds are
    # (mu^2/2 - mu x)/scale, so the calibration that makes them the posterior is exactly
    # T = 1/scale and b = ln(pi/(1-pi)) on the healthy column
    rng = np.random.default_rng(2)
    mu, prior, scale = 1.5, 0.75, 0.25
    x, L, truth = two_gaussians(200_000, mu, prior, scale, rng)
    T, b = fit_temperature_offset(L, truth, 1)
    # maximum-likelihood estimates of a correctly specified two-parameter logistic model:
    # standard error ~ 1/sqrt(n E[p(1-p)]), p(1-p) ~ 0.15 here, so ~0.006 for b and ~0.3 %
    # relative for 1/T on 200 000 cases; 0.06 and 3 % are ten of them
    assert b == pytest.approx(np.log(prior / (1 - prior)), abs=0.06)
    assert T == pytest.approx(1 / scale, rel=0.03)
    grid = np.linspace(-2.0, 3.5, 23)
    Lg = np.column_stack([-(grid - mu) ** 2, -grid ** 2]) / (2 * scale)
    Q = np.exp(calibrated_log_confidence(Lg, T, np.array([0.0, b])))
    exact = 1 / (1 + np.exp(-(np.log(prior / (1 - prior)) - mu * grid + mu ** 2 / 2)))
    # the errors of b and T above move a posterior by at most |db| + |x| |d(1/T)| / 4 ~ 0.01
    np.testing.assert_allclose(Q[:, 1], exact, atol=0.02)
    # a temperature alone cannot add the prior: its calibrated posterior stays off by more
    # than five times that tolerance somewhere on the grid (measured 0.27 at x = 1)
    T1 = fit_temperature(L, truth)
    Q1 = np.exp(calibrated_log_confidence(Lg, T1))
    assert np.abs(Q1[:, 1] - exact).max() > 0.1


def test_the_offset_is_not_fitted_where_it_is_not_identified():
    rng = np.random.default_rng(3)
    x, L, truth = two_gaussians(500, 6.0, 0.5, 1.0, rng)
    right = np.argmax(L, axis=1) == truth
    L, truth = L[right], truth[right]  # every answer right: no finite optimum
    assert fit_temperature_offset(L, truth, 1) == (fit_temperature(L, truth), 0.0)
    only_faults = truth == 0
    assert fit_temperature_offset(L[only_faults], truth[only_faults], 1)[1] == 0.0


def shrunk_by_hand(R: np.ndarray, lam: float) -> np.ndarray:
    """Schäfer & Strimmer (2005) target "D" written out: S = R^T R / n, Sigma = (1 - lam) S +
    lam diag(S)."""
    S = R.T @ R / R.shape[0]
    return (1 - lam) * S + lam * np.diag(np.diag(S))


@pytest.mark.parametrize("lam", [0.05, 0.3, 1.0])
def test_shrunk_whitener_is_the_inverse_of_the_shrunk_covariance(lam):
    rng = np.random.default_rng(7)
    n, p = 6, 15  # fewer residuals than features, as on a vehicle (S is singular)
    A = rng.standard_normal((p, p))
    R = rng.standard_normal((n, p)) @ A * rng.uniform(0.5, 3.0, p)
    W = shrunk_whitener(R, lam)
    Sigma = shrunk_by_hand(R, lam)
    # W W^T = Sigma^-1 (row-vector distances): both sides are formed from an SVD and a
    # solve of a matrix of condition number < 1/lam * max(s^2)/min(d) ~ 1e4 here; rounding
    # ~1e-16 x 1e4, so 1e-9 relative is > 1e3 x that
    inv = np.linalg.solve(Sigma, np.eye(p))
    np.testing.assert_allclose(W @ W.T, inv, rtol=1e-9, atol=1e-9 * np.abs(inv).max())
    a, b = rng.standard_normal((2, p))
    d2 = (a - b) @ inv @ (a - b)
    assert np.sum(((a - b) @ W) ** 2) == pytest.approx(d2, rel=1e-9)  # same reason
    with pytest.raises(InputError, match=r"shrinkage must be in \(0, 1\]"):
        shrunk_whitener(R, 0.0)


def test_shrunk_diagnoser_answers_with_its_temperature_and_offset(tmp_path):
    rng = np.random.default_rng(9)
    p = 5
    mu = rng.standard_normal(p) * 2
    R = rng.standard_normal((40, p)) @ rng.standard_normal((p, p))
    R /= np.sqrt(np.mean(R ** 2, axis=0))  # residuals in units of their rms, as fit() has
    fz = one_fault_diagnoser(mu, R, "shrunk", 0.3)
    fz.temperature, fz.healthy_offset = 2.5, -0.8
    X = rng.standard_normal((30, p)) + mu * (rng.random(30) < 0.5)[:, None]
    inv = np.linalg.inv(shrunk_by_hand(R, 0.3))
    # the untempered log confidences are -r^2/2 with r the Mahalanobis distance under the
    # shrunk covariance; the answers are softmax(L / T + b e_healthy)
    L = np.column_stack([-0.5 * np.einsum("ij,jk,ik->i", X - mu, inv, X - mu),
                         -0.5 * np.einsum("ij,jk,ik->i", X, inv, X)])
    want = np.exp(calibrated_log_confidence(L, 2.5, np.array([0.0, -0.8])))
    for diag in (fz, FuzzyDiagnoser.from_dict(json.loads(json.dumps(fz.to_dict())))):
        got = np.array([[{s.label: s.confidence for s in d.suspects}[lb]
                         for lb in ("damper", "healthy")] for d in diag.diagnose_dataset(
                             as_dataset(X))])
        # exact formulas on both sides, values of order 1, condition number < 1e3: 1e-9
        np.testing.assert_allclose(got, want, atol=1e-9)
    with pytest.raises(InputError, match="'shrinkage' must be in"):
        FuzzyDiagnoser.from_dict({**fz.to_dict(), "shrinkage": 1.5})


# ------------------------------------------------- train and evaluate build the same diagnoser

@pytest.fixture(scope="module")
def coach():
    return coach_on_stand()


@pytest.fixture(scope="module")
def damper_set():
    return coach_damper_set()


def test_train_saves_the_diagnoser_evaluate_scores(damper_set, tmp_path, capsys):
    from railrig import diagnosis as D
    from railrig.cli import main

    a = tmp_path / "a.nc"
    D.save_dataset(damper_set, a)
    code = main(["evaluate", str(a), "--test", str(a), "--diagnoser", "fuzzy", "--folds", "3",
                 "--save", str(tmp_path / "ev")])
    assert code == 0, capsys.readouterr().err
    code = main(["train", str(a), "--diagnoser", "fuzzy", "--split", "1,0,0", "--folds", "3",
                 "--fuzzy-inference", "pattern", "--save", str(tmp_path / "tr.json")])
    assert code == 0, capsys.readouterr().err
    ev = json.loads((tmp_path / "ev" / "fuzzy.json").read_text())
    tr = json.loads((tmp_path / "tr.json").read_text())
    # the same inference, the same automatic distance and the same cross-fitted calibration:
    # the same computation on the same cases, equal to rounding
    assert tr["inference"] == ev["inference"] == "pattern"
    assert tr["metric"] == ev["metric"] and tr["shrinkage"] == ev["shrinkage"]
    assert tr["temperature"] == pytest.approx(ev["temperature"], rel=1e-12)
    assert tr["healthy_offset"] == pytest.approx(ev["healthy_offset"], rel=1e-12, abs=1e-12)
    assert tr["temperature"] != 1.0  # calibrated, not the default
    answers = [[(s.label, s.confidence) for s in d.suspects[:3]]
               for d in D.load_diagnoser(str(tmp_path / "tr.json")).diagnose_dataset(
                   damper_set)]
    again = [[(s.label, s.confidence) for s in d.suspects[:3]]
             for d in D.load_diagnoser(str(tmp_path / "ev" / "fuzzy.json")).diagnose_dataset(
                 damper_set)]
    assert [[lb for lb, _ in x] for x in answers] == [[lb for lb, _ in x] for x in again]
    # same numbers through the same code: 1e-12 is rounding of exp/log of values of order 1
    np.testing.assert_allclose([[c for _, c in x] for x in answers],
                               [[c for _, c in x] for x in again], atol=1e-12)
    # with --folds 0 train saves the uncalibrated diagnoser
    assert main(["train", str(a), "--diagnoser", "fuzzy", "--split", "1,0,0", "--save",
                 str(tmp_path / "raw.json"), "--folds", "0"]) == 0
    raw = json.loads((tmp_path / "raw.json").read_text())
    assert raw["temperature"] == 1.0 and raw["healthy_offset"] == 0.0
    assert raw["metric"] in ("diagonal", "whitened")
    # the rules inference uses no distance: saved as diagonal, loadable
    assert main(["train", str(a), "--diagnoser", "fuzzy", "--split", "1,0,0", "--save",
                 str(tmp_path / "rules.json"), "--fuzzy-inference", "rules", "--folds",
                 "0"]) == 0
    assert D.load_diagnoser(str(tmp_path / "rules.json")).metric == "diagonal"
    assert main(["train", str(a), "--folds", "1"]) == 2
    assert "--folds must be 0 (uncalibrated) or at least 2" in capsys.readouterr().err


def test_the_distance_chosen_on_the_cross_fitting_is_the_one_cross_fitted(coach, damper_set):
    from railrig.diagnosis.fuzzy import fuzzy_trainer
    from railrig.diagnosis.protocol import cross_fit

    trainer = fuzzy_trainer(damper_set, coach, n_folds=3, seed=0)
    final, cf = cross_fit(trainer, damper_set, n_folds=3, seed=0)
    nll = final.metric_nll
    assert set(nll) == {"diagonal", "whitened", "standard_error"}
    # the one-standard-error rule on the out-of-fold log-losses
    assert final.metric == ("whitened" if nll["diagonal"] - nll["whitened"]
                            > nll["standard_error"] else "diagonal")
    # the kept fold diagnosers are the ones a plain trainer of that distance fits: the same
    # out-of-fold predictions and calibration (same code on the same cases: rounding only)
    plain, cf2 = cross_fit(lambda t: FuzzyDiagnoser(inference="pattern", metric=final.metric)
                           .fit(t, coach).set_tail(final.tail), damper_set, n_folds=3, seed=0)
    np.testing.assert_allclose(cf.log_confidence, cf2.log_confidence, atol=1e-12)
    assert final.temperature == pytest.approx(plain.temperature, rel=1e-12)
    assert final.healthy_offset == pytest.approx(plain.healthy_offset, rel=1e-12, abs=1e-12)
    # the out-of-fold log-loss stored for the chosen distance is the calibrated one's
    labels = list(cf.labels)
    rows = [k for k, t in enumerate(cf.truth) if t in labels]
    cols = np.array([labels.index(cf.truth[k]) for k in rows])
    off = np.zeros(len(labels))
    off[labels.index("healthy")] = final.healthy_offset
    q = calibrated_log_confidence(cf.log_confidence[rows], final.temperature, off)
    # ... at the chosen ν of the rule likelihood (the distance is chosen at ν = ∞)
    from railrig.diagnosis.fuzzy import TAIL_GRID

    assert set(final.tail_nll) == {"inf", *(f"{v:g}" for v in TAIL_GRID)}
    stored = nll[final.metric] if np.isinf(final.tail) else final.tail_nll[f"{final.tail:g}"]
    assert final.tail_nll["inf"] == pytest.approx(nll[final.metric], rel=1e-12)
    # the same two-parameter optimum reached from the same start: 1e-9 covers the optimiser
    assert -q[np.arange(len(rows)), cols].mean() == pytest.approx(stored, rel=1e-9)
    # a given ν is used by every diagnoser of the cross-fitting, nothing searched
    fixed, _ = cross_fit(fuzzy_trainer(damper_set, coach, n_folds=3, seed=0, tail=10.0),
                         damper_set, n_folds=3, seed=0)
    assert fixed.tail == 10.0 and fixed.tail_nll == {}
