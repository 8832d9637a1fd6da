"""``railrig read``, ``correlate``, ``export``: measured data in, results out.

Also the shared helpers with which ``estimate``, ``identify`` and ``diagnose`` read any
recording railrig knows through a channel map (``--channels MAP``), and ``identify
--output-only`` (SSI-cov or FDD on responses alone).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import xarray as xr

from ..errors import InputError, ModelError
from ..io.jsonable import to_json
from .common import (
    add_format_argument,
    add_model_argument,
    add_output_argument,
    add_result_file_argument,
    add_speed_argument,
    emit,
    model_from_args,
)

_FILE_FORMATS = ("uff", "mdf", "tdms", "mat", "netcdf", "csv")


def register(sub) -> None:
    p = sub.add_parser(
        "read", help="summary of a measurement file: channels, units, rates, durations, "
        "problems", description="Read a UFF/UNV, ASAM MDF, TDMS, MATLAB, netCDF or CSV "
        "recording, optionally through a channel map, and summarise it.  Example: "
        "railrig read run.mf4 --channels sensors.yaml --model coach --save run.nc",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", metavar="FILE", help="the measurement file")
    add_channels_arguments(p)
    p.add_argument("--model", metavar="MODEL", help="check the channel map against this "
                   "model's inputs and outputs (names, body/point/direction, dimensions)")
    p.add_argument("--set", dest="set_params", action="append", default=[],
                   metavar="PATH=VALUE", help="parameter change of --model")
    add_result_file_argument(p, "save", "write the recording read (SI, named after the model): "
                             ".nc, .csv, .uff, .mf4 or .mat; the summary goes to standard "
                             "output", legacy="--save")
    p.add_argument("--format", choices=("table", "json"), default="table",
                   help="summary format")
    p.set_defaults(func=cmd_read)

    p = sub.add_parser(
        "correlate", help="MAC, frequency and damping differences and CoMAC of measured "
        "modes against the model; optionally update parameters on them",
        description="Pair measured modes (UFF 55, or a netCDF written by 'identify "
        "--output-only --save') with the model's modes on the sensor outputs.  Example: "
        "railrig correlate coach modes.uff --channels sensors.yaml --plot mac.png")
    add_model_argument(p)
    p.add_argument("modes_file", metavar="MODES_FILE", help="measured modes: .uff/.unv "
                   "(dataset 55) or .nc")
    p.add_argument("--channels", metavar="MAP", help="channel map linking the modes' "
                   "channels (e.g. '12:+Z') to model outputs")
    add_speed_argument(p)
    p.add_argument("--mac-threshold", type=float, default=0.6,
                   help="pairs need at least this MAC (default 0.6)")
    p.add_argument("--update", nargs="+", metavar="PATH",
                   help="update these model parameters on the paired frequencies")
    p.add_argument("--plot", metavar="FILE", help="MAC matrix plot (.png/.svg/.pdf)")
    p.add_argument("--format", choices=("table", "json"), default="table",
                   help="output format")
    add_output_argument(p)
    p.set_defaults(func=cmd_correlate)

    p = sub.add_parser(
        "export", help="write the model where other tools read it: MATLAB .mat or UFF",
        description="mat: the state space (A, B, C, D, D1, names, units) or the "
        "second-order matrices; uff: geometry (2411), trace lines (82), modes (55) and FRFs "
        "(58) for modal-test software.  Example: railrig export coach --format uff "
        "--frequencies 0.5:20:400 -o coach.uff")
    add_model_argument(p)
    add_format_argument(p, ("mat", "uff"), None)
    p.add_argument("--what", choices=("statespace", "matrices"), default="statespace",
                   help="mat: state space (default) or second-order matrices")
    p.add_argument("--input", dest="inputs", action="append", metavar="NAME",
                   help="uff: FRF input (repeatable; default all)")
    p.add_argument("--output", dest="outputs", action="append", metavar="NAME",
                   help="uff: FRF output and mode-shape sensor (repeatable; default the "
                   "point outputs along x, y or z)")
    p.add_argument("--frequencies", default="0.1:20:200", metavar="FMIN:FMAX:N",
                   help="uff: FRF frequency grid, Hz (default 0.1:20:200)")
    add_speed_argument(p)
    add_output_argument(p)
    p.set_defaults(func=cmd_export)


# ----------------------------------------------------------------------------- shared
def add_channels_arguments(p) -> None:
    """``--channels MAP``, ``--file-format``, ``--fill``, ``--rate``, ``--remove-trend``,
    ``--band-limit``: how a measurement file is read (see :func:`read_measured`)."""
    p.add_argument("--channels", metavar="MAP", help="channel map (YAML railrig-channels/1): "
                   "file channels to model inputs/outputs, units, calibration, sign, shift")
    p.add_argument("--file-format", choices=_FILE_FORMATS,
                   help="override the format told from the file's content and suffix")
    p.add_argument("--fill", choices=("linear", "zero"),
                   help="fill NaN samples (drop-outs) this way instead of refusing the file")
    p.add_argument("--rate", type=float, metavar="HZ",
                   help="common sampling rate (anti-alias resampling); default the highest")
    p.add_argument("--remove-trend", choices=("constant", "linear"),
                   help="remove each channel's mean or line after reading")
    p.add_argument("--band-limit", nargs=2, type=float, metavar=("LOW_HZ", "HIGH_HZ"),
                   help="zero-phase Butterworth band-pass after reading (0 = no limit)")


def uses_measured_file(args, path: str | None = None) -> bool:
    """True when a command's file is to be read by :func:`read_measured`: a read option is
    given, or ``path`` is a UFF, MDF, TDMS or MATLAB file."""
    if any(getattr(args, k, None) for k in ("channels", "file_format", "fill", "rate",
                                            "remove_trend", "band_limit")):
        return True
    if path is None or not Path(path).exists():
        return False
    from ..identification.formats import FORMATS, detect_format

    try:
        return detect_format(path) in FORMATS
    except InputError:
        return False


def read_measured(path: str, args, model=None) -> xr.Dataset:
    """The recording of ``path`` read as the ``add_channels_arguments`` options say.

    A UFF file holding FRFs (dataset 58, function type 4) gives those FRFs instead, renamed
    and scaled to SI by the channel map (:func:`railrig.identification.correlation.measured_frf`),
    for
    ``identify --parameters`` (updating on measured FRFs) and ``estimate``.
    """
    from ..identification.recordings import read_recording

    if not Path(path).exists():
        raise InputError(f"no such file: {path}")
    if args.channels and not Path(args.channels).exists():
        raise InputError(f"no such channel map: {args.channels}")
    from ..identification.formats import detect_format, read_frf

    kind = detect_format(path, args.file_format)
    if kind == "uff":
        try:
            read_frf(path)
        except InputError:
            pass  # no FRF: a time history
        else:
            from ..identification.correlation import measured_frf

            return measured_frf(path, args.channels, model=model)
    band = None
    if getattr(args, "band_limit", None):
        lo, hi = args.band_limit
        band = (lo or None, hi or None)
    return read_recording(path, args.channels, format=args.file_format, model=model,
                          rate_hz=args.rate, fill=args.fill, detrend=args.remove_trend,
                          band=band)


def add_output_only_arguments(p) -> None:
    """``--output-only`` and its method options for ``identify``."""
    p.add_argument("--output-only", action="store_true",
                   help="--modes from responses alone (no measured input): SSI-cov or FDD")
    p.add_argument("--oma-method", choices=("ssi", "fdd"), default="ssi",
                   help="--output-only: covariance-driven SSI (default) or FDD/EFDD")
    p.add_argument("--block-rows", type=int, default=20,
                   help="--output-only ssi: block rows of the Hankel matrix")
    p.add_argument("--save-modes", metavar="FILE",
                   help="--output-only: write the modes (.nc, or .uff with node numbers from "
                   "the channel map)")


def run_output_only(args, rec: xr.Dataset) -> int:
    """``identify --output-only``: print (and save) the modes identified from responses."""
    from ..identification.oma import fdd, plot_fdd, ssi_cov

    channels = args.outputs or [str(n) for n, v in rec.data_vars.items()
                                if v.attrs.get("kind", "output") == "output"]
    band = tuple(args.band) if args.band else None
    if args.oma_method == "ssi":
        orders = list(range(2, min(len(channels) * args.block_rows, args.max_order) + 1, 2))
        res = ssi_cov(rec, channels, block_rows=args.block_rows, orders=orders, band=band)
        modes = res.modes
        if args.plot:
            res.plot(args.plot)
    else:
        nperseg = args.nperseg or int(2 ** np.floor(np.log2(max(rec.sizes["time"] // 8, 16))))
        modes = fdd(rec, channels, nperseg=nperseg, band=band)
        if args.plot:
            plot_fdd(modes, args.plot)
    rows = []
    for k in range(modes.sizes["mode"]):
        row = {"mode": k + 1, "frequency_hz": float(modes["frequency"][k]),
               "damping_ratio": float(modes["damping_ratio"][k])}
        if "frequency_std" in modes:
            row["frequency_std_hz"] = float(modes["frequency_std"][k])
            row["damping_std"] = float(modes["damping_std"][k])
        rows.append(row)
    if args.save_modes:
        _save_modes(modes, args.save_modes, args)
    if args.format == "json":
        emit(args, to_json({"method": modes.attrs.get("method", args.oma_method),
                            "channels": channels,
                            "channel_units": [rec[c].attrs.get("units", "") for c in channels],
                            "units": {"frequency": "Hz", "damping_ratio": "1"},
                            "modes": rows}))
    else:
        lines = [f"output-only identification ({args.oma_method}) on {len(channels)} "
                 f"channel(s): {', '.join(channels)}",
                 f"{'mode':>4} {'f (Hz)':>10} {'± (Hz)':>9} {'zeta':>8} {'±':>8}"]
        for r in rows:
            lines.append(f"{r['mode']:>4} {r['frequency_hz']:10.4f} "
                         f"{r.get('frequency_std_hz', float('nan')):9.2g} "
                         f"{r['damping_ratio']:8.4f} {r.get('damping_std', float('nan')):8.2g}")
        emit(args, "\n".join(lines))
    return 0


def _save_modes(modes: xr.Dataset, path: str, args) -> None:
    from ..identification.formats import write_uff_modes
    from ..io import atomic_path

    keep = modes[[v for v in ("frequency", "damping_ratio", "frequency_std", "damping_std",
                              "shape") if v in modes]]
    if Path(path).suffix.lower() in (".uff", ".unv"):
        if not args.channels:
            raise InputError("--save-modes .uff needs node numbers: give --channels MAP with "
                             "node and uff_direction for each channel")
        from ..identification.channelmap import load_channel_map

        points = load_channel_map(args.channels).points()
        missing = [c for c in keep["channel"].values if str(c) not in points]
        if missing:
            raise InputError(f"{args.channels}: no node/uff_direction for channel(s) "
                             + ", ".join(map(str, missing)))
        names = [f"{points[str(c)][0]}:{_direction_label(points[str(c)][1])}"
                 for c in keep["channel"].values]
        write_uff_modes(keep.assign_coords(channel=names), path)
        return
    out = keep.drop_vars("shape")
    out["shape_real"] = keep["shape"].real
    out["shape_imag"] = keep["shape"].imag
    with atomic_path(path) as tmp:
        out.to_netcdf(tmp, engine="h5netcdf")


def _direction_label(code: int) -> str:
    from ..identification.formats import DIRECTIONS

    return DIRECTIONS[code]


def _read_modes_file(path: str) -> xr.Dataset:
    from ..identification.formats import read_modes

    p = Path(path)
    if not p.exists():
        raise InputError(f"no such file: {path}")
    if p.suffix.lower() in (".nc", ".nc4", ".h5"):
        try:
            with xr.open_dataset(p, engine="h5netcdf") as opened:
                ds = opened.load()
        except (OSError, ValueError) as err:
            raise InputError(f"{path}: cannot be read as netCDF: {err}") from err
        if "shape_real" not in ds or "frequency" not in ds:
            raise InputError(f"{path}: expected variables frequency, shape_real, shape_imag "
                             "(as written by identify --output-only --save-modes)")
        ds["shape"] = ds["shape_real"] + 1j * ds["shape_imag"]
        return ds.drop_vars(["shape_real", "shape_imag"])
    return read_modes(p)


# ----------------------------------------------------------------------------- commands
def cmd_read(args) -> int:
    model = None
    if args.model:
        model = model_from_args(argparse.Namespace(model=args.model,
                                                   set_params=args.set_params))
    rec = read_measured(args.file, args, model)
    if args.save:
        from ..identification.formats import write_recording_as
        from ..identification.recordings import write_recording

        if Path(args.save).suffix.lower() in (".nc", ".nc4", ".netcdf", ".csv", ".txt"):
            write_recording(rec, args.save)
        else:
            write_recording_as(rec, args.save)
    fs = float(rec.attrs["sampling_rate_hz"])
    n = rec.sizes["time"]
    rows = []
    for name, var in rec.data_vars.items():
        x = np.asarray(var.values)
        rows.append({"channel": str(name), "unit": var.attrs.get("units", ""),
                     "kind": var.attrs.get("kind", ""),
                     "file_channel": var.attrs.get("file_channel", str(name)),
                     "file_unit": var.attrs.get("file_unit", var.attrs.get("units", "")),
                     "file_rate_hz": float(var.attrs.get("file_rate_hz", fs)),
                     "rms": float(np.sqrt(np.mean(x ** 2))),
                     "min": float(x.min()), "max": float(x.max()),
                     "clipped_samples": int(var.attrs.get("clipped_samples", 0))})
    problems = []
    if rec.attrs.get("clipped_channels"):
        problems.append(f"clipped samples in {rec.attrs['clipped_channels']}")
    steps = [s for s in str(rec.attrs.get("preprocessing", "")).split("\n") if s]
    if args.format == "json":
        emit(args, to_json({"file": args.file, "sampling_rate_hz": fs, "samples": n,
                            "duration_s": n / fs, "start_s": float(rec["time"].values[0]),
                            "time_unit": "s", "channels": rows, "preprocessing": steps,
                            "problems": problems}))
        return 0
    lines = [f"{args.file}: {len(rows)} channel(s), {n} samples at {fs:g} Hz "
             f"({n / fs:g} s from {float(rec['time'].values[0]):g} s)",
             f"{'channel':<22} {'unit':<8} {'kind':<7} {'file channel':<22} "
             f"{'file unit':<10} {'file Hz':>9} {'rms':>11} {'clipped':>8}"]
    for r in rows:
        lines.append(f"{r['channel']:<22} {r['unit']:<8} {r['kind']:<7} "
                     f"{r['file_channel']:<22} {r['file_unit']:<10} {r['file_rate_hz']:9.6g} "
                     f"{r['rms']:11.4g} {r['clipped_samples']:8d}")
    lines += [f"pre-processing: {s}" for s in steps]
    lines += [f"problem: {p}" for p in problems] or ["problems: none found"]
    emit(args, "\n".join(lines))
    return 0


def cmd_correlate(args) -> int:
    from ..identification.correlation import (
        correlate,
        model_modes,
        plot_mac,
        rename_channels,
        update_from_modes,
    )

    model = model_from_args(args)
    measured = _read_modes_file(args.modes_file)
    if args.channels:
        measured = rename_channels(measured, args.channels)
    outputs = [str(c) for c in measured["channel"].values]
    from ..equations.statespace import state_space
    from ..errors import check_labels

    check_labels("model output", outputs, state_space(model, speed=args.speed).outputs)
    res = correlate(measured, model_modes(model, outputs, speed=args.speed),
                    mac_threshold=args.mac_threshold)
    update = None
    if args.update:
        update = update_from_modes(model, measured, args.update,
                                   mac_threshold=args.mac_threshold, speed=args.speed)
    if args.plot:
        plot_mac(res, args.plot)
    pairs = [{"measured_mode": int(res["pair_measured"][k]),
              "model_mode": int(res["pair_model"][k]), "mac": float(res["pair_mac"][k]),
              "frequency_measured_hz": float(res["frequency_measured"][k]),
              "frequency_model_hz": float(res["frequency_model"][k]),
              "frequency_difference": float(res["frequency_difference"][k]),
              "damping_difference": float(res["damping_difference"][k])}
             for k in range(res.sizes["pair"])]
    comac = {str(c): float(v) for c, v in zip(res["channel"].values, res["comac"].values,
                                              strict=True)}
    if args.format == "json":
        payload = {"pairs": pairs, "comac": comac, "units": {"frequency": "Hz",
                                                             "difference": "1"},
                   "unpaired_measured": res.attrs["unpaired_measured"],
                   "unpaired_model": res.attrs["unpaired_model"],
                   "mac": res["mac"].values.tolist()}
        if update is not None:
            payload["update"] = {str(n): {"nominal": float(update.parameters["nominal"][k]),
                                          "estimate": float(update.parameters["estimate"][k]),
                                          "standard_error":
                                          float(update.parameters["standard_error"][k])}
                                 for k, n in enumerate(update.parameters["parameter"].values)}
        emit(args, to_json(payload))
        return 0
    lines = [f"{'meas':>4} {'model':>5} {'MAC':>6} {'f meas (Hz)':>12} {'f model (Hz)':>13} "
             f"{'df (%)':>8} {'dzeta':>8}"]
    for p in pairs:
        lines.append(f"{p['measured_mode']:>4} {p['model_mode']:>5} {p['mac']:6.3f} "
                     f"{p['frequency_measured_hz']:12.4f} {p['frequency_model_hz']:13.4f} "
                     f"{100 * p['frequency_difference']:8.2f} {p['damping_difference']:8.4f}")
    lines.append("CoMAC: " + ", ".join(f"{c} {v:.3f}" for c, v in comac.items()))
    lines.append(f"unpaired measured modes: {res.attrs['unpaired_measured'] or 'none'}; "
                 f"unpaired model modes: {res.attrs['unpaired_model'] or 'none'}")
    if update is not None:
        for k, n in enumerate(update.parameters["parameter"].values):
            lines.append(f"updated {n}: {float(update.parameters['nominal'][k]):.6g} -> "
                         f"{float(update.parameters['estimate'][k]):.6g} "
                         f"(± {float(update.parameters['standard_error'][k]):.3g})")
    emit(args, "\n".join(lines))
    return 0


def _axis_points(model, outputs):
    """(points, geometry): UFF node and direction of each point output along x, y or z."""
    from ..identification.formats import DIRECTION_CODES

    described = {o.name: o for o in model.outputs}
    nodes: dict[tuple, int] = {}
    points, geometry = {}, {}
    for name in outputs:
        o = described.get(name)
        if o is None or o.point is None or o.direction is None or o.rotational:
            continue
        d = np.asarray(o.direction, dtype=float)
        axis = int(np.argmax(np.abs(d)))
        if abs(abs(d[axis]) - np.linalg.norm(d)) > 1e-12:
            continue
        key = (o.body, tuple(o.point))
        node = nodes.setdefault(key, len(nodes) + 1)
        geometry[node] = tuple(float(v) for v in o.point)
        label = ("+" if d[axis] > 0 else "-") + "XYZ"[axis]
        points[name] = (node, DIRECTION_CODES[label])
    return points, geometry


def cmd_export(args) -> int:
    from ..equations.statespace import state_space
    from ..identification.formats import (
        write_matrices_mat,
        write_state_space_mat,
        write_uff_results,
    )

    if not args.output_file:
        raise InputError("export writes a file: give -o FILE")
    model = model_from_args(args)
    if args.format == "mat":
        if args.what == "matrices":
            from ..equations.assembly import assemble

            write_matrices_mat(assemble(model, speed=args.speed), args.output_file)
        else:
            write_state_space_mat(state_space(model, speed=args.speed), args.output_file)
        print(f"wrote {args.what} of model '{model.name}' to {args.output_file}")
        return 0
    from ..analysis.frequency import frequency_response
    from ..identification.correlation import model_modes
    from .common import frequency_list

    system = state_space(model, speed=args.speed)
    candidates = args.outputs or list(system.outputs)
    points, geometry = _axis_points(model, candidates)
    outputs = [o for o in candidates if o in points]
    if not outputs:
        raise ModelError("no point output along x, y or z to place on a UFF node; name "
                         "displacement/velocity/acceleration outputs with --output")
    inputs = args.inputs or list(system.inputs)
    f = np.asarray(frequency_list(args.frequencies))
    H = frequency_response(system, f, inputs=inputs, outputs=outputs).data
    modes = model_modes(model, outputs, speed=args.speed)
    from ..identification.formats import DIRECTIONS

    modes = modes.assign_coords(channel=[f"{points[o][0]}:{DIRECTIONS[points[o][1]]}"
                                         for o in outputs])
    estimate = xr.Dataset({"H": H})
    write_uff_results(args.output_file, estimate=estimate, modes=modes, points=points,
                      geometry=geometry)
    print(f"wrote {len(geometry)} nodes, {modes.sizes['mode']} modes (55) and "
          f"{len(outputs) * len(inputs)} FRFs (58) of model '{model.name}' to "
          f"{args.output_file}")
    return 0
