"""The error tree: bad arguments and data are InputError, models ModelError, analyses that
cannot be done AnalysisError; the command line gives one exit status per kind."""

from __future__ import annotations

import numpy as np
import pytest

import railrig
from railrig.cli import main
from railrig.errors import AnalysisError, InputError, LabelError, ModelError, RailrigError


def test_the_tree():
    assert issubclass(InputError, RailrigError) and issubclass(InputError, ValueError)
    assert issubclass(ModelError, RailrigError) and issubclass(ModelError, ValueError)
    assert not issubclass(InputError, ModelError) and not issubclass(ModelError, InputError)
    assert issubclass(LabelError, KeyError) and issubclass(AnalysisError, RuntimeError)
    err = InputError("bad", source="x.csv")
    assert str(err) == "x.csv: bad" and err.source == "x.csv"  # as ModelError prints a source
    assert str(InputError("bad")) == "bad"


def test_input_errors_gather_problems_like_model_errors():
    from railrig.errors import Problem

    problems = [Problem("a", "is NaN at sample 3", "run.csv", 4), Problem("b", "no unit")]
    err = InputError(problems, source="run.csv")
    assert err.problems == tuple(problems)
    assert str(err) == "2 problems in 'run.csv':\n  run.csv:4: a: is NaN at sample 3\n  b: no unit"
    assert str(InputError(problems[:1])) == "run.csv:4: a: is NaN at sample 3"
    # the model error's wording is unchanged by the shared formatter
    assert str(ModelError(problems, source="m.yaml")).startswith("2 problems in model 'm.yaml':")


def test_bad_arguments_are_input_errors():
    from railrig.equations.statespace import StateSpace
    from railrig.vehicle.comfort import sperling

    with pytest.raises(InputError, match="1-D"):
        sperling(np.zeros((4, 4)), 100.0, "vertical")
    with pytest.raises(InputError, match="has shape"):
        StateSpace(np.zeros((2, 2)), np.zeros((3, 1)), np.zeros((1, 2)), np.zeros((1, 1)),
                   ("a", "b"), ("u",), ("y",))
    with pytest.raises(InputError, match="running speed must be a finite number > 0"):
        railrig.assemble(railrig.load_model("wheelset-on-track"), speed=0.0)
    with pytest.raises(ModelError, match="must be > 0 kg"):  # a model problem stays one
        railrig.load_model("wheelset").with_parameter("bodies.wheelset.mass", -1.0)


@pytest.mark.parametrize("argv", [
    ["matrices", "coach-on-track", "--speed", "0"],
    ["modal", "coach-on-track", "--speed", "-1"],
    ["stability", "coach-on-track", "--speed", "0:10:3"],
    ["frf", "wheelset", "--frequency", "5:1:10"],
    ["modal", "wheelset", "--set", "bodies.wheelset.mass=-1"],
    ["modal", "wheelset", "--set", "bodies.nobody.mass=1"],
])
def test_cli_bad_input_exits_2_without_traceback(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("railrig") and "Traceback" not in err
