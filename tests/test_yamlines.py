"""The line-tracking YAML reader (railrig.model.yamlines) and the field checks shared by every
item of a model file (railrig.model.fieldcheck): the reference is the text itself (which line
each field stands on) and the YAML 1.1 scalar rules."""

from __future__ import annotations

import math

import pytest

from railrig.errors import ModelError
from railrig.model.modelfile import model_from_text
from railrig.model.yamlines import read_yaml_lines

TEXT = """\
format: railrig/1
bodies:
  - name: a
    mass: 1e5
    dofs: [z, rx]
  - {name: b, mass: '2', flag: yes, limit: .inf}
name: first
name: second
"""


def test_every_field_has_its_line_and_repeats_are_recorded():
    doc = read_yaml_lines(TEXT, "t.yaml")
    assert doc.lines["format"] == 1
    assert doc.lines["bodies"] == 3  # a sequence starts at its first item
    assert doc.lines["bodies[0]"] == 3 and doc.lines["bodies[0].mass"] == 4
    assert doc.lines["bodies[0].dofs[1]"] == 5
    assert doc.lines["bodies[1].flag"] == 6
    assert dict(doc.duplicates) == {"name": 8}  # the repeat's line; the last value is kept
    assert doc.value["name"] == "second"


def test_scalars_follow_the_yaml_core_rules_a_model_needs():
    doc = read_yaml_lines(TEXT, "t.yaml").value
    # 1e5 without a dot is a float here (PyYAML's resolver would leave it a string)
    assert doc["bodies"][0]["mass"] == 1.0e5 and isinstance(doc["bodies"][0]["mass"], float)
    b = doc["bodies"][1]
    assert b["mass"] == "2"  # quoted: a string
    assert b["flag"] is True and b["limit"] == math.inf


def test_bad_and_empty_text_name_the_file_and_line():
    with pytest.raises(ModelError, match=r"^t\.yaml:2: not valid YAML/JSON"):
        read_yaml_lines("a: [1, 2\nb: 3\n", "t.yaml")
    with pytest.raises(ModelError, match=r"t\.yaml:1: the file is empty"):
        read_yaml_lines("", "t.yaml")


MODEL = """\
format: railrig/1
bodies:
  - {name: a, mass: 10.0, inertia: [1, 1, 1], position: [0, 0, 0], dofs: [z, z]}
  - {name: b, mass: 10.0, inertia: [1, 1, 1], position: [1, 0, 0]}
elements:
  - {name: s, body_i: ground, point_i: [0, 0, 0], body_j: a, axis: [0, 0, 1], k: 1.0e3}
constraints:
  - {name: rod, type: link, body_i: a, point_i: [1, 2, 3], body_j: b, point_j: [1, 2, 3]}
  - {name: pin, type: joint, body_i: a, body_j: b, point: [0, 0, 0], locked: []}
"""


def test_shared_field_checks_give_one_message_each_with_its_line():
    with pytest.raises(ModelError) as info:
        model_from_text(MODEL, "m.yaml")
    found = {p.path: (p.line, p.message) for p in info.value.problems}
    assert found["bodies[0].dofs"] == (3, "a DOF is listed twice (in body 'a')")
    # a link between coincident points has no direction of its own: it must be given
    line, message = found["constraints[0].direction"]
    assert line == 8 and message.startswith("direction is required when point_i and point_j "
                                            "coincide")
    line, message = found["constraints[1].locked"]
    assert line == 9 and message.startswith("expected a non-empty list of relative DOFs from "
                                            "x, y, z, rx, ry, rz, got a list of 0")
