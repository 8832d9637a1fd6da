"""The report's evaluation section (a diagnosis evaluation of
:func:`railrig.diagnosis.protocol.run_protocol`, given as the result or as the JSON that
``railrig evaluate -o FILE.json`` writes), the result's JSON round trip, and the static list of
report sections whatever the import order."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

import railrig
from gallery import corner_feature_set
from railrig import diagnosis as D
from railrig.cli import main
from railrig.diagnosis.protocol import ProtocolResult, run_protocol
from railrig.errors import InputError
from railrig.io.jsonable import to_json
from railrig.report import build_report, registered_sections
from railrig.report.sections.evaluation import HEADERS, score_rows

DAMPERS = [f"elements.secondary_{s}.c[2]" for s in ("1L", "1R", "2L", "2R")]
SRC = Path(__file__).resolve().parents[1] / "src"


@pytest.fixture(scope="module")
def coach():
    return railrig.load_model("coach-on-stand")


@pytest.fixture(scope="module")
def families(coach):
    fs = corner_feature_set(coach)
    train = D.build_dataset(coach, candidates=DAMPERS, n_conditions=6, severities=(0.3, 0.8),
                            healthy=2, seed=21, feature_set=fs, tolerance=0.03,
                            damper_drift=(-0.05, 0.05), gain_error=0.01)
    held = D.build_dataset(coach, candidates=DAMPERS, n_conditions=3, severities=(0.5,),
                           per_severity=False, healthy=1, seed=977, feature_set=fs,
                           tolerance=0.04, damper_drift=(-0.08, 0.08), gain_error=0.015,
                           pairs=[(DAMPERS[0], DAMPERS[3])])
    return train, held


@pytest.fixture(scope="module")
def result(coach, families):
    train, held = families
    trainers = {"neural": lambda t: D.NeuralDiagnoser(seed=0, n_members=1).fit(t),
                "fuzzy": lambda t: D.FuzzyDiagnoser(inference="pattern").fit(t, coach)}
    return run_protocol(train, {"held": held}, coach, trainers=trainers, seed=0,
                        unknown_below=0.3)


@pytest.fixture(scope="module")
def report(coach, result):
    return build_report(coach, analyses=[], evaluation=result)


def _same(a, b) -> bool:
    return (np.isnan(a) and np.isnan(b)) if isinstance(a, float) and np.isnan(a) else a == b


def test_result_round_trips_through_json(result):
    back = ProtocolResult.from_dict(json.loads(to_json(result.to_dict())))
    assert to_json(back.to_dict()) == to_json(result.to_dict())
    for s, t in zip(result.scores, back.scores, strict=True):
        for field in ("name", "set_name", "n_single", "top1", "top3", "top1_distinguishable",
                      "indistinguishable", "n_double", "double_top2", "severity_mae", "ece",
                      "max_wrong_confidence", "unknown", "temperature"):
            assert _same(getattr(s, field), getattr(t, field)), field
        assert (s.confusion.values == t.confusion.values).all()
        assert list(s.confusion["true"].values) == list(t.confusion["true"].values)
        np.testing.assert_array_equal(s.reliability["accuracy"].values,
                                      t.reliability["accuracy"].values)  # NaN where empty
    assert back.n_train == result.n_train and back.undetectable == result.undetectable


def test_from_dict_names_the_missing_or_mistyped_field(result):
    doc = json.loads(to_json(result.to_dict()))
    del doc["scores"][1]["confusion"]["counts"]
    with pytest.raises(InputError, match=r"ev\.json: scores\[1\]\.confusion\.counts: missing"):
        ProtocolResult.from_dict(doc, source="ev.json")
    doc = json.loads(to_json(result.to_dict()))
    doc["scores"][0]["top1"] = "high"
    with pytest.raises(InputError, match=r"scores\[0\]\.top1: expected float, got str"):
        ProtocolResult.from_dict(doc)


class _Tables(HTMLParser):
    """The cell texts of every table of an HTML fragment, by table class."""

    def __init__(self):
        super().__init__()
        self.tables: list[tuple[str, list[list[str]]]] = []
        self.cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        if tag == "table":
            self.tables.append((dict(attrs).get("class", ""), []))
        elif tag == "tr":
            self.tables[-1][1].append([])
        elif tag in ("td", "th"):
            self.cell = []

    def handle_endtag(self, tag):
        if tag in ("td", "th"):
            self.tables[-1][1][-1].append("".join(self.cell))
            self.cell = None

    def handle_data(self, data):
        if self.cell is not None:
            self.cell.append(data)


def test_section_shows_the_protocol_numbers(result, report):
    d = report.section("evaluation").data
    assert [s.name for s in report.sections] == ["summary", "model", "evaluation"]
    assert len(d["scores"]) == len(result.scores) == 2
    for row, s in zip(d["scores"], result.scores, strict=True):
        # the protocol's own numbers, nothing recomputed
        assert (row["set"], row["diagnoser"], row["top1"], row["ece"]) == (
            s.set_name, s.name, s.top1, s.ece)
        C = row["confusion"]
        # independent routes to the same numbers from the matrix and the reliability table:
        # every single-fault/healthy case is one count, top-1 is the diagonal's share
        # (integers over a small count: equal to rounding, 1e-12), and the ECE is Naeini et
        # al.'s sum over bins, sum_b (n_b/N)|acc_b - conf_b| (AAAI 2015, eq. 1; 10 terms of
        # rounding, 1e-12)
        assert int(C.sum()) == s.n_single == 15
        assert np.trace(C) / C.sum() == pytest.approx(s.top1, abs=1e-12)
        r = row["reliability"]
        assert int(r["count"].sum()) == s.n_single
        full = r["count"] > 0
        ece = np.sum(r["count"][full] / s.n_single
                     * np.abs(r["accuracy"][full] - r["confidence"][full]))
        assert ece == pytest.approx(s.ece, abs=1e-12)
    html = report.to_html()
    start = html.index('<section id="evaluation"')
    fragment = html[start:html.index("</section>", start)]
    parser = _Tables()
    parser.feed(fragment)
    by_class: dict[str, list] = {}
    for cls, rows in parser.tables:
        by_class.setdefault(cls, []).append(rows)
    (scores_table,) = by_class["evaluation"]
    assert scores_table[0] == HEADERS
    assert scores_table[1:] == score_rows(d)
    assert scores_table[1][3] == f"{result.scores[0].top1:.3f}"
    for rows, row in zip(by_class["confusion"], d["scores"], strict=True):
        assert rows[0][1:] == row["labels"]
        assert [[int(c) for c in r[1:]] for r in rows[1:]] == row["confusion"].tolist()
    fig = report.context.figures["reliability0"]
    bars = [t for t in fig["data"] if t["type"] == "bar"]
    assert len(bars) == 2
    for bar, row in zip(bars, d["scores"], strict=True):
        acc = row["reliability"]["accuracy"]
        assert bar["y"] == [float(a) if np.isfinite(a) else None for a in acc]


def test_section_from_the_json_file_equals_the_result(coach, result, report, tmp_path):
    path = tmp_path / "ev.json"
    path.write_text(to_json(result.to_dict()))
    again = build_report(coach, analyses=["evaluation"], evaluation=str(path))
    assert score_rows(again.section("evaluation").data) == score_rows(
        report.section("evaluation").data)
    assert again.section("evaluation").data["source"] == str(path)


@pytest.mark.skipif(shutil.which("pdftotext") is None, reason="needs poppler's pdftotext")
def test_pdf_pages_show_the_table(report, result, tmp_path):
    pdf = report.write_pdf(tmp_path / "ev.pdf")
    text = subprocess.run(["pdftotext", "-layout", str(pdf), "-"], capture_output=True,
                          text=True, check=True).stdout
    assert "Evaluation of the diagnosers" in text
    assert "Evaluation — reliability and confusion" in text
    for row in score_rows(report.section("evaluation").data):
        assert " ".join(row[:6]) in " ".join(text.split())
    assert f"ECE {result.scores[0].ece:.3f}" in text


def test_cli_evaluate_writes_json_and_report_shows_it(families, tmp_path, capsys):
    train, held = families
    a, b = tmp_path / "train.nc", tmp_path / "held.nc"
    D.save_dataset(train, a)
    D.save_dataset(held, b)
    ev = tmp_path / "ev.json"
    # -o FILE.json writes the JSON (no --format needed)
    assert main(["evaluate", str(a), "--test", str(b), "--diagnoser", "fuzzy",
                 "-o", str(ev)]) == 0
    doc = json.loads(ev.read_text())
    assert doc["scores"][0]["set_name"] == "held"
    capsys.readouterr()
    out = tmp_path / "r.html"
    assert main(["report", "coach-on-stand", "--analyses", "modes", "--evaluation", str(ev),
                 "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert 'id="evaluation"' in out.read_text()
    top1 = f"{doc['scores'][0]['top1']:.3f}"
    assert f"  held  fuzzy  {doc['scores'][0]['n_single']}  {top1}" in printed
    # bad input: no file, not JSON, JSON of something else, the section without a file
    (tmp_path / "table.txt").write_text("trained on 60 cases\n")
    (tmp_path / "other.json").write_text('{"scores": [{"name": "x"}]}')
    for extra, message in ((["--evaluation", str(tmp_path / "none.json")], "no such file"),
                           (["--evaluation", str(tmp_path / "table.txt")],
                            "line 1 column 1: not JSON"),
                           (["--evaluation", str(tmp_path / "other.json")],
                            "scores[0].reliability: missing"),
                           (["--analyses", "evaluation"], "needs an evaluation")):
        assert main(["report", "coach-on-stand", "-o", str(out), *extra]) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err


ORDERS = ("import railrig.report.sections.evaluation",
          "import railrig.report.sections.twist, railrig.report.html",
          "import railrig.report.builder",
          "from railrig.report.sections import diagnosis, summary")


@pytest.mark.parametrize("first", ORDERS)
def test_every_section_is_listed_whatever_was_imported_first(first):
    expected = list(registered_sections())
    code = (f"{first}\nfrom railrig.report import registered_sections\n"
            "print(','.join(registered_sections()))")
    got = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={"PYTHONPATH": str(SRC), "PATH": "/usr/bin:/bin"}
                         ).stdout.strip().split(",")
    assert got == expected
    assert expected == ["summary", "model", "modes", "frf", "controllability", "stochastic",
                        "comfort", "twist", "rotation", "replication", "identification",
                        "diagnosis", "evaluation"]
