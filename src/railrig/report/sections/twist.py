"""The twist-test section: wheel unloading per per-mille of twist over the bogie wheelbase and
the bogie-centre distance, the twist at which the worst wheel reaches the limit 0.6, the
torsional stiffness and the parameters that move the worst ratio most
(:mod:`railrig.stand.twist`).  Left out when the model has no wheel supports."""

from __future__ import annotations

from html import escape
from typing import Any

import numpy as np

from ...errors import AnalysisError, LabelError, ModelError
from ..context import ReportContext
from ..html import fmt, table
from ..pdf import draw_table, new_page, note
from ..spec import SectionSpec


def compute(ctx: ReportContext) -> dict[str, Any] | None:
    """The section's data for ``ctx`` (``None``: nothing to show for this model)."""
    from ...stand.twist import (
        DEFAULT_LIMIT,
        stand_supports,
        twist_bases,
        twist_sensitivity,
        twist_test,
    )

    try:
        sup = stand_supports(ctx.model)
    except (ModelError, LabelError):
        return None
    bases = twist_bases(sup)
    runs = []
    for name in ("wheelbase", "centres"):
        if name not in bases or (name == "centres" and bases["centres"] == bases["wheelbase"]
                                 and runs):
            continue
        try:
            res = twist_test(sup, 1.0, name)
        except (ModelError, AnalysisError):
            continue
        runs.append({"base_name": name, "result": res.to_dict(),
                     "limit_twist": DEFAULT_LIMIT / res.worst_ratio if res.worst_ratio > 0
                     else float("inf")})
    if not runs:
        return None
    sens = None
    try:
        s = twist_sensitivity(ctx.model, 1.0, runs[0]["base_name"])
        order = np.argsort(-np.abs(s["worst_elasticity"].values))[:6]
        sens = [{"parameter": str(s["parameter"].values[k]),
                 "elasticity": float(s["worst_elasticity"].values[k])} for k in order]
    except (ModelError, AnalysisError, LabelError):
        sens = None
    return {"runs": runs, "limit": DEFAULT_LIMIT, "sensitivity": sens}


def _twist_rows(run: dict[str, Any]) -> list[list[str]]:
    return [[w["wheel"], f"{w['x']:.3f}", f"{1e3 * w['support_displacement']:.3g}",
             f"{1e-3 * w['static_load']:.2f}", f"{w['unloading_ratio']:.4f}"]
            for w in run["result"]["wheels"]]


_TWIST_HEAD = ["wheel", "x [m]", "lift [mm] per ‰", "Q0 [kN]", "ΔQ/Q0 per ‰"]


def _twist_note(d: dict[str, Any]) -> str:
    return ("Each wheel stands on a vertical support of the rig through its contact stiffness; "
            "one wheel (one bogie side over the bogie-centre distance) is raised by g·B. "
            "The model is linear, so every ratio below is per 1 ‰ of twist and scales with g; "
            f"the twist at which the worst wheel reaches ΔQ/Q0 = {d['limit']:g} (EN 14363, "
            "UIC 530-2) follows. Friction hysteresis of the suspension and the tolerances of "
            "a real test are outside the model.")


def html_fragment(ctx: ReportContext, d: dict[str, Any]) -> str:
    """The section as an HTML fragment (model-supplied text escaped); plotly figures go
    to ``ctx.figures``."""
    parts = [f'<p class="note">{escape(_twist_note(d))}</p>']
    for run in d["runs"]:
        r = run["result"]
        parts.append(
            f"<h3>over the {escape(run['base_name'])} B = {r['base']:.4g} m</h3>"
            f"<p>worst wheel <b>{escape(r['worst_wheel'])}</b>: ΔQ/Q0 = {r['worst_ratio']:.4g} "
            f"per ‰; the limit {d['limit']:g} is reached at g = {run['limit_twist']:.3g} ‰. "
            f"Torsional stiffness of the {escape(r['structure'])}: "
            f"{fmt(r['torsional_stiffness'])} N m/rad.</p>"
            + table(_TWIST_HEAD, _twist_rows(run)))
    if d["sensitivity"]:
        parts.append("<h3>what moves the worst ratio (elasticity, d ln r / d ln p)</h3>"
                     + table(["parameter group", "elasticity [-]"],
                             [[s["parameter"], f"{s['elasticity']:.4f}"]
                              for s in d["sensitivity"]]))
    return "".join(parts)


def pdf_pages(ctx: ReportContext, d: dict[str, Any], pages) -> None:
    """The section's A4 pages, added to ``pages``."""
    fig = new_page("Twist test: wheel unloading", ctx)
    y = note(fig, 0.9, _twist_note(d), width=160)
    width = 0.92 / max(len(d["runs"]), 1)
    for k, run in enumerate(d["runs"]):
        r = run["result"]
        x0 = 0.04 + k * width
        fig.text(x0, y - 0.02, f"{run['base_name']} {r['base']:.4g} m: worst {r['worst_wheel']}"
                 f" {r['worst_ratio']:.4g}/‰, limit at {run['limit_twist']:.3g} ‰, "
                 f"c_t {r['torsional_stiffness']:.3e} N m/rad", fontsize=8.5)
        ax = fig.add_axes((x0, 0.08, width - 0.02, y - 0.14))
        draw_table(ax, _TWIST_HEAD, _twist_rows(run), fontsize=8.0)
    pages.savefig(fig)


SECTION = SectionSpec("twist", "Twist test (wheel unloading)", compute, html_fragment,
                      pdf_pages, requires="railrig.stand.twist", default=False, order=55)
