"""The summary section: counts, the lowest and least damped modes, stability, and
four views of the schematic."""

from __future__ import annotations

import textwrap
from html import escape
from typing import TYPE_CHECKING, Any

from ...analysis.modal import format_damping_ratio
from ...equations.spectrum import spectrum
from ..context import ReportContext
from ..pdf import (
    INK,
    MUTED,
    draw_scene,
    new_page,
)
from ..spec import SectionSpec

if TYPE_CHECKING:
    from matplotlib.backends.backend_pdf import PdfPages


def compute(ctx: ReportContext) -> dict[str, Any]:
    """The section's data for ``ctx`` (``None``: nothing to show for this model)."""
    m = ctx.model
    modal = ctx.modal
    meta = dict(m.metadata or {})
    lowest = modal.modes[0] if modal.modes else None
    return {
        "name": m.name,
        "description": str(meta.get("description", "")),
        "source": str(meta.get("source", "")),
        "counts": [("bodies", len(m.bodies)), ("elements", len(m.elements)),
                   ("one-axis elements", sum(len(e.components()) for e in m.elements)),
                   ("constraints", len(m.constraints)), ("DOFs", m.n_dofs),
                   ("states", ctx.system.n_states), ("inputs", len(m.inputs)),
                   ("outputs", len(m.outputs))],
        "n_modes": modal.n_modes,
        "rigid": modal.rigid_body_modes,
        "real": len(modal.real_modes),
        "stable": modal.is_stable(),
        # the one definition of zero/stable (railrig.equations.spectrum): a model with free
        # rigid-body modes is "stable apart from N zero eigenvalue(s)", not "every eigenvalue
        # has a negative real part"
        "stability": (modal.spectrum if modal.spectrum is not None
                      else spectrum(ctx.system)).describe(),
        "lowest": (lowest.label, lowest.natural_frequency_hz, lowest.damping_ratio)
        if lowest else None,
        "least_damped": min(((md.damping_ratio, md.label, md.natural_frequency_hz)
                             for md in modal.modes), default=None),
        "inputs": [i.name for i in m.inputs],
        "outputs": [o.name for o in m.outputs],
        "mass": sum(b.mass for b in m.bodies),
    }


def html_fragment(ctx: ReportContext, d: dict[str, Any]) -> str:
    """The section as an HTML fragment (model-supplied text escaped); plotly figures go
    to ``ctx.figures``."""
    facts = []
    facts.append(f"<li><b>{d['n_modes']}</b> oscillatory modes"
                 + (f", {d['real']} over-damped eigenvalue(s)" if d["real"] else "")
                 + (f", {d['rigid']} rigid-body mode(s)" if d["rigid"] else "") + "</li>")
    if d["lowest"]:
        lab, f, z = d["lowest"]
        facts.append(f"<li>lowest mode: <b>{escape(lab)}</b> at {f:.3g} Hz "
                     f"(ζ = {format_damping_ratio(z, percent=True)})</li>")
    if d["least_damped"]:
        z, lab, f = d["least_damped"]
        facts.append(f"<li>least damped: <b>{escape(lab)}</b> at {f:.4g} Hz "
                     f"(ζ = {format_damping_ratio(z, percent=True)})</li>")
    facts.append("<li>" + (escape(d["stability"]) if d["stable"] else
                           f"<b class='bad'>{escape(d['stability'])}</b> (see the mode table)")
                 + "</li>")
    facts.append(f"<li>total mass {d['mass']:.6g} kg</li>")
    cards = "".join(f'<div class="card"><div class="num">{v}</div><div>{escape(k)}</div></div>'
                    for k, v in d["counts"])
    desc = f"<p class='lead'>{escape(d['description'])}</p>" if d["description"] else ""
    src = f"<p class='src'>Source: {escape(d['source'])}</p>" if d["source"] else ""
    return f'{desc}{src}<div class="cards">{cards}</div><ul class="facts">{"".join(facts)}</ul>'


def pdf_pages(ctx: ReportContext, d: dict[str, Any], pages: PdfPages) -> None:
    """The section's A4 pages, added to ``pages``."""
    fig = new_page(f"{d['name']}", ctx)
    y = 0.9
    if d["description"]:
        for line in textwrap.wrap(d["description"], 120):
            fig.text(0.04, y, line, fontsize=11, color=INK)
            y -= 0.025
    if d["source"]:
        fig.text(0.04, y, f"Source: {d['source']}", fontsize=8.5, color=MUTED)
        y -= 0.03
    counts = "   ·   ".join(f"{k}: {v}" for k, v in d["counts"])
    fig.text(0.04, y, counts, fontsize=9.5, color=INK)
    y -= 0.03
    facts = [f"{d['n_modes']} oscillatory modes"
             + (f", {d['real']} over-damped" if d["real"] else "")
             + (f", {d['rigid']} rigid-body" if d["rigid"] else "")]
    if d["lowest"]:
        lab, f, z = d["lowest"]
        facts.append(f"lowest mode: {lab} at {f:.3g} Hz "
                     f"(ζ = {format_damping_ratio(z, percent=True)})")
    if d["least_damped"]:
        z, lab, f = d["least_damped"]
        facts.append(f"least damped: {lab} at {f:.4g} Hz "
                     f"(ζ = {format_damping_ratio(z, percent=True)})")
    facts.append(d["stability"])
    for fact in facts:
        fig.text(0.04, y, "• " + fact, fontsize=9.5, color=INK)
        y -= 0.024
    top = y - 0.01
    views = (("3-D view", -62, 22), ("side view (x–z)", -90, 0), ("top view (x–y)", -90, 89.9),
             ("end view (y–z)", 0, 0))
    boxes = ((0.03, 0.25, 0.60, top - 0.27), (0.65, 0.25 + 0.5 * (top - 0.27), 0.32,
                                                  0.5 * (top - 0.27) - 0.02),
             (0.65, 0.25, 0.32, 0.5 * (top - 0.27) - 0.03), (0.03, 0.02, 0.25, 0.21))
    for (title, az, el), rect in zip(views, boxes, strict=True):
        ax = fig.add_axes(rect)
        draw_scene(ax, ctx, az=az, el=el, labels=title == "3-D view")
        ax.set_title(title, fontsize=9, color=MUTED)
    fig.text(0.36, 0.12, "Bodies: equivalent uniform boxes (same mass and principal inertia) "
             "at their CoG.\nRed arrows: actuators (inputs). Blue dots: sensors (outputs). "
             "Zig-zags: springs and bushings.", fontsize=8, color=MUTED, va="top")
    pages.savefig(fig)


SECTION = SectionSpec("summary", "Summary", compute, html_fragment, pdf_pages, always=True,
                      order=0)
