"""The plot of a spectral estimate: FRF magnitude and phase over the coherence.

Draws the result of :func:`railrig.identification.spectral.estimate` (one output/input pair):
the chosen estimate with its random-error band, the other estimates thin, and the coherences
with the zero-coherence significance level under them.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import xarray as xr

from ..errors import InputError, check_labels
from ..io import atomic_path

__all__ = ["plot_estimate"]


def _broken(f: np.ndarray, values: np.ndarray, reference: np.ndarray | None = None):
    """Insert NaN where the wrapped phase ``reference`` (default ``values``) jumps by > 180."""
    ref = values if reference is None else reference
    jumps = np.flatnonzero(np.abs(np.diff(ref)) > 180.0) + 1
    return np.insert(f, jumps, np.nan), np.insert(values, jumps, np.nan)


def plot_estimate(
    result: xr.Dataset,
    output: str,
    input: str,
    path: str | os.PathLike,
    *,
    estimators: Sequence[str] | None = None,
    band: float = 2.0,
    title: str | None = None,
) -> None:
    """Plot an FRF (magnitude and phase) with the coherence in a panel under it.

    The magnitude (log scale) and phase (deg) of the chosen estimate ``H`` are drawn with a
    band of ``band`` standard deviations of its random error; the other estimates available
    (H1, H2, Hv, Hr) are drawn thin for comparison.  The bottom panel shows the ordinary
    coherence, for several inputs also the multiple and order-free partial coherence, and
    the zero-coherence significance level.  Written atomically (PNG, SVG or PDF by suffix).

    Parameters
    ----------
    result : xarray.Dataset
        From :func:`railrig.identification.spectral.estimate`.
    output, input : str
        The output and input channel of the FRF.
    path : str or path-like
        File to write; ``.png``, ``.svg`` or ``.pdf``.
    estimators : sequence of str, optional
        Estimates to draw besides ``H``.  Default: all in ``result``.
    band : float, optional
        Width of the error band, in standard deviations; 0 for none.
    title : str, optional
        Figure title.  Default: "output / input".

    Raises
    ------
    LabelError
        If ``output`` or ``input`` is not in ``result``.
    InputError
        For an unsupported file type.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in ("png", "svg", "pdf"):
        raise InputError(f"plot file must end in .png, .svg or .pdf, got '{path.suffix}'")
    check_labels("output channel", [output], [str(v) for v in result["output"].values])
    check_labels("input channel", [input], [str(v) for v in result["input"].values])
    sel = {"output": output, "input": input}
    f = result["frequency"].values
    keep = f > 0  # log frequency axis
    f = f[keep]
    chosen = result.attrs.get("estimator", "H1")
    H = result["H"].sel(sel).values[keep]
    unit_out = str(result["H"]["output_units"].sel(output=output).values)
    unit_in = str(result["H"]["input_units"].sel(input=input).values)
    unit = f"({unit_out or '-'})/({unit_in or '-'})"
    if estimators is None:
        estimators = [e for e in ("H1", "H2", "Hv", "Hr") if e in result and e != chosen]

    fig = Figure(figsize=(8.0, 7.5), layout="constrained")
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(3, 1, height_ratios=[2.2, 1.4, 1.2])
    ax_mag = fig.add_subplot(grid[0])
    ax_phase = fig.add_subplot(grid[1], sharex=ax_mag)
    ax_coh = fig.add_subplot(grid[2], sharex=ax_mag)

    styles = {"H1": "tab:blue", "H2": "tab:orange", "Hv": "tab:green", "Hr": "tab:purple"}
    magnitude = np.abs(H)
    phase = np.degrees(np.angle(H))  # wrapped: unwrapping drifts where the coherence is low
    shown = [magnitude]
    for name in estimators:
        if name not in result or name == chosen:
            continue
        other = result[name].sel(sel).values[keep]
        shown.append(np.abs(other))
        ax_mag.loglog(f, np.abs(other), color=styles.get(name, "0.3"), lw=0.9, alpha=0.8,
                      label=name)
        ax_phase.semilogx(*_broken(f, np.degrees(np.angle(other))),
                          color=styles.get(name, "0.3"), lw=0.9, alpha=0.8)
    if band > 0 and "H_magnitude_error" in result:
        eps = result["H_magnitude_error"].sel(sel).values[keep]
        low = magnitude * np.clip(1.0 - band * eps, 1e-3, None)
        ax_mag.fill_between(f, low, magnitude * (1.0 + band * eps), color="0.82", lw=0,
                            label=f"±{band:g}σ random error of |H1|", zorder=0)
        spread = np.degrees(band * eps)
        spread = np.where(spread < 180.0, spread, np.nan)
        f_b, lower = _broken(f, phase - spread, phase)
        _, upper = _broken(f, phase + spread, phase)
        ax_phase.fill_between(f_b, lower, upper, color="0.82", lw=0, zorder=0)
    color = styles.get(chosen, "k")
    ax_mag.loglog(f, magnitude, color=color, lw=1.8, label=f"{chosen} (chosen)")
    ax_phase.semilogx(*_broken(f, phase), color=color, lw=1.8)
    finite = np.concatenate([m[np.isfinite(m) & (m > 0)] for m in shown])
    if finite.size:  # scale to the estimates, not to the error band
        ax_mag.set_ylim(finite.min() / 2.0, finite.max() * 2.0)
    ax_mag.set_ylabel(f"|H|  [{unit}]")
    handles, labels = ax_mag.get_legend_handles_labels()
    first = [k for k, label in enumerate(labels) if label.endswith("(chosen)")]
    rest = [k for k in range(len(labels)) if k not in first]
    ax_mag.legend([handles[k] for k in first + rest], [labels[k] for k in first + rest],
                  loc="best", fontsize="small")
    ax_phase.set_ylabel("phase  [deg]")
    ax_phase.set_ylim(-190.0, 190.0)
    ax_phase.set_yticks([-180, -90, 0, 90, 180])

    ax_coh.semilogx(f, result["ordinary_coherence"].sel(sel).values[keep], color="k", lw=1.2,
                    label="ordinary γ²")
    if result.sizes["input"] > 1:
        ax_coh.semilogx(f, result["multiple_coherence"].sel(output=output).values[keep],
                        color="tab:red", lw=1.0, label="multiple γ²(y:x)")
        ax_coh.semilogx(f, result["partial_coherence_order_free"].sel(sel).values[keep],
                        color="tab:cyan", lw=1.0, label="partial γ² (given other inputs)")
    level = result.attrs.get("coherence_significance")
    if level is not None and np.isfinite(level):
        ax_coh.axhline(level, color="0.4", ls="--", lw=0.8,
                       label=f"zero-coherence level, α = {result.attrs.get('alpha', 0.05):g}")
    ax_coh.set_ylim(0.0, 1.05)
    ax_coh.set_ylabel("coherence  [-]")
    ax_coh.set_xlabel("frequency  [Hz]")
    ax_coh.legend(loc="lower left", fontsize="small")
    for ax in (ax_mag, ax_phase, ax_coh):
        ax.grid(True, which="both", lw=0.4, alpha=0.5)
        ax.set_xlim(f[0], f[-1])
    for ax in (ax_mag, ax_phase):
        ax.tick_params(labelbottom=False)
    info = (f"n_d = {result.attrs.get('n_d', float('nan')):.1f}, "
            f"B_e = {result.attrs.get('resolution_bandwidth_hz', float('nan')):.3g} Hz, "
            f"window {result.attrs.get('window', '?')}")
    fig.suptitle(title if title is not None else f"{output} / {input}    ({info})",
                 fontsize="medium")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=150)
