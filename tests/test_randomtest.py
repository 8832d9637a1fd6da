"""Random-excitation tests: drives, the exact discrete reference, estimates on simulated data.

References: Bendat & Piersol, Random Data, 4th ed. 2010 (spectra convention, coherence
identities §7.3, random errors §9.2–9.3); scipy.signal.csd (spectra); python-control's c2d
with the ZOH method and its frequency response (discrete FRF); closed forms of the
Butterworth filter.
"""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.signal

import railrig
from railrig.analysis.timeresp import discrete_frequency_response
from railrig.errors import AnalysisError, InputError
from railrig.identification.coherence import multiple_coherence, partial_coherence
from railrig.identification.spectral import estimate
from railrig.identification.welch import spectral_matrix
from railrig.stand.randomtest import (
    band_limited_noise,
    compare_with_exact,
    exact_reference,
    random_test,
)
from railrig.stand.testing import Noise, RandomExcitation, TestDescription


@pytest.fixture(scope="module")
def wheelset():
    return railrig.load_model("wheelset")


# -------------------------------------------------------------------------------- drives
def test_band_limited_noise_rms_and_correlation():
    n, fs = 200_000, 100.0
    x = band_limited_noise(n, fs, cutoff_hz=10.0, order=4, rms=[2.0, 0.5], n_drives=2,
                           correlation=0.6, seed=1)
    assert x.shape == (n, 2)
    # rms is set exactly by construction (scaled on the record itself)
    np.testing.assert_allclose(np.sqrt(np.mean(x**2, axis=0)), [2.0, 0.5], rtol=1e-12)
    rho = np.corrcoef(x.T)[0, 1]
    # the filtered record has ~ n·(2 B/fs) / 2 ≈ 2e4 independent samples: sd(ρ̂) ≈
    # (1−ρ²)/√N ≈ 0.005; 0.03 is six of them
    assert abs(rho - 0.6) < 0.03


def test_band_limited_noise_spectrum_follows_butterworth():
    n, fs, fc, order = 2**17, 100.0, 8.0, 4
    x = band_limited_noise(n, fs, cutoff_hz=fc, order=order, seed=2)[:, 0]
    f, G = scipy.signal.welch(x, fs=fs, nperseg=1024)
    sos = scipy.signal.butter(order, fc, fs=fs, output="sos")
    _, h = scipy.signal.sosfreqz(sos, worN=f, fs=fs)
    shape = np.abs(h) ** 2
    band = (f > 0.5) & (f < 15)
    ratio = G[band] / shape[band]
    # white noise through the filter: G = const·|H|²; with ~250 averages each bin scatters
    # by 1/√250 ≈ 6 %, so the ratio's spread around its median stays within 30 %
    np.testing.assert_allclose(ratio / np.median(ratio), 1.0, rtol=0.3)
    # -3 dB at the cut-off (Butterworth) — checked on the filter the generator uses
    assert abs(np.abs(scipy.signal.sosfreqz(sos, worN=[fc], fs=fs)[1][0]) ** 2 - 0.5) < 1e-9


def test_band_limited_noise_bad_arguments():
    with pytest.raises(InputError, match="Nyquist"):
        band_limited_noise(100, 10.0, cutoff_hz=6.0)
    with pytest.raises(InputError, match="correlation"):
        band_limited_noise(100, 10.0, cutoff_hz=1.0, correlation=1.0)
    with pytest.raises(InputError, match="rms needs 1 or 2"):
        band_limited_noise(100, 10.0, cutoff_hz=1.0, rms=[1, 2, 3], n_drives=2)


def test_burst_is_off_between_bursts():
    fs = 50.0
    x = band_limited_noise(5000, fs, cutoff_hz=10.0, burst_s=2.0, period_s=20.0, seed=0)[:, 0]
    t = np.arange(x.size) / fs
    late = (t % 20.0) > 10.0  # 8 s after the burst; the 4th-order 10 Hz filter tail is gone
    assert np.max(np.abs(x[late])) < 1e-12 * np.max(np.abs(x))


# -------------------------------------------------------------------------- discrete FRF
def test_discrete_frf_matches_python_control(wheelset):
    dt = 0.01
    f = np.linspace(0.5, 40.0, 50)
    H = discrete_frequency_response(wheelset, dt, f, inputs=["F_z"], outputs=["z", "y"])
    sys_ = railrig.state_space(wheelset).select(inputs=["F_z"], outputs=["z", "y"])
    dsys = control.c2d(control.ss(sys_.A, sys_.B, sys_.C, sys_.D), dt, method="zoh")
    ref = dsys(np.exp(2j * np.pi * f * dt))  # (outputs, inputs, f)
    # both are exact ZOH discretisations (expm); differences are rounding of O(cond·eps)
    np.testing.assert_allclose(H.values, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
    assert H.dims == ("output", "input", "frequency")
    assert H.attrs["dt_s"] == dt


def test_discrete_frf_tends_to_continuous_at_low_frequency(wheelset):
    from railrig.analysis.frequency import frequency_response

    f = np.array([0.2, 0.5, 1.0])
    dt = 1e-4
    Hd = discrete_frequency_response(wheelset, dt, f).values
    Hc = frequency_response(wheelset, f).values
    # ZOH: H_d ≈ H_c e^{−jω dt/2}; at ω dt ≤ 6e-4 the difference is below 1e-3 relative
    np.testing.assert_allclose(Hd, Hc, rtol=1e-3, atol=1e-3 * np.abs(Hc).max())


# ------------------------------------------------------------- noise-free: exact estimates
def test_noise_free_burst_random_gives_exact_discrete_frf(wheelset):
    """Burst random, rectangular window of one period: each segment holds a complete
    transient (from rest to rest), so Y = H_d U exactly at every bin: H1 = H2 = Hv = H_d
    and the coherence is 1, to rounding."""
    fs, period = 50.0, 32.0
    desc = TestDescription(
        excited=["F_z"], outputs=["z", "d_primary_L_z"], sampling_rate_hz=fs,
        duration_s=4 * period,
        excitation=RandomExcitation(cutoff_hz=15.0, order=4, rms=1e3, seed=3, burst_s=4.0,
                                    period_s=period))
    rec = random_test(wheelset, desc)
    res = estimate(rec, nperseg=int(period * fs), window="boxcar", overlap=0.0, detrend=False)
    ex = exact_reference(wheelset, rec, res["frequency"].values, ["F_z"],
                         ["z", "d_primary_L_z"])
    G = res["autospectrum"].sel(channel="F_z").values
    band = G > 1e-6 * G.max()  # bins where the drive has power (below ~2× the cut-off)
    # slowest decay: lateral mode, σ = 1.1 /s → after 28 s of silence e^{−31} ≈ 3e-14 left;
    # rounding of the simulation and the FFT gives ~1e-12 relative, checked at 1e-9
    for name in ("H1", "H2", "Hv"):
        err = np.abs(res[name].values - ex.values) / np.abs(ex.values)
        assert np.nanmax(err[..., band]) < 1e-9, name
    coh = res["ordinary_coherence"].values[..., band]
    assert np.nanmax(np.abs(coh - 1.0)) < 1e-9


def test_rate_feedthrough_is_refused():
    # a damper to a moving base makes the reaction depend on the base velocity (D1 != 0)
    doc = {"format": "railrig/1", "name": "mass-on-damper",
           "bodies": [{"name": "m", "mass": 10.0, "inertia": [1, 1, 1], "position": [0, 0, 0],
                       "dofs": ["z"]}],
           "inputs": [{"name": "base", "type": "displacement", "direction": [0, 0, 1]}],
           "elements": [{"name": "kc", "type": "bushing", "body_i": "base", "body_j": "m",
                         "point": [0, 0, 0], "k": [0, 0, 1e4], "c": [0, 0, 100.0]}],
           "outputs": [{"name": "acc", "type": "acceleration", "body": "m",
                        "point": [0, 0, 0], "direction": [0, 0, 1]}]}
    model = railrig.model.modelfile.model_from_dict(doc)
    sys_ = railrig.state_space(model)
    assert sys_.has_rate_feedthrough
    desc = TestDescription(excited=["base"], outputs=["acc"], sampling_rate_hz=100,
                           duration_s=1.0, excitation=RandomExcitation(cutoff_hz=10.0))
    with pytest.raises(AnalysisError, match="acc.*rate of an input"):
        random_test(model, desc)


# ----------------------------------------------------------- two correlated inputs, noise
@pytest.fixture(scope="module")
def two_input_run(wheelset):
    fs = 50.0
    desc = TestDescription(
        excited=["F_z", "F_y"], outputs=["z", "y", "d_primary_L_z"], sampling_rate_hz=fs,
        duration_s=400.0,
        noise={"z": Noise(0.2, relative=True, seed=11), "y": Noise(0.2, relative=True, seed=12),
               "d_primary_L_z": Noise(0.2, relative=True, seed=13)},
        excitation=RandomExcitation(cutoff_hz=20.0, order=4, rms=[1e3, 5e2], correlation=0.5,
                                    seed=5))
    rec = random_test(wheelset, desc)
    res = estimate(rec, nperseg=1024)
    return rec, res


def test_spectra_equal_scipy_csd(two_input_run):
    rec, res = two_input_run
    G = res["spectral_matrix"]
    fs = rec.attrs["sampling_rate_hz"]
    for a in ("F_z", "F_y", "z"):
        for b in ("F_y", "y", "d_primary_L_z"):
            f, ref = scipy.signal.csd(rec[a].values, rec[b].values, fs=fs, window="hann",
                                      nperseg=1024, noverlap=512, detrend="constant")
            got = G.sel(row=a, column=b).values
            # same Welch average (identical arithmetic up to summation order)
            np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-12 * np.abs(ref).max())


def test_coherence_identities_exact(two_input_run):
    """1 − γ²_y:x = Π (1 − γ²_iy·(i−1)!) and Σ conditioned coherences = γ²_y:x (B&P §7.3),
    in both input orders, and the multiple coherence by both of its formulas."""
    _, res = two_input_run
    multi = res["multiple_coherence"].values
    partial = res["partial_coherence"].values
    cond = res["conditioned_coherence"].values
    ok = np.isfinite(multi)
    prod = np.prod(1 - partial, axis=1)
    # identities of exact algebra on the same spectral matrix: rounding only
    np.testing.assert_allclose((1 - multi)[ok], prod[ok], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(multi[ok], cond.sum(axis=1)[ok], rtol=1e-9, atol=1e-12)
    G = spectral_matrix(two_input_run[0], ["F_y", "F_z", "z", "y", "d_primary_L_z"],
                        nperseg=1024)
    swapped = partial_coherence(G, ["F_y", "F_z"], ["z", "y", "d_primary_L_z"]).values
    np.testing.assert_allclose((1 - multi)[ok], np.prod(1 - swapped, axis=1)[ok], rtol=1e-9,
                               atol=1e-12)
    inverse = multiple_coherence(G, ["F_y", "F_z"], ["z", "y", "d_primary_L_z"],
                                 method="inverse").values
    np.testing.assert_allclose(inverse[ok], multi[ok], rtol=1e-7, atol=1e-9)


def test_noisy_estimates_within_bendat_piersol_bounds(two_input_run, wheelset):
    """With output noise, |Ĥ1| scatters about the exact discrete FRF with the normalised
    random error ε = √((1−γ²)/(2γ²(n_d−q+1))) (B&P eq. 9.90 generalised to q inputs)."""
    rec, res = two_input_run
    ex = exact_reference(wheelset, rec, res["frequency"].values, ["F_z", "F_y"],
                         ["z", "y", "d_primary_L_z"])
    cmp = compare_with_exact(res, ex, "H1")
    f = res["frequency"].values
    coh = res["partial_coherence_order_free"].values
    band = (f > 1.0) & (f < 18.0)
    sel = band[None, None, :] & (coh > 0.5)
    z = cmp["normalised_error"].values[sel]
    assert z.size > 500
    # Gaussian-like scatter in units of ε: ~95 % within 2, nearly all within 4 (fixed seeds;
    # leakage bias at the peaks, −(B_e/B_r)²/3 ≈ −0.3 %, is well below ε ≈ 2–5 %)
    assert np.mean(np.abs(z) <= 2.0) > 0.9
    assert np.mean(np.abs(z) <= 4.0) > 0.995
    assert 0.6 < np.sqrt(np.mean(z**2)) < 1.4  # rms of z ≈ 1 if ε is the right size


def test_autospectrum_random_error(two_input_run):
    """ε[Ĝ] = 1/√n_d (B&P eq. 8.149): the drive's autospectrum against its known shape."""
    rec, res = two_input_run
    f = res["frequency"].values
    G = res["autospectrum"].sel(channel="F_y").values
    sos = scipy.signal.butter(4, 20.0, fs=50.0, output="sos")
    _, h = scipy.signal.sosfreqz(sos, worN=f, fs=50.0)
    band = (f > 1) & (f < 15)
    ratio = G[band] / np.abs(h[band]) ** 2
    scatter = np.std(ratio / np.mean(ratio))
    eps = res.attrs["spectral_density_error"]
    # the scatter of a bin about the expected shape is ε; sampled over ~300 bins the std is
    # within ±25 % of it (the drive spectrum is exactly the filter shape times a constant)
    assert 0.75 * eps < scatter < 1.25 * eps


def test_hydraulic_stand_drive_estimator_removes_input_noise_bias():
    """Servo-hydraulic actuator: the command (drive) is known exactly, the piston stroke is
    measured with noise.  H1 (stroke as input) is biased low by 1/(1 + N/S) (B&P §6.1.4,
    input noise); Hr = G_ry/G_rx with the noise-free drive r is not."""
    model = railrig.load_model("freight-wagon-hydraulic-stand")
    desc = TestDescription(
        excited=["rig_z_1L"], measured_inputs=["act_1L.stroke"], outputs=["a_floor_front_z"],
        sampling_rate_hz=50.0, duration_s=400.0,
        noise={"act_1L.stroke": Noise(0.3, relative=True, seed=1)},
        excitation=RandomExcitation(cutoff_hz=15.0, rms=2e-3, seed=2))
    rec = random_test(model, desc)
    assert rec["drive:rig_z_1L"].attrs["kind"] == "drive"
    res = estimate(rec, nperseg=1024)
    f = res["frequency"].values
    band = (f > 1.0) & (f < 10.0)
    Hd = discrete_frequency_response(model, 0.02, f[band], inputs=["rig_z_1L"],
                                     outputs=["a_floor_front_z", "act_1L.stroke"]).values
    exact = np.full(f.shape, np.nan, complex)
    exact[band] = Hd[0, 0] / Hd[1, 0]
    # the library route (outputs over measured inputs, H_ye H_xe⁻¹) gives the same ratio
    ref = exact_reference(model, rec, f[band], ["act_1L.stroke"], ["a_floor_front_z"])
    np.testing.assert_allclose(ref.values[0, 0], exact[band], rtol=1e-12)
    hr = res["Hr"].values[0, 0][band] / exact[band]
    h1 = res["H1"].values[0, 0][band] / exact[band]
    # input noise: E|H1| = |H| G_ss/(G_ss + G_nn) = |H| (1 − G_nn/G_xx), with the white
    # noise's one-sided density G_nn = 2σ²/fs and σ² = 0.3²/(1 + 0.3²) of the noisy channel's
    # mean square.  Medians over ~200 bins of estimates with ~3 % scatter are good to ~1 %.
    x = rec["act_1L.stroke"].values
    var_noise = np.mean((x - x.mean()) ** 2) * 0.09 / 1.09
    Gxx = res["autospectrum"].sel(channel="act_1L.stroke").values[band]
    predicted = 1.0 - (2.0 * var_noise / 50.0) / Gxx
    assert np.median(predicted) < 0.97  # the bias is real, several times the tolerance
    assert abs(np.median(np.abs(h1) / predicted) - 1.0) < 0.02
    assert abs(np.median(np.abs(hr)) - 1.0) < 0.02


def test_plan_record_length_gives_the_target_error():
    from railrig.identification.recording_layout import recording_from_arrays
    from railrig.identification.uncertainty import frf_magnitude_error
    from railrig.identification.welch import effective_averages
    from railrig.stand.randomtest import plan_record_length

    fs, nper = 50.0, 256
    plan = plan_record_length(0.03, 0.7, nperseg=nper, sampling_rate_hz=fs)
    # B&P: ε = √((1−γ²)/(2γ² n_d)) → n_d = 0.3/(2·0.7·0.03²) = 238.1
    assert plan["n_d"] == pytest.approx(0.3 / (2 * 0.7 * 0.03**2))
    n = int(round(plan["duration_s"] * fs))
    rng = np.random.default_rng(0)
    rec = recording_from_arrays(np.arange(n) / fs, {"x": rng.standard_normal(n),
                                                   "y": rng.standard_normal(n)},
                                kinds={"x": "input", "y": "output"})
    res = estimate(rec, nperseg=nper)
    assert res.attrs["n_segments"] == plan["n_segments"]
    assert res.attrs["n_d"] >= plan["n_d"]
    assert frf_magnitude_error(0.7, res.attrs["n_d"]) <= 0.03
    # and it is the shortest such record: one segment fewer misses the target
    w = scipy.signal.get_window("hann", nper)
    assert effective_averages(w, nper // 2, int(plan["n_segments"]) - 1) < plan["n_d"]
