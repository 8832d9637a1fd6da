"""The PDF drawing primitives of the report and the document (matplotlib, no display needed).

Every page is A4 landscape (:func:`new_page`: title, model name, a rule); tables are drawn
with :func:`draw_table` (split into pages with :func:`chunks`), notes with :func:`note`, plot
axes styled with :func:`style_axes`; :func:`draw_scene` draws the schematic with the same
orthographic projection and equivalent boxes as the HTML renderer
(:mod:`railrig.report.geometry`).  Each section's pages are drawn by its own module in
:mod:`railrig.report.sections`; :func:`render_pdf` calls them in report order.
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from .geometry import ARROW_FRACTION, BOX_FACES, point_motion

if TYPE_CHECKING:
    from .context import ReportContext
    from .spec import RenderedSection

__all__ = ["render_pdf", "draw_scene", "new_page", "draw_table", "chunks", "note",
           "style_axes", "PAGE", "INK", "MUTED", "MOVING_SHARE"]

PAGE = (11.69, 8.27)  # A4 landscape, inches
INK = "#1d2733"
MUTED = "#5d6b7a"
LIGHT = (0.92, 0.92, 0.85, 1.05, 0.8, 1.0)  # face shading, as in scene.js
MOVING_SHARE = 0.02  # bodies with less of a mode's kinetic energy are faded in its snapshot


def _camera(az_deg: float, el_deg: float):
    a, e = np.radians(az_deg), np.radians(el_deg)
    back = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    right = np.cross([0.0, 0.0, 1.0], back)
    n = np.linalg.norm(right)
    right = right / n if n > 1e-12 else np.array([0.0, 1.0, 0.0])
    up = np.cross(back, right)
    return back, right, up


def _shade(hex_colour: str, f: float) -> tuple[float, float, float]:
    n = int(hex_colour[1:], 16)
    rgb = np.array([(n >> 16) & 255, (n >> 8) & 255, n & 255]) / 255.0
    return tuple(np.clip(rgb * f, 0, 1))


def draw_scene(ax, ctx: ReportContext, motion=None, scale: float = 0.0, phase: float = 0.0,
               az: float = -62.0, el: float = 22.0, labels: bool = True,
               ghost: bool = False, markers: bool = True,
               highlight: set[str] | None = None) -> None:
    """Draw the schematic on a 2-D matplotlib axes, orthographic from azimuth/elevation (deg).

    ``motion`` (from :func:`~railrig.report.geometry.body_motion`) with display ``scale`` and
    ``phase`` (rad) deforms it; ``ghost`` draws the undeformed outline in grey underneath.
    ``highlight`` names the bodies to show strongly (the others are faded) and to frame.
    """
    scene = ctx.scene
    back, right, up = _camera(az, el)
    centre = 0.5 * (scene.lower + scene.upper)
    cog = {b.name: b.centre for b in scene.bodies}

    def moved(body: str, pts):
        pts = np.atleast_2d(np.asarray(pts, float))
        if motion is None or body not in cog:
            return pts
        u = point_motion(motion, body, cog[body], pts) * np.exp(1j * phase)
        return pts + scale * u.real

    def proj(pts):
        r = np.atleast_2d(pts) - centre
        return np.c_[r @ right, r @ up, r @ back]

    if ghost and motion is not None:
        for b in scene.bodies:
            q = proj(b.corners)
            for f in BOX_FACES:
                ax.add_patch(Polygon(q[list(f), :2], closed=True, fill=False, ec="#b0b6bd",
                                     lw=0.5, ls="--", zorder=1))
    zg = scene.ground_z
    pad = 0.06 * scene.extent
    ground = np.array([[scene.lower[0] - pad, scene.lower[1] - pad, zg],
                       [scene.upper[0] + pad, scene.lower[1] - pad, zg],
                       [scene.upper[0] + pad, scene.upper[1] + pad, zg],
                       [scene.lower[0] - pad, scene.upper[1] + pad, zg]])
    ax.add_patch(Polygon(proj(ground)[:, :2], closed=True, fc=(0.47, 0.51, 0.57, 0.12),
                         ec=(0.47, 0.51, 0.57, 0.35), lw=0.6, zorder=0))
    faces = []
    for b in scene.bodies:
        q = proj(moved(b.name, b.corners))
        strong = highlight is None or b.name in highlight
        for fi, f in enumerate(BOX_FACES):
            pts = q[list(f)]
            faces.append((pts[:, 2].mean(), pts[:, :2], b.colour, LIGHT[fi], strong))
    faces.sort(key=lambda t: t[0])
    for k, (_d, pts, colour, light, strong) in enumerate(faces):
        ax.add_patch(Polygon(pts, closed=True, fc=(*_shade(colour, light), 0.38 if strong
                                                   else 0.05),
                             ec=(*_shade(colour, 0.6), 1.0 if strong else 0.25),
                             lw=0.6 if strong else 0.4, zorder=2 + k * 1e-4))
    span = 1.0
    allq = proj(np.vstack([b.corners for b in scene.bodies] or [np.zeros((1, 3))]))
    span = float(max(np.ptp(allq[:, 0]), np.ptp(allq[:, 1]), 1e-9))
    w = 0.006 * span
    for s in scene.springs:
        a = proj(moved(s.body_a, s.a))[0, :2]
        b = proj(moved(s.body_b, s.b))[0, :2]
        _spring(ax, a, b, s.kind, w)
    if markers:
        L = ARROW_FRACTION * scene.extent
        for m in scene.actuators:
            tip = moved(m.body, m.point)[0]
            p, q = proj(tip)[0, :2], proj(tip - L * m.direction)[0, :2]
            ax.annotate("", xy=p, xytext=q, arrowprops={"arrowstyle": "-|>", "color": "#d0312d",
                                                        "lw": 1.4}, zorder=6)
        for m in scene.sensors:
            p = proj(moved(m.body, m.point))[0]
            ax.plot(p[0], p[1], "o", ms=3.2, mfc="#1f6fd1", mec="white", mew=0.5, zorder=7)
    if labels:
        for b in scene.bodies:
            top = proj(moved(b.name, b.centre + np.array([0, 0, b.size[2] / 2])))[0]
            ax.text(top[0], top[1] + 0.01 * span, b.name, ha="center", va="bottom", fontsize=6.5,
                    color=INK, zorder=8)
    bound = np.array([[x, y, z] for x in (scene.lower[0], scene.upper[0])
                      for y in (scene.lower[1], scene.upper[1])
                      for z in (scene.lower[2], scene.upper[2])])
    bq = proj(bound)
    if highlight:
        framed = [b for b in scene.bodies if b.name in highlight]
        if framed:
            pts = np.vstack([np.vstack([b.corners, moved(b.name, b.corners)]) for b in framed])
            bq = proj(pts)
            span = float(max(np.ptp(bq[:, 0]), np.ptp(bq[:, 1]), 1e-9))
    m = 0.08 * span
    ax.set_xlim(bq[:, 0].min() - m, bq[:, 0].max() + m)
    ax.set_ylim(bq[:, 1].min() - m, bq[:, 1].max() + 1.6 * m)
    ax.set_aspect("equal")
    ax.axis("off")


def _spring(ax, a, b, kind: str, w: float) -> None:
    d = b - a
    L = float(np.hypot(*d))
    colour = "#6b4f2a" if kind == "damper" else "#2b2f36"
    if L < 1e-9:
        ax.plot(a[0], a[1], ".", color=colour, ms=2, zorder=5)
        return
    u = d / L
    n = np.array([-u[1], u[0]])
    if kind == "damper":
        pts = [a, a + 0.35 * d, None, a + 0.35 * d + n * w, a + 0.35 * d - n * w, None,
               a + 0.5 * d + 0.7 * n * w, a + 0.5 * d - 0.7 * n * w, None, a + 0.5 * d, b]
        seg: list = []
        for p in pts + [None]:
            if p is None:
                if seg:
                    s = np.array(seg)
                    ax.plot(s[:, 0], s[:, 1], color=colour, lw=0.7, zorder=5)
                seg = []
            else:
                seg.append(p)
        return
    pts = [a, a + 0.15 * d]
    for i in range(1, 8):
        t = 0.15 + 0.7 * i / 8
        pts.append(a + t * d + (1 if i % 2 else -1) * n * w)
    pts += [a + 0.85 * d, b]
    s = np.array(pts)
    ax.plot(s[:, 0], s[:, 1], color=colour, lw=0.7, zorder=5)


# ------------------------------------------------------------------ page helpers
def new_page(title: str, ctx: ReportContext) -> Figure:
    """An A4-landscape figure with ``title``, the model's name and a rule under them."""
    fig = Figure(figsize=PAGE)
    fig.text(0.04, 0.955, title, fontsize=16, color="#16324f", weight="bold")
    fig.text(0.96, 0.955, f"railrig · {ctx.model.name}", fontsize=9, color=MUTED, ha="right")
    fig.add_artist(_rule(fig))
    return fig


def _rule(fig: Figure):
    from matplotlib.lines import Line2D

    return Line2D([0.04, 0.96], [0.94, 0.94], transform=fig.transFigure, color="#c9d3de",
                  lw=0.8)


def draw_table(ax, headers, rows, col_widths=None, fontsize=7.5) -> None:
    """A table with a bold header row filling ``ax`` from its top left (nothing when
    ``rows`` is empty); ``col_widths`` are fractions of the axes width."""
    ax.axis("off")
    if not rows:
        return
    tab = ax.table(cellText=[[str(c) for c in r] for r in rows], colLabels=headers,
                   loc="upper left", cellLoc="left", colLoc="left", colWidths=col_widths)
    tab.auto_set_font_size(False)
    tab.set_fontsize(fontsize)
    tab.scale(1, 1.15)
    for (r, _c), cell in tab.get_celld().items():
        cell.set_edgecolor("#dfe5ec")
        cell.set_linewidth(0.5)
        if r == 0:
            cell.set_facecolor("#f0f4f8")
            cell.set_text_props(weight="bold")


def chunks(rows: list, n: int):
    """``rows`` in pieces of at most ``n`` (one empty piece when there are none): the rows of
    one page each."""
    for k in range(0, max(len(rows), 1), n):
        yield rows[k:k + n]


def note(fig, y: float, text: str, width: int = 170, size: float = 8.5,
         colour: str = MUTED) -> float:
    """``text`` wrapped at ``width`` characters from height ``y`` (figure fraction) down;
    returns the height under it."""
    for line in textwrap.wrap(text, width):
        fig.text(0.04, y, line, fontsize=size, color=colour)
        y -= 0.022
    return y


def style_axes(ax) -> None:
    """Small tick labels and a light grid (the report's plot style)."""
    ax.tick_params(labelsize=7.5)
    ax.grid(True, which="both", color="0.9", lw=0.4)


def render_pdf(ctx: ReportContext, sections: Sequence[RenderedSection], path) -> None:
    """Write a report's computed ``sections`` as a PDF to ``path`` (not atomic: see
    :meth:`railrig.report.Report.write_pdf`): each section's pages, drawn by its own ``pdf``
    renderer, in report order."""
    with PdfPages(path, metadata={"Title": f"railrig report: {ctx.model.name}",
                                  "Creator": "railrig"}) as pages:
        for s in sections:
            fn = s.spec.pdf if s.spec is not None else None
            if fn is not None:
                fn(ctx, s.data, pages)
