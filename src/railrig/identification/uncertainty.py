"""Random and bias errors of spectral estimates (Bendat & Piersol, chapters 8 and 9).

The normalised random errors (one standard deviation relative to the true value) of an
auto-spectrum, an FRF magnitude and phase and a coherence estimated from :math:`n_d` effective
averages; the level that zero true coherence exceeds with a given probability; and the
resolution bias of a resonance peak.  The formulas, with their sources, are restated in
``docs/theory/spectral-densities.md``.

Reference: J. S. Bendat and A. G. Piersol, *Random Data: Analysis and Measurement Procedures*,
4th ed., Wiley, 2010, chapters 8 and 9 (statistical errors).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from ..errors import InputError
from .welch import ArrayLike

__all__ = [
    "spectral_density_error",
    "frf_magnitude_error",
    "frf_phase_error",
    "coherence_error",
    "coherence_significance",
    "resolution_bias",
]


def spectral_density_error(n_d: ArrayLike) -> ArrayLike:
    """Normalised random error of an auto-spectrum estimate, :math:`1/\\sqrt{n_d}`.

    Parameters
    ----------
    n_d : float or array_like
        Number of (effective) averages.

    Returns
    -------
    float or array
        Standard deviation of :math:`\\hat G` relative to :math:`G` (dimensionless).
    """
    return 1.0 / np.sqrt(n_d)


def frf_magnitude_error(coherence: ArrayLike, n_d: ArrayLike) -> ArrayLike:
    """Normalised random error of an FRF magnitude,
    :math:`\\sqrt{1-\\gamma^2}/(|\\gamma|\\sqrt{2 n_d})`.

    Valid for the H1 estimate with large :math:`n_d` and not too small coherence.  For one of
    q inputs use the partial coherence given all other inputs and :math:`n_d - q + 1` (see
    :func:`railrig.identification.spectral.estimate`).

    Parameters
    ----------
    coherence : float or array_like
        Coherence :math:`\\gamma^2` (not :math:`|\\gamma|`), dimensionless.
    n_d : float or array_like
        Number of (effective) averages.

    Returns
    -------
    float or array
        Standard deviation of :math:`|\\hat H|` relative to :math:`|H|` (dimensionless).
    """
    coherence = np.asarray(coherence) if not isinstance(coherence, xr.DataArray) else coherence
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.sqrt(1.0 - coherence) / (np.sqrt(coherence) * np.sqrt(2.0 * n_d))


def frf_phase_error(coherence: ArrayLike, n_d: ArrayLike) -> ArrayLike:
    """Random error of an FRF phase (rad): the same expression as :func:`frf_magnitude_error`.

    Parameters
    ----------
    coherence, n_d : float or array_like
        As for :func:`frf_magnitude_error`.

    Returns
    -------
    float or array
        Standard deviation of the phase (rad).
    """
    return frf_magnitude_error(coherence, n_d)


def coherence_error(coherence: ArrayLike, n_d: ArrayLike) -> ArrayLike:
    """Normalised random error of a coherence estimate,
    :math:`\\sqrt 2 (1-\\gamma^2)/(|\\gamma|\\sqrt{n_d})`.

    Parameters
    ----------
    coherence : float or array_like
        Coherence :math:`\\gamma^2`, dimensionless.
    n_d : float or array_like
        Number of (effective) averages.

    Returns
    -------
    float or array
        Standard deviation of :math:`\\hat\\gamma^2` relative to :math:`\\gamma^2`.
    """
    coherence = np.asarray(coherence) if not isinstance(coherence, xr.DataArray) else coherence
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.sqrt(2.0) * (1.0 - coherence) / (np.sqrt(coherence) * np.sqrt(n_d))


def coherence_significance(n_d: float, alpha: float = 0.05) -> float:
    """Coherence that zero true coherence exceeds with probability ``alpha``.

    :math:`1 - \\alpha^{1/(n_d-1)}`, exact for Gaussian data and :math:`n_d` independent
    averages (the estimate then follows a Beta(1, n_d - 1) distribution).

    Parameters
    ----------
    n_d : float
        Number of (effective) averages, > 1.
    alpha : float, optional
        Significance level (probability of a false alarm per frequency bin).

    Returns
    -------
    float
        The threshold coherence (dimensionless).
    """
    if n_d <= 1:
        raise InputError(f"n_d must exceed 1, got {n_d}")
    if not 0.0 < alpha < 1.0:
        raise InputError(f"alpha must be in (0, 1), got {alpha}")
    return 1.0 - alpha ** (1.0 / (n_d - 1.0))


def resolution_bias(
    resolution_bandwidth_hz: ArrayLike, damping_ratio: ArrayLike, natural_frequency_hz: ArrayLike
) -> ArrayLike:
    """Normalised resolution bias of a spectral peak, :math:`-(1/3)(B_e/B_r)^2`.

    :math:`B_r = 2\\zeta f_n` is the half-power bandwidth of a resonance; the estimate at the
    peak is low by this fraction.  The formula assumes an ideal rectangular spectral window
    of width :math:`B_e` and :math:`B_e \\ll B_r`; use ``resolution_bandwidth_hz`` of
    :func:`spectral_matrix` as :math:`B_e`.

    Parameters
    ----------
    resolution_bandwidth_hz : float or array_like
        Resolution bandwidth :math:`B_e` (Hz).
    damping_ratio : float or array_like
        Modal damping ratio :math:`\\zeta` (dimensionless).
    natural_frequency_hz : float or array_like
        Natural frequency :math:`f_n` (Hz).

    Returns
    -------
    float or array
        Relative bias :math:`b[\\hat G]/G` (negative, dimensionless).
    """
    half_power = 2.0 * np.asarray(damping_ratio) * np.asarray(natural_frequency_hz)
    return -(1.0 / 3.0) * (np.asarray(resolution_bandwidth_hz) / half_power) ** 2
