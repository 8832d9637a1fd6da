"""The neural diagnoser's element outputs (binary relevance): double faults it never saw in
training, single-fault accuracy, and the hypothesis confidences against brute-force
enumeration."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import railrig
from gallery import corner_feature_set
from railrig import diagnosis as D
from railrig.cli import main
from railrig.diagnosis import features as F
from railrig.diagnosis.evaluation import faulty_elements
from railrig.diagnosis.faults import Fault, OperatingCondition, Scenario
from railrig.diagnosis.neural import (
    element_hypotheses,
    hypothesis_confidences,
    superposed_pairs,
)
from railrig.diagnosis.protocol import score
from railrig.errors import InputError

CANDIDATES = ([f"elements.secondary_{s}.c[2]" for s in ("1L", "1R", "2L", "2R")]
              + [f"elements.secondary_{s}.k[2]" for s in ("1L", "2R")])
ALL_PAIRS = list(itertools.combinations(CANDIDATES, 2))  # 15
_ORDER = np.random.default_rng(7).permutation(len(ALL_PAIRS))
TRAIN_PAIRS = [ALL_PAIRS[i] for i in _ORDER[:6]]   # a seeded random subset in training
TEST_PAIRS = [ALL_PAIRS[i] for i in _ORDER[6:]]    # the other 9: never in training


@pytest.fixture(scope="module")
def coach():
    return railrig.load_model("coach-on-stand")


@pytest.fixture(scope="module")
def train(coach):
    return D.build_dataset(coach, candidates=CANDIDATES, n_conditions=10,
                           severities=(0.3, 0.8), healthy=3, seed=21,
                           feature_set=corner_feature_set(coach), tolerance=0.03,
                           damper_drift=(-0.05, 0.05), gain_error=0.01, pairs=TRAIN_PAIRS)


@pytest.fixture(scope="module")
def heldout(coach):
    # other seeds, more scatter, severity 0.5 (pairs at 0.5 + 0.5), other pairs
    return D.build_dataset(coach, candidates=CANDIDATES, n_conditions=4, severities=(0.5,),
                           per_severity=False, healthy=1, seed=977,
                           feature_set=corner_feature_set(coach), tolerance=0.04,
                           damper_drift=(-0.08, 0.08), gain_error=0.015, pairs=TEST_PAIRS)


def test_hypothesis_confidences_are_the_binary_relevance_joint_by_enumeration():
    # independent Bernoulli outputs, conditioned on at most two faulty elements: enumerate
    # all 2^5 subsets by brute force and compare with the closed form of the diagnoser
    rng = np.random.default_rng(3)
    S = np.vstack([rng.uniform(0.001, 0.999, (4, 5)), [[0.9, 0.8, 0.1, 0.05, 0.2]]])
    elements = [f"e{k}" for k in range(5)]
    labels = element_hypotheses(elements, {"e3+e0"})
    assert labels[:7] == ["healthy", *elements, "e0+e1"] and "e3+e0" in labels
    P = hypothesis_confidences(S)
    assert P.shape == (5, len(labels)) == (5, 1 + 5 + 10)
    for row, s in zip(P, S, strict=True):
        joint = {}
        for bits in itertools.product((0, 1), repeat=5):
            if sum(bits) <= 2:
                on = frozenset(f"e{k}" for k in range(5) if bits[k])
                joint[on] = np.prod([s[k] if bits[k] else 1 - s[k] for k in range(5)])
        total = sum(joint.values())
        want = np.array([joint[faulty_elements(lb)] / total for lb in labels])
        # 16 products of 5 factors and one sum: rounding ~1e-15; 1e-12 leaves 1000x margin
        np.testing.assert_allclose(row, want, rtol=1e-12, atol=0)
    # the best hypothesis of the last row is {e0, e1}: the elements with s > 1/2
    assert labels[int(np.argmax(P[-1]))] == "e0+e1"


def test_element_outputs_name_both_elements_of_pairs_never_trained(train, heldout):
    trained = {frozenset(faulty_elements(str(v))) for v in train["label"].values}
    tested = {frozenset(faulty_elements(str(v))) for v in heldout["label"].values
              if "+" in str(v)}
    assert len(tested) == 9 and not tested & trained  # the held-out pairs are all unseen
    classes = D.NeuralDiagnoser(seed=0, n_members=2).fit(train)
    elements = D.NeuralDiagnoser(seed=0, n_members=2, output="elements").fit(train)
    sc = score(classes, heldout, "classes", "heldout")
    se = score(elements, heldout, "elements", "heldout")
    assert se.n_double == sc.n_double == 36 and se.n_single == 28
    # 36 double faults (9 unseen pairs x 4 new conditions) at 0.5 + 0.5 lost. Measured while
    # writing the test: the softmax over classes names both elements in 0.36 (13 of 36),
    # the element outputs in 0.69 (25 of 36). Required: at least 0.5, about 2.5 binomial
    # standard deviations (0.077 at p = 0.69, n = 36) below the measured share, and more
    # than the softmax
    assert se.double_top2 >= 0.5 and se.double_top2 > sc.double_top2
    # single faults and healthy cases (28) of the same new conditions: measured top-1 0.93
    # (classes) and 1.00 (elements), top-3 1.00 both. The single-fault accuracy must not
    # fall: elements top-1 and top-3 at least the softmax's less one case (the 2-sigma
    # binomial spread of a difference on 28 cases is about 3 cases: one case is a strict
    # reading that still allows one answer to move with the rounding of another BLAS)
    assert se.top1 >= sc.top1 - 1 / 28 and se.top3 >= sc.top3 - 1 / 28
    # every suspect list is the full hypothesis set: healthy, 6 elements, 15 pairs
    diag = elements.diagnose_dataset(heldout.isel(case=[0]))[0]
    assert len(diag.suspects) == 1 + 6 + 15
    np.testing.assert_allclose(sum(s.confidence for s in diag.suspects), 1.0, rtol=1e-12)
    # element probabilities: labelled, one per candidate element
    P = elements.element_probabilities(heldout)
    assert P.dims == ("case", "element") and P.sizes["element"] == 6
    assert float(P.min()) >= 0.0 and float(P.max()) <= 1.0


def test_element_diagnoser_survives_save_and_load(train, heldout, tmp_path):
    nn = D.NeuralDiagnoser(seed=1, output="elements").fit(train)
    nn.temperature = 1.7
    nn.save(tmp_path / "nn.pkl")
    back = D.load_diagnoser(tmp_path / "nn.pkl")
    assert back.output == "elements" and back.elements == nn.elements
    a, b = nn.diagnose_dataset(heldout), back.diagnose_dataset(heldout)
    assert [d.suspects for d in a] == [d.suspects for d in b]  # bit for bit


def test_unknown_output_and_too_few_elements_are_refused(train):
    with pytest.raises(InputError, match="output must be one of classes, elements"):
        D.NeuralDiagnoser(output="softmax")
    one = train.isel(case=np.flatnonzero(np.isin(train["label"].values,
                                                 ["healthy", "secondary_1L.c[2]"])))
    with pytest.raises(InputError, match="at least two elements"):
        D.NeuralDiagnoser(output="elements").fit(one)


def test_cli_evaluate_with_element_outputs(train, heldout, tmp_path, capsys):
    D.save_dataset(train, tmp_path / "train.nc")
    D.save_dataset(heldout, tmp_path / "pairs.nc")
    rc = main(["evaluate", str(tmp_path / "train.nc"), "--test", str(tmp_path / "pairs.nc"),
               "--diagnoser", "neural", "--neural-output", "elements", "--members", "1",
               "--folds", "3"])
    assert rc == 0
    out = capsys.readouterr().out
    line = next(s for s in out.splitlines() if s.startswith("pairs"))
    assert "(36)" in line  # the double-fault column is scored


def test_cli_train_with_element_outputs(train, tmp_path, capsys):
    D.save_dataset(train, tmp_path / "train.nc")
    saved = tmp_path / "neural.pkl"
    rc = main(["train", str(tmp_path / "train.nc"), "--diagnoser", "neural",
               "--neural-output", "elements", "--repeats", "0", "-o", str(saved)])
    assert rc == 0
    capsys.readouterr()
    assert D.NeuralDiagnoser.load(saved).output == "elements"


def _by_hand_set():
    """Two operating groups with healthy cases and single faults of three elements: features
    are random numbers, so superposition can be checked by hand."""
    import xarray as xr

    rng = np.random.default_rng(11)
    labels = ["healthy", "healthy", "a", "b", "c", "healthy", "a", "b", "b"]
    group = [0, 0, 0, 0, 0, 1, 1, 1, 1]
    X = rng.standard_normal((len(labels), 4))
    return xr.Dataset({"features": (("case", "feature"), X)},
                      coords={"label": ("case", labels), "group": ("case", group),
                              "payload_kg": ("case", 1000.0 * np.array(group) + 500.0),
                              "speed_m_s": ("case", 30.0 + np.array(group)),
                              "feature": [f"f{k}" for k in range(4)]})


def test_superposed_pairs_are_the_sum_of_shifts_over_the_healthy_mean():
    ds = _by_hand_set()
    X = ds["features"].values
    Fs, labels, p, v = superposed_pairs(ds, exclude={frozenset(("a", "c"))}, seed=3)
    # as many per group as the group has single faults (3 and 3)
    assert len(labels) == 6 and Fs.shape == (6, 4)
    assert set(labels) <= {"a+b", "b+c"}   # a+c excluded; group 1 has no c
    for x, lb, pk in zip(Fs, labels, p, strict=True):
        g = 0 if pk == 500.0 else 1
        rows = np.flatnonzero(ds["group"].values == g)
        ref = X[rows[ds["label"].values[rows] == "healthy"]].mean(axis=0)
        a, b = lb.split("+")
        # one case of each element of the same group: x_a + x_b - mean healthy, by hand
        # (three additions of O(1) numbers: rounding 1e-15, 1e-12 leaves 1000x margin)
        cands = [X[i] + X[j] - ref for i in rows[ds["label"].values[rows] == a]
                 for j in rows[ds["label"].values[rows] == b]]
        assert min(np.abs(c - x).max() for c in cands) < 1e-12
    assert (v[p == 500.0] == 30.0).all() and (v[p == 1500.0] == 31.0).all()
    # every pair excluded: nothing made
    none = superposed_pairs(ds, exclude={frozenset(x) for x in (("a", "b"), ("a", "c"),
                                                                 ("b", "c"))})
    assert none[0].shape == (0, 4) and none[1] == []


def test_fault_shifts_add_to_first_order_on_the_exact_route(coach):
    # the superposition's premise: x(a+b) - x(a) - x(b) + x(0) is the second-order term of
    # the features in the two parameters, so halving both losses divides it by about 4
    fs = corner_feature_set(coach)
    cond = OperatingCondition(payload_kg=4000.0, speed_m_s=30.0)
    a, b = CANDIDATES[0], CANDIDATES[5]     # a secondary damper and a secondary spring

    def x(*faults):
        return F.expected_features(coach, Scenario(tuple(Fault(p, f) for p, f in faults),
                                                     cond), fs).values

    x0 = x()
    rem = {s: np.linalg.norm(x((a, 1 - s), (b, 1 - s)) - x((a, 1 - s)) - x((b, 1 - s)) + x0)
           for s in (0.05, 0.1)}
    # measured while writing the test: ratio 4.34 (second order: 4, with a third-order
    # correction of relative size O(s) = 0.1-0.2); [3, 6] is far from the ratio 2 of a
    # first-order remainder
    assert 3.0 < rem[0.1] / rem[0.05] < 6.0
    # and small against the shift of the weaker fault (measured 0.7 % at 10 % lost)
    assert rem[0.1] < 0.05 * np.linalg.norm(x((b, 0.9)) - x0)


def test_superposition_names_unseen_pairs_from_single_faults_only(train, heldout):
    single = train.isel(case=np.flatnonzero(["+" not in str(v)
                                             for v in train["label"].values]))
    unseen = sorted({str(v) for v in heldout["label"].values if "+" in str(v)})
    nn = D.NeuralDiagnoser(seed=0, n_members=2, output="elements", superpose=True,
                           exclude_pairs=unseen).fit(single)
    assert nn.exclude_pairs == sorted("+".join(sorted(faulty_elements(p))) for p in unseen)
    s = score(nn, heldout, "superposed", "heldout")
    # 36 double faults of 9 pairs that are neither in the training set nor superposed.
    # Measured while writing the test: 0.667 (24 of 36) with seeds 0 and 1. Required: at
    # least 0.5, 2 binomial standard deviations (0.079) below; single faults and healthy
    # cases keep top-1 1.00 (28 cases): at most one answer may move
    assert s.n_double == 36 and s.double_top2 >= 0.5
    assert s.top1 >= 1 - 1 / 28
    with pytest.raises(InputError, match="need output='elements'"):
        D.NeuralDiagnoser(superpose=True)


def test_superposition_is_kept_on_file(train, tmp_path):
    nn = D.NeuralDiagnoser(seed=0, output="elements", superpose=True,
                           exclude_pairs=["secondary_2R.c[2]+secondary_1L.c[2]"]).fit(train)
    nn.save(tmp_path / "nn.pkl")
    back = D.load_diagnoser(tmp_path / "nn.pkl")
    assert back.superpose and back.exclude_pairs == ["secondary_1L.c[2]+secondary_2R.c[2]"]


def test_cli_superpose_pairs(train, heldout, tmp_path, capsys):
    D.save_dataset(train, tmp_path / "train.nc")
    D.save_dataset(heldout, tmp_path / "pairs.nc")
    rc = main(["evaluate", str(tmp_path / "train.nc"), "--test", str(tmp_path / "pairs.nc"),
               "--diagnoser", "neural", "--neural-output", "elements", "--superpose-pairs",
               "--members", "1", "--folds", "3", "--save", str(tmp_path / "saved")])
    assert rc == 0
    out = capsys.readouterr().out
    assert "(36)" in next(s for s in out.splitlines() if s.startswith("pairs"))
    saved = D.NeuralDiagnoser.load(tmp_path / "saved" / "neural.pkl")
    # the held-out pairs were never superposed in training
    assert set(saved.exclude_pairs) == {"+".join(sorted(faulty_elements(str(v))))
                                        for v in heldout["label"].values if "+" in str(v)}
    assert main(["evaluate", str(tmp_path / "train.nc"), "--test", str(tmp_path / "pairs.nc"),
                 "--diagnoser", "neural", "--superpose-pairs"]) == 2
    assert "needs --neural-output elements" in capsys.readouterr().err
