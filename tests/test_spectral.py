"""Tests of the spectral estimators in railrig.identification: the Welch spectral matrix (welch),
FRF estimators and coherences (coherence), random errors (uncertainty), the estimate orchestrator
(spectral), its plot (spectral_plots) and the recording files (recordings).

Statistical tests use fixed seeds.  Where an estimate is compared with the truth, the test
data are built so that the finite-record DFT relation Y_k = H_k X_k holds exactly: every
segment of the record is one period of a periodic steady state (the filter is run over
several repetitions of the segment and only the last one kept), and the estimates use a
rectangular window without overlap.  There is then no leakage, and the n_d segments are
independent, so Bendat & Piersol's random-error formulas apply with n_d exactly.
"""

from __future__ import annotations

import importlib.util
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.signal as sg
import xarray as xr

from railrig.errors import InputError, LabelError
from railrig.identification import (
    coherence,
    recording_layout,
    recordings,
    spectral,
    spectral_plots,
    uncertainty,
    welch,
)

FS = 200.0  # Hz, sampling rate of the synthetic recordings

# h5netcdf >= 1.4 leaves its HDF5 backend, h5py, to be installed separately.
needs_h5py = pytest.mark.skipif(importlib.util.find_spec("h5py") is None,
                                reason="netCDF needs h5py, which is not installed")


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------


def resonant_filter(radii, angles, b):
    """(b, a) of a real IIR filter with poles r e^{±iθ}: lightly damped, no zero at Nyquist."""
    poles = [r * np.exp(s * 1j * t) for r, t in zip(radii, angles, strict=True) for s in (1, -1)]
    return np.asarray(b, dtype=float), np.real(np.poly(poles))


def periodic_response(b, a, segments, repeats=12):
    """Periodic steady-state response of filter (b, a) to each row of ``segments``.

    The filter runs over ``repeats`` copies of the segment and the last copy is kept; with
    pole radius at most 0.95 and 256-sample segments the transient has decayed by
    0.95**(256*11) < 1e-60, far below rounding, so the DFT relation Y_k = H(e^{iw_k}) X_k
    holds to rounding accuracy.
    """
    n = segments.shape[-1]
    tiled = np.tile(segments, (1, repeats))
    return sg.lfilter(b, a, tiled, axis=-1)[:, -n:]


def record(channels, units=None, kinds=None):
    """Recording from (segments, nperseg) arrays, segments laid end to end."""
    flat = {k: np.asarray(v).ravel() for k, v in channels.items()}
    n = next(iter(flat.values())).size
    return recording_layout.recording_from_arrays(np.arange(n) / FS, flat, units=units, kinds=kinds)


EXACT = {"window": "boxcar", "overlap": 0.0, "detrend": False}  # no leakage, independent


def true_frf(b, a, frequency):
    return sg.freqz(b, a, worN=np.asarray(frequency), fs=FS)[1]


PLANT = resonant_filter([0.95, 0.8], [0.6, 1.9], [0.5, 0.2, -0.1])


# --------------------------------------------------------------------------------------------
# Spectral matrix
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "nperseg, window, overlap, detrend",
    [
        (256, "hann", 0.5, "constant"),
        (255, "boxcar", 0.0, "linear"),  # odd length: no Nyquist bin
        (300, ("tukey", 0.3), 0.75, False),
        (128, "flattop", 0.3, "constant"),  # noverlap = floor(0.3*128) = 38
    ],
)
def test_spectral_matrix_equals_scipy_csd(nperseg, window, overlap, detrend):
    rng = np.random.default_rng(1)
    n = 20_000
    u = rng.standard_normal((3, n))
    channels = {
        "a": u[0],
        "b": u[1] + 0.5 * u[0],
        "c": sg.lfilter([1.0, 0.5], [1.0, -0.9], u[2] + u[1]) + 3.0,  # offset: detrend
    }
    rec = recording_layout.recording_from_arrays(np.arange(n) / FS, channels,
                                                 units={"a": "N", "b": "m"})
    G = welch.spectral_matrix(rec, nperseg=nperseg, window=window, overlap=overlap,
                           detrend=detrend)
    assert G.dims == ("row", "column", "frequency")
    noverlap = int(math.floor(overlap * nperseg))
    for i, j in itertools.product(range(3), repeat=2):
        a, b = "abc"[i], "abc"[j]
        f, expected = sg.csd(channels[a], channels[b], fs=FS, window=window, nperseg=nperseg,
                             noverlap=noverlap, detrend=detrend)
        np.testing.assert_array_equal(G.frequency.values, f)
        # Same algorithm, different summation order (einsum against per-pair mean): a few
        # ulps, so 1e-12 relative to the largest value of the pair.
        np.testing.assert_allclose(G.sel(row=a, column=b).values, expected, rtol=1e-12,
                                   atol=1e-12 * np.max(np.abs(expected)))
    # Hermitian in (row, column), up to rounding.
    np.testing.assert_allclose(G.values, np.conj(G.values.transpose(1, 0, 2)), rtol=0,
                               atol=1e-13 * np.max(np.abs(G.values)))
    step = nperseg - noverlap
    assert G.attrs["n_segments"] == (n - noverlap) // step
    assert G.attrs["noverlap"] == noverlap
    assert list(G["row_units"].values) == ["N", "m", ""]


def test_effective_averages_hann_half_overlap():
    # Hann (periodic) at 50 % overlap: rho = sum(w_n w_{n+N/2}) / sum(w^2) = 1/6 exactly, and
    # only lag 1 overlaps, so n_d = K / (1 + 2 (1 - 1/K) / 36).
    win = sg.get_window("hann", 256)
    K = 40
    assert welch.effective_averages(win, 128, K) == pytest.approx(K / (1 + 2 * (1 - 1 / K) / 36),
                                                                rel=1e-13)
    assert welch.effective_averages(win, 256, K) == K  # no overlap: independent segments


def test_effective_averages_matches_monte_carlo_variance():
    # The variance of a Welch PSD of white Gaussian noise is G^2/n_d with the effective n_d.
    # 2000 records x 25 interior bins: adjacent Hann bins are correlated (|r| ~ 0.44 in
    # power), leaving ~35 000 nearly independent values; the relative standard deviation of
    # the sample variance is then ~ sqrt(2/35 000) ~ 0.8 %, so a 3 % tolerance is ~4 sigma,
    # while the uncorrected 1/K would be off by 5 %.
    rng = np.random.default_rng(7)
    nperseg, n, records = 64, 2048, 2000
    ratios = []
    for _ in range(records // 100):
        u = rng.standard_normal((100, n))
        rec = recording_layout.recording_from_arrays(np.arange(n) / FS,
                                               {f"c{k}": u[k] for k in range(100)})
        G = welch.spectral_matrix(rec, nperseg=nperseg, window="hann", overlap=0.5)
        auto = np.real(np.einsum("iif->if", G.values))
        ratios.append(auto[:, 4:29] / (2.0 / FS))  # true one-sided PSD of unit white noise
    ratios = np.concatenate(ratios).ravel()
    n_d = G.attrs["n_d"]
    assert G.attrs["n_segments"] == 63
    assert np.var(ratios) == pytest.approx(1.0 / n_d, rel=0.03)
    assert abs(np.var(ratios) - 1.0 / 63) > 0.03 / 63  # the correction is visible


# --------------------------------------------------------------------------------------------
# Noise-free systems: the estimators are exact
# --------------------------------------------------------------------------------------------


def test_noise_free_single_input_is_exact():
    rng = np.random.default_rng(2)
    b, a = PLANT
    x = rng.standard_normal((64, 256))
    rec = record({"x": x, "y": periodic_response(b, a, x)}, units={"x": "N", "y": "m"})
    G = welch.spectral_matrix(rec, nperseg=256, **EXACT)
    h = true_frf(b, a, G.frequency)
    for estimator in (coherence.frf_h1, coherence.frf_h2, coherence.frf_hv):
        H = estimator(G, ["x"], ["y"])
        assert H.dims == ("output", "input", "frequency")
        assert str(H["output_units"].values[0]) == "m"
        # Exact in exact arithmetic; rounding in lfilter, FFT and the estimator gives a few
        # 1e-15 relative (observed 2e-15), so 1e-12 leaves a wide margin yet would catch any
        # leakage (1e-3 and more here) or a conjugated result.
        np.testing.assert_allclose(H.values[0, 0], h, rtol=1e-12)
    gamma2 = coherence.ordinary_coherence(G, ["x"], ["y"]).values
    np.testing.assert_allclose(gamma2, 1.0, rtol=0, atol=1e-12)  # rounding only


def test_noise_free_two_by_two_is_exact():
    rng = np.random.default_rng(3)
    filters = {
        ("y1", "x1"): PLANT,
        ("y1", "x2"): resonant_filter([0.9], [1.2], [0.3, -0.2]),
        ("y2", "x1"): resonant_filter([0.85], [0.4], [1.0]),
        ("y2", "x2"): resonant_filter([0.9, 0.7], [2.2, 0.9], [0.2, 0.1, 0.3]),
    }
    u = rng.standard_normal((2, 64, 256))
    x = {"x1": u[0], "x2": u[1] + 0.5 * u[0]}  # correlated inputs
    y = {
        out: sum(periodic_response(*filters[(out, inp)], x[inp]) for inp in ("x1", "x2"))
        for out in ("y1", "y2")
    }
    G = welch.spectral_matrix(record({**x, **y}), nperseg=256, **EXACT)
    inputs, outputs = ["x1", "x2"], ["y1", "y2"]
    for estimator in (coherence.frf_h1, coherence.frf_h2, coherence.frf_hv):
        H = estimator(G, inputs, outputs)
        for out, inp in filters:
            h = true_frf(*filters[(out, inp)], G.frequency)
            # As in the single-input case; the 2x2 solves add a condition number of ~10.
            np.testing.assert_allclose(H.sel(output=out, input=inp).values, h, rtol=1e-11,
                                       atol=1e-12 * np.max(np.abs(h)))
    gamma2 = coherence.multiple_coherence(G, inputs, outputs).values
    np.testing.assert_allclose(gamma2, 1.0, rtol=0, atol=1e-11)


def test_conjugation_convention_with_a_delay():
    # y[n] = x[n - d] (circularly within each segment): H = exp(-i 2 pi f d / fs), a phase
    # that *decreases* with frequency.  A conjugation slip would flip the sign.
    rng = np.random.default_rng(4)
    d = 3
    x = rng.standard_normal((32, 128))
    y = np.roll(x, d, axis=1)
    rec = record({"x": x, "y": y, "r": x})
    G = welch.spectral_matrix(rec, nperseg=128, **EXACT)
    expected = np.exp(-2j * np.pi * G.frequency.values * d / FS)
    for H in (coherence.frf_h1(G, "x", "y"), coherence.frf_h2(G, "x", "y"),
              coherence.frf_hv(G, "x", "y"), coherence.frf_hr(G, "x", "y", "r")):
        np.testing.assert_allclose(H.values[0, 0], expected, rtol=0, atol=1e-12)  # rounding
    # the convention itself: G_xy = H G_xx, and H2 uses G_yx (G_yy / G_xy would give conj(H))
    Gxy = G.sel(row="x", column="y").values
    Gxx = G.sel(row="x", column="x").values
    np.testing.assert_allclose(Gxy, expected * Gxx, atol=1e-12 * np.max(np.abs(Gxx)))


# --------------------------------------------------------------------------------------------
# Multiple-input coherence identities
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def three_inputs():
    """Three correlated inputs, one output with noise; Welch with Hann and overlap."""
    rng = np.random.default_rng(5)
    n = 60_000
    u = rng.standard_normal((5, n))
    x1 = u[0]
    x2 = sg.lfilter([0.6, 0.3], [1.0, -0.5], x1) + u[1]
    x3 = sg.lfilter([0.4], [1.0, 0.3], x1 - x2) + 0.7 * u[2]
    y = (sg.lfilter(*PLANT, x1) + sg.lfilter([0.2, 0.4], [1.0, -0.7], x2)
         + sg.lfilter([1.0, -0.5], [1.0], x3) + 0.5 * u[3])
    z = 0.3 * y + u[4]  # a second output
    rec = recording_layout.recording_from_arrays(np.arange(n) / FS,
                                   {"x1": x1, "x2": x2, "x3": x3, "y": y, "z": z})
    return welch.spectral_matrix(rec, nperseg=256)


def schur(G, keep, remove):
    """Conditioned matrix G_kk.A = G_kk - G_kA G_AA^-1 G_Ak per frequency (direct formula)."""
    Gf = np.moveaxis(G, -1, 0)
    GkA = Gf[:, keep][:, :, remove]
    GAA = Gf[:, remove][:, :, remove]
    GAk = Gf[:, remove][:, :, keep]
    return Gf[:, keep][:, :, keep] - GkA @ np.linalg.solve(GAA, GAk)


def test_multiple_coherence_two_formulas_agree(three_inputs):
    G, inputs, outputs = three_inputs, ["x1", "x2", "x3"], ["y", "z"]
    direct = coherence.multiple_coherence(G, inputs, outputs).values
    inverse = coherence.multiple_coherence(G, inputs, outputs, method="inverse").values
    # Two algebraically equal formulas; condition numbers of G_zz here are < 1e3, so the
    # rounding difference is < 1e-13.
    np.testing.assert_allclose(direct, inverse, rtol=0, atol=1e-12)
    assert np.all((direct > 0) & (direct <= 1 + 1e-12))


def test_partial_coherence_product_and_sum_identities(three_inputs):
    G, inputs, outputs = three_inputs, ["x1", "x2", "x3"], ["y", "z"]
    multiple = coherence.multiple_coherence(G, inputs, outputs).values  # (p, F)
    partial = coherence.partial_coherence(G, inputs, outputs).values  # (p, q, F)
    conditioned = coherence.conditioned_coherence(G, inputs, outputs).values
    # Identities exact in exact arithmetic; everything is O(1), so machine precision is
    # 1e-15 and 1e-12 allows for the recursion's rounding.
    np.testing.assert_allclose(1 - multiple, np.prod(1 - partial, axis=1), rtol=0, atol=1e-12)
    np.testing.assert_allclose(multiple, np.sum(conditioned, axis=1), rtol=0, atol=1e-12)
    ordinary = coherence.ordinary_coherence(G, inputs, outputs).values
    np.testing.assert_allclose(partial[:, 0], ordinary[:, 0], rtol=0, atol=1e-13)
    np.testing.assert_allclose(conditioned[:, 0], ordinary[:, 0], rtol=0, atol=1e-13)
    assert np.all((partial >= -1e-13) & (partial <= 1 + 1e-12))
    # The identities hold for every order, each with its own partial coherences.
    for order in itertools.permutations(inputs):
        other = coherence.partial_coherence(G, list(order), outputs).values
        np.testing.assert_allclose(1 - multiple, np.prod(1 - other, axis=1), atol=1e-12)


def test_conditioned_spectra_equal_direct_conditioning(three_inputs):
    G = three_inputs
    order = ["x2", "x3", "x1"]
    C = coherence.conditioned_spectra(G, order)
    names = list(G.row.values)
    assert list(C["removed"].values) == ["", *order]
    for r in range(1, 4):
        removed = [names.index(c) for c in order[:r]]
        keep = [k for k in range(len(names)) if k not in removed]
        direct = schur(G.values, keep, removed)
        got = np.moveaxis(C.values[r][np.ix_(keep, keep)], -1, 0)
        # recursion vs one Schur complement: rounding of a few eps times cond(G_AA) < 1e3
        np.testing.assert_allclose(got, direct, rtol=0, atol=1e-12 * np.max(np.abs(G.values)))
        assert np.all(C.values[r][removed] == 0) and np.all(C.values[r][:, removed] == 0)


def test_order_free_partial_coherence_equals_conditioning_on_all_others(three_inputs):
    G, inputs, outputs = three_inputs, ["x1", "x2", "x3"], ["y", "z"]
    order_free = coherence.partial_coherence_order_free(G, inputs, outputs)
    names = list(G.row.values)
    for name in inputs:
        others = [names.index(c) for c in inputs if c != name]
        for out in outputs:
            keep = [names.index(name), names.index(out)]
            c = schur(G.values, keep, others)  # (F, 2, 2): input i and the output, conditioned
            direct = np.abs(c[:, 0, 1]) ** 2 / np.real(c[:, 0, 0] * c[:, 1, 1])
            # inverse of the augmented matrix vs direct conditioning: rounding, cond < 1e3
            np.testing.assert_allclose(order_free.sel(input=name, output=out).values, direct,
                                       rtol=0, atol=1e-12)
        # ... and the classical partial coherence with input i conditioned last.
        last = [c for c in inputs if c != name] + [name]
        classical = coherence.partial_coherence(G, last, outputs).sel(input=name).values
        np.testing.assert_allclose(order_free.sel(input=name).values, classical, atol=1e-12)


# --------------------------------------------------------------------------------------------
# Output noise: bias and random error
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def noisy_siso():
    """Unit white input, the plant, white output noise (sigma 0.3); 100 exact segments."""
    rng = np.random.default_rng(6)
    b, a = PLANT
    x = rng.standard_normal((100, 256))
    noise = 0.3 * rng.standard_normal(x.shape)
    rec = record({"x": x, "y": periodic_response(b, a, x) + noise})
    result = spectral.estimate(rec, ["x"], ["y"], nperseg=256, **EXACT)
    h = true_frf(b, a, result.frequency)
    gamma2 = np.abs(h) ** 2 / (np.abs(h) ** 2 + 0.3**2)  # true coherence, white x and noise
    interior = slice(1, -1)  # DC and Nyquist DFT bins are real: other statistics
    return result, h[interior], gamma2[interior], interior


def test_h1_unbiased_and_within_random_error_bounds(noisy_siso):
    result, h, gamma2, interior = noisy_siso
    n_d = result.attrs["n_d"]
    assert n_d == 100  # no overlap: independent segments
    eps = uncertainty.frf_magnitude_error(gamma2, n_d)
    H1 = result["H1"].values[0, 0, interior]
    z = (np.abs(H1) - np.abs(h)) / (eps * np.abs(h))  # ~ N(0, 1) per bin
    # 127 bins: the mean of z has standard deviation 1/sqrt(127) = 0.09, so |mean| < 0.35 is
    # a 4-sigma test of unbiasedness; the rms of z estimates 1 to +-0.06, so 0.8 .. 1.2 is
    # >3 sigma; and P(max |z| > 4.5) = 127 * 7e-6 < 0.1 %.
    assert abs(np.mean(z)) < 0.35
    assert 0.8 < np.sqrt(np.mean(z**2)) < 1.2
    assert np.max(np.abs(z)) < 4.5
    # The estimate's own error bound (from the estimated coherence) is close to the true one.
    est_eps = result["H_magnitude_error"].values[0, 0, interior]
    assert np.median(np.abs(est_eps / eps - 1)) < 0.1


def test_h2_biased_upward_by_output_noise(noisy_siso):
    result, h, gamma2, interior = noisy_siso
    H1 = np.abs(result["H1"].values[0, 0, interior])
    H2 = np.abs(result["H2"].values[0, 0, interior])
    Hv = np.abs(result["Hv"].values[0, 0, interior])
    # E|H2| ~ |H| / gamma^2: on bins with gamma^2 < 0.8 the bias (> 25 %) is over 3 random
    # errors (eps < 0.07 there), so |H2| > |H| nearly everywhere: demand 95 %.
    low = gamma2 < 0.8
    assert low.sum() > 20
    assert np.mean(H2[low] > np.abs(h[low])) > 0.95
    ratio = H2 * gamma2 / np.abs(h)  # bias removed: ~1 with the H1-like random error
    assert abs(np.median(ratio) - 1) < 0.05  # ~ 3 sigma of the median of 127 values
    # For one input the estimates are ordered exactly: |H1| <= |Hv| <= |H2|.
    assert np.all(H1 <= Hv * (1 + 1e-12)) and np.all(Hv <= H2 * (1 + 1e-12))


def test_coherence_estimate_within_its_error_bound(noisy_siso):
    result, _, gamma2, interior = noisy_siso
    n_d = result.attrs["n_d"]
    estimated = result["ordinary_coherence"].values[0, 0, interior]
    sigma = uncertainty.coherence_error(gamma2, n_d) * gamma2  # standard deviation of the estimate
    z = (estimated - gamma2) / sigma
    # Same counting as for H1; the estimator's bias ~ (1 - gamma^2)^2 / n_d is < 0.2 sigma.
    assert np.max(np.abs(z)) < 4.5
    assert abs(np.mean(z)) < 0.4
    assert 0.75 < np.sqrt(np.mean(z**2)) < 1.25


def test_zero_coherence_significance_level():
    # Independent Gaussian signals, n_d = 16 independent averages: the coherence estimate
    # follows Beta(1, n_d - 1), so it exceeds 1 - alpha^(1/(n_d-1)) with probability alpha
    # exactly.  40 pairs x 127 interior bins = 5080 trials: count ~ Binomial(5080, 0.05),
    # standard deviation 15.5; a +-62 window is 4 sigma.
    rng = np.random.default_rng(8)
    n_d, pairs = 16, 40
    u = rng.standard_normal((2 * pairs, n_d * 256))
    rec = recording_layout.recording_from_arrays(np.arange(u.shape[1]) / FS,
                                   {f"c{k}": u[k] for k in range(2 * pairs)})
    G = welch.spectral_matrix(rec, nperseg=256, **EXACT)
    level = uncertainty.coherence_significance(G.attrs["n_d"], alpha=0.05)
    count = 0
    for k in range(pairs):
        gamma2 = coherence.ordinary_coherence(G, [f"c{2 * k}"],
                                              [f"c{2 * k + 1}"]).values[0, 0, 1:-1]
        count += int(np.sum(gamma2 > level))
    assert abs(count - 0.05 * pairs * 127) < 62


def test_resolution_bias_formula():
    # An ideal rectangular spectral window of width B_e averages the SDOF spectrum
    # 1/((1-r^2)^2 + (2 zeta r)^2) around its peak; for B_e/B_r = 0.2 the result is low by
    # (1/3)(B_e/B_r)^2 = 1.33 %, with an O((B_e/B_r)^4) error (~1e-3 relative).
    zeta, fn, Be = 0.02, 10.0, 0.2 * 2 * 0.02 * 10.0
    f = np.linspace(fn - Be / 2, fn + Be / 2, 20001)
    r = f / fn
    psd = 1 / ((1 - r**2) ** 2 + (2 * zeta * r) ** 2)
    averaged = np.trapezoid(psd, f) / Be
    peak = 1 / (2 * zeta) ** 2
    assert averaged / peak - 1 == pytest.approx(uncertainty.resolution_bias(Be, zeta, fn), rel=0.05)
    assert uncertainty.resolution_bias(Be, zeta, fn) == pytest.approx(-(0.2**2) / 3)


def test_error_formulas():
    assert uncertainty.spectral_density_error(25) == pytest.approx(0.2)
    assert uncertainty.frf_magnitude_error(0.5, 50) == pytest.approx(
        math.sqrt(0.5) / (math.sqrt(0.5) * 10))
    assert uncertainty.frf_phase_error(0.8, 32) == uncertainty.frf_magnitude_error(0.8, 32)
    assert uncertainty.coherence_error(0.8, 32) == pytest.approx(math.sqrt(2) * 0.2
                                                        / (math.sqrt(0.8) * math.sqrt(32)))
    assert uncertainty.coherence_significance(21, 0.05) == pytest.approx(1 - 0.05 ** (1 / 20))


# --------------------------------------------------------------------------------------------
# Drive-referenced estimate with a noisy measured input
# --------------------------------------------------------------------------------------------


def test_hr_recovers_plant_when_measured_input_is_noisy():
    rng = np.random.default_rng(9)
    n_d, n = 200, 256
    b, a = PLANT
    r = rng.standard_normal((n_d, n))  # clean drive signal
    actuator = ([0.4, 0.2], [1.0, -0.5])  # drive -> true force, DC gain 1.2
    x_true = periodic_response(*actuator, r)
    sigma_x, sigma_y = 0.8, 0.3
    x = x_true + sigma_x * rng.standard_normal(x_true.shape)  # measured input: noisy
    y = periodic_response(b, a, x_true) + sigma_y * rng.standard_normal(x_true.shape)
    rec = record({"r": r, "x": x, "y": y}, kinds={"r": "drive", "x": "input", "y": "output"})
    result = spectral.estimate(rec, nperseg=n, estimator="Hr", **EXACT)  # channels from kinds
    assert list(result.drive.values) == ["r"]
    f = result.frequency.values[1:-1]
    h = true_frf(b, a, f)
    A = true_frf(*actuator, f)
    Hr = result["Hr"].values[0, 0, 1:-1]
    np.testing.assert_array_equal(result["H"].values, result["Hr"].values)
    # Linearised: Hr/H - 1 ~ (sum R* N_y)/(H A sum|R|^2) - (sum R* N_x)/(A sum|R|^2), a complex
    # Gaussian with variance ((1-g_ry)/g_ry + (1-g_rx)/g_rx)/n_d, g the true coherences.
    g_rx = np.abs(A) ** 2 / (np.abs(A) ** 2 + sigma_x**2)
    g_ry = np.abs(h * A) ** 2 / (np.abs(h * A) ** 2 + sigma_y**2)
    variance = ((1 - g_ry) / g_ry + (1 - g_rx) / g_rx) / n_d
    z2 = np.abs(Hr / h - 1) ** 2 / variance  # ~ Exp(1) per bin
    # mean of 127 Exp(1) values: sd 0.09, so 0.7 .. 1.3 is > 3 sigma (the ratio of Gaussians
    # has slightly heavier tails than the linearisation); P(max > 12) = 127 e^-12 < 0.1 %.
    assert 0.7 < np.mean(z2) < 1.3
    assert np.max(z2) < 12
    # H1 from the noisy input is biased low by G_xx,true / (G_xx,true + G_nn), here g_rx.
    # Checked on the 50 bins where that factor exceeds 0.3 (above, x is mostly noise and
    # |H1| is a small noisy number with a Rice bias): the random error of |H1| there is
    # < 0.06 (coherence x-y > 0.4, n_d = 200), the median of 50 has sd ~0.011, so 0.05 is
    # ~4.5 sigma; the bias itself is 30 % or more.
    H1 = result["H1"].values[0, 0, 1:-1]
    strong = g_rx > 0.3
    assert strong.sum() == 50
    assert np.median(np.abs(H1 / h)[strong] / g_rx[strong]) == pytest.approx(1.0, abs=0.05)
    assert np.all(g_rx < 0.7)
    assert np.median(np.abs(H1 / h)) < 0.5


# --------------------------------------------------------------------------------------------
# estimate() and plot_estimate()
# --------------------------------------------------------------------------------------------


def test_estimate_contents_multiple_inputs(three_inputs):
    rng = np.random.default_rng(10)
    n = 20_000
    u = rng.standard_normal((3, n))
    rec = recording_layout.recording_from_arrays(
        np.arange(n) / FS,
        {"x1": u[0], "x2": u[1], "y": sg.lfilter(*PLANT, u[0]) + u[1] + 0.1 * u[2]},
        units={"x1": "N", "x2": "N", "y": "m/s2"},
    )
    result = spectral.estimate(rec, ["x1", "x2"], ["y"], nperseg=512)
    assert "H2" not in result and "Hr" not in result  # q = 2, p = 1: H2 undefined
    for name in ("H1", "Hv", "H", "ordinary_coherence", "partial_coherence",
                 "partial_coherence_order_free", "conditioned_coherence",
                 "coherent_output_spectrum", "H_magnitude_error", "H_phase_error",
                 "ordinary_coherence_error"):
        assert result[name].dims == ("output", "input", "frequency"), name
    assert result["multiple_coherence"].dims == ("output", "frequency")
    assert result["autospectrum"].dims == ("channel", "frequency")
    assert result["spectral_matrix"].dims == ("row", "column", "frequency")
    assert result.attrs["estimator"] == "H1" and result.attrs["input_order"] == "x1,x2"
    np.testing.assert_array_equal(result["H"], result["H1"])
    assert result["H1"].attrs["long_name"] == "H1 frequency response estimate"  # not shared
    assert result["H"].attrs["long_name"] == "frequency response estimate (H1)"
    n_d = result.attrs["n_d"]
    expected = uncertainty.frf_magnitude_error(result["partial_coherence_order_free"], n_d - 1)
    np.testing.assert_allclose(result["H_magnitude_error"], expected)
    assert result.attrs["coherence_significance"] == pytest.approx(
        uncertainty.coherence_significance(n_d, 0.05))
    assert str(result["H1"]["output_units"].values[0]) == "m/s2"
    with pytest.raises(ValueError, match="H2 is not defined"):
        spectral.estimate(rec, ["x1", "x2"], ["y"], nperseg=512, estimator="H2")
    with pytest.raises(ValueError, match="needs drive"):
        spectral.estimate(rec, ["x1"], ["y"], nperseg=512, estimator="Hr")


def test_plot_estimate_writes_figures(tmp_path, noisy_siso):
    result = noisy_siso[0]
    signatures = {"png": b"\x89PNG", "svg": b"<?xml", "pdf": b"%PDF"}
    for suffix, magic in signatures.items():
        path = tmp_path / f"frf.{suffix}"
        spectral_plots.plot_estimate(result, "y", "x", path)
        assert path.read_bytes().startswith(magic)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frf.pdf", "frf.png", "frf.svg"]
    with pytest.raises(LabelError, match="'y'"):
        spectral_plots.plot_estimate(result, "nope", "x", tmp_path / "bad.png")
    with pytest.raises(ValueError, match="png"):
        spectral_plots.plot_estimate(result, "y", "x", tmp_path / "bad.jpg")


# --------------------------------------------------------------------------------------------
# Recordings: building, reading, writing, bad files
# --------------------------------------------------------------------------------------------


@pytest.fixture
def small_recording():
    rng = np.random.default_rng(11)
    t = np.arange(500) / 250.0
    return recording_layout.recording_from_arrays(
        t,
        {"force": rng.standard_normal(500), "acc": rng.standard_normal(500),
         "cmd": rng.standard_normal(500)},
        units={"force": "N", "acc": "m/s2", "cmd": "V"},
        kinds={"force": "input", "acc": "output", "cmd": "drive"},
        attrs={"test": "stand run 3"},
    )


def test_recording_layout(small_recording):
    ds = small_recording
    assert ds.attrs["sampling_rate_hz"] == pytest.approx(250.0, rel=1e-14)
    assert ds["time"].attrs["units"] == "s"
    assert ds["force"].dims == ("time",) and ds["force"].attrs == {"units": "N",
                                                                   "kind": "input"}
    with pytest.raises(LabelError, match="'force'"):
        recording_layout.recording_from_arrays(ds.time, {"force": ds.force}, units={"forse": "N"})
    with pytest.raises(InputError, match="kind must be one of"):
        recording_layout.recording_from_arrays(ds.time, {"force": ds.force},
                                               kinds={"force": "sensor"})
    with pytest.raises(InputError, match="shape"):
        recording_layout.recording_from_arrays(ds.time, {"force": ds.force[:-1]})
    # A hand-made dataset is checked before use: a NaN in a channel is named, not propagated.
    broken = ds.copy(deep=True)
    broken["acc"][10] = np.nan
    with pytest.raises(InputError, match="acc: 1 value.*NaN or infinite.*sample 10"):
        welch.spectral_matrix(broken, nperseg=64)
    welch.spectral_matrix(broken, ["force", "cmd"], nperseg=64)  # unused channels don't matter


@needs_h5py
def test_netcdf_round_trip(tmp_path, small_recording):
    path = tmp_path / "run.nc"
    recordings.write_recording(small_recording, path)
    back = recordings.read_recording(path)
    xr.testing.assert_identical(back, small_recording)
    assert recordings.read_recording(path, ["acc"]).data_vars.keys() == {"acc"}


def test_csv_round_trip(tmp_path, small_recording):
    path = tmp_path / "run.csv"
    recordings.write_recording(small_recording, path)
    assert path.read_text().splitlines()[0] == "time [s],force [N],acc [m/s2],cmd [V]"
    back = recordings.read_recording(path)
    for name in ("force", "acc", "cmd"):
        np.testing.assert_array_equal(back[name].values, small_recording[name].values)  # %.17g
        assert back[name].attrs["units"] == small_recording[name].attrs["units"]
    np.testing.assert_array_equal(back.time.values, small_recording.time.values)
    assert back.attrs["sampling_rate_hz"] == small_recording.attrs["sampling_rate_hz"]


def test_csv_measured_style(tmp_path):
    # A logger's file: comments, semicolons, no units on some columns, time not from zero.
    path = tmp_path / "logger.txt"
    rows = "\n".join(f"{10 + k * 0.002:.3f};{math.sin(k):.6f};{k}" for k in range(50))
    path.write_text(f"# exported by logger\n# run 7\ntime [s];axlebox acc [m/s2];count\n{rows}\n")
    ds = recordings.read_recording(path)
    assert list(ds.data_vars) == ["axlebox acc", "count"]
    assert ds["axlebox acc"].attrs["units"] == "m/s2" and ds["count"].attrs["units"] == ""
    assert ds.attrs["sampling_rate_hz"] == pytest.approx(500.0, rel=1e-9)


def test_write_is_atomic(tmp_path, small_recording, monkeypatch):
    path = tmp_path / "run.csv"
    path.write_text("old content\n")

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savetxt", broken)
    with pytest.raises(OSError, match="disk full"):
        recordings.write_recording(small_recording, path)
    assert path.read_text() == "old content\n"  # untouched
    assert [p.name for p in tmp_path.iterdir()] == ["run.csv"]  # no temporary left
    monkeypatch.undo()
    recordings.write_recording(small_recording, path)
    assert path.read_text().startswith("time [s]")
    assert [p.name for p in tmp_path.iterdir()] == ["run.csv"]


def write_text(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "text, message",
    [
        ("t [s],a\n0,1\n0.1,2\n", "no 'time' column"),
        ("time,a\n0,1\n0.1,2\n0.3,3\n", "not uniformly sampled"),
        ("time,a\n0,1\n0.1,2\n0.1,3\n", "not strictly increasing"),
        ("time,a\n0,1\n0.1,x\n", "bad.csv:3: a: 'x' is not a number"),  # file:line: column
        ("time,a\n0,1\n0.1,\n", "empty value"),
        ("time,a\n0,1\n0.1,2,3\n", "3 values, but the header has 2"),
        ("time,a\n0,1\n0.1,nan\n", "NaN or infinite"),
        ("time [ms],a\n0,1\n1,2\n", "time must be in s"),
        ("time,a,a\n0,1,2\n1,2,3\n", "appears twice"),
        ("time,a\n", "no data rows"),
    ],
)
def test_bad_csv_files(tmp_path, text, message):
    path = write_text(tmp_path / "bad.csv", text)
    with pytest.raises(InputError, match=message) as info:
        recordings.read_recording(path)
    assert str(path) in str(info.value)


@needs_h5py
def test_bad_netcdf_files(tmp_path, small_recording):
    uneven = small_recording.assign_coords(
        time=("time", small_recording.time.values ** 1.01, {"units": "s"}))
    path = tmp_path / "uneven.nc"
    uneven.drop_attrs().to_netcdf(path, engine="h5netcdf")
    with pytest.raises(InputError, match="not uniformly sampled") as info:
        recordings.read_recording(path)
    assert str(path) in str(info.value)

    path = tmp_path / "no_time.nc"
    xr.Dataset({"a": ("sample", np.arange(5.0))}).to_netcdf(path, engine="h5netcdf")
    with pytest.raises(InputError, match="no 'time' coordinate") as info:
        recordings.read_recording(path)
    assert str(path) in str(info.value)

    path = write_text(tmp_path / "garbage.nc", "this is not HDF5")
    with pytest.raises(InputError, match="cannot be read as netCDF") as info:
        recordings.read_recording(path)
    assert str(path) in str(info.value)

    with pytest.raises(InputError, match="unknown file type"):
        recordings.read_recording(tmp_path / "run.xlsx")


@needs_h5py
def test_unknown_channel_in_file(tmp_path, small_recording):
    path = tmp_path / "run.nc"
    recordings.write_recording(small_recording, path)
    with pytest.raises(InputError, match="unknown channel 'acc2'") as info:
        recordings.read_recording(path, ["force", "acc2"])
    message = str(info.value)
    assert str(path) in message and "'force', 'acc', 'cmd'" in message


def test_unknown_channel_names_raise_label_error(small_recording):
    with pytest.raises(LabelError, match="unknown channel 'ac'.*'force', 'acc', 'cmd'"):
        welch.spectral_matrix(small_recording, ["force", "ac"], nperseg=64)
    with pytest.raises(LabelError, match="unknown input channel 'forse'"):
        spectral.estimate(small_recording, ["forse"], ["acc"], nperseg=64)
    G = welch.spectral_matrix(small_recording, nperseg=64)
    with pytest.raises(LabelError, match="unknown output channel 'y'"):
        coherence.frf_h1(G, ["force"], ["y"])
    with pytest.raises(LabelError, match="expected one of 'force', 'acc', 'cmd'"):
        coherence.conditioned_spectra(G, ["zz"])
