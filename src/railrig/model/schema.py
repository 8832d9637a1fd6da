"""The ``railrig/1`` model document: its fields, their parsing and the cross-references.

Top-level keys: ``format`` (``railrig/1``), ``name``, ``bodies``, ``elements``, ``inputs``,
``outputs``, ``constraints``, ``metadata`` (free-form: description, sources) and the
extension sections of :mod:`railrig.model.sections` (``actuators``, ``wheelsets``, ``test``),
each parsed by its owning module.  Each item is read through a
:class:`~railrig.model.fieldcheck.FieldChecker`, which gathers every problem with its field path
and line; then the names given are checked against each other (:func:`check_references`) and
the physical rules of :mod:`railrig.model.validation` are applied to the objects built.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Any

import numpy as np

from . import (
    DOF_NAMES,
    Body,
    Bushing,
    Element,
    Input,
    Joint,
    Link,
    Model,
    Output,
)
from . import sections as _sections
from .fieldcheck import FieldChecker, describe
from .validation import axes_problem, axis_problem, inertia_problem, model_problems

__all__ = [
    "FORMAT",
    "RESERVED",
    "IDENTITY_AXES",
    "COEFFICIENT_UNITS",
    "INPUT_TYPES",
    "OUTPUT_TYPES",
    "parse_document",
    "check_references",
]

FORMAT = "railrig/1"
"""The format tag of a model file."""
RESERVED = "ground"
"""The name of the fixed reference, which no body may take."""
IDENTITY_AXES = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
"""Default axes of bushings and joints (the global ones), rows are unit vectors."""
COEFFICIENT_UNITS = {"k": "N/m", "kr": "N m/rad", "c": "N s/m", "cr": "N m s/rad"}
"""The stiffness and damping fields of elements and bushings, with their SI units."""

_TOP = ("format", "name", "bodies", "elements", "inputs", "outputs", "constraints", "metadata")
_BODY = ("name", "mass", "inertia", "position", "dofs")
_ELEMENT = ("name", "type", "body_i", "point_i", "body_j", "point_j", "axis", "k", "kr", "c", "cr")
_BUSHING = ("name", "type", "body_i", "body_j", "point", "axes", "k", "kr", "c", "cr")
_INPUT = ("name", "type", "body", "point", "direction")
_JOINT = ("name", "type", "body_i", "body_j", "point", "locked", "axes")
_LINK = ("name", "type", "body_i", "point_i", "body_j", "point_j", "direction")
INPUT_TYPES = ("force", "moment", "displacement")
POINT_OUTPUTS = ("displacement", "velocity", "acceleration")
ELEMENT_OUTPUTS = ("deflection", "deflection_rate", "force")
OUTPUT_TYPES = POINT_OUTPUTS + ELEMENT_OUTPUTS + ("reaction",)


def parse_document(doc: Any, ck: FieldChecker) -> Model | None:
    """Read a ``railrig/1`` document (plain Python values) into a :class:`~railrig.model.Model`.

    Every field is read through ``ck``, which gathers the problems; the item parsers, the
    extension sections' parsers (:mod:`railrig.model.sections`), the cross-references and then
    the physical rules of :mod:`railrig.model.validation` are applied in turn.

    Returns
    -------
    Model or None
        None when ``ck`` has recorded any problem.
    """
    doc = ck.mapping(doc, "")
    if doc is None:
        return None
    allowed = _TOP + _sections.names()
    ck.keys(doc, "", allowed, ("format", "bodies"))
    for key in ("bodies", "elements", "inputs", "outputs", "constraints"):
        if isinstance(doc.get(key), list):
            ck.item_names.update({f"{key}[{i}]": it["name"] for i, it in enumerate(doc[key])
                                  if isinstance(it, dict) and isinstance(it.get("name"), str)})
    fmt = doc.get("format")
    if "format" in doc and fmt != FORMAT:
        ck.problem("format", f"unsupported format {fmt!r}; expected '{FORMAT}'")
    name = doc.get("name", ck.source or "model")
    if "name" in doc:
        name = ck.string(doc["name"], "name") or "model"

    bodies = _parse_list(doc, "bodies", ck, _parse_body)
    elements = _parse_list(doc, "elements", ck, _parse_element)
    inputs = _parse_list(doc, "inputs", ck, _parse_input)
    outputs = _parse_list(doc, "outputs", ck, _parse_output)
    constraints = _parse_list(doc, "constraints", ck, _parse_constraint)
    metadata = doc.get("metadata", {})
    if "metadata" in doc and not isinstance(metadata, dict):
        ck.problem("metadata", f"expected a mapping, got {describe(metadata)}")
        metadata = {}

    extensions: dict[str, Any] = {}
    for key in _sections.names():
        if key in doc:
            extensions[key] = _sections.parser(key)(doc[key], ck)

    if bodies is not None and not bodies and "bodies" in doc:
        ck.problem("bodies", "expected at least one body")
    if bodies is None:
        return None
    model = Model(
        name=name,
        bodies=tuple(b for b in bodies if b is not None),
        elements=tuple(e for e in (elements or []) if e is not None),
        inputs=tuple(i for i in (inputs or []) if i is not None),
        outputs=tuple(o for o in (outputs or []) if o is not None),
        constraints=tuple(c for c in (constraints or []) if c is not None),
        metadata=MappingProxyType(dict(metadata)),
        extensions=MappingProxyType(extensions),
        source=ck.source,
    )
    check_references(model, ck, _raw_names(doc))
    if not ck.problems:  # the semantic rules of railrig.model.validation, on the objects built
        for p in model_problems(model, by_index=True):
            ck.problem(p.path, p.message)
    return None if ck.problems else model


def _raw_names(doc: dict) -> dict[str, list[str]]:
    """Names given in the file, also of items that failed their own checks (so that a body
    with a bad mass does not also show up as 'unknown body' wherever it is named)."""
    out: dict[str, list[str]] = {}
    for key in ("bodies", "elements", "inputs", "constraints"):
        items = doc.get(key)
        out[key] = [it["name"] for it in items if isinstance(it, dict)
                    and isinstance(it.get("name"), str)] if isinstance(items, list) else []
    sides = []
    for i, it in enumerate(doc.get("elements") or [] if isinstance(doc.get("elements"), list)
                           else []):
        if isinstance(it, dict):
            sides.append((i, it.get("name", f"#{i}"), it.get("body_i"), it.get("body_j")))
    out["element_sides"] = sides
    out["indexed"] = {key: [(i, it["name"]) for i, it in enumerate(doc.get(key))
                            if isinstance(it, dict) and isinstance(it.get("name"), str)]
                      if isinstance(doc.get(key), list) else []
                      for key in ("bodies", "elements", "inputs", "outputs", "constraints")}
    out["displacement_inputs"] = [it["name"] for it in (doc.get("inputs") or [])
                                  if isinstance(it, dict) and it.get("type") == "displacement"
                                  and isinstance(it.get("name"), str)] if isinstance(
        doc.get("inputs"), list) else []
    return out


def _parse_list(doc: dict, key: str, ck: FieldChecker, parse_one) -> list | None:
    if key not in doc:
        return []
    raw = doc[key]
    if raw is None:
        return []
    if not isinstance(raw, list):
        ck.problem(key, f"expected a list, got {describe(raw)}")
        return None
    return [parse_one(item, f"{key}[{i}]", ck) for i, item in enumerate(raw)]


def _parse_body(raw: Any, path: str, ck: FieldChecker) -> Body | None:
    d = ck.mapping(raw, path)
    if d is None:
        return None
    ck.keys(d, path, _BODY, ("name", "mass", "inertia", "position"))
    name = ck.optional(d, "name", path, ck.string)
    mass = ck.optional(d, "mass", path, ck.number, positive=True, unit="kg")
    inertia = _parse_inertia(d["inertia"], f"{path}.inertia", ck) if "inertia" in d else None
    position = ck.optional(d, "position", path, ck.vector, unit="m")
    dofs = DOF_NAMES
    if "dofs" in d:
        listed = ck.dof_list(d["dofs"], f"{path}.dofs", DOF_NAMES, "DOF names", allow_empty=True)
        if listed is not None:
            dofs = tuple(x for x in DOF_NAMES if x in listed)
    if None in (name, mass, inertia, position):
        return None
    return Body(name, mass, inertia, position, dofs)


def _parse_inertia(raw: Any, path: str, ck: FieldChecker):
    if isinstance(raw, list) and len(raw) == 3 and all(
        isinstance(x, int | float) and not isinstance(x, bool) for x in raw
    ):
        vals = []
        for i, v in enumerate(raw):
            x = ck.number(v, f"{path}[{i}]", positive=True, unit="kg m²")
            if x is None:
                return None
            vals.append(x)
        return ((vals[0], 0.0, 0.0), (0.0, vals[1], 0.0), (0.0, 0.0, vals[2]))
    if isinstance(raw, list) and len(raw) == 3 and all(isinstance(r, list) for r in raw):
        rows = ck.rows(raw, path, unit="kg m²")
        if rows is None:
            return None
        why = inertia_problem(rows)
        if why:
            ck.problem(path, why)
            return None
        return tuple(tuple(float(x) for x in r) for r in rows)
    ck.problem(path, "expected 3 principal moments [Ixx, Iyy, Izz] or a 3×3 tensor (kg m²), got "
               + describe(raw))
    return None


def _sides(d: dict, path: str, ck: FieldChecker) -> tuple[str | None, str | None]:
    """The ``body_i`` and ``body_j`` names of an element or constraint (None where missing/bad)."""
    return ck.optional(d, "body_i", path, ck.string), ck.optional(d, "body_j", path, ck.string)


def _direction_between(pi: tuple, pj: tuple) -> tuple | None:
    """Unit vector from point i to point j (m); None when they coincide to within 1e-12 of
    their size (rounding of the coordinates), where no direction follows from them."""
    delta = np.subtract(pj, pi)
    length = float(np.linalg.norm(delta))
    scale = max(1.0, float(np.linalg.norm(pi)), float(np.linalg.norm(pj)))
    if length <= 1e-12 * scale:
        return None
    return tuple(float(x) for x in delta / length)


def _parse_element(raw: Any, path: str, ck: FieldChecker):
    d = ck.mapping(raw, path)
    if d is None:
        return None
    etype = d.get("type", "element")
    if etype == "bushing":
        return _parse_bushing(d, path, ck)
    if etype != "element":
        ck.problem(f"{path}.type", f"unknown element type {etype!r}; expected 'element' or "
                   "'bushing'")
        return None
    ck.keys(d, path, _ELEMENT, ("name", "body_i", "point_i", "body_j"))
    name = ck.optional(d, "name", path, ck.string)
    bi, bj = _sides(d, path, ck)
    pi = ck.optional(d, "point_i", path, ck.vector, unit="m")
    pj = ck.vector(d["point_j"], f"{path}.point_j", unit="m") if "point_j" in d else pi
    values = {}
    for key, unit in COEFFICIENT_UNITS.items():
        values[key] = (ck.number(d[key], f"{path}.{key}", nonneg=True, unit=unit)
                       if key in d else 0.0)
    axis = None
    if pi is not None and pj is not None:
        if "axis" in d:
            axis = ck.vector(d["axis"], f"{path}.axis", unit_length=True)
            why = axis_problem(axis, pi, pj) if axis is not None else None
            if why:
                ck.problem(f"{path}.axis", why)
                axis = None
        else:
            axis = _direction_between(pi, pj)
            if axis is None:
                ck.problem(f"{path}.axis", "axis is required when point_i and point_j coincide")
    if None in values.values():
        return None
    if all(v == 0 for v in values.values()):
        ck.problem(path, "element has no stiffness or damping; expected at least one of k, kr, "
                   "c, cr > 0")
        return None
    if None in (name, bi, bj, pi, pj, axis):
        return None
    return Element(name, bi, pi, bj, pj, axis, **values)


def _parse_axes(raw: Any, path: str, ck: FieldChecker):
    if raw is None:
        return IDENTITY_AXES
    if not isinstance(raw, list) or len(raw) != 3:
        ck.problem(path, f"expected 3 orthonormal axes (rows), got {describe(raw)}")
        return None
    rows = ck.rows(raw, path, unit_length=True)
    if rows is None:
        return None
    why = axes_problem(rows)
    if why:
        ck.problem(path, why)
        return None
    return tuple(rows)


def _parse_bushing(d: dict, path: str, ck: FieldChecker):
    ck.keys(d, path, _BUSHING, ("name", "body_i", "body_j", "point"))
    name = ck.optional(d, "name", path, ck.string)
    bi, bj = _sides(d, path, ck)
    point = ck.optional(d, "point", path, ck.vector, unit="m")
    axes = _parse_axes(d.get("axes"), f"{path}.axes", ck)
    values = {}
    for key, unit in COEFFICIENT_UNITS.items():
        values[key] = (ck.vector_or_scalar3(d[key], f"{path}.{key}", unit=unit)
                       if key in d else (0.0, 0.0, 0.0))
    if None in values.values():
        return None
    if all(x == 0 for v in values.values() for x in v):
        ck.problem(path, "bushing has no stiffness or damping; expected at least one of k, kr, "
                   "c, cr > 0")
        return None
    if None in (name, bi, bj, point, axes):
        return None
    return Bushing(name, bi, bj, point, axes, **values)


def _typed_item(raw: Any, path: str, ck: FieldChecker, types: tuple[str, ...]):
    """``(mapping, type)`` of a list item whose ``type`` is one of ``types``; None for either
    that is not (the problem recorded)."""
    d = ck.mapping(raw, path)
    if d is None:
        return None, None
    kind = d.get("type")
    if kind not in types:
        ck.problem(f"{path}.type", f"expected one of {', '.join(types)}, got " + describe(kind))
        return d, None
    return d, kind


def _located_fields(d: dict, path: str, ck: FieldChecker):
    """The ``name``, ``body``, ``point`` (m) and unit ``direction`` fields of an input or
    output (None where missing or bad)."""
    return (ck.optional(d, "name", path, ck.string), ck.optional(d, "body", path, ck.string),
            ck.optional(d, "point", path, ck.vector, unit="m"),
            ck.optional(d, "direction", path, ck.vector, unit_length=True))


def _parse_input(raw: Any, path: str, ck: FieldChecker):
    d, itype = _typed_item(raw, path, ck, INPUT_TYPES)
    if itype is None:
        return None
    required = {"force": ("name", "type", "body", "point", "direction"),
                "moment": ("name", "type", "body", "direction"),
                "displacement": ("name", "type", "direction")}[itype]
    allowed = {"force": _INPUT, "moment": ("name", "type", "body", "direction"),
               "displacement": ("name", "type", "direction")}[itype]
    ck.keys(d, path, allowed, required)
    name, body, point, direction = _located_fields(d, path, ck)
    if name is None or direction is None or (itype != "displacement" and body is None):
        return None
    if itype == "force" and point is None:
        return None
    return Input(name, itype, direction, body, point)


def _parse_output(raw: Any, path: str, ck: FieldChecker):
    d, otype = _typed_item(raw, path, ck, OUTPUT_TYPES)
    if otype is None:
        return None
    if otype in POINT_OUTPUTS:
        rot = d.get("rotational", False)
        req = ("name", "type", "body", "direction") + (() if rot else ("point",))
        ck.keys(d, path, ("name", "type", "body", "point", "direction", "rotational"), req)
    elif otype in ELEMENT_OUTPUTS:
        ck.keys(d, path, ("name", "type", "element", "component", "rotational"),
                ("name", "type", "element"))
    else:
        ck.keys(d, path, ("name", "type", "joint", "component"), ("name", "type", "joint"))
    name, body, point, direction = _located_fields(d, path, ck)
    element = ck.optional(d, "element", path, ck.string)
    joint = ck.optional(d, "joint", path, ck.string)
    component = None
    if "component" in d:
        c = d["component"]
        if isinstance(c, bool) or not isinstance(c, int) or c < 0:
            ck.problem(f"{path}.component", f"expected an integer index >= 0, got {describe(c)}")
        else:
            component = c
    rotational = d.get("rotational", False)
    if not isinstance(rotational, bool):
        ck.problem(f"{path}.rotational", f"expected true or false, got {describe(rotational)}")
        rotational = False
    if name is None:
        return None
    return Output(name, otype, body, point, direction, element, component, rotational, joint)


def _parse_constraint(raw: Any, path: str, ck: FieldChecker):
    d = ck.mapping(raw, path)
    if d is None:
        return None
    ctype = d.get("type")
    if ctype == "joint":
        ck.keys(d, path, _JOINT, ("name", "type", "body_i", "body_j", "point", "locked"))
        name = ck.optional(d, "name", path, ck.string)
        bi, bj = _sides(d, path, ck)
        point = ck.optional(d, "point", path, ck.vector, unit="m")
        axes = _parse_axes(d.get("axes"), f"{path}.axes", ck)
        locked = ck.optional(d, "locked", path, ck.dof_list, choices=DOF_NAMES,
                             what="relative DOFs")
        if None in (name, bi, bj, point, axes, locked):
            return None
        return Joint(name, bi, bj, point, tuple(locked), axes)
    if ctype == "link":
        ck.keys(d, path, _LINK, ("name", "type", "body_i", "point_i", "body_j", "point_j"))
        name = ck.optional(d, "name", path, ck.string)
        bi, bj = _sides(d, path, ck)
        pi = ck.optional(d, "point_i", path, ck.vector, unit="m")
        pj = ck.optional(d, "point_j", path, ck.vector, unit="m")
        direction = None
        if "direction" in d:
            direction = ck.vector(d["direction"], f"{path}.direction", unit_length=True)
        elif pi is not None and pj is not None:
            direction = _direction_between(pi, pj)
            if direction is None:
                ck.problem(f"{path}.direction", "direction is required when point_i and "
                           "point_j coincide")
        if None in (name, bi, bj, pi, pj, direction):
            return None
        return Link(name, bi, pi, bj, pj, direction)
    ck.problem(f"{path}.type", f"expected 'joint' or 'link', got {describe(ctype)}")
    return None


def check_references(model: Model, ck: FieldChecker, raw: dict[str, Any]) -> None:
    """Names unique and not reserved, element and constraint sides exist, inputs act on bodies,
    outputs name existing bodies, elements and constraints with valid components.

    ``raw`` holds the names as written in the file (:func:`_raw_names`), so that an item that
    failed its own checks still counts as named."""
    # names as written in the file, with their positions there: an item that failed its own
    # checks still takes its name, and the paths are the file's
    seen: dict[str, str] = {}
    for kind in ("bodies", "elements", "inputs", "constraints"):
        for i, name in raw["indexed"][kind]:
            path = f"{kind}[{i}].name"
            if name == RESERVED:
                ck.problem(path, f"'{RESERVED}' is reserved; choose another name")
            elif name in seen:
                ck.problem(path, f"duplicate name '{name}' (already used by {seen[name]})")
            else:
                seen[name] = f"{kind}[{i}]"
    out_seen: set[str] = set()
    for i, name in raw["indexed"]["outputs"]:
        if name in out_seen:
            ck.problem(f"outputs[{i}].name", f"duplicate output name '{name}'")
        out_seen.add(name)

    body_names = list(dict.fromkeys([b.name for b in model.bodies] + raw["bodies"]))
    disp_inputs = list(dict.fromkeys([i.name for i in model.inputs if i.type == "displacement"]
                                     + raw["displacement_inputs"]))
    side_names = sorted(body_names) + [RESERVED] + sorted(disp_inputs)

    def side_ok(name: str, path: str, allow_input=True) -> bool:
        valid = side_names if allow_input else sorted(body_names) + [RESERVED]
        if name not in valid:
            ck.problem(path, f"unknown body '{name}'; expected one of "
                       + ", ".join(f"'{v}'" for v in valid))
            return False
        return True

    for i, name, body_i, body_j in raw["element_sides"]:
        p = f"elements[{i}]"
        if not isinstance(body_i, str) or not isinstance(body_j, str):
            continue  # missing or not a string: already reported
        oki = side_ok(body_i, f"{p}.body_i")
        okj = side_ok(body_j, f"{p}.body_j")
        if oki and okj and body_i not in body_names and body_j not in body_names:
            ck.problem(p, f"element '{name}' joins no body (sides '{body_i}' and "
                       f"'{body_j}'); at least one side must be a body")
        elif oki and okj and body_i == body_j:
            ck.problem(p, f"element '{name}' joins '{body_i}' to itself")
    for i, inp in enumerate(model.inputs):
        if inp.type != "displacement" and inp.body not in body_names:
            ck.problem(f"inputs[{i}].body", f"unknown body '{inp.body}'; expected one of "
                       + ", ".join(f"'{b}'" for b in sorted(body_names)))
    used = {x for _, _, bi, bj in raw["element_sides"] for x in (bi, bj)}
    for i, inp in enumerate(model.inputs):
        if inp.type == "displacement" and inp.name not in used:
            ck.problem(f"inputs[{i}]", f"displacement input '{inp.name}' is not named as "
                       "body_i or body_j by any element, so it moves nothing")
    for i, c in enumerate(model.constraints):
        p = f"constraints[{i}]"
        oki = side_ok(c.body_i, f"{p}.body_i", allow_input=False)
        okj = side_ok(c.body_j, f"{p}.body_j", allow_input=False)
        if oki and okj and c.body_i == c.body_j:
            ck.problem(p, f"constraint '{c.name}' joins '{c.body_i}' to itself")
        elif oki and okj and RESERVED == c.body_i == c.body_j:
            ck.problem(p, f"constraint '{c.name}' joins no body")

    elements = {e.name: e for e in model.elements}
    constraints = {c.name: c for c in model.constraints}
    broken_elements = set(raw["elements"]) - set(elements)
    broken_constraints = set(raw["constraints"]) - set(constraints)
    for i, o in enumerate(model.outputs):
        p = f"outputs[{i}]"
        if o.type in POINT_OUTPUTS:
            if o.body not in body_names:
                ck.problem(f"{p}.body", f"unknown body '{o.body}'; expected one of "
                           + ", ".join(f"'{b}'" for b in sorted(body_names)))
        elif o.type in ELEMENT_OUTPUTS:
            if o.element in broken_elements:
                continue
            if o.element not in elements:
                ck.problem(f"{p}.element", f"output '{o.name}' names a missing element "
                           f"'{o.element}'; expected one of "
                           + ", ".join(f"'{e}'" for e in sorted(raw["elements"])))
            else:
                el = elements[o.element]
                if isinstance(el, Bushing):
                    if o.component is None:
                        ck.problem(f"{p}.component", f"element '{el.name}' is a bushing; give "
                                   "component: 0, 1 or 2")
                    elif o.component > 2:
                        ck.problem(f"{p}.component", f"expected 0, 1 or 2, got {o.component}")
                elif o.component not in (None, 0):
                    ck.problem(f"{p}.component", "only bushings have components")
        else:
            if o.joint in broken_constraints:
                continue
            if o.joint not in constraints:
                ck.problem(f"{p}.joint", f"output '{o.name}' names a missing constraint "
                           f"'{o.joint}'; expected one of "
                           + ", ".join(f"'{c}'" for c in sorted(constraints)))
            else:
                c = constraints[o.joint]
                n = len(c.locked) if isinstance(c, Joint) else 1
                comp = o.component or 0
                if comp >= n:
                    ck.problem(f"{p}.component", f"constraint '{c.name}' has {n} reaction "
                               f"component(s) (0..{n - 1}); got {comp}")
