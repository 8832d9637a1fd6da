"""The diagnosis section: a trained diagnoser (:mod:`railrig.diagnosis`) applied to a recording;
the suspects ranked by confidence with their estimated severity (lost fraction)."""

from __future__ import annotations

from html import escape
from typing import TYPE_CHECKING, Any

from ...errors import InputError
from ..context import ReportContext
from ..html import table
from ..inputs import read_recording_input
from ..pdf import (
    INK,
    draw_table,
    new_page,
    note,
    style_axes,
)
from ..spec import SectionSpec

if TYPE_CHECKING:
    from matplotlib.backends.backend_pdf import PdfPages


def compute(ctx: ReportContext) -> dict[str, Any] | None:
    """The section's data for ``ctx`` (``None``: nothing to show for this model)."""
    from ...diagnosis import load_diagnoser
    from ...diagnosis.faults import HEALTHY

    if ctx.diagnoser is None:
        raise InputError("the diagnosis section needs a diagnoser: give --diagnoser FILE "
                         "(saved by 'railrig train') and --recording FILE")
    if ctx.recording is None:
        raise InputError("the diagnosis section needs a recording to diagnose: give "
                         "--recording FILE (netCDF or CSV in the "
                         "railrig.identification.recordings layout)")
    diag = ctx.diagnoser if hasattr(ctx.diagnoser, "diagnose_recording") else \
        load_diagnoser(ctx.diagnoser)
    rec = read_recording_input(ctx.recording)
    payload = ctx.payload if ctx.payload is not None else rec.attrs.get("payload_kg")
    speed = rec.attrs.get("speed_m_s", ctx.speed)
    if payload is None or speed is None:
        raise InputError("the diagnosis needs the operating condition: give --payload KG and "
                         "--speed M/S (the recording has no payload_kg/speed_m_s attributes)")
    res = diag.diagnose_recording(rec, payload_kg=float(payload), speed_m_s=float(speed))
    elements = {e.name for e in ctx.model.elements}
    rows = []
    for s in res.suspects:
        element = s.label.split(".")[0] if s.label != HEALTHY else ""
        rows.append({"label": s.label, "confidence": float(s.confidence),
                     "severity": None if s.label == HEALTHY else float(s.severity),
                     "element": element if element in elements else ""})
    return {"diagnoser": res.diagnoser, "suspects": rows, "payload_kg": float(payload),
            "speed_m_s": float(speed), "recording": str(ctx.recording)
            if not hasattr(ctx.recording, "data_vars") else "recording",
            "channels": len(rec.data_vars), "samples": int(rec.sizes["time"]),
            "rate_hz": float(rec.attrs["sampling_rate_hz"])}


def describe_element(ctx: ReportContext, name: str) -> str:
    """``"TYPE between BODY_I and BODY_J"`` for the element ``name`` ("" if no such element)."""
    for e in ctx.model.elements:
        if e.name == name:
            return f"{e.type} between {e.body_i} and {e.body_j}"
    return ""


def html_fragment(ctx: ReportContext, d: dict[str, Any]) -> str:
    """The section as an HTML fragment (model-supplied text escaped); plotly figures go
    to ``ctx.figures``."""
    best = d["suspects"][0]
    if best["label"] == "healthy":
        verdict = (f"Most likely <b>healthy</b> (confidence {best['confidence']:.2f}).")
    else:
        where = describe_element(ctx, best["element"])
        verdict = (f"Most likely suspect: <b>{escape(best['label'])}</b>"
                   + (f" ({escape(where)})" if where else "")
                   + f", confidence {best['confidence']:.2f}, estimated loss "
                   f"{100 * best['severity']:.0f} % of its nominal value.")
    labels = [s["label"] for s in d["suspects"]][::-1]
    conf = [s["confidence"] for s in d["suspects"]][::-1]
    ctx.figures["diagnosis_bars"] = {"data": [{
        "x": conf, "y": labels, "type": "bar", "orientation": "h",
        "marker": {"color": ["#2a9d5b" if lab == "healthy" else "#d0312d" for lab in labels]},
        "hovertemplate": "%{y}: %{x:.2f}<extra></extra>"}], "layout": {
        "height": max(200, 34 * len(labels) + 70), "margin": {"l": 170, "r": 20, "t": 10,
                                                              "b": 45},
        "xaxis": {"range": [0, 1], "title": {"text": "confidence [-]"}},
        "plot_bgcolor": "#fbfcfe"}}
    rows = [[k + 1, s["label"], f"{s['confidence']:.2f}",
             "–" if s["severity"] is None else f"{s['severity']:.2f}",
             describe_element(ctx, s["element"]) if s["element"] else ""]
            for k, s in enumerate(d["suspects"])]
    return (f'<div class="verdict"><p>{verdict}</p></div>'
            f'<p class="note">The {escape(d["diagnoser"])} diagnoser applied to '
            f'{escape(d["recording"])} ({d["channels"]} channels, {d["samples"]} samples at '
            f'{d["rate_hz"]:.4g} Hz), operating condition payload {d["payload_kg"]:.0f} kg, '
            f'imitated speed {d["speed_m_s"]:.4g} m/s. Confidences sum to 1; severity is the '
            'estimated lost fraction of the suspect parameter.</p>'
            '<div id="diagnosis_bars" class="plot" style="min-height:200px"></div>'
            + table(["rank", "suspect", "confidence [-]", "severity (lost fraction)",
                     "element"], rows, "suspects"))


def pdf_pages(ctx: ReportContext, d: dict[str, Any], pages: PdfPages) -> None:
    """The section's A4 pages, added to ``pages``."""
    fig = new_page("Diagnosis", ctx)
    best = d["suspects"][0]
    if best["label"] == "healthy":
        verdict = f"Most likely healthy (confidence {best['confidence']:.2f})."
    else:
        where = describe_element(ctx, best["element"])
        verdict = (f"Most likely suspect: {best['label']}" + (f" ({where})" if where else "")
                   + f", confidence {best['confidence']:.2f}, estimated loss "
                   f"{100 * best['severity']:.0f} % of its nominal value.")
    y = note(fig, 0.9, verdict, size=11, colour=INK)
    note(fig, y, f"The {d['diagnoser']} diagnoser applied to {d['recording']} "
          f"({d['channels']} channels, {d['samples']} samples at {d['rate_hz']:.4g} Hz), "
          f"payload {d['payload_kg']:.0f} kg, imitated speed {d['speed_m_s']:.4g} m/s. "
          "Confidences sum to 1; severity is the estimated lost fraction.")
    sus = d["suspects"]
    ax = fig.add_axes((0.2, 0.45, 0.74, 0.33))
    labels = [s["label"] for s in sus][::-1]
    ax.barh(labels, [s["confidence"] for s in sus][::-1],
            color=["#2a9d5b" if lab == "healthy" else "#d0312d" for lab in labels])
    ax.set_xlim(0, 1)
    ax.set_xlabel("confidence [-]", fontsize=8.5)
    style_axes(ax)
    tx = fig.add_axes((0.04, 0.04, 0.92, 0.33))
    draw_table(tx, ["rank", "suspect", "confidence [-]", "severity (lost fraction)", "element"],
           [[k + 1, s["label"], f"{s['confidence']:.2f}",
             "–" if s["severity"] is None else f"{s['severity']:.2f}",
             describe_element(ctx, s["element"]) if s["element"] else ""]
            for k, s in enumerate(sus[:12])],
           col_widths=[0.06, 0.22, 0.12, 0.18, 0.42], fontsize=8.5)
    pages.savefig(fig)


SECTION = SectionSpec("diagnosis", "Diagnosis", compute, html_fragment, pdf_pages,
                      requires="railrig.diagnosis", default=False, order=70)
