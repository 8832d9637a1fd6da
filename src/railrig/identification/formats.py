"""Test-data file formats, read and written through the libraries made for them.

=============================  ==============================  ==============================
format                         read                            write
=============================  ==============================  ==============================
UFF/UNV 58, 58b                time histories (``pyuff``)      time histories, FRFs,
                                                               coherences (58), geometry
                                                               (15, 2411), trace lines (82),
                                                               units (164)
UFF/UNV 55                     mode shapes (:func:`read_modes`) mode shapes
ASAM MDF 3/4                   every channel (``asammdf``)     time histories (MDF 4)
TDMS                           every channel (``npTDMS``)      —
MATLAB .mat v5 / v7.3          ``scipy.io`` / ``mat73``        v5 (``scipy.io.savemat``)
=============================  ==============================  ==============================

A file is read into :class:`RawChannel` objects: the values as written, with their own rate,
start time and unit.  A channel map (:mod:`railrig.identification.channelmap`) then selects, scales,
converts
and aligns them into a recording (:mod:`railrig.identification.recordings`).

Channel names
-------------
* UFF 58: the response entity name if the file gives one (10 characters in the format; when
  record 1 starts with a 10-character name, record 1 gives the full name), else
  ``"<node>:<direction>"`` (e.g. ``"12:+Z"``); every channel also answers to
  ``"dataset <n>"`` (n = 1-based position of the dataset in the file) and to
  ``"<node>:<direction>"``.
* MDF: the channel name (``"<name>@<group>"`` when a name occurs in several groups).
* TDMS: ``"<group>/<channel>"``, and the channel name alone when it is unique in the file.
* MATLAB: each numeric vector variable as long as the time vector ``time`` (or ``t``); units
  from an optional struct ``units`` with one string field per channel.  Instead of ``time``
  a scalar ``sampling_rate_hz`` (or ``fs``) may give the rate, starting at 0 s.

UFF direction codes (dataset 58, record 6): 1..3 = +X, +Y, +Z translation, 4..6 = +RX, +RY,
+RZ rotation, negative for the negative direction, 0 = scalar.  Function types (record 1):
1 time response, 4 frequency response function, 6 coherence, 9 power spectral density.
Source: the Universal File Format dataset descriptions (SDRC I-DEAS, "Universal Dataset
Number 58", "55", "15", "2411", "82", "164"), as implemented by pyuff.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ..errors import InputError, Problem
from ..io import atomic_path

__all__ = [
    "FORMATS",
    "RawChannel",
    "detect_format",
    "read_channels",
    "read_modes",
    "read_frf",
    "write_uff_time",
    "write_uff_frf",
    "write_uff_modes",
    "write_uff_results",
    "frf_sets",
    "mode_sets",
    "write_mdf",
    "write_mat",
    "write_recording_as",
    "write_state_space_mat",
    "write_matrices_mat",
]

#: The formats :func:`read_channels` knows, besides netCDF and CSV.
FORMATS: tuple[str, ...] = ("uff", "mdf", "tdms", "mat")

SUFFIXES = {".uff": "uff", ".unv": "uff", ".mf4": "mdf", ".mdf": "mdf", ".mf3": "mdf",
             ".dat": "mdf", ".tdms": "tdms", ".mat": "mat"}
DIRECTIONS = {0: "", 1: "+X", 2: "+Y", 3: "+Z", 4: "+RX", 5: "+RY", 6: "+RZ",
               -1: "-X", -2: "-Y", -3: "-Z", -4: "-RX", -5: "-RY", -6: "-RZ"}
DIRECTION_CODES = {v: k for k, v in DIRECTIONS.items() if v}
#: Relative spread of time steps above which a channel is not uniformly sampled.
_UNIFORM_TOLERANCE = 1e-6


@dataclass(frozen=True, eq=False)
class RawChannel:
    """One channel as the file holds it.

    Parameters
    ----------
    name : str
        The channel's name in the file (see the module docstring).
    values : numpy.ndarray, shape (n,)
        Samples in ``unit``, as written.
    rate_hz : float
        Sampling rate (Hz).
    start_s : float
        Time of the first sample (s).
    unit : str
        Unit as the file writes it (``""`` when the file gives none).
    source : str
        Where in the file it came from, e.g. ``"dataset 3"`` or ``"group 'G'"``.
    aliases : tuple of str
        Other names the channel answers to.
    """

    name: str
    values: np.ndarray
    rate_hz: float
    start_s: float = 0.0
    unit: str = ""
    source: str = ""
    aliases: tuple[str, ...] = ()
    attrs: dict[str, Any] = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        return int(self.values.shape[0])

    @property
    def duration_s(self) -> float:
        """Record length n / rate (s)."""
        return self.n_samples / self.rate_hz


# ----------------------------------------------------------------------------- detection
def detect_format(path: str | os.PathLike, format: str | None = None) -> str:
    """The format of a file: ``format`` if given, else from its first bytes, else its suffix.

    Returns one of ``"uff"``, ``"mdf"``, ``"tdms"``, ``"mat"``, ``"netcdf"``, ``"csv"``.

    Raises
    ------
    InputError
        If the format cannot be told (naming the file and the formats known).
    """
    known = FORMATS + ("netcdf", "csv")
    path = Path(path)
    if format is not None:
        if format not in known:
            raise InputError(f"unknown format {format!r}; expected one of {', '.join(known)}",
                             source=str(path))
        return format
    with open(path, "rb") as fh:
        head = fh.read(512)
    if head.startswith(b"MDF "):
        return "mdf"
    if head.startswith(b"TDSm"):
        return "tdms"
    if head.startswith(b"MATLAB 5.0 MAT-file") or head.startswith(b"MATLAB 7.3 MAT-file"):
        return "mat"
    if head.startswith(b"\x89HDF") or head.startswith(b"CDF"):
        return "netcdf"
    stripped = head.lstrip()
    if stripped.startswith(b"-1") and head[:6].strip() == b"-1":
        return "uff"
    suffix = path.suffix.lower()
    if suffix in SUFFIXES:
        return SUFFIXES[suffix]
    if suffix in (".nc", ".nc4", ".netcdf", ".h5", ".hdf5"):
        return "netcdf"
    if suffix in (".csv", ".txt"):
        return "csv"
    raise InputError(
        f"cannot tell the file format from the content or the suffix '{path.suffix}'; "
        f"expected one of {', '.join(known)} (or pass the format)", source=str(path))


def _uniform_rate(time: np.ndarray, source: str, where: str) -> tuple[float, float]:
    """(rate Hz, start s) of a uniformly sampled time vector, or a InputError."""
    time = np.asarray(time, dtype=float)
    if time.size < 2:
        raise InputError([Problem(where, f"needs at least 2 samples, got {time.size}", source)])
    step = np.diff(time)
    mean = (time[-1] - time[0]) / (time.size - 1)
    if not mean > 0:
        raise InputError([Problem(where, "time stamps are not increasing", source)])
    worst = float(np.max(np.abs(step - mean)))
    allowed = _UNIFORM_TOLERANCE * mean + 8 * np.finfo(float).eps * float(np.max(np.abs(time)))
    if worst > allowed:
        raise InputError([Problem(
            where, f"time stamps are not uniformly sampled (a step deviates by "
            f"{worst / mean:.3g} of the mean step {mean:.6g} s); resample it first", source)])
    return 1.0 / mean, float(time[0])


# ----------------------------------------------------------------------------- reading
def read_channels(path: str | os.PathLike, format: str | None = None) -> list[RawChannel]:
    """Every time-history channel of a UFF, MDF, TDMS or MATLAB file.

    Parameters
    ----------
    path : str or path-like
    format : {"uff", "mdf", "tdms", "mat"}, optional
        Override the format told from the content and suffix.

    Returns
    -------
    list of RawChannel

    Raises
    ------
    InputError
        If the file cannot be read as that format or holds no time history; the message
        names the file and the dataset/channel.
    FileNotFoundError
        If there is no such file.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such file: {path}")
    kind = detect_format(path, format)
    readers = {"uff": _read_uff, "mdf": _read_mdf, "tdms": _read_tdms, "mat": _read_mat}
    if kind not in readers:
        raise InputError(f"{kind} files are read by railrig.read_recording, not as raw "
                         "channels", source=str(path))
    channels = readers[kind](path)
    if not channels:
        raise InputError(f"no time-history channel found in this {kind} file",
                         source=str(path))
    return channels


def _uff_sets(path: Path) -> list[dict]:
    import pyuff

    try:
        uff = pyuff.UFF(str(path))
        types = list(uff.get_set_types())
    except Exception as exc:  # pyuff raises bare Exceptions for malformed files
        raise InputError(f"cannot be read as UFF/UNV: {exc}", source=str(path)) from exc
    sets = []
    for k, kind in enumerate(types):
        try:
            sets.append(uff.read_sets(k))
        except Exception as exc:  # pyuff raises bare Exceptions for malformed datasets
            raise InputError([Problem(f"dataset {k + 1} (type {int(kind)})",
                                      f"cannot be read as UFF: {exc}", str(path))],
                             source=str(path)) from exc
    return sets


def _label(value: Any) -> str:
    text = str(value or "").strip()
    return "" if text.upper() == "NONE" else text


def _read_uff(path: Path) -> list[RawChannel]:
    source = str(path)
    out: list[RawChannel] = []
    for number, ds in enumerate(_uff_sets(path), start=1):
        if int(ds.get("type", 0)) != 58 or int(ds.get("func_type", -1)) != 1:
            continue
        where = f"dataset {number}"
        data = np.asarray(ds["data"])
        if np.iscomplexobj(data):
            raise InputError([Problem(where, "a time response (function type 1) must be "
                                      "real, the file has complex values", source)])
        if int(ds.get("abscissa_spacing", 1)) == 1:
            inc = float(ds["abscissa_inc"])
            if not inc > 0:
                raise InputError([Problem(where, f"abscissa increment must be > 0 s, got "
                                          f"{inc!r}", source)])
            rate, start = 1.0 / inc, float(ds.get("abscissa_min", 0.0))
        else:
            rate, start = _uniform_rate(np.asarray(ds["x"]), source, where)
        node, direction = int(ds.get("rsp_node", 0)), int(ds.get("rsp_dir", 0))
        point = f"{node}:{DIRECTIONS.get(direction, str(direction))}"
        name = _label(ds.get("rsp_ent_name")) or point
        described = _label(ds.get("id1"))
        if len(name) == 10 and described.startswith(name):
            name = described  # entity names have 10 characters; record 1 holds the full one
        unit = _label(ds.get("ordinate_axis_units_lab"))
        out.append(RawChannel(
            name, data.astype(float), rate, start, unit, where,
            aliases=(where, point), attrs={"node": node, "direction": direction,
                                           "description": _label(ds.get("id1"))}))
    return out


def _read_mdf(path: Path) -> list[RawChannel]:
    from asammdf import MDF

    source = str(path)
    if path.stat().st_size < 64:
        raise InputError(f"cannot be read as ASAM MDF: {path.stat().st_size} bytes, shorter "
                         "than the 64-byte identification block", source=source)
    try:
        mdf = MDF(str(path))
    except Exception as exc:  # asammdf raises several unrelated types for a bad file
        raise InputError(f"cannot be read as ASAM MDF: {exc}", source=source) from exc
    out: list[RawChannel] = []
    try:
        names: dict[str, int] = {}
        entries = []
        for g, group in enumerate(mdf.groups):
            master = mdf.masters_db.get(g)
            for c, ch in enumerate(group.channels):
                if c == master or not ch.name or ch.name in ("time", "t"):
                    continue
                entries.append((g, c, ch.name))
                names[ch.name] = names.get(ch.name, 0) + 1
        for g, c, name in entries:
            where = f"channel '{name}' (group {g})"
            signal = mdf.get(name, group=g, index=c)
            values = np.asarray(signal.samples)
            if values.ndim != 1 or not np.issubdtype(values.dtype, np.number):
                continue  # arrays, byte arrays and text channels are not time histories
            rate, start = _uniform_rate(np.asarray(signal.timestamps), source, where)
            full = name if names[name] == 1 else f"{name}@{g}"
            out.append(RawChannel(full, values.astype(float), rate, start,
                                  str(signal.unit or ""), where,
                                  aliases=(f"{name}@{g}",) if full == name else ()))
    finally:
        mdf.close()
    return out


def _read_tdms(path: Path) -> list[RawChannel]:
    from nptdms import TdmsFile

    source = str(path)
    try:
        tdms = TdmsFile.read(str(path))
    except Exception as exc:  # npTDMS raises ValueError, KeyError, struct.error, ...
        raise InputError(f"cannot be read as TDMS: {exc}", source=source) from exc
    counts: dict[str, int] = {}
    for group in tdms.groups():
        for ch in group.channels():
            counts[ch.name] = counts.get(ch.name, 0) + 1
    out: list[RawChannel] = []
    for group in tdms.groups():
        for ch in group.channels():
            where = f"channel '{ch.name}' in group '{group.name}'"
            values = np.asarray(ch[:])
            if values.ndim != 1 or not np.issubdtype(values.dtype, np.number):
                continue
            props = ch.properties
            if "wf_increment" not in props:
                raise InputError([Problem(where, "has no wf_increment property (the sample "
                                          "interval, s); expected a waveform channel", source)])
            inc = float(props["wf_increment"])
            if not inc > 0:
                raise InputError([Problem(where, f"wf_increment must be > 0 s, got {inc!r}",
                                          source)])
            unit = str(props.get("unit_string", props.get("NI_UnitDescription", "")) or "")
            full = f"{group.name}/{ch.name}"
            aliases = (ch.name,) if counts[ch.name] == 1 else ()
            out.append(RawChannel(full, values.astype(float), 1.0 / inc,
                                  float(props.get("wf_start_offset", 0.0)), unit, where,
                                  aliases=aliases))
    return out


def _mat_variables(path: Path) -> dict[str, Any]:
    source = str(path)
    with open(path, "rb") as fh:
        head = fh.read(128)
    if head.startswith(b"MATLAB 7.3") or head[:8] == b"\x89HDF\r\n\x1a\n":
        import mat73

        try:
            return dict(mat73.loadmat(str(path)))
        except Exception as exc:  # mat73/h5py raise OSError, TypeError, KeyError, ...
            raise InputError(f"cannot be read as MATLAB v7.3: {exc}", source=source) from exc
    import scipy.io

    try:
        raw = scipy.io.loadmat(str(path), squeeze_me=True, simplify_cells=True)
    except (ValueError, TypeError, OSError, RuntimeError) as exc:  # scipy refuses v7.3 so
        raise InputError(f"cannot be read as MATLAB v5: {exc}", source=source) from exc
    return {k: v for k, v in raw.items() if not k.startswith("__")}


def _read_mat(path: Path) -> list[RawChannel]:
    source = str(path)
    variables = _mat_variables(path)
    time_name = next((n for n in ("time", "t") if n in variables), None)
    if time_name is not None:
        time = np.asarray(variables[time_name], dtype=float).ravel()
        rate, start = _uniform_rate(time, source, time_name)
        n = time.size
    else:
        rate_name = next((n for n in ("sampling_rate_hz", "fs") if n in variables), None)
        if rate_name is None:
            raise InputError(
                "no time vector: expected a variable 'time' (or 't', s) or a scalar "
                "'sampling_rate_hz' (or 'fs', Hz)", source=source)
        rate, start, n = float(np.asarray(variables[rate_name]).ravel()[0]), 0.0, None
    units = variables.get("units", {})
    units = units if isinstance(units, Mapping) else {}
    skip = {time_name, "units", "sampling_rate_hz", "fs"}
    out: list[RawChannel] = []
    for name, value in variables.items():
        if name in skip:
            continue
        arr = np.asarray(value)
        if arr.ndim == 2 and 1 in arr.shape:
            arr = arr.ravel()
        if arr.ndim != 1 or not np.issubdtype(arr.dtype, np.number) or arr.size < 2:
            continue
        if n is not None and arr.size != n:
            continue
        if np.iscomplexobj(arr):
            raise InputError([Problem(name, "a channel must be real, the file has complex "
                                      "values", source)])
        out.append(RawChannel(name, arr.astype(float), rate, start, str(units.get(name, "")),
                              f"variable '{name}'"))
    return out


# ----------------------------------------------------------------------------- modes, FRFs
def read_modes(path: str | os.PathLike) -> xr.Dataset:
    """Mode shapes from the UFF 55 datasets of a file.

    Returns
    -------
    xarray.Dataset
        ``frequency`` [mode] (Hz), ``damping_ratio`` [mode] (1; NaN when the file gives
        none), ``shape`` [mode, channel] (complex, as written), coordinate ``channel`` named
        ``"<node>:<direction>"`` and ``mode`` numbered from 1.  Frequencies come from record
        7 (real modes: the frequency; complex modes: the eigenvalue λ, f = |λ|/2π,
        ζ = −Re λ/|λ|).

    Raises
    ------
    InputError
        If the file holds no UFF 55 dataset, or the modes give different node sets.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such file: {path}")
    source = str(path)
    freqs, damps, shapes, dofs = [], [], [], None
    for number, ds in enumerate(_uff_sets(path), start=1):
        if int(ds.get("type", 0)) != 55:
            continue
        nodes = np.asarray(ds["node_nums"]).astype(int)
        n_per = int(ds.get("n_data_per_node", 3))
        these = [f"{node}:{DIRECTIONS[d]}" for node in nodes for d in range(1, n_per + 1)]
        columns = [np.asarray(ds[f"r{d}"]) for d in range(1, n_per + 1)]
        vector = np.column_stack(columns).ravel()
        if dofs is None:
            dofs = these
        elif these != dofs:
            raise InputError([Problem(f"dataset {number}", "mode shape has other nodes or "
                                      "directions than the first mode of the file", source)])
        if "eig" in ds:
            lam = complex(ds["eig"])
            freqs.append(abs(lam) / (2 * np.pi))
            damps.append(-lam.real / abs(lam) if abs(lam) > 0 else float("nan"))
        else:
            freqs.append(float(ds.get("freq", float("nan"))))
            visc = float(ds.get("modal_damp_vis", 0.0) or 0.0)
            damps.append(visc if visc > 0 else float("nan"))
        shapes.append(vector.astype(complex))
    if not shapes:
        raise InputError("no UFF 55 (data at nodes) dataset in the file", source=source)
    n = len(shapes)
    return xr.Dataset(
        {"frequency": ("mode", np.asarray(freqs), {"units": "Hz"}),
         "damping_ratio": ("mode", np.asarray(damps), {"units": "1"}),
         "shape": (("mode", "channel"), np.vstack(shapes), {"units": "1"})},
        coords={"mode": np.arange(1, n + 1), "channel": dofs},
        attrs={"source": source},
    )


def read_frf(path: str | os.PathLike) -> xr.Dataset:
    """Frequency response functions (UFF 58, function type 4) and coherences (type 6).

    Returns
    -------
    xarray.Dataset
        ``H`` [output, input, frequency] (complex, the file's units) and, if present,
        ``ordinary_coherence`` [output, input, frequency]; ``output`` / ``input`` named
        ``"<node>:<direction>"`` (or the entity name written); ``frequency`` (Hz).
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such file: {path}")
    source = str(path)
    entries: dict[str, dict[tuple[str, str], np.ndarray]] = {"H": {}, "ordinary_coherence": {}}
    freq = None
    units: dict[str, str] = {}
    for number, ds in enumerate(_uff_sets(path), start=1):
        if int(ds.get("type", 0)) != 58 or int(ds.get("func_type", -1)) not in (4, 6):
            continue
        key = "H" if int(ds["func_type"]) == 4 else "ordinary_coherence"
        out_name = _label(ds.get("rsp_ent_name")) or (
            f"{int(ds['rsp_node'])}:{DIRECTIONS.get(int(ds['rsp_dir']), '')}")
        in_name = _label(ds.get("ref_ent_name")) or (
            f"{int(ds['ref_node'])}:{DIRECTIONS.get(int(ds['ref_dir']), '')}")
        f = np.asarray(ds["x"], dtype=float)
        if freq is None:
            freq = f
        elif f.shape != freq.shape or not np.allclose(f, freq, rtol=1e-9, atol=0):
            raise InputError([Problem(f"dataset {number}", "frequency axis differs from the "
                                      "first FRF of the file", source)])
        entries[key][(out_name, in_name)] = np.asarray(ds["data"])
        if key == "H":
            units[out_name + "/" + in_name] = _label(ds.get("ordinate_axis_units_lab"))
    if not entries["H"]:
        raise InputError("no UFF 58 frequency response function (function type 4) in the file",
                         source=source)
    outputs = list(dict.fromkeys(k[0] for k in entries["H"]))
    inputs = list(dict.fromkeys(k[1] for k in entries["H"]))
    variables = {}
    for key, table in entries.items():
        if not table:
            continue
        arr = np.full((len(outputs), len(inputs), freq.size), np.nan,
                      dtype=complex if key == "H" else float)
        for (o, i), values in table.items():
            if o in outputs and i in inputs:
                arr[outputs.index(o), inputs.index(i)] = values if key == "H" else values.real
        variables[key] = (("output", "input", "frequency"), arr)
    out = xr.Dataset(variables, coords={"output": outputs, "input": inputs,
                                        "frequency": ("frequency", freq, {"units": "Hz"})},
                     attrs={"source": source})
    out["H"].attrs["units_by_pair"] = ";".join(f"{k}={v}" for k, v in units.items())
    return out


# ----------------------------------------------------------------------------- writing
def _write_uff(path: str | os.PathLike, sets: Sequence[dict]) -> None:
    import pyuff

    path = Path(path)
    with atomic_path(path) as tmp:
        uff = pyuff.UFF(str(tmp))
        uff.write_sets(list(sets), mode="overwrite")


def _units_164() -> dict:
    import pyuff

    # units code 1 = SI (meter, newton, kelvin), scale factors 1 (dataset 164)
    return pyuff.prepare_164(units_code=1, units_description="SI", temp_mode=2, length=1.0,
                             force=1.0, temp=1.0, temp_offset=273.15, return_full_dict=True)


#: Unit exponents of dataset 58 records 7-10: zero, the labels carry the units.
_EXPONENTS = {f"{axis}_{q}_unit_exp": 0 for axis in ("abscissa", "ordinate", "orddenom",
                                                      "z_axis")
              for q in ("len", "force", "temp")}


def _point_code(name: str, points: Mapping[str, tuple[int, int]] | None) -> tuple[int, int]:
    if points and name in points:
        return points[name]
    return 0, 0


def write_uff_time(recording: xr.Dataset, path: str | os.PathLike, *,
                   points: Mapping[str, tuple[int, int]] | None = None) -> None:
    """Write every channel of a recording as a UFF 58 time response (function type 1).

    Parameters
    ----------
    recording : xarray.Dataset
        A recording (:mod:`railrig.identification.recordings`).
    path : str or path-like
        Target ``.uff`` file, written atomically.
    points : mapping of str to (int, int), optional
        (node, direction code) of each channel; default (0, 0), a scalar channel.
    """
    import pyuff

    time = np.asarray(recording["time"].values, dtype=float)
    step = (time[-1] - time[0]) / (time.size - 1)
    sets = [_units_164()]
    for name, var in recording.data_vars.items():
        node, direction = _point_code(str(name), points)
        sets.append(pyuff.prepare_58(
            binary=1, byte_ordering=1, fp_format=2, id1=str(name),
            id2=str(var.attrs.get("kind", "NONE") or "NONE"),
            id3="NONE", id4="NONE", id5="NONE", func_type=1, ver_num=0, load_case_id=0,
            rsp_ent_name=str(name), rsp_node=node, rsp_dir=direction, ref_ent_name="NONE",
            ref_node=0, ref_dir=0, ord_data_type=4, num_pts=time.size, abscissa_spacing=1,
            abscissa_min=float(time[0]), abscissa_inc=step, z_axis_value=0.0,
            abscissa_spec_data_type=17, abscissa_axis_units_lab="s",
            ordinate_spec_data_type=0, ordinate_axis_units_lab=str(var.attrs.get("units", "")),
            orddenom_spec_data_type=0, orddenom_axis_units_lab="NONE",
            z_axis_spec_data_type=0, z_axis_axis_units_lab="NONE",
            data=np.asarray(var.values, dtype=float), x=time, return_full_dict=True,
            **_EXPONENTS))
    _write_uff(path, sets)


def write_uff_frf(estimate: xr.Dataset, path: str | os.PathLike, *,
                  points: Mapping[str, tuple[int, int]] | None = None,
                  geometry: Mapping[int, Sequence[float]] | None = None,
                  lines: Sequence[Sequence[int]] = (),
                  geometry_dataset: int = 2411) -> None:
    """Write FRFs (and ordinary coherences) as UFF 58, with geometry and trace lines.

    Parameters
    ----------
    estimate : xarray.Dataset
        ``H`` [output, input, frequency] (complex) and optionally ``ordinary_coherence``
        (as from :func:`railrig.identification.spectral.estimate`); NaN bins are written as 0.
    path : str or path-like
        Target file, written atomically.
    points : mapping of channel name to (node, direction code), optional
        Where each output and input sits, so other modal tools can draw the shapes.
    geometry : mapping of node number to (x, y, z) (m), optional
        Node coordinates, written as dataset 2411 (or 15 with ``geometry_dataset=15``).
    lines : sequence of sequences of int
        Trace lines (dataset 82), each a node sequence.
    """
    sets = [_units_164()] + _geometry_sets(geometry, lines, geometry_dataset)
    _write_uff(path, sets + frf_sets(estimate, points))


def frf_sets(estimate: xr.Dataset, points: Mapping[str, tuple[int, int]] | None = None
             ) -> list[dict]:
    """The UFF 58 datasets (pyuff dicts) of the FRFs and coherences of an estimate."""
    import pyuff

    if "H" not in estimate:
        raise InputError("the estimate has no variable 'H' (frequency response)")
    freq = np.asarray(estimate["frequency"].values, dtype=float)
    sets: list[dict] = []
    for key, func in (("H", 4), ("ordinary_coherence", 6)):
        if key not in estimate:
            continue
        var = estimate[key].transpose("output", "input", "frequency")
        for o in var["output"].values:
            for i in var["input"].values:
                values = np.nan_to_num(np.asarray(var.sel(output=o, input=i).values))
                rn, rd = _point_code(str(o), points)
                fn, fd = _point_code(str(i), points)
                sets.append(pyuff.prepare_58(
                    binary=0, id1=f"{key} {o}/{i}", id2="railrig", id3="NONE", id4="NONE",
                    id5="NONE", func_type=func, ver_num=0, load_case_id=0,
                    rsp_ent_name=str(o), rsp_node=rn, rsp_dir=rd, ref_ent_name=str(i),
                    ref_node=fn, ref_dir=fd, ord_data_type=6 if func == 4 else 4,
                    num_pts=freq.size, abscissa_spacing=0, abscissa_min=float(freq[0]),
                    abscissa_inc=float(freq[1] - freq[0]) if freq.size > 1 else 0.0,
                    z_axis_value=0.0, abscissa_spec_data_type=18,
                    abscissa_axis_units_lab="Hz", ordinate_spec_data_type=0,
                    ordinate_axis_units_lab=str(var.attrs.get("units", "")),
                    orddenom_spec_data_type=0, orddenom_axis_units_lab="NONE",
                    z_axis_spec_data_type=0, z_axis_axis_units_lab="NONE",
                    data=values.astype(complex) if func == 4 else values.real.astype(float),
                    x=freq, return_full_dict=True, **_EXPONENTS))
    return sets


def _geometry_sets(geometry, lines, dataset: int) -> list[dict]:
    import pyuff

    sets: list[dict] = []
    if geometry:
        nodes = sorted(geometry)
        xyz = np.asarray([geometry[n] for n in nodes], dtype=float)
        prepare = pyuff.prepare_2411 if dataset == 2411 else pyuff.prepare_15
        ones = np.ones(len(nodes), dtype=int)
        sets.append(prepare(node_nums=np.asarray(nodes, dtype=int), def_cs=0 * ones,
                            disp_cs=0 * ones, color=ones,
                            x=xyz[:, 0], y=xyz[:, 1], z=xyz[:, 2], return_full_dict=True))
    for k, line in enumerate(lines, start=1):
        sets.append(pyuff.prepare_82(trace_num=k, n_nodes=len(line), color=1, id=f"line {k}",
                                     nodes=np.asarray(line, dtype=int),
                                     return_full_dict=True))
    return sets


def write_uff_modes(modes: xr.Dataset, path: str | os.PathLike, *,
                    geometry: Mapping[int, Sequence[float]] | None = None,
                    lines: Sequence[Sequence[int]] = ()) -> None:
    """Write mode shapes as UFF 55 (complex eigenvalue modes, 3 values per node).

    The format prints values as E13.5: six significant digits.

    Parameters
    ----------
    modes : xarray.Dataset
        ``frequency`` [mode] (Hz), ``damping_ratio`` [mode] (1), ``shape`` [mode, channel]
        with ``channel`` named ``"<node>:<direction>"`` (direction ``+X``, ``+Y``, ``+Z``), as
        from :func:`read_modes`, :func:`railrig.identification.correlation.model_modes` or
        :func:`railrig.identification.oma.ssi_cov`.
    path : str or path-like
        Target file, written atomically.
    geometry, lines
        As for :func:`write_uff_frf`.
    """
    sets = [_units_164()] + _geometry_sets(geometry, lines, 2411)
    _write_uff(path, sets + mode_sets(modes))


def write_uff_results(path: str | os.PathLike, *, estimate: xr.Dataset | None = None,
                      modes: xr.Dataset | None = None,
                      points: Mapping[str, tuple[int, int]] | None = None,
                      geometry: Mapping[int, Sequence[float]] | None = None,
                      lines: Sequence[Sequence[int]] = ()) -> None:
    """One UFF file with units (164), geometry (2411), trace lines (82), modes (55) and FRFs
    (58): what a modal tool needs to animate the shapes and show the FRFs."""
    sets = [_units_164()] + _geometry_sets(geometry, lines, 2411)
    if modes is not None:
        sets += mode_sets(modes)
    if estimate is not None:
        sets += frf_sets(estimate, points)
    _write_uff(path, sets)


def mode_sets(modes: xr.Dataset) -> list[dict]:
    """The UFF 55 datasets (pyuff dicts) of mode shapes (see :func:`write_uff_modes`)."""
    import pyuff

    dofs = [str(d) for d in modes["channel"].values]
    parsed = []
    for d in dofs:
        node, _, direction = d.partition(":")
        if direction.lstrip("+-") not in ("X", "Y", "Z") or not node.isdigit():
            raise InputError([Problem(f"channel '{d}'", "UFF 55 needs channels named "
                                      "'<node>:+X|+Y|+Z' (or -X, -Y, -Z); give the sensor "
                                      "points a node number and direction")])
        code = DIRECTION_CODES[direction if direction[0] in "+-" else "+" + direction]
        parsed.append((int(node), code))
    nodes = sorted({p[0] for p in parsed})
    sets: list[dict] = []
    shape = np.asarray(modes["shape"].transpose("mode", "channel").values, dtype=complex)
    for k in range(shape.shape[0]):
        r = np.zeros((3, len(nodes)), dtype=complex)
        for j, (node, code) in enumerate(parsed):
            # a sensor along the negative axis measures minus the component along it
            r[abs(code) - 1, nodes.index(node)] = np.sign(code) * shape[k, j]
        f = float(modes["frequency"].values[k])
        zeta = float(np.nan_to_num(modes["damping_ratio"].values[k]))
        wn = 2 * np.pi * f
        lam = complex(-zeta * wn, wn * math.sqrt(max(1 - zeta * zeta, 0.0)))
        dataset = pyuff.prepare_55(
            id1=f"mode {k + 1}", id2="railrig", id3="NONE", id4="NONE", id5="NONE",
            model_type=1, analysis_type=3, data_ch=2, spec_data_type=8, data_type=5,
            n_data_per_node=3, r1=r[0], r2=r[1], r3=r[2], load_case=1, mode_n=k + 1,
            eig=lam, modal_a=0j, modal_b=0j, node_nums=np.asarray(nodes, dtype=int),
            return_full_dict=True)
        # pyuff counts a record as six values per node when the keys r4..r6 exist at all
        for key in ("r4", "r5", "r6"):
            dataset.pop(key, None)
        sets.append(dataset)
    return sets


def write_mdf(recording: xr.Dataset, path: str | os.PathLike) -> None:
    """Write a recording as ASAM MDF 4 (``asammdf``), one channel group, atomically."""
    from asammdf import MDF, Signal

    time = np.asarray(recording["time"].values, dtype=float)
    signals = [Signal(np.asarray(v.values, dtype=float), time, name=str(n),
                      unit=str(v.attrs.get("units", "")))
               for n, v in recording.data_vars.items()]
    mdf = MDF(version="4.10")
    mdf.append(signals, comment="railrig recording")
    with atomic_path(path) as tmp:
        mdf.save(str(tmp), overwrite=True)
    mdf.close()


def write_mat(path: str | os.PathLike, variables: Mapping[str, Any]) -> None:
    """Write MATLAB v5 variables (``scipy.io.savemat``) atomically."""
    import scipy.io

    with atomic_path(path) as tmp, open(tmp, "xb") as fh:
        scipy.io.savemat(fh, dict(variables), do_compression=True, oned_as="column")


def write_recording_as(recording: xr.Dataset, path: str | os.PathLike,
                       format: str | None = None) -> None:
    """Write a recording as UFF 58 (``.uff``/``.unv``), MDF 4 (``.mf4``) or MATLAB (``.mat``).

    MATLAB: ``time`` (s), one vector per channel and a struct ``units``.
    """
    kind = format or SUFFIXES.get(Path(path).suffix.lower())
    if kind == "uff":
        write_uff_time(recording, path)
    elif kind == "mdf":
        write_mdf(recording, path)
    elif kind == "mat":
        variables: dict[str, Any] = {"time": np.asarray(recording["time"].values)}
        for n, v in recording.data_vars.items():
            variables[str(n)] = np.asarray(v.values)
        variables["units"] = {str(n): str(v.attrs.get("units", ""))
                              for n, v in recording.data_vars.items()}
        write_mat(path, variables)
    else:
        raise InputError(f"cannot write a recording as {kind or Path(path).suffix!r}; "
                         "expected .uff, .unv, .mf4 or .mat", source=str(path))


def _cellstr(names) -> np.ndarray:
    out = np.empty((len(names), 1), dtype=object)
    for k, n in enumerate(names):
        out[k, 0] = str(n)
    return out


def write_state_space_mat(system, path: str | os.PathLike) -> None:
    """Write a state-space system as MATLAB v5: ``A``, ``B``, ``C``, ``D``, ``D1`` and names.

    Variables: the matrices (SI), ``state_names``, ``input_names``, ``output_names``,
    ``input_units``, ``output_units`` (cell arrays of char), ``name`` and
    ``equations = 'dx/dt = A x + B u, y = C x + D u + D1 du/dt'``.  In MATLAB
    ``ss(A, B, C, D)`` is the system when ``D1`` is all zero.
    """
    write_mat(path, {
        "A": system.A, "B": system.B, "C": system.C, "D": system.D, "D1": system.D1,
        "state_names": _cellstr(system.states), "input_names": _cellstr(system.inputs),
        "output_names": _cellstr(system.outputs),
        "input_units": _cellstr(system.input_units),
        "output_units": _cellstr(system.output_units), "name": system.name,
        "equations": "dx/dt = A x + B u, y = C x + D u + D1 du/dt"})


def write_matrices_mat(matrices, path: str | os.PathLike) -> None:
    """Write the second-order matrices as MATLAB v5.

    ``M q'' + B q' + C q = P u + Q u'`` in independent coordinates (the reduced matrices
    of :class:`railrig.equations.assembly.Matrices`): ``mass``, ``damping``, ``stiffness``,
    ``input_matrix`` (P), ``input_rate_matrix`` (Q), ``dof_names`` and ``input_names``.
    """
    red = matrices.reduced
    write_mat(path, {
        "mass": np.asarray(red.mass), "damping": np.asarray(red.damping),
        "stiffness": np.asarray(red.stiffness), "input_matrix": np.asarray(red.input_matrix),
        "input_rate_matrix": np.asarray(red.input_rate_matrix),
        "dof_names": _cellstr(red.dofs), "input_names": _cellstr(matrices.inputs),
        "equations": "mass q'' + damping q' + stiffness q = input_matrix u + "
                     "input_rate_matrix du/dt"})
