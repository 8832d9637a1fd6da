"""Diagnosis inputs: hydraulic stands, variability options, severities, splits, the model kept in
the data card, channel selection and the channel reliability check, stepped-sine CSV."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import railrig
from railrig import diagnosis as D
from railrig.analysis.stochastic import track_delays
from railrig.cli import main
from railrig.cli.diagnosis_commands import parse_severities
from railrig.diagnosis import features as F
from railrig.diagnosis.faults import (
    OperatingCondition,
    Scenario,
    apply_scenario,
    sensor_gains,
    suspension_paths,
)

LEAK = "elements.secondary_1L.c[2]"


@pytest.fixture(scope="module")
def coach():
    return railrig.load_model("coach-on-stand")


@pytest.fixture(scope="module")
def small_set(coach):
    return F.FeatureSet(channels=("a_floor_front_z", "a_floor_rear_z", "a_bogie_1_z"),
                        bands=((0.5, 2.0), (2.0, 8.0)), frequency_step_hz=0.1)


@pytest.mark.parametrize("name", ["coach-hydraulic-stand", "power-car-hydraulic-stand"])
def test_hydraulic_stand_datasets_build(name):
    model = railrig.load_model(name)
    acts = list(model.extensions["actuators"])
    # the delays are those of the actuator points: tau = (x_front - x) / V (closed form)
    tau = track_delays(model, 25.0)
    front = max(a.point[0] for a in acts)
    for a in acts:
        assert tau[a.command] == pytest.approx((front - a.point[0]) / 25.0, abs=1e-15)
    chans = tuple(o.name for o in model.outputs if o.type == "acceleration"
                  and o.direction == (0.0, 0.0, 1.0))[:3]
    fs = F.FeatureSet(channels=chans, bands=((0.5, 2.0), (2.0, 8.0)), frequency_step_hz=0.1)
    path = suspension_paths(model, ("c",), include="^secondary", components=(2,))[:1]
    ds = D.build_dataset(model, candidates=path, n_conditions=3, healthy=1, seed=2,
                         feature_set=fs, severities=(0.5,), per_severity=False)
    assert ds.sizes["case"] == 6 and np.isfinite(ds["features"].values).all()
    # the leak changes the features: the drive reaches the vehicle through the actuators
    x = ds["features"].values
    lab = ds["label"].values
    assert np.abs(x[lab != "healthy"] - x[lab == "healthy"]).max() > 0.01


def test_damper_drift_and_tolerance_classes(coach):
    dampers = [p for p in suspension_paths(coach) if ".c" in p]
    springs = [p for p in suspension_paths(coach) if ".k" in p]
    drift = apply_scenario(coach, Scenario((), OperatingCondition(damper_drift=0.1))).model
    for p in dampers:
        assert drift.get_parameter(p) == pytest.approx(1.1 * coach.get_parameter(p), rel=1e-15)
    for p in springs:
        assert drift.get_parameter(p) == coach.get_parameter(p)
    cls = apply_scenario(coach, Scenario((), OperatingCondition(
        tolerance=0.0, damper_tolerance=0.05, seed=3))).model
    assert all(cls.get_parameter(p) == coach.get_parameter(p) for p in springs)
    rel = np.array([cls.get_parameter(p) / coach.get_parameter(p) - 1 for p in dampers])
    assert np.abs(rel).max() > 0 and np.abs(rel).max() <= 3 * 0.05 + 1e-12  # clipped at 3 sigma


def test_sensor_gain_errors_scale_the_spectra_by_the_gain_squared(coach, small_set):
    base = Scenario((), OperatingCondition(speed_m_s=30.0, seed=4))
    err = Scenario((), OperatingCondition(speed_m_s=30.0, seed=4, gain_error=0.05))
    g0 = F.expected_spectra(apply_scenario(coach, base), small_set).values
    g1 = F.expected_spectra(apply_scenario(coach, err), small_set).values
    gains = sensor_gains(small_set.channels, 0.05, 4)
    assert np.all(gains != 1.0)
    # exact: the same linear solve scaled (rounding only)
    np.testing.assert_allclose(g1, g0 * gains[:, None] ** 2, rtol=1e-12)


def test_severities_discrete_values_or_a_range(coach, small_set):
    assert parse_severities("0.5,0.7", 2) == ([0.5, 0.7], False)
    values, is_range = parse_severities("0.3:0.7", 3)
    assert is_range and values == pytest.approx([0.3, 0.5, 0.7])
    ds = D.build_dataset(coach, candidates=[LEAK], n_conditions=3, healthy=0, seed=1,
                         severities=(0.5, 0.7), per_severity=False, feature_set=small_set)
    assert sorted(np.round(ds["severity"].values, 12)) == [0.5, 0.5, 0.5, 0.7, 0.7, 0.7]
    ds = D.build_dataset(coach, candidates=[LEAK], n_conditions=3, healthy=0, seed=1,
                         severities=(0.3, 0.7), per_severity=True, feature_set=small_set)
    sev = ds["severity"].values
    assert np.all((sev > 0.3) & (sev < 0.7)) and len(set(np.round(sev, 9))) == 6
    card = D.DataCard(**json.loads(ds.attrs["data_card"])).to_markdown()
    assert "drawn uniformly between): [0.3, 0.7]" in card


def test_split_one_zero_zero_holds_out_nothing(coach, small_set):
    ds = D.build_dataset(coach, candidates=[LEAK], n_conditions=4, healthy=1, seed=1,
                         feature_set=small_set)
    parts = D.split_by_condition(ds, (1.0, 0.0, 0.0))
    assert parts["train"].sizes["case"] == ds.sizes["case"]
    assert parts["validation"].sizes["case"] == 0 and parts["test"].sizes["case"] == 0


def test_train_without_model_uses_the_model_stored_in_the_card(tmp_path, capsys):
    from railrig.model.modelfile import save_model

    model_file = tmp_path / "mine.yaml"
    save_model(railrig.load_model("coach-on-stand"), model_file)
    out = tmp_path / "f.nc"
    code = main(["dataset", str(model_file), "--set", "elements.secondary_1R.c[2]=15000",
                 "--candidates", LEAK, "elements.secondary_2L.c[2]", "--conditions", "4",
                 "--healthy", "2", "--severities", "0.5,0.7", "--seed", "3", "--out", str(out),
                 "--no-progress", "--exclude-channel", "axlebox"])
    text = capsys.readouterr().out
    assert code == 0 and "each of): [0.5, 0.7]" in text and "channels left out: axlebox" in text
    model_file.unlink()  # the name in the card now points nowhere: the stored model is used
    ds = D.load_dataset(out)
    assert D.dataset.model_of(ds).get_parameter("elements.secondary_1R.c[2]") == 15000.0
    assert not any("axlebox" in str(f) for f in ds["feature"].values)
    code = main(["train", str(out), "--diagnoser", "fuzzy", "--split", "1,0,0",
                 "--set", "elements.secondary_2R.c[2]=21000", "--save", str(tmp_path / "z.json")])
    text = capsys.readouterr().out
    assert code == 0
    assert f"train {ds.sizes['case']}, validation 0, test 0 cases" in text


def test_fault_run_takes_the_scatter_options(coach, tmp_path, capsys):
    base = ["fault-run", "coach-on-stand", "--fault", f"{LEAK}=0.5", "--duration", "20",
            "--seed", "2"]
    assert main(base + ["--save", str(tmp_path / "a.nc")]) == 0
    assert main(base + ["--tolerance", "0.05", "--damper-drift", "0.1", "--gain-error", "0.02",
                        "--damper-tolerance", "0.1", "--save", str(tmp_path / "b.nc")]) == 0
    capsys.readouterr()
    from railrig.identification.recordings import read_recording

    a, b = read_recording(tmp_path / "a.nc"), read_recording(tmp_path / "b.nc")
    ch = "a_floor_front_z"
    # same drive and noise seeds: the scatter alone changes the recording
    assert np.abs(a[ch].values - b[ch].values).max() > 1e-3 * np.abs(a[ch].values).max()
    assert main(["fault-run", "coach-on-stand", "--gain-error", "0.5", "--save",
                 str(tmp_path / "c.nc")]) == 2
    assert "gain_error must be in [0, 1/3)" in capsys.readouterr().err


def test_stepped_sine_save_csv_writes_csv(tmp_path, capsys):
    path = tmp_path / "sine.csv"
    code = main(["test", "coach-on-stand", "--method", "stepped-sine", "--excite", "rig_z_1L",
                 "--measure", "a_floor_front_z", "--rate", "50", "--frequencies", "2,4",
                 "--amplitude", "0.001", "--tolerance", "1e-3", "--save", str(path)])
    capsys.readouterr()
    assert code == 0
    assert not path.read_bytes().startswith(b"\x89HDF")
    rows = list(csv.DictReader(path.open()))
    assert [float(r["frequency [Hz]"]) for r in rows] == [2.0, 4.0]
    assert {r["output"] for r in rows} == {"a_floor_front_z"}
    assert any(k.startswith("H_real [") for k in rows[0])
    # the phasor fit against the exact FRF: within the settling tolerance asked for (1e-3)
    assert all(float(r["relative_error [1]"]) < 1e-2 for r in rows)


def test_channel_check_flags_the_axlebox_channels(coach):
    fs = F.default_feature_set(coach)
    fs = F.select_channels(fs, include="floor_front|bogie_1_z|axlebox_1L")
    check = D.dataset.channel_check(coach, fs, n_runs=2, duration_s=200.0, seed=5)
    verdict = dict(zip(check["channel"].values, check["reliable"].values, strict=True))
    # measured while writing this test: rms z 1.1-1.9 for carbody/bogie channels, 11-12 for
    # the axlebox ones (whose simulated acceleration is a near-cancellation, see the docs);
    # the threshold 3 sits between them with a wide margin on both sides
    assert verdict == {"a_floor_front_z": True, "a_bogie_1_z": True, "a_axlebox_1L_z": False}


def test_dataset_leaves_out_the_channels_the_check_flags(tmp_path, capsys):
    # the same three channels and check as above, through the CLI: by default the flagged
    # axlebox channel leaves the feature set, --keep-unreliable keeps it
    keep_three = "^(?!a_floor_front_z$|a_bogie_1_z$|a_axlebox_1L_z$)"
    common = ["dataset", "coach-on-stand", "--candidates", "elements.secondary_1L.c[2]",
              "--conditions", "3", "--healthy", "1", "--severities", "0.5", "--seed", "5",
              "--exclude-channel", keep_three, "--check-channels", "2", "--duration", "200",
              "--no-progress"]
    out = tmp_path / "d.nc"
    assert main([*common, "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "left out (unreliable" in text and "a_axlebox_1L_z" in text
    card = json.loads(D.load_dataset(out).attrs["data_card"])
    assert card["feature_set"]["channels"] == ["a_floor_front_z", "a_bogie_1_z"]
    assert "a_axlebox_1L_z" in card["excluded_channels"]
    kept = tmp_path / "k.nc"
    assert main([*common, "--keep-unreliable", "-o", str(kept)]) == 0
    assert "kept although unreliable" in capsys.readouterr().out
    card = json.loads(D.load_dataset(kept).attrs["data_card"])
    assert "a_axlebox_1L_z" in card["feature_set"]["channels"]


def test_recorded_features_are_those_of_diagnosis_time(coach, small_set):
    ds = D.build_dataset(coach, candidates=[LEAK], n_conditions=2, healthy=1, seed=4,
                         severities=(0.5,), per_severity=False, feature_set=small_set,
                         features="recorded", duration_s=30.0)
    assert "full simulated stand test" in ds.attrs["data_card"]
    # rebuild case 1 by hand: the scenario, its seed, a simulated run, features from the
    # recording exactly as `railrig diagnose` computes them
    from railrig.diagnosis.faults import fault_scenarios, sample_conditions

    conds = sample_conditions(2, seed=4, tolerance=0.03)
    scen = fault_scenarios([LEAK], conds, severities=(0.5,), healthy=1, seed=4,
                           random_severity=False)
    assert [s.label for s in scen] == [str(v) for v in ds["label"].values]
    sc = scen[1]
    fm = apply_scenario(small_set.instrument(coach), sc)
    rec = F.simulate_faulted_run(fm, small_set, duration_s=30.0, seed=F.case_seed(sc, 4))
    want = F.features_from_recording(rec, small_set).values
    # the same computation in the same order: equal to rounding
    np.testing.assert_allclose(ds["features"].values[1], want, rtol=1e-12, atol=1e-12)
