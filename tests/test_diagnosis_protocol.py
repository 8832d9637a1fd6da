"""The evaluation protocol: temperature scaling, expected calibration error, distinguishability
from the model, and diagnosers trained on one seed family and scored on another."""

from __future__ import annotations

import json

import numpy as np
import pytest

import railrig
from gallery import corner_feature_set
from railrig import diagnosis as D
from railrig.cli import main
from railrig.diagnosis import features as F
from railrig.diagnosis.evaluation import temper
from railrig.diagnosis.protocol import (
    calibrate,
    distinguishability,
    expected_calibration_error,
    run_protocol,
)
from railrig.errors import InputError

DAMPERS = [f"elements.secondary_{s}.c[2]" for s in ("1L", "1R", "2L", "2R")]


@pytest.fixture(scope="module")
def coach():
    return railrig.load_model("coach-on-stand")


@pytest.fixture(scope="module")
def corner_set(coach):
    return corner_feature_set(coach)


@pytest.fixture(scope="module")
def family_a(coach, corner_set):
    return D.build_dataset(coach, candidates=DAMPERS, n_conditions=10, severities=(0.3, 0.8),
                           healthy=3, seed=21, feature_set=corner_set, tolerance=0.03,
                           damper_drift=(-0.05, 0.05), gain_error=0.01)


@pytest.fixture(scope="module")
def family_b(coach, corner_set):
    # other seeds, other scatter, a severity inside but not on the training range's draws
    return D.build_dataset(coach, candidates=DAMPERS, n_conditions=4, severities=(0.5,),
                           per_severity=False, healthy=1, seed=977, feature_set=corner_set,
                           tolerance=0.04, damper_drift=(-0.08, 0.08), gain_error=0.015,
                           pairs=[(DAMPERS[0], DAMPERS[3])])


def test_temper_keeps_order_and_sums_to_one():
    P = np.array([[0.7, 0.2, 0.1], [1.0, 0.0, 0.0]])
    Q = temper(P, 2.0)
    np.testing.assert_allclose(Q.sum(axis=1), 1.0, rtol=1e-15)
    # by hand: p^(1/2) normalised
    r = np.sqrt([0.7, 0.2, 0.1])
    np.testing.assert_allclose(Q[0], r / r.sum(), rtol=1e-14)
    assert Q[1, 0] == 1.0 and temper(P, 1.0) is not None


def test_expected_calibration_error_by_hand():
    # bins of width 0.1: 0.95 (accuracy 1/2) and 0.55 (accuracy 2/2), half the cases each:
    # ECE = 0.5 |0.5 - 0.95| + 0.5 |1 - 0.55| = 0.45
    ece, table = expected_calibration_error(np.array([0.95, 0.95, 0.55, 0.55]),
                                            np.array([1, 0, 1, 1], bool))
    assert ece == pytest.approx(0.45, abs=1e-15)
    assert int(table["count"].sum()) == 4 and int(table["count"][9]) == 2


def test_mirror_faults_are_indistinguishable_with_centre_line_sensors(coach, corner_set):
    centre = F.FeatureSet(channels=("a_floor_front_z", "a_floor_rear_z", "a_bogie_1_z",
                                    "a_bogie_2_z"), bands=corner_set.bands,
                          pairs=(("a_bogie_1_z", "a_floor_front_z"),
                                 ("a_bogie_2_z", "a_floor_rear_z")), frequency_step_hz=0.05)
    kw = dict(candidates=DAMPERS, n_conditions=4, severities=(0.5,), per_severity=False,
              healthy=3, seed=5, tolerance=0.005, noise=(0.01, 0.01), payload_kg=(3000, 3000),
              speed_m_s=(30.0, 32.0))
    ds_c = D.build_dataset(coach, feature_set=centre, **kw)
    dist = distinguishability(D.FuzzyDiagnoser().fit(ds_c, coach))
    groups = dist["groups"]
    assert min(dist["norm"].values()) > 3  # detectable, under a near-constant condition
    # left and right dampers of a bogie act on the same centre-line channels alike (the
    # coach is symmetric): one group, the front and rear groups apart
    assert groups["secondary_1L.c[2]"] == {"secondary_1L.c[2]", "secondary_1R.c[2]"}
    assert groups["secondary_2L.c[2]"] == {"secondary_2L.c[2]", "secondary_2R.c[2]"}
    ds_k = D.build_dataset(coach, feature_set=corner_set, **kw)
    groups = distinguishability(D.FuzzyDiagnoser().fit(ds_k, coach))["groups"]
    assert all(groups[p.split(".", 1)[1]] == {p.split(".", 1)[1]} for p in DAMPERS)


def test_pair_of_mirror_dampers_looks_like_one_of_them_with_centre_line_sensors(coach,
                                                                               corner_set):
    from railrig.diagnosis.evaluation import Diagnosis, Suspect
    from railrig.diagnosis.protocol import pair_distinguishability, score

    centre = F.FeatureSet(channels=("a_floor_front_z", "a_floor_rear_z", "a_bogie_1_z",
                                    "a_bogie_2_z"), bands=corner_set.bands,
                          pairs=(("a_bogie_1_z", "a_floor_front_z"),
                                 ("a_bogie_2_z", "a_floor_rear_z")), frequency_step_hz=0.05)
    kw = dict(candidates=DAMPERS, n_conditions=4, severities=(0.5,), per_severity=False,
              healthy=3, seed=5, tolerance=0.03, noise=(0.01, 0.05), payload_kg=(3000, 3000),
              speed_m_s=(30.0, 32.0))  # the scatter of a training set: 3 % tolerances
    mirror, cross = "secondary_1L.c[2]+secondary_1R.c[2]", "secondary_1L.c[2]+secondary_2R.c[2]"
    fz = D.FuzzyDiagnoser(inference="pattern").fit(
        D.build_dataset(coach, feature_set=centre, **kw), coach)
    out = pair_distinguishability(fz, coach, [mirror, cross])
    # the coach is symmetric: on the centre line both mirror dampers act alike, so losing
    # half of both looks like losing most of one of them (either one: measured 2.3 sigma
    # from 1L's curve); dampers of different bogies match no single damper (10.4 sigma)
    assert out["groups"][mirror] == {"secondary_1L.c[2]", "secondary_1R.c[2]"}
    assert out["groups"][cross] == set() and out["nearest"][cross][1] >= 3
    fk = D.FuzzyDiagnoser(inference="pattern").fit(
        D.build_dataset(coach, feature_set=corner_set, **kw), coach)
    assert pair_distinguishability(fk, coach, [mirror])["groups"][mirror] == set()
    with pytest.raises(InputError, match="expected two candidates"):
        pair_distinguishability(fz, coach, ["secondary_1L.c[2]+primary_1L.c[2]"])

    # scoring: a missed mirror pair answered by one of its dampers is counted apart
    class Answers:
        temperature = 1.0

        def __init__(self, firsts):
            self.firsts = firsts

        def diagnose_dataset(self, ds):
            return [Diagnosis((Suspect(f, 0.9, 0.5), Suspect("healthy", 0.1, 0.0)), "test")
                    for f in self.firsts]

    import xarray as xr

    ds = xr.Dataset(coords={"label": ("case", [mirror, mirror, cross]),
                            "severity": ("case", [0.5, 0.5, 0.5])})
    sc = score(Answers(["secondary_1R.c[2]", mirror, "secondary_2R.c[2]"]), ds, "t", "s",
               pair_groups=out["groups"])
    assert sc.n_double == 3 and sc.double_top2 == pytest.approx(1 / 3)
    assert sc.double_indistinguishable == 1
    assert sc.double_top2_distinguishable == pytest.approx(1 / 2)


def test_calibration_fits_the_temperature_on_held_back_conditions(family_a):
    parts = D.split_by_condition(family_a, (0.7, 0.0, 0.3), seed=0)
    nn = D.NeuralDiagnoser(seed=0).fit(parts["train"])
    t = calibrate(nn, parts["test"])
    assert t == nn.temperature and 0.05 <= t <= 200
    # the fitted temperature is the NLL minimum: a nearby one is no better
    L, labels = nn.log_confidences(parts["test"])
    cols = [labels.index(str(v)) for v in parts["test"]["label"].values]

    def nll(T):
        Q = temper(np.exp(L), T)
        return -np.mean(np.log(np.maximum(Q[np.arange(len(cols)), cols], 1e-300)))

    assert nll(t) <= min(nll(t * 1.2), nll(t / 1.2)) + 1e-12


def test_trained_on_one_seed_family_scored_on_another(coach, family_a, family_b):
    trainers = {"neural": lambda t: D.NeuralDiagnoser(seed=0, n_members=2).fit(t),
                "fuzzy": lambda t: D.FuzzyDiagnoser(inference="pattern").fit(t, coach)}
    res = run_protocol(family_a, {"family-b": family_b}, coach, trainers=trainers, seed=0,
                       unknown_below=0.3)
    by = {s.name: s for s in res.scores}
    assert set(by) == {"neural", "fuzzy"}
    for s in by.values():
        assert s.n_single == 20 and s.n_double == 4
        if s.name == "fuzzy":
            # the pair rules name both leaking dampers of every unseen double fault (measured
            # 4 of 4); at least 3 of 4 required
            assert s.double_top2 >= 0.75
        # 20 single-fault/healthy cases of new conditions with more scatter than in training:
        # chance is 4/20; measured while writing the test: neural 1.0 top-1, fuzzy 0.85
        # (healthy cases with a -8 % drift of every damper taken for a leak), both 1.0 top-3.
        # The bounds 0.6 and 0.9 sit about 3 binomial standard deviations (0.08 at
        # p = 0.85, n = 20) below the weaker of the two, far above chance
        assert s.top1 >= 0.6 and s.top3 >= 0.9
        assert 0.0 <= s.ece <= 1.0 and s.max_wrong_confidence < 0.999
        assert int(s.confusion.sum()) == 20
    text = res.table(confusion=True)
    assert "family-b" in text and "confusion, neural on family-b" in text
    assert json.loads(json.dumps(res.to_dict()))["scores"][0]["n_single"] == 20


def test_cli_evaluate(family_a, family_b, tmp_path, capsys):
    a, b = tmp_path / "a.nc", tmp_path / "held.nc"
    D.save_dataset(family_a, a)
    D.save_dataset(family_b, b)
    code = main(["evaluate", str(a), "--test", str(b), "--diagnoser", "fuzzy",
                 "--format", "json", "--plot", str(tmp_path / "rel.png")])
    out = capsys.readouterr().out
    assert code == 0
    doc = json.loads(out)
    assert doc["scores"][0]["set_name"] == "held" and doc["scores"][0]["name"] == "fuzzy"
    assert (tmp_path / "rel.png").stat().st_size > 5000
    assert main(["evaluate", str(a), "--test", str(tmp_path / "none.nc")]) == 2


# ---------------------------------------------------------------- cross-fitted calibration,
# the binomial uncertainty of the ECE and the "unknown" distance test

SPRINGS = [f"elements.secondary_{s}.k[2]" for s in ("1L", "2R")]


@pytest.fixture(scope="module")
def family_c(coach, corner_set):
    # the training family's ranges, other seeds: calibration should carry over to it
    return D.build_dataset(coach, candidates=DAMPERS, n_conditions=10, severities=(0.3, 0.8),
                           healthy=3, seed=313, feature_set=corner_set, tolerance=0.03,
                           damper_drift=(-0.05, 0.05), gain_error=0.01)


@pytest.fixture(scope="module")
def novel_springs(coach, corner_set):
    # faults of elements outside the candidate set (secondary springs, 70 % lost), own seed
    return D.build_dataset(coach, candidates=SPRINGS, n_conditions=6, severities=(0.7,),
                           per_severity=False, healthy=0, seed=555, feature_set=corner_set,
                           tolerance=0.04, damper_drift=(-0.08, 0.08), gain_error=0.015)


@pytest.fixture(scope="module")
def cross_fitted(coach, family_a):
    from railrig.diagnosis.protocol import cross_fit

    trainers = {"neural": lambda t: D.NeuralDiagnoser(seed=0, n_members=2).fit(t),
                "fuzzy": lambda t: D.FuzzyDiagnoser(inference="pattern").fit(t, coach)}
    return {name: cross_fit(tr, family_a, n_folds=5, seed=0) for name, tr in trainers.items()}


def test_ece_sampling_against_monte_carlo():
    from railrig.diagnosis.protocol import ece_sampling

    # 3 bins of fixed confidence; a calibrated diagnoser is right with exactly that
    # probability. Monte Carlo of the ECE over 20000 seeded draws against the exact null
    rng = np.random.default_rng(7)
    conf = np.repeat([0.35, 0.75, 0.95], [12, 30, 58])
    draws = np.array([expected_calibration_error(conf, rng.random(conf.size) < conf)[0]
                      for _ in range(20000)])
    _, table = expected_calibration_error(conf, rng.random(conf.size) < conf)
    sd, null = ece_sampling(table)
    # Monte Carlo standard error of the mean: std/sqrt(20000) ~ 2.5e-4; 5 of them
    assert null == pytest.approx(draws.mean(), abs=5 * draws.std() / np.sqrt(draws.size))
    # far from calibration (right 50 % of the time at confidence 0.95, 400 cases) the ECE is
    # |acc - 0.95|, linear in the binomial accuracy: the delta-method sd must match the
    # Monte Carlo spread. Sampling error of a standard deviation from 4000 draws ~1.1 %;
    # the add-one estimate moves p by < 0.3 %: 5 % tolerance
    conf = np.full(400, 0.95)
    ece = []
    est = []
    for _ in range(4000):
        e, t = expected_calibration_error(conf, rng.random(400) < 0.5)
        ece.append(e)
        est.append(ece_sampling(t)[0])
    assert np.mean(est) == pytest.approx(np.std(ece), rel=0.05)
    assert np.mean(est) == pytest.approx(np.sqrt(0.25 / 400), rel=0.05)


def test_temperature_is_bounded_by_the_data_when_every_answer_is_right():
    from railrig.diagnosis.protocol import fit_temperature

    rng = np.random.default_rng(5)
    n = 200
    L = np.log(rng.dirichlet(np.ones(4), n))
    truth = np.argmax(L, axis=1)           # every best answer right: NLL falls as T -> 0
    T = fit_temperature(L, truth)
    Q = temper(np.exp(L), T)
    # not the search's lower end (0.05) but where the mean best confidence is Laplace's
    # (n + 1)/(n + 2); brentq to 1e-10 in ln T: the mean is met to ~1e-10, 1e-8 leaves margin
    assert abs(np.log(T) - np.log(0.05)) > 0.01
    assert Q.max(axis=1).mean() == pytest.approx((n + 1) / (n + 2), abs=1e-8)
    # with wrong answers the likelihood has its minimum inside: T is that minimum (a grid
    # over ln T at 1e-3 spacing agrees to its spacing; the cap does not bind)
    wrong = truth.copy()
    wrong[:60] = (wrong[:60] + 1) % 4
    T2 = fit_temperature(L, wrong)
    grid = np.exp(np.arange(np.log(0.05), np.log(50.0), 1e-3))
    nll = [-np.mean(np.log(temper(np.exp(L), t)[np.arange(n), wrong])) for t in grid]
    assert abs(np.log(T2) - np.log(grid[int(np.argmin(nll))])) < 2e-3


def test_condition_folds_cover_each_condition_once(family_a):
    from railrig.diagnosis.protocol import condition_folds

    folds = condition_folds(family_a, 4, seed=3)
    cases = np.sort(np.concatenate(folds))
    np.testing.assert_array_equal(cases, np.arange(family_a.sizes["case"]))
    groups = [set(family_a["group"].values[f]) for f in folds]
    assert all(not (g & h) for i, g in enumerate(groups) for h in groups[i + 1:])
    assert sorted(len(g) for g in groups) == [2, 2, 3, 3]  # 10 conditions in 4 folds
    with pytest.raises(InputError, match="2 <= folds <= 10"):
        condition_folds(family_a, 11)


def test_novelty_distance_is_chi_distributed_for_gaussian_clusters():
    from scipy.stats import chi2

    from railrig.diagnosis.novelty import NoveltyTest

    # two Gaussian classes in 5 features whose means move linearly with payload and speed;
    # with 4000 training cases per class the shrinkage is small and the squared
    # Mahalanobis distance of fresh cases follows chi-square with 5 degrees of freedom
    rng = np.random.default_rng(11)
    A = rng.normal(size=(5, 5))
    cov = A @ A.T + np.eye(5)
    chol = np.linalg.cholesky(cov)

    def draw(n, shift):
        p, v = rng.uniform(0, 8000, n), rng.uniform(20, 50, n)
        F = shift + np.outer(p / 1e4, [1, -2, 0, 3, 1]) + np.outer(v / 50, [0, 1, 2, -1, 4]) \
            + rng.normal(size=(n, 5)) @ chol.T
        return F, p, v

    Fa, pa, va = draw(4000, 0.0)
    Fb, pb, vb = draw(4000, 5.0)
    test = NoveltyTest().fit(np.vstack([Fa, Fb]), np.r_[pa, pb], np.r_[va, vb],
                             ["a"] * 4000 + ["b"] * 4000)
    F, p, v = draw(3000, 0.0)
    d = test.distance(F, p, v, ["a"] * 3000)
    beyond = np.mean(d ** 2 > chi2.ppf(0.95, 5))
    # binomial sd of a 5 % rate over 3000 cases: 0.4 %; 4 of them, plus the small bias of
    # the shrinkage (towards fewer far cases)
    assert beyond == pytest.approx(0.05, abs=0.016)
    # the other class's cases against 'a': d² is non-central chi-square with
    # lambda = delta' inv(cov) delta, so the share beyond the 95 % point is the test's power
    from scipy.stats import ncx2

    delta = np.full(5, 5.0)
    power = ncx2.sf(chi2.ppf(0.95, 5), 5, delta @ np.linalg.solve(cov, delta))
    Fb2, pb2, vb2 = draw(2000, 5.0)
    far = np.mean(test.distance(Fb2, pb2, vb2, ["a"] * 2000) ** 2 > chi2.ppf(0.95, 5))
    # binomial sd on 2000 cases at most 1.1 %; 4 of them plus the shrinkage bias
    assert far == pytest.approx(power, abs=0.05)
    # a label without a cluster is judged against the nearest class
    np.testing.assert_allclose(test.distance(F[:5], p[:5], v[:5], ["a+b"] * 5),
                               np.minimum(test.distance(F[:5], p[:5], v[:5], ["a"] * 5),
                                          test.distance(F[:5], p[:5], v[:5], ["b"] * 5)),
                               rtol=1e-12)
    # threshold from out-of-fold distances at a stated false-alarm rate
    assert test.set_threshold(d, 0.05) == pytest.approx(np.sqrt(chi2.ppf(0.95, 5)), rel=0.05)
    assert np.mean(test.unknown(F, p, v, ["a"] * 3000)[0]) <= 0.05


def test_cross_fitted_temperature_is_the_out_of_fold_nll_minimum(cross_fitted):
    diag, cf = cross_fitted["neural"]
    assert diag.temperature == cf.temperature and diag.novelty.threshold == cf.threshold
    assert cf.n_folds == 5 and np.isfinite(cf.distance).all()
    cols = np.array([cf.labels.index(t) for t in cf.truth])

    def nll(T):
        Q = temper(np.exp(cf.log_confidence), T)
        return -np.mean(np.log(np.maximum(Q[np.arange(len(cols)), cols], 1e-300)))

    # bounded scalar search to its default tolerance (~1e-5 in ln T): no better within 5 %
    assert nll(cf.temperature) <= min(nll(cf.temperature * 1.05),
                                      nll(cf.temperature / 1.05)) + 1e-12
    # the threshold is the 95 % quantile of the out-of-fold distances
    assert np.mean(cf.distance > cf.threshold) <= 0.05


def test_cross_fitted_calibration_holds_on_another_seed_family(cross_fitted, family_c):
    from railrig.diagnosis.protocol import score

    for name, (diag, _) in cross_fitted.items():
        s = score(diag, family_c, name, "family-c")
        # 110 cases of new conditions drawn from the training ranges with other seeds.
        # Measured on this version: neural top-1 0.97, ECE 0.107 (sd 0.022, the ECE a
        # calibrated diagnoser shows on these bins by sampling alone 0.057); fuzzy top-1
        # 0.85, ECE 0.080 (sd 0.028, null 0.054; 0.109 before its top-label map). A
        # calibrated diagnoser's ECE exceeds
        # null + 4 sd with a probability well below 1e-3; the temperature fitted on a
        # 70 % sub-network (the former method) gave ECE 0.18-0.44 on such sets
        assert s.ece <= s.ece_null + 4 * s.ece_sd
        assert s.ece < 0.2
        # no wrong answer is confident (measured largest 0.55 neural, 0.82 fuzzy)
        assert s.max_wrong_confidence <= 0.99
        # the distance test's threshold was set for 5 % false unknowns on new conditions;
        # binomial sd on 110 cases 2.1 %: at most 5 % + 3 sd (measured 0)
        assert s.unknown <= 0.05 + 3 * np.sqrt(0.05 * 0.95 / 110)


def test_faults_outside_the_candidate_set_come_out_unknown(cross_fitted, novel_springs):
    from railrig.diagnosis.protocol import score_novel

    by = {name: score_novel(diag, novel_springs, name, "springs")
          for name, (diag, _) in cross_fitted.items()}
    assert all(s.n_cases == 12 for s in by.values())
    # secondary spring faults (never in training) against the dampers' clusters: measured
    # 12/12 unknown for the neural answers, 7/12 for the fuzzy ones (its pattern inference
    # names the damper of the same corner, whose cluster lies nearer). Required: 9/12 and
    # 4/12, three or more cases below what was measured
    assert by["neural"].unknown >= 0.75 and by["fuzzy"].unknown >= 0.33
    assert by["neural"].median_novelty > 1.0
    diag = cross_fitted["neural"][0]
    d = diag.diagnose_dataset(novel_springs.isel(case=[0]))[0]
    assert d.unknown and "UNKNOWN" in d.table() and d.to_dict()["unknown"] is True


def test_diagnosers_keep_calibration_and_novelty_test_on_file(cross_fitted, family_c,
                                                               tmp_path):
    for name, (diag, _) in cross_fitted.items():
        path = tmp_path / ("n.pkl" if name == "neural" else "f.json")
        diag.save(path)
        back = D.load_diagnoser(path)
        assert back.temperature == diag.temperature
        a, b = diag.diagnose_dataset(family_c), back.diagnose_dataset(family_c)
        assert [x.unknown for x in a] == [x.unknown for x in b]
        # Ledoit-Wolf refitted from the stored residuals: same arithmetic, rounding only
        np.testing.assert_allclose([x.novelty for x in a], [x.novelty for x in b],
                                   rtol=1e-9)


def test_cli_evaluate_with_novel_set(family_a, family_b, novel_springs, tmp_path, capsys):
    a, b, n = tmp_path / "a.nc", tmp_path / "held.nc", tmp_path / "springs.nc"
    D.save_dataset(family_a, a)
    D.save_dataset(family_b, b)
    D.save_dataset(novel_springs, n)
    code = main(["evaluate", str(a), "--test", str(b), "--novel", str(n), "--diagnoser",
                 "fuzzy", "--folds", "3"])
    out = capsys.readouterr().out
    assert code == 0
    assert "novel set" in out and "springs" in out and "3 folds" in out
    code = main(["evaluate", str(a), "--test", str(b), "--novel", str(n), "--diagnoser",
                 "fuzzy", "--format", "json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0 and doc["novel"][0]["set_name"] == "springs"
    assert 0 <= doc["scores"][0]["ece_sd"] < 1 and doc["n_folds"] == 5
    assert main(["evaluate", str(a), "--test", str(b), "--false-alarm", "1.5"]) == 2
    assert "--false-alarm must be in (0, 1)" in capsys.readouterr().err
    assert main(["evaluate", str(a), "--test", str(b), "--novel", str(a)]) == 2
    assert "no fault outside the candidate set" in capsys.readouterr().err
    # a set with other features than the training set, as held-out or as novel set
    short = tmp_path / "short.nc"
    D.save_dataset(novel_springs.isel(feature=slice(0, -1)), short)
    assert main(["evaluate", str(a), "--test", str(short)]) == 2
    assert f"held-out set '{short}' has other features than '{a}'" in capsys.readouterr().err
    assert main(["evaluate", str(a), "--test", str(b), "--novel", str(short)]) == 2
    assert f"novel set '{short}' has other features than '{a}'" in capsys.readouterr().err


def test_cross_fit_names_the_fold_a_trainer_fails_on(coach, family_a):
    from railrig.diagnosis.protocol import cross_fit

    # 3 conditions x 3 healthy cases: 9 for the final fuzzy diagnoser (8 needed), 6 for a
    # fold trained without one condition
    small = family_a.isel(case=np.flatnonzero(np.isin(family_a["group"].values, [0, 1, 2])))
    with pytest.raises(InputError, match=r"cross-fitting, fold 1 of 3 \(trained without 1 of "
                       r"the operating conditions\): the fuzzy diagnoser needs at least 8"):
        cross_fit(lambda t: D.FuzzyDiagnoser().fit(t, coach), small, n_folds=3)


def _protocol_script():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "diagnosis_protocol.py"
    spec = importlib.util.spec_from_file_location("diagnosis_protocol_script", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module, path


def test_protocol_script_builds_held_out_sets_of_n_conditions(tmp_path, monkeypatch):
    script, _ = _protocol_script()
    calls = []
    monkeypatch.setattr(script, "railrig", lambda *a: calls.append(a) or "")
    (tmp_path / "coach-on-stand-random-train.nc").write_text("")  # reused, not rebuilt
    out = script.build("coach-on-stand", tmp_path, "random", 201, 20)
    assert [p.name for p in out] == ["coach-on-stand-random-train.nc",
                                     "coach-on-stand-random-dampers-s201-c20.nc",
                                     "coach-on-stand-random-springs-s201-c20.nc",
                                     "coach-on-stand-random-doubles-s201-c20.nc"]
    assert len(calls) == 3      # the three held-out sets, each with 20 conditions
    for args in calls:
        assert args[args.index("--conditions") + 1] == "20"
        assert args[args.index("-o") + 1].endswith("-s201-c20.nc")
    # the default keeps the file names (and sets) of the docs' tables
    assert script.family(101) == "" and script.family(201) == "-s201"
    assert script.family(101, 5) == "" and script.family(101, 20) == "-c20"


def test_protocol_script_refuses_no_conditions(tmp_path):
    import subprocess
    import sys

    _, path = _protocol_script()
    run = subprocess.run([sys.executable, str(path), str(tmp_path), "--heldout-conditions",
                          "0"], capture_output=True, text=True)
    assert run.returncode == 2 and "--heldout-conditions must be at least 1" in run.stderr
