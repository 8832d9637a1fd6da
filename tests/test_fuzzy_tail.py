"""The Student-t rule likelihood of the fuzzy diagnoser's pattern inference: the density
against scipy, its Gaussian limit, the choice of ν on a synthetic heavy-tailed case, and ν
kept by save/load."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from railrig.diagnosis import FuzzyDiagnoser
from railrig.diagnosis.fuzzy import (
    TAIL_GRID,
    choose_tail,
    student_t_log_density,
    tail_distance,
)
from railrig.diagnosis.protocol import calibrated_log_confidence, fit_temperature_offset
from railrig.errors import InputError


@pytest.mark.parametrize("nu", [1.0, 4.5, 30.0])
@pytest.mark.parametrize("dim", [1, 3, 7])
def test_student_t_log_density_is_scipys_multivariate_t(nu, dim):
    rng = np.random.default_rng(5)
    x = rng.standard_normal((6, dim)) * 3.0
    ref = stats.multivariate_t(loc=np.zeros(dim), shape=np.eye(dim), df=nu).logpdf(x)
    got = student_t_log_density(np.sum(x ** 2, axis=1), nu, dim)
    # both evaluate the same closed form with log-gamma functions in double precision:
    # a few ulp of values of order 10, so 1e-12 relative has a margin of 100 and more
    np.testing.assert_allclose(got, ref, rtol=1e-12)


@pytest.mark.parametrize("nu", [0.7, 10.0, 3e3])
def test_the_rule_distance_is_the_t_log_density_up_to_a_constant_factor(nu):
    # ln p(r²) − ln p(0) = −((ν + d)/2) ln(1 + r²/ν) = −((ν + d)/(2ν)) g_ν(r²): the factor,
    # the same for every rule, is what the calibration's temperature absorbs
    r2 = np.array([0.0, 0.3, 4.0, 90.0, 2e4])
    d = 5
    lhs = student_t_log_density(r2, nu, d) - student_t_log_density(np.zeros(1), nu, d)
    # one log1p against the difference of two log-densities of order ≤ 1e3: cancellation
    # leaves about 1e-13 absolute, so 1e-10 is the bound with a margin of 1000
    np.testing.assert_allclose(lhs, -(nu + d) / (2 * nu) * tail_distance(r2, nu),
                               rtol=1e-10, atol=1e-10)


def test_an_infinite_nu_is_the_gaussian_rule():
    r2 = np.array([0.0, 1.0, 9.0, 400.0, np.inf])
    np.testing.assert_array_equal(tail_distance(r2, np.inf), r2)
    # ν ln(1 + r²/ν) = r² − r⁴/(2ν) + …: at ν = 1e12 and r² ≤ 400 the relative deviation is
    # at most r²/(2ν) = 2e-10; 1e-9 bounds it with a margin of 5
    np.testing.assert_allclose(tail_distance(r2[:-1], 1e12), r2[:-1], rtol=1e-9)
    assert np.isinf(tail_distance(r2, 10.0)[-1])
    # the density too: the t density tends to the Gaussian as ν → ∞, with a relative
    # deviation of order d²/ν + r⁴/ν = 2e-6 at ν = 1e10; 1e-4 leaves a margin of 50
    np.testing.assert_allclose(student_t_log_density(r2[:-1], 1e10, 3),
                               student_t_log_density(r2[:-1], np.inf, 3), rtol=1e-4)
    with pytest.raises(InputError, match="nu must be > 0"):
        tail_distance(r2, 0.0)


def t_classes(nu: float, n: int, dim: int, rng: np.random.Generator):
    """Draws of four equally likely classes with centres 3 apart along the axes, noise a
    ``dim``-variate Student-t (identity scale, ``ν`` degrees of freedom; ∞: Gaussian), the
    squared distances to every centre and the true class."""
    centres = 3.0 * np.eye(4, dim)
    truth = rng.integers(0, 4, n)
    g = rng.standard_normal((n, dim))
    if np.isfinite(nu):
        g = g / np.sqrt(rng.chisquare(nu, n) / nu)[:, None]
    x = centres[truth] + g
    return np.sum((x[:, None, :] - centres[None]) ** 2, axis=2), truth


def out_of_sample_loss(r2_fit, truth_fit, r2_test, truth_test):
    """``loss_at(ν)`` for :func:`choose_tail`: logits ``−g_ν(r²)/2``, the temperature and
    the offset of class 3 fitted on one sample, the per-case log-loss on another."""

    def loss_at(nu: float) -> np.ndarray:
        T, b = fit_temperature_offset(-0.5 * tail_distance(r2_fit, nu), truth_fit, 3)
        off = np.array([0.0, 0.0, 0.0, b])
        q = calibrated_log_confidence(-0.5 * tail_distance(r2_test, nu), T, off)
        return -q[np.arange(truth_test.size), truth_test]

    return loss_at


@pytest.mark.parametrize("nu_true", [3.16227766, 31.6227766])
def test_the_nu_search_recovers_nu_on_heavy_tailed_classes(nu_true):
    rng = np.random.default_rng([11, int(nu_true)])
    dim = 6
    fit, test = t_classes(nu_true, 4000, dim, rng), t_classes(nu_true, 4000, dim, rng)
    nu, nll = choose_tail(out_of_sample_loss(*fit, *test))
    # the family at ν = ν_true with T = ν/(ν + d) holds the Bayes posterior: the search picks
    # ν_true or a neighbour on its grid (a factor √10; the one-standard-error rule may step
    # one point towards ∞ where the log-loss is flat)
    assert nu_true / 3.2 <= nu <= nu_true * 3.2 * 1.01
    assert set(nll) == {"inf", *(f"{v:g}" for v in TAIL_GRID)}
    # heavy tails: the Gaussian rule is measurably worse than the chosen ν
    assert nll["inf"] > nll[f"{nu:g}"]


def test_gaussian_classes_keep_the_gaussian_rule():
    rng = np.random.default_rng(12)
    fit, test = t_classes(np.inf, 4000, 6, rng), t_classes(np.inf, 4000, 6, rng)
    nu, _ = choose_tail(out_of_sample_loss(*fit, *test))
    # the Gaussian rule is the truth here: no finite ν is better by a standard error, so the
    # one-standard-error rule keeps ν = ∞, or a ν so large that g_ν ≈ r² on these distances
    assert nu >= 1e3


def test_a_t_rule_diagnoser_answers_with_its_nu_and_keeps_it_through_save_and_load():
    import json

    from fuzzy_cases import as_dataset, one_fault_diagnoser

    rng = np.random.default_rng(21)
    p = 4
    mu = rng.standard_normal(p) * 3
    fz = one_fault_diagnoser(mu, rng.standard_normal((20, p)), "diagonal")
    fz.temperature, fz.healthy_offset = 1.7, 0.4
    fz.set_tail(6.0)
    X = rng.standard_normal((25, p)) * 2 + mu * (rng.random(25) < 0.5)[:, None]
    r2 = np.column_stack([np.sum((X - mu) ** 2, axis=1), np.sum(X ** 2, axis=1)])
    # the untempered log confidences are −ν ln(1 + r²/ν)/2 (one fault: no pair rule)
    want = np.exp(calibrated_log_confidence(-3.0 * np.log1p(r2 / 6.0), 1.7,
                                            np.array([0.0, 0.4])))
    doc = json.loads(json.dumps(fz.to_dict()))
    assert doc["tail"] == 6.0
    for diag in (fz, FuzzyDiagnoser.from_dict(doc)):
        assert diag.tail == 6.0
        got = np.array([[{s.label: s.confidence for s in d.suspects}[lb]
                         for lb in ("damper", "healthy")] for d in diag.diagnose_dataset(
                             as_dataset(X))])
        # exact formulas on both sides, values of order 1: rounding only, 1e-12
        np.testing.assert_allclose(got, want, atol=1e-12)
    # the Gaussian rule is saved as null and read back as ∞
    gauss = FuzzyDiagnoser.from_dict(json.loads(json.dumps(fz.set_tail(np.inf).to_dict())))
    assert np.isinf(gauss.tail)
    with pytest.raises(InputError, match="'tail' must be a number > 0"):
        FuzzyDiagnoser.from_dict({**doc, "tail": -1.0})
