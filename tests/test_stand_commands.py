"""``railrig twist``, ``rotation`` and ``replicate`` on the command line."""

from __future__ import annotations

import json

import numpy as np
import pytest

import railrig
from railrig.cli import main
from railrig.cli.stand_commands import channel_map
from railrig.errors import InputError
from railrig.identification.recordings import read_recording, write_recording
from railrig.stand.replication import running_target
from railrig.stand.twist import twist_test


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_twist_json_matches_the_api(capsys):
    code, out, _ = run(capsys, "twist", "coach", "--twist", "5", "--base", "wheelbase",
                       "--format", "json")
    assert code == 0
    d = json.loads(out)
    ref = twist_test(railrig.load_model("coach"), 5.0, "wheelbase")
    assert d["worst_wheel"] == ref.worst_wheel
    assert d["worst_ratio"] == pytest.approx(ref.worst_ratio, rel=1e-12)  # same computation
    assert d["units"]["torsional_stiffness"] == "N m/rad" and d["limit"] == 0.6


def test_twist_table_sensitivity_and_csv(capsys, tmp_path):
    code, out, _ = run(capsys, "twist", "freight-wagon", "--twist", "3", "--base", "centres",
                       "--sensitivity", "--parameter", "elements.primary_*.k[2]")
    assert code == 0
    assert "worst wheel" in out and "elements.primary_*.k[2]" in out
    target = tmp_path / "w.csv"
    code, _, _ = run(capsys, "twist", "freight-wagon", "--twist", "3", "--base", "9",
                     "--format", "csv", "-o", str(target))
    assert code == 0
    text = target.read_text()
    assert text.startswith("# units:") and text.count("\n") == 6


def test_twist_bad_input_exits_2(capsys):
    code, _, err = run(capsys, "twist", "coach", "--twist", "5", "--base", "2.5")
    assert code == 2 and "matches no pair of axle groups" in err and "Traceback" not in err
    code, _, err = run(capsys, "twist", "coach-hydraulic-stand", "--twist", "5")
    assert code == 2 and "servo-hydraulic" in err


def test_rotation_json_and_plot(capsys, tmp_path):
    png = tmp_path / "loop.png"
    code, out, _ = run(capsys, "rotation", "coach", "--set", "yaw_damper_c=3e5", "--angle",
                       "0.01", "--rate", "0.005", "--loop-frequency", "0.1", "--plot", str(png),
                       "--format", "json")
    assert code == 0
    d = json.loads(out)
    # k_psi = 2 k_x y_s^2 = 3.2e5 N m/rad, c_psi = 2 c y_d^2 = 1.014e6 N m s/rad
    assert d["moment"] == pytest.approx(3.2e5 * 0.01 + 1.014e6 * 0.005, rel=1e-10)
    assert d["units"]["x_factor"] == "1" and d["loop"]["units"]["dissipated_energy"] == "J"
    assert png.read_bytes()[:4] == b"\x89PNG"
    code, _, err = run(capsys, "rotation", "coach", "--angle", "0.01", "--plot", str(png))
    assert code == 2 and "--loop-frequency" in err


def test_replicate_from_recording_file(capsys, tmp_path):
    model = railrig.load_model("freight-wagon-hydraulic-stand", hydraulic=0,
                               exciters_per_axle=1)
    channels = ["a_floor_front_z", "a_floor_rear_z"]
    tgt = running_target(model, 25.0, channels, duration=20.48, fs=100.0)
    rec = tgt.rename({"a_floor_front_z": "acc_front", "a_floor_rear_z": "acc_rear"})
    path = tmp_path / "target.nc"
    write_recording(rec, path)
    mapping = tmp_path / "map.json"
    mapping.write_text(json.dumps({"acc_front": "a_floor_front_z",
                                   "acc_rear": "a_floor_rear_z"}))
    png, save = tmp_path / "rep.png", tmp_path / "out"
    code, out, err = run(capsys, "replicate", "freight-wagon-hydraulic-stand", "--set",
                         "hydraulic=0", "--set", "exciters_per_axle=1", "--target", str(path),
                         "--channels", str(mapping), "--iterations", "3", "--gain", "0.8",
                         "--nperseg", "512", "--frf", "exact", "--plot", str(png), "--save",
                         str(save), "--format", "json")
    assert code == 0, err
    d = json.loads(out)
    errors = [max(it["error"].values()) for it in d["iterations"]]
    assert errors[-1] < errors[0]
    assert "iteration 3:" in err
    assert png.read_bytes()[:4] == b"\x89PNG"
    drive = read_recording(save / "drive.nc")
    assert list(drive.data_vars) == ["rig_z_1", "rig_z_2"]
    assert np.all(np.isfinite(drive["rig_z_1"].values))


def test_channel_map_forms(tmp_path):
    assert channel_map("a,b") == (["a", "b"], None)
    assert channel_map("x=a, y=b") == (["a", "b"], {"x": "a", "y": "b"})
    bad = tmp_path / "m.yaml"
    bad.write_text("- a\n- b\n")
    with pytest.raises(InputError, match="expected a mapping of recorded channel names"):
        channel_map(str(bad))


def test_replicate_bad_input_exits_2(capsys, tmp_path):
    code, _, err = run(capsys, "replicate", "coach-on-stand", "--target", "running",
                       "--channels", "a_floor_front_z")
    assert code == 2 and "--speed" in err
    code, _, err = run(capsys, "replicate", "coach-on-stand", "--target",
                       str(tmp_path / "none.nc"), "--channels", "a_floor_front_z")
    assert code == 2 and "no such file" in err
