"""``railrig train`` by default builds calibrated diagnosers, as ``railrig evaluate`` does:
cross-fitting by operating condition (5 folds, fewer when the training part has fewer
conditions) and the pattern inference of the fuzzy diagnoser."""

from __future__ import annotations

import json

import pytest

from railrig import diagnosis as D
from railrig.cli import main

LEAKS = ["elements.secondary_1L.c[2]", "elements.secondary_2R.c[2]"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("train-defaults") / "d.nc"
    code = main(["dataset", "coach-on-stand", "--candidates", *LEAKS, "--conditions", "4",
                 "--healthy", "4", "--seed", "5", "-o", str(out), "--no-progress",
                 "--exclude-channel", "axlebox"])
    assert code == 0
    return out


def _saved(path):
    doc = json.loads(path.read_text())
    doc.pop("railrig", None)
    return doc


def test_train_calibrates_by_default_like_the_explicit_options(dataset, tmp_path, capsys):
    base = ["train", str(dataset), "--diagnoser", "fuzzy", "--split", "1,0,0", "--repeats", "0"]
    assert main(base + ["-o", str(tmp_path / "default.json")]) == 0
    text = capsys.readouterr().out
    # 4 operating conditions in the training part: 4 folds (the default 5 is capped)
    assert "calibrated by cross-fitting, 4 folds by operating condition" in text
    # and what the model says the features can tell apart, as 'evaluate' prints it
    fuzzy_line = [line for line in text.splitlines() if line.startswith(
        ("the model says", "groups the model says"))]
    assert len(fuzzy_line) == 1
    assert main(base + ["--folds", "4", "--fuzzy-inference", "pattern",
                        "-o", str(tmp_path / "explicit.json")]) == 0
    capsys.readouterr()
    default, explicit = _saved(tmp_path / "default.json"), _saved(tmp_path / "explicit.json")
    # the same trainer, folds and seed: the saved diagnosers are identical, field by field
    assert default == explicit
    assert default["inference"] == "pattern" and default["novelty"] is not None
    fuzzy = D.load_diagnoser(tmp_path / "default.json")
    assert fuzzy.temperature != 1.0     # fitted on the out-of-fold predictions


def test_train_folds_zero_is_uncalibrated_and_says_so(dataset, tmp_path, capsys):
    assert main(["train", str(dataset), "--diagnoser", "fuzzy", "--split", "1,0,0",
                 "--repeats", "0", "--folds", "0", "-o", str(tmp_path / "u.json")]) == 0
    text = capsys.readouterr().out
    assert "not calibrated" in text and "the confidences are not probabilities" in text
    doc = _saved(tmp_path / "u.json")
    assert doc["temperature"] == 1.0 and doc["novelty"] is None


def test_train_rejects_more_folds_than_conditions(dataset, capsys):
    code = main(["train", str(dataset), "--diagnoser", "fuzzy", "--split", "1,0,0",
                 "--folds", "9"])
    err = capsys.readouterr().err
    assert code == 2 and "4 operating condition(s)" in err and "Traceback" not in err


def test_train_on_a_set_too_small_to_cross_fit_trains_uncalibrated_and_says_why(
        tmp_path, capsys):
    out = tmp_path / "small.nc"
    # 4 conditions x 2 healthy: each fold's training part has 6 healthy cases, fewer than
    # the fuzzy diagnoser needs (8), while the whole part has 8
    assert main(["dataset", "coach-on-stand", "--candidates", LEAKS[0], "--conditions", "4",
                 "--healthy", "2", "--seed", "3", "-o", str(out), "--no-progress",
                 "--exclude-channel", "axlebox"]) == 0
    capsys.readouterr()
    assert main(["train", str(out), "--diagnoser", "fuzzy", "--split", "1,0,0",
                 "--repeats", "0", "-o", str(tmp_path / "s.json")]) == 0
    text = capsys.readouterr().out
    assert "not calibrated (" in text and "healthy training cases" in text
    assert _saved(tmp_path / "s.json")["temperature"] == 1.0
    # asked for explicitly, the same cross-fitting is an error (exit 2), not a fallback
    assert main(["train", str(out), "--diagnoser", "fuzzy", "--split", "1,0,0",
                 "--folds", "4"]) == 2
    assert "healthy training cases" in capsys.readouterr().err
