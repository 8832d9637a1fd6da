"""Welch estimate of the cross-spectral density matrix of a recording.

The first step of every spectral estimate of railrig: the one-sided Welch matrix of all the
channels used, and the accessors the estimators (:mod:`railrig.identification.coherence`) read
it through.  The recordings (an :class:`xarray.Dataset` over ``time``, one variable per channel
with ``units`` and ``kind``) are described in :mod:`railrig.identification.recordings`.

Convention
----------
Spectra are one-sided Welch estimates in the convention of Bendat & Piersol,

.. math:: G_{ab}(f) = \\frac{2}{T} E[A^*(f) B(f)],

which is exactly what ``scipy.signal.csd(a, b)`` returns: in :func:`spectral_matrix` the
element ``(row=a, column=b)`` is :math:`G_{ab}`, in (unit of a)·(unit of b)/Hz.  The formula
and its relation to the :math:`S_{ab} = E[a b^H]` of :mod:`railrig.analysis.stochastic` are
restated in ``docs/theory/spectral-densities.md``.

Auto-spectrum values below :data:`NOISE_FLOOR` of the channel's largest value are rounding noise
(such as the 0 Hz bin after removing the mean with a rectangular window); estimators return NaN
there, and where a matrix to be inverted, scaled to unit diagonal, has a reciprocal condition
number below :data:`SINGULAR_RCOND`.

Reference: J. S. Bendat and A. G. Piersol, *Random Data: Analysis and Measurement Procedures*,
4th ed., Wiley, 2010, chapter 11 (the Welch procedure); P. D. Welch, IEEE Trans. Audio
Electroacoust. 15 (1967) 70-73.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
import scipy.fft
import scipy.signal
import xarray as xr

from ..errors import InputError, check_labels
from .recording_layout import recording_problems

__all__ = [
    "NOISE_FLOOR",
    "SINGULAR_RCOND",
    "spectral_matrix",
    "effective_averages",
    "channel_names",
    "channel_indices",
    "matrix_block",
    "auto_spectra",
    "above_noise",
    "carried_attrs",
    "as_labels",
]

_EPS = float(np.finfo(float).eps)
#: Auto-spectrum values below this fraction of the channel's largest value are rounding noise.
NOISE_FLOOR = (1e4 * _EPS) ** 2
#: Matrices (scaled to unit diagonal) with a smaller reciprocal condition number are singular.
SINGULAR_RCOND = 1e3 * _EPS


ArrayLike = Any  # numpy.typing.ArrayLike, kept light for the docs


# --------------------------------------------------------------------------------------------
# Spectral matrix
# --------------------------------------------------------------------------------------------


def _sampling_rate(recording: xr.Dataset) -> float:
    """Sampling rate (Hz) of a checked recording: the attribute, else from the time steps."""
    rate = recording.attrs.get("sampling_rate_hz")
    if rate is not None:
        return float(rate)
    time = np.asarray(recording["time"].values, dtype=float)
    return float((time.size - 1) / (time[-1] - time[0]))


def effective_averages(window: ArrayLike, step: int, n_segments: int) -> float:
    """Effective number of independent averages of a Welch estimate with overlap.

    Welch (1967): overlapping segments are correlated, so the variance of an auto-spectrum
    estimate of Gaussian noise (locally white over the window's bandwidth) is
    :math:`G^2/n_d` with

    .. math:: n_d = \\frac{K}{1 + 2\\sum_{m=1}^{K-1}(1 - m/K)\\,\\rho(m s)^2},
              \\qquad \\rho(l) = \\frac{\\sum_n w_n w_{n+l}}{\\sum_n w_n^2},

    K segments, step ``s`` samples.  Without overlap :math:`n_d = K`; for a Hann window
    with 50 % overlap :math:`\\rho = 1/6` and :math:`n_d \\approx 0.95 K`.

    Parameters
    ----------
    window : array_like, shape (nperseg,)
        The window samples.
    step : int
        Samples between segment starts (nperseg - noverlap).
    n_segments : int
        Number of segments K.

    Returns
    -------
    float
        The effective number of averages n_d.
    """
    w = np.asarray(window, dtype=float)
    norm = float(np.sum(w * w))
    total = 1.0
    for m in range(1, n_segments):
        lag = m * step
        if lag >= w.size:
            break
        rho = float(np.sum(w[:-lag] * w[lag:])) / norm
        total += 2.0 * (1.0 - m / n_segments) * rho * rho
    return n_segments / total


def _window_name(window: Any) -> str:
    if isinstance(window, str):
        return window
    if isinstance(window, tuple):
        return ",".join(str(w) for w in window)
    return "custom"


def spectral_matrix(
    recording: xr.Dataset,
    channels: Sequence[str] | None = None,
    *,
    nperseg: int,
    window: str | tuple | ArrayLike = "hann",
    overlap: float = 0.5,
    detrend: Literal["constant", "linear"] | bool | None = "constant",
) -> xr.DataArray:
    """One-sided Welch cross-spectral density matrix of a recording's channels.

    Element ``(row=a, column=b)`` is :math:`G_{ab}(f) = (2/T) E[A^*(f) B(f)]` (Bendat &
    Piersol), exactly ``scipy.signal.csd(a, b, fs, window, nperseg, noverlap, detrend=...)``
    with ``noverlap = floor(overlap * nperseg)``; the 0 Hz and (even ``nperseg``) Nyquist
    bins are not doubled.  All channels' segments are transformed in one FFT and the matrix
    is formed by one ``einsum``.

    Parameters
    ----------
    recording : xarray.Dataset
        A recording (layout of :mod:`railrig.identification.recordings`).
    channels : sequence of str, optional
        Channels to include, in this order.  Default: all data variables.
    nperseg : int
        Samples per segment; the frequency spacing is ``sampling_rate_hz / nperseg`` (Hz).
    window : str, tuple or array_like, optional
        Window, as for ``scipy.signal.get_window`` (periodic), or its samples.
    overlap : float, optional
        Fraction of a segment shared by consecutive segments, 0 <= overlap < 1.
    detrend : {"constant", "linear"} or False, optional
        Removed from each segment before windowing; False (or None) for nothing.

    Returns
    -------
    xarray.DataArray
        Complex, dims ``("row", "column", "frequency")``, coordinates ``row``/``column``
        (channel names), ``row_units``/``column_units`` and ``frequency`` (Hz); units
        (row unit)·(column unit)/Hz.  Attributes: ``n_segments``; ``n_d``, the effective
        number of averages allowing for overlap (:func:`effective_averages`), which is what
        the random-error formulas need; ``window``; ``nperseg``; ``noverlap``; ``overlap``;
        ``detrend``; ``sampling_rate_hz``; ``frequency_spacing_hz``;
        ``resolution_bandwidth_hz`` (the window's noise-equivalent bandwidth
        :math:`B_e = f_s \\sum w^2/(\\sum w)^2`, Hz); ``segment_duration_s``; ``convention``.

    Raises
    ------
    LabelError
        If a channel is not in the recording (listing the valid ones).
    InputError
        If ``nperseg``, ``overlap`` or the window do not fit the recording.
    """
    valid = [str(v) for v in recording.data_vars]
    names = valid if channels is None else [str(c) for c in channels]
    check_labels("channel", names, valid)
    if len(set(names)) != len(names):
        raise InputError(f"channels must be distinct, got {names}")
    if not names:
        raise InputError("no channels")
    problems = recording_problems(recording[names], None)
    if problems:
        raise InputError(problems)
    fs = _sampling_rate(recording)
    data = np.stack([np.asarray(recording[n].values, dtype=float) for n in names])
    n_samples = data.shape[1]
    nperseg = int(nperseg)
    if not 2 <= nperseg <= n_samples:
        raise InputError(f"nperseg must be between 2 and the record length {n_samples}, "
                         f"got {nperseg}")
    if not 0.0 <= overlap < 1.0:
        raise InputError(f"overlap must be in [0, 1), got {overlap}")
    noverlap = int(math.floor(overlap * nperseg))
    if noverlap >= nperseg:  # pragma: no cover - floor(overlap*n) < n for overlap < 1
        noverlap = nperseg - 1
    step = nperseg - noverlap
    if isinstance(window, (str, tuple)):
        win = scipy.signal.get_window(window, nperseg)
    else:
        win = np.asarray(window, dtype=float)
        if win.shape != (nperseg,):
            raise InputError(f"window must have {nperseg} samples, got shape {win.shape}")
    n_segments = (n_samples - noverlap) // step

    segments = np.lib.stride_tricks.sliding_window_view(data, nperseg, axis=-1)[:, ::step]
    segments = segments[:, :n_segments]
    if detrend is None or detrend is False:
        detrend_name = "none"
    elif detrend in ("constant", "linear"):
        segments = scipy.signal.detrend(segments, type=detrend, axis=-1)
        detrend_name = str(detrend)
    else:
        raise InputError(f"detrend must be 'constant', 'linear' or False, got {detrend!r}")
    spectra = scipy.fft.rfft(segments * win, n=nperseg, axis=-1)  # (channel, segment, f)
    # Frequency-major layout makes the einsum a batch of matrix products (much faster).
    spectra = np.ascontiguousarray(np.moveaxis(spectra, -1, 0))  # (f, channel, segment)
    scale = 1.0 / (fs * float(np.sum(win * win)) * n_segments)
    G = np.einsum("fas,fbs->abf", spectra.conj(), spectra, optimize=True) * scale
    if nperseg % 2:
        G[..., 1:] *= 2.0
    else:
        G[..., 1:-1] *= 2.0
    frequency = scipy.fft.rfftfreq(nperseg, 1.0 / fs)
    units = [str(recording[n].attrs.get("units", "")) for n in names]
    return xr.DataArray(
        G,
        dims=("row", "column", "frequency"),
        coords={
            "row": names,
            "column": names,
            "frequency": ("frequency", frequency, {"units": "Hz"}),
            "row_units": ("row", units),
            "column_units": ("column", units),
        },
        name="spectral_matrix",
        attrs={
            "long_name": "one-sided cross-spectral density matrix",
            "convention": "G_ab = (2/T) E[conj(A) B] at (row=a, column=b), as scipy.signal.csd",
            "units": "(row unit)*(column unit)/Hz",
            "n_segments": int(n_segments),
            "n_d": float(effective_averages(win, step, n_segments)),
            "window": _window_name(window),
            "nperseg": nperseg,
            "noverlap": noverlap,
            "overlap": noverlap / nperseg,
            "detrend": detrend_name,
            "sampling_rate_hz": fs,
            "frequency_spacing_hz": fs / nperseg,
            "resolution_bandwidth_hz": fs * float(np.sum(win * win)) / float(np.sum(win)) ** 2,
            "segment_duration_s": nperseg / fs,
        },
    )


def channel_names(spectra: xr.DataArray) -> list[str]:
    """The channel names of a spectral matrix, in its row order."""
    return [str(v) for v in spectra["row"].values]


def channel_indices(spectra: xr.DataArray, names: Sequence[str], kind: str) -> list[int]:
    """Row positions of the channels ``names`` (``kind``: "input", "output", ... for the
    messages); they must be given, distinct and in the matrix (else InputError, LabelError)."""
    names = [str(n) for n in names]
    if not names:
        raise InputError(f"no {kind} channels given")
    if len(set(names)) != len(names):
        raise InputError(f"{kind} channels must be distinct, got {names}")
    return check_labels(f"{kind} channel", names, channel_names(spectra))


def matrix_block(spectra: xr.DataArray, rows: list[int], cols: list[int]) -> np.ndarray:
    """The (frequency, row, column) block of the spectral matrix."""
    G = spectra.values
    return np.moveaxis(G[np.ix_(rows, cols)], -1, 0)


def auto_spectra(spectra: xr.DataArray) -> np.ndarray:
    """Auto-spectra (channel, frequency), real."""
    return np.real(np.einsum("iif->if", spectra.values))


def above_noise(spectra: xr.DataArray) -> np.ndarray:
    """(channel, frequency): True where the auto-spectrum is above rounding noise."""
    auto = auto_spectra(spectra)
    peak = np.max(auto, axis=-1, keepdims=True)
    return (auto > NOISE_FLOOR * peak) & (peak > 0)


def carried_attrs(spectra: xr.DataArray) -> dict[str, Any]:
    """The attributes of a spectral matrix that every estimate made from it carries
    (``n_d``, window, resolution bandwidth, ...)."""
    keys = ("n_d", "n_segments", "window", "nperseg", "noverlap", "detrend",
            "sampling_rate_hz", "resolution_bandwidth_hz", "frequency_spacing_hz")
    return {k: spectra.attrs[k] for k in keys if k in spectra.attrs}


def as_labels(names: Sequence[str] | str) -> list[str]:
    """A channel name or a sequence of them as a list of str."""
    return [names] if isinstance(names, str) else [str(n) for n in names]
