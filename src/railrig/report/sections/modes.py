"""The modes section: the mode table with kinetic-energy bars, the animated modes (HTML) and
mode-shape snapshots (PDF)."""

from __future__ import annotations

from html import escape
from typing import TYPE_CHECKING, Any

from matplotlib.patches import Rectangle

from ...analysis.modal import format_damping_ratio
from ..context import ReportContext
from ..html import Raw, body_colours, energy_bar, table, top_shares
from ..pdf import (
    INK,
    MOVING_SHARE,
    MUTED,
    chunks,
    draw_scene,
    new_page,
)
from ..spec import SectionSpec

if TYPE_CHECKING:
    from matplotlib.backends.backend_pdf import PdfPages


def compute(ctx: ReportContext) -> dict[str, Any] | None:
    """The section's data for ``ctx`` (``None``: nothing to show for this model)."""
    modal = ctx.modal
    rows = []
    for m in modal.modes:
        rows.append({"number": m.number, "f_n": m.natural_frequency_hz,
                     "f_d": m.damped_frequency_hz, "zeta": m.damping_ratio, "label": m.label,
                     "kinetic_by_body": m.kinetic_by_body,
                     "kinetic_by_direction": m.kinetic_by_direction,
                     "strain": dict(sorted(m.strain_by_element.items(),
                                           key=lambda kv: -kv[1])[:3])})
    return {"rows": rows, "motions": ctx.mode_motions, "table": modal.table(),
            "real": [(r.time_constant_s, r.label) for r in modal.real_modes],
            "rigid": modal.rigid_body_modes}


def html_fragment(ctx: ReportContext, d: dict[str, Any]) -> str:
    """The section as an HTML fragment (model-supplied text escaped); plotly figures go
    to ``ctx.figures``."""
    if not d["rows"]:
        return "<p>The model has no oscillatory modes.</p>"
    colours = body_colours(ctx)
    options = "".join(f'<option value="{k}">{r["number"]}: {escape(r["label"])} — '
                      f'{r["f_n"]:.4g} Hz</option>' for k, r in enumerate(d["rows"]))
    rows, attrs = [], []
    for k, r in enumerate(d["rows"]):
        rows.append([r["number"], f'{r["f_n"]:.4f}', f'{r["f_d"]:.4f}',
                     format_damping_ratio(r["zeta"], digits=4),
                     r["label"], Raw(energy_bar(r["kinetic_by_body"], colours)),
                     top_shares(r["kinetic_by_direction"]), top_shares(r["strain"])])
        attrs.append(f'data-mode="{k}" class="moderow"')
    extra = []
    if d["real"]:
        extra.append(f"<p>{len(d['real'])} real (over-damped) eigenvalue(s), time constants "
                     + ", ".join(f"{t:.4g} s ({escape(lab)})" for t, lab in d["real"][:8])
                     + ("…" if len(d["real"]) > 8 else "") + ".</p>")
    if d["rigid"]:
        extra.append(f"<p>{d['rigid']} rigid-body mode(s) (zero natural frequency).</p>")
    return (
        '<div class="viewer"><canvas id="modeview" class="scene"></canvas>'
        '<div class="controls"><label>mode <select id="modepick">' + options + "</select></label>"
        '<button id="play">pause</button>'
        '<label>amplitude <input id="amp" type="range" min="0" max="3" step="0.05" value="1">'
        '</label><span id="modeinfo" class="modeinfo"></span></div>'
        '<div class="views">view: <button data-view="-62,22">3-D</button>'
        '<button data-view="-90,0">side</button><button data-view="-90,89">top</button>'
        '<button data-view="0,0">end</button></div></div>'
        '<p class="note">Click a row to animate that mode. Displacements are exaggerated: at '
        'amplitude 1 the largest displacement of a body is 20 % of its own size (at most 6 % '
        'of the model); bodies with under 2 % of the mode\'s kinetic energy are faded. The '
        'animation runs at a fixed visual rate, not at the mode\'s own frequency. Energy bar: '
        'share of the modal kinetic energy per body (colours as in the schematic).</p>'
        + table(["mode", "f_n [Hz]", "f_d [Hz]", "ζ [-]", "label", "kinetic energy by body",
                 "by direction", "strain energy (top elements)"], rows, "modes", attrs)
        + "".join(extra))


def pdf_pages(ctx: ReportContext, d: dict[str, Any], pages: PdfPages) -> None:
    """The section's A4 pages, added to ``pages``."""
    rows = d["rows"]
    if not rows:
        return
    colours = {b.name: b.colour for b in ctx.scene.bodies}
    per = 28
    for k, chunk in enumerate(chunks(rows, per)):
        fig = new_page("Modes" + (" (cont.)" if k else ""), ctx)
        ax = fig.add_axes((0.04, 0.05, 0.92, 0.87))
        ax.axis("off")
        ax.set_xlim(0, 1)
        ax.set_ylim(per + 0.5, -1.2)
        cols = [(0.0, "mode"), (0.05, "f_n [Hz]"), (0.13, "f_d [Hz]"), (0.21, "ζ [-]"),
                (0.27, "label"), (0.70, "kinetic energy by body")]
        for x, h in cols:
            ax.text(x, -0.6, h, fontsize=8, weight="bold", color=INK, va="center")
        ax.axhline(-0.05, color="#9aa5b1", lw=0.6)
        for i, r in enumerate(chunk):
            y = i + 0.5
            if i % 2:
                ax.axhspan(y - 0.5, y + 0.5, color="#f5f7fa", lw=0)
            for x, text in zip([c[0] for c in cols[:5]],
                               [str(r["number"]), f"{r['f_n']:.4f}", f"{r['f_d']:.4f}",
                                format_damping_ratio(r["zeta"], digits=4), r["label"]],
                               strict=True):
                ax.text(x, y, text, fontsize=7.5, color=INK, va="center")
            left = 0.70
            for name, v in sorted(r["kinetic_by_body"].items(), key=lambda kv: -kv[1]):
                ax.add_patch(Rectangle((left, y - 0.3), 0.22 * v, 0.6,
                                       color=colours.get(name, "#999"), lw=0))
                left += 0.22 * v
        x = 0.0
        ax.text(x, per + 0.25, "kinetic energy by body:", fontsize=6.5, va="center", color=MUTED)
        x += 0.11
        for name, c in colours.items():
            ax.add_patch(Rectangle((x, per + 0.05), 0.012, 0.35, color=c, lw=0))
            ax.text(x + 0.015, per + 0.25, name, fontsize=6.5, va="center", color=MUTED)
            x += 0.02 + 0.0055 * len(name)
        pages.savefig(fig)
    motions = d["motions"]
    per_page = 6
    from ..geometry import body_motion, extreme_phase

    for start in range(0, len(motions), per_page):
        fig = new_page("Mode shapes" + (" (cont.)" if start else ""), ctx)
        for j, mm in enumerate(motions[start:start + per_page]):
            col, row = j % 2, j // 2
            ax = fig.add_axes((0.03 + col * 0.48, 0.64 - row * 0.3, 0.45, 0.25))
            mode = ctx.modal.mode(mm["number"])
            motion = body_motion(ctx.model, ctx.modal.dofs, mode.shape)
            moving = {b for b, v in mode.kinetic_by_body.items() if v >= MOVING_SHARE}
            draw_scene(ax, ctx, motion=motion, scale=mm["scale"],
                       phase=extreme_phase(motion, ctx.scene), labels=False, ghost=True,
                       markers=False, el=30.0, highlight=moving or None)
            ax.set_title(f"{mm['number']}: {mm['label']}\n{mm['f_n']:.4g} Hz, "
                         f"ζ = {format_damping_ratio(mm['zeta'], percent=True)}", fontsize=8.5,
                         color=INK)
        fig.text(0.04, 0.015, "Each shape at its largest excursion (exaggerated) over the "
                 "undeformed model (dashed), framed on the bodies that carry at least 2 % of "
                 "the mode's kinetic energy (the others faded).", fontsize=8, color=MUTED)
        pages.savefig(fig)


SECTION = SectionSpec("modes", "Modes", compute, html_fragment, pdf_pages, order=20)
