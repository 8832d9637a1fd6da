"""The diagnostic random test and its FRF features.

Test
----
Every actuator of the stand is driven by its own band-limited Gaussian noise, the drives
mutually *uncorrelated* (:func:`railrig.stand.randomtest.band_limited_noise` with correlation
0: white sequences at the simulation rate through a Butterworth low-pass of ``order`` and
``cutoff_hz``, scaled to ``rms_m``), and the drives are recorded with the accelerations — the
random-noise test with multiple/partial coherence of the stand-test literature.  Unlike the
track replay (rear wheelsets a delayed copy of the front, coherent inputs), uncorrelated
drives let the multiple-input H1 estimator separate the contribution of each actuator.

Features
--------
From a recording: the Welch spectral matrix of drives and accelerations (Hann window,
segments of ``segment_s`` seconds, 50 % overlap;
:func:`railrig.identification.welch.spectral_matrix`), the multiple-input H1 estimate
``H = G_yu G_uu⁻¹`` per frequency bin (Bendat & Piersol, *Random Data*, 4th ed., Wiley 2010,
ch. 7, multiple-input/output relationships; computed as ``H_1ᵀ = G_xx⁻¹ G_xy`` by
:func:`railrig.identification.coherence.frf_h1`) from each actuator to each acceleration
channel, and per band ``[LO, HI)`` the complex mean of H over the bins in the band,
``H̄ = (1/M) Σ_k H(f_k)``.  Two features per (channel, actuator, band):

``frf_magnitude:CH/IN:LO-HIHz``
    ``log10 |H̄|``, H̄ in (m/s²)/m.
``frf_phase:CH/IN:LO-HIHz``
    ``arg H̄`` in rad, taken in the 2π interval centred on the nominal model's value
    (:attr:`railrig.diagnosis.features.FeatureSet.phase_reference`), so that a fault that
    shifts the phase by less than π does not wrap.

Exact route: the model's FRF (``H(j2πf)`` of the state space,
:func:`railrig.analysis.frequency.frequency_response`) smoothed around each bin by the
window's spectral kernel as the Welch estimate smooths it (:func:`expected_welch_frf`), with
the first-order-hold factor
``sinc²(f h)`` of the simulated drive (``h`` the simulation step: the FOH interpolant of a
sampled sequence has the spectrum of the samples times ``sinc²(f h)``; the recorded drive is
the sample sequence), the actuator gains and the sensor gain errors.  The anti-alias filter is
the same on every recorded channel and cancels in H.

Random-error model (per case, from the model)
---------------------------------------------
With uncorrelated output noise ``n`` (sensor noise of spectral density ``G_nn``, white over
``[0, fs/2]``) and q inputs, the error of the H1 estimate ``δH = Ĝ_nu Ĝ_uu⁻¹`` is circular
complex Gaussian with ``E|δH_oi|² = G_nn,o (G_uu⁻¹)_ii / (n_d − q + 1)`` — for independent
inputs the normalised magnitude error ``√(1 − γ²)/(|γ| √(2 (n_d − q + 1)))`` with γ² the
partial coherence of input i (Bendat & Piersol, 4th ed., ch. 9, random errors of
frequency-response estimates: ``√(1 − γ²)/(|γ| √(2 n_d))`` for one input, the partial coherence
and ``n_d − q + 1`` for one of q inputs; as in
:func:`railrig.identification.uncertainty.frf_magnitude_error`), half of ``E|δH|²`` in
magnitude and half in phase.  Sensor noise is not the only output "noise": where the FRF
changes over the window's kernel (above all a mode narrower than a bin, as the lightly damped
carbody modes of a vehicle on its stand), the windowed
output spectrum at a bin holds response to drive frequencies the windowed drive spectrum at
that bin does not carry; that part, of spectral density ``R_oj G_uu`` per drive j
(:func:`welch_frf_and_leakage`, the resolution bias of the coherence, H. Schmidt, J. Sound
Vib. 101(3), 1985, pp. 347–362), is added to ``G_nn,o``:
``E|δH_oi|² = (G_nn,o + Σ_j R_oj G_uu) (G_uu⁻¹)_ii / (n_d − q + 1)``.  ``n_d`` is Welch's
effective number of averages with overlap
(:func:`railrig.identification.welch.effective_averages`).  Over the M bins of a band
the errors of neighbouring bins are correlated by the window: the DFT
coefficients of a white process at bins ``k`` and ``k + j`` have the correlation
``ρ_j = Σ w_n² e^{−i2πjn/N} / Σ w_n²`` (Hann: ``ρ_1 = −2/3``, ``ρ_2 = 1/6``), so the products
``N U*`` of the H1 error correlate by ``ρ_j²`` and

``Var H̄ = (1/M²) [Σ_k v_k + 2 Σ_j ρ_j² Σ_k √(v_k v_{k+j})]``,  ``v_k = E|δH(f_k)|²``.

The features' standard deviations follow to first order: ``σ(log10|H̄|) = 0.4343 √(Var/2)/|H̄|``
and ``σ(arg H̄) = √(Var/2)/|H̄|`` (rad).  :func:`railrig.diagnosis.dataset.channel_check`
compares this with recorded features.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import xarray as xr

from ..errors import InputError, check_labels

if TYPE_CHECKING:
    from .faults import FaultedModel
    from .features import FeatureSet

__all__ = ["RandomDrive", "drive_psd", "band_bins", "frf_feature_names", "frf_band_means",
           "frf_features", "expected_frf", "expected_random_features",
           "expected_welch_frf", "welch_frf_and_leakage",
           "random_features_from_recording", "simulate_random_run", "window_correlation"]

LOG10E = 1.0 / math.log(10.0)


@dataclass(frozen=True)
class RandomDrive:
    """The diagnostic random test's drive: one uncorrelated band-limited noise per actuator.

    Parameters
    ----------
    rms_m : float
        Rms of each drive (in the unit of the driven input: m for displacement actuators).
    cutoff_hz : float
        -3 dB cut-off of the Butterworth shaping low-pass, Hz.
    order : int
        Order of the shaping filter.
    """

    rms_m: float = 1e-3
    cutoff_hz: float = 20.0
    order: int = 4

    def __post_init__(self) -> None:
        if not (self.rms_m > 0 and self.cutoff_hz > 0 and int(self.order) >= 1):
            raise InputError(f"random drive: rms_m and cutoff_hz must be > 0 and order >= 1, "
                             f"got {self.rms_m}, {self.cutoff_hz}, {self.order}")


def drive_psd(frequency: np.ndarray, drive: RandomDrive, rate_hz: float) -> np.ndarray:
    """One-sided PSD (unit²/Hz) of each drive at ``frequency`` (Hz):
    ``rms² |B(f)|² / ∫₀^{rate/2} |B|² df``, B the digital Butterworth at the simulation rate
    ``rate_hz`` (the drive is white noise through B, scaled to its rms)."""
    import scipy.signal

    sos = scipy.signal.butter(int(drive.order), drive.cutoff_hz, fs=rate_hz, output="sos")
    fine = np.linspace(0.0, rate_hz / 2, 20001)
    _, hf = scipy.signal.sosfreqz(sos, worN=fine, fs=rate_hz)
    power = float(np.trapezoid(np.abs(hf) ** 2, fine))
    _, h = scipy.signal.sosfreqz(sos, worN=np.asarray(frequency, float), fs=rate_hz)
    return drive.rms_m ** 2 * np.abs(h) ** 2 / power


def band_bins(frequency: np.ndarray, band: tuple[float, float]) -> np.ndarray:
    """Indices of the bins ``LO <= f < HI`` (a band owns its lower edge)."""
    f = np.asarray(frequency, float)
    return np.flatnonzero((f >= band[0] - 1e-9) & (f < band[1] - 1e-9))


def frf_feature_names(fs: FeatureSet) -> list[str]:
    """Feature names, channel-major, then drive, then band, magnitude before phase."""
    out = []
    for c in fs.channels:
        for i in fs.drives:
            for b in fs.bands:
                tag = f"{c}/{i}:{b[0]:g}-{b[1]:g}Hz"
                out += [f"frf_magnitude:{tag}", f"frf_phase:{tag}"]
    return out


def window_correlation(nperseg: int, lags: int = 3) -> np.ndarray:
    """``|ρ_j|`` for j = 1..lags: correlation of DFT coefficients j bins apart of a white
    process under the periodic Hann window of ``nperseg`` samples (module docstring)."""
    import scipy.signal

    w2 = scipy.signal.get_window("hann", nperseg) ** 2
    n = np.arange(nperseg)
    return np.array([abs(np.sum(w2 * np.exp(-2j * np.pi * j * n / nperseg))) / np.sum(w2)
                     for j in range(1, lags + 1)])


def frf_band_means(H: np.ndarray, frequency: np.ndarray, fs: FeatureSet) -> np.ndarray:
    """Complex band means ``H̄`` (channel, input, band) of ``H`` (channel, input, frequency)."""
    out = np.empty(H.shape[:2] + (len(fs.bands),), complex)
    for k, b in enumerate(fs.bands):
        sel = band_bins(frequency, b)
        if sel.size == 0:
            raise InputError(f"band {b[0]:g}-{b[1]:g} Hz holds no frequency bin of spacing "
                             f"{1 / fs.segment_s:g} Hz")
        out[..., k] = H[..., sel].mean(axis=-1)
    return out


def _band_var(v: np.ndarray, frequency: np.ndarray, fs: FeatureSet) -> np.ndarray:
    """``Var H̄`` (channel, input, band) from the bin variances ``v`` (module docstring)."""
    rho2 = window_correlation(int(round(fs.segment_s * fs.sampling_rate_hz))) ** 2
    out = np.empty(v.shape[:2] + (len(fs.bands),))
    for k, b in enumerate(fs.bands):
        vb = v[..., band_bins(frequency, b)]
        m = vb.shape[-1]
        total = vb.sum(axis=-1)
        s = np.sqrt(vb)
        for j, r2 in enumerate(rho2, start=1):
            if j < m:
                total = total + 2 * r2 * np.sum(s[..., :-j] * s[..., j:], axis=-1)
        out[..., k] = total / m ** 2
    return out


def _wrap(phase: np.ndarray, reference: np.ndarray) -> np.ndarray:
    return reference + np.angle(np.exp(1j * (phase - reference)))


def frf_features(Hbar: np.ndarray, fs: FeatureSet, sd_var: np.ndarray | None = None
                 ) -> xr.DataArray:
    """The feature vector from band means ``H̄`` (channel, input, band); with ``sd_var``
    (``Var H̄``, same shape) the modelled standard deviations as coordinate ``sd``."""
    mag = np.log10(np.maximum(np.abs(Hbar), 1e-300))
    ph = np.angle(Hbar)
    if fs.phase_reference:
        ref = np.asarray(fs.phase_reference, float).reshape(ph.shape)
        ph = _wrap(ph, ref)
    values = np.stack([mag, ph], axis=-1).ravel()
    names = frf_feature_names(fs)
    units = ["log10((m/s2)/m)", "rad"] * (values.size // 2)
    coords = {"feature": names, "units": ("feature", units)}
    if sd_var is not None:
        rel = np.sqrt(sd_var / 2) / np.maximum(np.abs(Hbar), 1e-300)
        coords["sd"] = ("feature", np.stack([LOG10E * rel, rel], axis=-1).ravel())
    return xr.DataArray(values, dims=("feature",), coords=coords,
                        attrs={"units": "per feature (see coordinate 'units')"})


def _bins(fs: FeatureSet) -> np.ndarray:
    df = 1.0 / fs.segment_s
    hi = max(b[1] for b in fs.bands)
    return np.arange(1, int(math.floor(hi / df + 1e-9)) + 1) * df


def hann_kernel(offset_hz: np.ndarray, nperseg: int, rate_hz: float) -> np.ndarray:
    """``|W(f)|² / Σ w_n²`` of the periodic Hann window of ``nperseg`` samples at ``rate_hz``,
    at frequency offsets ``offset_hz`` (Hz): ``W(θ) = ½D(θ) − ¼D(θ − 2π/N) − ¼D(θ + 2π/N)``
    with the Dirichlet kernel ``D(θ) = Σ_{n<N} e^{−iθn} = e^{−iθ(N−1)/2} sin(Nθ/2)/sin(θ/2)``,
    θ = 2π f/rate.  Over the bin grid it sums to N at any frequency
    (Σ_k |W(f − kΔf)|² = N Σ w_n², Parseval), and the expectation of a Welch estimate is
    the true spectrum smoothed by this kernel normalised to unit area (P. D. Welch, IEEE
    Trans. Audio Electroacoustics AU-15, 1967, pp. 70–73)."""
    N = int(nperseg)
    theta = 2 * np.pi * np.asarray(offset_hz, float) / rate_hz

    def dirichlet(t: np.ndarray) -> np.ndarray:
        half = np.sin(t / 2)
        small = np.abs(half) < 1e-12
        ratio = np.where(small, N, np.sin(N * t / 2) / np.where(small, 1.0, half))
        return np.exp(-1j * t * (N - 1) / 2) * ratio

    step = 2 * np.pi / N
    W = 0.5 * dirichlet(theta) - 0.25 * dirichlet(theta - step) - 0.25 * dirichlet(theta + step)
    return np.abs(W) ** 2 / (3 * N / 8)


def _fine_grid(fm: FaultedModel, fs: FeatureSet, bins: np.ndarray, reach: float
               ) -> np.ndarray:
    """Frequencies for the smoothing integral: a step of a fifth of the bin spacing (the
    Hann kernel's main lobe, four bins wide, gets 20 points), refined around every pole whose
    half-power half-width is below four steps."""
    from ..analysis.frequency import poles

    df = 1.0 / fs.segment_s
    lo, hi = max(bins[0] - reach, df / 20), bins[-1] + reach
    grid = [np.arange(lo, hi, df / 5)]
    lam = poles(fs.instrument(fm.model))
    for p in lam[lam.imag > 0]:
        f0, half = abs(p) / (2 * np.pi), abs(p.real) / (2 * np.pi)
        if lo < f0 < hi and half < 4 * df / 5:
            w = max(half, 1e-6)
            grid.append(f0 + np.concatenate([-np.geomspace(w / 20, 40 * w, 60)[::-1], [0.0],
                                             np.geomspace(w / 20, 40 * w, 60)]))
    g = np.unique(np.concatenate(grid))
    return g[(g > 0) & (g >= lo) & (g <= hi)]


def expected_welch_frf(fm: FaultedModel, fs: FeatureSet, bins: np.ndarray) -> np.ndarray:
    """What the per-bin H1 estimate tends to for long records (see
    :func:`welch_frf_and_leakage`)."""
    return welch_frf_and_leakage(fm, fs, bins)[0]


def welch_frf_and_leakage(fm: FaultedModel, fs: FeatureSet, bins: np.ndarray
                          ) -> tuple[np.ndarray, np.ndarray]:
    """What the per-bin H1 estimate tends to for long records: the cross-spectrum
    ``H(f) G_uu(f)`` and the drive spectrum ``G_uu(f)``, each smoothed by the window's kernel
    around the bin (:func:`hann_kernel`), divided (inputs uncorrelated, so column by column):
    ``H_W(f_k) = ∫ H G_uu K(f − f_k) df / ∫ G_uu K(f − f_k) df``.  This is not the FRF at
    the bin frequency where a lightly damped mode is narrower than the window (a mode of
    damping ratio 0.007 near 1.3 Hz has a half-power width of 0.02 Hz against 0.1 Hz bins):
    the point value would miss its contribution, the smoothed one keeps it.

    Also the *leakage residual* ``R_oi(f_k) = ∫|H|² G_uu K / ∫ G_uu K − |H_W(f_k)|²``
    (dimensionless, per unit drive spectrum): the part of the output's windowed spectrum at
    bin k that is not coherent with the drive's windowed spectrum there.  It is the
    resolution-bias term of the coherence of a windowed estimate (H. Schmidt, J. Sound Vib.
    101(3), 1985, pp. 347–362: with a kernel wider than a mode, ``γ² < 1`` without any
    noise); it acts on the H1 estimate like output noise of spectral density
    ``R_oi G_uu`` (module docstring).

    Returns
    -------
    (H_W, R)
        Both (channel, input, bin); H_W in (m/s²)/m, R in ((m/s²)/m)².
    """
    n = int(round(fs.segment_s * fs.sampling_rate_hz))
    df = 1.0 / fs.segment_s
    reach = 8 * df  # the Hann kernel 8 bins away is below 1e-6 of its peak
    f = _fine_grid(fm, fs, bins, reach)
    H = expected_frf(fm, fs, f)
    rate = fs.sampling_rate_hz * fs.oversample
    G = drive_psd(f, fs.random_drive, rate)
    w = np.zeros_like(f)
    w[1:] += np.diff(f) / 2
    w[:-1] += np.diff(f) / 2  # trapezoidal weights on the non-uniform grid
    K = hann_kernel(f[None, :] - bins[:, None], n, fs.sampling_rate_hz)
    K = np.where(np.abs(f[None, :] - bins[:, None]) <= reach, K, 0.0) * (G * w)[None, :]
    norm = K.sum(axis=1)[None, None, :]
    Hw = np.einsum("oif,kf->oik", H, K) / norm
    power = np.einsum("oif,kf->oik", np.abs(H) ** 2, K) / norm
    return Hw, np.maximum(power - np.abs(Hw) ** 2, 0.0)


def expected_frf(fm: FaultedModel, fs: FeatureSet, frequency: np.ndarray) -> np.ndarray:
    """The FRF a random test measures, exactly: ``g_o H_oi(j2πf) a_i sinc²(f h)``
    (channel, input, frequency), in (m/s²)/m; g the sensor gains, a the actuator gains."""
    from ..analysis.frequency import frequency_response
    from .faults import sensor_gains

    model = fs.instrument(fm.model)
    inputs = list(fs.drives)
    H = frequency_response(model, frequency, inputs=inputs, outputs=list(fs.channels)).values
    h = 1.0 / (fs.sampling_rate_hz * fs.oversample)
    cond = fm.scenario.condition
    g = sensor_gains(fs.channels, cond.gain_error, cond.seed)
    a = np.array([float(fm.input_gains.get(n, 1.0)) for n in inputs])
    return H * g[:, None, None] * a[None, :, None] * (np.sinc(frequency * h) ** 2)[None, None]


def expected_random_features(fm: FaultedModel, fs: FeatureSet, duration_s: float = math.inf,
                             *, leakage: bool = True) -> xr.DataArray:
    """Exact features of the random test and (coordinate ``sd``) their modelled random error
    for a record of ``duration_s`` seconds (module docstring); ``leakage=False`` leaves the
    leakage residual out of the error (sensor noise only: to show what it adds)."""
    import scipy.signal

    from ..identification.welch import effective_averages

    f = _bins(fs)
    H, leak = welch_frf_and_leakage(fm, fs, f)
    inputs = list(fs.drives)
    Hbar = frf_band_means(H, f, fs)
    if not math.isfinite(duration_s):
        return frf_features(Hbar, fs, np.zeros(Hbar.shape))
    rate = fs.sampling_rate_hz * fs.oversample
    nyq = fs.sampling_rate_hz / 2
    # output variance up to Nyquist: the bins, then a log-spaced tail (the drive falls as f⁻⁸)
    ft = np.concatenate([f, np.geomspace(f[-1] * 1.01, nyq, 80)])
    Ht = expected_frf(fm, fs, ft)
    # Ht carries the actuator and sensor gains: the applied drive is gain × command
    Gyy = np.einsum("oif,f->of", np.abs(Ht) ** 2, drive_psd(ft, fs.random_drive, rate))
    var_y = np.trapezoid(Gyy, ft, axis=-1)
    noise = fm.scenario.condition.noise
    Gnn = noise ** 2 * var_y / nyq  # white over [0, fs/2], one-sided
    n = int(round(fs.segment_s * fs.sampling_rate_hz))
    step = n - n // 2
    n_total = int(round(duration_s * fs.sampling_rate_hz))
    K = (n_total - n // 2) // step
    n_d = effective_averages(scipy.signal.get_window("hann", n), step, K)
    q = len(inputs)
    dof = max(n_d - q + 1, 1.0)
    Gu = drive_psd(f, fs.random_drive, rate)  # (F,), the recorded drive: commands, no gain
    # sensor noise, plus the leakage residual of every drive (all drives have the same
    # spectrum, so the residual of drive j over the drive spectrum of i is R_oj)
    leak_o = leak.sum(axis=1)[:, None, :] if leakage else 0.0
    v = (Gnn[:, None, None] / Gu[None, None, :] + leak_o) / dof * np.ones((1, q, 1))
    return frf_features(Hbar, fs, _band_var(v, f, fs))


def random_features_from_recording(recording: xr.Dataset, fs: FeatureSet, *,
                                   nperseg: int | None = None) -> xr.DataArray:
    """Features of a recorded random test (drives and accelerations; module docstring)."""
    from ..identification.coherence import frf_h1
    from ..identification.welch import spectral_matrix

    inputs = list(fs.drives)
    missing = [c for c in inputs if c not in recording.data_vars]
    if missing:
        raise InputError(f"the recording lacks the drive channel(s) {', '.join(missing)}: the "
                         "FRF features of the random test need every actuator's recorded drive "
                         "(a recording of 'railrig fault-run --drive random')")
    check_labels("channel", list(fs.channels), list(recording.data_vars))
    rate = float(recording.attrs.get("sampling_rate_hz", fs.sampling_rate_hz))
    n = int(nperseg or round(fs.segment_s * rate))
    sm = spectral_matrix(recording, inputs + list(fs.channels), nperseg=n)
    H = frf_h1(sm, inputs, list(fs.channels))
    f = np.asarray(H["frequency"].values, float)
    Hbar = frf_band_means(np.asarray(H.values), f, fs)
    return frf_features(Hbar, fs)


def simulate_random_run(fm: FaultedModel, fs: FeatureSet, *, duration_s: float = 120.0,
                        seed: int = 0) -> xr.Dataset:
    """A simulated diagnostic random test of ``fm`` (its model carrying the feature set's
    accelerometers): uncorrelated drives (:func:`railrig.stand.randomtest.band_limited_noise`)
    at ``oversample`` times the sampling rate, time simulation
    (:func:`railrig.analysis.timeresp.simulate`, FOH), the same anti-alias filter
    (Butterworth order 8 at 0.4 × the sampling rate, forwards and backwards) on every
    recorded channel, decimation, then sensor gain errors and sensor noise on the
    accelerations.  Degraded actuators (``inputs.NAME.gain``) apply ``gain × drive``; the
    recorded drive is the command.

    Returns
    -------
    xarray.Dataset
        A recording with the drives (kind ``input``, unit of the input) and the feature set's
        channels (m/s², kind ``output``); ``attrs["drive_channels"]`` lists the drives.
    """
    import scipy.signal

    from ..analysis.timeresp import simulate
    from ..identification.recording_layout import recording_from_arrays
    from ..stand.randomtest import band_limited_noise
    from .faults import sensor_gains

    R = int(fs.oversample)
    out_rate = fs.sampling_rate_hz
    rate = out_rate * R
    n = int(round(duration_s * out_rate)) * R
    inputs = list(fs.drives)
    rd = fs.random_drive
    rng = np.random.default_rng([int(seed), 7])
    u = band_limited_noise(n, rate, cutoff_hz=rd.cutoff_hz, order=rd.order, rms=rd.rms_m,
                           n_drives=len(inputs), correlation=0.0, rng=rng)
    t = np.arange(n) / rate
    applied = {name: u[:, i] * float(fm.input_gains.get(name, 1.0))
               for i, name in enumerate(inputs)}
    resp = simulate(fm.model, t, applied, outputs=list(fs.channels))
    sos = scipy.signal.butter(8, 0.4 * out_rate, fs=rate, output="sos")
    cond = fm.scenario.condition
    gains = sensor_gains(fs.channels, cond.gain_error, cond.seed)
    channels: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    kinds: dict[str, str] = {}
    for i, name in enumerate(inputs):
        channels[name] = scipy.signal.sosfiltfilt(sos, u[:, i])[::R]
        units[name] = "m"
        kinds[name] = "input"
    for c, gain in zip(fs.channels, gains, strict=True):
        y = gain * scipy.signal.sosfiltfilt(sos, np.asarray(resp.data[c].values))[::R]
        if cond.noise:
            y = y + rng.standard_normal(y.size) * cond.noise * np.std(y)
        channels[c] = y
        units[c] = "m/s2"
        kinds[c] = "output"
    return recording_from_arrays(t[::R], channels, units=units, kinds=kinds,
                                 attrs={"scenario": fm.scenario.label, "seed": int(seed),
                                        "test": "random", "drive_channels": ",".join(inputs)})
