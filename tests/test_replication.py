"""Drive-signal iteration: exactness, convergence, unreachable residual, limits.

References written here:
- targets built as the response of the rig to a known band-limited periodic drive, through
  the exact discrete (ZOH) FRF, so that they are reachable by construction;
- the reachable range of two channels measuring the same coordinate is the direction
  (w₁, w₂) in the weighted channel space (w = 1/target RMS): the residual is the projection
  onto its orthogonal complement, computed here with numpy;
- the noise floor of a measured error is σ_noise / RMS(target).
"""

from __future__ import annotations

import numpy as np
import pytest

import railrig
from railrig.errors import InputError, LabelError
from railrig.identification.recording_layout import recording_from_arrays
from railrig.model.modelfile import model_from_dict
from railrig.stand.randomtest import discrete_frequency_response
from railrig.stand.replication import (
    ActuatorLimits,
    apply_inverse,
    exact_frf,
    inverse_frf,
    octave_bands,
    replicate,
    running_target,
    target_from_recording,
)


def _wagon(per_axle=1):
    return railrig.load_model("freight-wagon-hydraulic-stand", hydraulic=0,
                              exciters_per_axle=per_axle)


def _periodic_target(model, drives, channels, fs, n, band, rng):
    """Response (periodic steady state) to a random drive with content only in ``band``."""
    f = np.fft.rfftfreq(n, 1.0 / fs)
    U = np.zeros((f.size, len(drives)), dtype=complex)
    inside = (f >= band[0]) & (f <= band[1])
    U[inside] = (rng.standard_normal((inside.sum(), len(drives)))
                 + 1j * rng.standard_normal((inside.sum(), len(drives)))) * 1e-3 * n
    u = np.fft.irfft(U, n=n, axis=0)
    U *= 1e-3 / np.sqrt(np.mean(u**2))  # drive RMS 1 mm, the level of the identification test
    Hd = discrete_frequency_response(model, 1.0 / fs, f, inputs=drives, outputs=channels)
    Y = np.fft.irfft(np.einsum("oif,fi->fo", np.nan_to_num(Hd.values), U), n=n, axis=0)
    time = np.arange(n) / fs
    rec = recording_from_arrays(time, {c: Y[:, k] for k, c in enumerate(channels)},
                                {c: "m/s^2" for c in channels})
    return target_from_recording(rec, remove_mean=False)


@pytest.mark.parametrize("per_axle,channels", [
    (1, ["a_floor_front_z", "a_floor_rear_z"]),                      # square
    (0, ["a_floor_front_z", "a_floor_rear_z"]),                      # 4 drives: minimum norm
    (1, ["a_floor_front_z", "a_floor_mid_z", "a_floor_rear_z"]),     # 3 channels: least squares
])
def test_exact_frf_one_iteration_reproduces_reachable_target(per_axle, channels):
    model = _wagon(per_axle)
    drives = [i.name for i in model.inputs if i.name.startswith("rig_z")]
    fs, n, band = 100.0, 1024, (1.0, 20.0)
    target = _periodic_target(model, drives, channels, fs, n, band, np.random.default_rng(3))
    H = exact_frf(model, drives, channels, fs=fs, n=n)
    res = replicate(model, target, drives=drives, iterations=0, frf=H, method="tsvd",
                    regularisation=1e-12, band=band, mode="periodic")
    # exact inverse of an exact FRF on the same rig: rounding only, amplified by cond(H) per
    # frequency (≤ ~1e4 here) over ~1e-16: 1e-9 keeps a wide margin
    assert float(res.history["error"].max()) < 1e-9
    assert float(res.unreachable.max()) < 1e-9
    assert float(res.least_squares_residual.max()) < 1e-9
    assert not [w for w in res.warnings if "outside" in w]


def test_identified_noisy_frf_on_perturbed_rig_converges_to_noise_floor():
    model = _wagon(1)
    drives = ["rig_z_1", "rig_z_2"]
    channels = ["a_floor_front_z", "a_floor_rear_z"]
    true_rig = model.with_parameters({
        "elements.primary_1L.k[2]": 1.05 * model.get_parameter("elements.primary_1L.k[2]"),
        "elements.primary_2R.k[2]": 0.95 * model.get_parameter("elements.primary_2R.k[2]"),
        "bodies.carbody.mass": 1.03 * model.get_parameter("bodies.carbody.mass")})
    fs, n, band = 100.0, 2048, (0.5, 20.0)
    target = _periodic_target(true_rig, drives, channels, fs, n, band,
                              np.random.default_rng(11))
    rms = np.array([float(np.sqrt(np.mean(target[c].values ** 2))) for c in channels])
    sigma = 0.01 * rms
    for gain in (0.5, 1.0):
        res = replicate(model, target, drives=drives, true_rig=true_rig, iterations=10,
                        gain=gain, nperseg=2048, band=band, mode="periodic",
                        noise=dict(zip(channels, sigma, strict=True)), seed=5)
        err = res.history["error"].values
        floor = res.noise_floor.values
        np.testing.assert_allclose(floor, 0.01, rtol=1e-12)
        # with noise fed back through the drive, the measured error settles at
        # floor · sqrt(1 + β/(2 − β)) (variance of noise now and noise of the last update);
        # "reached" allows 1.5 times that
        settled = 1.5 * floor * np.sqrt(1 + gain / (2 - gain))
        for k in range(len(channels)):
            above = np.flatnonzero(err[:, k] > settled[k])
            last = int(above[-1]) if above.size else -1
            assert last < 10, f"{channels[k]} not at the noise floor after 10 iterations"
            # monotone while above the floor
            assert np.all(np.diff(err[: last + 2, k]) < 0)
        assert res.history["clean_error"].values[-1].max() < settled.max()


def test_long_record_in_frames_error_falls():
    """8192 samples filtered with a 1024-bin FRF (overlap-add): the error falls steadily."""
    model = _wagon(1)
    drives = ["rig_z_1", "rig_z_2"]
    channels = ["a_floor_front_z", "a_floor_rear_z"]
    true_rig = model.with_parameter("bodies.carbody.mass",
                                    1.03 * model.get_parameter("bodies.carbody.mass"))
    fs, n, band = 100.0, 8192, (0.5, 20.0)
    target = _periodic_target(true_rig, drives, channels, fs, n, band,
                              np.random.default_rng(12))
    res = replicate(model, target, drives=drives, true_rig=true_rig, iterations=10, gain=0.5,
                    nperseg=1024, band=band, mode="periodic", seed=6)
    clean = res.history["clean_error"].values
    assert np.all(clean[-1] < 0.7 * clean[0])
    assert np.all(np.diff(clean, axis=0) < 0)  # noise-free: monotone


def test_target_outside_reachable_range_leaves_exactly_that_residual():
    # one body with vertical freedom only, two accelerometers on it: the two channels always
    # read the same, the drive reaches one direction of the two-channel space
    doc = {"format": "railrig/1", "name": "one mass",
           "bodies": [{"name": "mass", "mass": 500.0, "inertia": [10, 10, 10],
                       "position": [0, 0, 1], "dofs": ["z"]}],
           "inputs": [{"name": "rig_z", "type": "displacement", "direction": [0, 0, 1]}],
           "elements": [{"name": "spring", "body_i": "mass", "point_i": [0, 0, 0.5],
                         "body_j": "rig_z", "axis": [0, 0, 1], "k": 2e5, "c": 1e3}],
           "outputs": [{"name": f"acc_{s}", "type": "acceleration", "body": "mass",
                        "point": [x, 0, 1], "direction": [0, 0, 1]}
                       for s, x in (("a", 0.3), ("b", -0.3))]}
    model = model_from_dict(doc)
    fs, n, band = 200.0, 2048, (1.0, 40.0)
    base = _periodic_target(model, ["rig_z"], ["acc_a"], fs, n, band, np.random.default_rng(2))
    other = _periodic_target(model, ["rig_z"], ["acc_a"], fs, n, band, np.random.default_rng(9))
    t = np.stack([base["acc_a"].values, 0.4 * base["acc_a"].values + other["acc_a"].values], 1)
    rec = recording_from_arrays(np.arange(n) / fs, {"acc_a": t[:, 0], "acc_b": t[:, 1]})
    target = target_from_recording(rec, remove_mean=False)
    H = exact_frf(model, ["rig_z"], ["acc_a", "acc_b"], fs=fs, n=n)
    res = replicate(model, target, drives=["rig_z"], iterations=2, frf=H, method="tsvd",
                    regularisation=1e-12, band=band, mode="periodic")
    # the reference: weighted channel space z = t / rms, reachable direction d ∝ w = 1/rms
    rms = np.sqrt(np.mean(t**2, axis=0))
    z = t / rms
    d = (1 / rms) / np.linalg.norm(1 / rms)
    resid = (z - np.outer(z @ d, d)) * rms
    achieved = np.stack([res.achieved[c].values for c in ("acc_a", "acc_b")], 1)
    # exact FRF, exact inverse: the achieved response is the projection to rounding
    # (~1e-16 · cond, cond = 1 for a rank-one 2×1 FRF): 1e-9 relative to the target RMS
    np.testing.assert_allclose(t - achieved, resid, atol=1e-9 * rms.max())
    expected = np.sqrt(np.mean(resid**2, axis=0)) / rms
    np.testing.assert_allclose(res.unreachable.values, expected, rtol=1e-9)
    np.testing.assert_allclose(res.final_error.values, expected, rtol=1e-9)
    assert expected.min() > 0.1
    assert any("outside the outputs the drives can reach" in w and "acc_b" in w
               for w in res.warnings)
    assert "unreachable" in res.to_dict()


def test_actuator_limits_and_band_naming_on_hydraulic_stand():
    model = railrig.load_model("freight-wagon-hydraulic-stand", exciters_per_axle=1,
                               foundation_mass=0)
    channels = ["a_floor_front_z", "a_floor_rear_z"]
    target = running_target(model, 20.0, channels, duration=20.48, fs=100.0, seed=1)
    res = replicate(model, target, iterations=2, nperseg=512, frf="exact",
                    limits=ActuatorLimits(stroke=1e-4), mode="transient")
    d = res.demand
    assert list(d["drive"].values) == ["rig_z_1", "rig_z_2"]
    assert np.all(d["force"].values > 0) and np.all(np.isfinite(d["force"].values))
    # the stroke of a position-controlled actuator follows the command closely
    assert np.all(d["stroke"].values > 1e-4)
    msgs = [w for w in res.warnings if "peak stroke" in w]
    assert len(msgs) == 2 and all(" Hz band carries " in w for w in msgs)
    # band naming: the named band is one of the octave bands
    labels = {f"{lo:.3g}-{hi:.3g} Hz" for lo, hi in octave_bands(tuple(
        res.settings["control_band_hz"]))}
    assert set(d["stroke_band"].values) <= labels
    res_ok = replicate(model, target, iterations=0, nperseg=512, frf="exact",
                       limits=ActuatorLimits(stroke=1.0, rated_flow=1.0, supply_pressure=1e9))
    assert not [w for w in res_ok.warnings if "exceeds" in w]


def test_apply_inverse_long_record_is_linear_convolution():
    # independent route: the N-tap non-causal impulse response convolved with numpy
    rng = np.random.default_rng(4)
    N, n = 64, 1000
    h = rng.standard_normal(N)
    spec = np.fft.rfft(np.fft.ifftshift(h))
    inv = inverse_frf_like(spec, N)
    x = rng.standard_normal((n, 1))
    y = apply_inverse(inv, x)[:, 0]
    taper = np.hanning(N)  # symmetric Hann over the N taps, as documented
    ref = np.convolve(x[:, 0], h * taper)[N // 2:N // 2 + n]
    np.testing.assert_allclose(y, ref, atol=1e-12 * np.abs(ref).max())  # FFT rounding


def inverse_frf_like(spec, N):
    import xarray as xr

    return xr.DataArray(spec[None, None, :], dims=("input", "output", "frequency"),
                        coords={"frequency": np.fft.rfftfreq(N)})


def test_inverse_frf_rules():
    import xarray as xr

    f = np.array([0.0, 1.0, 2.0])
    Hv = np.zeros((2, 2, 3), dtype=complex)
    Hv[:, :, 1] = np.diag([1.0, 1e-4])
    Hv[:, :, 2] = np.diag([2.0, 1.0])
    H = xr.DataArray(Hv, dims=("output", "input", "frequency"),
                     coords={"output": ["a", "b"], "input": ["u", "v"], "frequency": f})
    tsvd = inverse_frf(H, method="tsvd", regularisation=1e-3)
    np.testing.assert_allclose(tsvd.values[:, :, 1], np.diag([1.0, 0.0]))  # σ₂ < ε σ₁ dropped
    tik = inverse_frf(H, method="tikhonov", regularisation=1e-3)
    np.testing.assert_allclose(tik.values[:, :, 1],
                               np.diag([1 / (1 + 1e-6), 1e-4 / (1e-8 + 1e-6)]), rtol=1e-12)
    band = inverse_frf(H, band=(1.5, 3.0))
    assert np.all(band.values[:, :, 1] == 0)
    with pytest.raises(InputError, match="inversion method 'lu'"):
        inverse_frf(H, method="lu")


def test_bad_input():
    model = _wagon(1)
    rec = recording_from_arrays(np.arange(600) / 100.0, {"a_floor_front_z": np.ones(600)})
    target = target_from_recording(rec)
    with pytest.raises(InputError, match="gain must be in"):
        replicate(model, target, gain=0.0)
    with pytest.raises(InputError, match="shorter than one frame"):
        replicate(model, target, nperseg=1024, frf="exact")
    with pytest.raises(LabelError, match="control channel"):
        target_from_recording(rec, ["a_floor_rear_z"])
    with pytest.raises(LabelError, match="channel map names recording channels 'acc1'"):
        target_from_recording(rec, channel_map={"acc1": "a_floor_front_z"})
