"""YAML (and JSON) read with the line of every field kept, for messages that point into the file.

:func:`read_yaml_lines` composes the document with PyYAML's safe loader and walks the node tree
itself, so that every field path (``elements[3].k``) gets the 1-based line it stands on and a
key given twice is recorded rather than silently overwritten.  Scalars are typed by YAML 1.1's
core rules as far as a model file needs them: quoted text is a string; ``null``/``~``/empty,
``true/yes/on``, ``false/no/off``, integers, decimal floats (``1e5`` included, which PyYAML's
own resolver reads as a string) and ``.inf``/``-.inf``/``.nan``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import yaml

from ..errors import ModelError, Problem

__all__ = ["LocatedDocument", "read_yaml_lines"]

_FLOAT_RE = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")
_INT_RE = re.compile(r"^[-+]?\d+$")


@dataclass(frozen=True)
class LocatedDocument:
    """A YAML document as Python values, with where each field stands in the text.

    Attributes
    ----------
    value : Any
        The document (dicts, lists, str, int, float, bool, None).
    lines : Mapping[str, int]
        1-based line of every field path (``""`` the document, ``"bodies[0].mass"`` ...).
    duplicates : Mapping[str, int]
        Field paths whose key is given more than once in its mapping, with the line of the
        first repeat (the value kept is the last one, as YAML loaders do).
    """

    value: Any
    lines: Mapping[str, int]
    duplicates: Mapping[str, int]


def read_yaml_lines(text: str, source: str) -> LocatedDocument:
    """Read a YAML or JSON document keeping the line of every field.

    Parameters
    ----------
    text : str
        The document.
    source : str
        File name for the messages.

    Raises
    ------
    ModelError
        If the text is not valid YAML/JSON (with the line of the problem) or is empty.
    """
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        what = getattr(err, "problem", None) or str(err)
        problem = Problem("", f"not valid YAML/JSON: {what}", source, line)
        raise ModelError([problem], source) from err
    if node is None:
        raise ModelError([Problem("", "the file is empty; expected a railrig/1 model", source, 1)],
                         source)
    lines: dict[str, int] = {}
    duplicates: dict[str, int] = {}
    value = _walk(node, "", lines, duplicates)
    return LocatedDocument(value, MappingProxyType(lines), MappingProxyType(duplicates))


def _walk(node: yaml.Node, path: str, lines: dict[str, int], duplicates: dict[str, int]) -> Any:
    lines[path] = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        out: dict[Any, Any] = {}
        for knode, vnode in node.value:
            key = _scalar(knode)
            sub = f"{path}.{key}" if path else str(key)
            if key in out:
                duplicates.setdefault(sub, knode.start_mark.line + 1)
            out[key] = _walk(vnode, sub, lines, duplicates)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_walk(v, f"{path}[{i}]", lines, duplicates) for i, v in enumerate(node.value)]
    return _scalar(node)


def _scalar(node: yaml.Node) -> Any:
    value = node.value
    if not isinstance(node, yaml.ScalarNode):
        return value
    if node.style is not None and node.style != "":  # quoted: a string
        return value
    low = value.lower()
    if low in ("null", "~", ""):
        return None
    if low in ("true", "yes", "on"):
        return True
    if low in ("false", "no", "off"):
        return False
    if _INT_RE.match(value):
        return int(value)
    if _FLOAT_RE.match(value):
        return float(value)
    if low in (".inf", "+.inf"):
        return math.inf
    if low == "-.inf":
        return -math.inf
    if low == ".nan":
        return math.nan
    return value
