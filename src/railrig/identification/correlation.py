"""Test–model correlation: MAC, frequency and damping differences, CoMAC, updating on modes.

Measured (identified) modes and model modes are compared on the sensor DOFs: the model's
shapes are its outputs' modal contributions ``C ψ_r`` (ψ_r the right eigenvector of the
state matrix), taken at the model outputs the sensors are (a channel map links file
channels such as ``"12:+Z"`` of a UFF 55 file to model outputs, with their sign).

Modal assurance criterion (Allemang & Brown 1982, *Proc. 1st IMAC*, 110-116)::

    MAC(x, a) = |x^H a|² / ((x^H x)(a^H a))            (0 … 1; 1 = the same shape)

Pairs are the assignment that maximises the total MAC (Hungarian algorithm,
``scipy.optimize.linear_sum_assignment``), kept when MAC ≥ ``mac_threshold``; the other
measured and model modes are named as unpaired.  For each pair: frequency difference
``(f_x − f_a)/f_a`` and damping difference ``ζ_x − ζ_a``.

Coordinate MAC per sensor j over the L pairs (Lieven & Ewins 1988, Spatial correlation of
mode shapes, the coordinate modal assurance criterion (COMAC), *Proc. 6th IMAC*, 690-695),
with each shape scaled to unit length::

    CoMAC_j = (Σ_r |x_jr| |a_jr|)² / (Σ_r |x_jr|² · Σ_r |a_jr|²)

A CoMAC well below 1 points at a sensor that disagrees with the model in every mode (wrong
position or direction, a bad channel).  It uses magnitudes, so a sensor's sign error shows in
the MACs of the pairs, not in its CoMAC.

Updating on modes: :func:`update_from_modes` fits model parameters to the paired measured
frequencies (and, optionally, 1 − MAC) by :func:`scipy.optimize.least_squares`, the pairs
re-formed at every evaluation; the residual of mode r is ``(f_a − f_x)/σ_r`` with σ_r the
measured standard error when given, else 1 % of f_x.  For updating on measured FRFs use
:func:`railrig.identification.updating.identify_parameters` on :func:`measured_frf`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.optimize
import xarray as xr

from ..errors import AnalysisError, InputError, Problem, check_labels
from .oma import mac

__all__ = ["model_modes", "rename_channels", "correlate", "plot_mac", "ModalUpdate",
           "update_from_modes", "measured_frf"]


def model_modes(model, outputs: Sequence[str], *, speed: float | None = None) -> xr.Dataset:
    """A model's modes on its outputs: ``frequency`` (Hz), ``damping_ratio``, ``shape``.

    ``shape`` [mode, channel] is ``C ψ_r`` for the named outputs, scaled to the largest
    component 1.
    """
    from ..analysis.modal import modal_analysis
    from ..equations.statespace import state_space

    system = state_space(model, speed=speed)
    check_labels("output", outputs, system.outputs)
    res = modal_analysis(system)
    C = system.select(outputs=list(outputs)).C
    shapes = []
    for m in res.modes:
        v = C @ res.right[:, m.index]
        k = int(np.argmax(np.abs(v)))
        shapes.append(v / v[k] if abs(v[k]) > 0 else v)
    n = len(res.modes)
    return xr.Dataset(
        {"frequency": ("mode", np.array([m.natural_frequency_hz for m in res.modes]),
                       {"units": "Hz"}),
         "damping_ratio": ("mode", np.array([m.damping_ratio for m in res.modes]),
                           {"units": "1"}),
         "shape": (("mode", "channel"), np.array(shapes).reshape(n, len(outputs)),
                   {"units": "1"})},
        coords={"mode": np.arange(1, n + 1), "channel": list(outputs),
                "label": ("mode", [m.label for m in res.modes])},
        attrs={"model": model.name})


def rename_channels(modes: xr.Dataset, channel_map) -> xr.Dataset:
    """Measured modes with their channels renamed (and signs applied) by a channel map.

    Channels not in the map are dropped; a map entry naming a channel the modes do not have
    is an error.
    """
    from .channelmap import ChannelMap, load_channel_map

    cmap = channel_map if isinstance(channel_map, ChannelMap) else load_channel_map(
        channel_map)
    have = [str(c) for c in modes["channel"].values]
    problems = [Problem(f"{c.where}.file", f"the modes have no channel '{c.file}'; they "
                        f"have {', '.join(repr(h) for h in have[:12])}"
                        + (" ..." if len(have) > 12 else ""), cmap.source)
                for c in cmap.channels if c.file not in have]
    if problems:
        raise InputError(problems, source=cmap.source)
    idx = [have.index(c.file) for c in cmap.channels]
    shape = modes["shape"].values[:, idx] * np.array([c.sign for c in cmap.channels])
    out = modes.drop_vars("shape").drop_dims("channel")
    out["shape"] = (("mode", "channel"), shape, modes["shape"].attrs)
    return out.assign_coords(channel=[c.output or c.input or c.label for c in cmap.channels])


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 0, v / np.where(n > 0, n, 1), v)


def correlate(measured: xr.Dataset, model: xr.Dataset, *,
              mac_threshold: float = 0.6) -> xr.Dataset:
    """MAC, pairs, frequency/damping differences and CoMAC of measured against model modes.

    Parameters
    ----------
    measured : xarray.Dataset
        ``frequency`` [mode], ``shape`` [mode, channel], optionally ``damping_ratio`` (from
        :func:`railrig.identification.oma.ssi_cov`,
        :func:`railrig.identification.formats.read_modes` renamed by
        :func:`rename_channels`, ...).
    model : xarray.Dataset
        The same for the model (:func:`model_modes`); the channels of ``measured`` must be
        among the model's.
    mac_threshold : float, optional
        Pairs with a lower MAC are not pairs.

    Returns
    -------
    xarray.Dataset
        ``mac`` [measured, model]; ``pair_measured``, ``pair_model`` [pair] (mode numbers),
        ``pair_mac``, ``frequency_measured``, ``frequency_model`` (Hz),
        ``frequency_difference`` (relative), ``damping_difference`` [pair]; ``comac``
        [channel]; attributes ``unpaired_measured`` and ``unpaired_model`` (mode numbers,
        comma separated).
    """
    channels = [str(c) for c in measured["channel"].values]
    check_labels("sensor channel", channels, [str(c) for c in model["channel"].values])
    X = np.asarray(measured["shape"].values, dtype=complex)
    A = np.asarray(model["shape"].sel(channel=channels).values, dtype=complex)
    M = mac(X.T, A.T)
    rows, cols = scipy.optimize.linear_sum_assignment(-M)
    keep = M[rows, cols] >= mac_threshold
    rows, cols = rows[keep], cols[keep]
    order = np.argsort(rows)
    rows, cols = rows[order], cols[order]
    fx = measured["frequency"].values[rows]
    fa = model["frequency"].values[cols]
    zx = (measured["damping_ratio"].values[rows] if "damping_ratio" in measured
          else np.full(rows.size, np.nan))
    za = model["damping_ratio"].values[cols]
    Xu, Au = _unit(X[rows]), _unit(A[cols])
    num = np.sum(np.abs(Xu) * np.abs(Au), axis=0) ** 2
    den = np.sum(np.abs(Xu) ** 2, axis=0) * np.sum(np.abs(Au) ** 2, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        comac = np.where(den > 0, num / den, np.nan)
    mx, ma = measured["mode"].values, model["mode"].values
    return xr.Dataset(
        {"mac": (("measured", "model"), M),
         "pair_measured": ("pair", mx[rows]), "pair_model": ("pair", ma[cols]),
         "pair_mac": ("pair", M[rows, cols]),
         "frequency_measured": ("pair", fx, {"units": "Hz"}),
         "frequency_model": ("pair", fa, {"units": "Hz"}),
         "frequency_difference": ("pair", (fx - fa) / fa, {"units": "1"}),
         "damping_difference": ("pair", zx - za, {"units": "1"}),
         "comac": ("channel", comac, {"units": "1"})},
        coords={"measured": mx, "model": ma, "channel": channels,
                "pair": np.arange(1, rows.size + 1),
                "frequency_of_measured": ("measured", measured["frequency"].values),
                "frequency_of_model": ("model", model["frequency"].values)},
        attrs={"mac_threshold": mac_threshold,
               "unpaired_measured": ",".join(str(m) for m in mx if m not in mx[rows]),
               "unpaired_model": ",".join(str(m) for m in ma if m not in ma[cols])})


def plot_mac(result: xr.Dataset, path: str | os.PathLike, *, title: str | None = None) -> None:
    """The MAC matrix as a labelled colour map with the pairs outlined (PNG/SVG/PDF)."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    from ..io import atomic_path

    M = result["mac"].values
    fig = Figure(figsize=(max(5.0, 2.0 + 0.55 * M.shape[1]), max(4.2, 1.8 + 0.5 * M.shape[0])))
    ax = fig.add_subplot()
    im = ax.imshow(M, vmin=0, vmax=1, cmap="viridis", origin="upper")
    fig.colorbar(im, ax=ax, label="MAC")
    ax.set_xticks(range(M.shape[1]), [f"{f:.2f}" for f in result["frequency_of_model"].values],
                  rotation=60, fontsize="small")
    ax.set_yticks(range(M.shape[0]),
                  [f"{f:.2f}" for f in result["frequency_of_measured"].values],
                  fontsize="small")
    ax.set_xlabel("model mode (Hz)")
    ax.set_ylabel("measured mode (Hz)")
    meas = list(result["measured"].values)
    mod = list(result["model"].values)
    for a, b in zip(result["pair_measured"].values, result["pair_model"].values, strict=True):
        ax.add_patch(Rectangle((mod.index(b) - 0.5, meas.index(a) - 0.5), 1, 1, fill=False,
                               ec="w", lw=1.5))
    for i in range(M.shape[0]):
        for j in range(M.shape[1]):
            ax.text(j, i, f"{M[i, j]:.2f}", ha="center", va="center", fontsize="x-small",
                    color="k" if M[i, j] > 0.6 else "w")
    ax.set_title(title or "MAC (pairs outlined)", fontsize="medium")
    fig.tight_layout()
    fmt = Path(path).suffix.lower().lstrip(".") or "png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=130)


# ----------------------------------------------------------------------------- updating
@dataclass(frozen=True, eq=False)
class ModalUpdate:
    """Result of :func:`update_from_modes`: ``parameters`` (dim ``parameter``: ``nominal``,
    ``estimate``, ``standard_error``, ``relative_change``), the updated ``model`` and its
    ``correlation`` with the measured modes."""

    parameters: xr.Dataset
    model: object
    correlation: xr.Dataset
    success: bool
    message: str


def update_from_modes(model, measured: xr.Dataset, parameters: Sequence, *,
                      mac_threshold: float = 0.6, use_mac: bool = False,
                      speed: float | None = None) -> ModalUpdate:
    """Fit model parameters to measured modal frequencies (and shapes) by least squares.

    Parameters
    ----------
    model : Model
    measured : xarray.Dataset
        Measured modes on model outputs (channels named after them; see
        :func:`rename_channels`).  ``frequency_std`` (Hz), if present, weights the residuals.
    parameters : sequence of str or railrig.identification.updating.Parameter
        Model parameter paths (``"elements.k1.k"``) or ``"name=path1,path2"``.
    mac_threshold : float, optional
        Pairing threshold (see :func:`correlate`).
    use_mac : bool, optional
        Add ``1 − MAC`` of each pair to the residuals.
    speed : float, optional
        Vehicle speed (m/s) for speed-dependent models.

    Returns
    -------
    ModalUpdate

    Raises
    ------
    AnalysisError
        If fewer pairs than parameters are found.
    """
    from .updating import Parameter

    params = [Parameter.of(p) for p in parameters]
    nominal = np.array([model.get_parameter(p.paths[0]) for p in params])
    channels = [str(c) for c in measured["channel"].values]
    fx_all = measured["frequency"].values
    sx_all = (measured["frequency_std"].values if "frequency_std" in measured
              else np.full(fx_all.size, np.nan))
    sx_all = np.where(np.isfinite(sx_all) & (sx_all > 0), sx_all, 0.01 * fx_all)

    def build(theta):
        values = {}
        for p, v in zip(params, nominal * theta, strict=True):
            for path in p.paths:
                values[path] = float(v)
        return model.with_parameters(values)

    def residuals(theta):
        updated = build(theta)
        corr = correlate(measured, model_modes(updated, channels, speed=speed),
                         mac_threshold=mac_threshold)
        idx = [list(measured["mode"].values).index(m) for m in corr["pair_measured"].values]
        r = (corr["frequency_model"].values - corr["frequency_measured"].values) / sx_all[idx]
        # a lost pair costs as much as a 10-sigma miss, so the fit does not buy a lower cost
        # by losing modes
        lost = measured.sizes["mode"] - corr.sizes["pair"]
        extra = [10.0] * lost
        if use_mac:
            extra += list(1.0 - corr["pair_mac"].values)
        return np.concatenate([r, extra])

    r0 = residuals(np.ones(len(params)))
    if r0.size < len(params):
        raise AnalysisError(f"{r0.size} paired mode(s) cannot determine {len(params)} "
                            "parameter(s)")
    sol = scipy.optimize.least_squares(residuals, np.ones(len(params)), x_scale=1.0,
                                       diff_step=1e-6, method="trf")
    J = sol.jac
    try:
        cov = np.linalg.inv(J.T @ J)
        se = np.sqrt(np.diag(cov)) * nominal
    except np.linalg.LinAlgError:
        se = np.full(len(params), np.nan)
    estimate = nominal * sol.x
    updated = build(sol.x)
    corr = correlate(measured, model_modes(updated, channels, speed=speed),
                     mac_threshold=mac_threshold)
    names = [p.name for p in params]
    table = xr.Dataset(
        {"nominal": ("parameter", nominal), "estimate": ("parameter", estimate),
         "standard_error": ("parameter", se),
         "relative_change": ("parameter", estimate / nominal - 1.0)},
        coords={"parameter": names},
        attrs={"cost": float(sol.cost), "n_residuals": int(sol.fun.size)})
    return ModalUpdate(table, updated, corr, bool(sol.success), str(sol.message))


def measured_frf(path: str | os.PathLike, channel_map=None, *, model=None) -> xr.Dataset:
    """FRFs from a UFF 58 file, renamed to model outputs/inputs and scaled to SI by a map.

    Each FRF ``H_oi`` in (output unit)/(input unit) as written is multiplied by
    ``(s_o k_o σ_o)/(s_i k_i σ_i)``: unit scale to SI ``s``, calibration factor ``k`` and
    sign ``σ`` of the output and the input channel (offsets do not enter an FRF).  The
    entries' ``unit`` fields give the units; with ``model`` the dimensions are checked.
    """
    from .channelmap import (
        ChannelMap,
        check_dimension,
        load_channel_map,
        model_channels,
        resolve,
        to_si,
    )
    from .formats import read_frf

    frf = read_frf(path)
    if channel_map is None:
        return frf
    cmap = channel_map if isinstance(channel_map, ChannelMap) else load_channel_map(
        channel_map)
    table = model_channels(model) if model is not None else None
    by_file = {c.file: c for c in cmap.channels}
    problems = []
    scales, names = {}, {}
    for axis in ("output", "input"):
        for ch in frf[axis].values:
            spec = by_file.get(str(ch))
            if spec is None:
                problems.append(Problem(axis, f"FRF {axis} '{ch}' is not in the channel map",
                                        str(path)))
                continue
            name, _, target, model_unit = resolve(spec, model, table)
            scale, _ = to_si(spec.unit or "1", f"{spec.where}.unit")
            if model_unit is not None:
                check_dimension(spec, spec.unit or "", target, model_unit, str(path))
            scales[(axis, str(ch))] = scale * spec.factor * spec.sign
            names[(axis, str(ch))] = name
    if problems:
        raise InputError(problems, source=str(path))
    so = np.array([scales[("output", str(c))] for c in frf["output"].values])
    si = np.array([scales[("input", str(c))] for c in frf["input"].values])
    out = frf.copy()
    out["H"] = frf["H"] * (so[:, None] / si[None, :])[:, :, None]
    out = out.assign_coords(output=[names[("output", str(c))] for c in frf["output"].values],
                            input=[names[("input", str(c))] for c in frf["input"].values])
    return out
