"""The bogie-rotation section: yaw stiffness and damping of each bogie against the carbody and
the X-factor per radian of yaw (:mod:`railrig.stand.rotation`).  Left out without bogies."""

from __future__ import annotations

from html import escape
from typing import Any

from ...errors import LabelError, ModelError
from ..context import ReportContext
from ..html import fmt, table
from ..pdf import draw_table, new_page, note
from ..spec import SectionSpec


def compute(ctx: ReportContext) -> dict[str, Any] | None:
    """The section's data for ``ctx`` (``None``: nothing to show for this model)."""
    from ...stand.rotation import rotation_test
    from ...stand.twist import stand_supports

    bogies = [b.name for b in ctx.model.bodies if b.name.startswith("bogie")]
    if not bogies:
        return None
    try:
        sup = stand_supports(ctx.model)
    except (ModelError, LabelError):
        return None
    rows = []
    for b in bogies:
        try:
            res = rotation_test(sup, 1.0, 0.0, bogie=b)
        except (ModelError, LabelError):
            continue
        rows.append({"bogie": b, "stiffness": res.stiffness, "damping": res.damping,
                     "wheelbase": res.wheelbase, "static_load": res.static_load,
                     "x_per_rad": res.x_factor,
                     "x_rate": res.damping / (res.wheelbase * res.static_load)})
    return {"rows": rows} if rows else None


_ROT_HEAD = ["bogie", "k_ψ [N m/rad]", "c_ψ [N m s/rad]", "2a+ [m]", "Q0 [kN]",
             "X per rad [1/rad]", "X per rad/s [s/rad]"]


def _rotation_rows(d: dict[str, Any]) -> list[list[str]]:
    return [[r["bogie"], fmt(r["stiffness"]), fmt(r["damping"]), f"{r['wheelbase']:.4g}",
             f"{1e-3 * r['static_load']:.2f}", fmt(r["x_per_rad"]), fmt(r["x_rate"])]
            for r in d["rows"]]


_ROT_NOTE = ("The bogie with its wheelsets is turned on the rig's turntable against the held "
             "carbody; the yaw moment comes from the elements joining them, "
             "M_z = k_ψ ψ + c_ψ ψ', and X = M_z / (2a+ Q0) is linear in the angle and rate. "
             "Friction of side bearers is outside the linear model.")


def html_fragment(ctx: ReportContext, d: dict[str, Any]) -> str:
    """The section as an HTML fragment (model-supplied text escaped); plotly figures go
    to ``ctx.figures``."""
    return f'<p class="note">{escape(_ROT_NOTE)}</p>' + table(_ROT_HEAD, _rotation_rows(d))


def pdf_pages(ctx: ReportContext, d: dict[str, Any], pages) -> None:
    """The section's A4 pages, added to ``pages``."""
    fig = new_page("Bogie rotational resistance", ctx)
    y = note(fig, 0.9, _ROT_NOTE, width=160)
    ax = fig.add_axes((0.04, 0.3, 0.92, y - 0.34))
    draw_table(ax, _ROT_HEAD, _rotation_rows(d), fontsize=8.0)
    pages.savefig(fig)


SECTION = SectionSpec("rotation", "Bogie rotational resistance", compute, html_fragment,
                      pdf_pages, requires="railrig.stand.rotation", default=False, order=56)
