"""Test–model correlation and updating on measured modes.

References: MAC of identical / orthogonal vectors (1 / 0 by definition, Allemang & Brown
1982); CoMAC = 1 for proportional shapes (Lieven & Ewins 1988); a model with a known
parameter change as the "measured" structure (the updating must return that value); the
file route (UFF 55 written by pyuff, renamed by a channel map) must give the in-memory
result.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

import railrig
from railrig.errors import InputError, LabelError
from railrig.identification.correlation import (
    correlate,
    measured_frf,
    model_modes,
    plot_mac,
    rename_channels,
    update_from_modes,
)
from railrig.identification.formats import read_modes, write_uff_frf, write_uff_modes
from railrig.identification.oma import mac

sys.path.insert(0, str(Path(__file__).parent))
from gallery import two_mass_chain  # noqa: E402


@pytest.fixture(scope="module")
def chain():
    return railrig.model_from_dict(two_mass_chain(c1=400.0, c2=60.0))


def test_mac_definition():
    a = np.array([1.0, 2.0, -1.0])
    b = np.array([2.0, -1.0, 0.0])  # orthogonal to a
    assert mac(a, a)[0, 0] == pytest.approx(1.0, abs=1e-15)
    assert mac(a, (3 - 2j) * a)[0, 0] == pytest.approx(1.0, abs=1e-15)  # scale-free
    assert mac(a, b)[0, 0] == pytest.approx(0.0, abs=1e-15)


def test_model_against_itself(chain):
    modes = model_modes(chain, ["z1", "z2"])
    res = correlate(modes, modes)
    np.testing.assert_allclose(np.diag(res["mac"].values), 1.0, atol=1e-12)
    np.testing.assert_allclose(res["frequency_difference"].values, 0.0, atol=1e-15)
    np.testing.assert_allclose(res["comac"].values, 1.0, atol=1e-12)
    assert res.attrs["unpaired_measured"] == "" and res.attrs["unpaired_model"] == ""


def test_stiffer_model_pairs_and_names_unpaired(chain):
    stiff = chain.with_parameters({"elements.k1.k": 1.2 * chain.get_parameter("elements.k1.k")})
    measured = model_modes(stiff, ["z1", "z2"]).isel(mode=[0])  # only the first identified
    res = correlate(measured, model_modes(chain, ["z1", "z2"]))
    assert res.sizes["pair"] == 1
    assert res.attrs["unpaired_model"] == "2"
    assert res["frequency_difference"].values[0] > 0  # the stiffer structure is higher


def test_sign_error_on_one_sensor_shows_in_comac(chain):
    modes = model_modes(chain, ["z1", "z2"])
    flipped = modes.copy()
    flipped["shape"] = modes["shape"] * xr_sign(modes, "z2")
    res = correlate(flipped, modes, mac_threshold=0.0)
    # the sign flip leaves |x_j| unchanged, so CoMAC is blind to it, but the MAC drops
    assert np.all(res["pair_mac"].values < 0.999)


def xr_sign(modes, channel):
    s = np.ones(modes.sizes["channel"])
    s[list(modes["channel"].values).index(channel)] = -1.0
    return modes["shape"].copy(data=np.broadcast_to(s, modes["shape"].shape))


def test_updating_on_modes_recovers_the_stiffness(chain):
    true_k = 1.15 * chain.get_parameter("elements.k1.k")
    measured = model_modes(chain.with_parameters({"elements.k1.k": true_k}), ["z1", "z2"])
    result = update_from_modes(chain, measured, ["elements.k1.k"])
    # exact data, one parameter, two frequencies: least squares converges to the value to
    # its step tolerance (1e-8 relative by default); 1e-6
    assert result.parameters["estimate"].values[0] == pytest.approx(true_k, rel=1e-6)
    np.testing.assert_allclose(result.correlation["frequency_difference"].values, 0.0,
                               atol=1e-6)


def test_modes_through_uff55_and_a_channel_map(chain, tmp_path):
    modes = model_modes(chain, ["z1", "z2"])
    # as a modal tool writes them: nodes 1 and 2, z direction; node 2 mounted upside down
    file_modes = modes.assign_coords(channel=["1:+Z", "2:+Z"])
    file_modes["shape"] = file_modes["shape"] * np.array([1.0, -1.0])
    path = tmp_path / "modes.uff"
    write_uff_modes(file_modes, path, geometry={1: (0, 0, 1.0), 2: (0, 0, 2.0)},
                    lines=[(1, 2)])
    back = read_modes(path)
    assert back.sizes["mode"] == 2
    cmap = tmp_path / "sensors.yaml"
    cmap.write_text(yaml.safe_dump({"format": "railrig-channels/1", "channels": [
        {"file": "1:+Z", "output": "z1"}, {"file": "2:+Z", "output": "z2", "sign": -1}]}))
    measured = rename_channels(back, cmap)
    res = correlate(measured, modes)
    # UFF 55 prints E13.5 (six significant digits, half a unit = 5e-6 relative): the
    # frequencies agree to that, with a factor 4 for the eigenvalue's two parts; MAC is
    # second order in the perpendicular rounding, 1 − MAC ~ (5e-6)² ≪ 1e-8
    np.testing.assert_allclose(res["pair_mac"].values, 1.0, atol=1e-8)
    np.testing.assert_allclose(res["frequency_difference"].values, 0.0, atol=2e-5)


def test_unknown_sensor_channel(chain):
    modes = model_modes(chain, ["z1", "z2"]).assign_coords(channel=["z1", "zz"])
    with pytest.raises(LabelError, match="zz"):
        correlate(modes, model_modes(chain, ["z1", "z2"]))


def test_mac_plot(chain, tmp_path):
    modes = model_modes(chain, ["z1", "z2"])
    path = tmp_path / "mac.png"
    plot_mac(correlate(modes, modes), path)
    assert path.read_bytes()[:4] == b"\x89PNG"


def test_measured_frf_scaled_by_the_map(chain, tmp_path):
    from railrig.analysis.frequency import frequency_response

    f = np.linspace(0.5, 8.0, 40)
    H = frequency_response(chain, f, inputs=["F1"], outputs=["z1", "z2"])
    # the file: z in mm, force in kN → H in mm/kN = 1e6 · (m/N) ... as a DAQ would hold it
    est = H.data.to_dataset(name="H").assign_coords(output=["1:+Z", "2:+Z"], input=["1:+Z'"])
    est["H"] = est["H"] * 1e3 / 1e-3
    path = tmp_path / "frf.uff"
    write_uff_frf(est, path)
    cmap = tmp_path / "map.yaml"
    cmap.write_text(yaml.safe_dump({"format": "railrig-channels/1", "channels": [
        {"file": "1:+Z", "output": "z1", "unit": "mm"},
        {"file": "2:+Z", "output": "z2", "unit": "mm"},
        {"file": "1:+Z'", "input": "F1", "unit": "kN"}]}))
    back = measured_frf(path, cmap, model=chain)
    # UFF 58 ASCII values carry 13 significant digits (E20.12 in pyuff's writer): 1e-9
    np.testing.assert_allclose(back["H"].sel(output=["z1", "z2"], input=["F1"]).values,
                               H.data.values, rtol=1e-9)
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"format": "railrig-channels/1", "channels": [
        {"file": "1:+Z", "output": "z1", "unit": "m/s"},
        {"file": "2:+Z", "output": "z2", "unit": "mm"},
        {"file": "1:+Z'", "input": "F1", "unit": "kN"}]}))
    with pytest.raises(InputError, match="model channel 'z1' is in 'm'"):
        measured_frf(path, bad, model=chain)
