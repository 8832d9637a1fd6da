r"""Drive-signal iteration (time-waveform replication) on a simulated rig.

Servo-hydraulic rig controllers reproduce a measured service response on the stand by an
off-line iteration ("remote parameter control", time-waveform replication; see e.g.
A. T. Johansson, *Dynamic response reconstruction using passive components*, PhD thesis,
Chalmers University of Technology, 2012, for how rig inputs are computed and why the rig's
dynamics limit the reconstruction):

1. identify the frequency response matrix ``H(f)`` from the actuator drives ``u`` to the
   control channels ``y`` (model outputs) by a random test on the rig
   (:func:`identify_frf`: :func:`railrig.stand.randomtest.random_test` and the ``H1`` estimate of
   :func:`railrig.identification.spectral.estimate`);
2. invert it per frequency (:func:`inverse_frf`): ``H⁺ = V diag(φ(σ)) Uᴴ`` from the SVD
   ``H = U Σ Vᴴ``, the least-squares solution when channels outnumber drives and the
   minimum-norm one when drives outnumber channels, regularised by

   - ``"tsvd"``: ``φ(σ) = 1/σ`` for ``σ > ε σ_max(f)``, 0 otherwise (truncated SVD), or
   - ``"tikhonov"``: ``φ(σ) = σ / (σ² + (ε σ_max(f))²)``,

   with the stated relative level ``ε`` (``regularisation``) at each frequency; outside the
   control band ``[f_min, f_max]`` the inverse is zero;
3. first drive ``u₀ = H⁺ y*`` and iteration ``u_{k+1} = u_k + β H⁺ (y* − y_k)`` with the gain
   ``0 < β ≤ 1``, ``y_k`` the response of the (simulated) rig to ``u_k``.

Long records are filtered with the inverse as an ``N``-tap non-causal impulse response (``N``
the FFT length whose bins are the FRF's frequencies), Hann-tapered over its taps, by linear
convolution computed in overlapping frames (overlap-add); a record exactly ``N`` samples long
is one periodic frame, multiplied by ``H⁺`` bin by bin (exact at the bins).

The rig the iteration runs on may differ from the model the FRF came from (``true_rig``: a
perturbed model file or parameter set, the hydraulic actuator dynamics), its control channels
carry measurement noise, and it runs either ``"transient"`` (the drive played from rest,
exact zero-order-hold simulation, :func:`railrig.stand.recording.held_response`) or ``"periodic"``
(the drive played in a loop, the periodic steady state from the exact discrete frequency
response :func:`railrig.stand.randomtest.discrete_frequency_response` at the record's FFT bins).

What cannot be reproduced
-------------------------
Zero initial state keeps the state in the controllable subspace of the drives
(:func:`railrig.analysis.structure.controllable_subspace`), so every response lies in the range of
``[C V_c, D]`` (``V_c`` its basis) over the control channels: the part of the target outside
that range (channels scaled by their target RMS) is *structurally unreachable* and stays as
residual whatever the drive.  Per frequency, with more channels than drives, the least-squares
solution further leaves ``(I − H H⁺) Y*(f)``.  Both are computed and reported.

Per iteration the result holds the relative RMS error ``‖y* − y‖/‖y*‖`` per channel, overall
and in frequency bands (octave bands of the control band by default), and the drive RMS and
peak per actuator; for the final drive the actuator demand against its limits: stroke,
velocity (rated servo-valve flow / piston area) and force (piston area × supply pressure), with
the frequency band that carries most of a demand that passes its limit.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.signal
import xarray as xr

from ..equations.statespace import StateSpace, state_space
from ..errors import InputError, LabelError, ModelError, check_labels
from ..model import Model

__all__ = [
    "DEFAULT_MAX_ERROR",
    "DEFAULT_REGULARISATION",
    "ActuatorLimits",
    "ReplicationResult",
    "SimulatedRig",
    "target_from_recording",
    "running_target",
    "identify_frf",
    "exact_frf",
    "inverse_frf",
    "reachable_residual",
    "apply_inverse",
    "octave_bands",
    "replicate",
]

DEFAULT_REGULARISATION = 1e-2
"""ε of the iteration's inverse: singular directions weaker than 1 % of the strongest at a
frequency are damped (Tikhonov) or dropped (truncated SVD); with 1 % measurement noise a
weaker direction is mostly noise."""

DEFAULT_MAX_ERROR = 0.3
"""Largest relative random error of an identified FRF at which it is inverted (see
:func:`inverse_frf`)."""

_REACH_RTOL = 1e-8  # rank tolerance of the reachable output range, relative (as RANK_TOL)


@dataclass(frozen=True)
class ActuatorLimits:
    """Limits of the actuators, SI units.

    ``stroke`` (m, peak about the mid position), ``rated_flow`` (m³/s, of the servo-valve at
    full opening; the velocity limit is ``rated_flow / area``), ``supply_pressure`` (Pa; the
    force limit is ``area × supply_pressure``), ``area`` (m², used for ideal exciters that have
    no actuator model; hydraulic actuators use their own).  Defaults: the 100 kN class of the
    library's stand — ±0.1 m stroke, 63 l/min (1.05e-3 m³/s) valve, 21 MPa (210 bar) supply,
    40 cm² piston — engineering estimates, not values from a publication.
    """

    stroke: float = 0.1
    rated_flow: float = 1.05e-3
    supply_pressure: float = 21e6
    area: float = 4e-3

    def __post_init__(self) -> None:
        for name in ("stroke", "rated_flow", "supply_pressure", "area"):
            value = getattr(self, name)
            if not (value > 0 and math.isfinite(value)):
                raise InputError(f"actuator limit {name} must be > 0 (got {value})")


# ----------------------------------------------------------------------------- targets
def target_from_recording(recording: xr.Dataset, channels: Sequence[str] | None = None, *,
                          channel_map: Mapping[str, str] | None = None,
                          remove_mean: bool = True) -> xr.Dataset:
    """Control-channel targets from a recording
    (:func:`railrig.identification.recordings.read_recording`).

    Parameters
    ----------
    recording : xarray.Dataset
        Channels over ``time`` (s) with ``units``.
    channels : sequence of str, optional
        Model output names to control (after mapping); default every mapped channel.
    channel_map : mapping of str to str, optional
        Recording channel name → model output name; default the identity (the recording's
        channels are named after the model outputs).  Any mapping object serves, so a
        channel map read from a file plugs in here.
    remove_mean : bool
        Remove each channel's mean (offset removal; the linear model has no static part).

    Returns
    -------
    xarray.Dataset
        One variable per control channel over ``time``, ``attrs["sampling_rate_hz"]``.
    """
    names = [str(v) for v in recording.data_vars]
    mapping = dict(channel_map) if channel_map is not None else {n: n for n in names}
    missing = [k for k in mapping if k not in names]
    if missing:
        raise LabelError(f"channel map names recording channels {', '.join(map(repr, missing))}"
                         " that the recording does not have; it has "
                         + ", ".join(map(repr, names)))
    inverse = {v: k for k, v in mapping.items()}
    wanted = list(channels) if channels is not None else list(inverse)
    bad = [c for c in wanted if c not in inverse]
    if bad:
        raise LabelError(f"control channel(s) {', '.join(map(repr, bad))} not in the recording "
                         "(after the channel map); available: " + ", ".join(map(repr, inverse)))
    time = np.asarray(recording["time"].values, dtype=float)
    if time.size < 4:
        raise InputError("the target recording needs at least 4 samples")
    fs = float(recording.attrs.get("sampling_rate_hz", 1.0 / np.mean(np.diff(time))))
    out = {}
    for c in wanted:
        v = np.asarray(recording[inverse[c]].values, dtype=float)
        if remove_mean:
            v = v - v.mean()
        out[c] = ("time", v, {"units": recording[inverse[c]].attrs.get("units", "")})
    return xr.Dataset(out, coords={"time": ("time", time - time[0], {"units": "s"})},
                      attrs={"sampling_rate_hz": fs})


def running_target(model: Model, speed: float, channels: Sequence[str], *,
                   track_class: int = 5, duration: float = 20.0, fs: float = 200.0,
                   seed: int = 0) -> xr.Dataset:
    """Targets from railrig's running simulation: the stand's response to the drive that
    imitates running at ``speed`` over a track class
    (:func:`railrig.vehicle.running.running_drive`),
    simulated from rest (exact ZOH)."""
    from ..vehicle.running import running_drive
    from .recording import held_response

    drive = running_drive(model, speed, track_class=track_class, duration=duration, fs=fs,
                          seed=seed)
    system = state_space(model)
    inputs = [str(v) for v in drive.data_vars]
    sub = system.select(inputs=inputs, outputs=list(channels))
    u = np.column_stack([drive[i].values for i in inputs])
    y = held_response(sub, u, 1.0 / fs)
    time = np.arange(u.shape[0]) / fs
    return xr.Dataset({c: ("time", y[:, k], {"units": sub.output_units[k]})
                       for k, c in enumerate(channels)},
                      coords={"time": ("time", time, {"units": "s"})},
                      attrs={"sampling_rate_hz": fs, "source": "railrig running simulation",
                             "speed": speed, "track_class": track_class})


# ----------------------------------------------------------------------------- FRF
def identify_frf(rig: Model | StateSpace, drives: Sequence[str], channels: Sequence[str], *,
                 fs: float, nperseg: int, duration: float = 300.0, rms: float = 1e-3,
                 cutoff_hz: float | None = None, noise: float | Mapping[str, float] = 0.0,
                 seed: int = 0) -> xr.DataArray:
    """``H1`` estimate of the FRF drives → control channels from a simulated random test.

    Uncorrelated band-limited random drives of ``rms`` (drive unit) up to ``cutoff_hz``
    (default 0.4 fs), white measurement noise of rms ``noise`` (channel unit; a mapping by
    channel) on the control channels; segments of ``nperseg`` samples (Hann, 50 %).

    Returns
    -------
    xarray.DataArray
        Complex ``(output, input, frequency)`` at ``rfftfreq(nperseg, 1/fs)``; attrs
        ``n_d`` (averages) and the coherence-based magnitude error in ``H_magnitude_error``.
    """
    from ..identification.spectral import estimate
    from .randomtest import random_test
    from .testing import Noise, RandomExcitation, TestDescription

    levels = noise if isinstance(noise, Mapping) else {c: float(noise) for c in channels}
    desc = TestDescription(
        excited=tuple(drives), outputs=tuple(channels), measured_inputs=tuple(drives),
        sampling_rate_hz=fs, duration_s=duration,
        noise={c: Noise(level=float(v), seed=seed * 1000 + k + 1)
               for k, (c, v) in enumerate(levels.items()) if v > 0},
        excitation=RandomExcitation(cutoff_hz=cutoff_hz or 0.4 * fs, rms=rms, seed=seed),
        record_drives=False, name="replication FRF identification")
    rec = random_test(rig, desc)
    est = estimate(rec, inputs=list(drives), outputs=list(channels), nperseg=nperseg,
                   estimator="H1")
    H = est["H"].transpose("output", "input", "frequency")
    err = est["H_magnitude_error"].transpose("output", "input", "frequency")
    H = H.assign_coords(magnitude_error=(("output", "input", "frequency"),
                                         np.nan_to_num(err.values, nan=np.inf)))
    return H.assign_attrs(n_d=float(est.attrs.get("n_d", np.nan)), method="H1 random test")


def exact_frf(rig: Model | StateSpace, drives: Sequence[str], channels: Sequence[str], *,
              fs: float, n: int) -> xr.DataArray:
    """The exact FRF of the zero-order-hold discretisation at the FFT bins of ``n`` samples
    (:func:`railrig.stand.randomtest.discrete_frequency_response`); NaN (pole on the unit circle)
    becomes 0."""
    from .randomtest import discrete_frequency_response

    f = np.fft.rfftfreq(n, 1.0 / fs)
    H = discrete_frequency_response(rig, 1.0 / fs, f, inputs=list(drives),
                                    outputs=list(channels))
    return H.fillna(0.0).assign_attrs(method="exact ZOH")


def inverse_frf(H: xr.DataArray, *, method: str = "tikhonov", regularisation: float = 1e-3,
                band: tuple[float, float] | None = None,
                max_error: float = DEFAULT_MAX_ERROR) -> xr.DataArray:
    """Regularised per-frequency inverse ``H⁺`` (see the module docstring).

    Parameters
    ----------
    H : xarray.DataArray
        ``(output, input, frequency)``.
    method : {"tikhonov", "tsvd"}
    regularisation : float
        ε, relative to the largest singular value at each frequency (≥ 0).
    band : (f_min, f_max), optional
        Hz; the inverse is zero outside.  Default: every frequency.
    max_error : float
        When ``H`` carries a ``magnitude_error`` coordinate (an identified FRF, see
        :func:`identify_frf`: the normalised random error of each ``|H_oi|``), frequencies
        whose relative error of the matrix ``‖(ε_oi |H_oi|)‖_F / ‖H‖_F`` exceeds it get a
        zero inverse: the update ``β H⁺ G`` of the true FRF ``G = H (1 + δ)`` contracts
        for ``|δ| < 1/2`` at β = 1, so 0.3 (one standard deviation) keeps a 1.7σ margin.

    Returns
    -------
    xarray.DataArray
        ``(input, output, frequency)``; attrs ``method``, ``regularisation``; coordinate
        ``rank`` (singular values kept or above ε σ_max) and ``condition`` over frequency.
    """
    if method not in ("tikhonov", "tsvd"):
        raise InputError(f"inversion method '{method}': expected 'tikhonov' or 'tsvd'")
    if not regularisation >= 0:
        raise InputError(f"regularisation must be >= 0 (got {regularisation})")
    Hv = np.nan_to_num(np.asarray(H.transpose("output", "input", "frequency").values))
    f = np.asarray(H["frequency"].values, dtype=float)
    p, m, nf = Hv.shape
    inv = np.zeros((m, p, nf), dtype=complex)
    rank = np.zeros(nf, dtype=int)
    cond = np.full(nf, np.inf)
    lo, hi = band if band is not None else (-np.inf, np.inf)
    rel = np.zeros(nf)
    if "magnitude_error" in H.coords:
        # relative random error of the matrix, ‖(ε_oi |H_oi|)‖_F / ‖H‖_F per frequency
        eps_oi = np.asarray(H["magnitude_error"].transpose("output", "input", "frequency"))
        mag = np.abs(Hv)
        num = np.sqrt(np.sum((eps_oi * mag) ** 2, axis=(0, 1)))
        den = np.sqrt(np.sum(mag**2, axis=(0, 1)))
        with np.errstate(invalid="ignore", divide="ignore"):
            rel = np.where(den > 0, num / np.where(den > 0, den, 1.0), np.inf)
    for k in range(nf):
        if not lo <= f[k] <= hi or not rel[k] <= max_error:
            continue
        U, s, Vh = np.linalg.svd(Hv[:, :, k], full_matrices=False)
        if s.size == 0 or s[0] == 0:
            continue
        cut = regularisation * s[0]
        if method == "tsvd":
            keep = s > max(cut, np.finfo(float).eps * s[0] * max(p, m))
            phi = np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0)
        else:
            keep = s > np.finfo(float).eps * s[0] * max(p, m)
            phi = np.where(keep, s / (s**2 + cut**2), 0.0)
        rank[k] = int(np.sum(s > cut))
        cond[k] = s[0] / s[keep][-1]
        inv[:, :, k] = (Vh.conj().T * phi[None, :]) @ U.conj().T
    return xr.DataArray(
        inv, dims=("input", "output", "frequency"),
        coords={"input": H["input"].values, "output": H["output"].values,
                "frequency": ("frequency", f, {"units": "Hz"}),
                "rank": ("frequency", rank), "condition": ("frequency", cond)},
        attrs={"method": method, "regularisation": regularisation, "max_error": max_error,
               "band": [float(lo), float(hi)],
               "excluded_bins": int(np.sum((f >= lo) & (f <= hi) & ~(rel <= max_error)))},
        name="H_inverse")


def apply_inverse(inverse: xr.DataArray, signal: np.ndarray) -> np.ndarray:
    """Filter ``signal`` (n, n_outputs) by ``H⁺`` → (n, n_inputs).

    ``H⁺`` at the FFT bins of ``N = 2 (n_f − 1)`` samples is the DFT of an ``N``-tap impulse
    response; taken as non-causal (taps ``−N/2 … N/2 − 1``, the inverse of a rig is not
    causal) and tapered by a symmetric Hann window over the taps, it filters a long record by
    linear convolution, computed in overlapping frames (overlap-add,
    :func:`scipy.signal.oaconvolve`).  A record of exactly ``N`` samples is
    taken as one period of a periodic signal: the product with ``H⁺`` at its own bins.
    """
    Hi = np.asarray(inverse.values)
    m, p, nf = Hi.shape
    N = 2 * (nf - 1)
    x = np.asarray(signal, dtype=float)
    n = x.shape[0]
    if n == N:
        X = np.fft.rfft(x, axis=0)
        return np.fft.irfft(np.einsum("ipf,fp->fi", Hi, X), n=N, axis=0)
    if N < 4:
        raise InputError(f"the inverse FRF has {nf} frequencies; at least 3 are needed")
    taps = np.fft.fftshift(np.fft.irfft(Hi, n=N, axis=2), axes=2)  # tap −N/2 first
    # Hann taper over the taps: smooths the inverse between the FRF's bins (an untapered
    # N-tap response interpolates H⁺ like a Dirichlet kernel, wildly near resonances and
    # excluded bins); the iteration removes the bias this leaves at the bins
    taps = taps * scipy.signal.get_window("hann", N, fftbins=False)[None, None, :]
    out = np.zeros((n, m))
    for i in range(m):
        for j in range(p):
            if np.any(taps[i, j]):
                full = scipy.signal.oaconvolve(x[:, j], taps[i, j])
                out[:, i] += full[N // 2:N // 2 + n]
    return out


def reachable_residual(system: StateSpace, drives: Sequence[str], channels: Sequence[str],
                       target: np.ndarray) -> tuple[np.ndarray, int]:
    """The part of ``target`` (n, channels) outside the reachable output range.

    From the controllable subspace ``V_c`` of ``(A, B_drives)``
    (:func:`railrig.analysis.structure.controllable_subspace`): responses from rest lie in the range
    of
    ``[C V_c, D, D1]`` over the channels.  Channels are scaled by their target RMS first (so
    that the projection does not depend on their units).  Returns the residual (n, channels)
    in the channels' units and the dimension of the reachable range.
    """
    from ..analysis.controllability import controllable_subspace

    sub = system.select(inputs=list(drives), outputs=list(channels))
    nc, T, bal = controllable_subspace(sub.A, sub.B)
    Vc = bal.scale[:, None] * T[:, :nc]
    scale = np.sqrt(np.mean(np.asarray(target) ** 2, axis=0))
    scale[scale == 0] = 1.0
    R = np.hstack([sub.C @ Vc, sub.D, sub.D1]) / scale[:, None]
    if R.size == 0:
        return np.asarray(target, dtype=float).copy(), 0
    U, s, _ = np.linalg.svd(R, full_matrices=False)
    r = int(np.sum(s > _REACH_RTOL * max(s.max(initial=0.0), 1e-300)))
    Q = U[:, :r]
    z = np.asarray(target, dtype=float) / scale[None, :]
    resid = z - (z @ Q) @ Q.T
    return resid * scale[None, :], r


def octave_bands(band: tuple[float, float]) -> list[tuple[float, float]]:
    """Octave bands from ``band[0]`` (doubling) to ``band[1]``; the last one is cut there."""
    lo, hi = band
    if not 0 < lo < hi:
        raise InputError(f"band must satisfy 0 < f_min < f_max (got {lo}, {hi})")
    edges = [lo]
    while edges[-1] * 2 < hi * (1 - 1e-9):
        edges.append(edges[-1] * 2)
    edges.append(hi)
    return list(zip(edges[:-1], edges[1:], strict=True))


def _band_rms(x: np.ndarray, fs: float, bands: Sequence[tuple[float, float]]) -> np.ndarray:
    """RMS (n_bands, channels) of ``x`` (n, channels) in each band, from its FFT (Parseval)."""
    n = x.shape[0]
    X = np.fft.rfft(x, axis=0)
    f = np.fft.rfftfreq(n, 1.0 / fs)
    w = np.full(f.size, 2.0)
    w[0] = 1.0
    if n % 2 == 0:
        w[-1] = 1.0
    power = w[:, None] * np.abs(X) ** 2 / n**2
    out = np.zeros((len(bands), x.shape[1]))
    for b, (lo, hi) in enumerate(bands):
        sel = (f >= lo) & (f < hi)
        out[b] = np.sqrt(power[sel].sum(axis=0))
    return out


# ----------------------------------------------------------------------------- the rig
class SimulatedRig:
    """A rig to iterate on: a model's drives → control channels (and actuator outputs).

    Parameters
    ----------
    model : Model or StateSpace
    drives, channels : sequence of str
    fs : float
        Sampling rate, Hz (drives held over each sample).
    mode : {"transient", "periodic"}
    noise : float or mapping
        RMS of white measurement noise on the control channels (channel units).
    rng : numpy.random.Generator, optional
        Noise generator (default seeded 0).
    """

    def __init__(self, model: Model | StateSpace, drives: Sequence[str],
                 channels: Sequence[str], *, fs: float, mode: str = "transient",
                 noise: float | Mapping[str, float] = 0.0,
                 rng: np.random.Generator | None = None) -> None:
        if mode not in ("transient", "periodic"):
            raise InputError(f"rig mode '{mode}': expected 'transient' or 'periodic'")
        self.model = model
        self.system = model if isinstance(model, StateSpace) else state_space(model)
        self.drives = tuple(drives)
        self.channels = tuple(channels)
        self.fs = float(fs)
        self.mode = mode
        levels = noise if isinstance(noise, Mapping) else {c: float(noise) for c in channels}
        self.noise = np.array([float(levels.get(c, 0.0)) for c in self.channels])
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.actuators = self._actuators()
        extra = [o for a in self.actuators.values() for o in (a["stroke"], a["force"])]
        self._sub = self.system.select(inputs=list(self.drives),
                                       outputs=list(self.channels) + extra)
        self._periodic_cache: dict[int, np.ndarray] = {}

    @property
    def outputs(self) -> tuple[str, ...]:
        """The simulated outputs: the control channels, then each actuator's stroke and
        force."""
        return tuple(self._sub.outputs)

    def _actuators(self) -> dict[str, dict[str, Any]]:
        acts = {}
        model = self.model if isinstance(self.model, Model) else None
        found = (model.extensions.get("actuators") if model is not None and model.extensions
                 else None) or ()
        for a in found:
            if a.command in self.drives:
                acts[a.command] = {"name": a.name, "area": a.area,
                                   "stroke": f"{a.name}.stroke", "force": f"{a.name}.force"}
        return acts

    def respond(self, drive: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(measured channels with noise, clean outputs incl. actuator outputs), each (n, ·)."""
        u = np.asarray(drive, dtype=float)
        if self.mode == "transient":
            from .recording import held_response

            y = held_response(self._sub, u, 1.0 / self.fs)
        else:
            n = u.shape[0]
            if n not in self._periodic_cache:
                H = exact_frf(self._sub, self.drives, self._sub.outputs, fs=self.fs, n=n)
                self._periodic_cache[n] = np.asarray(H.values)
            H = self._periodic_cache[n]
            y = np.fft.irfft(np.einsum("oif,fi->fo", H, np.fft.rfft(u, axis=0)), n=n, axis=0)
        p = len(self.channels)
        measured = y[:, :p] + self.rng.standard_normal((y.shape[0], p)) * self.noise[None, :]
        return measured, y


# ----------------------------------------------------------------------------- result
@dataclass(frozen=True)
class ReplicationResult:
    """Outcome of the drive iteration.

    ``target``, ``achieved`` (last measured response), ``drive`` (last drive): Datasets over
    ``time``.  ``history``: ``error`` (iteration, channel), ``band_error`` (iteration,
    channel, band), ``clean_error`` (noise-free), ``drive_rms`` / ``drive_peak`` (iteration,
    drive).  ``demand``: per drive ``stroke`` (m), ``velocity`` (m/s), ``force`` (N, NaN for
    an ideal exciter) peaks with their limits and the band carrying most of each.
    ``unreachable``: structural residual RMS relative to the target RMS, per channel.
    """

    target: xr.Dataset
    achieved: xr.Dataset
    drive: xr.Dataset
    history: xr.Dataset
    demand: xr.Dataset
    unreachable: xr.DataArray
    least_squares_residual: xr.DataArray
    out_of_band: xr.DataArray
    noise_floor: xr.DataArray
    settings: dict[str, Any]
    warnings: tuple[str, ...] = field(default=())

    @property
    def final_error(self) -> xr.DataArray:
        return self.history["error"].isel(iteration=-1)

    def to_dict(self) -> dict[str, Any]:
        h = self.history
        its = [int(i) for i in h["iteration"].values]
        chans = [str(c) for c in h["channel"].values]
        bands = [str(b) for b in h["band"].values]
        return {
            "test": "drive iteration (time-waveform replication)", **self.settings,
            "channels": chans, "drives": [str(d) for d in h["drive"].values], "bands": bands,
            "iterations": [{
                "iteration": i,
                "error": {c: float(h["error"].sel(iteration=i, channel=c)) for c in chans},
                "clean_error": {c: float(h["clean_error"].sel(iteration=i, channel=c))
                                for c in chans},
                "band_error": {c: {b: float(h["band_error"].sel(iteration=i, channel=c,
                                                                band=b)) for b in bands}
                               for c in chans},
                "drive_rms": {str(d): float(h["drive_rms"].sel(iteration=i, drive=d))
                              for d in h["drive"].values},
                "drive_peak": {str(d): float(h["drive_peak"].sel(iteration=i, drive=d))
                               for d in h["drive"].values}} for i in its],
            "unreachable": {c: float(self.unreachable.sel(channel=c)) for c in chans},
            "least_squares_residual": {c: float(self.least_squares_residual.sel(channel=c))
                                       for c in chans},
            "out_of_band": {c: float(self.out_of_band.sel(channel=c)) for c in chans},
            "noise_floor": {c: float(self.noise_floor.sel(channel=c)) for c in chans},
            "demand": _demand_rows(self.demand),
            "warnings": list(self.warnings),
            "units": {"error": "1 (RMS of target - response over RMS of target)",
                      "drive_rms": "drive unit (m)", "drive_peak": "drive unit (m)",
                      "stroke": "m", "velocity": "m/s", "force": "N", "band": "Hz"},
        }

    def table(self) -> str:
        h = self.history
        chans = [str(c) for c in h["channel"].values]
        lines = [f"drive iteration on '{self.settings['rig']}' (FRF from "
                 f"'{self.settings['model']}', {self.settings['frf']}), gain "
                 f"{self.settings['gain']:g}, {self.settings['inversion']}", "",
                 "relative RMS error per control channel:",
                 f"{'iteration':>9} " + " ".join(f"{c[:18]:>18}" for c in chans)]
        for i in h["iteration"].values:
            lines.append(f"{int(i):9d} " + " ".join(
                f"{float(h['error'].sel(iteration=i, channel=c)):18.4g}" for c in chans))
        lines.append(f"{'floor':>9} " + " ".join(
            f"{float(self.noise_floor.sel(channel=c)):18.4g}" for c in chans))
        lines.append(f"{'unreach.':>9} " + " ".join(
            f"{float(self.unreachable.sel(channel=c)):18.4g}" for c in chans))
        lines.append(f"{'out band':>9} " + " ".join(
            f"{float(self.out_of_band.sel(channel=c)):18.4g}" for c in chans))
        last = int(h["iteration"].values[-1])
        lines += ["", f"band errors, iteration {last}:",
                  f"{'band [Hz]':>14} " + " ".join(f"{c[:18]:>18}" for c in chans)]
        for b in h["band"].values:
            lines.append(f"{str(b):>14} " + " ".join(
                f"{float(h['band_error'].sel(iteration=last, channel=c, band=b)):18.4g}"
                for c in chans))
        lines += ["", "actuator demand of the final drive (peak / limit):",
                  f"{'drive':>12} {'stroke [mm]':>16} {'velocity [m/s]':>18} "
                  f"{'force [kN]':>16}"]
        for row in _demand_rows(self.demand):
            force = ("n/a" if not math.isfinite(row["force"]) else
                     f"{row['force'] / 1e3:.3g}/{row['force_limit'] / 1e3:.3g}")
            lines.append(f"{row['drive']:>12} "
                         f"{1e3 * row['stroke']:>7.3g}/{1e3 * row['stroke_limit']:<8.3g} "
                         f"{row['velocity']:>8.3g}/{row['velocity_limit']:<9.3g} {force:>16}")
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)

    def plot(self, path: str, *, max_channels: int = 6) -> None:
        """Target vs achieved per channel (up to ``max_channels``) and error vs iteration."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from ..io import atomic_path

        chans = [str(c) for c in self.history["channel"].values][:max_channels]
        fig, axes = plt.subplots(len(chans) + 1, 1, figsize=(9, 2.2 * (len(chans) + 1)),
                                 constrained_layout=True)
        t = self.target["time"].values
        for ax, c in zip(axes[:-1], chans, strict=True):
            ax.plot(t, self.target[c].values, color="k", lw=1.0, label="target")
            ax.plot(t, self.achieved[c].values, color="tab:red", lw=0.8, alpha=0.8,
                    label="achieved")
            err = float(self.final_error.sel(channel=c))
            ax.set_title(f"{c}: final relative RMS error {err:.3g}", fontsize=9)
            ax.set_ylabel(self.target[c].attrs.get("units", ""))
            ax.legend(loc="upper right", fontsize=8)
        axes[-2].set_xlabel("time [s]")
        ax = axes[-1]
        it = self.history["iteration"].values
        for c in chans:
            ax.semilogy(it, self.history["error"].sel(channel=c).values, "o-", label=c)
            floor = float(self.noise_floor.sel(channel=c))
            if floor > 0:
                ax.axhline(floor, ls=":", color=ax.lines[-1].get_color(), lw=0.8)
        ax.set_xlabel("iteration")
        ax.set_ylabel("relative RMS error")
        ax.set_title("error vs iteration (dotted: measurement-noise floor)", fontsize=9)
        ax.legend(fontsize=7, ncol=2)
        ax.grid(True, which="both", alpha=0.3)
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, format="png")
        plt.close(fig)


def _demand_rows(demand: xr.Dataset) -> list[dict[str, Any]]:
    rows = []
    for d in demand["drive"].values:
        row: dict[str, Any] = {"drive": str(d)}
        for v in demand.data_vars:
            val = demand[v].sel(drive=d).item()
            row[str(v)] = val if isinstance(val, str) else float(val)
        rows.append(row)
    return rows


# ----------------------------------------------------------------------------- iteration
def replicate(model: Model | StateSpace, target: xr.Dataset, *,
              drives: Sequence[str] | None = None, true_rig: Model | StateSpace | None = None,
              iterations: int = 8, gain: float = 1.0, frf: xr.DataArray | str = "identify",
              nperseg: int = 1024, method: str = "tikhonov",
              regularisation: float = DEFAULT_REGULARISATION,
              band: tuple[float, float] | None = None, noise: float | Mapping = 0.0,
              identification_noise: float | Mapping | None = None,
              identification_duration: float = 300.0, identification_rms: float = 1e-3,
              mode: str = "transient", limits: ActuatorLimits | None = None,
              bands: Sequence[tuple[float, float]] | None = None, seed: int = 0,
              progress: Callable[[int, dict[str, float]], None] | None = None
              ) -> ReplicationResult:
    """Iterate drive signals until the rig reproduces ``target`` at the control channels.

    Parameters
    ----------
    model : Model or StateSpace
        The rig model the FRF is identified on (a vehicle on a stand).
    target : xarray.Dataset
        Control-channel targets over ``time`` (:func:`target_from_recording`,
        :func:`running_target`); channel names are model outputs.
    drives : sequence of str, optional
        The actuator drives (default: every input named ``rig_*``).
    true_rig : Model or StateSpace, optional
        The rig the iteration runs on (default ``model``).
    iterations : int
        Number of drive updates after the first drive (≥ 0).
    gain : float
        β, 0 < β ≤ 1 (values up to 2 are accepted; beyond 1 the iteration may overshoot).
    frf : "identify", "exact" or xarray.DataArray
        The FRF: identified by a random test on ``model`` (default; ``nperseg`` samples per
        segment), the exact ZOH FRF of ``model`` at ``nperseg`` bins, or given
        ``(output, input, frequency)`` at ``rfftfreq(N, 1/fs)``.
    method, regularisation
        As :func:`inverse_frf`.
    band : (f_min, f_max), optional
        Control band, Hz; default (2 fs/N, 0.4 fs).
    noise : float or mapping
        Measurement noise RMS on the control channels of the true rig (channel units).
    identification_noise : float or mapping, optional
        Noise in the identification test (default ``noise``).
    mode : {"transient", "periodic"}
        How the true rig plays the drive (see :class:`SimulatedRig`).
    limits : ActuatorLimits, optional
    bands : list of (f_lo, f_hi), optional
        Error bands, Hz; default :func:`octave_bands` of the control band.
    seed : int
        Seeds the identification test and the measurement noise.
    progress : callable, optional
        ``progress(iteration, {channel: error})`` after each rig run.
    """
    if target.sizes.get("time", 0) < 4:
        raise InputError("the target needs at least 4 samples over 'time'")
    fs = float(target.attrs.get("sampling_rate_hz")
               or 1.0 / float(np.mean(np.diff(target["time"].values))))
    channels = [str(c) for c in target.data_vars]
    system = model if isinstance(model, StateSpace) else state_space(model)
    if drives is None:
        drives = [i for i in system.inputs if i.startswith("rig_")]
        if not drives:
            raise ModelError(f"model '{system.name}' has no inputs named rig_*; name the "
                             "drives")
    drives = list(drives)
    check_labels("drive", drives, system.inputs)
    check_labels("control channel (model output)", channels, system.outputs)
    if int(iterations) != iterations or iterations < 0:
        raise InputError(f"iterations must be an integer >= 0 (got {iterations})")
    if not 0 < gain <= 2:
        raise InputError(f"gain must be in (0, 2] (got {gain})")
    Y = np.column_stack([target[c].values for c in channels]).astype(float)
    n = Y.shape[0]
    if isinstance(frf, str):
        if frf == "identify":
            H = identify_frf(model, drives, channels, fs=fs, nperseg=nperseg,
                             duration=identification_duration, rms=identification_rms,
                             noise=noise if identification_noise is None
                             else identification_noise, seed=seed)
        elif frf == "exact":
            H = exact_frf(model, drives, channels, fs=fs, n=nperseg)
        else:
            raise InputError(f"frf '{frf}': expected 'identify', 'exact' or an FRF array")
        frf_label = f"{H.attrs.get('method', frf)}, N = {nperseg}"
    else:
        H = frf.transpose("output", "input", "frequency").sel(output=channels, input=drives)
        frf_label = f"given, N = {2 * (H.sizes['frequency'] - 1)}"
    N = 2 * (H.sizes["frequency"] - 1)
    f_bins = np.fft.rfftfreq(N, 1.0 / fs)
    if H.sizes["frequency"] != f_bins.size or not np.allclose(H["frequency"].values, f_bins,
                                                               rtol=1e-9, atol=1e-12):
        raise InputError(f"the FRF's frequencies are not the FFT bins of {N} samples at "
                         f"{fs:g} Hz")
    if n < N:
        raise InputError(f"the target ({n} samples) is shorter than one frame ({N}); use a "
                         "shorter FRF (nperseg) or a longer target")
    if band is None:
        band = (2.0 * fs / N, 0.4 * fs)
    # channels weighted by 1/RMS of their target: the least-squares fit and the reachable
    # range do not depend on the channels' units
    target_rms = np.sqrt(np.mean(Y**2, axis=0))
    target_rms_safe = np.where(target_rms > 0, target_rms, 1.0)
    weight = 1.0 / target_rms_safe
    Hw = H * xr.DataArray(weight, dims=("output",), coords={"output": H["output"].values})
    Hinv = inverse_frf(Hw, method=method, regularisation=regularisation, band=band)
    rig = SimulatedRig(true_rig if true_rig is not None else model, drives, channels, fs=fs,
                       mode=mode, noise=noise, rng=np.random.default_rng([seed, 7]))
    bands = list(bands) if bands is not None else octave_bands(band)
    band_labels = [f"{lo:.3g}-{hi:.3g}" for lo, hi in bands]
    target_band = _band_rms(Y, fs, bands)
    target_band_safe = np.where(target_band > 0, target_band, np.nan)

    errors, clean_errors, band_errors, drive_rms, drive_peak = [], [], [], [], []
    u = apply_inverse(Hinv, Y * weight[None, :])
    measured = clean = None
    for it in range(int(iterations) + 1):
        if it > 0:
            u = u + gain * apply_inverse(Hinv, (Y - measured) * weight[None, :])
        measured, full = rig.respond(u)
        clean = full[:, :len(channels)]
        e = Y - measured
        errors.append(np.sqrt(np.mean(e**2, axis=0)) / target_rms_safe)
        clean_errors.append(np.sqrt(np.mean((Y - clean) ** 2, axis=0)) / target_rms_safe)
        band_errors.append(_band_rms(e, fs, bands) / target_band_safe)
        drive_rms.append(np.sqrt(np.mean(u**2, axis=0)))
        drive_peak.append(np.max(np.abs(u), axis=0))
        if progress is not None:
            progress(it, dict(zip(channels, map(float, errors[-1]), strict=True)))

    resid, reach_dim = reachable_residual(rig.system, drives, channels, Y)
    unreachable = np.sqrt(np.mean(resid**2, axis=0)) / target_rms_safe
    ls = _least_squares_residual(Hw, Hinv, Y * weight[None, :], band)
    outside = _out_of_band(Y, fs, band) / target_rms_safe
    floor = rig.noise / target_rms_safe
    demand, demand_warnings = _demand(rig, u, full, fs, bands, limits or ActuatorLimits())
    warn = list(demand_warnings)
    for k, c in enumerate(channels):
        if unreachable[k] > 1e-6:
            warn.append(f"{c}: {100 * unreachable[k]:.3g} % of the target RMS lies outside "
                        "the outputs the drives can reach from rest (controllable subspace): "
                        "that residual stays whatever the drive")
    err = np.array(errors)
    for k, c in enumerate(channels):
        if err.shape[0] >= 3 and err[-1, k] > err[-2, k] > err[-3, k] and err[-1, k] > 2 * (
                floor[k] + outside[k] + unreachable[k]):
            warn.append(f"{c}: the error grew over the last two iterations ({err[-3, k]:.3g} "
                        f"-> {err[-1, k]:.3g}): lower the gain or raise the regularisation")
        if outside[k] > 0.05:
            warn.append(f"{c}: {100 * outside[k]:.3g} % of the target RMS lies outside the "
                        f"control band {band[0]:.3g}-{band[1]:.3g} Hz")
    time = target["time"].values
    coords_t = {"time": ("time", time, {"units": "s"})}
    history = xr.Dataset(
        {"error": (("iteration", "channel"), np.array(errors), {"units": "1"}),
         "clean_error": (("iteration", "channel"), np.array(clean_errors), {"units": "1"}),
         "band_error": (("iteration", "band", "channel"), np.array(band_errors),
                        {"units": "1"}),
         "drive_rms": (("iteration", "drive"), np.array(drive_rms), {"units": "m"}),
         "drive_peak": (("iteration", "drive"), np.array(drive_peak), {"units": "m"})},
        coords={"iteration": np.arange(int(iterations) + 1), "channel": channels,
                "drive": drives, "band": band_labels,
                "band_low": ("band", [b[0] for b in bands], {"units": "Hz"}),
                "band_high": ("band", [b[1] for b in bands], {"units": "Hz"})})
    units = {c: target[c].attrs.get("units", "") for c in channels}
    settings = {"model": system.name, "rig": rig.system.name, "gain": float(gain),
                "iterations": int(iterations), "frf": frf_label,
                "inversion": f"{method} (epsilon = {regularisation:g} sigma_max per "
                             "frequency)",
                "control_band_hz": [float(band[0]), float(band[1])], "mode": mode,
                "sampling_rate_hz": fs, "frame_length": N, "samples": n,
                "reachable_dimension": reach_dim, "noise": rig.noise.tolist()}
    return ReplicationResult(
        target=target,
        achieved=xr.Dataset({c: ("time", measured[:, k], {"units": units[c]})
                             for k, c in enumerate(channels)}, coords=coords_t),
        drive=xr.Dataset({d: ("time", u[:, k], {"units": "m"}) for k, d in enumerate(drives)},
                         coords=coords_t, attrs={"sampling_rate_hz": fs}),
        history=history, demand=demand,
        unreachable=xr.DataArray(unreachable, dims=("channel",), coords={"channel": channels},
                                 attrs={"units": "1"}),
        least_squares_residual=xr.DataArray(ls, dims=("channel",),
                                            coords={"channel": channels}, attrs={"units": "1"}),
        out_of_band=xr.DataArray(outside, dims=("channel",), coords={"channel": channels},
                                 attrs={"units": "1"}),
        noise_floor=xr.DataArray(floor, dims=("channel",), coords={"channel": channels},
                                 attrs={"units": "1"}),
        settings=settings, warnings=tuple(warn))


def _out_of_band(Y: np.ndarray, fs: float, band) -> np.ndarray:
    """RMS of the target outside the control band (FFT of the whole record, Parseval)."""
    n = Y.shape[0]
    f = np.fft.rfftfreq(n, 1.0 / fs)
    edges = [(0.0, band[0]), (np.nextafter(band[1], np.inf), np.inf)]
    parts = _band_rms(Y, fs, [(lo, hi) for lo, hi in edges if lo < f[-1] + 1])
    return np.sqrt(np.sum(parts**2, axis=0))


def _least_squares_residual(H, Hinv, Y, band) -> np.ndarray:
    """RMS of ``(I − H H⁺)`` applied (as the drives are) to the weighted target, relative to
    its RMS, inside the control band (zero outside: that part is ``out_of_band``)."""
    Hv = np.nan_to_num(np.asarray(H.values))
    p = Hv.shape[0]
    proj = np.repeat(np.eye(p, dtype=complex)[:, :, None], Hv.shape[2], axis=2)
    proj -= np.einsum("oif,ipf->opf", Hv, np.asarray(Hinv.values))
    f = np.asarray(H["frequency"].values)
    outside = ~((f >= band[0]) & (f <= band[1]))
    proj[:, :, outside] = 0.0
    r = apply_inverse(xr.DataArray(proj, dims=("input", "output", "frequency")), Y)
    rms = np.sqrt(np.mean(Y**2, axis=0))
    return np.sqrt(np.mean(r**2, axis=0)) / np.where(rms > 0, rms, 1.0)


def _demand(rig: SimulatedRig, u: np.ndarray, full: np.ndarray, fs: float, bands, limits):
    names = list(rig.outputs)
    rows = {k: [] for k in ("stroke", "stroke_limit", "stroke_band", "velocity",
                            "velocity_limit", "velocity_band", "force", "force_limit",
                            "force_band")}
    warn = []
    for j, d in enumerate(rig.drives):
        act = rig.actuators.get(d)
        if act is not None:
            stroke = full[:, names.index(act["stroke"])]
            force = full[:, names.index(act["force"])]
            area = act["area"]
        else:
            stroke, force, area = u[:, j], None, limits.area
        velocity = np.gradient(stroke, 1.0 / fs)
        checks = [("stroke", stroke, limits.stroke, "m", "stroke"),
                  ("velocity", velocity, limits.rated_flow / area, "m/s",
                   "rated valve flow / piston area"),
                  ("force", force, limits.supply_pressure * area, "N",
                   "piston area x supply pressure")]
        for key, sig, lim, unit, why in checks:
            if sig is None:
                rows[key].append(np.nan)
                rows[f"{key}_limit"].append(lim)
                rows[f"{key}_band"].append("")
                continue
            peak = float(np.max(np.abs(sig - (sig.mean() if key == "force" else 0.0))))
            share = _band_rms(sig[:, None] - sig.mean(), fs, bands)[:, 0] ** 2
            top = int(np.argmax(share)) if share.sum() > 0 else 0
            band_label = f"{bands[top][0]:.3g}-{bands[top][1]:.3g} Hz"
            rows[key].append(peak)
            rows[f"{key}_limit"].append(lim)
            rows[f"{key}_band"].append(band_label)
            if peak > lim:
                pct = 100 * share[top] / share.sum() if share.sum() > 0 else 0.0
                warn.append(f"{d}: peak {key} {peak:.3g} {unit} exceeds the limit {lim:.3g} "
                            f"{unit} ({why}); the {band_label} band carries {pct:.0f} % of "
                            "its mean square")
    demand = xr.Dataset(
        {"stroke": ("drive", rows["stroke"], {"units": "m"}),
         "stroke_limit": ("drive", rows["stroke_limit"], {"units": "m"}),
         "stroke_band": ("drive", rows["stroke_band"]),
         "velocity": ("drive", rows["velocity"], {"units": "m/s"}),
         "velocity_limit": ("drive", rows["velocity_limit"], {"units": "m/s"}),
         "velocity_band": ("drive", rows["velocity_band"]),
         "force": ("drive", rows["force"], {"units": "N"}),
         "force_limit": ("drive", rows["force_limit"], {"units": "N"}),
         "force_band": ("drive", rows["force_band"])},
        coords={"drive": list(rig.drives)},
        attrs={"note": "peaks of the final drive; force is the dynamic part (static load "
                       "removed); ideal exciters have no force model"})
    return demand, warn
