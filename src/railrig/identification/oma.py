"""Output-only (operational) modal identification: FDD, EFDD and covariance-driven SSI.

On track or in service the responses are measured but the excitation is not.  Under broadband
excitation the output correlations and spectra carry the modes:

Covariance-driven stochastic subspace identification (SSI-cov)
    Peeters & De Roeck (1999), Reference-based stochastic subspace identification for
    output-only modal analysis, *Mechanical Systems and Signal Processing* 13(6), 855-878.
    With ``l`` channels ``y_k`` sampled at ``Δt`` and the output covariances

    .. math:: R_j = \\frac{1}{N - j} \\sum_{k=0}^{N-j-1} y_{k+j}\\, y_k^T
              = C A^{j-1} G \\quad (j \\ge 1),

    the block Hankel matrix of ``i`` block rows and columns, block ``(r, c)`` = ``R_{r+c+1}``,
    factors as ``H = O Γ`` (observability times reversed controllability).  Its SVD
    ``H = U S V^T`` truncated to order ``n`` gives ``O = U_n S_n^{1/2}``, ``C`` = the first
    ``l`` rows of ``O`` and ``A = O_↑^+ O_↓`` (``O`` without its last / first block row).
    The eigenvalues ``μ`` of ``A`` are the discrete poles: ``λ = ln(μ)/Δt``,
    ``f = |λ|/2π`` (Hz), ``ζ = −Re λ/|λ|``; the (unscaled) shapes are ``φ = C ψ``.

Stabilisation diagram and mode selection
    The poles of orders ``n = 2, 4, …`` are compared with those of the previous order; a pole
    is *stable* when some pole of the previous order is within 1 % in frequency, 5 % in
    damping and has MAC > 0.98 (the usual criteria of stabilisation diagrams, Peeters & De Roeck
    1999; Brincker & Ventura 2015).  Physical poles only: ``0 < ζ < 0.2`` and ``0 < f < f_s/2``.
    Modes are the clusters of stable poles (frequency within 1 % of the cluster's median,
    MAC > 0.9 with its first pole) present in at least half the orders (automated selection
    in the spirit of Magalhães, Cunha & Caetano 2009 and Reynders, Houbrechts & De Roeck
    2012).  The mode's frequency and damping are the cluster's median.

Uncertainty
    Batch means: the record is cut into ``n_blocks`` equal blocks, each identified at the
    highest order, each mode paired with the nearest block pole (MAC > 0.8); the standard
    error of the full-record value is the standard deviation over the blocks divided by
    √n_blocks.  (Reynders, Pintelon & De Roeck 2008, *MSSP* 22(4), 948-969, propagate the
    same block scatter of the covariances linearly; this is its non-linear resampling form.)

Frequency-domain decomposition (FDD) and enhanced FDD (EFDD)
    Brincker, Zhang & Andersen (2001), Modal identification of output-only systems using
    frequency domain decomposition, *Smart Materials and Structures* 10, 441-445; Brincker,
    Ventura & Andersen (2001), Damping estimation by frequency domain decomposition,
    *IMAC XIX*.  At each frequency the output spectral matrix ``S_yy(f) = E[y y^H]`` is
    decomposed ``S = U Σ U^H``; near a mode the first singular value peaks and ``u_1`` is the
    shape.  EFDD keeps the singular-value "bell" around the peak where MAC(u_1(f),
    u_1(peak)) > 0.8 (made symmetric about the peak, the narrower side setting the width),
    transforms it back to time (an SDOF correlation function, zero-padded 16 times), and
    takes the damped frequency from its zero crossings and the logarithmic decrement ``δ``
    from its extremes between 90 % and 20 % of the first: ``ζ = δ / √(4π² + δ²)``,
    ``f_n = f_d / √(1 − ζ²)``.

Textbook: R. Brincker and C. E. Ventura, *Introduction to Operational Modal Analysis*, Wiley,
2015 (its chapters on stochastic subspace identification, frequency-domain
decomposition and mode selection).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.signal
import xarray as xr

from ..errors import AnalysisError, InputError, check_labels

__all__ = ["STABILITY", "SSIResult", "mac", "ssi_cov", "fdd", "plot_stabilisation", "plot_fdd"]

#: Stabilisation criteria: relative frequency change, relative damping change, 1 − MAC.
STABILITY = {"frequency": 0.01, "damping": 0.05, "mac": 0.02}


def mac(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Modal assurance criterion ``|a^H b|² / ((a^H a)(b^H b))`` between columns of a and b.

    Allemang & Brown (1982), A correlation coefficient for modal vector analysis, *Proc. 1st
    IMAC*, 110-116.  ``a`` (n, p), ``b`` (n, q) → (p, q), each in [0, 1].
    """
    a = np.atleast_2d(np.asarray(a, dtype=complex).T).T
    b = np.atleast_2d(np.asarray(b, dtype=complex).T).T
    num = np.abs(a.conj().T @ b) ** 2
    den = np.outer(np.sum(np.abs(a) ** 2, axis=0), np.sum(np.abs(b) ** 2, axis=0))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / den, 0.0)


def _normalise_shape(phi: np.ndarray) -> np.ndarray:
    """Scale to the largest component = 1 (real)."""
    k = int(np.argmax(np.abs(phi)))
    return phi / phi[k]


def _data(recording: xr.Dataset, channels: Sequence[str] | None) -> tuple[np.ndarray, list]:
    names = [str(n) for n in recording.data_vars] if channels is None else list(channels)
    check_labels("channel", names, [str(n) for n in recording.data_vars])
    y = np.stack([np.asarray(recording[n].values, dtype=float) for n in names])
    y = y - y.mean(axis=1, keepdims=True)
    return y, names


def _hankel(y: np.ndarray, block_rows: int) -> np.ndarray:
    """The block Hankel matrix of output covariances R_1 … R_{2i−1} (module docstring)."""
    l, n = y.shape
    lags = 2 * block_rows
    if n <= lags:
        raise AnalysisError(f"the record ({n} samples) is too short for {block_rows} block "
                            "rows")
    nfft = int(2 ** np.ceil(np.log2(2 * n)))
    Y = np.fft.rfft(y, nfft, axis=1)
    # R[a, b, j] = Σ_k y_a[k + j] y_b[k] / (N − j)
    corr = np.fft.irfft(Y[:, None, :] * Y[None, :, :].conj(), nfft, axis=2)[:, :, :lags]
    R = corr / (n - np.arange(lags))
    H = np.empty((l * block_rows, l * block_rows))
    for r in range(block_rows):
        for c in range(block_rows):
            H[r * l:(r + 1) * l, c * l:(c + 1) * l] = R[:, :, r + c + 1]
    return H


def _poles(U, s, l: int, order: int, dt: float):
    """(λ, shapes) of the realisation of order ``order`` (upper-half-plane poles only)."""
    O = U[:, :order] * np.sqrt(s[:order])
    C = O[:l]
    A = np.linalg.lstsq(O[:-l], O[l:], rcond=None)[0]
    mu, psi = np.linalg.eig(A)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.log(mu.astype(complex)) / dt
    keep = lam.imag > 0
    return lam[keep], C @ psi[:, keep]


def _physical(lam: np.ndarray, fs: float) -> np.ndarray:
    f = np.abs(lam) / (2 * np.pi)
    zeta = -lam.real / np.abs(lam)
    return (zeta > 0) & (zeta < 0.2) & (f > 0) & (f < fs / 2)


@dataclass(frozen=True, eq=False)
class SSIResult:
    """Result of :func:`ssi_cov`.

    Attributes
    ----------
    poles : xarray.Dataset
        One row per physical pole (dim ``pole``): ``order``, ``frequency`` (Hz),
        ``damping_ratio`` (1), ``stable`` (bool), ``shape`` [pole, channel] (complex,
        largest component 1).
    modes : xarray.Dataset
        The selected modes (dim ``mode``): ``frequency`` (Hz), ``damping_ratio``,
        ``frequency_std`` (Hz) and ``damping_std`` (standard errors, batch means),
        ``n_stable`` (poles in the cluster), ``shape`` [mode, channel].
    """

    poles: xr.Dataset
    modes: xr.Dataset

    def plot(self, path: str | os.PathLike, **kw) -> None:
        plot_stabilisation(self, path, **kw)


def ssi_cov(recording: xr.Dataset, channels: Sequence[str] | None = None, *,
            block_rows: int = 20, orders: Sequence[int] | None = None, n_blocks: int = 5,
            band: tuple[float, float] | None = None, min_fraction: float = 0.5) -> SSIResult:
    """Covariance-driven stochastic subspace identification with a stabilisation diagram.

    Parameters
    ----------
    recording : xarray.Dataset
        Output channels (:mod:`railrig.identification.recordings` layout); only responses are
        needed.
    channels : sequence of str, optional
        Channels to use; default all.
    block_rows : int, optional
        ``i``: block rows of the Hankel matrix (lags up to ``2i − 1`` samples).  The highest
        order is ``l · i``.
    orders : sequence of int, optional
        Model orders of the stabilisation diagram; default 2, 4, …, min(l i, 60).
    n_blocks : int, optional
        Blocks of the batch-means uncertainty (≥ 2; 0 or 1 skips it).
    band : (float, float), optional
        Keep modes in this band (Hz).
    min_fraction : float, optional
        A mode's cluster must hold stable poles in at least this fraction of the orders.

    Returns
    -------
    SSIResult
    """
    y, names = _data(recording, channels)
    fs = float(recording.attrs["sampling_rate_hz"])
    dt = 1.0 / fs
    l = y.shape[0]
    if orders is None:
        orders = list(range(2, min(l * block_rows, 60) + 1, 2))
    orders = sorted(int(o) for o in orders)
    if orders[-1] > l * block_rows:
        raise InputError(f"order {orders[-1]} exceeds l·i = {l * block_rows}; use more block "
                         "rows")
    U, s, _ = np.linalg.svd(_hankel(y, block_rows))
    rows: list[tuple[int, complex, np.ndarray, bool]] = []
    previous = None
    for order in orders:
        lam, phi = _poles(U, s, l, order, dt)
        ok = _physical(lam, fs)
        lam, phi = lam[ok], phi[:, ok]
        f = np.abs(lam) / (2 * np.pi)
        z = -lam.real / np.abs(lam)
        stable = np.zeros(lam.size, dtype=bool)
        if previous is not None and previous[0].size and lam.size:
            pf, pz, pphi = previous
            m = mac(phi, pphi)
            df = np.abs(f[:, None] - pf[None, :]) / f[:, None]
            dz = np.abs(z[:, None] - pz[None, :]) / z[:, None]
            stable = np.any((df < STABILITY["frequency"]) & (dz < STABILITY["damping"])
                            & (m > 1 - STABILITY["mac"]), axis=1)
        for k in range(lam.size):
            rows.append((order, lam[k], _normalise_shape(phi[:, k]), bool(stable[k])))
        previous = (f, z, phi)
    if not rows:
        raise AnalysisError("SSI-cov found no physical pole (0 < ζ < 0.2) at any order")
    lam_all = np.array([r[1] for r in rows])
    poles = xr.Dataset(
        {"order": ("pole", np.array([r[0] for r in rows])),
         "frequency": ("pole", np.abs(lam_all) / (2 * np.pi), {"units": "Hz"}),
         "damping_ratio": ("pole", -lam_all.real / np.abs(lam_all), {"units": "1"}),
         "stable": ("pole", np.array([r[3] for r in rows])),
         "shape": (("pole", "channel"), np.array([r[2] for r in rows]), {"units": "1"})},
        coords={"channel": names},
        attrs={"block_rows": block_rows, "sampling_rate_hz": fs,
               "method": "SSI-cov (Peeters & De Roeck 1999)"})
    modes = _select(poles, len(orders), min_fraction, band)
    if n_blocks >= 2 and modes.sizes["mode"]:
        modes = _batch_uncertainty(modes, y, block_rows, orders[-1], dt, fs, n_blocks)
    else:
        modes["frequency_std"] = ("mode", np.full(modes.sizes["mode"], np.nan))
        modes["damping_std"] = ("mode", np.full(modes.sizes["mode"], np.nan))
    modes.attrs.update(poles.attrs, n_blocks=n_blocks,
                       uncertainty="standard error by batch means over n_blocks blocks")
    return SSIResult(poles, modes)


def _select(poles: xr.Dataset, n_orders: int, min_fraction: float, band) -> xr.Dataset:
    stable = np.flatnonzero(poles["stable"].values)
    f = poles["frequency"].values
    shapes = poles["shape"].values
    order = stable[np.argsort(f[stable])]
    clusters: list[list[int]] = []
    for k in order:
        placed = False
        for cl in clusters:
            med = np.median(f[cl])
            if abs(f[k] - med) < STABILITY["frequency"] * med and \
                    mac(shapes[k], shapes[cl[0]])[0, 0] > 0.9:
                cl.append(int(k))
                placed = True
                break
        if not placed:
            clusters.append([int(k)])
    chosen = []
    for cl in clusters:
        orders_in = set(poles["order"].values[cl].tolist())
        if len(orders_in) < max(2, min_fraction * n_orders):
            continue
        fm = float(np.median(f[cl]))
        if band is not None and not band[0] <= fm <= band[1]:
            continue
        best = cl[int(np.argmax(poles["order"].values[cl]))]
        chosen.append((fm, float(np.median(poles["damping_ratio"].values[cl])), len(cl),
                       shapes[best]))
    chosen.sort(key=lambda c: c[0])
    n = len(chosen)
    l = poles.sizes["channel"]
    return xr.Dataset(
        {"frequency": ("mode", np.array([c[0] for c in chosen]), {"units": "Hz"}),
         "damping_ratio": ("mode", np.array([c[1] for c in chosen]), {"units": "1"}),
         "n_stable": ("mode", np.array([c[2] for c in chosen], dtype=int)),
         "shape": (("mode", "channel"),
                   np.array([c[3] for c in chosen]).reshape(n, l), {"units": "1"})},
        coords={"mode": np.arange(1, n + 1), "channel": poles["channel"].values})


def _batch_uncertainty(modes, y, block_rows, order, dt, fs, n_blocks):
    n = y.shape[1] // n_blocks
    l = y.shape[0]
    fb = np.full((modes.sizes["mode"], n_blocks), np.nan)
    zb = np.full_like(fb, np.nan)
    ref = modes["shape"].values
    for b in range(n_blocks):
        U, s, _ = np.linalg.svd(_hankel(y[:, b * n:(b + 1) * n], block_rows))
        lam, phi = _poles(U, s, l, order, dt)
        ok = _physical(lam, fs)
        lam, phi = lam[ok], phi[:, ok]
        if not lam.size:
            continue
        f = np.abs(lam) / (2 * np.pi)
        m = mac(ref.T, phi)
        for k, fk in enumerate(modes["frequency"].values):
            score = np.where(m[k] > 0.8, np.abs(f - fk) / fk, np.inf)
            j = int(np.argmin(score))
            if np.isfinite(score[j]) and score[j] < 0.05:
                fb[k, b] = f[j]
                zb[k, b] = -lam[j].real / abs(lam[j])
    count = np.sum(np.isfinite(fb), axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        fstd = np.where(count >= 2, np.nanstd(fb, axis=1, ddof=1) / np.sqrt(count), np.nan)
        zstd = np.where(count >= 2, np.nanstd(zb, axis=1, ddof=1) / np.sqrt(count), np.nan)
    modes["frequency_std"] = ("mode", fstd, {"units": "Hz"})
    modes["damping_std"] = ("mode", zstd, {"units": "1"})
    modes["n_blocks_found"] = ("mode", count)
    return modes


# ----------------------------------------------------------------------------- FDD / EFDD
def fdd(recording: xr.Dataset, channels: Sequence[str] | None = None, *, nperseg: int,
        frequencies: Sequence[float] | None = None, n_modes: int | None = None,
        band: tuple[float, float] | None = None, mac_threshold: float = 0.8) -> xr.Dataset:
    """Frequency-domain decomposition with EFDD damping (see the module docstring).

    Parameters
    ----------
    recording : xarray.Dataset
        Output channels.
    channels : sequence of str, optional
    nperseg : int
        Welch segment length (Hann window, 50 % overlap).
    frequencies : sequence of float, optional
        Approximate mode frequencies (Hz); the peak of the first singular value within ±5 %
        of each is taken.  Default: the ``n_modes`` most prominent peaks in ``band``.
    n_modes : int, optional
        Number of peaks to take when ``frequencies`` is not given (default 1 per channel).
    band : (float, float), optional
        Search band (Hz).
    mac_threshold : float, optional
        EFDD bell: bins whose first singular vector has MAC above this with the peak's.

    Returns
    -------
    xarray.Dataset
        ``singular_values`` [index, frequency] ((unit)²/Hz), ``frequency_peak`` [mode] (Hz,
        the bin of the peak), ``frequency`` [mode] (Hz, EFDD natural frequency),
        ``damping_ratio`` [mode] (EFDD), ``shape`` [mode, channel] (complex, largest 1).
    """
    from .welch import spectral_matrix

    y, names = _data(recording, channels)
    G = spectral_matrix(recording, names, nperseg=nperseg, window="hann", overlap=0.5,
                        detrend="constant")
    f = np.asarray(G["frequency"].values)
    # S_yy = E[y y^H] = G^T in railrig's convention G_ab = E[a* b]
    S = np.transpose(np.asarray(G.values), (2, 1, 0))  # (F, a, b) = G[b, a]
    U, sv, _ = np.linalg.svd(S)
    s1 = sv[:, 0]
    lo, hi = band if band is not None else (f[1], f[-1])
    inside = (f >= lo) & (f <= hi)
    if frequencies is not None:
        peaks = []
        for f0 in frequencies:
            win = np.flatnonzero((f >= 0.95 * f0) & (f <= 1.05 * f0))
            if not win.size:
                raise InputError(f"no frequency bin within 5 % of {f0:g} Hz")
            peaks.append(int(win[np.argmax(s1[win])]))
    else:
        idx, props = scipy.signal.find_peaks(np.log(np.where(inside, s1, np.nan)),
                                             prominence=1.0)
        take = n_modes if n_modes is not None else len(names)
        best = np.argsort(props["prominences"])[::-1][:take]
        peaks = sorted(int(i) for i in idx[best])
    out_f, out_z, shapes = [], [], []
    for p in peaks:
        ref = U[p, :, 0]
        m = mac(U[:, :, 0].T, ref)[:, 0]
        left = p
        while left > 0 and m[left - 1] > mac_threshold:
            left -= 1
        right = p
        while right < f.size - 1 and m[right + 1] > mac_threshold:
            right += 1
        # a symmetric bell: the SDOF spectrum is symmetric about its peak, and a one-sided
        # extension would carry the neighbouring modes' or the excitation's roll-off
        half = min(p - left, right - p)
        bell = np.zeros_like(s1)
        bell[p - half:p + half + 1] = s1[p - half:p + half + 1]
        fn, zeta = _efdd(bell, float(f[1] - f[0]))
        out_f.append(fn)
        out_z.append(zeta)
        shapes.append(_normalise_shape(ref))
    n = len(peaks)
    return xr.Dataset(
        {"singular_values": (("index", "frequency"), sv.T, {"units": "(channel unit)^2/Hz"}),
         "frequency_peak": ("mode", f[peaks] if n else np.zeros(0), {"units": "Hz"}),
         "frequency": ("mode", np.asarray(out_f), {"units": "Hz"}),
         "damping_ratio": ("mode", np.asarray(out_z), {"units": "1"}),
         "shape": (("mode", "channel"), np.asarray(shapes).reshape(n, len(names)),
                   {"units": "1"})},
        coords={"frequency_axis": ("frequency", f, {"units": "Hz"}), "channel": names,
                "mode": np.arange(1, n + 1)},
        attrs={"method": "FDD/EFDD (Brincker, Zhang & Andersen 2001)", "nperseg": nperseg,
               "resolution_hz": float(f[1] - f[0]), "mac_threshold": mac_threshold})


def _efdd(bell: np.ndarray, df: float) -> tuple[float, float]:
    """(natural frequency Hz, damping ratio) of an SDOF bell of a one-sided spectrum.

    The spectrum is zero-padded 16 times before the inverse transform, so the correlation
    function is sampled 16 times finer than the record and its zero crossings and extremes
    are found to a small fraction of a period.
    """
    n = 16 * 2 * (bell.size - 1)
    r = np.fft.irfft(bell, n)[: n // 2]
    r = r / r[0]
    t = np.arange(r.size) / (n * df)
    sign = np.signbit(r)
    cross = np.flatnonzero(sign[1:] != sign[:-1])
    if cross.size < 4:
        return float("nan"), float("nan")
    # linear interpolation of each zero crossing
    tc = t[cross] - r[cross] * (t[cross + 1] - t[cross]) / (r[cross + 1] - r[cross])
    extremes = [int(a + np.argmax(np.abs(r[a:b + 1]))) for a, b in zip(cross[:-1], cross[1:],
                                                                        strict=True)]
    amp = np.abs(r[extremes])
    use = np.flatnonzero((amp <= 0.9) & (amp >= 0.2))
    if use.size < 3:
        use = np.arange(min(amp.size, 6))
    half_period = np.polyfit(np.arange(use.size), tc[use], 1)[0]
    fd = 1.0 / (2.0 * half_period)
    # extremes are half a period apart: ln|r| falls by δ/2 per extreme
    slope = np.polyfit(np.arange(use.size), np.log(amp[use]), 1)[0]
    delta = -2.0 * slope
    zeta = delta / np.sqrt(4 * np.pi ** 2 + delta ** 2)
    return float(fd / np.sqrt(1 - zeta ** 2)), float(zeta)


# ----------------------------------------------------------------------------- plots
def plot_stabilisation(result: SSIResult, path: str | os.PathLike, *,
                       spectrum: xr.Dataset | None = None, title: str | None = None) -> None:
    """Stabilisation diagram (order against frequency; stable poles filled), PNG/SVG/PDF.

    With ``spectrum`` (the output of :func:`fdd`), the first singular value in dB is drawn
    behind, on a second axis.
    """
    from matplotlib.figure import Figure

    from ..io import atomic_path

    poles = result.poles
    fig = Figure(figsize=(8, 5))
    ax = fig.add_subplot()
    st = poles["stable"].values
    f = poles["frequency"].values
    o = poles["order"].values
    ax.plot(f[~st], o[~st], "o", ms=3, mfc="none", color="0.6", label="new / unstable pole")
    ax.plot(f[st], o[st], "o", ms=4, color="C0", label="stable pole")
    for fm in result.modes["frequency"].values:
        ax.axvline(fm, color="C3", lw=0.8, ls="--")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("model order")
    if spectrum is not None:
        ax2 = ax.twinx()
        sv = spectrum["singular_values"].values[0]
        ax2.plot(spectrum["frequency_axis"].values, 10 * np.log10(sv), color="k", lw=0.8)
        ax2.set_ylabel("first singular value (dB)")
    ax.legend(loc="upper left", fontsize="small")
    ax.set_title(title or f"SSI-cov stabilisation diagram ({result.modes.sizes['mode']} "
                 "modes selected, dashed)", fontsize="medium")
    fmt = Path(path).suffix.lower().lstrip(".") or "png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=130)


def plot_fdd(result: xr.Dataset, path: str | os.PathLike) -> None:
    """Singular values of the output spectral matrix (dB) with the picked peaks."""
    from matplotlib.figure import Figure

    from ..io import atomic_path

    fig = Figure(figsize=(8, 4))
    ax = fig.add_subplot()
    f = result["frequency_axis"].values
    for k, sv in enumerate(result["singular_values"].values):
        ax.plot(f, 10 * np.log10(sv), lw=0.9, label=f"singular value {k + 1}")
    for fp in result["frequency_peak"].values:
        ax.axvline(fp, color="C3", lw=0.8, ls="--")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("dB re 1 (unit)²/Hz")
    ax.legend(fontsize="small")
    fmt = Path(path).suffix.lower().lstrip(".") or "png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=130)


