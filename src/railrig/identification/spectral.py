"""Spectral estimation for simulated and measured stand tests: the one entry point.

:func:`estimate` turns one recording into frequency responses (H1, H2, Hv, Hr), coherences and
their error bounds, as one labelled :class:`xarray.Dataset`.  The same function accepts the
recordings of railrig's simulated tests and real measured data, provided they come in the
layout of :mod:`railrig.identification.recordings`.  Its pieces live in their own modules:

* :mod:`railrig.identification.welch`: the Welch cross-spectral density matrix
  (:math:`G_{ab} = (2/T) E[A^* B]`, Bendat & Piersol's convention, as ``scipy.signal.csd``);
* :mod:`railrig.identification.coherence`: the FRF estimators and the coherences;
* :mod:`railrig.identification.uncertainty`: the random and bias errors;
* :mod:`railrig.identification.spectral_plots`: the plot of an estimate.

* :mod:`railrig.identification.recordings` and :mod:`railrig.identification.recording_layout`:
  reading, writing and building recordings.

Reference: J. S. Bendat and A. G. Piersol, *Random Data: Analysis and Measurement Procedures*,
4th ed., Wiley, 2010, chapters 7 (multiple-input/output relationships), 8 and 9 (statistical
errors).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import xarray as xr

from ..errors import InputError, check_labels
from .coherence import (
    coherent_output_spectrum,
    conditioned_coherence,
    frf_h1,
    frf_h2,
    frf_hr,
    frf_hv,
    multiple_coherence,
    ordinary_coherence,
    partial_coherence,
    partial_coherence_order_free,
)
from .uncertainty import (
    coherence_error,
    coherence_significance,
    frf_magnitude_error,
    spectral_density_error,
)
from .welch import (
    ArrayLike,
    as_labels,
    auto_spectra,
    carried_attrs,
    channel_indices,
    spectral_matrix,
)

__all__ = ["estimate"]


def _by_kind(recording: xr.Dataset, kind: str) -> list[str]:
    return [str(n) for n, v in recording.data_vars.items() if v.attrs.get("kind") == kind]


def estimate(
    recording: xr.Dataset,
    inputs: Sequence[str] | None = None,
    outputs: Sequence[str] | None = None,
    drives: Sequence[str] | None = None,
    *,
    nperseg: int,
    window: str | tuple | ArrayLike = "hann",
    overlap: float = 0.5,
    detrend: Literal["constant", "linear"] | bool | None = "constant",
    estimator: Literal["H1", "H2", "Hv", "Hr"] = "H1",
    alpha: float = 0.05,
) -> xr.Dataset:
    """Frequency responses, coherences and their error bounds from one recording.

    Parameters
    ----------
    recording : xarray.Dataset
        A recording (layout of :mod:`railrig.identification.recordings`), simulated or measured.
    inputs, outputs : sequence of str, optional
        Input and output channels; default: the channels of kind ``"input"`` /
        ``"output"``.  The order of ``inputs`` is the conditioning order of the classical
        partial coherences.
    drives : sequence of str, optional
        Drive (reference) channels, as many as inputs, for the Hr estimate.  Default: the
        channels of kind ``"drive"`` if there are as many as inputs, else none.
    nperseg, window, overlap, detrend
        As for :func:`spectral_matrix`.
    estimator : {"H1", "H2", "Hv", "Hr"}, optional
        Which estimate is also stored as ``H``.
    alpha : float, optional
        Significance level of ``coherence_significance``.

    Returns
    -------
    xarray.Dataset
        Coordinates ``output``, ``input``, ``drive`` (if any), ``channel``, ``frequency``
        (Hz).  Variables (dims in brackets; o = output, i = input, f = frequency):

        - ``H1``, ``Hv``, ``H2`` (if q = 1 or p = q), ``Hr`` (if drives), ``H`` (the chosen
          estimator) [o, i, f]: complex FRFs, (output unit)/(input unit);
        - ``ordinary_coherence`` [o, i, f], ``multiple_coherence`` [o, f],
          ``partial_coherence`` [o, i, f] (inputs conditioned in the given order),
          ``conditioned_coherence`` [o, i, f] (conditioned input vs total output; sums to
          the multiple coherence), ``partial_coherence_order_free`` [o, i, f];
        - ``autospectrum`` [channel, f], (unit)²/Hz, of all channels used;
        - ``coherent_output_spectrum`` [o, i, f] and ``multiple_coherent_output_spectrum``
          [o, f], (output unit)²/Hz;
        - ``spectral_matrix`` [row, column, f]: the full matrix of all channels used;
        - ``H_magnitude_error`` [o, i, f]: normalised random error (one standard
          deviation) of :math:`|H_1|`, :math:`\\sqrt{(1-\\gamma_p^2)/(2\\gamma_p^2 (n_d-q+1))}`
          with :math:`\\gamma_p^2` the order-free partial coherence (for q = 1 the ordinary
          coherence and n_d, Bendat & Piersol's formula; for q > 1 the least-squares
          generalisation: each further input uses up one complex degree of freedom);
          ``H_phase_error`` [o, i, f] the same value in rad;
        - ``ordinary_coherence_error`` [o, i, f] and ``multiple_coherence_error`` [o, f]
          (with :math:`n_d - q + 1`): normalised random errors of the coherences.

        Attributes: those of :func:`spectral_matrix` (``n_d``, ``n_segments``, ``window``,
        ``resolution_bandwidth_hz``, ...), ``estimator``, ``input_order``, ``alpha``,
        ``coherence_significance`` (:func:`coherence_significance` of ``n_d``) and
        ``spectral_density_error`` (:math:`1/\\sqrt{n_d}`).

    Raises
    ------
    LabelError
        If a channel is unknown (listing the valid ones).
    InputError
        For inconsistent arguments (no inputs, estimator not available, ...).
    """
    valid = [str(v) for v in recording.data_vars]
    inputs = as_labels(inputs) if inputs is not None else _by_kind(recording, "input")
    outputs = as_labels(outputs) if outputs is not None else _by_kind(recording, "output")
    if drives is None:
        found = _by_kind(recording, "drive")
        drives_list = found if len(found) == len(inputs) and found else []
    else:
        drives_list = as_labels(drives)
    for kind, names in (("input", inputs), ("output", outputs), ("drive", drives_list)):
        check_labels(f"{kind} channel", names, valid)
    if not inputs or not outputs:
        raise InputError("estimate needs at least one input and one output channel "
                         f"(got inputs={inputs}, outputs={outputs})")
    channels = list(dict.fromkeys(inputs + outputs + drives_list))
    if estimator not in ("H1", "H2", "Hv", "Hr"):
        raise InputError(f"estimator must be 'H1', 'H2', 'Hv' or 'Hr', got {estimator!r}")
    q, p = len(inputs), len(outputs)
    if estimator == "Hr" and not drives_list:
        raise InputError("estimator 'Hr' needs drive channels")
    if estimator == "H2" and not (q == 1 or p == q):
        raise InputError(f"H2 is not defined for {q} inputs and {p} outputs")

    G = spectral_matrix(recording, channels, nperseg=nperseg, window=window,
                        overlap=overlap, detrend=detrend)
    n_d = float(G.attrs["n_d"])
    n_d_multi = max(n_d - q + 1, 1.0)

    def plain(da: xr.DataArray) -> xr.DataArray:
        da = da.copy()
        da.attrs = {k: v for k, v in da.attrs.items() if k in ("long_name", "units",
                                                               "input_order", "drives")}
        return da

    out: dict[str, xr.DataArray] = {"H1": plain(frf_h1(G, inputs, outputs)),
                                    "Hv": plain(frf_hv(G, inputs, outputs))}
    if q == 1 or p == q:
        out["H2"] = plain(frf_h2(G, inputs, outputs))
    if drives_list:
        out["Hr"] = plain(frf_hr(G, inputs, outputs, drives_list))
    out["H"] = out[estimator].copy().rename("H").assign_attrs(
        long_name=f"frequency response estimate ({estimator})")

    ordinary = plain(ordinary_coherence(G, inputs, outputs))
    multiple = plain(multiple_coherence(G, inputs, outputs))
    order_free = plain(partial_coherence_order_free(G, inputs, outputs))
    iy = channel_indices(G, outputs, "output")
    Gyy = auto_spectra(G)[iy]
    out.update(
        ordinary_coherence=ordinary,
        multiple_coherence=multiple,
        partial_coherence=plain(partial_coherence(G, inputs, outputs)),
        conditioned_coherence=plain(conditioned_coherence(G, inputs, outputs)),
        partial_coherence_order_free=order_free,
        coherent_output_spectrum=plain(coherent_output_spectrum(G, inputs, outputs)),
        multiple_coherent_output_spectrum=(multiple * Gyy).assign_attrs(
            long_name="multiple coherent output spectrum", units="(output unit)^2/Hz"),
    )
    magnitude_error = frf_magnitude_error(order_free, n_d_multi)
    out["H_magnitude_error"] = magnitude_error.assign_attrs(
        long_name="normalised random error of |H1| (one standard deviation)", units="1")
    out["H_phase_error"] = magnitude_error.copy().assign_attrs(
        long_name="random error of the phase of H1 (one standard deviation)", units="rad")
    out["ordinary_coherence_error"] = coherence_error(ordinary, n_d).assign_attrs(
        long_name="normalised random error of the ordinary coherence", units="1")
    out["multiple_coherence_error"] = coherence_error(multiple, n_d_multi).assign_attrs(
        long_name="normalised random error of the multiple coherence", units="1")

    auto = auto_spectra(G)
    units = [str(u) for u in G["row_units"].values]
    out["autospectrum"] = xr.DataArray(
        auto, dims=("channel", "frequency"),
        coords={"channel": channels, "frequency": G["frequency"],
                "channel_units": ("channel", units)},
        attrs={"long_name": "auto-spectral density", "units": "(channel unit)^2/Hz"},
    )
    out["spectral_matrix"] = plain(G)
    result = xr.Dataset(out)
    if drives_list:
        result = result.assign_coords(drive=drives_list)
    result.attrs.update(carried_attrs(G))
    result.attrs.update(
        overlap=G.attrs["overlap"],
        segment_duration_s=G.attrs["segment_duration_s"],
        convention=G.attrs["convention"],
        estimator=estimator,
        input_order=",".join(inputs),
        alpha=float(alpha),
        coherence_significance=float(coherence_significance(n_d, alpha)) if n_d > 1
        else float("nan"),
        spectral_density_error=float(spectral_density_error(n_d)),
    )
    return result
