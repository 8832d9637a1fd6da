"""Summaries say what is true: rigid-body modes at 0 Hz, models without inputs, aliased inputs
and their rate, structure labels of flexible bodies, stable pair names, small damping
ratios."""

from __future__ import annotations

import csv
import io
import json
import warnings

import numpy as np
import pytest
import yaml

import railrig
from railrig.analysis.modal import format_damping_ratio
from railrig.analysis.signals import Sine
from railrig.analysis.timeresp import simulate
from railrig.cli import main
from railrig.errors import RailrigWarning

MASS = 10.0

FREE_MASS = {
    "format": "railrig/1", "name": "free-mass",
    "bodies": [{"name": "mass", "mass": MASS, "inertia": [1, 1, 1], "position": [0, 0, 0],
                "dofs": ["z"]}],
    "inputs": [{"name": "F", "type": "force", "body": "mass", "point": [0, 0, 0],
                "direction": [0, 0, 1]}],
    "outputs": [{"name": "z", "type": "displacement", "body": "mass", "point": [0, 0, 0],
                 "direction": [0, 0, 1]},
                {"name": "a", "type": "acceleration", "body": "mass", "point": [0, 0, 0],
                 "direction": [0, 0, 1]}],
}


def _file(tmp_path, doc, name):
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc))
    return str(path)


def test_frf_at_zero_hz_of_a_free_mass_is_refused(tmp_path, capsys):
    path = _file(tmp_path, FREE_MASS, "free")
    assert main(["frf", path, "--frequency", "0:2:3"]) == 2
    err = capsys.readouterr().err
    assert "rigid-body modes" in err and "0 Hz" in err and err.count("\n") == 1
    assert main(["frf", path, "--frequency", "0.5:2:4", "--format", "json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    w = 2 * np.pi * np.array(doc["frequency_hz"])
    H = np.array(doc["real"]) + 1j * np.array(doc["imag"])
    # free mass: z/F = −1/(m ω²), a/F = 1/m; the Jordan pair is split off and solved
    # directly, so a few ulp of the 2×2 solve; 1e-12 leaves a margin of 1e3
    np.testing.assert_allclose(H[0, 0], -1 / (MASS * w**2), rtol=1e-12)
    np.testing.assert_allclose(H[1, 0], np.full(w.size, 1 / MASS), rtol=1e-12)
    assert main(["psd", path, "--spectrum", "white:level=1", "--frequency", "0:10:11"]) == 2
    assert "rigid-body modes" in capsys.readouterr().err


def test_frf_without_inputs_has_nothing_to_compute(tmp_path, capsys):
    doc = {k: v for k, v in FREE_MASS.items() if k != "inputs"}
    doc["elements"] = [{"name": "spring", "body_i": "ground", "point_i": [0, 0, 0],
                        "body_j": "mass", "axis": [0, 0, 1], "k": 1000.0}]
    assert main(["frf", _file(tmp_path, doc, "noin"), "--frequency", "1:2:2"]) == 2
    err = capsys.readouterr().err
    assert "has no inputs" in err and "no frequency response to compute" in err


@pytest.mark.parametrize("argv", [
    ["frf", "{path}", "--frequency", "0.5:5:6"],
    ["psd", "{path}", "--spectrum", "white:level=1", "--frequency", "0.1:10:50"],
    ["simulate", "{path}", "--input", "F=step", "--duration", "1", "--dt", "0.01"],
])
def test_free_rigid_body_mode_gives_no_overflow_warning(tmp_path, capsys, argv):
    path = _file(tmp_path, FREE_MASS, "free")
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # an overflow would raise here
        assert main([a.format(path=path) for a in argv]) == 0
    assert "overflow" not in capsys.readouterr().err


def test_undersampled_sine_warns_and_its_rate_follows_the_samples(tmp_path, capsys):
    m, k, c = 100.0, 4.0e4, 200.0
    doc = {"format": "railrig/1", "name": "base",
           "bodies": [{"name": "mass", "mass": m, "inertia": [1, 1, 1], "position": [0, 0, 0],
                       "dofs": ["z"]}],
           "elements": [{"name": "spring", "body_i": "x", "point_i": [0, 0, 0],
                         "body_j": "mass", "axis": [0, 0, 1], "k": k, "c": c}],
           "inputs": [{"name": "x", "type": "displacement", "direction": [0, 0, 1]}],
           "outputs": [{"name": "z", "type": "displacement", "body": "mass",
                        "point": [0, 0, 0], "direction": [0, 0, 1]},
                       {"name": "a", "type": "acceleration", "body": "mass",
                        "point": [0, 0, 0], "direction": [0, 0, 1]}]}
    path = _file(tmp_path, doc, "base")
    with warnings.catch_warnings():
        warnings.simplefilter("always", RailrigWarning)  # the CLI prints it on stderr
        assert main(["simulate", path, "--input", "x=sine:f=5", "--duration", "5", "--dt",
                     "0.5"]) == 0
    out = capsys.readouterr()
    assert "above the Nyquist frequency 1 Hz" in out.err
    rows = list(csv.DictReader(io.StringIO(out.out)))
    a = np.array([float(r["a"]) for r in rows])
    # sin(5π k) = 0 at every sample up to rounding (~1e-15): the simulated input is zero, so
    # the acceleration must be too; the analytic rate gave c/m · 2π·5 = 63 m/s² here
    assert np.max(np.abs(a)) < 1e-9
    # well sampled: no warning, and the D1 term still uses the analytic rate
    with warnings.catch_warnings():
        warnings.simplefilter("error", RailrigWarning)
        res = simulate(railrig.load_model(path), np.arange(0, 0.01, 1e-4), {"x": Sine(5.0)})
    a0 = float(res.data["a"].values[0])
    assert a0 == pytest.approx(c / m * 2 * np.pi * 5.0, rel=1e-12)  # a(0) = c/m · x'(0)


def test_flexible_carbody_longitudinal_mode_is_labelled_by_structure():
    res = railrig.modal_analysis(railrig.load_model("coach", flexible_carbody=True))
    mode = min(res.modes, key=lambda m: abs(m.natural_frequency_hz - 1.27))
    assert abs(mode.natural_frequency_hz - 1.27) < 0.01
    assert mode.label == "carbody longitudinal"
    # segments never appear as bodies in a label
    assert not any("carbody_" in m.label for m in res.modes)


def test_symmetric_pairs_are_named_in_number_order():
    for name in ("coach", "coach-on-stand"):
        res = railrig.modal_analysis(railrig.load_model(name))
        pairs = [m.label for m in res.modes if m.label.startswith(("bogie_", "wheelset_"))
                 and ", " in m.label]
        assert pairs, name
        for label in pairs:
            assert not label.startswith(("bogie_2, bogie_1", "wheelset_2, wheelset_1")), label


@pytest.mark.parametrize("zeta, percent, text", [
    (4.6e-5, True, "0.0046 %"), (0.1569, False, "0.157"), (-1e-17, False, "0"),
    (0.0, True, "0 %"), (-0.02, True, "-2 %"), (0.00733, False, "0.00733")])
def test_damping_ratio_text(zeta, percent, text):
    assert format_damping_ratio(zeta, percent=percent) == text


def test_undamped_mode_table_has_no_negative_zero(capsys):
    assert main(["modal", "wheelset"]) == 0  # undamped wheelset: ζ = 0 up to rounding
    out = capsys.readouterr().out
    assert "-0.0000" not in out and "-0 " not in out


def test_stochastic_peak_is_attributed_by_contribution_to_the_psd():
    from railrig.report import build_report
    from railrig.report.sections.stochastic import mode_contributions
    from railrig.vehicle.track import track_psd_temporal

    model = railrig.load_model("coach-on-stand")
    rep = build_report(model, analyses=["stochastic"], speed=44.4)
    d = rep.section("stochastic").data
    row = next(r for r in d["rows"] if r["output"] == "a_floor_front_z")
    f = row["peak_hz"]
    spectra = {dr["direction"]: float(track_psd_temporal(np.array([f]), 44.4, 5,
                                                         dr["direction"])[0])
               for dr in d["drives"]}
    shares = mode_contributions(rep.context, d["drives"], "a_floor_front_z", f, spectra)
    # the coach on the stand has no real eigenvalues and its rigid-body pair is longitudinal
    # (unseen by a vertical floor acceleration), and an acceleration output has no direct
    # term here, so the oscillatory modes' shares make the whole PSD; 1e-6 allows for the
    # rounding of the residue expansion (eigenvector conditioning ~1e3, measured sum 1 ± 1e-9)
    assert sum(shares.values()) == pytest.approx(1.0, abs=1e-6)
    best = max(shares, key=shares.get)
    assert row["mode"].startswith(f"{best}: ") and "carbody pitch" in row["mode"]
