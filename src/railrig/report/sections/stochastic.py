"""The stochastic-response section: the stand's exciters driven as if running at speed V over an
FRA/AAR track class.

Each exciter is delayed by its distance behind the front one
(:func:`railrig.analysis.stochastic.output_psd` with the temporal track spectrum of
:mod:`railrig.vehicle.track`): output PSDs (one-sided, unit²/Hz) and RMS values of the chosen
outputs, and the mode that makes each PSD peak (:func:`mode_contributions`).  SI units,
frequency in Hz.
"""

from __future__ import annotations

from html import escape
from typing import TYPE_CHECKING, Any

import numpy as np

from ..analysis import frequency_grid
from ..context import ReportContext
from ..html import PALETTE, fmt, plot_values, table
from ..pdf import (
    INK,
    chunks,
    draw_table,
    new_page,
    note,
    style_axes,
)
from ..spec import SectionSpec

if TYPE_CHECKING:
    from matplotlib.backends.backend_pdf import PdfPages

RUNNING_SPEED = 160 / 3.6
"""m/s: the running speed imitated when the report is given none (as the comfort section)."""
STOCHASTIC_BAND_HZ = (0.1, 80.0)
"""Hz: band of the output PSDs and of the RMS integration.  Track spectra fall as f⁻⁴ above
their corner and comfort weightings vanish above 80 Hz; below 0.1 Hz the stand's strokes, not
the vehicle, limit the test."""
MAX_STOCHASTIC_OUTPUTS = 30


def unit_label(u: str) -> str:
    """The unit as shown on an axis (``"1"`` for a dimensionless output)."""
    return u or "1"


REACHED = 1e-6
"""An output whose RMS is below this fraction of the largest RMS of the same unit is not
reached by the excitation (by symmetry; its value is rounding)."""


def mode_contributions(ctx: ReportContext, drives: list[dict[str, Any]], output: str,
                       f: float, spectra: dict[str, float]) -> dict[int, float]:
    """Share of every oscillatory mode in the PSD of ``output`` at ``f`` Hz.

    For one direction the exciters carry one profile with delays ``τ_i``, so the output
    spectrum is ``S_y = |G|² S_track`` with ``G = Σ_i H_i e^{−jωτ_i}`` (rank one).  The modal
    expansion ``H = Σ_k [R_k/(jω − λ_k) + R̄_k/(jω − λ̄_k)] + (real and rigid terms)`` with
    residues ``R_k = (C v_k)(w_kᴴ B)/(w_kᴴ v_k)`` splits ``G = Σ_k G_k + G_rest``, and mode k's
    share of ``S_y`` is ``Re(Ḡ G_k) / |G|²`` (the shares and the rest add up to 1); directions
    are independent, so their spectra add, weighted by ``spectra[direction]`` (m²/Hz).
    """
    sys_, modal = ctx.system, ctx.modal
    o = sys_.outputs.index(output)
    s = 2j * np.pi * f
    total, parts = 0.0, {m.number: 0.0 for m in modal.modes}
    for dr in drives:
        idx = [sys_.inputs.index(n) for n in dr["inputs"]]
        phase = np.exp(-s * np.asarray(dr["delays"]))
        b = sys_.B[:, idx] @ phase                               # one combined drive column
        n = sys_.A.shape[0]
        G = sys_.C[o] @ np.linalg.solve(s * np.eye(n) - sys_.A, b) + (
            (sys_.D[o, idx] + s * sys_.D1[o, idx]) @ phase)
        weight = spectra[dr["direction"]]
        total += weight * abs(G) ** 2
        for m in modal.modes:
            v, w = modal.right[:, m.index], modal.left[:, m.index]
            denom = w.conj() @ v
            if abs(denom) == 0:
                continue
            r = (sys_.C[o] @ v) * (w.conj() @ b) / denom
            rc = (sys_.C[o] @ v.conj()) * (w @ b) / denom.conjugate()  # the conjugate pole
            g_k = r / (s - m.eigenvalue) + rc / (s - np.conj(m.eigenvalue))
            parts[m.number] += weight * float(np.real(np.conj(G) * g_k))
    if total <= 0:
        return {}
    return {k: v / total for k, v in parts.items()}


def _peak_mode(ctx: ReportContext, drives: list[dict[str, Any]], output: str, f: float,
               spectra: dict[str, float]) -> str:
    """The mode that makes the PSD peak of ``output`` at ``f`` Hz: the one with the largest
    share of the output's PSD there (:func:`mode_contributions`), not the nearest in
    frequency (a lightly damped mode nearby may contribute nothing to this output)."""
    if not np.isfinite(f) or f <= 0:
        return ""
    shares = mode_contributions(ctx, drives, output, f, spectra)
    if not shares:
        return ""
    number = max(shares, key=shares.get)
    share = shares[number]
    if share < 0.2:
        return (f"no single mode (largest share {100 * share:.0f} %: the drive's spectrum "
                "and several modes make this peak)")
    m = ctx.modal.mode(number)
    return f"{m.number}: {m.label} ({m.natural_frequency_hz:.3g} Hz, {100 * share:.0f} %)"


def _mode_lines(ctx: ReportContext, fmin: float, fmax: float) -> list[dict[str, Any]]:
    return [{"type": "line", "xref": "x", "yref": "paper", "x0": m.natural_frequency_hz,
             "x1": m.natural_frequency_hz, "y0": 0.0, "y1": 1.0,
             "line": {"color": "rgba(90,90,90,0.18)", "width": 1}}
            for m in ctx.modal.modes if fmin <= m.natural_frequency_hz <= fmax]


def stochastic_outputs(ctx: ReportContext) -> list[str]:
    """The outputs of the stochastic section: those of the chosen channels when channels were
    given, else every model output (at most 30)."""
    if ctx.channels_given:
        return list(dict.fromkeys(o for _, o in ctx.channels))
    return [o.name for o in ctx.model.outputs][:MAX_STOCHASTIC_OUTPUTS]


def _stochastic_grid(ctx: ReportContext) -> np.ndarray:
    """Log-spaced over :data:`STOCHASTIC_BAND_HZ` plus the peak-refining points of
    :func:`~railrig.report.analysis.frequency_grid` that fall in the band (the RMS is a
    trapezoidal integral: lightly damped peaks must be resolved)."""
    lo, hi = STOCHASTIC_BAND_HZ
    refined = frequency_grid(ctx.modal, n=200)
    grid = np.concatenate([np.geomspace(lo, hi, 800), refined[(refined >= lo)
                                                               & (refined <= hi)]])
    return np.unique(grid)


def compute(ctx: ReportContext) -> dict[str, Any] | None:
    """The section's data for ``ctx`` (``None``: nothing to show for this model)."""
    from ...analysis.stochastic import output_psd
    from ...vehicle.running import exciter_positions
    from ...vehicle.track import track_psd_temporal, track_spectrum

    speed = ctx.speed if ctx.speed else RUNNING_SPEED
    track_class = int(ctx.track_class)
    track_spectrum(track_class)  # ModelError for an unknown class, before any work
    by_dir = {d: exciter_positions(ctx.model, d) for d in ("vertical", "lateral")}
    by_dir = {d: p for d, p in by_dir.items() if p}
    base = {"speed": speed, "track_class": track_class}
    if not by_dir:
        return {**base, "reason": f"model '{ctx.model.name}' has no exciters (displacement "
                "inputs or actuator commands with a position along the track), so it cannot "
                "be driven as if running; expected a vehicle on a stand such as "
                "coach-on-stand"}
    outputs = stochastic_outputs(ctx)
    if not outputs:
        return {**base, "reason": f"model '{ctx.model.name}' has no outputs"}
    f = _stochastic_grid(ctx)
    front = max(x for p in by_dir.values() for x in p.values())
    psd = np.zeros((len(outputs), f.size))
    drives = []
    for d, pos in by_dir.items():
        names = sorted(pos, key=lambda n: -pos[n])
        delays = {n: (front - pos[n]) / speed for n in names}
        res = output_psd(ctx.system, lambda ff, d=d: track_psd_temporal(ff, speed, track_class,
                                                                        d),
                         f, delays=delays, inputs=names, outputs=outputs)
        # vertical and lateral irregularities are independent: their output spectra add
        psd += res.psd.values
        drives.append({"direction": d, "inputs": names,
                       "delays": [delays[n] for n in names]})
    units = dict(zip(ctx.system.outputs, ctx.system.output_units, strict=True))
    rms = np.sqrt(np.maximum(np.trapezoid(psd, f, axis=-1), 0.0))
    peak = f[np.argmax(psd, axis=-1)]
    top = {}
    for k, o in enumerate(outputs):
        top[units.get(o, "")] = max(top.get(units.get(o, ""), 0.0), float(rms[k]))
    rows = []
    for k, o in enumerate(outputs):
        reached = rms[k] > REACHED * top[units.get(o, "")]
        where = ""
        if reached and peak[k] >= f[-1]:
            where = f"rises to the band edge ({f[-1]:g} Hz)"
        elif reached:
            fk = float(peak[k])
            spectra = {dr["direction"]: float(track_psd_temporal(np.array([fk]), speed,
                                                                 track_class,
                                                                 dr["direction"])[0])
                       for dr in drives}
            where = _peak_mode(ctx, drives, o, fk, spectra)
        rows.append({"output": o, "unit": units.get(o, ""), "rms": float(rms[k]),
                     "reached": bool(reached),
                     "peak_hz": float(peak[k]) if reached else float("nan"), "mode": where})
    return {**base, "frequency": f, "psd": psd, "outputs": outputs, "rows": rows,
            "units": [units.get(o, "") for o in outputs], "drives": drives,
            "band": [float(f[0]), float(f[-1])]}


def unit_groups(d: dict[str, Any]) -> list[tuple[str, list[int]]]:
    """The outputs reached by the excitation, grouped by unit: ``[(unit, [index, ...])]``
    (one PSD plot each)."""
    groups: dict[str, list[int]] = {}
    for k, u in enumerate(d["units"]):
        groups.setdefault(u, []).append(k)
    out = []
    for u, idx in groups.items():
        top = max(d["rows"][k]["rms"] for k in idx)
        shown = [k for k in idx if d["rows"][k]["reached"]] if top > 0 else []
        if shown:
            out.append((u, shown))
    return out


def _psd_figure(ctx: ReportContext, d: dict[str, Any], unit: str, idx: list[int]) -> dict:
    f = d["frequency"]
    traces = []
    for j, k in enumerate(idx):
        y = np.where(d["psd"][k] > 0, d["psd"][k], np.nan)
        traces.append({"x": plot_values(f), "y": plot_values(y), "type": "scatter", "mode": "lines",
                       "name": d["outputs"][k], "line": {"color": PALETTE[j % len(PALETTE)],
                                                         "width": 1.6},
                       "hovertemplate": d["outputs"][k] + "<br>%{x:.4g} Hz<br>%{y:.3g} "
                       f"({unit_label(unit)})²/Hz<extra></extra>"})
    vals = d["psd"][idx]
    pos = vals[vals > 0]
    hi = float(pos.max()) if pos.size else 1.0
    lo = max(float(pos.min()) if pos.size else hi * 1e-7, hi * 1e-7)
    rows = -(-len(idx) // 6)  # legend rows under the plot (about six names per row)
    return {"data": traces, "layout": {
        "height": 400 + 22 * rows, "margin": {"l": 80, "r": 20, "t": 30, "b": 70 + 22 * rows},
        "hovermode": "closest",
        "xaxis": {"type": "log", "title": {"text": "frequency [Hz]"},
                  "range": [float(np.log10(f[0])), float(np.log10(f[-1]))]},
        "yaxis": {"type": "log", "title": {"text": f"PSD [({unit_label(unit)})²/Hz]"},
                  "range": [float(np.log10(lo)) - 0.2, float(np.log10(hi)) + 0.3],
                  "exponentformat": "power"},
        "legend": {"orientation": "h", "y": -0.2, "yanchor": "top"},
        "plot_bgcolor": "#fbfcfe", "shapes": _mode_lines(ctx, float(f[0]), float(f[-1]))}}


def drive_text(d: dict[str, Any]) -> str:
    """The drive in words: per direction, the exciters and their delays."""
    parts = []
    for dr in d["drives"]:
        delays = ", ".join(f"{n} {1e3 * t:.0f} ms" for n, t in zip(dr["inputs"], dr["delays"],
                                                                     strict=True))
        parts.append(f"{dr['direction']} irregularity on {len(dr['inputs'])} exciters "
                     f"(delays {delays})")
    return "; ".join(parts)


def html_fragment(ctx: ReportContext, d: dict[str, Any]) -> str:
    """The section as an HTML fragment (model-supplied text escaped); plotly figures go
    to ``ctx.figures``."""
    if "reason" in d:
        return f'<p class="note">Not computed: {escape(d["reason"])}.</p>'
    head = (f'<div class="verdict"><p>The exciters driven as if the vehicle ran at '
            f'<b>{d["speed"]:.4g} m/s ({3.6 * d["speed"]:.0f} km/h)</b> over an FRA/AAR class '
            f'{d["track_class"]} track.</p></div>'
            f'<p class="note">{escape(drive_text(d))}. Output spectral densities '
            'S<sub>yy</sub> = H S<sub>uu</sub> H<sup>H</sup> with the cross-spectra of the '
            'delayed profile (railrig.analysis.stochastic.output_psd, temporal track spectrum of '
            'railrig.vehicle.track); RMS by trapezoidal integration over '
            f'{d["band"][0]:g}–{d["band"][1]:g} Hz. Grey lines: natural frequencies.</p>')
    parts = [head]
    for g, (unit, idx) in enumerate(unit_groups(d)):
        div = f"stoch{g}"
        ctx.figures[div] = _psd_figure(ctx, d, unit, idx)
        parts.append(f'<div id="{div}" class="plot"></div>')
    rows = [[r["output"], r["unit"], fmt(r["rms"]) if r["reached"] else
             f"{fmt(r['rms'], 2)} (not reached)",
             f"{r['peak_hz']:.3g}" if np.isfinite(r["peak_hz"]) else "",
             r["mode"]] for r in d["rows"]]
    parts.append("<h3>RMS values</h3>" + table(
        ["output", "unit", "RMS", "PSD peak [Hz]", "peak from mode"], rows, "rms")
        + '<p class="note">"not reached": the excitation does not reach this output (by '
        'symmetry: left and right rails carry the same profile); its value is rounding. '
        'Peak from mode: the mode with the largest share of the output\'s PSD at the peak '
        '(its modal term of the delayed-drive response, Re(Ḡ G_k)/|G|²), with that share.</p>')
    return "".join(parts)


def _draw_mode_lines(ax, ctx: ReportContext, fmin: float, fmax: float) -> None:
    for m in ctx.modal.modes:
        if fmin <= m.natural_frequency_hz <= fmax:
            ax.axvline(m.natural_frequency_hz, color="0.6", lw=0.4, alpha=0.5)


def pdf_pages(ctx: ReportContext, d: dict[str, Any], pages: PdfPages) -> None:
    """The section's A4 pages, added to ``pages``."""
    fig = new_page("Stochastic response when running", ctx)
    if "reason" in d:
        note(fig, 0.88, "Not computed: " + d["reason"] + ".", size=10, colour=INK)
        pages.savefig(fig)
        return
    y = note(fig, 0.9, f"The exciters driven as if the vehicle ran at {d['speed']:.4g} m/s "
              f"({3.6 * d['speed']:.0f} km/h) over an FRA/AAR class {d['track_class']} track.",
              size=10.5, colour=INK)
    note(fig, y, drive_text(d) + f". RMS by trapezoidal integration over "
          f"{d['band'][0]:g}–{d['band'][1]:g} Hz; grey lines: natural frequencies.")
    groups = unit_groups(d)[:2]
    f = d["frequency"]
    for g, (unit, idx) in enumerate(groups):
        w = 0.88 / len(groups)
        ax = fig.add_axes((0.07 + g * w, 0.12, w - 0.07, 0.66))
        for j, k in enumerate(idx):
            ax.loglog(f, np.where(d["psd"][k] > 0, d["psd"][k], np.nan),
                      color=PALETTE[j % len(PALETTE)], lw=1.0, label=d["outputs"][k])
        _draw_mode_lines(ax, ctx, f[0], f[-1])
        vals = d["psd"][idx]
        hi = float(vals.max())
        ax.set_ylim(max(float(vals[vals > 0].min()), hi * 1e-7) / 2, hi * 3)
        ax.set_xlim(f[0], f[-1])
        ax.set_xlabel("frequency [Hz]", fontsize=8.5)
        ax.set_ylabel(f"PSD [({unit_label(unit)})²/Hz]", fontsize=8.5)
        ax.legend(fontsize=6, ncol=2 if len(idx) > 6 else 1, loc="lower left")
        style_axes(ax)
    pages.savefig(fig)
    rows = [[r["output"], r["unit"], f"{r['rms']:.4g}" if r["reached"] else
             f"{r['rms']:.2g} (not reached)",
             f"{r['peak_hz']:.3g}" if np.isfinite(r["peak_hz"]) else "", r["mode"]]
            for r in d["rows"]]
    for k, chunk in enumerate(chunks(rows, 30)):
        fig = new_page("Stochastic response — RMS values" + (" (cont.)" if k else ""), ctx)
        ax = fig.add_axes((0.04, 0.04, 0.92, 0.86))
        draw_table(ax, ["output", "unit", "RMS", "PSD peak [Hz]", "peak from mode"], chunk,
               col_widths=[0.2, 0.1, 0.12, 0.12, 0.46], fontsize=8)
        pages.savefig(fig)


SECTION = SectionSpec("stochastic", "Stochastic response when running", compute,
                      html_fragment, pdf_pages, requires="railrig.analysis.stochastic",
                      default=False, order=45)
