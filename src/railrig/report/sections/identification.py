"""The identification section: a short simulated random test (:mod:`railrig.stand.randomtest`)
or a given recording (:mod:`railrig.identification.recordings` layout): H1 estimates with the
coherence under them against the exact FRF, the pLSCF stability diagram and the identified
against the true modes (:mod:`railrig.identification.modalid`).  SI units, frequency in Hz.
"""

from __future__ import annotations

from html import escape
from typing import TYPE_CHECKING, Any

import numpy as np

from ...errors import AnalysisError, InputError, LabelError, ModelError
from ..analysis import frf_matrix
from ..context import ReportContext
from ..html import plot_values, table
from ..inputs import read_recording_input
from ..pdf import (
    INK,
    MUTED,
    draw_table,
    new_page,
    note,
    style_axes,
)
from ..spec import SectionSpec

if TYPE_CHECKING:
    from matplotlib.backends.backend_pdf import PdfPages

IDENTIFICATION_MAX_OUTPUTS = 4
"""Outputs measured in the default simulated test (the FRF plots stay readable)."""


def identification_plan(ctx: ReportContext) -> dict[str, Any]:
    """The default simulated random test of the identification section.

    The first channel's input is driven (band-limited white noise, cut-off ``f_top``); up to
    :data:`IDENTIFICATION_MAX_OUTPUTS` outputs that respond to it are measured with 2 % sensor
    noise (:func:`_responding_outputs`).  ``f_top = min(1.5 f_max, 4 f_min)`` (natural
    frequencies of the model) keeps the band to the lowest modes (a short test with one
    low-order fit);
    sampling at ``4 f_top`` with 4× oversampled simulation and an anti-alias filter at
    ``1.6 f_top``; segments long enough for a resolution of 5 % of the lowest natural
    frequency, 24 of them (≈ 47 averages with 50 % overlap).
    """
    if not ctx.channels:
        raise ModelError(f"model '{ctx.model.name}' has no inputs or outputs: there is "
                         "nothing to excite or measure")
    excite = ctx.channels[0][0]
    fn = np.array([m.natural_frequency_hz for m in ctx.modal.modes
                   if m.natural_frequency_hz > 0])
    if not fn.size:
        raise AnalysisError(f"model '{ctx.model.name}' has no oscillatory mode to identify")
    f_top = float(min(1.5 * fn.max(), 4.0 * fn.min()))
    outs = _responding_outputs(ctx, excite, (0.3 * float(fn.min()), f_top))
    rate = 4.0 * f_top
    nperseg = int(2 ** np.ceil(np.log2(rate / (0.05 * fn.min()))))
    duration = 24 * nperseg / rate
    return {"excite": excite, "outputs": outs, "rate_hz": rate, "cutoff_hz": f_top,
            "nperseg": nperseg, "duration_s": duration, "oversampling": 4,
            "anti_alias_hz": 1.6 * f_top, "noise": 0.02, "seed": 1,
            "band": (max(0.3 * float(fn.min()), rate / nperseg), f_top)}


def _responding_outputs(ctx: ReportContext, excite: str, band: tuple[float, float]
                        ) -> list[str]:
    """Outputs measured by the default test: among the chosen channels' outputs (every model
    output when no channels were chosen), those whose largest |H| from ``excite`` in ``band``
    is at least 1 % of the largest of the outputs with the same unit, in model order, at most
    :data:`IDENTIFICATION_MAX_OUTPUTS`.  Outputs the drive barely reaches (by symmetry) would
    give noise-only FRFs."""

    cands = (list(dict.fromkeys(o for i, o in ctx.channels if i == excite))
             if ctx.channels_given else list(ctx.system.outputs))
    f = np.geomspace(band[0], band[1], 200)
    peak = np.abs(frf_matrix(ctx.system, f, [excite], cands))[:, 0, :].max(axis=-1)
    units = dict(zip(ctx.system.outputs, ctx.system.output_units, strict=True))
    top: dict[str, float] = {}
    for o, p in zip(cands, peak, strict=True):
        top[units[o]] = max(top.get(units[o], 0.0), float(p))
    keep = [o for o, p in zip(cands, peak, strict=True) if p >= 0.01 * top[units[o]] > 0]
    return keep[:IDENTIFICATION_MAX_OUTPUTS]


def simulated_recording(ctx: ReportContext, plan: dict[str, Any]):
    """The recording of a simulated random test on the report's system following ``plan``
    (from :func:`identification_plan`): the excited input, the outputs, sampling and noise."""
    from ...stand.randomtest import random_test
    from ...stand.testing import AntiAliasFilter, Noise, RandomExcitation, TestDescription

    units = dict(zip(ctx.system.inputs, ctx.system.input_units, strict=True))
    rms = 1e-3 if units.get(plan["excite"]) == "m" else 1e3  # 1 mm or 1 kN: linear, any
    # level gives the same FRF; these are typical stand amplitudes
    desc = TestDescription(
        excited=(plan["excite"],), outputs=tuple(plan["outputs"]),
        sampling_rate_hz=plan["rate_hz"], duration_s=plan["duration_s"],
        oversampling=plan["oversampling"],
        anti_alias=AntiAliasFilter(cutoff_hz=plan["anti_alias_hz"], order=6),
        noise={o: Noise(plan["noise"], relative=True) for o in plan["outputs"]},
        excitation=RandomExcitation(cutoff_hz=plan["cutoff_hz"], rms=rms, seed=plan["seed"]),
        seed=plan["seed"], name="report")
    return random_test(ctx.system, desc)


def compute(ctx: ReportContext) -> dict[str, Any] | None:
    """The section's data for ``ctx`` (``None``: nothing to show for this model)."""
    from ...identification.modalid import compare_modes, identify_modes
    from ...identification.spectral import estimate
    from ...stand.randomtest import exact_reference

    if ctx.recording is not None:
        rec = read_recording_input(ctx.recording)
        source = "recording"
        name = str(ctx.recording) if not hasattr(ctx.recording, "data_vars") else \
            str(rec.attrs.get("test_name", "recording"))
        n = rec.sizes["time"]
        nperseg = int(2 ** max(int(np.floor(np.log2(max(n // 16, 16)))), 4))
        plan = None
    else:
        plan = identification_plan(ctx)
        rec = simulated_recording(ctx, plan)
        source, name, nperseg = "simulated", "simulated random test", plan["nperseg"]
    kinds = {str(v): rec[v].attrs.get("kind", "") for v in rec.data_vars}
    if not any(k == "input" for k in kinds.values()):
        return {"source": source, "name": name, "reason": "the recording has no channel of "
                "kind 'input' (a measured excitation), so no FRF can be estimated; channels: "
                + ", ".join(kinds)}
    est = estimate(rec, nperseg=nperseg, estimator="H1")
    f = est["frequency"].values
    inputs = [str(v) for v in est["input"].values]
    outputs = [str(v) for v in est["output"].values]
    exact, what = None, ""
    known = all(i in ctx.system.inputs for i in inputs) and all(
        o in ctx.system.outputs for o in outputs)
    if "simulation_step_s" in rec.attrs and all(o in ctx.system.outputs for o in outputs):
        try:
            exact = exact_reference(ctx.system, rec, f, inputs, outputs).values
            what = "ZOH-discrete FRF of the simulation"
        except (InputError, ModelError, LabelError):
            exact = None
    if exact is None and known:
        ff = np.where(f > 0, f, f[1] if f.size > 1 else 1.0)
        exact = frf_matrix(ctx.system, ff, inputs, outputs)
        what = "continuous FRF of the model"
    fs = float(rec.attrs["sampling_rate_hz"])
    if plan is not None:
        band = plan["band"]
    else:
        fn = [m.natural_frequency_hz for m in ctx.modal.modes]
        lo = max(float(f[1]), 0.3 * min(fn)) if fn else float(f[1])
        band = (lo, 0.4 * fs)
    ident, table_rows, reason = None, [], ""
    try:
        ident = identify_modes(est["H"], band=band, max_order=20)
    except AnalysisError as err:
        reason = str(err)
    if ident is not None and all(o in ctx.system.outputs for o in outputs):
        cmp = compare_modes(ident, ctx.system)
        for k in range(cmp.sizes["mode"]):
            c = cmp.isel(mode=k)
            table_rows.append({
                "f_id": float(c["natural_frequency_hz"]), "f_true": float(
                    c["true_natural_frequency_hz"]), "zeta_id": float(c["damping_ratio"]),
                "zeta_true": float(c["true_damping_ratio"]),
                "df": float(c["frequency_error"]), "dz": float(c["damping_error"]),
                "mac": float(c["mac"]), "mode": int(c["true_mode"]),
                "label": str(c["true_label"].values)})
    elif ident is not None:
        for k in range(ident.modes.sizes["mode"]):
            table_rows.append({"f_id": float(ident.modes["natural_frequency_hz"][k]),
                               "zeta_id": float(ident.modes["damping_ratio"][k])})
    diagram = None
    if ident is not None:
        p = ident.diagram.poles
        diagram = {"frequency": ident.diagram.frequency, "indicator": ident.diagram.indicator,
                   "order": p["order"].values, "pole_frequency": p["natural_frequency_hz"].values,
                   "stable": p["stable"].values, "stable_damping": p["stable_damping"].values,
                   "stable_frequency": p["stable_frequency"].values,
                   "identified": [r["f_id"] for r in table_rows],
                   "true": sorted({r["f_true"] for r in table_rows if "f_true" in r})}
    a = est.attrs
    return {
        "source": source, "name": name, "plan": plan, "frequency": f, "inputs": inputs,
        "outputs": outputs, "H": est["H"].values,
        "coherence": est["ordinary_coherence"].values,
        "multiple_coherence": est["multiple_coherence"].values if len(inputs) > 1 else None,
        "error": est["H_magnitude_error"].values, "exact": exact, "exact_what": what,
        "significance": float(a["coherence_significance"]), "n_d": float(a["n_d"]),
        "nperseg": int(a["nperseg"]), "resolution_hz": float(a["resolution_bandwidth_hz"]),
        "samples": int(rec.sizes["time"]), "rate_hz": fs, "band": [float(b) for b in band],
        "modes": table_rows, "order": ident.order if ident else None,
        "fit_error": ident.fit_error if ident else None, "diagram": diagram,
        "ident_reason": reason,
        "units": [[f"{rec[o].attrs.get('units', '')}/{rec[i].attrs.get('units', '')}"
                   for i in inputs] for o in outputs],
    }


def shown_pairs(d: dict[str, Any], limit: int = 4) -> list[tuple[int, int]]:
    """The (output, input) index pairs plotted: the first ``limit`` in output-major order."""
    return [(o, i) for o in range(len(d["outputs"])) for i in range(len(d["inputs"]))][:limit]


def _ident_frf_figure(d: dict[str, Any], o: int, i: int) -> dict:
    f = d["frequency"][1:]
    h = d["H"][o, i, 1:]
    eps = d["error"][o, i, 1:]
    mag = np.abs(h)
    up = mag * (1 + 2 * np.nan_to_num(eps, nan=0.0))
    dn = mag * np.clip(1 - 2 * np.nan_to_num(eps, nan=0.0), 1e-3, None)
    traces = [
        {"x": plot_values(f), "y": plot_values(up), "type": "scatter", "mode": "lines",
         "line": {"width": 0},
         "hoverinfo": "skip", "showlegend": False, "xaxis": "x", "yaxis": "y"},
        {"x": plot_values(f), "y": plot_values(dn), "type": "scatter", "mode": "lines",
         "line": {"width": 0},
         "fill": "tonexty", "fillcolor": "rgba(31,95,168,0.18)", "name": "±2σ random error",
         "hoverinfo": "skip", "xaxis": "x", "yaxis": "y"},
        {"x": plot_values(f), "y": plot_values(mag), "type": "scatter", "mode": "lines",
         "name": "H1 estimate",
         "line": {"color": "#1f5fa8", "width": 1.6}, "xaxis": "x", "yaxis": "y",
         "hovertemplate": "%{x:.4g} Hz<br>|H1| = %{y:.4g}<extra></extra>"},
    ]
    if d["exact"] is not None:
        traces.append({"x": plot_values(f), "y": plot_values(np.abs(d["exact"][o, i, 1:])),
                       "type": "scatter",
                       "mode": "lines", "name": "exact (" + d["exact_what"] + ")",
                       "line": {"color": "#d0312d", "width": 1.2, "dash": "dash"},
                       "xaxis": "x", "yaxis": "y",
                       "hovertemplate": "%{x:.4g} Hz<br>|H| = %{y:.4g}<extra></extra>"})
    traces.append({"x": plot_values(f), "y": plot_values(d["coherence"][o, i, 1:]),
                   "type": "scatter",
                   "mode": "lines",
                   "name": "ordinary coherence γ²", "line": {"color": "#2a9d5b", "width": 1.4},
                   "xaxis": "x", "yaxis": "y2",
                   "hovertemplate": "%{x:.4g} Hz<br>γ² = %{y:.3f}<extra></extra>"})
    if d["multiple_coherence"] is not None:
        traces.append({"x": plot_values(f), "y": plot_values(d["multiple_coherence"][o, 1:]),
                       "type": "scatter", "mode": "lines", "name": "multiple coherence",
                       "line": {"color": "#8e44ad", "width": 1.2}, "xaxis": "x",
                       "yaxis": "y2",
                       "hovertemplate": "%{x:.4g} Hz<br>γ²_m = %{y:.3f}<extra></extra>"})
    pos = mag[mag > 0]
    hi = float(pos.max()) if pos.size else 1.0
    lo = max(float(pos.min()) if pos.size else hi * 1e-6, hi * 1e-6)
    unit = d["units"][o][i]
    return {"data": traces, "layout": {
        "height": 440, "margin": {"l": 75, "r": 20, "t": 44, "b": 50}, "hovermode": "closest",
        "title": {"text": f"{d['outputs'][o]} / {d['inputs'][i]}", "font": {"size": 14},
                  "x": 0.01, "xanchor": "left", "y": 0.985, "yanchor": "top"},
        "xaxis": {"type": "log", "title": {"text": "frequency [Hz]"}, "anchor": "y2",
                  "range": identification_range(d)},
        "yaxis": {"type": "log", "domain": [0.36, 1.0], "title": {"text": f"|H| [{unit}]"},
                  "range": [float(np.log10(lo)) - 0.2, float(np.log10(hi)) + 0.3]},
        "yaxis2": {"domain": [0.0, 0.28], "range": [0, 1.05], "title": {"text": "γ² [-]"}},
        "shapes": [{"type": "line", "xref": "paper", "x0": 0, "x1": 1, "yref": "y2",
                    "y0": d["significance"], "y1": d["significance"],
                    "line": {"dash": "dot", "color": "#555", "width": 1}}],
        "legend": {"orientation": "h", "x": 1.0, "xanchor": "right", "y": 1.0,
                   "yanchor": "bottom", "font": {"size": 11}},
        "plot_bgcolor": "#fbfcfe"}}


def identification_range(d: dict[str, Any]) -> list[float]:
    """log10 x-range of the FRF plots: from below the fitted band to a little above it (the
    drive has no energy beyond its cut-off, so the estimate there is noise)."""
    f = d["frequency"]
    lo = max(0.7 * d["band"][0], float(f[1]))
    hi = min(1.6 * d["band"][1], float(f[-1]))
    return [float(np.log10(lo)), float(np.log10(hi))]


STABILITY_CLASSES = (("stable (frequency, damping, vector)", "#2a9d5b", "circle"),
                     ("stable in frequency and damping", "#1f5fa8", "diamond-open"),
                     ("stable in frequency", "#e67e22", "x-thin-open"),
                     ("new pole", "#9aa5b1", "circle-open"))


def stability_class(dg: dict[str, Any]) -> np.ndarray:
    """0 … 3 per pole: stable, frequency and damping, frequency only, new (see
    :data:`STABILITY_CLASSES`)."""
    cls = np.full(len(dg["order"]), 3)
    cls[dg["stable_frequency"].astype(bool)] = 2
    cls[dg["stable_frequency"].astype(bool) & dg["stable_damping"].astype(bool)] = 1
    cls[dg["stable"].astype(bool)] = 0
    return cls


def _stability_figure(d: dict[str, Any]) -> dict:
    dg = d["diagram"]
    cls = stability_class(dg)
    top = float(np.max(dg["order"])) if len(dg["order"]) else 1.0
    traces = [{"x": plot_values(dg["frequency"]), "y": plot_values(dg["indicator"] * top),
               "type": "scatter",
               "mode": "lines", "name": "Σ|H| (normalised)", "line": {"color": "#c9d3de"},
               "hoverinfo": "skip"}]
    for k, (name, colour, symbol) in enumerate(STABILITY_CLASSES):
        sel = cls == k
        traces.append({"x": plot_values(dg["pole_frequency"][sel]),
                       "y": plot_values(dg["order"][sel]),
                       "type": "scatter",
                       "mode": "markers", "name": name,
                       "marker": {"color": colour, "symbol": symbol, "size": 7 if k else 8},
                       "hovertemplate": "%{x:.4g} Hz, order %{y}<extra>" + name + "</extra>"})
    shapes = [{"type": "line", "xref": "x", "yref": "paper", "x0": fi, "x1": fi, "y0": 0,
               "y1": 1, "line": {"color": "#2a9d5b", "width": 1.2}} for fi in dg["identified"]]
    if dg["true"]:
        traces.append({"x": dg["true"], "y": [0.3] * len(dg["true"]), "type": "scatter",
                       "mode": "markers", "name": "true natural frequency (paired)",
                       "marker": {"symbol": "triangle-up", "size": 10, "color": "#d0312d"},
                       "hovertemplate": "%{x:.4g} Hz<extra>true</extra>"})
    lo, hi = d["band"]
    return {"data": traces, "layout": {
        "height": 420, "margin": {"l": 60, "r": 20, "t": 20, "b": 50}, "hovermode": "closest",
        "xaxis": {"type": "log", "title": {"text": "frequency [Hz]"},
                  "range": [float(np.log10(lo)), float(np.log10(hi))]},
        "yaxis": {"title": {"text": "model order"}, "range": [0, top + 1]},
        "legend": {"orientation": "h", "y": -0.18}, "shapes": shapes,
        "plot_bgcolor": "#fbfcfe"}}


def identification_intro(d: dict[str, Any]) -> str:
    """One paragraph saying where the data came from (the simulated test's plan or the
    recording)."""
    if d["source"] == "simulated":
        p = d["plan"]
        return (f"A simulated random test on the model: {p['excite']} driven by band-limited "
                f"white noise (cut-off {p['cutoff_hz']:.3g} Hz), {', '.join(p['outputs'])} "
                f"measured with {100 * p['noise']:.0f} % sensor noise, {d['samples']} samples "
                f"at {d['rate_hz']:.4g} Hz ({d['samples'] / d['rate_hz']:.0f} s; simulation "
                f"{p['oversampling']}× oversampled, anti-alias filter at "
                f"{p['anti_alias_hz']:.3g} Hz).")
    return (f"The recording {d['name']}: {d['samples']} samples at {d['rate_hz']:.4g} Hz, "
            f"inputs {', '.join(d['inputs'])}, outputs {', '.join(d['outputs'])}.")


def modes_rows(d: dict[str, Any]) -> tuple[list[str], list[list[Any]]]:
    """Header and rows of the identified-modes table (with the paired true modes when the
    outputs are the model's)."""
    if d["modes"] and "f_true" in d["modes"][0]:
        head = ["mode", "f_id [Hz]", "f_true [Hz]", "Δf/f", "ζ_id [-]", "ζ_true [-]", "Δζ/ζ",
                "MAC", "model mode"]
        rows = [[k + 1, f"{r['f_id']:.4f}", f"{r['f_true']:.4f}", f"{r['df']:+.2e}",
                 f"{r['zeta_id']:.4f}", f"{r['zeta_true']:.4f}", f"{r['dz']:+.3f}",
                 f"{r['mac']:.3f}", f"{r['mode']} ({r['label']})"]
                for k, r in enumerate(d["modes"])]
    else:
        head = ["mode", "f_id [Hz]", "ζ_id [-]"]
        rows = [[k + 1, f"{r['f_id']:.4f}", f"{r['zeta_id']:.4f}"]
                for k, r in enumerate(d["modes"])]
    return head, rows


def html_fragment(ctx: ReportContext, d: dict[str, Any]) -> str:
    """The section as an HTML fragment (model-supplied text escaped); plotly figures go
    to ``ctx.figures``."""
    if "reason" in d:
        return f'<p class="note">Not computed from {escape(d["name"])}: {escape(d["reason"])}.</p>'
    parts = [f'<p class="note">{escape(identification_intro(d))} Welch estimates (Hann, '
             f'{d["nperseg"]} samples per segment, n<sub>d</sub> = {d["n_d"]:.1f} averages, '
             f'resolution B<sub>e</sub> = {d["resolution_hz"]:.3g} Hz) by '
             f'railrig.identification.spectral; '
             'the band is ±2σ of the random error of |H1|; under each FRF the ordinary '
             'coherence (with several inputs also the multiple coherence: how much of the '
             'output all inputs together explain) with its zero-coherence level (dotted, '
             'α = 0.05).'
             + (f' Dashed red: the {escape(d["exact_what"])}.' if d["exact"] is not None
                else "") + "</p>"]
    for k, (o, i) in enumerate(shown_pairs(d)):
        div = f"ident{k}"
        ctx.figures[div] = _ident_frf_figure(d, o, i)
        parts.append(f'<div class="frf"><div id="{div}" class="plot"></div></div>')
    if d["diagram"] is not None:
        ctx.figures["stability"] = _stability_figure(d)
        parts.append(f'<h3>Stability diagram</h3><p class="note">pLSCF (PolyMAX) poles of '
                     f'orders 1 … 20 fitted over {d["band"][0]:.3g}–{d["band"][1]:.3g} Hz '
                     '(railrig.identification.modalid); green lines: the modes selected (stable '
                     'in at least a '
                     'quarter of the orders); red triangles: the true natural frequencies they '
                     'pair with.</p><div id="stability" class="plot"></div>')
    if d["modes"]:
        head, rows = modes_rows(d)
        parts.append("<h3>Identified and true modes</h3>" + table(head, rows, "idmodes")
                     + f'<p class="note">pLSCF order {d["order"]}, relative fit error '
                     f'{d["fit_error"]:.3g}; each identified mode paired with the model mode '
                     'of nearest eigenvalue; MAC over the measured outputs.</p>')
    elif d["ident_reason"]:
        parts.append(f'<p class="note">No modes identified: {escape(d["ident_reason"])}.</p>')
    return "".join(parts)


def pdf_pages(ctx: ReportContext, d: dict[str, Any], pages: PdfPages) -> None:
    """The section's A4 pages, added to ``pages``."""
    fig = new_page("Identification", ctx)
    if "reason" in d:
        note(fig, 0.88, f"Not computed from {d['name']}: {d['reason']}.", size=10,
              colour=INK)
        pages.savefig(fig)
        return
    note(fig, 0.9, identification_intro(d) + f" Welch H1 estimates ({d['nperseg']} samples per "
          f"segment, n_d = {d['n_d']:.1f}, B_e = {d['resolution_hz']:.3g} Hz); band ±2σ of the "
          "random error; coherence under each FRF with the zero-coherence level (dotted)."
          + (f" Dashed red: the {d['exact_what']}." if d["exact"] is not None else ""))
    pairs = shown_pairs(d)
    f = d["frequency"][1:]
    for start in range(0, len(pairs), 2):
        if start:
            fig = new_page("Identification (cont.)", ctx)
        for j, (o, i) in enumerate(pairs[start:start + 2]):
            x0 = 0.07 + j * 0.48
            am = fig.add_axes((x0, 0.36, 0.41, 0.46))
            ac = fig.add_axes((x0, 0.1, 0.41, 0.2), sharex=am)
            mag = np.abs(d["H"][o, i, 1:])
            eps = np.nan_to_num(d["error"][o, i, 1:], nan=0.0)
            am.fill_between(f, mag * np.clip(1 - 2 * eps, 1e-3, None), mag * (1 + 2 * eps),
                            color="#1f5fa8", alpha=0.18, lw=0, label="±2σ")
            am.loglog(f, mag, color="#1f5fa8", lw=1.0, label="H1 estimate")
            if d["exact"] is not None:
                am.loglog(f, np.abs(d["exact"][o, i, 1:]), color="#d0312d", lw=0.9, ls="--",
                          label="exact")
            ac.semilogx(f, d["coherence"][o, i, 1:], color="#2a9d5b", lw=1.0,
                        label="ordinary")
            if d["multiple_coherence"] is not None:
                ac.semilogx(f, d["multiple_coherence"][o, 1:], color="#8e44ad", lw=0.9,
                            label="multiple")
                ac.legend(fontsize=6.5, loc="lower right")
            ac.axhline(d["significance"], color="0.3", ls=":", lw=0.8)
            ac.set_ylim(0, 1.05)
            lo_f, hi_f = 10 ** np.array(identification_range(d))
            am.set_xlim(lo_f, hi_f)
            shown = mag[(f >= lo_f) & (f <= hi_f) & (mag > 0)]
            if shown.size:  # frame the estimate, not the lower edge of its error band
                am.set_ylim(shown.min() / 3, shown.max() * 3)
            am.set_title(f"{d['outputs'][o]} / {d['inputs'][i]}", fontsize=10)
            am.set_ylabel(f"|H| [{d['units'][o][i]}]", fontsize=8.5)
            ac.set_ylabel("γ² [-]", fontsize=8.5)
            ac.set_xlabel("frequency [Hz]", fontsize=8.5)
            am.legend(fontsize=7)
            am.tick_params(labelbottom=False)
            for a in (am, ac):
                style_axes(a)
        pages.savefig(fig)
    if d["diagram"] is None and not d["modes"]:
        if d["ident_reason"]:
            fig = new_page("Identification — modes", ctx)
            note(fig, 0.88, "No modes identified: " + d["ident_reason"], size=10, colour=INK)
            pages.savefig(fig)
        return
    fig = new_page("Identification — stability diagram and modes", ctx)
    dg = d["diagram"]
    ax = fig.add_axes((0.07, 0.5, 0.88, 0.38))
    cls = stability_class(dg)
    top = float(np.max(dg["order"]))
    ax.semilogx(dg["frequency"], dg["indicator"] * top, color="#c9d3de", lw=1.0)
    markers = ("o", "D", "+", "o")
    for k, (name, colour, _symbol) in enumerate(STABILITY_CLASSES):
        sel = cls == k
        ax.scatter(dg["pole_frequency"][sel], dg["order"][sel], s=14 if k == 0 else 10,
                   marker=markers[k], label=name, linewidths=0.7,
                   **({"color": colour} if k in (0, 2) else {"facecolors": "none",
                                                             "edgecolors": colour}))
    for fi in dg["identified"]:
        ax.axvline(fi, color="#2a9d5b", lw=0.9)
    if dg["true"]:
        ax.scatter(dg["true"], [0.4] * len(dg["true"]), marker="^", color="#d0312d", s=30,
                   label="true natural frequency", zorder=5)
    ax.set_xlim(*d["band"])
    ax.set_ylim(0, top + 1)
    ax.set_xlabel("frequency [Hz]", fontsize=8.5)
    ax.set_ylabel("model order", fontsize=8.5)
    ax.legend(fontsize=6.5, loc="upper left", ncol=3)
    style_axes(ax)
    head, rows = modes_rows(d)
    tx = fig.add_axes((0.04, 0.04, 0.92, 0.36))
    draw_table(tx, head, rows[:14], fontsize=7.5)
    fig.text(0.04, 0.42, f"pLSCF order {d['order']}, relative fit error {d['fit_error']:.3g}; "
             "each identified mode paired with the model mode of nearest eigenvalue.",
             fontsize=8, color=MUTED)
    pages.savefig(fig)


SECTION = SectionSpec("identification", "Identification", compute, html_fragment,
                      pdf_pages, requires="railrig.identification.modalid", default=False,
                      order=60)
