"""The evaluation section: the diagnosers scored on held-out sets
(:func:`railrig.diagnosis.protocol.run_protocol`, or its JSON from ``railrig evaluate ... -o
FILE.json``).

It shows, per held-out set and diagnoser, what the protocol measured (its module docstring
states the definitions): top-1 and top-3 location accuracy of the single-fault and healthy
cases, top-1* (top-1 over the answers that did not name a fault the sensors cannot tell from
the true one), the answers inside such a group, top-2 location of the double faults, the mean
absolute severity error (lost fraction), the expected calibration error
``ECE = Σ_b (n_b/N) |acc_b − conf_b|`` over 10 equal-width confidence bins (M. P. Naeini,
G. Cooper, M. Hauskrecht, AAAI 2015, eq. 1), the largest confidence of a wrong answer, the
share of ``unknown`` answers and the calibration temperature; then each confusion matrix
(rows true, columns predicted, counts of cases) and each reliability diagram (accuracy against
confidence per bin).  Every number is the protocol's: nothing is recomputed here.
"""

from __future__ import annotations

from html import escape
from typing import TYPE_CHECKING, Any

import numpy as np

from ...errors import InputError
from ..context import ReportContext
from ..html import PALETTE, Raw, table
from ..inputs import read_evaluation_input
from ..pdf import INK, MUTED, chunks, draw_table, new_page, note, style_axes
from ..spec import SectionSpec

if TYPE_CHECKING:
    from matplotlib.backends.backend_pdf import PdfPages

__all__ = ["SECTION", "HEADERS", "score_rows"]

HEADERS = ["held-out set", "diagnoser", "cases", "top-1", "top-3", "top-1*",
           "indistinguishable", "double top-2 (cases)", "severity MAE [lost fraction]",
           "ECE", "max wrong confidence", "unknown", "T"]
"""Columns of the per-set table (fractions 0 … 1 except cases, severity and T)."""
PDF_HEADERS = ["held-out set", "diagnoser", "cases", "top-1", "top-3", "top-1*", "ind.",
               "double top-2", "sev. MAE", "ECE", "max wrong", "unknown", "T"]
"""The same columns, short enough for a page (explained under the table)."""
SCORES_PER_PAGE = 3  # reliability diagram over confusion matrix, side by side, in the PDF


def compute(ctx: ReportContext) -> dict[str, Any] | None:
    """The section's data for ``ctx`` (``None``: nothing to show for this model)."""
    if ctx.evaluation is None:
        raise InputError("the evaluation section needs an evaluation: give --evaluation FILE "
                         "(the JSON 'railrig evaluate ... -o FILE.json' writes)")
    res = read_evaluation_input(ctx.evaluation)
    scores = []
    for s in res.scores:
        t = s.reliability
        scores.append({
            "set": s.set_name, "diagnoser": s.name, "n_single": s.n_single,
            "top1": s.top1, "top3": s.top3, "top1_distinguishable": s.top1_distinguishable,
            "indistinguishable": s.indistinguishable, "n_double": s.n_double,
            "double_top2": s.double_top2, "severity_mae": s.severity_mae, "ece": s.ece,
            "max_wrong_confidence": s.max_wrong_confidence, "unknown": s.unknown,
            "temperature": s.temperature,
            "labels": [str(v) for v in s.confusion["true"].values],
            "confusion": np.asarray(s.confusion.values, dtype=int),
            "reliability": {k: np.asarray(t[k].values, dtype=float)
                            for k in ("lower", "upper", "count", "confidence", "accuracy")}})
    groups = sorted({tuple(sorted(g)) for g in res.groups.values() if len(g) > 1})
    source = (str(ctx.evaluation) if isinstance(ctx.evaluation, str | bytes) or hasattr(
        ctx.evaluation, "__fspath__") else "the given evaluation result")
    return {"source": source, "n_train": res.n_train, "n_calibration": res.n_calibration,
            "undetectable": list(res.undetectable), "groups": [list(g) for g in groups],
            "scores": scores}


def _fraction(v: float, digits: int = 3) -> str:
    return "–" if not np.isfinite(v) else f"{v:.{digits}f}"


def score_rows(d: dict[str, Any]) -> list[list[str]]:
    """The per-set table, one row per held-out set and diagnoser (columns :data:`HEADERS`;
    "–" where the set has no such case)."""
    return [[s["set"], s["diagnoser"], str(s["n_single"]), _fraction(s["top1"]),
             _fraction(s["top3"]), _fraction(s["top1_distinguishable"]),
             str(s["indistinguishable"]),
             f"{_fraction(s['double_top2'])} ({s['n_double']})" if s["n_double"] else "–",
             _fraction(s["severity_mae"]), _fraction(s["ece"]),
             _fraction(s["max_wrong_confidence"], 2), _fraction(s["unknown"]),
             f"{s['temperature']:.3g}"] for s in d["scores"]]


def _intro(d: dict[str, Any]) -> str:
    return (f"The diagnosers trained on {d['n_train']} cases (the temperature of their "
            f"confidences fitted on {d['n_calibration']} out-of-fold predictions, each made by "
            "diagnosers trained on the other operating conditions, then retrained on all) and "
            "scored on held-out sets made with other "
            f"seeds, scatter and severities ({d['source']}). Single-fault and healthy cases "
            "count for top-1, top-3, severity and calibration; double faults for double "
            "top-2. top-1*: top-1 over the answers that did not name a fault the sensors "
            "cannot tell from the true one (indistinguishable: such answers). ECE: expected "
            "calibration error over 10 confidence bins; unknown: answers the distance test "
            "against the named class's training cases (or the confidence threshold, when set) "
            "calls unknown; T: calibration temperature.")


def _groups_text(d: dict[str, Any]) -> str:
    parts = []
    if d["groups"]:
        parts.append("Faults the model says these features cannot tell apart (pattern distance "
                     "below 3 σ of the healthy scatter): "
                     + "; ".join("{" + ", ".join(g) + "}" for g in d["groups"]) + ".")
    else:
        parts.append("The model says every candidate is distinguishable with these features.")
    if d["undetectable"]:
        parts.append("Undetectable (their whole pattern within the scatter): "
                     + ", ".join(d["undetectable"]) + ".")
    return " ".join(parts)


def _confusion_html(s: dict[str, Any]) -> str:
    rows = []
    for i, (label, counts) in enumerate(zip(s["labels"], s["confusion"], strict=True)):
        cells: list[Any] = [label]
        for j, n in enumerate(counts):
            if i == j:
                cells.append(Raw(f"<b>{int(n)}</b>"))
            elif n:
                cells.append(Raw(f"<b class='bad'>{int(n)}</b>"))
            else:
                cells.append("0")
        rows.append(cells)
    return table(["true \\ predicted", *s["labels"]], rows, "confusion")


def _reliability_figure(d: dict[str, Any], set_name: str) -> dict[str, Any]:
    traces = [{"x": [0.0, 1.0], "y": [0.0, 1.0], "type": "scatter", "mode": "lines",
               "name": "perfect calibration", "line": {"color": "#555", "dash": "dash",
                                                       "width": 1}, "hoverinfo": "skip"}]
    for k, s in enumerate(x for x in d["scores"] if x["set"] == set_name):
        r = s["reliability"]
        mid = 0.5 * (r["lower"] + r["upper"])
        acc = [float(a) if np.isfinite(a) else None for a in r["accuracy"]]
        conf = [float(c) if np.isfinite(c) else None for c in r["confidence"]]
        traces.append({
            "x": mid.tolist(), "y": acc, "type": "bar", "name": f"{s['diagnoser']} "
            f"(ECE {_fraction(s['ece'])})", "marker": {"color": PALETTE[k % len(PALETTE)]},
            "customdata": [[int(n), c] for n, c in zip(r["count"], conf, strict=True)],
            "hovertemplate": s["diagnoser"] + "<br>bin %{x:.2f}: accuracy %{y:.3f}<br>"
            "%{customdata[0]} cases, mean confidence %{customdata[1]:.3f}<extra></extra>"})
    return {"data": traces, "layout": {
        "height": 360, "barmode": "group", "margin": {"l": 60, "r": 20, "t": 30, "b": 50},
        "title": {"text": f"reliability on {set_name}", "font": {"size": 13}, "x": 0.01},
        "xaxis": {"title": {"text": "confidence of the best suspect [-]"}, "range": [0, 1]},
        "yaxis": {"title": {"text": "accuracy (top-1) [-]"}, "range": [0, 1.02]},
        "legend": {"orientation": "h", "y": -0.2}, "plot_bgcolor": "#fbfcfe"}}


def html_fragment(ctx: ReportContext, d: dict[str, Any]) -> str:
    """The section as an HTML fragment (model-supplied text escaped); plotly figures go
    to ``ctx.figures``."""
    parts = [f'<p class="note">{escape(_intro(d))}</p>',
             table(HEADERS, score_rows(d), "evaluation"),
             f'<p class="note">{escape(_groups_text(d))}</p>']
    sets = list(dict.fromkeys(s["set"] for s in d["scores"]))
    parts.append("<h3>Reliability diagrams</h3><p class=\"note\">Per confidence bin (width "
                 "0.1) the fraction of right answers among the single-fault and healthy "
                 "cases whose best confidence falls in it; bars on the dashed diagonal are "
                 "calibrated, bars under it over-confident (hover for the cases and the mean "
                 "confidence of a bin).</p>")
    for k, set_name in enumerate(sets):
        div = f"reliability{k}"
        ctx.figures[div] = _reliability_figure(d, set_name)
        parts.append(f'<div id="{div}" class="plot"></div>')
    parts.append("<h3>Confusion matrices</h3><p class=\"note\">Rows: the true fault (or "
                 "healthy); columns: the best suspect; counts of cases; off-diagonal counts "
                 "in red.</p>")
    for s in d["scores"]:
        parts.append(f"<h4>{escape(s['diagnoser'])} on {escape(s['set'])} "
                     f"({s['n_single']} cases)</h4>" + _confusion_html(s))
    return "".join(parts)


def _short(label: str, n: int = 18) -> str:
    return label if len(label) <= n else label[:n - 1] + "…"


def pdf_pages(ctx: ReportContext, d: dict[str, Any], pages: PdfPages) -> None:
    """The section's A4 pages, added to ``pages``."""
    rows = score_rows(d)
    for k, chunk in enumerate(chunks(rows, 20)):
        fig = new_page("Evaluation of the diagnosers" + (" (cont.)" if k else ""), ctx)
        y = note(fig, 0.9, _intro(d), width=175, colour=INK) - 0.01
        ax = fig.add_axes((0.04, 0.1, 0.92, y - 0.12))
        draw_table(ax, PDF_HEADERS, chunk, fontsize=7.5,
                   col_widths=[0.22, 0.07, 0.05, 0.05, 0.05, 0.05, 0.04, 0.09, 0.08, 0.05,
                               0.08, 0.07, 0.05])
        y = note(fig, 0.11, "Columns: ind. = indistinguishable answers; double top-2 with the "
             "number of double faults; sev. MAE = mean absolute severity error, lost fraction; "
             "max wrong = largest confidence of a wrong answer.", width=175)
        note(fig, y - 0.008, _groups_text(d), width=175)
        pages.savefig(fig)
    scores = d["scores"]
    for start in range(0, len(scores), SCORES_PER_PAGE):
        fig = new_page("Evaluation — reliability and confusion"
                       + (" (cont.)" if start else ""), ctx)
        for j, s in enumerate(scores[start:start + SCORES_PER_PAGE]):
            x0 = 0.06 + j * 0.32
            r = s["reliability"]
            ar = fig.add_axes((x0, 0.6, 0.25, 0.28))
            mid = 0.5 * (r["lower"] + r["upper"])
            ar.bar(mid, np.nan_to_num(r["accuracy"]), width=0.09, color="#1f5fa8", alpha=0.8,
                   label="accuracy")
            ar.plot([0, 1], [0, 1], "--", color="0.3", lw=0.8, label="perfect calibration")
            for x, n in zip(mid, r["count"], strict=True):
                if n:
                    ar.text(x, 0.02, str(int(n)), ha="center", fontsize=6, color="white")
            ar.set_xlim(0, 1)
            ar.set_ylim(0, 1.02)
            ar.set_xlabel("confidence [-]", fontsize=8)
            ar.set_ylabel("accuracy [-]", fontsize=8)
            ar.set_title(f"{s['diagnoser']} on {s['set']}\nECE {_fraction(s['ece'])}, "
                         f"T {s['temperature']:.3g}", fontsize=8.5, color=INK)
            ar.legend(fontsize=6, loc="upper left")
            style_axes(ar)
            ac = fig.add_axes((x0 + 0.05, 0.17, 0.2, 0.3))
            C = s["confusion"]
            ac.imshow(C, cmap="Blues", vmin=0, vmax=max(int(C.max()), 1))
            for (i, jj), n in np.ndenumerate(C):
                if n:
                    ac.text(jj, i, str(int(n)), ha="center", va="center", fontsize=6.5,
                            color="white" if n > 0.6 * C.max() else INK)
            ticks = range(len(s["labels"]))
            short = [_short(lb) for lb in s["labels"]]
            ac.set_xticks(ticks, short, rotation=60, ha="right", fontsize=5.5)
            ac.set_yticks(ticks, short, fontsize=5.5)
            ac.set_xlabel("predicted", fontsize=7.5, color=MUTED)
            ac.set_ylabel("true", fontsize=7.5, color=MUTED)
        fig.text(0.04, 0.015, "Top: accuracy per confidence bin with the number of cases in "
                 "each bar; the dashed diagonal is perfect calibration. Bottom: confusion "
                 "matrix, rows true, columns the best suspect, counts of cases.", fontsize=8,
                 color=MUTED)
        pages.savefig(fig)


SECTION = SectionSpec("evaluation", "Evaluation of the diagnosers", compute, html_fragment,
                      pdf_pages, requires="railrig.diagnosis.protocol", default=False,
                      order=75)
