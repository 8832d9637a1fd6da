"""The drive-iteration section: the model reproducing its own response to the running imitation
at the report's speed, errors per iteration, the reachable-range verdict and the actuator
demand (:mod:`railrig.stand.replication`).  Left out without rig drives."""

from __future__ import annotations

from html import escape
from typing import Any

import numpy as np

from ...errors import AnalysisError, LabelError, ModelError
from ..context import ReportContext
from ..html import table
from ..pdf import draw_table, new_page, note
from ..spec import SectionSpec

REPLICATION_SPEED = 160 / 3.6  # m/s, imitated when the report is given no speed
REPLICATION_ITERATIONS = 4

def compute(ctx: ReportContext) -> dict[str, Any] | None:
    """The section's data for ``ctx`` (``None``: nothing to show for this model)."""
    from ...stand.replication import replicate, running_target
    from ...vehicle.running import exciter_positions

    if not exciter_positions(ctx.model):
        return None
    outputs = [o.name for o in ctx.model.outputs]
    channels = [c for c in ("a_floor_front_z", "a_floor_mid_z", "a_floor_rear_z")
                if c in outputs]
    if not channels:
        return None
    speed = ctx.speed if ctx.speed else REPLICATION_SPEED
    try:
        target = running_target(ctx.model, speed, channels, duration=40.96, fs=100.0)
        res = replicate(ctx.model, target, iterations=REPLICATION_ITERATIONS, gain=0.8,
                        nperseg=1024, noise={c: 0.01 * float(np.std(target[c].values))
                                             for c in channels})
    except (ModelError, LabelError, AnalysisError):
        return None
    return {"speed": speed, "result": res.to_dict()}


def _replication_note(d: dict[str, Any]) -> str:
    r = d["result"]
    return (f"Target: the model's own floor accelerations when its exciters imitate running at "
            f"{d['speed']:.4g} m/s; FRF identified by a simulated random test "
            f"({r['frf']}), inverted per frequency by {r['inversion']}, drive updated with "
            f"gain {r['gain']:g}; 1 % measurement noise on the control channels. Errors are "
            "RMS(target − response)/RMS(target).")


def _replication_tables(d: dict[str, Any]):
    r = d["result"]
    chans = r["channels"]
    head = ["iteration"] + chans
    rows = [[str(it["iteration"])] + [f"{it['error'][c]:.4g}" for c in chans]
            for it in r["iterations"]]
    rows.append(["noise floor"] + [f"{r['noise_floor'][c]:.3g}" for c in chans])
    rows.append(["unreachable"] + [f"{r['unreachable'][c]:.3g}" for c in chans])
    rows.append(["outside band"] + [f"{r['out_of_band'][c]:.3g}" for c in chans])
    dem_head = ["drive", "stroke [mm]", "limit", "velocity [m/s]", "limit", "force [kN]"]
    dem = [[row["drive"], f"{1e3 * row['stroke']:.3g}", f"{1e3 * row['stroke_limit']:.3g}",
            f"{row['velocity']:.3g}", f"{row['velocity_limit']:.3g}",
            "n/a" if not np.isfinite(row["force"]) else f"{1e-3 * row['force']:.3g}"]
           for row in r["demand"]]
    return head, rows, dem_head, dem


def html_fragment(ctx: ReportContext, d: dict[str, Any]) -> str:
    """The section as an HTML fragment (model-supplied text escaped); plotly figures go
    to ``ctx.figures``."""
    head, rows, dem_head, dem = _replication_tables(d)
    warns = "".join(f"<li>{escape(w)}</li>" for w in d["result"]["warnings"])
    unreachable = max(d["result"]["unreachable"].values())
    verdict = ("Every control channel lies in the range the drives reach from rest."
               if unreachable <= 1e-6 else
               f"Part of the target (up to {100 * unreachable:.3g} % of a channel's RMS) lies "
               "outside the outputs the drives can reach (controllable subspace): that "
               "residual stays.")
    return (f'<p class="note">{escape(_replication_note(d))}</p><p>{escape(verdict)}</p>'
            + table(head, rows) + "<h3>actuator demand of the final drive</h3>"
            + table(dem_head, dem) + (f"<ul>{warns}</ul>" if warns else ""))


def pdf_pages(ctx: ReportContext, d: dict[str, Any], pages) -> None:
    """The section's A4 pages, added to ``pages``."""
    head, rows, dem_head, dem = _replication_tables(d)
    fig = new_page("Drive-signal iteration", ctx)
    y = note(fig, 0.9, _replication_note(d), width=160)
    ax = fig.add_axes((0.04, 0.45, 0.5, y - 0.48))
    draw_table(ax, head, rows, fontsize=8.0)
    ax = fig.add_axes((0.04, 0.06, 0.92, 0.34))
    draw_table(ax, dem_head, dem[:12], fontsize=8.0)
    pages.savefig(fig)


SECTION = SectionSpec("replication", "Drive-signal iteration", compute, html_fragment,
                      pdf_pages, requires="railrig.stand.replication", default=False, order=57)
