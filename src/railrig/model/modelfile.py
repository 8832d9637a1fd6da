"""Reading, checking and writing ``railrig/1`` model files: the file API.

Every problem in a file is gathered and reported at once, each with the file, the line,
the path of the field (``elements[3].k``) and what was expected; then one
:class:`~railrig.errors.ModelError` is raised.  YAML is read with line numbers kept
(:mod:`railrig.model.yamlines`); JSON is accepted, being YAML.  The fields of the document and
their checks are in :mod:`railrig.model.schema`.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..errors import ModelError, Problem
from ..io.jsonable import to_plain
from . import DOF_NAMES, Bushing, Joint, Model
from . import sections as _sections
from .fieldcheck import FieldChecker
from .schema import COEFFICIENT_UNITS, FORMAT, IDENTITY_AXES, parse_document
from .yamlines import read_yaml_lines

__all__ = [
    "FORMAT",
    "MODEL_SUFFIXES",
    "load_file",
    "model_from_dict",
    "model_from_text",
    "model_to_dict",
    "dump_model",
    "save_model",
    "check_model",
    "parse_section",
]


def model_from_text(text: str, source: str = "<string>") -> Model:
    """A model from the text of a ``railrig/1`` YAML or JSON document."""
    located = read_yaml_lines(text, source)
    ck = FieldChecker(source, located.lines)
    for key, line in located.duplicates.items():
        ck.problems.append(Problem(key, "key given twice", source, line))
    model = parse_document(located.value, ck)
    if ck.problems:
        raise ModelError(by_line(ck.problems), source)
    assert model is not None
    return model


def by_line(problems: list[Problem]) -> list[Problem]:
    """Problems in the order of their lines in the file (stable; those without a line last)."""
    return sorted(problems, key=lambda p: (p.line is None, p.line or 0))


def model_from_dict(doc: Mapping[str, Any], source: str | None = None) -> Model:
    """A model from a ``railrig/1`` document already in Python (dicts and lists)."""
    ck = FieldChecker(source or str(doc.get("name", "<dict>")))
    model = parse_document(to_plain(doc), ck)
    if ck.problems:
        raise ModelError(ck.problems, ck.source)
    assert model is not None
    return model


MODEL_SUFFIXES = (".yaml", ".yml", ".json")
"""File name suffixes of model files."""


def load_file(path: str | os.PathLike) -> Model:
    """Read and check the model file at ``path`` (YAML or JSON).

    A file or a library name: :func:`railrig.load_model`.

    Raises
    ------
    ModelError
        Every problem found, each with file, line, field path and what was expected.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as err:
        raise ModelError(f"no such model file '{path}'", str(path)) from err
    except OSError as err:
        raise ModelError(f"cannot read '{path}': {err.strerror}", str(path)) from err
    except UnicodeDecodeError as err:
        raise ModelError(f"'{path}' is not a UTF-8 text file", str(path)) from err
    return model_from_text(text, str(path))


def parse_section(name: str, raw: Any, source: str | None = None) -> Any:
    """The object of extension section ``name`` (see :mod:`railrig.model.sections`) read from its
    plain form ``raw`` (what the section's ``to_dict()`` gives), checked as in a file.

    Raises
    ------
    ModelError
        Every problem of the section, each with its field path.
    """
    ck = FieldChecker(source)
    value = _sections.parser(name)(raw, ck)
    if ck.problems or value is None:
        raise ModelError(ck.problems or [Problem(name, "invalid section", source)], source)
    return value


def check_model(model: Model) -> None:
    """Check a model made or changed in Python, as a file would be checked."""
    model_from_dict(model_to_dict(model), model.source or model.name)


def _vec(v) -> list[float]:
    return [float(x) for x in v]


def model_to_dict(model: Model) -> dict[str, Any]:
    """The model as a plain ``railrig/1`` document."""
    doc: dict[str, Any] = {"format": FORMAT, "name": model.name}
    if model.metadata:
        doc["metadata"] = to_plain(dict(model.metadata))
    bodies = []
    for b in model.bodies:
        inertia = np.array(b.inertia)
        ent: dict[str, Any] = {"name": b.name, "mass": b.mass}
        if np.count_nonzero(inertia - np.diag(np.diag(inertia))) == 0:
            ent["inertia"] = _vec(np.diag(inertia))
        else:
            ent["inertia"] = [_vec(r) for r in b.inertia]
        ent["position"] = _vec(b.position)
        if b.dofs != DOF_NAMES:
            ent["dofs"] = list(b.dofs)
        bodies.append(ent)
    doc["bodies"] = bodies
    elements = []
    for e in model.elements:
        if isinstance(e, Bushing):
            ent = {"name": e.name, "type": "bushing", "body_i": e.body_i, "body_j": e.body_j,
                   "point": _vec(e.point)}
            if e.axes != IDENTITY_AXES:
                ent["axes"] = [_vec(a) for a in e.axes]
            for key in COEFFICIENT_UNITS:
                val = getattr(e, key)
                if any(val):
                    ent[key] = _vec(val)
        else:
            ent = {"name": e.name, "body_i": e.body_i, "point_i": _vec(e.point_i),
                   "body_j": e.body_j}
            if e.point_j != e.point_i:
                ent["point_j"] = _vec(e.point_j)
            ent["axis"] = _vec(e.axis)
            for key in COEFFICIENT_UNITS:
                val = getattr(e, key)
                if val:
                    ent[key] = float(val)
        elements.append(ent)
    doc["elements"] = elements
    if model.inputs:
        doc["inputs"] = []
        for i in model.inputs:
            ent = {"name": i.name, "type": i.type}
            if i.body is not None:
                ent["body"] = i.body
            if i.point is not None and i.type == "force":
                ent["point"] = _vec(i.point)
            ent["direction"] = _vec(i.direction)
            doc["inputs"].append(ent)
    if model.outputs:
        doc["outputs"] = []
        for o in model.outputs:
            ent = {"name": o.name, "type": o.type}
            for key in ("body", "element", "joint"):
                if getattr(o, key) is not None:
                    ent[key] = getattr(o, key)
            if o.point is not None:
                ent["point"] = _vec(o.point)
            if o.direction is not None:
                ent["direction"] = _vec(o.direction)
            if o.component is not None:
                ent["component"] = o.component
            if o.rotational:
                ent["rotational"] = True
            doc["outputs"].append(ent)
    if model.constraints:
        doc["constraints"] = []
        for c in model.constraints:
            if isinstance(c, Joint):
                ent = {"name": c.name, "type": "joint", "body_i": c.body_i, "body_j": c.body_j,
                       "point": _vec(c.point), "locked": list(c.locked)}
                if c.axes != IDENTITY_AXES:
                    ent["axes"] = [_vec(a) for a in c.axes]
            else:
                ent = {"name": c.name, "type": "link", "body_i": c.body_i,
                       "point_i": _vec(c.point_i), "body_j": c.body_j,
                       "point_j": _vec(c.point_j), "direction": _vec(c.direction)}
            doc["constraints"].append(ent)
    for key, value in model.extensions.items():
        to_doc = getattr(value, "to_dict", None)
        doc[key] = to_doc() if callable(to_doc) else to_plain(value)
    return doc


class _Dumper(yaml.SafeDumper):
    pass


def _repr_list(dumper: yaml.SafeDumper, data: list):
    flow = all(isinstance(x, int | float | str) for x in data) and len(data) <= 6
    nested = all(isinstance(x, list) and all(isinstance(y, int | float) for y in x)
                 for x in data) and data
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=bool(flow or nested))


def _repr_float(dumper: yaml.SafeDumper, data: float):
    text = repr(data)
    if "e" in text and "." not in text.split("e")[0]:
        mant, exp = text.split("e")
        text = f"{mant}.0e{exp}"
    return dumper.represent_scalar("tag:yaml.org,2002:float", text)


_Dumper.add_representer(list, _repr_list)
_Dumper.add_representer(float, _repr_float)


def dump_model(model: Model) -> str:
    """The model as ``railrig/1`` YAML text (reads back to an equal model)."""
    return yaml.dump(model_to_dict(model), Dumper=_Dumper, sort_keys=False, allow_unicode=True,
                     width=100)


def save_model(model: Model, path: str | os.PathLike) -> None:
    """Write the model to ``path`` atomically (temporary file, then rename)."""
    from ..io import atomic_write_text

    atomic_write_text(path, dump_model(model))
