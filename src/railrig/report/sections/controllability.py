"""The controllability and observability section.

It shows the measure and the verdict of :func:`railrig.analysis.structure.structure_analysis`
only (read through :func:`railrig.report.analysis.modal_reach`; no second threshold): the
verdict, the Kalman decomposition, the per-mode PBH measures and the per-input measure."""

from __future__ import annotations

import textwrap
from html import escape
from typing import TYPE_CHECKING, Any

import numpy as np

from ...errors import AnalysisError
from ..context import ReportContext
from ..html import table
from ..pdf import (
    INK,
    new_page,
)
from ..spec import SectionSpec

if TYPE_CHECKING:
    from matplotlib.backends.backend_pdf import PdfPages


def compute(ctx: ReportContext) -> dict[str, Any] | None:
    """The section's data for ``ctx`` (``None``: nothing to show for this model)."""
    modal = ctx.modal
    if not modal.modes:
        return None
    labels = {m.number: m.label for m in modal.modes}
    try:
        r = ctx.reach
    except AnalysisError as err:  # no measure, no verdict: the section says why
        return {"modes": [], "labels": labels, "inputs": list(ctx.system.inputs),
                "outputs": list(ctx.system.outputs), "error": str(err)}
    res = ctx.structure
    kalman = {"verdict": res.verdict(), "dimensions": dict(res.kalman.dimensions),
              "n": res.n_states, "controllable_dimension": res.controllable_dimension,
              "observable_dimension": res.observable_dimension}
    return {"modes": list(r.modes), "labels": labels, "inputs": list(r.inputs),
            "outputs": list(r.outputs), "controllability": r.controllability,
            "observability": r.observability, "by_input": r.by_input,
            "uncontrollable": list(r.uncontrollable), "unobservable": list(r.unobservable),
            "kalman": kalman, "threshold": r.threshold}


def verdict_text(d: dict[str, Any]) -> tuple[str, str]:
    """The verdict in words: which modes the inputs cannot excite, which the outputs cannot
    see (or why the structure analysis gave none)."""
    if "error" in d:
        return ("railrig.analysis.structure could not analyse this system: " + d["error"], "")
    n = len(d["modes"])
    unc, uno = d["uncontrollable"], d["unobservable"]
    if not d["inputs"]:
        c = "The model has no inputs: no mode can be excited."
    elif not unc:
        c = f"The {len(d['inputs'])} input(s) excite all {n} modes."
    else:
        c = (f"The {len(d['inputs'])} input(s) excite {n - len(unc)} of {n} modes; they cannot "
             f"excite {len(unc)}: " + ", ".join(f"{k} ({d['labels'][k]})" for k in unc) + ".")
    if not d["outputs"]:
        o = "The model has no outputs: no mode can be seen."
    elif not uno:
        o = f"The {len(d['outputs'])} output(s) see all {n} modes."
    else:
        o = (f"The {len(d['outputs'])} output(s) see {n - len(uno)} of {n} modes; they miss "
             f"{len(uno)}: " + ", ".join(f"{k} ({d['labels'][k]})" for k in uno) + ".")
    return c, o


def _reach_figures(d: dict[str, Any]) -> tuple[dict, dict | None]:
    modes = d["modes"]
    text = [f"mode {k}: {d['labels'][k]}" for k in modes]
    floor = 1e-18
    bars = {
        "data": [
            {"x": modes, "y": np.maximum(d["controllability"], floor).tolist(), "type": "bar",
             "name": "inputs reach (μ)", "marker": {"color": "#d0312d"}, "customdata": text,
             "hovertemplate": "%{customdata}<br>μ = %{y:.3g}<extra></extra>"},
            {"x": modes, "y": np.maximum(d["observability"], floor).tolist(), "type": "bar",
             "name": "outputs see (ν)", "marker": {"color": "#1f6fd1"}, "customdata": text,
             "hovertemplate": "%{customdata}<br>ν = %{y:.3g}<extra></extra>"},
        ],
        "layout": {"height": 330, "barmode": "group", "margin": {"l": 70, "r": 20, "t": 20,
                                                                  "b": 45},
                   "yaxis": {"type": "log", "title": {"text": "PBH measure [-]"},
                             "exponentformat": "power"},
                   "xaxis": {"title": {"text": "mode"}, "dtick": 1 if len(modes) <= 30 else 5},
                   "legend": {"orientation": "h", "y": 1.12},
                   "shapes": [{"type": "line", "xref": "paper", "x0": 0, "x1": 1,
                               "y0": d["threshold"], "y1": d["threshold"],
                               "line": {"dash": "dash", "color": "#555", "width": 1}}],
                   "plot_bgcolor": "#fbfcfe"},
    }
    heat = None
    if d["inputs"]:
        z = np.log10(np.maximum(d["by_input"], floor))
        heat = {
            "data": [{"z": z.T.tolist(), "x": modes, "y": d["inputs"], "type": "heatmap",
                      "colorscale": "Reds", "zmin": -12, "zmax": 0,
                      "colorbar": {"title": {"text": "log₁₀ measure"}},
                      "hovertemplate": "mode %{x}<br>%{y}<br>log₁₀ = %{z:.1f}<extra></extra>"}],
            "layout": {"height": max(220, 28 * len(d["inputs"]) + 90),
                       "margin": {"l": 110, "r": 20, "t": 10, "b": 45},
                       "xaxis": {"title": {"text": "mode"}}, "plot_bgcolor": "#fbfcfe"},
        }
    return bars, heat


def html_fragment(ctx: ReportContext, d: dict[str, Any]) -> str:
    """The section as an HTML fragment (model-supplied text escaped); plotly figures go
    to ``ctx.figures``."""
    c, o = verdict_text(d)
    if "error" in d:
        return f'<div class="verdict"><p>{escape(c)}</p></div>'
    bars, heat = _reach_figures(d)
    ctx.figures["reach"] = bars
    parts = [f'<div class="verdict"><p>{escape(c)}</p><p>{escape(o)}</p></div>']
    k = d["kalman"]
    dims = k["dimensions"]
    parts.append("<h3>Kalman decomposition</h3>" + table(
        ["states", "controllable", "observable", "controllable and observable",
         "controllable only", "observable only", "neither"],
        [[k["n"], k["controllable_dimension"], k["observable_dimension"], dims["co"],
          dims["cno"], dims["nco"], dims["ncno"]]]))
    parts.append('<p class="note">From railrig.analysis.structure (balanced system, per-mode PBH '
                 'rank test, Kalman blocks):</p><pre class="verdict-text">'
                 + escape(k["verdict"]) + "</pre>")
    parts.append('<p class="note">Hautus (PBH) measure per mode, as railrig.analysis.structure '
                 'computes '
                 'it on the balanced system with unit-norm input columns b<sub>j</sub> and '
                 'output rows c<sub>i</sub>: μ = max<sub>j</sub> |wᴴb<sub>j</sub>|/‖w‖ for the '
                 'left eigenvector w (how strongly the inputs drive the mode), ν = '
                 'max<sub>i</sub> |c<sub>i</sub>v|/‖v‖ for the right eigenvector v (how well '
                 'the outputs see it). The dashed line is its rank tolerance '
                 f'{d["threshold"]:.0e}; the verdict above is railrig.analysis.structure’s (a '
                 f'raised '
                 'tolerance for ill-conditioned eigenvectors, clusters of nearly repeated '
                 'modes judged together).</p><div id="reach" class="plot"></div>')
    if heat:
        ctx.figures["reach_inputs"] = heat
        parts.append("<h3>Which input reaches which mode</h3>"
                     '<div id="reach_inputs" class="plot"></div>')
    return "".join(parts)


def pdf_pages(ctx: ReportContext, d: dict[str, Any], pages: PdfPages) -> None:
    """The section's A4 pages, added to ``pages``."""
    fig = new_page("Controllability and observability", ctx)
    c, o = verdict_text(d)
    y = 0.9
    for para in (c, o):
        for line in textwrap.wrap(para, 150):
            fig.text(0.04, y, line, fontsize=9.5, color=INK)
            y -= 0.024
        y -= 0.008
    if "error" in d:
        pages.savefig(fig)
        return
    if d["kalman"]:
        k = d["kalman"]
        dims = k["dimensions"]
        fig.text(0.04, y, f"Kalman decomposition of the {k['n']} states "
                          f"(railrig.analysis.structure): "
                 f"controllable and observable {dims['co']}, controllable only {dims['cno']}, "
                 f"observable only {dims['nco']}, neither {dims['ncno']}.", fontsize=9.5,
                 color=INK)
        y -= 0.03
    modes = np.array(d["modes"])
    ax = fig.add_axes((0.07, 0.45, 0.88, y - 0.5))
    floor = 1e-18
    ax.bar(modes - 0.2, np.maximum(d["controllability"], floor), width=0.4, color="#d0312d",
           label="inputs reach (μ)")
    ax.bar(modes + 0.2, np.maximum(d["observability"], floor), width=0.4, color="#1f6fd1",
           label="outputs see (ν)")
    ax.set_yscale("log")
    ax.axhline(d["threshold"], color="0.3", ls="--", lw=0.8)
    ax.set_xlabel("mode", fontsize=8.5)
    ax.set_ylabel("PBH measure [-]", fontsize=8.5)
    ax.legend(fontsize=8)
    ax.tick_params(labelsize=7.5)
    ax.set_xlim(modes.min() - 0.7, modes.max() + 0.7)
    if d["inputs"]:
        hx = fig.add_axes((0.12, 0.07, 0.8, 0.3))
        z = np.log10(np.maximum(d["by_input"], floor)).T
        im = hx.imshow(z, aspect="auto", cmap="Reds", vmin=-12, vmax=0, origin="upper",
                       extent=(modes.min() - 0.5, modes.max() + 0.5, len(d["inputs"]) - 0.5,
                               -0.5))
        hx.set_yticks(range(len(d["inputs"])))
        hx.set_yticklabels(d["inputs"], fontsize=7)
        hx.set_xlabel("mode", fontsize=8.5)
        hx.tick_params(labelsize=7.5)
        cb = fig.colorbar(im, ax=hx, fraction=0.03)
        cb.set_label("log₁₀ per-input measure", fontsize=8)
        cb.ax.tick_params(labelsize=7)
    pages.savefig(fig)


SECTION = SectionSpec("controllability", "Controllability and observability", compute,
                      html_fragment, pdf_pages, order=40)
