"""Test-data formats, channel maps and pre-processing.

References: the format libraries' own writers and readers (asammdf, npTDMS, pyuff,
scipy.io, h5py/mat73) make the files; the real UFF files in tests/data (pyuff project,
MIT licence, see tests/data/README.md) are checked against their raw bytes; railrig's
in-memory estimate of the same simulated recording is the reference for every file path.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import yaml

import railrig
from railrig.errors import InputError
from railrig.identification.formats import RawChannel, read_channels, read_modes
from railrig.identification.preprocess import align, clipped_samples, delay_values
from railrig.identification.recordings import read_recording
from railrig.identification.spectral import estimate
from railrig.stand.randomtest import random_test
from railrig.stand.testing import RandomExcitation, TestDescription

DATA = Path(__file__).parent / "data"
G_N = 9.80665  # standard gravity, m/s^2 (CGPM 1901)


# ----------------------------------------------------------------------------- real files
def test_real_uff58b_microphone_record():
    rec = read_recording(DATA / "Sample_UFF58b_bin.uff")
    assert list(rec.data_vars) == ["Mic 01"]
    mic = rec["Mic 01"]
    assert mic.attrs["units"] == "Pa"
    assert rec.sizes["time"] == 79292
    # the file's abscissa increment is printed as 1.52588e-05 s (6 digits)
    assert rec.attrs["sampling_rate_hz"] == pytest.approx(1 / 1.52588e-05, rel=1e-12)
    # independent read of the binary block: record 11 ASCII lines after the header, then
    # 79 292 little-endian float32 (ord_data_type 2, fp_format 2 = IEEE 754)
    raw = (DATA / "Sample_UFF58b_bin.uff").read_bytes()
    lines = raw.split(b"\n", 13)
    offset = len(b"\n".join(lines[:13])) + 1
    values = np.frombuffer(raw, dtype="<f4", count=79292, offset=offset)
    for k in (0, 1, 1000, 40000, 79291):
        assert mic.values[k] == pytest.approx(float(values[k]), rel=0, abs=0)


def test_real_testlab_export_has_no_time_history():
    with pytest.raises(InputError, match=r"TestLab_161_164_18_15_82.uff: no time-history"):
        read_recording(DATA / "TestLab_161_164_18_15_82.uff")


def test_real_uff55_modes():
    modes = read_modes(DATA / "uff55_translation_rotation.uff")
    # 43 nodes x 6 values (three translations, three rotations)
    assert modes.sizes["channel"] == 43 * 6
    assert modes["frequency"].values[0] == pytest.approx(97.013, abs=5e-4)  # printed digits
    assert modes["channel"].values[0] == "1:+X" and modes["channel"].values[5] == "1:+RZ"
    assert modes["shape"].values[0, 0] == pytest.approx(0.053569, abs=5e-7)
    complex_mode = read_modes(DATA / "uff55_sample_test_record10.uff")
    # record 7 gives λ = −0.1111111 + 41.11111j: f = |λ|/2π, ζ = −Re λ/|λ|
    lam = complex(-0.1111111, 41.11111)
    assert complex_mode["frequency"].values[0] == pytest.approx(abs(lam) / (2 * np.pi),
                                                                rel=1e-12)
    assert complex_mode["damping_ratio"].values[0] == pytest.approx(-lam.real / abs(lam),
                                                                    rel=1e-12)


# ----------------------------------------------------------------------------- synthetic
@pytest.fixture(scope="module")
def wheelset():
    return railrig.load_model("wheelset")


@pytest.fixture(scope="module")
def simulated(wheelset):
    desc = TestDescription(
        excited=["F_z"], outputs=["z", "d_primary_L_z"], sampling_rate_hz=50.0, duration_s=160.0,
        excitation=RandomExcitation(cutoff_hz=15.0, order=4, rms=1e3, seed=7))
    rec = random_test(wheelset, desc)
    rec = rec.drop_vars([n for n in rec.data_vars if n not in ("F_z", "z", "d_primary_L_z")])
    return rec


#: How the synthetic files are written: file name, unit in the file, calibration factor,
#: sign.  The file holds raw = sign · value_in_unit / factor (what a DAQ with that
#: sensitivity and mounting records); the channel map undoes it.
FILE_CHANNELS = {"F_z": ("force_1", "kN", 2.5, 1.0), "z": ("disp_z", "mm", 0.8, -1.0),
                 "d_primary_L_z": ("defl_1", "µm", 1.0, 1.0)}
UNIT_SCALE = {"kN": 1e3, "mm": 1e-3, "µm": 1e-6}


def _raw(rec):
    out = {}
    for name, (file_name, unit, factor, sign) in FILE_CHANNELS.items():
        out[file_name] = (sign * rec[name].values / UNIT_SCALE[unit] / factor, unit)
    return out


def _channel_map(tmp_path, prefix=""):
    doc = {"format": "railrig-channels/1", "channels": [
        {"file": prefix + f, "input" if n == "F_z" else "output": n, "unit": u, "factor": c,
         "sign": s} for n, (f, u, c, s) in FILE_CHANNELS.items()]}
    path = tmp_path / "channels.yaml"
    path.write_text(yaml.safe_dump(doc, allow_unicode=True), encoding="utf-8")
    return path


def _write_mdf(rec, path):
    from asammdf import MDF, Signal

    t = rec["time"].values
    mdf = MDF(version="4.10")
    mdf.append([Signal(v, t, name=n, unit=u) for n, (v, u) in _raw(rec).items()])
    mdf.save(str(path), overwrite=True)
    mdf.close()


def _write_tdms(rec, path):
    from nptdms import ChannelObject, TdmsWriter

    dt = float(rec["time"].values[1] - rec["time"].values[0])
    with TdmsWriter(str(path)) as writer:
        writer.write_segment([
            ChannelObject("rig", n, v, properties={"wf_increment": dt, "wf_start_offset": 0.0,
                                                   "unit_string": u})
            for n, (v, u) in _raw(rec).items()])


def _write_uff(rec, path):
    import pyuff

    t = rec["time"].values
    # a units dataset first, as modal-test software writes (SI, scale factors 1)
    sets = [pyuff.prepare_164(units_code=1, units_description="SI", temp_mode=2, length=1.0,
                              force=1.0, temp=1.0, temp_offset=273.15, return_full_dict=True)]
    for n, (v, u) in _raw(rec).items():
        sets.append(pyuff.prepare_58(
            binary=1, byte_ordering=1, fp_format=2, id1=n, id2="NONE", id3="NONE",
            id4="NONE", id5="NONE", func_type=1, ver_num=0, load_case_id=0, rsp_ent_name=n,
            rsp_node=1, rsp_dir=3, ref_ent_name="NONE", ref_node=0, ref_dir=0,
            ord_data_type=4, num_pts=t.size, abscissa_spacing=1, abscissa_min=0.0,
            abscissa_inc=0.02, z_axis_value=0.0, abscissa_spec_data_type=17,
            abscissa_len_unit_exp=0, abscissa_force_unit_exp=0, abscissa_temp_unit_exp=0,
            abscissa_axis_units_lab="s", ordinate_spec_data_type=0, ordinate_len_unit_exp=0,
            ordinate_force_unit_exp=0, ordinate_temp_unit_exp=0, ordinate_axis_units_lab=u,
            orddenom_spec_data_type=0, orddenom_len_unit_exp=0, orddenom_force_unit_exp=0,
            orddenom_temp_unit_exp=0, orddenom_axis_units_lab="NONE", z_axis_spec_data_type=0,
            z_axis_len_unit_exp=0, z_axis_force_unit_exp=0, z_axis_temp_unit_exp=0,
            z_axis_axis_units_lab="NONE", data=v, x=t, return_full_dict=True))
    pyuff.UFF(str(path)).write_sets(sets, mode="overwrite")


def _write_mat5(rec, path):
    import scipy.io

    raw = _raw(rec)
    variables = {n: v for n, (v, _) in raw.items()}
    variables["time"] = rec["time"].values
    variables["units"] = {n: u for n, (_, u) in raw.items()}
    scipy.io.savemat(str(path), variables)


def _write_mat73(rec, path):
    import h5py

    # a v7.3 MAT-file is HDF5 with a 512-byte user block holding the MATLAB header
    header = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Thu Jan  1 00:00:00 2026 "
    with h5py.File(str(path), "w", userblock_size=512) as fh:
        fh.create_dataset("time", data=rec["time"].values[None, :])
        for n, (v, _) in _raw(rec).items():
            fh.create_dataset(n, data=v[None, :])
            fh[n].attrs["MATLAB_class"] = np.bytes_("double")
        fh["time"].attrs["MATLAB_class"] = np.bytes_("double")
    with open(path, "r+b") as fh:
        fh.write(header.ljust(128, b" "))
    return {n: u for n, (_, u) in _raw(rec).items()}


WRITERS = {"mf4": _write_mdf, "tdms": _write_tdms, "uff": _write_uff, "mat": _write_mat5}


@pytest.mark.parametrize("suffix", sorted(WRITERS))
def test_file_round_trip_recovers_in_memory_estimate(suffix, simulated, wheelset, tmp_path):
    path = tmp_path / f"run.{suffix}"
    WRITERS[suffix](simulated, path)
    prefix = "rig/" if suffix == "tdms" else ""
    rec = read_recording(path, _channel_map(tmp_path, prefix), model=wheelset)
    assert set(rec.data_vars) == {"F_z", "z", "d_primary_L_z"}
    assert rec["F_z"].attrs["kind"] == "input" and rec["z"].attrs["kind"] == "output"
    assert rec["z"].attrs["units"] == "m" and rec["F_z"].attrs["units"] == "N"
    assert rec.attrs["sampling_rate_hz"] == pytest.approx(50.0, rel=1e-12)
    # unit scale, calibration factor and sign undone: the samples are back to rounding
    # (three float64 multiplications each way, a few ulps)
    for name in ("F_z", "z", "d_primary_L_z"):
        ref = simulated[name].values
        np.testing.assert_allclose(rec[name].values, ref, rtol=1e-13,
                                   atol=1e-13 * np.abs(ref).max())
    mem = estimate(simulated, ["F_z"], ["z", "d_primary_L_z"], nperseg=1024)
    back = estimate(rec, ["F_z"], ["z", "d_primary_L_z"], nperseg=1024)
    # in the band the drive excites (its auto-spectrum above 1e-6 of its peak; beyond it
    # H1 divides rounding noise by rounding noise) the estimates are smooth functions of the
    # samples: the same rounding level, 1e-9 leaves four orders of margin
    G = mem["autospectrum"].sel(channel="F_z").values
    ok = np.broadcast_to(G > 1e-6 * G.max(), mem["H1"].shape)
    np.testing.assert_allclose(back["H1"].values[ok], mem["H1"].values[ok], rtol=1e-9)
    np.testing.assert_allclose(back["ordinary_coherence"].values[ok],
                               mem["ordinary_coherence"].values[ok], rtol=1e-9)


def test_mat73_round_trip(simulated, tmp_path):
    pytest.importorskip("mat73")
    path = tmp_path / "run.mat"
    _write_mat73(simulated, path)
    # v7.3 stores no units here: the channel map gives them
    rec = read_recording(path, _channel_map(tmp_path))
    np.testing.assert_allclose(rec["z"].values, simulated["z"].values, rtol=1e-13,
                               atol=1e-13 * np.abs(simulated["z"].values).max())


def test_writers_round_trip_through_readers(simulated, tmp_path):
    from railrig.identification.formats import write_recording_as

    for suffix in ("uff", "mf4", "mat"):
        path = tmp_path / f"out.{suffix}"
        write_recording_as(simulated, path)
        back = read_recording(path)
        for name in ("F_z", "z", "d_primary_L_z"):
            # float64 end to end (UFF 58b double precision, MDF 4 float64, MAT double)
            np.testing.assert_array_equal(back[name].values, simulated[name].values)
            assert back[name].attrs["units"] == simulated[name].attrs["units"]


# ----------------------------------------------------------------------------- channel maps
def _acc_model():
    doc = {"format": "railrig/1", "name": "mass",
           "bodies": [{"name": "m", "mass": 10.0, "inertia": [1, 1, 1],
                       "position": [0, 0, 0], "dofs": ["z"]}],
           "elements": [{"name": "k", "body_i": "ground", "point_i": [0, 0, 0],
                         "body_j": "m", "axis": [0, 0, 1], "k": 1e4, "c": 10.0}],
           "inputs": [{"name": "F", "type": "force", "body": "m", "point": [0, 0, 0],
                       "direction": [0, 0, 1]}],
           "outputs": [{"name": "acc", "type": "acceleration", "body": "m",
                        "point": [0, 0, 0], "direction": [0, 0, 1]},
                       {"name": "disp", "type": "displacement", "body": "m",
                        "point": [0, 0, 0], "direction": [0, 0, 1]}]}
    return railrig.model_from_dict(doc)


def _csv(tmp_path, header="time [s],a1 [g],f1 [kN]"):
    t = np.arange(64) / 64.0
    path = tmp_path / "acc.csv"
    rows = "\n".join(f"{a},{np.sin(a)},{np.cos(a)}" for a in t)
    path.write_text(header + "\n" + rows + "\n")
    return path


def test_g_converts_to_m_per_s2_by_body_point_direction(tmp_path):
    path = _csv(tmp_path)
    cmap = {"format": "railrig-channels/1", "channels": [
        {"file": "a1", "body": "m", "point": [0, 0, 0], "direction": "z",
         "type": "acceleration"}]}
    from railrig.identification.channelmap import channel_map_from_dict

    rec = read_recording(path, channel_map_from_dict(cmap), model=_acc_model())
    assert list(rec.data_vars) == ["acc"]
    t = rec["time"].values
    np.testing.assert_allclose(rec["acc"].values, G_N * np.sin(t), rtol=1e-15)
    assert rec["acc"].attrs["units"] == "m/s^2"


def test_dimension_mismatch_names_both_sides(tmp_path):
    from railrig.identification.channelmap import channel_map_from_dict

    cmap = channel_map_from_dict({"format": "railrig-channels/1", "channels": [
        {"file": "a1", "output": "disp"}]}, "map.yaml")
    with pytest.raises(InputError, match=r"acc.csv: map.yaml channels\[0\]: file channel 'a1' "
                       r"is in "
                       r"'g' .*\[length\] / \[time\] \*\* 2.* model channel 'disp' is in "
                       r"'m' \(\[length\]\)"):
        read_recording(_csv(tmp_path), cmap, model=_acc_model())


def test_channel_map_problems_all_at_once(tmp_path):
    from railrig.identification.channelmap import channel_map_from_dict

    bad = {"format": "railrig-channels/1", "channels": [
        {"file": "a1", "unit": "blarg/s", "sign": 2},
        {"output": "acc", "gain": 3}]}
    with pytest.raises(InputError) as info:
        channel_map_from_dict(bad, "map.yaml")
    text = str(info.value)
    assert "channels[0].unit: unknown unit 'blarg/s'" in text
    assert "channels[0].sign: must be +1 or -1" in text
    assert "channels[1].gain: unknown field" in text
    assert "channels[1].file: missing" in text


def test_unknown_file_channel_and_model_output(tmp_path):
    from railrig.identification.channelmap import channel_map_from_dict

    cmap = channel_map_from_dict({"format": "railrig-channels/1", "channels": [
        {"file": "a9", "output": "acc"}]})
    with pytest.raises(InputError, match=r"no channel 'a9' in the file; it has 'a1', 'f1'"):
        read_recording(_csv(tmp_path), cmap)
    cmap = channel_map_from_dict({"format": "railrig-channels/1", "channels": [
        {"file": "a1", "output": "accel"}]})
    with pytest.raises(InputError, match=r"unknown model output 'accel'; expected one of "
                       r"'acc', 'disp'"):
        read_recording(_csv(tmp_path), cmap, model=_acc_model())


# ----------------------------------------------------------------------------- pre-processing
def test_align_different_rates_and_start_times():
    """A 3 Hz sine sampled at 200 Hz from 0 s and at 100 Hz from 0.0037 s: aligned on the
    200 Hz grid from 0.0037 s, both equal the sine at the grid times."""
    f = 3.0

    def channel(name, rate, start, n):
        t = start + np.arange(n) / rate
        return RawChannel(name, np.sin(2 * np.pi * f * t), rate, start, "m")

    rec = align([channel("fast", 200.0, 0.0, 4000), channel("slow", 100.0, 0.0037, 2000)])
    t = rec["time"].values
    assert t[0] == pytest.approx(0.0037, abs=1e-15)
    assert rec.attrs["sampling_rate_hz"] == pytest.approx(200.0, rel=1e-12)
    inner = slice(200, -200)  # away from the ends, where the FIR filter and the even
    # extension see the record's edges
    ref = np.sin(2 * np.pi * f * t)
    # measured: 9e-4 on the resampled channel (the passband ripple of resample_poly's Kaiser
    # FIR, beta = 5) and 1.4e-7 on the delayed one (the even extension's kink at the ends
    # decays into the inner part); 1e-2 and 2e-6 are ten times those
    np.testing.assert_allclose(rec["slow"].values[inner], ref[inner], atol=1e-2)
    np.testing.assert_allclose(rec["fast"].values[inner], ref[inner], atol=2e-6)
    assert "resample 'slow' 100 -> 200 Hz" in rec.attrs["preprocessing"]


def test_fractional_delay_of_a_sine():
    n, shift = 1024, 0.37
    k = np.arange(n)
    x = np.sin(2 * np.pi * 0.01 * k)
    y = delay_values(x, shift)
    inner = slice(100, -100)
    # band-limited interpolation; the even extension has a kink, not a jump, at the ends,
    # whose error decays inwards: measured 4.6e-7 beyond 100 samples, 1e-5 is 20 times that
    np.testing.assert_allclose(y[inner], np.sin(2 * np.pi * 0.01 * (k - shift))[inner],
                               atol=1e-5)


def test_nan_dropouts_error_or_fill(tmp_path):
    t = np.arange(100) / 100.0
    x = np.sin(t)
    x[40:43] = np.nan
    import scipy.io

    path = tmp_path / "gap.mat"
    scipy.io.savemat(str(path), {"time": t, "acc": x})
    with pytest.raises(InputError, match=r"gap.mat: channel 'acc': 3 sample\(s\) are NaN .* "
                       r"first at sample 40; choose a fill policy"):
        read_recording(path)
    rec = read_recording(path, fill="linear")
    assert np.all(np.isfinite(rec["acc"].values))
    # linear interpolation between samples 39 and 43 of a smooth sine: error < h²/8 max|x''|
    np.testing.assert_allclose(rec["acc"].values[40:43], np.sin(t[40:43]), atol=2e-4)
    assert "fill 3 NaN sample(s) of 'acc' (linear)" in rec.attrs["preprocessing"]


def test_clipping_detected():
    x = np.sin(np.linspace(0, 20, 2000))
    assert clipped_samples(x) == 0
    assert clipped_samples(np.clip(x, -0.9, 0.9)) > 100


def test_bad_files_name_file_and_what(tmp_path):
    path = tmp_path / "broken.mf4"
    path.write_bytes(b"MDF     4.10    garbage")
    with pytest.raises(InputError, match=r"broken.mf4: cannot be read as ASAM MDF"):
        read_channels(path)
    path = tmp_path / "broken.uff"
    path.write_text("    -1\n    58\nnot a dataset\n    -1\n")
    with pytest.raises(InputError, match=r"broken.uff: dataset 1 \(type 58\): cannot be read"):
        read_recording(path)


def test_netcdf_and_csv_still_select_by_name(simulated, tmp_path):
    path = tmp_path / "run.nc"
    railrig.write_recording(simulated, path)
    back = railrig.read_recording(path, ["z"])
    assert list(back.data_vars) == ["z"]
    xr.testing.assert_identical(back["z"], simulated["z"])


def test_mdf_groups_at_two_rates_with_a_time_shift(tmp_path):
    """Two MDF channel groups, 200 Hz and 100 Hz; the slow sensor's chain lags by 13.7 ms.
    Read through a map with that time_shift, both are the same signal on the 200 Hz grid."""
    from asammdf import MDF, Signal

    def x(t):
        return np.sin(2 * np.pi * 1.3 * t) + 0.5 * np.cos(2 * np.pi * 2.9 * t)

    lag = 0.0137
    t_fast = np.arange(4000) / 200.0
    t_slow = np.arange(2000) / 100.0
    mdf = MDF(version="4.10")
    mdf.append([Signal(x(t_fast), t_fast, name="acc_fast", unit="m/s^2")])
    mdf.append([Signal(x(t_slow - lag) / G_N, t_slow, name="acc_slow", unit="g")])
    path = tmp_path / "two_rates.mf4"
    mdf.save(str(path), overwrite=True)
    mdf.close()
    from railrig.identification.channelmap import channel_map_from_dict

    cmap = channel_map_from_dict({"format": "railrig-channels/1", "channels": [
        {"file": "acc_fast", "name": "a"}, {"file": "acc_slow", "name": "b",
                                            "time_shift": lag}]})
    rec = read_recording(path, cmap)
    assert rec.attrs["sampling_rate_hz"] == pytest.approx(200.0, rel=1e-12)
    assert rec["b"].attrs["units"] == "m/s^2"
    assert rec["b"].attrs["file_rate_hz"] == pytest.approx(100.0, rel=1e-12)
    t = rec["time"].values
    inner = slice(200, -200)
    ref = x(t)
    # measured 7.7e-4 (resample_poly's passband ripple on the 100 Hz channel, then the
    # fractional shift) and 0 on the 200 Hz one (samples taken as they are); 1e-2 and 1e-12
    np.testing.assert_allclose(rec["b"].values[inner], ref[inner], atol=1e-2)
    np.testing.assert_allclose(rec["a"].values[inner], ref[inner], atol=1e-12)
    steps = rec.attrs["preprocessing"]
    assert "resample 'b' 100 -> 200 Hz" in steps
    assert "advance 'b' by 0.0137 s onto the common grid (2 samples" in steps
