"""Channel maps: which file channel is which model input or output, in which unit.

A channel map is a YAML (or JSON) document::

    format: railrig-channels/1
    channels:
      - file: "Acc 3"            # the channel's name (or alias) in the file
        output: carbody_z_acc    # the model output it measures (or ``input: F_z``), or
        # body: carbody          #   a body point and direction: the model output of that
        # point: [6.0, 0.0, 1.2] #   type on that body, at that point, along that direction
        # direction: z           #   (x, y, z or a vector), type: acceleration
        unit: g                  # the unit the file's numbers are in (default: the file's)
        factor: 1.02             # calibration: value in ``unit`` = factor · raw + offset
        offset: 0.0
        sign: -1                 # +1, or -1 when the sensor points the other way
        time_shift: 0.0015       # s: the channel lags the others by this much; removed
        name: z_front            # name in the recording (default: the model name)
        node: 12                 # optional UFF node and direction for export (+X, -Z, ...)
        uff_direction: +Z

The SI value of a sample is ``sign · convert(factor · raw + offset, unit → SI)``.  Units go
through ``pint``; ``g`` means the standard acceleration of gravity g_n = 9.80665 m/s²
(the test-data convention; write ``gram`` for the mass unit), ``µ``/``u`` prefixes, ``^``
exponents and bare trailing digits (``m/s2``) are accepted.  When a model is given, the
channel's dimension must match the model channel's (an acceleration channel mapped onto a
displacement output is an error naming both).
"""

from __future__ import annotations

import functools
import json
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError, Problem

__all__ = ["FORMAT", "ChannelSpec", "ChannelMap", "load_channel_map", "channel_map_from_dict",
           "to_si", "si_unit", "same_dimension"]

FORMAT = "railrig-channels/1"
_FIELDS = ("file", "name", "output", "input", "body", "point", "direction", "type", "unit",
           "factor", "offset", "sign", "time_shift", "kind", "node", "uff_direction")
_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}
#: railrig's SI unit strings by dimension (the units the model channels are declared in).
_SI_NAMES = {"[length]": "m", "[length] / [time]": "m/s", "[length] / [time] ** 2": "m/s^2",
             "[length] * [mass] / [time] ** 2": "N", "[length] ** 2 * [mass] / [time] ** 2":
             "N m", "dimensionless": "1", "[mass] / [length] / [time] ** 2": "Pa",
             "1 / [time]": "1/s", "1 / [time] ** 2": "1/s^2"}


@functools.lru_cache(maxsize=1)
def _registry():
    import pint

    return pint.UnitRegistry()


def _normalise_unit(unit: str) -> str:
    text = unit.strip().replace("²", "^2").replace("³", "^3").replace("·", " ")
    text = text.replace("µ", "u").replace("μ", "u")
    text = re.sub(r"\bg\b", "g_n", text)  # accelerometer g, not gram
    text = re.sub(r"(?<=[A-Za-z])(\d+)\b", r"^\1", text)  # m/s2 -> m/s^2
    return text or "dimensionless"


def _quantity(unit: str, where: str):
    import pint

    try:
        return _registry().Quantity(1.0, _normalise_unit(unit))
    except (pint.errors.UndefinedUnitError, pint.errors.DefinitionSyntaxError,
            AttributeError, TypeError, ValueError, AssertionError) as exc:
        raise InputError([Problem(where, f"unknown unit '{unit}' ({exc})")]) from exc


def to_si(unit: str, where: str = "unit") -> tuple[float, str]:
    """(scale, SI unit) of ``unit``: a value in ``unit`` times scale is in SI.

    Angles stay in rad (radian is dimensionless in pint; railrig writes ``rad``).
    """
    q = _quantity(unit, where)
    base = q.to_base_units()
    dim = str(base.dimensionality)
    name = _SI_NAMES.get(dim, f"{base.units:~}")
    if "rad" in _normalise_unit(unit) or "deg" in _normalise_unit(unit):
        name = {"dimensionless": "rad", "1 / [time]": "rad/s",
                "1 / [time] ** 2": "rad/s^2"}.get(dim, name)
    return float(base.magnitude), name


def si_unit(unit: str) -> str:
    """railrig's SI unit string for the dimension of ``unit`` (``"g"`` → ``"m/s^2"``)."""
    return to_si(unit)[1]


def same_dimension(a: str, b: str) -> bool:
    """True when units ``a`` and ``b`` measure the same physical dimension."""
    return _quantity(a, "unit").dimensionality == _quantity(b, "unit").dimensionality


@dataclass(frozen=True)
class ChannelSpec:
    """One entry of a channel map (see the module docstring); ``target`` is resolved."""

    file: str
    name: str | None = None
    output: str | None = None
    input: str | None = None
    body: str | None = None
    point: tuple[float, float, float] | None = None
    direction: tuple[float, float, float] | None = None
    type: str | None = None
    unit: str | None = None
    factor: float = 1.0
    offset: float = 0.0
    sign: float = 1.0
    time_shift: float = 0.0
    kind: str | None = None
    node: int | None = None
    uff_direction: str | None = None
    where: str = ""

    @property
    def label(self) -> str:
        """The recording's name of this channel (before model resolution)."""
        return self.name or self.output or self.input or self.file


@dataclass(frozen=True)
class ChannelMap:
    """A parsed channel map: the entries in file order and the file it came from."""

    channels: tuple[ChannelSpec, ...]
    source: str | None = None

    def points(self) -> dict[str, tuple[int, int]]:
        """(node, UFF direction code) by recording channel name, for entries that give them."""
        from .formats import DIRECTION_CODES

        out = {}
        for c in self.channels:
            if c.node is not None and c.uff_direction:
                out[c.label] = (int(c.node), DIRECTION_CODES[c.uff_direction])
        return out


def _vector(value: Any, where: str, problems: list[Problem], source) -> tuple | None:
    if isinstance(value, str) and value.strip().lower().lstrip("+-") in _AXES:
        text = value.strip().lower()
        v = _AXES[text.lstrip("+-")]
        return tuple(-x for x in v) if text.startswith("-") else v
    try:
        v = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        v = ()
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        problems.append(Problem(where, f"expected x, y, z or three numbers, got {value!r}",
                                source))
        return None
    return v


def channel_map_from_dict(raw: Any, source: str | None = None) -> ChannelMap:
    """Parse a channel map document (see the module docstring); all problems at once."""
    from .formats import DIRECTION_CODES

    problems: list[Problem] = []
    if not isinstance(raw, Mapping):
        raise InputError("a channel map must be a mapping with 'format' and 'channels'",
                         source=source)
    if raw.get("format") != FORMAT:
        problems.append(Problem("format", f"expected '{FORMAT}', got {raw.get('format')!r}",
                                source))
    for key in raw:
        if key not in ("format", "channels", "description"):
            problems.append(Problem(str(key), "unknown field; expected format, channels, "
                                    "description", source))
    entries = raw.get("channels")
    if not isinstance(entries, list) or not entries:
        problems.append(Problem("channels", "expected a non-empty list of channel entries",
                                source))
        raise InputError(problems, source=source)
    specs: list[ChannelSpec] = []
    for k, entry in enumerate(entries):
        where = f"channels[{k}]"
        if not isinstance(entry, Mapping):
            problems.append(Problem(where, "expected a mapping", source))
            continue
        for key in entry:
            if key not in _FIELDS:
                problems.append(Problem(f"{where}.{key}", "unknown field; expected one of "
                                        + ", ".join(_FIELDS), source))
        if "file" not in entry:
            problems.append(Problem(f"{where}.file", "missing: the channel's name in the file",
                                    source))
            continue
        targets = [t for t in ("output", "input", "body") if t in entry]
        if len(targets) > 1:
            problems.append(Problem(where, "give one of output, input or body/point/direction,"
                                    f" not {' and '.join(targets)}", source))
        values: dict[str, Any] = {"file": str(entry["file"]), "where": where}
        for key in ("name", "output", "input", "body", "type", "unit", "kind"):
            if key in entry and entry[key] is not None:
                values[key] = str(entry[key])
        for key in ("factor", "offset", "sign", "time_shift"):
            if key in entry:
                try:
                    values[key] = float(entry[key])
                except (TypeError, ValueError):
                    problems.append(Problem(f"{where}.{key}", f"expected a number, got "
                                            f"{entry[key]!r}", source))
                    continue
                if not math.isfinite(values[key]):
                    problems.append(Problem(f"{where}.{key}", "must be finite", source))
        if values.get("factor", 1.0) == 0.0:
            problems.append(Problem(f"{where}.factor", "must not be 0", source))
        if values.get("sign", 1.0) not in (1.0, -1.0):
            problems.append(Problem(f"{where}.sign", f"must be +1 or -1, got "
                                    f"{entry.get('sign')!r}", source))
        if "body" in entry:
            for key in ("point", "direction"):
                if key not in entry:
                    problems.append(Problem(f"{where}.{key}", "missing: needed with body",
                                            source))
                else:
                    values[key] = _vector(entry[key], f"{where}.{key}", problems, source)
        if values.get("kind") not in (None, "input", "output", "drive"):
            problems.append(Problem(f"{where}.kind", "must be input, output or drive", source))
        if "node" in entry:
            try:
                values["node"] = int(entry["node"])
            except (TypeError, ValueError):
                problems.append(Problem(f"{where}.node", "expected an integer", source))
        if "uff_direction" in entry:
            d = str(entry["uff_direction"])
            if d not in DIRECTION_CODES:
                problems.append(Problem(f"{where}.uff_direction", "expected one of "
                                        + ", ".join(DIRECTION_CODES), source))
            values["uff_direction"] = d
        if "unit" in values:
            try:
                _quantity(values["unit"], f"{where}.unit")
            except InputError as exc:
                problems.extend(Problem(p.path, p.message, source) for p in exc.problems)
        specs.append(ChannelSpec(**values))
    labels = [s.label for s in specs]
    for label in sorted({x for x in labels if labels.count(x) > 1}):
        problems.append(Problem("channels", f"two entries give the recording channel "
                                f"'{label}'", source))
    if problems:
        raise InputError(problems, source=source)
    return ChannelMap(tuple(specs), source)


def load_channel_map(path: str | os.PathLike) -> ChannelMap:
    """Read a channel map from a YAML or JSON file."""
    import yaml

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such channel map: {path}")
    text = path.read_text(encoding="utf-8")
    try:
        raw = json.loads(text) if path.suffix.lower() == ".json" else yaml.safe_load(text)
    except (yaml.YAMLError, json.JSONDecodeError) as exc:
        raise InputError(f"cannot be parsed: {exc}", source=str(path)) from exc
    return channel_map_from_dict(raw, str(path))


# ----------------------------------------------------------------------------- resolution
def model_channels(model) -> dict[str, dict[str, Any]]:
    """name → {kind, unit, body, point, direction, type} of a model's inputs and outputs."""
    from ..equations.statespace import StateSpace, state_space

    system = model if isinstance(model, StateSpace) else state_space(model)
    out: dict[str, dict[str, Any]] = {}
    described = {}
    if not isinstance(model, StateSpace):
        described = {o.name: o for o in model.outputs}
        described.update({i.name: i for i in model.inputs})
    for name, unit in zip(system.inputs, system.input_units, strict=True):
        out[name] = {"kind": "input", "unit": unit, "item": described.get(name)}
    for name, unit in zip(system.outputs, system.output_units, strict=True):
        out[name] = {"kind": "output", "unit": unit, "item": described.get(name)}
    return out


def _by_point(spec: ChannelSpec, table: Mapping[str, dict[str, Any]]) -> list[str]:
    found = []
    d = np.asarray(spec.direction, dtype=float)
    d = d / np.linalg.norm(d)
    for name, info in table.items():
        item = info["item"]
        if item is None or getattr(item, "body", None) != spec.body:
            continue
        if spec.type and getattr(item, "type", None) != spec.type:
            continue
        point, direction = getattr(item, "point", None), getattr(item, "direction", None)
        if point is None or direction is None:
            continue
        e = np.asarray(direction, dtype=float)
        e = e / np.linalg.norm(e)
        # positions to 1 µm, directions to 1e-9 (both far below any sensor placement)
        if np.allclose(point, spec.point, rtol=0, atol=1e-6) and abs(abs(d @ e) - 1) < 1e-9:
            found.append(name)
    return found


def resolve(spec: ChannelSpec, model, table=None
            ) -> tuple[str, str | None, str | None, str | None]:
    """(recording name, kind, model channel, its SI unit) of an entry, checked against
    ``model`` (the last two None without a model or a model target)."""
    if model is None:
        kind = spec.kind or ("output" if spec.output else "input" if spec.input else None)
        return spec.label, kind, None, None
    table = table if table is not None else model_channels(model)
    source = None
    if spec.output or spec.input:
        target = spec.output or spec.input
        want = "output" if spec.output else "input"
        if target not in table or table[target]["kind"] != want:
            names = ", ".join(f"'{n}'" for n, v in table.items() if v["kind"] == want)
            raise InputError([Problem(f"{spec.where}.{want}", f"unknown model {want} "
                                      f"'{target}'; expected one of {names}", source)])
    elif spec.body:
        found = _by_point(spec, table)
        if len(found) != 1:
            what = "no" if not found else f"{len(found)} ({', '.join(found)})"
            raise InputError([Problem(spec.where, f"{what} model output on body '{spec.body}' "
                                      f"at point {list(spec.point)} along "
                                      f"{list(spec.direction)}"
                                      + (f" of type {spec.type}" if spec.type else ""),
                                      source)])
        target = found[0]
    else:
        return spec.label, spec.kind, None, None
    info = table[target]
    return spec.name or target, spec.kind or info["kind"], target, info["unit"]


def check_dimension(spec: ChannelSpec, unit: str, model_name: str, model_unit: str,
                    source: str | None) -> None:
    """InputError when ``unit`` (the file channel's) and the model channel's differ."""
    if model_unit and not same_dimension(unit or "1", model_unit):
        raise InputError([Problem(
            spec.where, f"file channel '{spec.file}' is in '{unit or 'no unit'}' "
            f"({_quantity(unit or '1', spec.where).dimensionality}) but model channel "
            f"'{model_name}' is in '{model_unit}' "
            f"({_quantity(model_unit, spec.where).dimensionality})", source)])


def map_channels(raw: Sequence, cmap: ChannelMap, model=None, source: str | None = None):
    """Apply a channel map to a file's raw channels.

    Returns a list of ``(RawChannel in SI, kind, entry)``: values scaled, offset, signed and
    converted to SI; ``start_s`` moved back by ``time_shift``; the entry's attributes kept.
    """
    from .formats import RawChannel

    by_name: dict[str, Any] = {}
    for ch in raw:
        by_name.setdefault(ch.name, ch)
        for alias in ch.aliases:
            by_name.setdefault(alias, ch)
    table = model_channels(model) if model is not None else None
    out = []
    problems: list[Problem] = []
    prefix = f"{Path(cmap.source).name} " if cmap.source else ""
    for spec in cmap.channels:
        ch = by_name.get(spec.file)
        if ch is None:
            shown = ", ".join(f"'{c.name}'" for c in raw)
            problems.append(Problem(f"{prefix}{spec.where}.file",
                                    f"no channel '{spec.file}' in the "
                                    f"file; it has {shown}", source))
            continue
        try:
            name, kind, target, model_unit = resolve(spec, model, table)
            unit = spec.unit if spec.unit is not None else ch.unit
            scale, si = to_si(unit or "1", f"{spec.where}.unit")
            if model_unit is not None:
                check_dimension(spec, unit, target, model_unit, source)
                si = model_unit
        except InputError as exc:
            problems.extend(Problem(prefix + p.path, p.message, source) for p in exc.problems)
            continue
        values = spec.sign * scale * (spec.factor * ch.values + spec.offset)
        mapped = RawChannel(name, values, ch.rate_hz, ch.start_s - spec.time_shift, si,
                            ch.source, attrs={
                                **ch.attrs, "file_channel": ch.name, "file_unit": unit or "",
                                "calibration_factor": spec.factor,
                                "calibration_offset": spec.offset, "sign": spec.sign,
                                "time_shift_s": spec.time_shift, "to_si_scale": scale})
        out.append((mapped, kind, spec))
    if problems:
        raise InputError(problems, source=source)
    return out
