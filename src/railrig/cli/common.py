"""Shared helpers of the subcommands: the one command-line grammar, output files, formats.

The grammar every command follows (README, "Command-line grammar")::

    railrig COMMAND MODEL [--set PATH=VALUE ...]
        --input NAME / --output NAME   channels (repeatable, or several names after one flag)
        -o FILE                        the main result (atomically written)
        --save DIR / --plot FILE       where a command writes more
        --format table|json|csv|netcdf|npz
        --speed V  (stability: V1,V2,... or VMIN:VMAX:N)

Old spellings stay accepted for one release as hidden aliases (:func:`add_deprecated_alias`)
that print a deprecation note on standard error.
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import sys
from collections.abc import Iterable
from typing import Any

import numpy as np

from ..errors import InputError
from ..io import atomic_write_bytes, atomic_write_text, check_output_path
from ..io.jsonable import to_plain
from ..library import defaults as library_defaults
from ..model import Model
from ..sources import is_model_file, load_model


def add_model_argument(parser) -> None:
    parser.add_argument("model", metavar="MODEL",
                        help="model file (.yaml/.json) or library model name")
    parser.add_argument("--set", dest="set_params", action="append", default=[],
                        metavar="PATH=VALUE",
                        help="change a value first: a parameter path (bodies.NAME.mass, "
                        "elements.NAME.k[2], wheelsets.conicity, actuators.NAME.area, "
                        "outputs.NAME.rotational=true …) or, for a library model, a builder "
                        "parameter (bogie_mass=2600, flexible_carbody=true); repeatable")


def add_output_argument(parser, help: str | None = None) -> None:
    parser.add_argument("-o", "--output-file", dest="output_file", metavar="FILE",
                        help=help or "write the result to FILE (atomically) instead of "
                        "standard output")


def add_result_file_argument(parser, dest: str, help: str, *, legacy: str | None = None,
                             required: bool = False) -> None:
    """``-o FILE`` for a command whose main result is a file (a recording, a dataset, a
    trained diagnoser), stored in ``args.<dest>``; ``legacy`` is the old spelling, kept as a
    hidden alias.  ``required`` is checked after parsing (so the alias satisfies it)."""
    parser.add_argument("-o", "--output-file", dest=dest, metavar="FILE",
                        help=help + (" (required)" if required else ""))
    if legacy:
        add_deprecated_alias(parser, legacy, "-o", dest=dest, metavar="FILE")
    if required:
        parser.set_defaults(**{REQUIRED_DEFAULT: (dest, "-o FILE")})


#: ``args`` attribute naming a (dest, spelling) that must be given (see
#: :func:`add_result_file_argument`); checked by :func:`check_required`.
REQUIRED_DEFAULT = "grammar_required"


def check_required(args) -> None:
    """Raise :class:`InputError` if the command's required result file was not given."""
    need = getattr(args, REQUIRED_DEFAULT, None)
    if need and not getattr(args, need[0], None):
        raise InputError(f"railrig {args.command} needs {need[1]} (where to write the result)")


class DeprecatedAlias(argparse.Action):
    """A hidden old spelling of an option: does what the new one does, with a note on
    standard error that the spelling goes in the next release."""

    def __init__(self, option_strings, dest, new: str = "", mode: str = "store", **kwargs):
        self.new, self.mode = new, mode
        kwargs["help"] = argparse.SUPPRESS
        super().__init__(option_strings, dest, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"railrig: note: '{option_string}' is deprecated, use '{self.new}' (the old "
              "spelling is accepted for this release only)", file=sys.stderr)
        if self.mode == "extend":
            old = getattr(namespace, self.dest, None) or []
            setattr(namespace, self.dest, [*old, *values])
        elif self.mode == "const":
            setattr(namespace, self.dest, self.const)
        else:
            setattr(namespace, self.dest, values)


def add_deprecated_alias(parser, old: str, new: str, *, dest: str, mode: str = "store",
                         **kwargs) -> None:
    """Accept ``old`` as a hidden alias of ``new`` (same ``dest``) with a deprecation note.

    ``mode``: ``"store"`` (one value), ``"extend"`` (several names, added to the list) or
    ``"const"`` (no value; stores ``const=``)."""
    if mode == "const":
        kwargs.setdefault("nargs", 0)
    elif mode == "extend":
        kwargs.setdefault("nargs", "+")
    parser.add_argument(old, dest=dest, action=DeprecatedAlias, new=new, mode=mode, **kwargs)


def add_channel_arguments(parser, *, inputs_help: str = "input label (repeatable; default: "
                          "all inputs)", outputs_help: str = "output label (repeatable; "
                          "default: all outputs)", legacy: tuple[str, str] | None = None,
                          metavar: str = "NAME") -> None:
    """``--input NAME`` / ``--output NAME`` (repeatable; several names after one flag also
    work) into ``args.inputs`` / ``args.outputs``; ``legacy`` = old spellings kept hidden."""
    parser.add_argument("--input", dest="inputs", action="extend", nargs="+", metavar=metavar,
                        help=inputs_help)
    parser.add_argument("--output", dest="outputs", action="extend", nargs="+",
                        metavar=metavar, help=outputs_help)
    if legacy:
        add_deprecated_alias(parser, legacy[0], "--input", dest="inputs", mode="extend",
                             metavar=metavar)
        add_deprecated_alias(parser, legacy[1], "--output", dest="outputs", mode="extend",
                             metavar=metavar)


FORMATS = ("table", "json", "csv", "netcdf", "npz", "mat", "uff")

_FORMAT_HELP = {"table": "aligned text with units in the headers", "json": "JSON with units",
                "csv": "CSV with a unit column", "netcdf": "netCDF (needs -o FILE)",
                "npz": "NumPy .npz archive (needs -o FILE or a pipe)",
                "mat": "MATLAB .mat file (needs -o FILE)",
                "uff": "universal file format, UFF/UNV (needs -o FILE)"}


def add_format_argument(parser, choices: tuple[str, ...], default: str | None) -> None:
    """``--format`` limited to ``choices`` (a subset of :data:`FORMATS`); required when
    ``default`` is ``None``."""
    unknown = set(choices) - set(FORMATS)
    if unknown:  # pragma: no cover - a programming error caught by the parser test
        raise ValueError(f"formats {unknown} are not in the grammar {FORMATS}")
    parser.add_argument("--format", choices=choices, default=default,
                        required=default is None,
                        help="result format: " + "; ".join(f"{c} = {_FORMAT_HELP[c]}"
                                                          for c in choices)
                        + (" (required)" if default is None else f" (default {default})"))


SPEED_METAVAR = "V"
SPEEDS_METAVAR = "V|V1,V2,...|VMIN:VMAX:N"


def speed_value(text: str) -> float:
    """``--speed V``: one running speed (m/s, finite, ≥ 0) for a command that computes at
    one speed; a grid or list is refused with a pointer to ``railrig stability``."""
    if "," in text or ":" in text:
        raise argparse.ArgumentTypeError(
            f"'{text}': this command computes at one speed V (m/s); for a list or a grid "
            "VMIN:VMAX:N use railrig stability")
    try:
        v = float(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"'{text}': expected a speed in m/s, e.g. 30") from err
    if not math.isfinite(v) or v < 0:
        raise argparse.ArgumentTypeError(f"'{text}': a speed must be finite and >= 0 m/s")
    return v


def speed_list(text: str) -> tuple[float, ...]:
    """``--speed V``, ``V1,V2,...`` or ``VMIN:VMAX:N`` (N evenly spaced) → speeds in m/s,
    ascending, each finite and > 0."""
    try:
        if ":" in text:
            parts = text.split(":")
            if len(parts) != 3:
                raise ValueError
            vmin, vmax, n = float(parts[0]), float(parts[1]), int(parts[2])
            if n < 2 or not vmin < vmax:
                raise argparse.ArgumentTypeError(
                    f"'{text}': expected VMIN:VMAX:N with 0 < VMIN < VMAX (m/s) and N >= 2")
            speeds = np.linspace(vmin, vmax, n)
        else:
            speeds = np.array([float(v) for v in text.split(",")])
    except ValueError as err:
        raise argparse.ArgumentTypeError(
            f"'{text}': expected V, V1,V2,... or VMIN:VMAX:N in m/s, e.g. 10:120:23") from err
    if not np.all(np.isfinite(speeds)) or np.any(speeds <= 0):
        raise argparse.ArgumentTypeError(f"'{text}': every speed must be finite and > 0 m/s "
                                         "(the creep forces scale with 1/V)")
    return tuple(float(v) for v in np.unique(speeds))


def frequency_list(text: str) -> tuple[float, ...]:
    """The frequencies (Hz) of a ``--frequencies`` option: ``F1,F2,...`` or ``FMIN:FMAX:N``
    (evenly spaced) or ``FMIN:FMAX:N:log`` (geometric)."""
    try:
        if ":" in text:
            parts = text.split(":")
            lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
            log = len(parts) > 3 and parts[3] == "log"
            grid = np.geomspace(lo, hi, n) if log else np.linspace(lo, hi, n)
            return tuple(float(v) for v in grid)
        return tuple(float(v) for v in text.split(",") if v.strip())
    except (ValueError, IndexError) as err:
        raise InputError(f"--frequencies '{text}': expected F1,F2,... or FMIN:FMAX:N[:log]"
                         ) from err


def add_speed_argument(parser, *, many: bool = False, required: bool = False,
                       default: float | None = None, help: str | None = None) -> None:
    """``--speed``: one speed (``speed_value``) or, with ``many``, a list or grid
    (``speed_list``)."""
    if help is None:
        help = ("running speeds, m/s: one V, a list V1,V2,... or a grid VMIN:VMAX:N (N evenly "
                "spaced)" if many else "running speed V, m/s (wheel–rail terms, track "
                "input delays)")
    parser.add_argument("--speed", type=speed_list if many else speed_value,
                        metavar=SPEEDS_METAVAR if many else SPEED_METAVAR, required=required,
                        default=default, help=help)


#: Destinations of the options that name a file (or a file-name prefix) a command writes.
OUTPUT_DESTS = ("output_file", "plot", "pdf", "save", "out", "reduced_file", "plot_spectra",
                "plot_stability")


def check_output_args(args) -> None:
    """Check every output path given on the command line before any work is done.

    Raises
    ------
    railrig.errors.OutputPathError
        Naming the option and the path whose folder does not exist or is not writable.
    """
    for dest in OUTPUT_DESTS:
        value = getattr(args, dest, None)
        if isinstance(value, list | tuple):  # e.g. frf --plot KIND FILE
            value = value[-1] if value else None
        if isinstance(value, str) and value and value != "-":
            check_output_path(value, f"--{dest.replace('_', '-')}")


def parse_assignments(items: Iterable[str], what: str = "--set") -> dict[str, float]:
    """``PATH=NUMBER`` items as a mapping (for options whose values are numbers)."""
    out: dict[str, float] = {}
    for key, value in parse_settings(items, what).items():
        if isinstance(value, bool) or not isinstance(value, float):
            raise InputError(f"{what} '{key}={value}': value is not a number")
        out[key] = value
    return out


_TRUE, _FALSE = ("true", "yes", "on"), ("false", "no", "off")


def parse_value(text: str) -> float | bool | str:
    """A command-line value: ``true``/``false`` (also yes/no/on/off), a number, or a word."""
    low = text.strip().lower()
    if low in _TRUE:
        return True
    if low in _FALSE:
        return False
    try:
        return float(text)
    except ValueError:
        return text.strip()


def parse_settings(items: Iterable[str], what: str = "--set") -> dict[str, float | bool | str]:
    """``KEY=VALUE`` items as a mapping, values by :func:`parse_value`."""
    out: dict[str, float | bool | str] = {}
    for item in items:
        if "=" not in item:
            raise InputError(f"{what} '{item}': expected PATH=VALUE")
        key, value = item.split("=", 1)
        if not key.strip() or not value.strip():
            raise InputError(f"{what} '{item}': expected PATH=VALUE with both sides given")
        out[key.strip()] = parse_value(value)
    return out


def builder_parameters(name: str, values: dict[str, Any]) -> dict[str, Any]:
    """``values`` converted to the types of library model ``name``'s defaults (a boolean
    parameter takes true/false or 1/0, an integer one an integral number).

    Raises
    ------
    InputError
        A value that does not fit its parameter (unknown names are refused by the builder).
    """
    defaults = library_defaults(name)
    out: dict[str, Any] = {}
    for key, value in values.items():
        default = defaults.get(key)
        if isinstance(default, bool):
            if not isinstance(value, bool) and value in (0.0, 1.0):
                value = bool(value)
            if not isinstance(value, bool):
                raise InputError(f"--set {key}: expected true or false, got {value!r}")
        elif isinstance(default, int) and isinstance(value, float) and value.is_integer():
            value = int(value)
        elif isinstance(default, int | float) and not isinstance(value, float):
            raise InputError(f"--set {key}: expected a number, got {value!r}")
        out[key] = value
    return out


def model_from_args(args) -> Model:
    """Load MODEL, then apply ``--set``: ``KEY=VALUE`` without a dot is a builder parameter of
    a library model (an error for a file), a dotted key a parameter path of
    :mod:`railrig.model.paths` (any section, numbers and booleans; unknown paths are errors)."""
    settings = parse_settings(getattr(args, "set_params", []) or [])
    builder = {k: v for k, v in settings.items() if "." not in k}
    paths = {k: v for k, v in settings.items() if "." in k}
    if builder and is_model_file(args.model):
        raise InputError(
            f"--set {', '.join(builder)}: '{args.model}' is a model file, which has no builder "
            "parameters; give a parameter path such as bodies.NAME.mass, elements.NAME.k or "
            "wheelsets.conicity")
    if builder:
        model = load_model(args.model, **builder_parameters(args.model, builder))
    else:
        model = load_model(args.model)
    if paths:
        model = model.with_parameters(paths)
    return model


def emit(args, text: str | bytes) -> None:
    """Write to ``-o FILE`` atomically, or to standard output."""
    path = getattr(args, "output_file", None)
    if path:
        if isinstance(text, bytes):
            atomic_write_bytes(path, text)
        else:
            atomic_write_text(path, text if text.endswith("\n") else text + "\n")
    else:
        if isinstance(text, bytes):
            sys.stdout.buffer.write(text)
        else:
            sys.stdout.write(text if text.endswith("\n") else text + "\n")


def to_csv(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    if not rows:
        return ""
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]))
    writer.writeheader()
    for row in rows:
        writer.writerow({k: to_plain(v, finite=True) for k, v in row.items()})
    return buf.getvalue()
