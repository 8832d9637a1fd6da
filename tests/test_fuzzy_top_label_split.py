"""The top-label calibration conditional on the answer: a map of the fault answers and one of
the healthy answers (``split``), chosen on held folds only where it helps; recovery of known
logistic laws, the order kept, files."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.special import expit, log_softmax

from fuzzy_cases import as_dataset, one_fault_diagnoser
from railrig.diagnosis import FuzzyDiagnoser
from railrig.diagnosis.protocol import (
    apply_top_label,
    calibrated_log_confidence,
    choose_top_label,
    fit_top_label_maps,
    top_label_design,
    top_label_log_odds,
    top_label_map,
)
from railrig.errors import InputError

HEALTHY_COLUMN = 3  # four classes: three faults, healthy the last


def standard_errors(X: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Asymptotic standard errors of maximum-likelihood logistic weights, the square roots
    of the diagonal of ``(Xᵀ diag(p(1 − p)) X)⁻¹`` (D. W. Hosmer, S. Lemeshow, R. X.
    Sturdivant, *Applied Logistic Regression*, 3rd ed., Wiley 2013, §2.4)."""
    p = expit(X @ w)
    return np.sqrt(np.diag(np.linalg.inv(X.T @ (X * (p * (1 - p))[:, None]))))


def answers_with_known_laws(n: int, w_fault: np.ndarray, v_healthy: np.ndarray,
                            rng: np.random.Generator):
    """Calibrated log confidences of four classes whose top answer is right with
    ``P = σ(w·[1, ℓ, t, tℓ])`` for a fault answer and ``P = σ(v₀ + v₁ ℓ)`` for a healthy
    answer; a wrong answer's truth is another class drawn uniformly."""
    Q = log_softmax(rng.normal(0.0, 1.5, (n, 4)) * rng.uniform(0.5, 3.0, (n, 1)), axis=1)
    t = rng.uniform(-1.0, 1.0, n)
    top, ell, _ = top_label_log_odds(Q)
    p = np.where(top == HEALTHY_COLUMN, expit(v_healthy[0] + v_healthy[1] * ell),
                 expit(top_label_design(ell, t) @ w_fault))
    right = rng.random(n) < p
    other = (top + rng.integers(1, 4, n)) % 4
    return Q, np.where(right, top, other), t, top, ell


def test_the_two_maps_recover_their_known_laws():
    rng = np.random.default_rng(31)
    w_true, v_true = np.array([0.6, 0.8, 0.5, 0.4]), np.array([1.5, 0.3])
    Q, truth, t, top, ell = answers_with_known_laws(200_000, w_true, v_true, rng)
    maps = fit_top_label_maps(Q, truth, t, np.arange(truth.size), np.ones(4, bool),
                              HEALTHY_COLUMN)
    H = top == HEALTHY_COLUMN
    se_w = standard_errors(top_label_design(ell[~H], t[~H]), w_true)
    se_v = standard_errors(np.column_stack([np.ones(H.sum()), ell[H]]), v_true)
    # the prior pulls by about inv(Fisher) (w - w0) / s^2, below 1e-3 of a weight on ~50 000
    # cases per map; the estimates are then within 5 standard errors (0.005-0.03 here), a
    # 6e-7 chance per weight of a false failure
    np.testing.assert_array_less(np.abs(np.array(maps["weights"]) - w_true), 5 * se_w)
    np.testing.assert_array_less(np.abs(np.array(maps["healthy"]["weights"]) - v_true),
                                 5 * se_v)
    assert max(se_w.max(), se_v.max()) < 0.05  # small enough for the check to mean something
    # each cap is Laplace's for the cases of its own map
    assert maps["cap"] == pytest.approx(((~H).sum() + 1) / ((~H).sum() + 2), abs=1e-15)
    assert maps["healthy"]["cap"] == pytest.approx((H.sum() + 1) / (H.sum() + 2), abs=1e-15)


def test_apply_maps_each_answer_by_its_own_map_and_keeps_the_order():
    rng = np.random.default_rng(32)
    Q = log_softmax(rng.normal(0.0, 2.0, (4000, 4)), axis=1)
    t = rng.uniform(-1.0, 1.0, 4000)
    maps = {"weights": [0.7, 1.3, 0.4, 0.2], "cap": 0.99,
            "healthy": {"weights": [1.1, 0.6], "cap": 0.95}}
    mapped = np.ones(4, bool)
    M = apply_top_label(Q, t, maps, mapped, HEALTHY_COLUMN)
    top = np.argmax(Q, axis=1)
    H = top == HEALTHY_COLUMN
    assert H.any() and (~H).any()
    np.testing.assert_array_equal(np.argmax(M, axis=1), top)
    # rows naming a fault: the single map of top_label_map with healthy left out (the same
    # operations on the same numbers: bit for bit)
    only_faults = mapped.copy()
    only_faults[HEALTHY_COLUMN] = False
    np.testing.assert_array_equal(M[~H], top_label_map(Q, t, np.array(maps["weights"]),
                                                       0.99, only_faults)[~H])
    # rows naming healthy: c' = σ(v0 + v1 ℓ) between its floor and its cap, whatever t is
    _, ell, _ = top_label_log_odds(Q)
    others = np.where(np.arange(4) == top[:, None], -np.inf, Q)
    c, p2 = np.exp(Q.max(axis=1)), np.exp(others.max(axis=1))
    want = np.clip(expit(1.1 + 0.6 * ell), p2 / (1 - c + p2), np.maximum(c, 0.95))
    # closed form against the log-odds route of the map: rounding only, 1e-12
    np.testing.assert_allclose(np.exp(M.max(axis=1))[H], want[H], atol=1e-12)
    # and a map without "healthy" is the single map of every mapped answer
    np.testing.assert_array_equal(
        apply_top_label(Q, t, {"weights": maps["weights"], "cap": 0.99}, mapped,
                        HEALTHY_COLUMN),
        top_label_map(Q, t, np.array(maps["weights"]), 0.99, mapped))
    with pytest.raises(InputError, match="healthy column"):
        apply_top_label(Q, t, maps, mapped, None)


def held_fold_cases(n: int, healthy_sharpness: float, rng: np.random.Generator):
    """Untempered logits of four classes (healthy the last) whose truth is drawn from
    ``softmax(L (1 + 0.9 t))`` (a sharpness growing with the covariate: the single map's
    case) and, for the cases whose best logit is healthy, from ``softmax(L s_h)`` with ``s_h``
    = ``healthy_sharpness`` whatever their ``t``."""
    L = rng.normal(0.0, 1.5, (n, 4))
    t = rng.uniform(-1.0, 1.0, n)
    sharp = np.where(np.argmax(L, axis=1) == HEALTHY_COLUMN, healthy_sharpness, 1.0 + 0.9 * t)
    P = np.exp(log_softmax(L * sharp[:, None], axis=1))
    truth = (P.cumsum(axis=1) < rng.random(n)[:, None]).sum(axis=1)
    return L, np.minimum(truth, 3), t, np.array_split(rng.permutation(n), 3)


def test_the_split_is_chosen_where_the_healthy_answers_differ_and_not_elsewhere():
    rng = np.random.default_rng(33)
    # healthy answers far more often right than the fault answers at the same confidence,
    # and their covariate says nothing of it: the split lowers the held-fold log-loss by much
    # more than its standard error (measured on six other seeds: gain 0.031-0.038, standard
    # error 0.003, so ten standard errors from the decision)
    L, truth, t, folds = held_fold_cases(6000, 4.0, rng)
    maps, loss = choose_top_label(L, truth, t, folds, HEALTHY_COLUMN)
    assert maps is not None and "healthy" in maps and loss["split"] == 1.0
    assert loss["split 2.5"] < loss["pooled 2.5"] < loss["global"]
    # healthy answers that follow the pooled law (their sharpness the same function of t):
    # the healthy map, without t, does worse than the single map on held folds (six other
    # seeds: -0.012 to -0.017, standard error 0.002)
    L = rng.normal(0.0, 1.5, (6000, 4))
    t = rng.uniform(-1.0, 1.0, 6000)
    P = np.exp(log_softmax(L * (1.0 + 0.9 * t)[:, None], axis=1))
    truth = np.minimum((P.cumsum(axis=1) < rng.random(6000)[:, None]).sum(axis=1), 3)
    folds = np.array_split(rng.permutation(6000), 3)
    maps, loss = choose_top_label(L, truth, t, folds, HEALTHY_COLUMN)
    assert maps is not None and "healthy" not in maps and loss["split"] == 0.0
    assert loss["split 2.5"] > loss["pooled 2.5"]


def test_without_a_mapped_healthy_class_there_is_no_split():
    rng = np.random.default_rng(34)
    L, truth, t, folds = held_fold_cases(3000, 4.0, rng)
    mapped = np.array([True, True, True, False])
    maps, loss = choose_top_label(L, truth, t, folds, HEALTHY_COLUMN, mapped)
    assert "split 2.5" not in loss and (maps is None or "healthy" not in maps)
    maps, loss = choose_top_label(L, truth, t, folds, None)
    assert "split 2.5" not in loss and (maps is None or "healthy" not in maps)


def test_the_diagnoser_applies_and_saves_the_healthy_map(tmp_path):
    rng = np.random.default_rng(35)
    mu = np.array([3.0, -2.0, 1.0])
    fz = one_fault_diagnoser(mu, rng.standard_normal((40, 3)), "diagonal")
    fz.temperature, fz.healthy_offset = 1.7, 0.4
    maps = {"weights": [0.9, 0.8, 0.0, 0.0], "cap": 0.98,
            "healthy": {"weights": [2.0, 0.5], "cap": 0.97}}
    fz.top_label = maps
    X = rng.standard_normal((80, 3)) + rng.uniform(0, 1.2, (80, 1)) * mu
    ds = as_dataset(X)
    got = fz.diagnose_dataset(ds)
    z = fz.normalised(X, np.zeros(80), np.zeros(80))
    logits, _, _ = fz._pattern_logits(z)
    Q = calibrated_log_confidence(logits, 1.7, np.array([0.0, 0.4]))
    M = apply_top_label(Q, fz.calibration_covariate(ds), maps, np.ones(2, bool), 1)
    # one formula, two routes: rounding only, 1e-12
    np.testing.assert_allclose([d.best.confidence for d in got], np.exp(M.max(axis=1)),
                               atol=1e-12)
    assert {d.best.label for d in got} == {"healthy", fz.labels[0]}  # both maps are used
    path = tmp_path / "fz.json"
    fz.save(path)
    back = FuzzyDiagnoser.from_dict(json.loads(path.read_text()))
    assert back.top_label == maps
    np.testing.assert_allclose([d.best.confidence for d in back.diagnose_dataset(ds)],
                               [d.best.confidence for d in got], atol=1e-12)


@pytest.mark.parametrize("bad", [{"weights": [0, 1, 0], "cap": 0.9},
                                 {"weights": [0, 1, float("inf")], "cap": 0.9},
                                 {"weights": [0, 1], "cap": 0.0},
                                 {"weights": [0, 1]},
                                 [0, 1],
                                 {"weights": [0, 1], "cap": 0.9,
                                  "healthy": {"weights": [0, 1], "cap": 0.9}}])
def test_a_bad_healthy_map_in_a_file_is_a_clear_error(bad):
    rng = np.random.default_rng(36)
    fz = one_fault_diagnoser(np.array([3.0, -2.0, 1.0]), rng.standard_normal((40, 3)),
                             "diagonal")
    doc = fz.to_dict()
    doc["top_label"] = {"weights": [0, 1, 0, 0], "cap": 0.9, "healthy": bad}
    with pytest.raises(InputError, match="'top_label' must be null or"):
        FuzzyDiagnoser.from_dict(doc)


def test_the_departure_covariate_is_the_severity_on_the_curve_extended_to_healthy():
    # one fault whose curve is the point mu for severities 0.3-0.8 (fuzzy_cases): extended
    # to healthy it is the segment from 0 (severity 0) to mu (severity s_lo = 0.3), so the
    # nearest point of z has severity 0.3 clip(z·mu / mu·mu, 0, 1) and u = 2 clip(.) - 1
    rng = np.random.default_rng(37)
    mu = np.array([3.0, -2.0, 1.0])
    fz = one_fault_diagnoser(mu, rng.standard_normal((40, 3)), "diagonal")
    X = rng.uniform(-0.5, 1.5, (300, 1)) * mu + 0.3 * rng.standard_normal((300, 3))
    cov = fz.calibration_covariate(as_dataset(X))
    want = 2.0 * np.clip(X @ mu / (mu @ mu), 0.0, 1.0) - 1.0
    # a projection on one segment, two routes: rounding only, 1e-12
    np.testing.assert_allclose(cov[:, 1], want, atol=1e-12)
    assert cov.shape == (300, 2) and np.all(np.abs(cov[:, 0]) <= 1.0)


def test_the_healthy_map_with_its_covariate_recovers_a_known_law():
    rng = np.random.default_rng(38)
    w_true, v_true = np.array([0.6, 0.8, 0.5, 0.4]), np.array([1.0, 0.4, -1.5, 0.3])
    Q, _, t, top, ell = answers_with_known_laws(200_000, w_true, np.zeros(2), rng)
    u = rng.uniform(-1.0, 1.0, t.size)
    H = top == HEALTHY_COLUMN
    p = np.where(H, expit(top_label_design(ell, u) @ v_true),
                 expit(top_label_design(ell, t) @ w_true))
    right = rng.random(t.size) < p
    truth = np.where(right, top, (top + rng.integers(1, 4, t.size)) % 4)
    maps = fit_top_label_maps(Q, truth, np.column_stack([t, u]), np.arange(t.size),
                              np.ones(4, bool), HEALTHY_COLUMN, healthy_covariate=True)
    se_v = standard_errors(top_label_design(ell[H], u[H]), v_true)
    # as for the two maps above: the prior's pull is below 1e-3, 5 standard errors
    np.testing.assert_array_less(np.abs(np.array(maps["healthy"]["weights"]) - v_true),
                                 5 * se_v)
    assert se_v.max() < 0.06
    # applied: a healthy answer's confidence is σ(v·[1, ℓ, u, uℓ]) within its bounds
    M = apply_top_label(Q, np.column_stack([t, u]), maps, np.ones(4, bool), HEALTHY_COLUMN)
    # the top suspect stays at least as likely as every other (equal at the floor: 1e-12)
    rows = np.arange(t.size)
    rest = np.where(np.arange(4) == top[:, None], -np.inf, M)
    assert np.all(M[rows, top] >= rest.max(axis=1) - 1e-12)
    others = np.where(np.arange(4) == top[:, None], -np.inf, Q)
    c, p2 = np.exp(Q.max(axis=1)), np.exp(others.max(axis=1))
    v = np.array(maps["healthy"]["weights"])
    want = np.clip(expit(top_label_design(ell, u) @ v), p2 / (1 - c + p2),
                   np.maximum(c, maps["healthy"]["cap"]))
    # closed form against the log-odds route: rounding only, 1e-12
    np.testing.assert_allclose(np.exp(M.max(axis=1))[H], want[H], atol=1e-12)
    with pytest.raises(InputError, match="second covariate"):
        apply_top_label(Q, t, maps, np.ones(4, bool), HEALTHY_COLUMN)
    with pytest.raises(InputError, match="second covariate column"):
        fit_top_label_maps(Q, truth, t, np.arange(t.size), np.ones(4, bool), HEALTHY_COLUMN,
                           healthy_covariate=True)
