"""The diagnostic random test and its FRF features: exact features against closed forms,
recorded features against the exact ones within the modelled random error, and diagnosers
trained on one seed family of random-test features and scored on another."""

from __future__ import annotations

import math

import numpy as np
import pytest

import railrig
from gallery import base_excited_dof
from railrig import diagnosis as D
from railrig.diagnosis import features as F
from railrig.diagnosis import frftest as R
from railrig.diagnosis.faults import OperatingCondition, Scenario, apply_scenario
from railrig.diagnosis.protocol import run_protocol

M, K, C = 100.0, 4.0e4, 1200.0  # f_n = 3.18 Hz, damping ratio 0.3


def beam_on_two_bases() -> dict:
    """A rigid beam (bounce z, pitch ry) on two spring-dampers to two moving bases, front
    ``u_f`` at x = +1.2 m and rear ``u_r`` at x = −1.5 m; accelerometers above each."""
    return {
        "format": "railrig/1", "name": "beam-on-two-bases",
        "bodies": [{"name": "beam", "mass": 800.0, "inertia": [100.0, 900.0, 100.0],
                    "position": [0.0, 0.0, 0.5], "dofs": ["z", "ry"]}],
        "elements": [
            {"name": "front", "body_i": "u_f", "point_i": [1.2, 0.0, 0.5], "body_j": "beam",
             "axis": [0, 0, 1], "k": 2.0e5, "c": 6.0e3},
            {"name": "rear", "body_i": "u_r", "point_i": [-1.5, 0.0, 0.5], "body_j": "beam",
             "axis": [0, 0, 1], "k": 3.0e5, "c": 7.0e3}],
        "inputs": [{"name": "u_f", "type": "displacement", "direction": [0, 0, 1]},
                   {"name": "u_r", "type": "displacement", "direction": [0, 0, 1]}],
        "outputs": [{"name": "a_front", "type": "acceleration", "body": "beam",
                     "point": [1.2, 0.0, 0.5], "direction": [0, 0, 1]},
                    {"name": "a_rear", "type": "acceleration", "body": "beam",
                     "point": [-1.5, 0.0, 0.5], "direction": [0, 0, 1]}]}


def sdof_set() -> F.FeatureSet:
    return F.FeatureSet(channels=("a",), bands=((1.0, 2.5), (2.5, 5.0), (5.0, 10.0)),
                        test="random", drives=("u",))


def test_hann_kernel_against_a_zero_padded_fft():
    # the closed form (Dirichlet kernels) against the periodogram of the window zero-padded
    # 16 times (an independent route: frequencies k/16 bins), and the Parseval identity
    # Σ_k |W(f − kΔf)|² = N Σ w² at any f; rounding only (sums of ~N terms of order
    # 1 in double precision: 1e-12 is 1e4 eps · N^0.5 with margin)
    import scipy.signal

    n, rate = 200, 100.0
    w = scipy.signal.get_window("hann", n)
    pad = np.abs(np.fft.fft(w, 16 * n)) ** 2 / np.sum(w * w)
    off = np.arange(16 * n) / (16 * n) * rate
    off = np.where(off > rate / 2, off - rate, off)
    assert np.allclose(R.hann_kernel(off, n, rate), pad, rtol=0, atol=1e-12 * n)
    f = 0.37 * rate / n  # any frequency between bins
    total = R.hann_kernel(f - np.arange(-n // 2, n // 2) * rate / n, n, rate).sum()
    assert total == pytest.approx(n, rel=1e-12)
    # adjacent-bin correlation of the DFT coefficients: 2/3 and 1/6 for the periodic Hann
    assert np.allclose(R.window_correlation(n, 2), [2 / 3, 1 / 6], atol=1e-12)


def test_exact_features_are_the_model_frf_band_means():
    # H(f) = a/u = −ω² (k + jωc)/(k − mω² + jωc) (base-excited mass, closed form) times the
    # FOH factor sinc²(f h); the feature is log10 |mean H| over the Welch bins of each band.
    # The exact route smooths H with the Hann kernel around each bin (second moment Δf²/3,
    # Δf = 0.1 Hz), which moves a band mean by about ½ (Δf²/3) |H''| / |H| at most: the
    # tolerance is ten times that bound, from finite differences of the closed form
    fs = sdof_set()
    model = railrig.model_from_dict(base_excited_dof(M, K, C))
    x = F.expected_features(model, Scenario(), fs)
    df = 1.0 / fs.segment_s
    h = 1.0 / (fs.sampling_rate_hz * fs.oversample)

    def frf(f):
        w = 2 * np.pi * f
        return -w ** 2 * (K + 1j * w * C) / (K - M * w ** 2 + 1j * w * C) * np.sinc(f * h) ** 2

    for k, (lo, hi) in enumerate(fs.bands):
        f = np.arange(1, 200) * df
        f = f[(f >= lo - 1e-9) & (f < hi - 1e-9)]
        mean = frf(f).mean()
        e = 1e-3
        curv = np.abs((frf(f + e) - 2 * frf(f) + frf(f - e)) / e ** 2).max()
        tol = 10 * 0.5 * df ** 2 / 3 * curv / np.abs(frf(f)).min()
        assert x.values[2 * k] == pytest.approx(math.log10(abs(mean)), abs=0.4343 * tol)
        assert x.values[2 * k + 1] == pytest.approx(np.angle(mean), abs=tol)
    assert list(x["feature"].values[:2]) == ["frf_magnitude:a/u:1-2.5Hz",
                                             "frf_phase:a/u:1-2.5Hz"]


def test_recorded_features_within_the_modelled_error():
    # two uncorrelated drives, 5 % sensor noise, six simulated 120-s tests: z = (recorded −
    # exact)/sd with sd the coherence model of each case.  For 144 independent standard
    # normal values the mean square is χ²₁₄₄/144 (sd 0.118): the bounds [0.6, 1.5] on the
    # rms are more than 5 sd from 1 on either side (probability below 1e-7 for a correct
    # model); a model wrong by a factor 2 in sd (rms 0.5 or 2) fails them.  |mean z| < 0.5
    # is 6 standard errors (1/12) of the mean of 144 values.
    model = railrig.model_from_dict(beam_on_two_bases())
    fs = F.default_feature_set(model, test="random", extra_bodies=[],
                               bands=((1.0, 3.0), (3.0, 6.0), (6.0, 12.0)))
    assert fs.drives == ("u_f", "u_r") and set(fs.channels) == {"a_front", "a_rear"}
    z = []
    for seed in range(6):
        sc = Scenario((), OperatingCondition(noise=0.05, seed=seed))
        fm = apply_scenario(fs.instrument(model), sc)
        ex = F.faulted_features(fm, fs, 120.0)
        rec = F.simulate_faulted_run(fm, fs, duration_s=120.0, seed=seed)
        assert set(rec.data_vars) == {"u_f", "u_r", "a_front", "a_rear"}
        z.append((F.features_from_recording(rec, fs).values - ex.values) / ex["sd"].values)
    z = np.concatenate(z)
    assert z.size == 144
    rms = float(np.sqrt(np.mean(z ** 2)))
    assert 0.6 < rms < 1.5, rms
    assert abs(float(z.mean())) < 0.5


def test_leakage_of_a_lightly_damped_mode_is_in_the_error_model():
    # a mode of damping ratio 0.005 at 1.59 Hz (half-power width 0.016 Hz, a sixth of the
    # 0.1-Hz bins): the windowed output spectrum at a bin holds response the windowed drive
    # spectrum there does not explain, an error of the H1 estimate beside the 1 % sensor
    # noise.  The sensor-noise-only model puts sd near 4e-4 in the resonance band where the
    # recorded features miss the exact ones by 0.1-0.4 (z of hundreds); with the leakage
    # residual in the model z is standard normal.  48 values (8 tests, 6 features): their
    # mean square has sd sqrt(2/48) = 0.2 if independent, so the bounds [0.6, 1.5] on the rms
    # are 3.2 and 6 sd away from 1; a model wrong by a factor 2 in sd fails them.  The
    # independent route is the time simulation and the Welch estimate of the recording.
    m, k, c = 100.0, 1.0e4, 10.0
    model = railrig.model_from_dict(base_excited_dof(m, k, c))
    fs = sdof_set()
    z = []
    for seed in range(8):
        sc = Scenario((), OperatingCondition(noise=0.01, seed=seed))
        fm = apply_scenario(fs.instrument(model), sc)
        ex = F.faulted_features(fm, fs, 120.0)
        rec = F.simulate_faulted_run(fm, fs, duration_s=120.0, seed=seed)
        z.append((F.features_from_recording(rec, fs).values - ex.values) / ex["sd"].values)
    z = np.concatenate(z)
    assert z.size == 48
    rms = float(np.sqrt(np.mean(z ** 2)))
    assert 0.6 < rms < 1.5, rms
    # the residual itself, against a closed form: where the FRF is smooth over the kernel,
    # R = variance of H under the unit-area kernel = |H'|² m₂ to leading order, with m₂ the
    # kernel's second moment; by Parseval m₂ = ∫|w'|² dt / (4π² ∫w² dt) = Δf²/3 for the Hann
    # window w = ½(1 − cos 2πt/T) (∫w'² = π²/(2T), ∫w² = 3T/8).  H' from central
    # differences of the closed-form FRF (step 1e-4 Hz: truncation 1e-8 relative).  From
    # 5 Hz up (the mode at 1.59 Hz is 34 bins away) the next Taylor term, ∝ |H''|² Δf⁴, is
    # below 0.3 % of it (largest found at 5 Hz); 3 % is ten times that.  At the resonance the
    # residual is of the order of |H_W|² itself (the mode is narrower than the kernel).
    f = np.arange(1, 101) * 0.1  # the Welch bins up to 10 Hz
    Hw, leak = R.welch_frf_and_leakage(apply_scenario(fs.instrument(model), Scenario()), fs, f)
    h = 1.0 / (fs.sampling_rate_hz * fs.oversample)

    def frf(x):
        w = 2 * np.pi * x
        return -w ** 2 * (k + 1j * w * c) / (k - m * w ** 2 + 1j * w * c) * np.sinc(x * h) ** 2

    smooth = f >= 5.0
    slope = (frf(f + 1e-4) - frf(f - 1e-4)) / 2e-4
    np.testing.assert_allclose(leak[0, 0, smooth], np.abs(slope[smooth]) ** 2 * 0.1 ** 2 / 3,
                               rtol=3e-2)
    k_res = int(np.argmax(np.abs(Hw[0, 0])))
    assert leak[0, 0, k_res] > 0.1 * abs(Hw[0, 0, k_res]) ** 2


def test_random_channel_check_passes_the_coach_and_flags_a_miscalibrated_sensor():
    # the carbody and floor channels of the coach, whose carbody modes are narrower than the
    # Welch bins, were flagged (rms z 7-11) while the error model knew only sensor noise; with
    # the leakage residual they pass (measured rms z 0.7-0.8 over 4 tests).  A sensor whose
    # gain is 1.25 in the recording but 1 in the exact route shifts its log magnitudes by
    # 0.097, 25-50 times the modelled sd above 2 Hz: flagged.  Threshold 3 (see
    # channel_check) sits between with a wide margin on both sides.
    coach = railrig.load_model("coach-on-stand")
    fs = F.select_channels(F.default_feature_set(coach, test="random"),
                           include="floor_front|over_bogie_1_L|bogie_1_L_z")
    assert set(fs.channels) == {"a_floor_front_z", "a_carbody_over_bogie_1_L_z",
                                "a_bogie_1_L_z"}
    ok = D.dataset.channel_check(coach, fs, n_runs=2, duration_s=120.0, seed=3)
    assert bool(ok["reliable"].all()), ok["channel_rms_z"].values
    bad = D.dataset.channel_check(coach, fs, n_runs=2, duration_s=120.0, seed=3,
                                  recording_gains={"a_floor_front_z": 1.25})
    verdict = dict(zip(bad["channel"].values, bad["reliable"].values, strict=True))
    assert verdict == {"a_floor_front_z": False, "a_carbody_over_bogie_1_L_z": True,
                       "a_bogie_1_L_z": True}
    with pytest.raises(railrig.InputError, match="not a channel"):
        D.dataset.channel_check(coach, fs, n_runs=1, duration_s=20.0,
                                recording_gains={"a_nowhere": 1.1})


def test_recording_without_the_drives_is_refused():
    model = railrig.model_from_dict(base_excited_dof(M, K, C))
    fs = sdof_set()
    fm = apply_scenario(fs.instrument(model), Scenario())
    rec = F.simulate_faulted_run(fm, fs, duration_s=20.0, seed=0)
    with pytest.raises(railrig.InputError, match="drive channel"):
        F.features_from_recording(rec.drop_vars("u"), fs)


def test_phase_reference_keeps_phases_from_wrapping():
    fs = sdof_set()
    ref = R.frf_features(np.full((1, 1, 3), -1.0 + 1e-3j), fs).values[1::2]
    wrapped = F.FeatureSet(**{**vars(fs), "phase_reference": tuple(ref)})
    # -1 - 1e-3j has the angle −π + 1e-3 without a reference, π + … − 2π·0 near +π with one
    x = R.frf_features(np.full((1, 1, 3), -1.0 - 1e-3j), wrapped).values[1::2]
    assert np.allclose(x, np.pi + 1e-3, atol=1e-9)


def test_feature_set_round_trip_and_channel_selection():
    coach = railrig.load_model("coach-on-stand")
    fs = F.default_feature_set(coach, test="random")
    back = F.FeatureSet.from_dict(fs.to_dict())
    assert back == fs and back.names == fs.names
    sub = F.select_channels(fs, exclude=["axlebox"])
    assert not any("axlebox" in c for c in sub.channels)
    per = len(fs.drives) * len(fs.bands)
    k = fs.channels.index(sub.channels[3])
    assert sub.phase_reference[3 * per:4 * per] == fs.phase_reference[k * per:(k + 1) * per]


SECONDARY = [f"elements.secondary_{s}.c[2]" for s in ("1L", "1R", "2L", "2R")]
PRIMARY = [f"elements.primary_{s}.c[2]" for s in ("1L", "1R", "2L", "2R")]


@pytest.fixture(scope="module")
def coach_random():
    coach = railrig.load_model("coach-on-stand")
    fs = F.select_channels(F.default_feature_set(coach, test="random"),
                           include="bogie_1|over_bogie_1")
    return coach, fs


def test_trained_on_one_seed_family_scored_on_another(coach_random):
    # the primary dampers of the front bogie and the four secondary dampers, which the
    # track-replay features could not locate (docs, section 6); random-test features (exact
    # plus the coherence error of a 120-s test), family A seed 31, family B seed 977 with more
    # scatter, a damper drift and gain errors, severities on and off the training range
    coach, fs = coach_random
    cands = SECONDARY + PRIMARY
    fam_a = D.build_dataset(coach, candidates=cands, n_conditions=8, severities=(0.3, 0.8),
                            healthy=3, seed=31, feature_set=fs, tolerance=0.03,
                            damper_tolerance=0.05, damper_drift=(-0.1, 0.1), gain_error=0.02,
                            duration_s=120.0)
    fam_b = D.build_dataset(coach, candidates=cands, n_conditions=3, severities=(0.5,),
                            per_severity=False, healthy=2, seed=977, feature_set=fs,
                            tolerance=0.04, damper_tolerance=0.06, damper_drift=(-0.15, 0.15),
                            gain_error=0.03, duration_s=120.0)
    trainers = {"neural": lambda t: D.NeuralDiagnoser(seed=0, n_members=2).fit(t),
                "fuzzy": lambda t: D.FuzzyDiagnoser(inference="pattern").fit(t, coach)}
    res = run_protocol(fam_a, {"family-b": fam_b}, coach, trainers=trainers, seed=0, n_folds=3)
    by = {s.name: s for s in res.scores}
    for s in by.values():
        assert s.n_single == 3 * (2 + len(cands))
        assert s.top1 >= TOP1_BOUND[s.name] and s.top3 >= TOP3_BOUND[s.name], s.line()


# 30 single-fault/healthy cases of family B, 9 labels (chance 1/9 top-1, 1/3 top-3).
# Measured with the leakage residual in the error model: neural 0.867 top-1 / 1.000 top-3
# (0.900 / 0.967 before it); fuzzy 0.567 / 0.767 with the pair penalty fitted on the training
# set (0.333 / 0.700 with the fixed penalty of 9 σ²). Each bound sits about 3 binomial
# standard deviations (sqrt(p(1-p)/30): 0.062, 0.033 at p = 0.967, 0.090, 0.077) below the
# measured value (on 30 cases these bounds cannot tell the two penalties apart; the
# held-out protocol in the docs, 70 and 30 damper cases, does)
TOP1_BOUND = {"neural": 0.70, "fuzzy": 0.30}
TOP3_BOUND = {"neural": 0.85, "fuzzy": 0.53}


def test_cli_random_test_dataset_fault_run_and_diagnose(tmp_path, capsys):
    from railrig.cli import main
    from railrig.identification.recordings import read_recording
    from railrig.model.modelfile import save_model

    model_file = tmp_path / "beam.yaml"
    save_model(railrig.model_from_dict(beam_on_two_bases()), model_file)
    data = tmp_path / "f.nc"
    code = main(["dataset", str(model_file), "--drive", "random", "--candidates",
                 "elements.front.c", "elements.rear.c", "--conditions", "4", "--healthy", "2",
                 "--severities", "0.5", "--check-channels", "2", "--duration", "60",
                 "--payload", "0:0", "--no-progress", "-o", str(data)])
    text = capsys.readouterr().out
    assert code == 0
    assert "uncorrelated random drives" in text and "frf_magnitude z of the" in text
    assert "error floor measured on recordings" in text
    ds = D.load_dataset(data)
    assert str(ds["feature"].values[0]).startswith("frf_magnitude:")
    assert len(F.FeatureSet.from_dict(D.dataset.card_of(ds)["feature_set"]).error_floor) \
        == ds.sizes["feature"]
    assert main(["train", str(data), "--diagnoser", "neural", "--split", "1,0,0",
                 "--save", str(tmp_path / "d.pkl")]) == 0
    rec = tmp_path / "r.nc"
    assert main(["fault-run", str(model_file), "--diagnoser", str(tmp_path / "d.pkl"),
                 "--fault", "elements.front.c=0.4", "--duration", "60", "-o", str(rec)]) == 0
    assert {"u_f", "u_r"} <= set(read_recording(rec).data_vars)
    capsys.readouterr()
    assert main(["diagnose", str(rec), "--diagnoser", str(tmp_path / "d.pkl"),
                 "--format", "json"]) == 0
    out = capsys.readouterr().out
    import json

    suspects = json.loads(out)["suspects"]
    assert {s["label"] for s in suspects} == {"healthy", "front.c", "rear.c"}
    assert main(["fault-run", str(model_file), "--diagnoser", str(tmp_path / "d.pkl"),
                 "--drive", "track", "-o", str(tmp_path / "t.nc")]) == 2
    assert "trained on features of the random test" in capsys.readouterr().err
