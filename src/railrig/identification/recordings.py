"""Recording files: reading and writing the labelled time histories identification works on.

The recordings themselves (an :class:`xarray.Dataset` over ``time`` in s, one variable per
channel with ``units`` and ``kind``, ``sampling_rate_hz``) are described, checked and built in
:mod:`railrig.identification.recording_layout`.  :func:`read_recording` is the one entry
point for files: netCDF (engine ``h5netcdf``; a file written by :func:`write_recording` or any
file in the layout above) and CSV are read here; UFF/UNV, ASAM MDF, TDMS and MATLAB files are
read through the libraries made for them (:mod:`railrig.identification.formats`), optionally through
a channel
map (:mod:`railrig.identification.channelmap`) that names, scales and converts every channel to SI
and links
it to a model input or output.

CSV: a header line, then one row per sample.  The header has a ``time`` column (s) and one
column per channel, each named ``name`` or ``name [unit]``; lines that start with ``#`` before
the header are comments.  :func:`write_recording` writes netCDF and CSV atomically.  CSV keeps
names, units and values (17 significant digits, so floats survive the round trip exactly);
channel kinds and dataset attributes other than the sampling rate survive only in netCDF.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import os
import re
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import xarray as xr

from ..errors import InputError, LabelError, Problem, check_labels
from ..io import atomic_path
from . import preprocess
from .recording_layout import TIME_UNITS, normalised, recording_problems

__all__ = [
    "read_recording",
    "write_recording",
]

_NETCDF_SUFFIXES = (".nc", ".nc4", ".netcdf", ".h5", ".hdf5")
_CSV_SUFFIXES = (".csv", ".txt")

if TYPE_CHECKING:
    from .channelmap import ChannelMap as ChannelMapLike

def _file_format(path: Path, format: str | None) -> str:
    if format is not None:
        if format not in ("netcdf", "csv"):
            raise InputError(f"format must be 'netcdf' or 'csv', got {format!r}")
        return format
    suffix = path.suffix.lower()
    if suffix in _NETCDF_SUFFIXES:
        return "netcdf"
    if suffix in _CSV_SUFFIXES:
        return "csv"
    raise InputError(
        f"unknown file type '{path.suffix}'; expected netCDF "
        f"({', '.join(_NETCDF_SUFFIXES)}) or CSV ({', '.join(_CSV_SUFFIXES)}), "
        "or pass format='netcdf' or 'csv'",
        source=str(path),
    )


_HEADER = re.compile(r"^\s*(?P<name>[^\[\]]*?)\s*(?:\[(?P<unit>[^\[\]]*)\])?\s*$")


def _read_csv(path: Path, tolerance: float) -> xr.Dataset:
    source = str(path)
    with open(path, newline="", encoding="utf-8-sig") as fh:
        text = fh.read()
    lines = text.splitlines()
    header_at = next(
        (i for i, line in enumerate(lines) if line.strip() and not line.lstrip().startswith("#")),
        None,
    )
    if header_at is None:
        raise InputError("the file has no header line (and no data)", source=source)
    header_line = lines[header_at]
    delimiter = max(",;\t", key=header_line.count)
    if header_line.count(delimiter) == 0:
        delimiter = ","
    cells = next(csv.reader([header_line], delimiter=delimiter))
    problems: list[Problem] = []
    names: list[str] = []
    units: list[str] = []
    for k, cell in enumerate(cells):
        match = _HEADER.match(cell)
        if match is None or not match["name"]:
            problems.append(
                Problem(
                    f"column {k + 1}",
                    f"header {cell!r} is not 'name' or 'name [unit]'",
                    source,
                    header_at + 1,
                )
            )
            names.append(cell)
            units.append("")
            continue
        names.append(match["name"])
        units.append((match["unit"] or "").strip())
    lowered = [n.lower() for n in names]
    if "time" not in lowered:
        shown = ", ".join(f"'{n}'" for n in names)
        problems.append(
            Problem("", f"no 'time' column; the header has columns {shown}", source, header_at + 1)
        )
    else:
        t = lowered.index("time")
        if units[t] not in ("",) + TIME_UNITS:
            problems.append(
                Problem(
                    "time", f"time must be in s, the header says '{units[t]}'", source,
                    header_at + 1,
                )
            )
    seen: set[str] = set()
    for name in names:
        if name in seen:
            problems.append(Problem(name, "column name appears twice", source, header_at + 1))
        seen.add(name)
    if problems:
        raise InputError(problems, source=source)

    body = "\n".join(lines[header_at + 1 :])
    if not any(line.split("#", 1)[0].strip() for line in lines[header_at + 1 :]):
        raise InputError("the file has a header but no data rows", source=source)
    try:
        data = np.loadtxt(
            io.StringIO(body), delimiter=delimiter, comments="#", ndmin=2, dtype=float
        )
    except ValueError:
        raise InputError(
            [_csv_diagnosis(lines, header_at, delimiter, names, source)], source=source
        ) from None
    t = lowered.index("time")
    ds = xr.Dataset(
        {
            name: ("time", data[:, k], {"units": units[k]})
            for k, name in enumerate(names)
            if k != t
        },
        coords={"time": ("time", data[:, t], {"units": "s"})},
    )
    problems = recording_problems(ds, source, tolerance)
    if problems:
        raise InputError(problems, source=source)
    return ds


def _csv_diagnosis(
    lines: list[str], header_at: int, delimiter: str, names: list[str], source: str
) -> Problem:
    """The first unreadable CSV data line, as a Problem naming line and column."""
    for lineno in range(header_at + 1, len(lines)):
        line = lines[lineno].split("#", 1)[0]
        if not line.strip():
            continue
        cells = next(csv.reader([line], delimiter=delimiter))
        if len(cells) != len(names):
            return Problem(
                "", f"{len(cells)} values, but the header has {len(names)} columns", source,
                lineno + 1,
            )
        for name, cell in zip(names, cells, strict=True):
            try:
                float(cell)
            except ValueError:
                what = "an empty value" if not cell.strip() else f"{cell.strip()!r}"
                return Problem(name, f"{what} is not a number", source, lineno + 1)
    return Problem("", "the data cannot be read as numbers", source)  # pragma: no cover


def _require_h5py() -> None:
    """h5netcdf (>= 1.4) no longer installs h5py itself; say so plainly."""
    try:
        import h5py  # noqa: F401
    except ImportError as exc:
        raise ImportError(
            "netCDF recordings need h5py, the HDF5 backend of h5netcdf; install h5py "
            "(or h5netcdf[h5py])"
        ) from exc


def _read_netcdf(path: Path, tolerance: float) -> xr.Dataset:
    source = str(path)
    _require_h5py()
    try:
        with xr.open_dataset(
            path, engine="h5netcdf", decode_times=False, decode_timedelta=False
        ) as opened:
            ds = opened.load()
    except (OSError, ValueError, KeyError, TypeError) as exc:
        if isinstance(exc, FileNotFoundError):
            raise
        raise InputError(
            f"cannot be read as netCDF4/HDF5 (engine h5netcdf): {exc}", source=source
        ) from exc
    problems = recording_problems(ds, source, tolerance)
    if problems:
        raise InputError(problems, source=source)
    return ds


def _native_format(path: Path, format: str | None) -> str | None:
    """"netcdf"/"csv" for railrig's own formats, None for the test-data formats."""
    if format is not None:
        from .formats import FORMATS

        if format in ("netcdf", "csv"):
            return format
        if format in FORMATS:
            return None
        raise InputError(f"format must be one of netcdf, csv, {', '.join(FORMATS)}; "
                         f"got {format!r}")
    suffix = path.suffix.lower()
    if suffix in _NETCDF_SUFFIXES:
        with contextlib.suppress(OSError), open(path, "rb") as fh:
            if fh.read(19) == b"MATLAB 7.3 MAT-file":
                return None
        return "netcdf"
    if suffix in _CSV_SUFFIXES:
        return "csv"
    from .formats import SUFFIXES

    if suffix in SUFFIXES or path.exists():
        return None
    return _file_format(path, None)


def read_recording(
    path: str | os.PathLike,
    channels: Sequence[str] | str | os.PathLike | ChannelMapLike | None = None,
    *,
    format: str | None = None,
    model: Any = None,
    rate_hz: float | None = None,
    fill: str | None = None,
    detrend: str | None = None,
    band: tuple[float | None, float | None] | None = None,
    clip_run: int = 3,
    sampling_tolerance: float = 1e-6,
) -> xr.Dataset:
    """Read a recording from any file railrig knows; the one entry point for measured data.

    Parameters
    ----------
    path : str or path-like
        The file.  The format is told from its first bytes and suffix: netCDF (``.nc``,
        ``.nc4``, ``.netcdf``, ``.h5``, ``.hdf5``; engine ``h5netcdf``), CSV (``.csv``,
        ``.txt``; see the module docstring), UFF/UNV 58 (``.uff``, ``.unv``), ASAM MDF 3/4
        (``.mf4``, ``.mdf``, ``.dat``), TDMS (``.tdms``), MATLAB v5/v7.3 (``.mat``); see
        :mod:`railrig.identification.formats` for how each is read.
    channels : sequence of str, channel map, or path of a channel map, optional
        A list of names keeps only these channels, in this order, as written.  A channel map
        (:class:`railrig.identification.channelmap.ChannelMap` or its YAML file) selects,
        calibrates,
        converts to SI, names after the model and shifts the channels.  Default: every
        channel as written.
    format : str, optional
        ``netcdf``, ``csv``, ``uff``, ``mdf``, ``tdms`` or ``mat``: override the guess.
    model : Model or StateSpace, optional
        With a channel map: resolve body/point/direction entries and check that each
        channel's dimension matches its model input or output.
    rate_hz : float, optional
        Common sampling rate (Hz); channels at other rates are resampled with the anti-alias
        polyphase filter of :func:`railrig.identification.preprocess.align`.  Default: the highest
        rate.
    fill : {"linear", "zero"}, optional
        What to do with NaN samples (drop-outs); default: a InputError naming the channel.
    detrend : {"constant", "linear"}, optional
        Remove each channel's mean or line after reading.
    band : (float or None, float or None), optional
        Zero-phase Butterworth band limits (Hz) after reading.
    clip_run : int, optional
        Runs of this many samples at a channel's extreme value count as clipped; the count is
        the channel attribute ``clipped_samples``.
    sampling_tolerance : float, optional
        Largest allowed deviation of a time step from the mean step, relative to it.

    Returns
    -------
    xarray.Dataset
        The recording, with ``sampling_rate_hz`` (Hz) set, every channel's ``units``, and
        ``attrs["preprocessing"]`` listing what was done (resampling, shifts, fills, ...).

    Raises
    ------
    InputError
        If the file cannot be read, a channel is missing or malformed, a unit does not match
        the model, ...; each problem names the file and the channel or dataset.
    FileNotFoundError
        If there is no such file.
    """
    from .channelmap import ChannelMap, load_channel_map, map_channels

    path = Path(path)
    source = str(path)
    cmap = None
    names = None
    if isinstance(channels, ChannelMap):
        cmap = channels
    elif isinstance(channels, (str, os.PathLike)):
        cmap = load_channel_map(channels)
    elif channels is not None:
        names = [str(c) for c in channels]
    native = _native_format(path, format)
    if native is not None:
        ds = _read_netcdf(path, sampling_tolerance) if native == "netcdf" else _read_csv(
            path, sampling_tolerance)
        if cmap is None:
            ds = _select(ds, names, source)
            ds = normalised(ds)
            raw = None
        else:
            raw = _raw_from_recording(normalised(ds))
    else:
        from .formats import read_channels

        raw = read_channels(path, format)
    if raw is not None:
        kinds: list = [None] * len(raw)
        if cmap is not None:
            mapped = map_channels(raw, cmap, model, source)
            raw = [m[0] for m in mapped]
            kinds = [m[1] for m in mapped]
        elif names is not None:
            by_name = {}
            for ch in raw:
                for label in (ch.name, *ch.aliases):
                    by_name.setdefault(label, ch)
            missing = [n for n in names if n not in by_name]
            if missing:
                shown = ", ".join(f"'{c.name}'" for c in raw)
                raise InputError([Problem(n, f"no such channel in the file; it has {shown}",
                                          source) for n in missing], source=source)
            raw = [by_name[n] for n in names]
            kinds = [None] * len(raw)
        filled = []
        fixed = []
        for ch in raw:
            values, count = preprocess.fill_gaps(ch.values, fill, f"channel '{ch.name}'",
                                                 source)
            if count:
                filled.append(f"fill {count} NaN sample(s) of '{ch.name}' ({fill})")
            fixed.append(type(ch)(ch.name, values, ch.rate_hz, ch.start_s, ch.unit,
                                  ch.source, ch.aliases, ch.attrs))
        names_seen = [c.name for c in fixed]
        dup = sorted({n for n in names_seen if names_seen.count(n) > 1})
        if dup:
            raise InputError(f"channel name(s) {', '.join(dup)} occur twice; select channels "
                             "or use a channel map", source=source)
        previous = ds.attrs if native is not None else {}
        ds = preprocess.align(fixed, kinds, rate_hz=rate_hz, source=source)
        for key, value in previous.items():
            if key not in ("sampling_rate_hz", "preprocessing"):
                ds.attrs.setdefault(key, value)
        for step in filled:
            preprocess.record_step(ds, step)
    elif rate_hz is not None and not math.isclose(rate_hz, ds.attrs["sampling_rate_hz"],
                                                  rel_tol=1e-9):
        ds = preprocess.resample(ds, rate_hz)
    clipped = []
    for name, var in ds.data_vars.items():
        count = preprocess.clipped_samples(var.values, clip_run)
        if count:
            var.attrs["clipped_samples"] = count
            clipped.append(f"{name} ({count})")
    if clipped:
        ds.attrs["clipped_channels"] = ", ".join(clipped)
    if detrend:
        ds = preprocess.detrend(ds, detrend)
    if band is not None and any(b is not None for b in band):
        ds = preprocess.band_limit(ds, band[0], band[1])
    if raw is not None:
        ds.attrs["source_file"] = path.name
    if cmap is not None and cmap.source:
        ds.attrs["channel_map"] = Path(cmap.source).name
    return ds


def _select(ds: xr.Dataset, names: list[str] | None, source: str) -> xr.Dataset:
    if names is None:
        return ds
    try:
        check_labels("channel", names, [str(v) for v in ds.data_vars])
    except LabelError as exc:
        raise InputError(str(exc), source=source) from exc
    return ds[names]


def _raw_from_recording(ds: xr.Dataset) -> list:
    from .formats import RawChannel

    fs = float(ds.attrs["sampling_rate_hz"])
    t0 = float(ds["time"].values[0])
    return [RawChannel(str(n), np.asarray(v.values, dtype=float), fs, t0,
                       str(v.attrs.get("units", "")), f"channel '{n}'")
            for n, v in ds.data_vars.items()]


def write_recording(
    ds: xr.Dataset,
    path: str | os.PathLike,
    *,
    format: Literal["netcdf", "csv"] | None = None,
) -> None:
    """Write a recording to netCDF (engine ``h5netcdf``) or CSV, atomically.

    The data go to a temporary file in the target's directory, which then replaces the target
    (``os.replace``); a failed write leaves an existing file untouched.

    Parameters
    ----------
    ds : xarray.Dataset
        The recording (see the module docstring).
    path : str or path-like
        Target file; the format follows from the suffix as in :func:`read_recording`.
    format : {"netcdf", "csv"}, optional
        Override the format guessed from the file name.

    Raises
    ------
    InputError
        If ``ds`` is not a valid recording, or a channel name cannot be a CSV header.
    """
    path = Path(path)
    kind = _file_format(path, format)
    problems = recording_problems(ds, f"recording for {path}")
    if problems:
        raise InputError(problems, source=str(path))
    ds = normalised(ds)
    if kind == "netcdf":
        _require_h5py()
        with atomic_path(path) as tmp:
            ds.to_netcdf(tmp, engine="h5netcdf")
        return
    names = [str(n) for n in ds.data_vars]
    bad = [n for n in names if re.search(r"[\[\]\n\r#]", n) or n != n.strip() or not n]
    if bad:
        raise InputError(
            [Problem(n, "a CSV channel name cannot contain [ ] # or newlines, or be padded")
             for n in bad],
            source=str(path),
        )
    header = ["time [s]"] + [
        f"{n} [{ds[n].attrs['units']}]" if ds[n].attrs["units"] else n for n in names
    ]
    data = np.column_stack([ds["time"].values] + [ds[n].values for n in names])
    with atomic_path(path) as tmp, open(tmp, "x", newline="", encoding="utf-8") as fh:
        csv.writer(fh, lineterminator="\n").writerow(header)
        np.savetxt(fh, data, delimiter=",", fmt="%.17g")


