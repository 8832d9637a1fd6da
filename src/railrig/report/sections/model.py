"""The model section: the 3-D schematic and the tables of bodies, inputs, outputs, elements
and constraints."""

from __future__ import annotations

from html import escape
from typing import TYPE_CHECKING, Any

import numpy as np

from ...model import Bushing
from ..context import ReportContext
from ..html import fmt, table
from ..pdf import (
    chunks,
    draw_table,
    new_page,
)
from ..spec import SectionSpec

if TYPE_CHECKING:
    from matplotlib.backends.backend_pdf import PdfPages

UNITS = {"force": "N", "moment": "N m", "displacement": "m"}

def compute(ctx: ReportContext) -> dict[str, Any]:
    """The section's data for ``ctx`` (``None``: nothing to show for this model)."""
    m = ctx.model
    bodies = []
    for b, box in zip(m.bodies, ctx.scene.bodies, strict=True):
        J = np.asarray(b.inertia)
        bodies.append([b.name, f"{b.mass:.6g}", " / ".join(f"{J[i, i]:.4g}" for i in range(3)),
                       "(" + ", ".join(f"{v:.4g}" for v in b.position) + ")",
                       " × ".join(f"{v:.3g}" for v in box.size), str(len(b.dofs))])
    elements = []
    for e in m.elements:
        if isinstance(e, Bushing):
            k = " / ".join(fmt(v, 3) for v in e.k)
            c = " / ".join(fmt(v, 3) for v in e.c)
            where = "(" + ", ".join(f"{v:.4g}" for v in e.point) + ")"
        else:
            k, c = fmt(e.k, 3), fmt(e.c, 3)
            where = "(" + ", ".join(f"{v:.4g}" for v in e.point_i) + ") → (" + ", ".join(
                f"{v:.4g}" for v in e.point_j) + ")"
        elements.append([e.name, e.type, f"{e.body_i} – {e.body_j}", where, k, c])
    inputs = [[i.name, i.type, UNITS.get(i.type, ""),
               "(" + ", ".join(f"{v:.3g}" for v in i.direction) + ")",
               i.body or ", ".join(sorted({s.body_a if s.body_a != i.name else s.body_b
                                           for s in ctx.scene.springs
                                           if i.name in (s.body_a, s.body_b)}))]
              for i in m.inputs]
    units = dict(zip(ctx.system.outputs, ctx.system.output_units, strict=True))
    outputs = [[o.name, o.type, units.get(o.name, ""), o.body or o.element or o.joint or "",
                "(" + ", ".join(f"{v:.3g}" for v in o.point) + ")" if o.point else ""]
               for o in m.outputs]
    return {"scene": ctx.scene.to_dict(), "bodies": bodies, "elements": elements,
            "inputs": inputs, "outputs": outputs, "constraints": [
                [c.name, c.type, f"{c.body_i} – {c.body_j}"] for c in m.constraints]}


def html_fragment(ctx: ReportContext, d: dict[str, Any]) -> str:
    """The section as an HTML fragment (model-supplied text escaped); plotly figures go
    to ``ctx.figures``."""
    legend = "".join(f'<span class="key"><i style="background:{b["colour"]}"></i>'
                     f'{escape(b["name"])}</span>' for b in d["scene"]["bodies"])
    legend += ('<span class="key"><i class="zig"></i>spring / bushing</span>'
               '<span class="key"><i style="background:#d0312d"></i>actuator (input)</span>'
               '<span class="key"><i class="dot"></i>sensor (output)</span>')
    parts = [
        '<div class="viewer"><canvas id="schematic" class="scene"></canvas>'
        '<div class="views">view: <button data-view="-62,22">3-D</button>'
        '<button data-view="-90,0">side</button><button data-view="-90,89">top</button>'
        '<button data-view="0,0">end</button> <span class="hint">drag to rotate, wheel to '
        'zoom, double-click to reset</span></div>'
        f'<div class="legend">{legend}</div></div>',
        '<p class="note">Bodies are drawn as the uniform box with the same mass and principal '
        'moments of inertia, at their centre of gravity; springs join their attachment '
        'points (a bushing is drawn along its most vertical axis).</p>',
        "<h3>Bodies</h3>",
        table(["body", "mass [kg]", "Ixx / Iyy / Izz [kg m²]", "CoG [m]", "equivalent box [m]",
               "DOFs"], d["bodies"]),
    ]
    if d["inputs"]:
        parts += ["<h3>Inputs (actuators)</h3>",
                  table(["input", "type", "unit", "direction", "acts on"], d["inputs"])]
    if d["outputs"]:
        parts += ["<h3>Outputs (sensors)</h3>",
                  table(["output", "type", "unit", "on", "point [m]"], d["outputs"])]
    parts += [f"<details><summary>Elements ({len(d['elements'])})</summary>",
              table(["element", "type", "between", "point(s) [m]",
                     "k [N/m] (x / y / z)", "c [N s/m] (x / y / z)"], d["elements"]),
              "</details>"]
    if d["constraints"]:
        parts += ["<h3>Constraints</h3>", table(["constraint", "type", "between"],
                                                d["constraints"])]
    return "".join(parts)


WIDTHS = {"Elements": [0.12, 0.07, 0.17, 0.17, 0.28, 0.19],
          "Bodies": [0.14, 0.1, 0.26, 0.18, 0.22, 0.08]}


def pdf_pages(ctx: ReportContext, d: dict[str, Any], pages: PdfPages) -> None:
    """The section's A4 pages, added to ``pages``."""
    blocks = [("Bodies", ["body", "mass [kg]", "Ixx / Iyy / Izz [kg m²]", "CoG [m]",
                          "box [m]", "DOFs"], d["bodies"]),
              ("Inputs (actuators)", ["input", "type", "unit", "direction", "acts on"],
               d["inputs"]),
              ("Outputs (sensors)", ["output", "type", "unit", "on", "point [m]"], d["outputs"]),
              ("Elements", ["element", "type", "between", "point(s) [m]", "k [N/m]",
                            "c [N s/m]"], d["elements"])]
    for title, headers, rows in blocks:
        if not rows:
            continue
        for k, chunk in enumerate(chunks(rows, 30)):
            fig = new_page(f"The model — {title.lower()}" + (" (cont.)" if k else ""), ctx)
            ax = fig.add_axes((0.04, 0.04, 0.92, 0.86))
            draw_table(ax, headers, chunk, col_widths=WIDTHS.get(title))
            pages.savefig(fig)


SECTION = SectionSpec("model", "The model", compute, html_fragment, pdf_pages, always=True,
                      order=10)
