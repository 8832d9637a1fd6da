"""The frequency-response section: Bode plots of the chosen channels with the modes that make
their peaks (:func:`railrig.report.analysis.peak_modes`)."""

from __future__ import annotations

import textwrap
from html import escape
from typing import TYPE_CHECKING, Any

import numpy as np

from ..analysis import frf_matrix, peak_modes
from ..context import ReportContext
from ..pdf import (
    MUTED,
    new_page,
)
from ..spec import SectionSpec

if TYPE_CHECKING:
    from matplotlib.backends.backend_pdf import PdfPages


def compute(ctx: ReportContext) -> dict[str, Any] | None:
    """The section's data for ``ctx`` (``None``: nothing to show for this model)."""
    if not ctx.channels:
        return None
    f = ctx.frequency
    ins = list(dict.fromkeys(i for i, _ in ctx.channels))
    outs = list(dict.fromkeys(o for _, o in ctx.channels))
    H = frf_matrix(ctx.system, f, ins, outs)
    sys_ = ctx.system
    units_in = dict(zip(sys_.inputs, sys_.input_units, strict=True))
    units_out = dict(zip(sys_.outputs, sys_.output_units, strict=True))
    channels = []
    for i, o in ctx.channels:
        h = H[outs.index(o), ins.index(i)]
        peaks = _merge_close([(num, share, ctx.modal.mode(num)) for num, share in
                              peak_modes(ctx.modal, i, o, top=6)])[:4]
        channels.append({
            "input": i, "output": o, "h": h,
            "units": f"{units_out.get(o, '')}/{units_in.get(i, '')}",
            "peaks": peaks,
        })
    return {"frequency": f, "channels": channels,
            "modes": [(m.number, m.natural_frequency_hz, m.label) for m in ctx.modal.modes]}


def _merge_close(peaks, rtol: float = 0.01):
    """Peaks of modes within ``rtol`` in frequency (symmetric pairs) merged into one entry
    ``(numbers "32, 33", share, label of the first, frequency)``."""
    merged: list[list] = []
    for num, share, md in peaks:
        fn = md.natural_frequency_hz
        for m in merged:
            if abs(m[3] - fn) <= rtol * fn:
                m[0] = f"{m[0]}, {num}"
                m[1] = max(m[1], share)
                break
        else:
            merged.append([str(num), share, md.label, fn])
    return [tuple(m) for m in merged]


def _frf_figure(d: dict[str, Any], ch: dict[str, Any]) -> dict[str, Any]:
    f = d["frequency"]
    h = ch["h"]
    mag = np.abs(h)
    phase = np.degrees(np.unwrap(np.angle(h)))
    pos = mag[mag > 0]
    lo = float(pos.min()) if pos.size else 1e-12
    hi = float(mag.max()) if mag.size and mag.max() > 0 else 1.0
    traces = [
        {"x": f.tolist(), "y": mag.tolist(), "type": "scatter", "mode": "lines",
         "name": "|H|", "line": {"color": "#1f5fa8", "width": 2}, "xaxis": "x", "yaxis": "y",
         "hovertemplate": "%{x:.4g} Hz<br>|H| = %{y:.4g} " + ch["units"] + "<extra></extra>"},
        {"x": f.tolist(), "y": phase.tolist(), "type": "scatter", "mode": "lines",
         "name": "phase", "line": {"color": "#6a7b8c", "width": 1.5}, "xaxis": "x",
         "yaxis": "y2", "hovertemplate": "%{x:.4g} Hz<br>%{y:.1f}°<extra></extra>"},
    ]
    fmin, fmax = float(f.min()), float(f.max())
    shapes, annotations = [], []
    for _num, fn, _label in d["modes"]:
        if fmin <= fn <= fmax:
            shapes.append({"type": "line", "xref": "x", "yref": "paper", "x0": fn, "x1": fn,
                           "y0": 0.0, "y1": 1.0, "line": {"color": "rgba(90,90,90,0.18)",
                                                           "width": 1}})
    marked = {int(n) for nums, *_ in ch["peaks"] for n in str(nums).split(", ")}
    last_x, level = None, 0
    for num, _share, label, fn in sorted(ch["peaks"], key=lambda p: p[3]):
        shapes.append({"type": "line", "xref": "x", "yref": "paper", "x0": fn, "x1": fn,
                       "y0": 0.0, "y1": 1.0, "line": {"color": "#d0312d", "width": 1.2,
                                                       "dash": "dot"}})
        x = float(np.log10(fn))
        # neighbouring tags closer than 6 % of the axis width go one row higher
        span = float(np.log10(fmax) - np.log10(fmin)) or 1.0
        level = level + 1 if last_x is not None and x - last_x < 0.06 * span else 0
        last_x = x
        annotations.append({"x": x, "y": 1.0, "xref": "x", "yref": "paper",
                            "text": f"<b>{escape(str(num))}</b>", "showarrow": False,
                            "yanchor": "bottom", "yshift": 2 + 13 * level,
                            "hovertext": f"mode {escape(str(num))}: {escape(label)} "
                            f"({fn:.4g} Hz)", "font": {"size": 11, "color": "#a02020"},
                            "bgcolor": "rgba(255,255,255,0.85)"})
    traces.append({"x": [fn for num, fn, _ in d["modes"] if fmin <= fn <= fmax],
                   "y": [lo] * sum(fmin <= fn <= fmax for _, fn, _ in d["modes"]),
                   "type": "scatter", "mode": "markers", "name": "natural frequencies",
                   "marker": {"symbol": "triangle-up", "size": 7, "color": [
                       "#d0312d" if num in marked else "#9aa5b1" for num, fn, _ in d["modes"]
                       if fmin <= fn <= fmax]},
                   "text": [f"mode {num}: {label}" for num, fn, label in d["modes"]
                            if fmin <= fn <= fmax],
                   "hovertemplate": "%{text}<br>%{x:.4g} Hz<extra></extra>", "xaxis": "x",
                   "yaxis": "y"})
    layout = {
        "height": 470, "margin": {"l": 70, "r": 20, "t": 62, "b": 50},
        "showlegend": False, "hovermode": "closest",
        "title": {"text": f"{ch['output']} / {ch['input']}", "font": {"size": 14},
                  "y": 0.985, "yanchor": "top"},
        "xaxis": {"type": "log", "title": {"text": "frequency [Hz]"}, "anchor": "y2",
                  "range": [float(np.log10(fmin)), float(np.log10(fmax))]},
        "yaxis": {"type": "log", "title": {"text": f"|H| [{ch['units']}]"},
                  "domain": [0.36, 1.0], "range": [float(np.log10(max(lo, hi * 1e-8))) - 0.2,
                                                   float(np.log10(hi)) + 0.3]},
        "yaxis2": {"title": {"text": "phase [°]"}, "domain": [0.0, 0.28]},
        "shapes": shapes, "annotations": annotations,
        "plot_bgcolor": "#fbfcfe",
    }
    return {"data": traces, "layout": layout}


def html_fragment(ctx: ReportContext, d: dict[str, Any]) -> str:
    """The section as an HTML fragment (model-supplied text escaped); plotly figures go
    to ``ctx.figures``."""
    parts = ['<p class="note">Magnitude and phase of the frequency response of each chosen '
             'channel (output / input). Grey lines and triangles: all natural frequencies (hover '
             'for the mode); red dotted lines numbered at the top: the modes that make this '
             'channel\'s largest peaks (largest modal peak height |R<sub>k</sub>|/|Re '
             'λ<sub>k</sub>|), named under each plot.</p>']
    for k, ch in enumerate(d["channels"]):
        div = f"frf{k}"
        ctx.figures[div] = _frf_figure(d, ch)
        peaks = "; ".join(f"mode {escape(str(num))} {escape(label)} ({fn:.4g} Hz)"
                          for num, _s, label, fn in ch["peaks"])
        parts.append(f'<div class="frf"><div id="{div}" class="plot"></div>'
                     f'<p class="caption">{escape(ch["output"])} / {escape(ch["input"])} '
                     f'[{escape(ch["units"])}] — peaks from {peaks or "no mode"}</p></div>')
    return "".join(parts)


def pdf_pages(ctx: ReportContext, d: dict[str, Any], pages: PdfPages) -> None:
    """The section's A4 pages, added to ``pages``."""
    f = d["frequency"]
    chans = d["channels"]
    for start in range(0, len(chans), 2):
        fig = new_page("Frequency responses" + (" (cont.)" if start else ""), ctx)
        for j, ch in enumerate(chans[start:start + 2]):
            x0 = 0.07 + j * 0.48
            am = fig.add_axes((x0, 0.42, 0.41, 0.45))
            ap = fig.add_axes((x0, 0.2, 0.41, 0.18), sharex=am)
            mag = np.abs(ch["h"])
            am.loglog(f, np.where(mag > 0, mag, np.nan), color="#1f5fa8", lw=1.2)
            ap.semilogx(f, np.degrees(np.unwrap(np.angle(ch["h"]))), color="#6a7b8c", lw=1.0)
            for _num, fn, _lab in d["modes"]:
                if f.min() <= fn <= f.max():
                    am.axvline(fn, color="0.6", lw=0.4, alpha=0.5)
            last, level = None, 0
            span = float(np.log10(f.max() / f.min())) or 1.0
            for num, _s, _lab, fn in sorted(ch["peaks"], key=lambda p: p[3]):
                am.axvline(fn, color="#d0312d", lw=0.8, ls=":")
                x = float(np.log10(fn))
                level = level + 1 if last is not None and x - last < 0.1 * span else 0
                last = x
                am.text(fn, 1.01 + 0.045 * level, str(num), fontsize=7, color="#a02020",
                        ha="center", va="bottom", weight="bold",
                        transform=am.get_xaxis_transform())
            names = "; ".join(f"{num}: {lab} ({fn:.4g} Hz)" for num, _s, lab, fn in ch["peaks"])
            ap.text(0.0, -0.42, "\n".join(textwrap.wrap("peaks: " + names, 95)), fontsize=6.5,
                    color=MUTED, transform=ap.transAxes, va="top")
            am.set_title(f"{ch['output']} / {ch['input']}", fontsize=10, pad=22)
            am.set_ylabel(f"|H| [{ch['units']}]", fontsize=8.5)
            ap.set_ylabel("phase [°]", fontsize=8.5)
            ap.set_xlabel("frequency [Hz]", fontsize=8.5)
            for a in (am, ap):
                a.tick_params(labelsize=7.5)
                a.grid(True, which="both", color="0.9", lw=0.4)
            am.tick_params(labelbottom=False)
        pages.savefig(fig)


SECTION = SectionSpec("frf", "Frequency responses", compute, html_fragment, pdf_pages,
                      order=30)
