"""Random-excitation testing: band-limited drives, the simulated test, the exact reference.

Drives are white Gaussian sequences at the simulation rate, mixed to the chosen correlation
and passed through a Butterworth low-pass filter of chosen order and cut-off
(:func:`band_limited_noise`); optionally gated into bursts (burst random), so that each period
holds a complete transient response and a rectangular window of one period has no leakage.
:func:`random_test` runs a :class:`railrig.stand.testing.TestDescription` with a
:class:`railrig.stand.testing.RandomExcitation` and returns the recording; the spectra, FRF
estimates H1/H2/Hv/Hr, coherences and error bounds come from
:func:`railrig.identification.spectral.estimate`.

The reference for the estimates is the FRF of the discretisation actually simulated
(docs/theory/frequency-response.md, FRF of a sampled system): the drive is held over each
simulation step (zero-order hold), so that the sampled input and output sequences are related by

.. math:: H_d(f) = C (z I - \\Phi)^{-1} \\Gamma + D, \\qquad z = e^{j 2\\pi f \\Delta t},

with :math:`\\Phi, \\Gamma` the exact ZOH matrices
(:func:`railrig.analysis.timeresp.discrete_frequency_response`).  It differs from the continuous
:math:`H(j2\\pi f)` by the hold (about a half-step delay and a sinc-like magnitude droop)
and by aliasing, both significant near the Nyquist frequency.
With ``oversampling > 1`` the recorded sequences are decimated from the simulation rate; the
reference is then :math:`H_d` at the simulation step, exact only to the extent that the
anti-alias filter (identical on every measured channel, so it cancels in the FRF) removes the
content above the recorded Nyquist frequency.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.signal
import xarray as xr

from ..analysis.timeresp import discrete_frequency_response
from ..equations.statespace import StateSpace, as_system
from ..errors import InputError
from ..model import Model
from .recording import record
from .testing import RandomExcitation, TestDescription

__all__ = ["band_limited_noise", "random_test",
           "exact_reference", "compare_with_exact", "split_complex", "save_dataset",
           "plot_autospectra", "plan_record_length"]


def band_limited_noise(n_steps: int, rate_hz: float, *, cutoff_hz: float, order: int = 4,
                       rms: float | Sequence[float] = 1.0, n_drives: int = 1,
                       correlation: float = 0.0, seed: int | None = 0,
                       burst_s: float | None = None, period_s: float | None = None,
                       rng: np.random.Generator | None = None) -> np.ndarray:
    """Band-limited Gaussian noise drives.

    White sequences ``w`` (independent, unit variance) are mixed as ``w Lᵀ`` with ``L`` the
    Cholesky factor of the equicorrelation matrix ``(1-ρ) I + ρ 11ᵀ``, passed through a
    Butterworth low-pass of ``order`` and ``cutoff_hz`` (same filter for every drive, so the
    correlation coefficient of the filtered drives is ρ at every frequency), and scaled to
    the requested rms (over the samples where the drive is on, for bursts).

    Parameters
    ----------
    n_steps : int
        Number of samples.
    rate_hz : float
        Sample rate, Hz.
    cutoff_hz : float
        -3 dB cut-off of the shaping filter, Hz; below ``rate_hz / 2``.
    order : int
        Filter order.
    rms : float or sequence of float
        Rms value of each drive (in the unit of the driven input).
    n_drives : int
        Number of drives (columns).
    correlation : float
        ρ in [0, 1).
    seed : int, optional
        Seed of the generator (ignored when ``rng`` is given).
    burst_s, period_s : float, optional
        Burst random: white noise on for ``burst_s`` at the start of every ``period_s``
        seconds (before the shaping filter, whose short tail follows each burst).
    rng : numpy.random.Generator, optional
        Generator to use.

    Returns
    -------
    ndarray, shape (n_steps, n_drives)

    Raises
    ------
    InputError
        For a cut-off at or above the Nyquist frequency, ρ outside [0, 1), a wrong number of
        rms values.
    """
    if not 0 < cutoff_hz < 0.5 * rate_hz:
        raise InputError(f"cutoff_hz must be in (0, {0.5 * rate_hz:g}) Hz (the Nyquist "
                         f"frequency of {rate_hz:g} Hz), got {cutoff_hz!r}")
    if not 0 <= correlation < 1:
        raise InputError(f"correlation must be in [0, 1), got {correlation!r}")
    rms_arr = np.broadcast_to(np.asarray(rms, dtype=float), (n_drives,)).copy() if np.ndim(
        rms) == 0 or len(rms) == n_drives else None
    if rms_arr is None:
        raise InputError(f"rms needs 1 or {n_drives} values, got {len(rms)}")
    rng = rng if rng is not None else np.random.default_rng(seed)
    white = rng.standard_normal((n_steps, n_drives))
    if n_drives > 1 and correlation > 0:
        corr = (1 - correlation) * np.eye(n_drives) + correlation * np.ones((n_drives,
                                                                             n_drives))
        white = white @ np.linalg.cholesky(corr).T
    on = np.ones(n_steps, dtype=bool)
    if burst_s is not None:
        if period_s is None or not 0 < burst_s <= period_s:
            raise InputError("burst random needs 0 < burst_s <= period_s")
        t = np.arange(n_steps) / rate_hz
        phase = np.round(t % period_s, 12)
        on = phase < burst_s
        white = white * on[:, None]
    sos = scipy.signal.butter(int(order), cutoff_hz, fs=rate_hz, output="sos")
    shaped = scipy.signal.sosfilt(sos, white, axis=0)
    level = np.sqrt(np.mean(shaped[on] ** 2, axis=0))
    level[level == 0] = 1.0
    return shaped * (rms_arr / level)


def random_test(model: Model | StateSpace, desc: TestDescription, *,
                progress: bool = False) -> xr.Dataset:
    """Run a random-excitation test and return its recording.

    Parameters
    ----------
    model : Model or StateSpace
    desc : TestDescription
        With a :class:`~railrig.stand.testing.RandomExcitation`; ``duration_s`` and
        ``sampling_rate_hz`` set the record.
    progress : bool
        Progress bar on the simulation.

    Returns
    -------
    xarray.Dataset
        The recording (see :mod:`railrig.identification.recordings`); its attributes hold the test
        description (``test_description``, JSON) and ``method = "random"``.

    Raises
    ------
    InputError
        If the description has no random excitation or its cut-off is not below the
        simulation's Nyquist frequency.
    """
    exc = desc.excitation
    if not isinstance(exc, RandomExcitation):
        raise InputError("random_test needs a RandomExcitation in the test description",
                         source=desc.name)
    R = int(desc.oversampling)
    n_steps = desc.n_samples * R
    rate = desc.sampling_rate_hz * R
    drive = band_limited_noise(n_steps, rate, cutoff_hz=exc.cutoff_hz, order=exc.order,
                               rms=exc.rms, n_drives=len(desc.excited),
                               correlation=exc.correlation, seed=exc.seed,
                               burst_s=exc.burst_s, period_s=exc.period_s)
    return record(model, desc, drive, progress=progress,
                  attrs={"method": "random", "excitation": json.dumps(exc.to_dict())})


def exact_reference(system: Model | StateSpace, recording: xr.Dataset, frequency,
                    inputs: Sequence[str], outputs: Sequence[str]) -> xr.DataArray:
    """The exact FRF for a simulated recording, between its measured channels.

    The recording's attributes give the simulation step and the excited inputs.  Measured
    inputs that are the excited model inputs themselves (ideal actuators) give the discrete
    FRF directly; measured inputs that are model outputs (e.g. the stroke of a hydraulic
    actuator, as many as excited inputs) give ``H_ye H_xe⁻¹`` (outputs and measured inputs
    with respect to the excitation).  See the module docstring for what "exact" means with
    oversampling.

    Raises
    ------
    InputError
        If the recording is not a railrig simulation, or measured inputs that are model
        outputs are not as many as the excited inputs.
    """
    if "simulation_step_s" not in recording.attrs:
        raise InputError("the recording has no attribute simulation_step_s: not a railrig "
                         "simulated test, so there is no exact reference")
    system = as_system(system)
    dt = float(recording.attrs["simulation_step_s"])
    inputs, outputs = list(inputs), list(outputs)
    if all(name in system.inputs for name in inputs):
        return discrete_frequency_response(system, dt, frequency, inputs=inputs,
                                           outputs=outputs)
    excited = [e for e in str(recording.attrs.get("excited_inputs", "")).split(",") if e]
    if len(excited) != len(inputs):
        raise InputError(f"measured inputs {inputs} are model outputs: the exact reference "
                         f"needs as many excited inputs, the recording has {excited}")
    both = discrete_frequency_response(system, dt, frequency, inputs=excited,
                                       outputs=outputs + inputs)
    Hy = both.values[: len(outputs)]
    Hx = both.values[len(outputs):]
    H = np.einsum("oef,eif->oif", Hy, np.linalg.inv(Hx.transpose(2, 0, 1)).transpose(1, 2, 0))
    return xr.DataArray(
        H, dims=("output", "input", "frequency"),
        coords={"output": outputs, "input": inputs,
                "frequency": ("frequency", both["frequency"].values, {"units": "Hz"})},
        attrs={"units": "(output unit)/(input unit)", "dt_s": dt,
               "long_name": "FRF of the zero-order-hold discretisation, outputs over "
                            "measured inputs"},
        name="H_discrete")


def compare_with_exact(result: xr.Dataset, exact: xr.DataArray, estimator: str = "H"
                       ) -> xr.Dataset:
    """Errors of an FRF estimate against an exact FRF.

    Parameters
    ----------
    result : xarray.Dataset
        From :func:`railrig.identification.spectral.estimate`.
    exact : xarray.DataArray
        Exact FRF on the same output, input and frequency coordinates (e.g.
        :func:`exact_reference` at ``result.frequency``).
    estimator : str
        Variable of ``result`` to compare (``"H"``, ``"H1"``, ...).

    Returns
    -------
    xarray.Dataset
        ``exact`` [o, i, f]; ``relative_error`` ``|Ĥ − H| / |H|`` (1);
        ``magnitude_error`` ``(|Ĥ| − |H|)/|H|`` (1); ``phase_error`` ``arg(Ĥ/H)`` (rad);
        ``normalised_error`` ``(|Ĥ| − |H|)/(|H| ε)`` with ε the estimate's
        ``H_magnitude_error`` (number of standard deviations, when available).
    """
    est = result[estimator]
    exact = exact.sel(output=est["output"], input=est["input"])
    if exact.sizes["frequency"] != est.sizes["frequency"] or not np.allclose(
            exact["frequency"].values, est["frequency"].values, rtol=1e-12, atol=0):
        raise InputError("the exact FRF must be evaluated at the estimate's frequencies")
    h = exact.values
    e = est.values
    with np.errstate(divide="ignore", invalid="ignore"):
        out: dict[str, Any] = {
            "exact": (est.dims, h, {"units": est.attrs.get("units", "")}),
            "relative_error": (est.dims, np.abs(e - h) / np.abs(h), {"units": "1"}),
            "magnitude_error": (est.dims, (np.abs(e) - np.abs(h)) / np.abs(h),
                                {"units": "1"}),
            "phase_error": (est.dims, np.angle(e / h), {"units": "rad"}),
        }
        if "H_magnitude_error" in result:
            eps = result["H_magnitude_error"].values
            out["normalised_error"] = (est.dims, (np.abs(e) - np.abs(h)) / (np.abs(h) * eps),
                                       {"units": "1"})
    coords = {k: v for k, v in est.coords.items()}
    return xr.Dataset(out, coords=coords, attrs={"estimator": estimator})


def split_complex(ds: xr.Dataset) -> xr.Dataset:
    """A copy with every complex variable split into ``NAME_real`` and ``NAME_imag``.

    netCDF stores no complex numbers; :func:`railrig.identification.modalid.frf_from_dataset` joins
    ``H_real``/``H_imag`` again.  Non-scalar attributes are turned into strings.
    """
    out = xr.Dataset(coords={k: v for k, v in ds.coords.items()})
    for name, var in ds.data_vars.items():
        if np.iscomplexobj(var.values):
            out[f"{name}_real"] = var.real.assign_attrs(var.attrs)
            out[f"{name}_imag"] = var.imag.assign_attrs(var.attrs)
        else:
            out[name] = var
    attrs = {}
    for key, value in ds.attrs.items():
        if isinstance(value, str | int | float | np.integer | np.floating):
            attrs[key] = value
        else:
            attrs[key] = json.dumps(value if not isinstance(value, np.ndarray)
                                    else value.tolist())
    out.attrs = attrs
    for name in list(out.variables):
        out[name].attrs = {k: (v if isinstance(v, str | int | float | np.integer | np.floating)
                               else json.dumps(v)) for k, v in out[name].attrs.items()}
    return out


def save_dataset(ds: xr.Dataset, path: str) -> None:
    """Write an estimate, FRF or identification dataset as netCDF, atomically."""
    from ..io import atomic_path

    ready = split_complex(ds)
    for name in list(ready.variables):
        if ready[name].dtype == object or ready[name].dtype.kind == "U":
            ready[name] = ready[name].astype(str)
    with atomic_path(path) as tmp:
        ready.to_netcdf(tmp, engine="h5netcdf", invalid_netcdf=False)


def plot_autospectra(result: xr.Dataset, path: str, *, title: str | None = None) -> None:
    """Auto-spectral densities of every channel of an estimate, one panel per unit.

    Parameters
    ----------
    result : xarray.Dataset
        From :func:`railrig.identification.spectral.estimate`.
    path : str
        PNG, SVG or PDF file (written atomically).
    """
    from pathlib import Path

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from ..io import atomic_path

    fmt = Path(path).suffix.lower().lstrip(".")
    if fmt not in ("png", "svg", "pdf"):
        raise InputError(f"plot file must end in .png, .svg or .pdf, got '{Path(path).suffix}'")
    auto = result["autospectrum"]
    units = [str(u) for u in auto["channel_units"].values]
    groups = list(dict.fromkeys(units))
    fig = Figure(figsize=(8.0, 2.6 * len(groups) + 0.8), layout="constrained")
    FigureCanvasAgg(fig)
    f = auto["frequency"].values
    keep = f > 0
    axes = [fig.add_subplot(len(groups), 1, k + 1) for k in range(len(groups))]
    for ax, unit in zip(axes, groups, strict=True):
        for ch, u in zip(auto["channel"].values, units, strict=True):
            if u == unit:
                ax.semilogy(f[keep], auto.sel(channel=ch).values[keep], lw=1.0, label=str(ch))
        ax.set_ylabel(f"G  [({unit or '-'})²/Hz]")
        ax.grid(True, which="both", lw=0.4, alpha=0.5)
        ax.legend(fontsize="small", loc="best")
    axes[-1].set_xlabel("frequency  [Hz]")
    fig.suptitle(title or f"auto-spectral densities (Welch, n_d = "
                 f"{float(result.attrs.get('n_d', float('nan'))):.1f}, B_e = "
                 f"{float(result.attrs.get('resolution_bandwidth_hz', float('nan'))):.3g} Hz)",
                 fontsize="medium")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=150)


def plan_record_length(target_error: float, coherence: float, *, nperseg: int,
                       sampling_rate_hz: float, window: str = "hann", overlap: float = 0.5,
                       n_inputs: int = 1) -> dict[str, float]:
    """How long a random test must run for a target random error of |H|.

    Inverts Bendat & Piersol's ``ε = √((1 − γ²)/(2 γ² n))`` with ``n = n_d − q + 1``
    (``q`` inputs) for the number of effective averages ``n_d``, then finds the number of
    Welch segments ``K`` whose effective average count (overlap included, see
    :func:`railrig.identification.welch.effective_averages`) reaches it.

    Parameters
    ----------
    target_error : float
        Wanted normalised random error of |H| (one standard deviation), e.g. 0.02.
    coherence : float
        Expected (partial) coherence γ² at the frequencies of interest, in (0, 1].
    nperseg : int
        Samples per segment (sets the resolution ``B_e``).
    sampling_rate_hz : float
    window : str
        Window name (scipy).
    overlap : float
        Segment overlap, 0 ≤ overlap < 1.
    n_inputs : int
        Number of (partly correlated) inputs q.

    Returns
    -------
    dict
        ``n_d`` needed, ``n_segments`` K, ``duration_s`` of the record, ``segment_s``.

    Raises
    ------
    InputError
        For arguments outside their ranges.
    """
    from ..identification.welch import effective_averages

    if not (0 < coherence <= 1 and target_error > 0 and 0 <= overlap < 1 and nperseg >= 2):
        raise InputError("plan_record_length needs 0 < coherence <= 1, target_error > 0, "
                         "0 <= overlap < 1 and nperseg >= 2")
    n_needed = (1.0 - coherence) / (2.0 * coherence * target_error**2) + n_inputs - 1
    n_needed = max(n_needed, 1.0)
    w = scipy.signal.get_window(window, nperseg)
    step = max(int(round(nperseg * (1.0 - overlap))), 1)
    k = max(int(np.ceil(n_needed)), 1)
    while effective_averages(w, step, k) < n_needed:
        k += 1
    duration = (nperseg + (k - 1) * step) / sampling_rate_hz
    return {"n_d": float(n_needed), "n_segments": float(k), "duration_s": float(duration),
            "segment_s": nperseg / sampling_rate_hz}
