"""The ride-comfort section: the stand's exciters driven as if running over a track, EN
12299:2009 mean comfort N_MV and Sperling Wz at the floor points
(:func:`railrig.vehicle.running.stand_comfort`)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from ...errors import InputError, LabelError, ModelError
from ..context import ReportContext
from ..html import table
from ..pdf import (
    INK,
    draw_table,
    new_page,
)
from ..spec import SectionSpec

if TYPE_CHECKING:
    from matplotlib.backends.backend_pdf import PdfPages

COMFORT_SPEED = 160 / 3.6  # m/s, running speed imitated when the report is given none
COMFORT_SCALE = ((1.5, "very comfortable"), (2.5, "comfortable"), (3.5, "medium"),
                 (4.5, "uncomfortable"), (float("inf"), "very uncomfortable"))
"""EN 12299:2009 mean-comfort scale for N_MV (upper bounds of each class)."""


def comfort_class(n_mv: float) -> str:
    """The EN 12299 comfort class of a mean-comfort index N_MV."""
    return next(word for bound, word in COMFORT_SCALE if n_mv < bound)


def compute(ctx: ReportContext) -> dict[str, Any] | None:
    """The section's data for ``ctx`` (``None``: nothing to show for this model)."""
    from ...vehicle.running import exciter_positions, stand_comfort

    if not exciter_positions(ctx.model):
        return None
    speed = ctx.speed if ctx.speed else COMFORT_SPEED
    rows = []
    for position in ("front", "mid", "rear"):
        try:
            res = stand_comfort(ctx.model, speed, track_class=5, position=position)
        except (LabelError, ModelError, InputError):
            continue  # no floor accelerometer there
        rows.append(res.to_dict())
    if not rows:
        return None
    return {"speed": speed, "track_class": 5, "rows": rows}


def html_fragment(ctx: ReportContext, d: dict[str, Any]) -> str:
    """The section as an HTML fragment (model-supplied text escaped); plotly figures go
    to ``ctx.figures``."""
    rows = [[r["position"], f"{r['N_MV']:.3f}", comfort_class(r["N_MV"]),
             f"{r['a_XP95']:.3g}", f"{r['a_YP95']:.3g}", f"{r['a_ZP95']:.3g}",
             f"{r['Wz_y']:.3f}" if r["Wz_y"] is not None else "",
             f"{r['Wz_z']:.3f}" if r["Wz_z"] is not None else ""] for r in d["rows"]]
    return (f'<p class="note">The exciters driven as if running at {d["speed"]:.4g} m/s '
            f'({3.6 * d["speed"]:.0f} km/h) over an FRA class {d["track_class"]} track (each '
            'exciter delayed by its distance behind the front one), spectral route of '
            'railrig.vehicle.running; EN 12299:2009 simplified mean comfort N_MV and Sperling '
            'Wz at '
            'the floor points.</p>'
            + table(["floor point", "N_MV [-]", "EN 12299 class", "a_XP95 [m/s²]",
                     "a_YP95 [m/s²]", "a_ZP95 [m/s²]", "Wz lateral [-]", "Wz vertical [-]"],
                    rows))


def pdf_pages(ctx: ReportContext, d: dict[str, Any], pages: PdfPages) -> None:
    """The section's A4 pages, added to ``pages``."""
    fig = new_page("Ride comfort on the stand", ctx)
    fig.text(0.04, 0.89, f"Exciters driven as if running at {d['speed']:.4g} m/s "
             f"({3.6 * d['speed']:.0f} km/h) over an FRA class {d['track_class']} track; "
             "EN 12299:2009 mean comfort N_MV and Sperling Wz at the floor points.",
             fontsize=9.5, color=INK)
    ax = fig.add_axes((0.04, 0.45, 0.92, 0.4))
    draw_table(ax, ["floor point", "N_MV [-]", "EN 12299 class", "a_XP95 [m/s²]", "a_YP95 [m/s²]",
                "a_ZP95 [m/s²]", "Wz lateral [-]", "Wz vertical [-]"],
           [[r["position"], f"{r['N_MV']:.3f}", comfort_class(r["N_MV"]), f"{r['a_XP95']:.3g}",
             f"{r['a_YP95']:.3g}", f"{r['a_ZP95']:.3g}",
             f"{r['Wz_y']:.3f}" if r["Wz_y"] is not None else "",
             f"{r['Wz_z']:.3f}" if r["Wz_z"] is not None else ""] for r in d["rows"]],
           fontsize=9)
    pages.savefig(fig)


SECTION = SectionSpec("comfort", "Ride comfort on the stand", compute, html_fragment,
                      pdf_pages, requires="railrig.vehicle.running", default=False, order=50)
