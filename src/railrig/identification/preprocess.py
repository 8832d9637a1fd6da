"""Pre-processing of measured recordings; every step is recorded in the result's attributes.

Each function returns a new recording whose ``attrs["preprocessing"]`` lists the steps done
so far, one line each (``"detrend linear"``, ``"resample 2048 -> 512 Hz (up 1, down 4)"``, ...).

* :func:`align` puts channels with different rates and start times on one time grid:
  every channel is resampled to the common rate with the polyphase anti-alias filter of
  ``scipy.signal.resample_poly`` (a Kaiser-windowed FIR low-pass at the lower Nyquist
  frequency, β = 5), a start time that is not on the grid is reached by a band-limited
  fractional delay (a linear phase ``exp(−j ω τ)`` applied to the even extension of the
  record, which has no jump at the wrap), and the record is cut to the span all channels
  cover.
* :func:`detrend` removes the mean or a least-squares line per channel.
* :func:`band_limit` applies a zero-phase Butterworth band-pass (``scipy.signal.sosfiltfilt``).
* :func:`clipped_samples` finds samples at the channel's extreme value in runs of
  ``min_run`` or more (a saturated amplifier or ADC holds its limit).
* :func:`fill_gaps` handles NaN (drop-outs): an error naming channel and sample, or an
  explicit policy (``"linear"`` interpolation, ``"zero"``).

Reference for the resampling filter: scipy.signal.resample_poly documentation; P. P.
Vaidyanathan, *Multirate Systems and Filter Banks*, Prentice Hall 1993, ch. 4 (polyphase
interpolation and decimation).
"""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction

import numpy as np
import scipy.signal
import xarray as xr

from ..errors import InputError, Problem
from .recording_layout import recording_from_arrays

__all__ = ["FILL_POLICIES", "align", "detrend", "band_limit", "resample", "clipped_samples",
           "fill_gaps", "resample_values", "delay_values"]

FILL_POLICIES: tuple[str, ...] = ("linear", "zero")
#: Rates closer than this (relative) are the same rate.
_RATE_TOLERANCE = 1e-9


def record_step(rec: xr.Dataset, step: str) -> xr.Dataset:
    rec.attrs["preprocessing"] = "\n".join(
        [s for s in str(rec.attrs.get("preprocessing", "")).split("\n") if s] + [step])
    return rec


def _ratio(rate_from: float, rate_to: float, where: str) -> tuple[int, int]:
    frac = Fraction(rate_to / rate_from).limit_denominator(1000)
    if abs(float(frac) * rate_from - rate_to) > 1e-9 * rate_to:
        raise InputError([Problem(where, f"cannot resample {rate_from:g} Hz to {rate_to:g} Hz "
                                  "with a ratio of integers up to 1000")])
    return frac.numerator, frac.denominator


def resample_values(values: np.ndarray, rate_from: float, rate_to: float,
                    where: str = "") -> tuple[np.ndarray, int, int]:
    """Resample one channel with ``scipy.signal.resample_poly``; (values, up, down)."""
    if abs(rate_from - rate_to) <= _RATE_TOLERANCE * rate_to:
        return np.asarray(values, dtype=float), 1, 1
    up, down = _ratio(rate_from, rate_to, where)
    return scipy.signal.resample_poly(values, up, down, padtype="line"), up, down


def delay_values(values: np.ndarray, samples: float) -> np.ndarray:
    """``values`` delayed by a fraction of a sample (band-limited; see the module docstring).

    ``out[k] ≈ x(k − samples)``; for ``samples`` < 0 the record is advanced.
    """
    x = np.asarray(values, dtype=float)
    n = x.size
    ext = np.concatenate([x, x[::-1]])
    spectrum = np.fft.rfft(ext)
    k = np.arange(spectrum.size)
    spectrum *= np.exp(-2j * np.pi * k * samples / ext.size)
    if ext.size % 2 == 0:
        spectrum[-1] = spectrum[-1].real * np.cos(np.pi * samples)
    return np.fft.irfft(spectrum, ext.size)[:n]


def align(channels: Sequence, kinds: Sequence[str | None] | None = None, *,
          rate_hz: float | None = None, source: str | None = None) -> xr.Dataset:
    """One recording from channels of possibly different rates and start times.

    Parameters
    ----------
    channels : sequence of RawChannel
        The channels (:class:`railrig.identification.formats.RawChannel`), units as they are.
    kinds : sequence of str or None, optional
        Channel kind of each (``input``, ``output``, ``drive`` or None).
    rate_hz : float, optional
        Common rate (Hz); default the highest rate of the channels.
    source : str, optional
        File name for messages.

    Returns
    -------
    xarray.Dataset
        The recording (:mod:`railrig.identification.recordings` layout), time starting at the latest
        start.

    Raises
    ------
    InputError
        If the channels do not overlap in time, or a rate ratio is not rational.
    """
    kinds = list(kinds) if kinds is not None else [None] * len(channels)
    rate = float(rate_hz) if rate_hz is not None else max(c.rate_hz for c in channels)
    steps: list[str] = []
    series = []
    for ch in channels:
        values, up, down = resample_values(ch.values, ch.rate_hz, rate,
                                           f"channel '{ch.name}'")
        if (up, down) != (1, 1):
            steps.append(f"resample '{ch.name}' {ch.rate_hz:g} -> {rate:g} Hz (resample_poly "
                         f"up {up}, down {down})")
        series.append(values)
    start = max(c.start_s for c in channels)
    ends = [c.start_s + v.size / rate for c, v in zip(channels, series, strict=True)]
    end = min(ends)
    n = int(np.floor((end - start) * rate + 1e-9))
    if n < 2:
        raise InputError("the channels do not overlap in time (latest start "
                         f"{start:g} s, earliest end {end:g} s)", source=source)
    data = {}
    for ch, values in zip(channels, series, strict=True):
        offset = (start - ch.start_s) * rate
        whole = int(np.floor(offset + 1e-9))
        frac = offset - whole
        if frac > 1e-9:
            values = delay_values(values, -frac)
            steps.append(f"advance '{ch.name}' by {offset / rate:.6g} s onto the common grid "
                         f"({whole} samples and a band-limited fraction {frac:.4f})")
        if whole or values.size != n:
            steps.append(f"cut '{ch.name}' to {start:g} s .. {start + n / rate:g} s")
        data[ch.name] = values[whole:whole + n]
    units = {c.name: c.unit for c in channels}
    kind_map = {c.name: k for c, k in zip(channels, kinds, strict=True) if k}
    time = start + np.arange(n) / rate
    rec = recording_from_arrays(time, data, units, kind_map)
    for ch in channels:
        rec[ch.name].attrs.update({k: v for k, v in ch.attrs.items()
                                   if isinstance(v, (str, int, float))})
        rec[ch.name].attrs["file_rate_hz"] = float(ch.rate_hz)
    for step in steps:
        record_step(rec, step)
    return rec


def detrend(rec: xr.Dataset, kind: str = "constant") -> xr.Dataset:
    """Remove each channel's mean (``"constant"``) or least-squares line (``"linear"``)."""
    if kind not in ("constant", "linear"):
        raise InputError(f"kind must be 'constant' or 'linear', got {kind!r}")
    out = rec.copy(deep=True)
    for name in out.data_vars:
        out[name].values = scipy.signal.detrend(out[name].values, type=kind)
    return record_step(out, f"detrend {kind}")


def band_limit(rec: xr.Dataset, low_hz: float | None = None, high_hz: float | None = None,
               *, order: int = 4) -> xr.Dataset:
    """Zero-phase Butterworth band-pass (or low-/high-pass) of every channel.

    ``sosfiltfilt`` runs the filter forwards and backwards: no phase shift, magnitude
    |H|² of the order-``order`` Butterworth filter.
    """
    fs = float(rec.attrs["sampling_rate_hz"])
    if low_hz is None and high_hz is None:
        return rec
    for f in (low_hz, high_hz):
        if f is not None and not 0 < f < fs / 2:
            raise InputError(f"band limit {f:g} Hz must lie between 0 and the Nyquist "
                             f"frequency {fs / 2:g} Hz")
    if low_hz is not None and high_hz is not None:
        sos = scipy.signal.butter(order, [low_hz, high_hz], "bandpass", fs=fs, output="sos")
    elif low_hz is not None:
        sos = scipy.signal.butter(order, low_hz, "highpass", fs=fs, output="sos")
    else:
        sos = scipy.signal.butter(order, high_hz, "lowpass", fs=fs, output="sos")
    out = rec.copy(deep=True)
    for name in out.data_vars:
        out[name].values = scipy.signal.sosfiltfilt(sos, out[name].values)
    return record_step(out, f"band {low_hz or 0:g} .. {high_hz or fs / 2:g} Hz (Butterworth "
                      f"order {order}, zero phase)")


def resample(rec: xr.Dataset, rate_hz: float) -> xr.Dataset:
    """Every channel resampled to ``rate_hz`` (anti-alias polyphase filter)."""
    from .formats import RawChannel

    fs = float(rec.attrs["sampling_rate_hz"])
    t0 = float(rec["time"].values[0])
    channels = [RawChannel(str(n), np.asarray(v.values, dtype=float), fs, t0,
                           str(v.attrs.get("units", "")), attrs=dict(v.attrs))
                for n, v in rec.data_vars.items()]
    kinds = [rec[c.name].attrs.get("kind") for c in channels]
    out = align(channels, kinds, rate_hz=rate_hz)
    out.attrs = {**rec.attrs, "sampling_rate_hz": out.attrs["sampling_rate_hz"],
                 "preprocessing": rec.attrs.get("preprocessing", "")}
    up, down = _ratio(fs, rate_hz, "recording")
    return record_step(out, f"resample {fs:g} -> {rate_hz:g} Hz (resample_poly up {up}, "
                      f"down {down})")


def clipped_samples(values: np.ndarray, min_run: int = 3) -> int:
    """Number of samples in runs of ``min_run`` or more equal values at the record's max or min.

    A clipped (saturated) signal holds its limit for several samples; an unclipped analogue
    signal reaches its extreme in one sample.
    """
    x = np.asarray(values, dtype=float)
    total = 0
    for extreme in (np.nanmax(x), np.nanmin(x)):
        at = x == extreme
        if not at.any():
            continue
        edges = np.diff(np.concatenate([[0], at.astype(int), [0]]))
        starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        runs = stops - starts
        total += int(runs[runs >= min_run].sum())
    return total


def fill_gaps(values: np.ndarray, policy: str | None, where: str,
              source: str | None = None) -> tuple[np.ndarray, int]:
    """(values, number filled): NaN samples filled by ``policy``, or a InputError if None."""
    x = np.asarray(values, dtype=float).copy()
    bad = ~np.isfinite(x)
    if not bad.any():
        return x, 0
    first = int(np.flatnonzero(bad)[0])
    if policy is None:
        raise InputError([Problem(where, f"{int(bad.sum())} sample(s) are NaN or infinite "
                                  f"(drop-outs), the first at sample {first}; choose a fill "
                                  f"policy ({', '.join(FILL_POLICIES)}) or cut the record",
                                  source)])
    if policy not in FILL_POLICIES:
        raise InputError(f"fill policy must be one of {', '.join(FILL_POLICIES)}, got "
                         f"{policy!r}", source=source)
    if bad.all():
        raise InputError([Problem(where, "every sample is NaN", source)])
    if policy == "zero":
        x[bad] = 0.0
    else:
        k = np.arange(x.size)
        x[bad] = np.interp(k[bad], k[~bad], x[~bad])
    return x, int(bad.sum())
