"""The checker every field of a model document is read through.

:class:`FieldChecker` records each problem with the field path (``elements[3].k``), the line of
that field (or of its nearest parent that has one) and the name of the list item it is in, and
offers typed getters (mapping, keys, non-empty string, finite number with a sign rule and unit,
3-vector, unit direction, three rows, a list of DOF names) that record a problem and return None
when a value is not what was expected.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from typing import Any

from ..errors import Problem

__all__ = ["FieldChecker", "describe", "join_path"]

_SINGULAR = {"bodies": "body", "elements": "element", "inputs": "input", "outputs": "output",
             "constraints": "constraint"}


class FieldChecker:
    """Gathers the problems of one document, each with its field path, line and item name.

    The item parsers of :mod:`railrig.model.schema` and the parsers of the extension sections
    (:mod:`railrig.model.sections`) receive one and read every field through its typed getters,
    which record a problem and return None when the value is not what was expected, so that
    all the problems of a file are reported at once.

    Parameters
    ----------
    source : str or None
        File (or model) name for the messages.
    lines : Mapping[str, int], optional
        1-based line of each field path (:class:`railrig.model.yamlines.LocatedDocument`).
    """

    def __init__(self, source: str | None, lines: Mapping[str, int] | None = None):
        self.source = source
        self.lines = dict(lines or {})
        self.problems: list[Problem] = []
        #: ``{"elements[2]": "s3", …}``: the name of every list item that has one, so that a
        #: problem inside an item also names it (set by :func:`railrig.model.schema.parse_document`)
        self.item_names: dict[str, str] = {}

    def problem(self, path: str, message: str) -> None:
        """Record a problem at ``path``, with the line of that field (or its nearest parent)
        and the name of the list item it is in."""
        item = re.match(r"^[a-z_]+\[\d+\]", path)
        if item and item.group(0) in self.item_names and path != item.group(0) + ".name":
            kind = _SINGULAR.get(item.group(0).split("[")[0], "item")
            message = f"{message} (in {kind} '{self.item_names[item.group(0)]}')"
        probe = path
        line = self.lines.get(probe)
        while line is None and probe:
            parent = re.sub(r"(\.[^.\[\]]+|\[\d+\])$", "", probe)
            if parent == probe:  # a top-level key without a recorded line: stop climbing
                break
            probe = parent
            line = self.lines.get(probe)
        self.problems.append(Problem(path, message, self.source, line))

    # -- typed getters; each returns None on a problem (already recorded) ---------
    def mapping(self, value: Any, path: str) -> dict | None:
        if not isinstance(value, dict):
            self.problem(path, f"expected a mapping (key: value), got {describe(value)}")
            return None
        return value

    def keys(self, value: dict, path: str, allowed: tuple[str, ...], required: tuple[str, ...]):
        for key in value:
            if key not in allowed:
                self.problem(join_path(path, key), f"unknown key '{key}'; expected one of "
                             + ", ".join(allowed))
        for key in required:
            if key not in value:
                self.problem(path, f"missing required key '{key}'")

    def string(self, value: Any, path: str) -> str | None:
        if not isinstance(value, str) or not value:
            self.problem(path, f"expected a non-empty string, got {describe(value)}")
            return None
        return value

    def number(self, value: Any, path: str, *, positive=False, nonneg=False,
               unit="") -> float | None:
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.problem(path, f"expected a number{_unit(unit)}, got {describe(value)}")
            return None
        v = float(value)
        if not math.isfinite(v):
            self.problem(path, f"expected a finite number{_unit(unit)}, got {value}")
            return None
        if positive and v <= 0:
            self.problem(path, f"must be > 0{_unit(unit)} (got {_fmt(v)})")
            return None
        if nonneg and v < 0:
            self.problem(path, f"must be >= 0{_unit(unit)} (got {_fmt(v)})")
            return None
        return v

    def vector(self, value: Any, path: str, *, unit="", unit_length=False) -> tuple | None:
        if not isinstance(value, list) or len(value) != 3:
            self.problem(path, f"expected a list of 3 numbers{_unit(unit)}, got {describe(value)}")
            return None
        out = []
        for i, v in enumerate(value):
            x = self.number(v, f"{path}[{i}]", unit=unit)
            if x is None:
                return None
            out.append(x)
        if unit_length:
            n = math.sqrt(sum(x * x for x in out))
            if n == 0:
                self.problem(path, "zero-length direction; expected a non-zero vector")
                return None
            out = [x / n for x in out]
        return tuple(out)

    def vector_or_scalar3(self, value: Any, path: str, *, unit="") -> tuple | None:
        if isinstance(value, int | float) and not isinstance(value, bool):
            v = self.number(value, path, nonneg=True, unit=unit)
            return None if v is None else (v, v, v)
        vec = self.vector(value, path, unit=unit)
        if vec is None:
            return None
        bad = False
        for i, v in enumerate(vec):
            if v < 0:
                self.problem(f"{path}[{i}]", f"must be >= 0{_unit(unit)} (got {_fmt(v)})")
                bad = True
        return None if bad else vec

    def optional(self, d: dict, key: str, path: str, getter, **kwargs) -> Any:
        """``getter(d[key], "path.key", **kwargs)`` if ``key`` is in ``d``, else None (no
        problem recorded: required keys are checked by :meth:`keys`)."""
        return getter(d[key], f"{path}.{key}", **kwargs) if key in d else None

    def rows(self, value: Any, path: str, **kwargs) -> list[tuple] | None:
        """Three rows, each read by :meth:`vector` with ``kwargs`` (None at the first bad row;
        ``value`` must already be a list of 3)."""
        rows = []
        for i, r in enumerate(value):
            v = self.vector(r, f"{path}[{i}]", **kwargs)
            if v is None:
                return None
            rows.append(v)
        return rows

    def dof_list(self, value: Any, path: str, choices: tuple[str, ...], what: str, *,
               allow_empty: bool = False) -> list | None:
        """A list of distinct DOF names from ``choices`` (``what`` names them in messages)."""
        if (not isinstance(value, list) or not (value or allow_empty)
                or not all(isinstance(x, str) for x in value)):
            size = "" if allow_empty else "non-empty "
            self.problem(path, f"expected a {size}list of {what} from {', '.join(choices)}, "
                         f"got {describe(value)}")
            return None
        bad = [x for x in value if x not in choices]
        if bad:
            self.problem(path, f"unknown DOF {', '.join(map(repr, bad))}; expected a subset of "
                         f"{', '.join(choices)}")
            return None
        if len(set(value)) != len(value):
            self.problem(path, "a DOF is listed twice")
            return None
        return value



def join_path(path: str, key: Any) -> str:
    """``path.key`` (``key`` alone at the top level)."""
    return f"{path}.{key}" if path else str(key)


def describe(value: Any) -> str:
    """What a value is, for messages: "number 3", "string 'x'", "a list of 2", ..."""
    if value is None:
        return "nothing"
    if isinstance(value, bool):
        return f"boolean {value}"
    if isinstance(value, int | float):
        return f"number {value}"
    if isinstance(value, str):
        return f"string '{value}'"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a mapping"
    return type(value).__name__


def _unit(unit: str) -> str:
    return f" {unit}" if unit else ""


def _fmt(v: float) -> str:
    return f"{v:g}"
