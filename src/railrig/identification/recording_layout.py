"""The recording layout: what a recording is, its checks, and how one is built from arrays.

A recording is an :class:`xarray.Dataset` with

* the coordinate ``time`` (s): float, strictly increasing and uniformly sampled;
* one data variable per channel, dims ``("time",)``, real and finite, with the attributes

  - ``units`` (str): the channel's unit, e.g. ``"m/s^2"``; ``""`` when unknown;
  - ``kind`` (str, optional): ``"input"`` (measured excitation), ``"output"`` (measured
    response) or ``"drive"`` (the command/reference signal sent to an actuator);

* the dataset attribute ``sampling_rate_hz`` (Hz), equal to the reciprocal of the time step.

:func:`recording_problems` lists what is wrong with a dataset (all at once),
:func:`recording_from_arrays` builds one from arrays.  The files are read and written by
:mod:`railrig.identification.recordings`; the measured ones are pre-processed into this layout by
:mod:`railrig.identification.preprocess`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import xarray as xr

from ..errors import InputError, Problem, check_labels

__all__ = [
    "KINDS",
    "TIME_UNITS",
    "recording_problems",
    "recording_from_arrays",
    "normalised",
]

#: The allowed values of a channel's ``kind`` attribute.
KINDS: tuple[str, ...] = ("input", "output", "drive")
#: The spellings of the time unit accepted in files (the layout's time is in s).
TIME_UNITS: tuple[str, ...] = ("s", "second", "seconds")

_EPS = float(np.finfo(float).eps)

ArrayLike = Any  # numpy.typing.ArrayLike, kept light for the docs


def _problem(message: str, source: str | None, path: str = "") -> Problem:
    return Problem(path, message, source)


def _check_time(time: np.ndarray, source: str | None, tolerance: float) -> list[Problem]:
    """Problems with a time vector (s): 1-D, finite, increasing, uniformly sampled."""
    if time.ndim != 1:
        return [_problem(f"time must be one-dimensional, got shape {time.shape}", source, "time")]
    if time.size < 2:
        return [_problem(f"time needs at least 2 samples, got {time.size}", source, "time")]
    if not np.all(np.isfinite(time)):
        bad = int(np.flatnonzero(~np.isfinite(time))[0])
        return [_problem(f"time is not finite at sample {bad}", source, "time")]
    step = np.diff(time)
    if np.any(step <= 0):
        bad = int(np.flatnonzero(step <= 0)[0])
        return [
            _problem(
                f"time is not strictly increasing: t[{bad}] = {time[bad]!r} s, "
                f"t[{bad + 1}] = {time[bad + 1]!r} s",
                source,
                "time",
            )
        ]
    mean_step = (time[-1] - time[0]) / (time.size - 1)
    deviation = np.abs(step - mean_step)
    worst = int(np.argmax(deviation))
    # Rounding of the time stamps themselves is allowed for: a few ulps of the largest time.
    allowed = tolerance * mean_step + 8 * _EPS * float(np.max(np.abs(time[[0, -1]])))
    if deviation[worst] > allowed:
        return [
            _problem(
                f"time is not uniformly sampled: step {worst} is {step[worst]!r} s but the mean "
                f"step is {mean_step!r} s (relative deviation "
                f"{deviation[worst] / mean_step:.3g}, tolerance {tolerance:g})",
                source,
                "time",
            )
        ]
    return []


def recording_problems(
    ds: xr.Dataset, source: str | None, tolerance: float = 1e-6
) -> list[Problem]:
    """Every problem with ``ds`` as a recording (see the module docstring)."""
    problems: list[Problem] = []
    if "time" not in ds.variables:
        names = ", ".join(f"'{v}'" for v in ds.variables) or "none"
        return [_problem(f"no 'time' coordinate; the variables are {names}", source)]
    time_var = ds.variables["time"]
    if time_var.dims != ("time",):
        problems.append(
            _problem(f"time must have dims ('time',), got {time_var.dims}", source, "time")
        )
    elif not np.issubdtype(time_var.dtype, np.number) or np.iscomplexobj(time_var.values):
        problems.append(
            _problem(f"time must be real numbers in s, got dtype {time_var.dtype}", source, "time")
        )
    else:
        unit = str(time_var.attrs.get("units", "s")).strip()
        if unit not in TIME_UNITS:
            problems.append(
                _problem(f"time must be in s, the file says '{unit}'", source, "time")
            )
        problems += _check_time(np.asarray(time_var.values, dtype=float), source, tolerance)
    if not ds.data_vars:
        problems.append(_problem("no channels (data variables besides time)", source))
    for name, var in ds.data_vars.items():
        where = str(name)
        if var.dims != ("time",):
            problems.append(
                _problem(f"a channel must have dims ('time',), got {var.dims}", source, where)
            )
            continue
        if (
            not (np.issubdtype(var.dtype, np.number) or np.issubdtype(var.dtype, np.bool_))
            or np.iscomplexobj(var.values)
        ):
            problems.append(
                _problem(f"a channel must be real numbers, got dtype {var.dtype}", source, where)
            )
            continue
        values = np.asarray(var.values, dtype=float)
        finite = np.isfinite(values)
        if not finite.all():
            bad = np.flatnonzero(~finite)
            problems.append(
                _problem(
                    f"{bad.size} value(s) are NaN or infinite, the first at sample {bad[0]}",
                    source,
                    where,
                )
            )
        kind = var.attrs.get("kind")
        if kind is not None and kind not in KINDS:
            problems.append(
                _problem(f"kind must be one of {', '.join(KINDS)}; got {kind!r}", source, where)
            )
    rate = ds.attrs.get("sampling_rate_hz")
    if rate is not None and not problems:
        time = np.asarray(ds["time"].values, dtype=float)
        actual = (time.size - 1) / (time[-1] - time[0])
        try:
            rate = float(rate)
        except (TypeError, ValueError):
            rate = float("nan")
        if not math.isclose(rate, actual, rel_tol=max(tolerance, 1e-9)):
            problems.append(
                _problem(
                    f"attribute sampling_rate_hz = {ds.attrs['sampling_rate_hz']!r} Hz "
                    f"disagrees with the time coordinate ({actual!r} Hz)",
                    source,
                )
            )
    return problems


def normalised(ds: xr.Dataset) -> xr.Dataset:
    """A copy of a checked recording (no :func:`recording_problems`) with float channels,
    ``units`` on every channel and on time (s), and ``sampling_rate_hz`` from the time steps."""
    time = np.asarray(ds["time"].values, dtype=float)
    channels = {
        name: ("time", np.asarray(var.values, dtype=float),
               {**var.attrs, "units": str(var.attrs.get("units", ""))})
        for name, var in ds.data_vars.items()
    }
    attrs = {**ds.attrs, "sampling_rate_hz": float((time.size - 1) / (time[-1] - time[0]))}
    return xr.Dataset(
        channels,
        coords={"time": ("time", time, {**ds["time"].attrs, "units": "s"})},
        attrs=attrs,
    )


def recording_from_arrays(
    time: ArrayLike,
    channels: Mapping[str, ArrayLike],
    units: Mapping[str, str] | None = None,
    kinds: Mapping[str, str] | None = None,
    *,
    attrs: Mapping[str, Any] | None = None,
    sampling_tolerance: float = 1e-6,
) -> xr.Dataset:
    """Build a recording (see the module docstring) from arrays.

    Parameters
    ----------
    time : array_like, shape (n,)
        Sample times (s), uniformly spaced.
    channels : mapping of str to array_like, each shape (n,)
        The channels, by name, in their own units.
    units : mapping of str to str, optional
        Unit of each channel (e.g. ``{"acc": "m/s2"}``); channels left out get ``""``.
    kinds : mapping of str to str, optional
        ``"input"``, ``"output"`` or ``"drive"`` for some or all channels.
    attrs : mapping, optional
        Further dataset attributes (e.g. test name); ``sampling_rate_hz`` is set here.
    sampling_tolerance : float, optional
        Largest allowed deviation of a time step from the mean step, relative to it.

    Returns
    -------
    xarray.Dataset
        The recording.

    Raises
    ------
    InputError
        If the time vector or a channel is malformed (all problems at once).
    LabelError
        If ``units`` or ``kinds`` name a channel that is not in ``channels``.
    """
    names = [str(n) for n in channels]
    units = dict(units or {})
    kinds = dict(kinds or {})
    check_labels("channel", units, names)
    check_labels("channel", kinds, names)
    time = np.asarray(time)
    if time.ndim != 1:
        raise InputError([Problem("time", f"must be one-dimensional, got shape {time.shape}")])
    n = time.shape[0]
    problems: list[Problem] = []
    variables: dict[str, tuple] = {}
    for name, values in channels.items():
        values = np.asarray(values)
        if values.ndim != 1 or values.shape[0] != n:
            problems.append(
                Problem(str(name), f"must have shape ({n},) like time, got {values.shape}")
            )
            continue
        attributes = {"units": str(units.get(name, ""))}
        if name in kinds:
            attributes["kind"] = kinds[name]
        variables[str(name)] = ("time", values, attributes)
    if problems:
        raise InputError(problems)
    ds = xr.Dataset(
        variables,
        coords={"time": ("time", time, {"units": "s"})},
        attrs=dict(attrs or {}),
    )
    ds.attrs.pop("sampling_rate_hz", None)
    problems = recording_problems(ds, None, sampling_tolerance)
    if problems:
        raise InputError(problems)
    return normalised(ds)
