"""The exceptions and warnings railrig raises.

::

    RailrigError
    ├── InputError(ValueError)        a bad argument or bad data: a 1-D signal where a matrix
    │                                 is needed, a recording without time, a value out of range
    ├── ModelError(ValueError)        problems in a model file or Model: all of them, at once
    ├── LabelError(KeyError)          unknown dof/input/output/parameter name
    ├── OutputPathError(OSError)      a result file cannot be written there (no such folder, ...)
    └── AnalysisError(RuntimeError)   an analysis that cannot be done on valid input: singular
                                      matrix, defective eigenproblem, no convergence

    RailrigWarning(UserWarning)       something is computed, but worth a second look

The command line exits 2 on InputError, ModelError and LabelError (the user can fix the
input) and 1 on AnalysisError.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

__all__ = [
    "RailrigError",
    "InputError",
    "ModelError",
    "LabelError",
    "AnalysisError",
    "OutputPathError",
    "RailrigWarning",
    "Problem",
    "check_labels",
]


class RailrigError(Exception):
    """Base class of every error railrig raises on purpose."""


class InputError(RailrigError, ValueError):
    """A bad argument or bad data given to a function (not a model: see :class:`ModelError`).

    Examples: a 1-D signal where a (time × channel) array is needed, a recording without a
    time axis, a negative frequency, an option outside its choices.  Like
    :class:`ModelError` it may gather several :class:`Problem` s (e.g. every bad channel of a
    recording file) and report them at once, one per line.
    """

    def __init__(self, message: str | Sequence[Problem], source: str | None = None):
        if isinstance(message, str):  # with a source: "source: message", as a Problem prints
            message = [Problem("", message, source)]
        self.problems: tuple[Problem, ...] = tuple(message)
        self.source = source
        super().__init__(_gathered(self.problems, f" in '{source}'" if source else ""))


@dataclass(frozen=True)
class Problem:
    """One problem found in a model: where it is and what was expected.

    Parameters
    ----------
    path : str
        Path of the field, e.g. ``"elements[3].k"``.
    message : str
        What is wrong and what was expected.
    source : str, optional
        File name (or model name) the field came from.
    line : int, optional
        1-based line number in ``source``.
    """

    path: str
    message: str
    source: str | None = None
    line: int | None = None

    def __str__(self) -> str:
        where = ""
        if self.source is not None:
            where = f"{self.source}:{self.line}: " if self.line else f"{self.source}: "
        path = f"{self.path}: " if self.path else ""
        return f"{where}{path}{self.message}"


class ModelError(RailrigError, ValueError):
    """A model file or :class:`~railrig.model.Model` has one or more problems.

    All problems found are gathered and reported at once, one per line.
    """

    def __init__(self, problems: Sequence[Problem] | str, source: str | None = None):
        if isinstance(problems, str):
            problems = [Problem("", problems, source)]
        self.problems: tuple[Problem, ...] = tuple(problems)
        self.source = source
        super().__init__(self._message())

    def _message(self) -> str:
        return _gathered(self.problems, f" in model '{self.source}'" if self.source else "")


def _gathered(problems: Sequence[Problem], where: str) -> str:
    """One problem as itself; several as a count line (``where``: e.g. " in model 'x'") and
    one indented line each."""
    if len(problems) == 1:
        return str(problems[0])
    lines = [f"{len(problems)} problems{where}:"]
    lines += [f"  {p}" for p in problems]
    return "\n".join(lines)


class LabelError(RailrigError, KeyError):
    """An unknown label (DOF, state, input, output, mode or parameter name)."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class OutputPathError(RailrigError, OSError):
    """A result file cannot be written to the path given (its folder does not exist, is not a
    folder, or is not writable).  Raised before anything is written."""

    def __str__(self) -> str:  # OSError would print its errno tuple
        return str(self.args[0]) if self.args else ""


class AnalysisError(RailrigError, RuntimeError):
    """An analysis could not be carried out (singular matrix, no convergence, ...)."""


class RailrigWarning(UserWarning):
    """A result was computed but deserves attention (e.g. repeated eigenvalues)."""


def check_labels(kind: str, requested: Iterable[str], valid: Sequence[str]) -> list[int]:
    """Return the positions of ``requested`` labels in ``valid``.

    Raises
    ------
    LabelError
        Naming every unknown label and listing the valid ones.
    """
    index = {name: i for i, name in enumerate(valid)}
    requested = list(requested)
    unknown = [r for r in requested if r not in index]
    if unknown:
        shown = ", ".join(f"'{v}'" for v in valid[:60])
        more = f", ... ({len(valid)} in all)" if len(valid) > 60 else ""
        names = ", ".join(f"'{u}'" for u in unknown)
        raise LabelError(f"unknown {kind} {names}; expected one of {shown}{more}")
    return [index[r] for r in requested]
