"""Test descriptions, the exact ZOH simulation, recordings, noise, anti-alias filtering, and
the command line of the identification workflow.

References: scipy.signal.cont2discrete (ZOH) + dlsim as an independent simulation;
scipy.signal.butter/sosfilt for the anti-alias filter; the sample standard deviation of
Gaussian noise (relative standard error 1/√(2N)).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

import railrig
from railrig.analysis.timeresp import simulate
from railrig.cli import main
from railrig.errors import InputError, LabelError, ModelError
from railrig.identification.recordings import read_recording, write_recording
from railrig.model.modelfile import dump_model, model_from_text
from railrig.stand.recording import record
from railrig.stand.runtest import run_test
from railrig.stand.testing import (
    AntiAliasFilter,
    Noise,
    RandomExcitation,
    SteppedSineExcitation,
    TestDescription,
    description_from_dict,
)


def _held(system, u, dt):
    """Outputs (n_steps, n_outputs) for inputs held over each step: railrig's ZOH simulation."""
    t = np.arange(u.shape[0]) * dt
    res = simulate(system, t, {name: u[:, j] for j, name in enumerate(system.inputs)},
                   method="zoh")
    return np.column_stack([res[o] for o in system.outputs])


@pytest.fixture(scope="module")
def wheelset():
    return railrig.load_model("wheelset")


# ---------------------------------------------------------------------------- descriptions
def test_description_gathers_all_problems():
    with pytest.raises(ModelError) as err:
        TestDescription(excited=[], outputs=["z"], sampling_rate_hz=-1, oversampling=1,
                        anti_alias=AntiAliasFilter(5.0), noise={"q": Noise(0.1)})
    text = str(err.value)
    for part in ("expected at least one excited input", "sampling_rate_hz: must be > 0 Hz",
                 "needs oversampling >= 2", "noise for unknown channel(s) 'q'"):
        assert part in text, text
    with pytest.raises(ModelError, match="channels named twice: z"):
        TestDescription(excited=["F_z"], outputs=["z", "z"])
    with pytest.raises(InputError, match="noise level must be a finite number >= 0"):
        Noise(-1.0)
    with pytest.raises(ModelError, match=r"anti_alias.cutoff_hz: must be in \(0, 100\) Hz"):
        TestDescription(excited=["F_z"], outputs=["z"], sampling_rate_hz=50, oversampling=4,
                        anti_alias=AntiAliasFilter(150.0))


def test_channels_and_drives():
    d = TestDescription(excited=["F_z"], outputs=["y"], measured_inputs=["z"])
    assert d.channels == ("z", "y", "drive:F_z")
    assert TestDescription(excited=["F_z"], outputs=["y"]).channels == ("F_z", "y")


YAML = """\
format: railrig/1
name: mass
bodies:
  - {name: m, mass: 10.0, inertia: [1, 1, 1], position: [0, 0, 0], dofs: [z]}
elements:
  - {name: s, type: bushing, body_i: ground, body_j: m, point: [0, 0, 0], k: [0, 0, 4.0e4],
     c: [0, 0, 40.0]}
inputs:
  - {name: F, type: force, body: m, point: [0, 0, 0], direction: [0, 0, 1]}
outputs:
  - {name: z, type: displacement, body: m, point: [0, 0, 0], direction: [0, 0, 1]}
test:
  excited: [F]
  outputs: [z]
  sampling_rate_hz: 100
  duration_s: 20
  noise:
    z: {level: 1.0e-6, seed: 3}
  excitation: {method: random, cutoff_hz: 20, order: 4, rms: 10.0, seed: 2}
"""


def test_yaml_section_round_trip_and_run():
    model = model_from_text(YAML)
    desc = model.extensions["test"]
    assert isinstance(desc, TestDescription)
    assert desc.excitation == RandomExcitation(cutoff_hz=20, order=4, rms=10.0, seed=2)
    assert desc.noise["z"] == Noise(1e-6, 3)
    again = model_from_text(dump_model(model)).extensions["test"]
    assert again.to_dict() == desc.to_dict()
    rec = run_test(model)
    assert rec.sizes["time"] == 2000
    assert rec["F"].attrs["kind"] == "input" and rec["z"].attrs["kind"] == "output"
    assert rec["z"].attrs["units"] == "m" and rec["F"].attrs["units"] == "N"
    np.testing.assert_allclose(np.sqrt(np.mean(rec["F"].values ** 2)), 10.0, rtol=1e-12)


def test_yaml_section_errors_are_located():
    bad = YAML.replace("method: random", "method: chirp").replace("duration_s: 20",
                                                                 "duration_s: soon")
    with pytest.raises(ModelError) as err:
        model_from_text(bad)
    text = str(err.value)
    assert "test.excitation.method: expected 'random' or 'stepped-sine'" in text
    assert "test.duration_s: expected a number" in text
    with pytest.raises(ModelError, match="test.excitation.cutoff: unknown key 'cutoff'"):
        description_from_dict({"excited": ["F"], "outputs": ["z"],
                               "excitation": {"method": "random", "cutoff": 3}})


def test_run_test_needs_a_description(wheelset):
    with pytest.raises(InputError, match="no test description"):
        run_test(wheelset)
    with pytest.raises(ModelError, match="has no excitation"):
        run_test(wheelset, TestDescription(excited=["F_z"], outputs=["z"]))


# ------------------------------------------------------------------------------ simulation
def test_zoh_simulation_matches_scipy_dlsim(wheelset):
    sys_ = railrig.state_space(wheelset)
    dt = 0.005
    rng = np.random.default_rng(0)
    u = rng.standard_normal((400, 2)) * 1e3
    y = _held(sys_, u, dt)
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((sys_.A, sys_.B, sys_.C, sys_.D), dt, "zoh")
    _, ref, _ = scipy.signal.dlsim((Ad, Bd, Cd, Dd, dt), u)
    # two exact ZOH discretisations (Van Loan / scipy's expm of the same block matrix)
    np.testing.assert_allclose(y, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_record_noise_levels_and_seeds(wheelset):
    desc = TestDescription(excited=["F_z"], outputs=["z", "y"], sampling_rate_hz=100,
                           duration_s=200,
                           noise={"z": Noise(2e-6, seed=1), "F_z": Noise(0.1, relative=True)},
                           excitation=RandomExcitation(cutoff_hz=20.0, rms=100.0, seed=4))
    noisy = run_test(wheelset, desc)
    clean = run_test(wheelset, desc.with_(noise={}))
    n = noisy.sizes["time"]
    dz = noisy["z"].values - clean["z"].values
    dF = noisy["F_z"].values - clean["F_z"].values
    # sample std of N Gaussian values: relative standard error 1/√(2N) = 0.16 %; 1 % is 6 σ
    assert np.std(dz) == pytest.approx(2e-6, rel=0.01)
    assert np.std(dF) == pytest.approx(0.1 * 100.0, rel=0.01)
    np.testing.assert_array_equal(noisy["y"].values, clean["y"].values)  # no noise on y
    assert abs(np.corrcoef(dz, dF)[0, 1]) < 5 / np.sqrt(n)  # independent generators
    np.testing.assert_array_equal(run_test(wheelset, desc)["z"].values, noisy["z"].values)


def test_anti_alias_filter_and_decimation(wheelset):
    R, fs = 4, 50.0
    desc = TestDescription(excited=["F_z"], outputs=["d_primary_L_z"], measured_inputs=["z"],
                           sampling_rate_hz=fs, oversampling=R,
                           anti_alias=AntiAliasFilter(15.0, 6))
    dt = 1.0 / (fs * R)
    t = np.arange(4000) * dt
    drive = 500.0 * np.sin(2 * np.pi * 3.0 * t)[:, None]
    rec = record(wheelset, desc, drive)
    assert rec.attrs["simulation_step_s"] == dt and rec.attrs["sampling_rate_hz"] == fs
    assert list(rec.data_vars) == ["z", "d_primary_L_z", "drive:F_z"]
    assert rec["drive:F_z"].attrs["kind"] == "drive"
    # the drive is recorded unfiltered; the measured channels through the same filter
    np.testing.assert_array_equal(rec["drive:F_z"].values, drive[::R, 0])
    sys_ = railrig.state_space(wheelset).select(inputs=["F_z"], outputs=["z"])
    z = _held(sys_, drive, dt)[:, 0]
    sos = scipy.signal.butter(6, 15.0, fs=fs * R, output="sos")
    np.testing.assert_allclose(rec["z"].values, scipy.signal.sosfilt(sos, z)[::R], rtol=1e-10,
                               atol=1e-12 * np.abs(z).max())


def test_record_errors(wheelset):
    desc = TestDescription(excited=["F_z"], outputs=["z"], oversampling=2)
    with pytest.raises(InputError, match="multiple of the oversampling 2"):
        record(wheelset, desc, np.zeros((5, 1)))
    with pytest.raises(LabelError, match="unknown excited input 'F_x'"):
        record(wheelset, TestDescription(excited=["F_x"], outputs=["z"]), np.zeros((4, 1)))
    with pytest.raises(LabelError, match="unknown measured input"):
        record(wheelset, TestDescription(excited=["F_z"], outputs=["z"],
                                         measured_inputs=["force"]), np.zeros((4, 1)))


def test_recording_files_round_trip(wheelset, tmp_path):
    desc = TestDescription(excited=["F_z"], outputs=["z"], sampling_rate_hz=100, duration_s=5,
                           excitation=RandomExcitation(cutoff_hz=20.0, seed=1))
    rec = run_test(wheelset, desc)
    for name in ("run.nc", "run.csv"):
        write_recording(rec, tmp_path / name)
        back = read_recording(tmp_path / name)
        np.testing.assert_array_equal(back["z"].values, rec["z"].values)
        assert back["z"].attrs["units"] == "m"
    assert read_recording(tmp_path / "run.nc")["F_z"].attrs["kind"] == "input"


def test_stepped_sine_through_run_test(wheelset):
    desc = TestDescription(excited=["F_z"], outputs=["z"], sampling_rate_hz=100,
                           excitation=SteppedSineExcitation((3.0, 6.0), tolerance=1e-6))
    res = run_test(wheelset, desc)
    assert res.relative_error.values.max() < 1e-5  # see test_steppedsine


# ----------------------------------------------------------------------------- command line
def run(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_random_estimate_identify(tmp_path, capsys):
    run_nc = tmp_path / "run.nc"
    code, out, err = run(["test", "wheelset", "--method", "random", "--excite", "F_z", "F_y",
                          "--measure", "z", "y", "d_primary_L_z", "--rate", 100,
                          "--duration", 120, "--noise", "outputs=2%:1", "--cutoff", 40,
                          "--rms", 1000, 500, "--seed", 2, "--save", run_nc], capsys)
    assert code == 0, err
    assert "recorded 12000 samples at 100 Hz" in out and run_nc.exists()
    png, spectra, stab, est = (tmp_path / n for n in ("frf.png", "spectra.png", "stab.png",
                                                      "est.nc"))
    code, out, err = run(["estimate", run_nc, "--nperseg", 1024, "--model", "wheelset",
                          "--plot", png, "--plot-spectra", spectra, "--plot-stability", stab,
                          "--band", 2, 45, "--max-order", 12, "--save", est], capsys)
    assert code == 0, err
    assert "n_d =" in out and "against the ZOH-discrete FRF of the simulation" in out
    for path in (png, spectra, stab, est):
        assert path.stat().st_size > 1000
    code, out, err = run(["identify", run_nc, "--modes", "--nperseg", 1024, "--band", 2, 45,
                          "--max-order", 16, "--model", "wheelset", "--format", "json"],
                         capsys)
    assert code == 0, err
    import json

    modes = json.loads(out)["modes"]
    bounce = [m for m in modes if m["true_label"] == "wheelset bounce"]
    # 2 % noise, 120 s: the bounce mode (5.84 Hz, ζ 0.06) within 1 % in frequency
    assert bounce and abs(bounce[0]["natural_frequency_hz"] / 5.8387 - 1) < 0.01
    code, out, err = run(["identify", run_nc, "--parameters", "elements.primary_L.c[2]",
                          "--model", "wheelset", "--nperseg", 1024, "--band", 2, 45], capsys)
    assert code == 0, err
    assert "elements.primary_L.c[2]" in out and "ZOH-discrete FRF" in out


def test_cli_stepped_sine(tmp_path, capsys, monkeypatch):
    import xarray as xr
    from matplotlib.figure import Figure

    frf = tmp_path / "ss.nc"
    code, out, err = run(["test", "wheelset", "--method", "stepped-sine", "--excite", "F_z",
                          "--measure", "z", "--rate", 100, "--frequencies", "3:9:13",
                          "--tolerance", 1e-6, "--save", frf], capsys)
    assert code == 0, err
    assert "test duration" in out and "largest relative error" in out
    with xr.open_dataset(frf) as saved:  # the file says which model it was measured on
        assert saved.attrs["model"] == "wheelset"
    titles: list[str] = []
    original = Figure.suptitle

    def record(self, text, *args, **kwargs):
        titles.append(text)
        return original(self, text, *args, **kwargs)

    monkeypatch.setattr(Figure, "suptitle", record)
    code, out, err = run(["estimate", frf, "--plot", tmp_path / "ss.png"], capsys)
    assert code == 0, err
    assert "stepped-sine" in out and (tmp_path / "ss.png").exists()
    assert titles == ["stepped-sine FRF of 'wheelset', 1 channel(s)"]
    code, out, err = run(["identify", frf, "--modes", "--max-order", 8, "--model",
                          "wheelset"], capsys)
    assert code == 0, err
    assert "wheelset bounce" in out


def test_cli_bad_input_exits_2(tmp_path, capsys):
    code, out, err = run(["test", "wheelset", "--method", "random", "--excite", "F_q",
                          "--measure", "z", "--cutoff", 5, "--save", tmp_path / "x.nc"],
                         capsys)
    assert code == 2 and "unknown excited input 'F_q'" in err and "Traceback" not in err
    code, out, err = run(["test", "wheelset", "--method", "random", "--excite", "F_z",
                          "--measure", "z", "--save", tmp_path / "x.nc"], capsys)
    assert code == 2 and "needs --cutoff" in err
    code, out, err = run(["identify", tmp_path / "missing.nc", "--modes"], capsys)
    assert code == 2 and "no such file" in err
    code, out, err = run(["test", "wheelset", "--method", "stepped-sine", "--excite", "F_z",
                          "--measure", "z", "--frequencies", "a,b", "--save",
                          tmp_path / "x.nc"], capsys)
    assert code == 2 and "--frequencies 'a,b'" in err


def test_undamped_stepped_sine_exits_1(tmp_path, capsys):
    # AnalysisError (no steady state) is exit status 1, with one message
    path = tmp_path / "m.yaml"
    path.write_text(YAML.replace("c: [0, 0, 40.0]", "c: [0, 0, 0.0]"))
    code, out, err = run(["test", path, "--method", "stepped-sine", "--frequencies", "2",
                          "--save", tmp_path / "x.nc"], capsys)
    assert code == 1 and "undamped or unstable" in err
