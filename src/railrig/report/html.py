"""The HTML primitives of the report (tables, number formatting, energy bars, plot arrays, the
palette) and the document: :func:`render_html` renders a
:class:`~railrig.report.builder.Report` to one self-contained HTML file.

Everything is inline: the CSS, plotly.js (from the installed plotly package), the schematic
renderer (``railrig/viewer/static/scene.js``) and the data as a JSON script block, so the file
opens without a network.  Model-supplied text is escaped by the sections; the JSON block has
``</`` escaped so that no string can close the script element.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from functools import lru_cache
from html import escape
from importlib import resources
from typing import TYPE_CHECKING, Any

import jinja2
import numpy as np

from ..io.jsonable import to_plain

if TYPE_CHECKING:
    from .context import ReportContext
    from .spec import RenderedSection

__all__ = ["render_html", "plotly_js", "scene_js", "json_for_script", "rounded", "table", "Raw",
           "fmt", "body_colours", "energy_bar", "top_shares", "plot_values", "PALETTE"]

PALETTE = ("#1f5fa8", "#d0312d", "#2a9d5b", "#8e44ad", "#e67e22", "#17a2b8", "#6c757d",
           "#b8860b", "#c2185b", "#3f51b5")

"""Line colours of the report's plots, in order."""


@lru_cache(maxsize=1)
def plotly_js() -> str:
    """The minified plotly.js bundled with the plotly Python package."""
    from plotly.offline import get_plotlyjs

    return get_plotlyjs().replace("</script", "<\\/script")


@lru_cache(maxsize=1)
def scene_js() -> str:
    """The Canvas-2D schematic renderer shared with the viewer."""
    return resources.files("railrig.viewer").joinpath("static/scene.js").read_text("utf-8")


def rounded(value: Any, digits: int = 6) -> Any:
    """``value`` with every float (also inside lists, dicts and arrays) to ``digits``
    significant digits and non-finite floats as ``None``: plots and animations need no more,
    and the report's data block shrinks to about half."""
    if isinstance(value, dict):
        return {k: rounded(v, digits) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [rounded(v, digits) for v in value]
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "fc":
            return rounded(value.tolist(), digits)
        return value.tolist()
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return float(f"{value:.{digits}g}") if np.isfinite(value) else None
    return value


def table(headers: list[str], rows: list[list[Any]], cls: str = "", row_attrs=None) -> str:
    """An HTML table; cells are escaped unless they are :class:`Raw`."""
    head = "".join(f"<th>{escape(h)}</th>" for h in headers)
    body = []
    for k, r in enumerate(rows):
        attrs = row_attrs[k] if row_attrs else ""
        cells = "".join(f"<td>{c.html if isinstance(c, Raw) else escape(str(c))}</td>"
                        for c in r)
        body.append(f"<tr {attrs}>{cells}</tr>")
    return (f'<table class="{cls}"><thead><tr>{head}</tr></thead>'
            f'<tbody>{"".join(body)}</tbody></table>')


class Raw:
    """Pre-built HTML for a table cell."""

    def __init__(self, html: str) -> None:
        self.html = html


def fmt(v: float, digits: int = 4) -> str:
    """A number for people: fixed for moderate values, engineering otherwise."""
    if v == 0:
        return "0"
    a = abs(v)
    if 1e-3 <= a < 1e5:
        return f"{v:.{digits}g}"
    return f"{v:.{max(digits - 1, 1)}e}"


def body_colours(ctx: ReportContext) -> dict[str, str]:
    """Colour of each body in the schematic (``#rrggbb`` by body name)."""
    return {b.name: b.colour for b in ctx.scene.bodies}


def energy_bar(shares: dict[str, float], colours: dict[str, str]) -> str:
    """A stacked bar of kinetic-energy shares per body (CSS, with a tooltip per part)."""
    parts = []
    for name, v in sorted(shares.items(), key=lambda kv: -kv[1]):
        if v < 0.005:
            continue
        parts.append(f'<span style="width:{100 * v:.1f}%;background:{colours.get(name, "#999")}"'
                     f' title="{escape(name)}: {100 * v:.1f} %"></span>')
    return f'<div class="ebar">{"".join(parts)}</div>'


def top_shares(shares: dict[str, float], n: int = 3, floor: float = 0.05) -> str:
    """The ``n`` largest shares of at least ``floor`` as ``"name 62 %, …"``."""
    items = sorted(shares.items(), key=lambda kv: -kv[1])[:n]
    return ", ".join(f"{k} {100 * v:.0f} %" for k, v in items if v >= floor)


def plot_values(values) -> list:
    """An array for a plotly trace: 6 significant digits (the plots need no more and the
    HTML stays small), ``None`` (a gap) for NaN and infinities."""
    a = np.asarray(values, dtype=float).ravel()
    out: list = []
    for v in a:
        out.append(float(f"{v:.6g}") if np.isfinite(v) else None)
    return out


def json_for_script(value: Any) -> str:
    """JSON safe inside an HTML ``<script>`` element (``<``, ``>`` and ``&`` escaped)."""
    text = json.dumps(to_plain(value), allow_nan=False, separators=(",", ":"))
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def _template() -> jinja2.Template:
    env = jinja2.Environment(autoescape=False, keep_trailing_newline=True,
                             undefined=jinja2.StrictUndefined)
    text = resources.files("railrig.report").joinpath("templates/report.html.j2").read_text(
        "utf-8")
    return env.from_string(text)


def render_html(ctx: ReportContext, sections: Sequence[RenderedSection], created: str,
                skipped: Sequence[str] = ()) -> str:
    """The HTML document of a report (see the module docstring): its context, its computed
    ``sections`` (each rendered by its own ``html`` function), the time stamp ``created`` and
    the names of the sections ``skipped`` (not available in this installation)."""
    from .. import __version__

    ctx.figures.clear()
    rendered = []
    for s in sections:
        fragment = s.spec.html(ctx, s.data)
        rendered.append({"name": escape(s.name), "title": escape(s.title), "html": fragment})
    names = {s.name for s in sections}
    data = {
        "model": ctx.model.name,
        "scene": ctx.scene.to_dict(),
        "modes": ctx.mode_motions if "modes" in names else [],
        "figures": ctx.figures,
    }
    return _template().render(
        version=escape(__version__), model_name=escape(ctx.model.name),
        created=escape(created), speed=ctx.speed, sections=rendered,
        skipped=[escape(s) for s in skipped], plotly_js=plotly_js(),
        scene_js=scene_js(), data_json=json_for_script(rounded(data)))
