"""Tests of railrig.diagnosis: dataset and data card, split, neural and fuzzy diagnosers, CLI."""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import xarray as xr

import railrig
from dask_cluster import HERE, _env, dask_cluster  # noqa: F401
from gallery import corner_feature_set
from railrig import diagnosis as D
from railrig.cli import main
from railrig.diagnosis import features as F
from railrig.diagnosis.faults import Fault, OperatingCondition, Scenario, sample_conditions
from railrig.diagnosis.fuzzy import membership
from railrig.errors import InputError

DAMPERS = [f"elements.secondary_{s}.c[2]" for s in ("1L", "1R", "2L", "2R")]
LEAK = "elements.secondary_1L.c[2]"


@pytest.fixture(scope="module")
def coach():
    return railrig.load_model("coach-on-stand")


@pytest.fixture(scope="module")
def feature_set(coach):
    return corner_feature_set(coach)


@pytest.fixture(scope="module")
def dataset(coach, feature_set):
    # 10 operating conditions × (3 healthy + 4 dampers × 2 severities) = 110 cases
    return D.build_dataset(coach, candidates=DAMPERS, n_conditions=10, severities=(0.4, 0.8),
                           healthy=3, seed=11, feature_set=feature_set)


@pytest.fixture(scope="module")
def parts(dataset):
    return D.split_by_condition(dataset, (0.6, 0.2, 0.2), seed=0)


@pytest.fixture(scope="module")
def neural(parts):
    return D.NeuralDiagnoser(seed=0).fit(parts["train"])


@pytest.fixture(scope="module")
def fuzzy(parts, coach):
    return D.FuzzyDiagnoser().fit(parts["train"], coach)


def test_dataset_labels_and_card(dataset, feature_set):
    assert dataset.sizes == {"case": 110, "feature": len(feature_set.names)}
    labels = list(dataset["label"].values)
    assert labels.count("healthy") == 30 and labels.count("secondary_1L.c[2]") == 20
    sev = dataset["severity"].values[np.array(labels) != "healthy"]
    assert sev.min() >= 0.4 and sev.max() <= 0.8
    card = json.loads(dataset.attrs["data_card"])
    assert card["model"] == "coach-on-stand" and card["seed"] == 11
    assert card["feature_set"]["names"] == feature_set.names
    assert card["n_cases"] == 110 and card["n_failed"] == 0


def test_dataset_files_round_trip(dataset, tmp_path):
    for name in ("d.nc", "d.parquet"):
        files = D.save_dataset(dataset, tmp_path / name)
        assert [f.name for f in files] == [name, name + ".card.md", name + ".card.json"]
        assert "# Data card" in files[1].read_text()
        back = D.load_dataset(tmp_path / name)
        np.testing.assert_array_equal(back["features"].values, dataset["features"].values)
        assert list(back["label"].values) == list(dataset["label"].values)
    with pytest.raises(InputError, match="expected a .nc or .parquet name"):
        D.save_dataset(dataset, tmp_path / "d.txt")


def test_split_keeps_operating_conditions_apart(parts):
    groups = {k: set(v["group"].values.tolist()) for k, v in parts.items()}
    assert not groups["train"] & groups["test"] and not groups["train"] & groups["validation"]
    assert not groups["validation"] & groups["test"]
    assert sum(len(g) for g in groups.values()) == 10


def test_neural_beats_chance_by_a_wide_margin(neural, parts):
    ev = D.evaluate(neural, parts["test"])
    # chance (always the commonest label) is 3/11 = 0.27; demand at least twice that and 30
    # points above it on operating conditions never seen in training
    assert ev.accuracy >= max(2 * ev.chance, ev.chance + 0.3), ev.summary()
    assert ev.confusion.sum() == parts["test"].sizes["case"]
    assert ev.severity_mae < 0.2  # lost fraction spans 0.4-0.8: better than its half-range


def test_neural_is_reproducible(neural, parts):
    again = D.NeuralDiagnoser(seed=0).fit(parts["train"])
    a = [d.suspects for d in neural.diagnose_dataset(parts["test"])]
    b = [d.suspects for d in again.diagnose_dataset(parts["test"])]
    assert a == b


def test_fuzzy_beats_chance_and_reads_like_rules(fuzzy, parts):
    ev = D.evaluate(fuzzy, parts["test"])
    assert ev.accuracy >= 2 * ev.chance, ev.summary()  # twice chance on unseen conditions
    assert ev.top2_accuracy >= 0.7, ev.summary()
    text = fuzzy.rules_text()
    assert "THEN secondary_1L.c[2] IS faulty" in text and "THEN healthy" in text
    assert " IS increased" in text or " IS decreased" in text


def test_both_are_compared_on_the_same_test_set(neural, fuzzy, parts):
    evs = D.compare({"neural": neural, "fuzzy": fuzzy}, parts["test"])
    assert [e.name for e in evs] == ["neural", "fuzzy"]
    assert {e.n_cases for e in evs} == {parts["test"].sizes["case"]}


def test_an_injected_damper_leak_is_located_on_new_conditions(neural, fuzzy, coach,
                                                               feature_set):
    # operating conditions drawn with another seed: none of them is in the dataset
    conds = sample_conditions(4, seed=99, payload_kg=(0, 8000), speed_m_s=(20, 50),
                              noise=(0.01, 0.05), tolerance=0.03)
    rng = np.random.default_rng(5)
    hits = {"neural": 0, "fuzzy": 0}
    for c in conds:
        x = F.expected_features(coach, Scenario((Fault(LEAK, 0.3),), c), feature_set).values
        x = D.measurement_error(x[None, :], feature_set, 600.0, rng)[0]
        for name, diag in (("neural", neural), ("fuzzy", fuzzy)):
            top = diag.rank(x, c.payload_kg, c.speed_m_s).suspects
            hits[name] += top[0].label == "secondary_1L.c[2]"
    # the 70 % leak of the left front damper is the first suspect in (nearly) every case
    assert hits["neural"] >= 3 and hits["fuzzy"] >= 3, hits


def test_save_and_load(neural, fuzzy, parts, tmp_path):
    neural.save(tmp_path / "nn.pkl")
    fuzzy.save(tmp_path / "fz.json")
    nn2 = D.load_diagnoser(tmp_path / "nn.pkl")
    fz2 = D.load_diagnoser(tmp_path / "fz.json")
    test = parts["test"]
    assert [d.suspects for d in nn2.diagnose_dataset(test)] == [
        d.suspects for d in neural.diagnose_dataset(test)]
    assert [d.suspects for d in fz2.diagnose_dataset(test)] == [
        d.suspects for d in fuzzy.diagnose_dataset(test)]
    doc = pickle.loads((tmp_path / "nn.pkl").read_bytes())
    doc["sklearn"] = "0.0.1"
    (tmp_path / "old.pkl").write_bytes(pickle.dumps(doc))
    with pytest.raises(InputError, match="saved with scikit-learn 0.0.1.*retrain it"):
        D.load_diagnoser(tmp_path / "old.pkl")
    doc["sklearn"] = pickle.loads((tmp_path / "nn.pkl").read_bytes())["sklearn"]
    del doc["regressors"]  # the layout of the earlier single severity regressor
    (tmp_path / "older.pkl").write_bytes(pickle.dumps(doc))
    with pytest.raises(InputError, match="saved by an older railrig.*retrain it"):
        D.load_diagnoser(tmp_path / "older.pkl")
    (tmp_path / "bad.json").write_text('{"format": "other"}')
    with pytest.raises(InputError, match="is not a railrig fuzzy diagnoser"):
        D.load_diagnoser(tmp_path / "bad.json")


def test_membership_functions():
    z = np.array([-4.0, -3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0])
    np.testing.assert_array_equal(membership("decreased", z), [1, 1, 0.5, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(membership("increased", z), [0, 0, 0, 0, 0, 0, 0.5, 1])
    np.testing.assert_array_equal(membership("normal", z), [0, 0, 0.5, 1, 1, 1, 0.5, 0])
    with pytest.raises(InputError, match="unknown fuzzy term 'big'"):
        membership("big", z)


@pytest.mark.slow
def test_cli_diagnoses_a_recording(neural, coach, feature_set, tmp_path, capsys):
    path = tmp_path / "nn.pkl"
    neural.save(path)
    cond = OperatingCondition(payload_kg=2000.0, speed_m_s=33.0, noise=0.02, seed=1)
    rec = F.simulate_run(coach, Scenario((Fault(LEAK, 0.3),), cond), feature_set,
                         duration_s=300.0, seed=2)
    from railrig.identification.recordings import write_recording

    write_recording(rec, tmp_path / "run.nc")
    assert main(["diagnose", str(tmp_path / "run.nc"), "--diagnoser", str(path)]) == 2
    assert "give --payload KG and --speed M/S" in capsys.readouterr().err
    assert main(["diagnose", str(tmp_path / "run.nc"), "--diagnoser", str(path),
                 "--payload", "2000", "--speed", "33", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    conf = [s["confidence"] for s in out["suspects"]]
    assert conf == sorted(conf, reverse=True) and abs(sum(conf) - 1) < 1e-9
    assert out["suspects"][0]["label"] == "secondary_1L.c[2]"


def test_confusion_plot(neural, fuzzy, parts, tmp_path):
    evs = D.compare({"neural": neural, "fuzzy": fuzzy}, parts["test"])
    fig = D.plot_confusion(evs, tmp_path / "c.png")
    assert len(fig.axes) == 2
    assert (tmp_path / "c.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(InputError, match="unknown format '.bmp'"):
        D.plot_confusion(evs, tmp_path / "c.bmp")


def test_severity_regressors_learn_a_known_law_under_operating_shifts(dataset):
    # features made by a known law: a strong payload/speed shift (what the healthy baseline
    # removes), one pattern per element times ln(factor), and noise; labels, factors and
    # groups are those of the real dataset, so the split is by operating condition as usual
    rng = np.random.default_rng(3)
    n_f = 12
    labels = [str(v) for v in dataset["label"].values]
    patterns = {lb: rng.standard_normal(n_f) for lb in set(labels) - {"healthy"}}
    p = dataset["payload_kg"].values / 1e4
    v = dataset["speed_m_s"].values / 50.0
    shift = np.outer(p, rng.standard_normal(n_f)) * 3 + np.outer(v, rng.standard_normal(n_f)) * 3
    law = np.array([patterns[lb] * np.log(f) if lb != "healthy" else np.zeros(n_f)
                    for lb, f in zip(labels, dataset["factor"].values, strict=True)])
    X = shift + law + 0.05 * rng.standard_normal((len(labels), n_f))
    names = [f"synthetic_{j}" for j in range(n_f)]
    synth = dataset.isel(feature=slice(0, n_f)).assign_coords(feature=names)
    synth["features"] = (("case", "feature"), X)
    parts = D.split_by_condition(synth, (0.6, 0.2, 0.2), seed=0)
    nn = D.NeuralDiagnoser(seed=0).fit(parts["train"])
    test = parts["test"]
    faulty = test["label"].values != "healthy"
    est = nn.severities(test["features"].values, test["payload_kg"].values,
                        test["speed_m_s"].values)
    err = [abs(est[lb][i] - s) for i, (lb, s) in enumerate(zip(
        test["label"].values, test["severity"].values, strict=True)) if lb != "healthy"]
    train_sev = parts["train"]["severity"].values[parts["train"]["label"].values != "healthy"]
    mean_pred = np.mean(np.abs(test["severity"].values[faulty] - train_sev.mean()))
    # the law is learnable (noise 0.05 against pattern shifts of ~0.5 per unit of ln factor);
    # predicting the training mean errs by 0.110 (uniform severities over 0.4-0.8): demand a
    # third of that.  Measured when written: 0.011 (a third leaves a threefold margin); the
    # earlier single MLP on the raw inputs erred by 0.117 here and would fail
    assert np.mean(err) < mean_pred / 3, (np.mean(err), mean_pred)
    # each suspect carries its own estimate, not one number for all
    d = nn.diagnose_dataset(test)[int(np.flatnonzero(faulty)[0])]
    assert len({round(s.severity, 6) for s in d.suspects if s.label != "healthy"}) > 1


def test_double_fault_score_counts_the_elements_named(neural, coach, feature_set):
    conds = sample_conditions(3, seed=77, payload_kg=(0, 8000), speed_m_s=(20, 50),
                              noise=(0.01, 0.05), tolerance=0.03)
    pair = (Fault("elements.secondary_1L.c[2]", 0.4), Fault("elements.secondary_1R.c[2]", 0.4))
    rng = np.random.default_rng(8)
    X = np.array([F.expected_features(coach, Scenario(pair, c), feature_set).values
                  for c in conds])
    X = D.measurement_error(X, feature_set, 600.0, rng)
    ds = xr.Dataset(
        {"features": (("case", "feature"), X)},
        coords={"feature": feature_set.names,
                "label": ("case", ["secondary_1L.c[2]+secondary_1R.c[2]"] * 3),
                "severity": ("case", [0.84] * 3),
                "payload_kg": ("case", [c.payload_kg for c in conds]),
                "speed_m_s": ("case", [c.speed_m_s for c in conds])})
    ev = D.evaluate(neural, ds)
    diags = neural.diagnose_dataset(ds)
    # by hand: both elements among the two most likely suspects
    want = [{"secondary_1L.c[2]", "secondary_1R.c[2]"} <= {s.label for s in d.suspects[:2]}
            for d in diags]
    assert ev.n_multiple == 3 and ev.multiple_located == pytest.approx(np.mean(want))
    assert ev.accuracy == 0.0  # no single suspect is the double fault itself
    assert "double faults: both elements in the top suspects" in ev.summary()


def test_located_counts_a_joint_suspect_and_needs_every_element():
    from railrig.diagnosis.evaluation import Diagnosis, Suspect, located

    d = Diagnosis((Suspect("a", 0.5, 0.1), Suspect("c", 0.3, 0.1), Suspect("b", 0.2, 0.1)), "x")
    assert not located(d, "a+b")  # b is only third
    assert located(d, "a+c") and located(d, "a")
    assert located(Diagnosis((Suspect("a+b", 0.9, 0.5), Suspect("a", 0.1, 0.1)), "x"), "a+b")
    assert D.evaluation.faulty_elements("healthy") == frozenset()


def test_an_actuator_gain_loss_is_located_by_the_fuzzy_rules(parts, coach, feature_set):
    act = "inputs.rig_z_1L.gain"
    fz = D.FuzzyDiagnoser().fit(parts["train"], coach, candidates=[*DAMPERS, act])
    assert "THEN rig_z_1L.gain IS faulty" in fz.rules_text()
    conds = sample_conditions(6, seed=99, payload_kg=(0, 8000), speed_m_s=(20, 50),
                              noise=(0.01, 0.05), tolerance=0.03)
    rng = np.random.default_rng(5)
    hits, sev = 0, []
    for c in conds:  # the actuator at wheel 1L delivers half its command
        x = F.expected_features(coach, Scenario((Fault(act, 0.5),), c), feature_set).values
        x = D.measurement_error(x[None, :], feature_set, 600.0, rng)[0]
        best = fz.rank(x, c.payload_kg, c.speed_m_s).best
        hits += best.label == "rig_z_1L.gain"
        sev.append(best.severity)
    # first suspect on (nearly) every new condition; located 8 of 8 when this was written
    assert hits >= 5, hits
    # the rules' severity read-out (linear in ln factor) is ~0.5 ± 0.1 here; 0.2 is its
    # half-range of plausible values
    assert abs(np.median(sev) - 0.5) < 0.2, sev


def test_scores_over_several_split_seeds(dataset):
    seeds = (0, 1, 2)
    spread, = D.compare_over_splits(dataset, {"neural": lambda t: D.NeuralDiagnoser(seed=0)
                                              .fit(t)}, seeds=seeds)
    # independent route: split, train and evaluate each seed by hand
    by_hand = []
    for seed in seeds:
        p = D.split_by_condition(dataset, (0.6, 0.2, 0.2), seed=seed)
        by_hand.append(D.evaluate(D.NeuralDiagnoser(seed=0).fit(p["train"]), p["test"]))
    assert spread.accuracy == tuple(e.accuracy for e in by_hand)
    assert spread.severity_mae == tuple(e.severity_mae for e in by_hand)
    m, s = spread.mean_std("accuracy")
    assert m == pytest.approx(np.mean(spread.accuracy))
    assert s == pytest.approx(np.std(spread.accuracy, ddof=1))
    assert " ± " in spread.summary() and "(3 splits" in spread.summary()
    with pytest.raises(InputError, match="unknown score 'f1'"):
        spread.mean_std("f1")


# ------------------------------------------------------------- dataset builds on Dask
SMALL_BUILD = dict(candidates=[LEAK, "inputs.rig_z_1L.gain"], n_conditions=3,
                   severities=(0.4, 0.8), healthy=1, seed=3, chunk_size=2)  # 15 cases, 8 chunks


def _small_feature_set(coach):
    extra = F.corner_accelerometers(coach, ["carbody", "bogie_1"])
    over = [o.name for o in extra if "_over_" in o.name]
    frame = [o.name for o in extra if o.name.startswith("a_bogie")]
    return F.FeatureSet(channels=("a_floor_front_z", *frame, *over),
                        bands=((0.5, 2.0), (2.0, 5.0), (5.0, 12.0)),
                        pairs=tuple(zip(frame, over, strict=True)), frequency_step_hz=0.1,
                        extra_outputs=extra)


@pytest.fixture(scope="module")
def small_serial(coach):
    return D.build_dataset(coach, feature_set=_small_feature_set(coach), scheduler="serial",
                           **SMALL_BUILD)


def _assert_same_rows(a, b):
    # same code, same LAPACK, same inputs and the measurement error drawn after the sweep from
    # the same seed: the rows are bit for bit the same, whichever process computed them
    np.testing.assert_array_equal(a["features"].values, b["features"].values)
    for name in ("label", "factor", "severity", "group", "payload_kg", "speed_m_s", "noise",
                 "tolerance", "seed", "feature"):
        assert list(a[name].values) == list(b[name].values), name
    assert json.loads(a.attrs["data_card"]) == json.loads(b.attrs["data_card"])


@pytest.mark.dask
def test_dataset_built_on_the_cluster_equals_the_serial_build(dask_cluster, coach,  # noqa: F811
                                                             small_serial, tmp_path):
    dist = D.build_dataset(coach, feature_set=_small_feature_set(coach), scheduler=dask_cluster,
                           store=tmp_path / "store", **SMALL_BUILD)
    assert dist.sizes["case"] == 15 and json.loads(dist.attrs["sweep"])["chunks_computed"] == \
        list(range(8))
    _assert_same_rows(small_serial, dist)
    assert set(dist["label"].values) == {"healthy", "secondary_1L.c[2]", "rig_z_1L.gain"}


@pytest.mark.dask
def test_interrupted_dataset_build_resumes_on_the_cluster(dask_cluster, coach,  # noqa: F811
                                                          small_serial, tmp_path):
    store = tmp_path / "store"
    script = textwrap.dedent(f"""
        import railrig
        from railrig import diagnosis as D
        from test_diagnosis import SMALL_BUILD, _small_feature_set
        if __name__ == "__main__":
            coach = railrig.load_model("coach-on-stand")
            D.build_dataset(coach, feature_set=_small_feature_set(coach), scheduler="serial",
                            store={str(store)!r}, **SMALL_BUILD)
    """)
    path = tmp_path / "build.py"
    path.write_text(script)
    proc = subprocess.Popen([sys.executable, str(path)], env=_env(), cwd=HERE)
    try:
        deadline = time.monotonic() + 120  # bounded: start-up + one chunk of two cases
        while not list(store.glob("chunk-*.parquet")):
            assert time.monotonic() < deadline, "no chunk finished in time"
            assert proc.poll() is None, "the build ended before it could be interrupted"
            time.sleep(0.02)
        proc.kill()  # interrupt the build with chunks still to do
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
    before = {p.name: p.read_bytes() for p in store.glob("chunk-*.parquet")}
    assert 1 <= len(before) < 8
    resumed = D.build_dataset(coach, feature_set=_small_feature_set(coach),
                              scheduler=dask_cluster, store=store, **SMALL_BUILD)
    run = json.loads(resumed.attrs["sweep"])
    done_before = sorted(int(n[6:11]) for n in before)
    assert run["chunks_reused"] == done_before
    assert sorted(run["chunks_computed"]) == sorted(set(range(8)) - set(done_before))
    for name, data in before.items():  # nothing recomputed: the finished chunks are untouched
        assert (store / name).read_bytes() == data
    _assert_same_rows(small_serial, resumed)  # nothing lost, nothing doubled


def test_cli_train_prints_the_spread_over_splits(dataset, tmp_path, capsys):
    D.save_dataset(dataset, tmp_path / "d.nc")
    assert main(["train", str(tmp_path / "d.nc"), "--diagnoser", "neural", "--repeats", "2"]) == 0
    out = capsys.readouterr().out
    assert ("test, over 2 splits by operating condition (seeds 0..1; mean ± std; trained "
            "uncalibrated, as with --folds 0):") in out
    line = [ln for ln in out.splitlines() if "(2 splits, 22 test cases each)" in ln]
    assert len(line) == 1 and line[0].strip().startswith("neural   accuracy ")
    assert main(["train", str(tmp_path / "d.nc"), "--diagnoser", "neural", "--repeats",
                 "-1"]) == 2
    assert "--repeats must be >= 0" in capsys.readouterr().err


def test_cli_dataset_rejects_a_bad_pair(capsys):
    assert main(["dataset", "coach-on-stand", "--preset", "secondary-dampers", "--pair",
                 "elements.secondary_1L.c[2]", "--out", "never.nc"]) == 2
    assert "--pair 'elements.secondary_1L.c[2]': expected PATH+PATH" in capsys.readouterr().err
    assert main(["dataset", "coach-on-stand", "--preset", "secondary-dampers", "--pair",
                 "elements.secondary_1L.c[2]+elements.nothere.c", "--out", "never.nc"]) == 2
    assert "unknown element 'nothere'" in capsys.readouterr().err
    assert main(["dataset", "coach-on-stand", "--preset", "secondary-dampers", "--candidates",
                 "elements.secondary_1L.c[2]", "--out", "never.nc"]) == 2
    assert "give --candidates or --preset, not both" in capsys.readouterr().err
