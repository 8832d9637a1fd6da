"""``railrig test``, ``estimate``, ``identify``: simulated stand tests and identification."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import xarray as xr

from ..errors import InputError
from ..io.jsonable import to_json
from .common import (
    add_channel_arguments,
    add_deprecated_alias,
    add_format_argument,
    add_model_argument,
    add_output_argument,
    add_result_file_argument,
    emit,
    frequency_list,
    model_from_args,
)
from .data_commands import (
    add_channels_arguments,
    add_output_only_arguments,
    read_measured,
    run_output_only,
    uses_measured_file,
)


def register(sub) -> None:
    p = sub.add_parser("test", help="run a simulated stand test (stepped sine or random "
                       "excitation) and save the recording")
    add_model_argument(p)
    add_result_file_argument(p, "save", "write the recording (random) or the FRF (stepped "
                             "sine): .nc or .csv", legacy="--save", required=True)
    p.add_argument("--method", choices=("random", "stepped-sine"),
                   help="excitation (default: the model file's test: section)")
    add_channel_arguments(p, inputs_help="excited model input (repeatable)",
                          outputs_help="measured model output (repeatable)",
                          legacy=("--excite", "--measure"))
    p.add_argument("--measured-input", dest="measured_inputs", nargs="+", metavar="NAME",
                   help="recorded excitation channels: model inputs or outputs (default: "
                   "the excited inputs)")
    p.add_argument("--rate", type=float, help="sampling rate, Hz")
    p.add_argument("--duration", type=float, help="record length of a random test, s")
    p.add_argument("--oversampling", type=int, help="simulation steps per sample")
    p.add_argument("--anti-alias", metavar="HZ[:ORDER]",
                   help="Butterworth anti-alias filter on every measured channel")
    p.add_argument("--noise", action="append", default=[], metavar="CHANNEL=LEVEL[:SEED]",
                   help="white measurement noise of rms LEVEL (channel unit) on CHANNEL; "
                   "LEVEL ending in %% is relative to the channel's rms (repeatable; "
                   "CHANNEL 'outputs' means every measured output)")
    g = p.add_argument_group("random excitation")
    g.add_argument("--cutoff", type=float, help="low-pass cut-off of the drives, Hz")
    g.add_argument("--order", type=int, help="low-pass order (default 4)")
    g.add_argument("--rms", type=float, nargs="+", help="rms of each drive (input unit)")
    g.add_argument("--correlation", type=float, help="correlation of the drives, 0..1")
    g.add_argument("--seed", type=int, help="seed of the drives")
    g.add_argument("--burst", nargs=2, type=float, metavar=("ON_S", "PERIOD_S"),
                   help="burst random: noise on for ON_S in every PERIOD_S")
    g = p.add_argument_group("stepped sine")
    g.add_argument("--frequencies", metavar="F1,F2,...|FMIN:FMAX:N[:log]",
                   help="frequencies of the steps, Hz")
    g.add_argument("--amplitude", type=float, help="drive amplitude (input unit)")
    g.add_argument("--tolerance", type=float, help="transient left at each fit (relative)")
    g.add_argument("--periods", type=int, help="periods per fit")
    p.add_argument("--progress", action="store_true", default=None,
                   help="progress bars (default: when standard error is a terminal)")
    p.add_argument("--no-progress", dest="progress", action="store_false",
                   help="no progress bars")
    p.set_defaults(func=cmd_test)

    p = sub.add_parser("estimate", help="spectra, FRFs (H1/H2/Hv/Hr), coherences and error "
                       "bounds from a recording (simulated or measured, netCDF/CSV)")
    p.add_argument("recording", metavar="RUN", help="recording file (.nc/.csv) or a saved "
                   "stepped-sine FRF")
    add_output_argument(p)
    add_channel_arguments(p, inputs_help="input channel (repeatable; default: those of kind "
                          "input)", outputs_help="output channel (repeatable; default: those "
                          "of kind output)", metavar="CHANNEL")
    p.add_argument("--drive", dest="drives", nargs="+", metavar="CHANNEL",
                   help="drive channels for Hr")
    p.add_argument("--nperseg", type=int, help="samples per segment (default: the record "
                   "/ 8, a power of two)")
    p.add_argument("--window", default="hann", help="window (scipy name; default hann)")
    p.add_argument("--overlap", type=float, default=0.5, help="segment overlap, 0..1")
    p.add_argument("--no-detrend", dest="detrend", action="store_false",
                   help="keep the mean of each segment")
    p.add_argument("--estimator", choices=("H1", "H2", "Hv", "Hr"), default="H1",
                   help=_ESTIMATOR_HELP)
    p.add_argument("--model", metavar="MODEL", help="compare with this model's exact FRF "
                   "(for a railrig simulation: of the discretisation simulated)")
    p.add_argument("--set", dest="set_params", action="append", default=[],
                   metavar="PATH=VALUE", help="parameter change of --model")
    p.add_argument("--plot", metavar="FILE", help="FRF with its coherence under it")
    p.add_argument("--plot-pair", nargs=2, metavar=("OUTPUT", "INPUT"),
                   help="which FRF to plot (default: the first)")
    p.add_argument("--plot-spectra", metavar="FILE", help="auto-spectral densities")
    p.add_argument("--plot-stability", metavar="FILE",
                   help="pLSCF stability diagram (with --band and --max-order)")
    p.add_argument("--band", nargs=2, type=float, metavar=("FMIN", "FMAX"),
                   help="band of the stability diagram, Hz")
    p.add_argument("--max-order", type=int, default=30,
                   help="highest pLSCF order of the stability diagram (default 30)")
    add_deprecated_alias(p, "--save", "--format netcdf -o FILE", dest="save", metavar="FILE")
    add_format_argument(p, ("table", "json", "netcdf"), "table")
    add_channels_arguments(p)
    p.set_defaults(func=cmd_estimate, save=None)

    p = sub.add_parser("identify", help="modal (pLSCF) or physical-parameter identification "
                       "from a recording or FRF file")
    p.add_argument("recording", metavar="RUN", help="recording, estimate or FRF file")
    add_output_argument(p)
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--modes", action="store_true", help="identify modes (pLSCF + LSFD)")
    what.add_argument("--parameters", nargs="+", metavar="PATH",
                      help="parameters to identify: model paths, or NAME=PATH1,PATH2 to tie "
                      "several paths to one value")
    p.add_argument("--model", metavar="MODEL",
                   help="the model (required with --parameters; with --modes: compare)")
    p.add_argument("--set", dest="set_params", action="append", default=[],
                   metavar="PATH=VALUE", help="parameter change of --model")
    p.add_argument("--band", nargs=2, type=float, metavar=("FMIN", "FMAX"),
                   help="frequency band, Hz")
    p.add_argument("--max-order", type=int, default=30, help="pLSCF highest order")
    p.add_argument("--order", type=int, help="take the stable poles of this order")
    p.add_argument("--nperseg", type=int, help="for a recording: samples per segment")
    add_channel_arguments(p, inputs_help="input channel (repeatable; default: all)",
                          outputs_help="output channel (repeatable; default: all)",
                          metavar="CHANNEL")
    p.add_argument("--estimator", choices=("H1", "H2", "Hv", "Hr"), default="H1",
                   help=_ESTIMATOR_HELP)
    p.add_argument("--hold-step", default="auto", metavar="auto|none|SECONDS",
                   help="fit the ZOH-discrete FRF with this step (auto: the simulation step "
                   "of a railrig recording; none: the continuous FRF)")
    p.add_argument("--bin-step", type=int, default=1, help="use every k-th frequency bin")
    p.add_argument("--weighted", action="store_true",
                   help="--modes: weight the pLSCF fit by 1/(|H| eps) from the estimate")
    p.add_argument("--plot", metavar="FILE", help="stability diagram (--modes)")
    add_format_argument(p, ("table", "json"), "table")
    add_channels_arguments(p)
    add_output_only_arguments(p)
    p.set_defaults(func=cmd_identify)


_ESTIMATOR_HELP = ("FRF estimator: H1 = G_yx/G_xx (noise on outputs), H2 = G_yy/G_xy (noise on "
                   "inputs), Hv (total least squares), Hr (through the drive signals --drive) "
                   "(default H1)")


# ----------------------------------------------------------------------------- helpers
def _noise(items, outputs):
    from ..stand.testing import Noise

    out = {}
    for item in items:
        if "=" not in item:
            raise InputError(f"--noise '{item}': expected CHANNEL=LEVEL[:SEED]")
        name, spec = item.split("=", 1)
        level, _, seed = spec.partition(":")
        try:
            relative = level.endswith("%")
            value = float(level.rstrip("%")) / (100.0 if relative else 1.0)
            noise = Noise(value, int(seed) if seed else None, relative)
        except ValueError as err:
            raise InputError(f"--noise '{item}': LEVEL must be a number (or N%), SEED an "
                             "integer") from err
        names = list(outputs) if name == "outputs" else [name]
        for k, n in enumerate(names):
            out[n] = Noise(noise.level, None if noise.seed is None else noise.seed + k,
                           noise.relative)
    return out


def _description(args, model):
    from ..stand.testing import (
        AntiAliasFilter,
        RandomExcitation,
        SteppedSineExcitation,
        TestDescription,
    )

    base = (getattr(model, "extensions", {}) or {}).get("test")
    fields = base.to_dict() if base is not None else {}
    if args.inputs:
        fields["excited"] = args.inputs
        if not args.measured_inputs and base is not None:
            fields["measured_inputs"] = args.inputs
    if args.outputs:
        fields["outputs"] = args.outputs
    if args.measured_inputs:
        fields["measured_inputs"] = args.measured_inputs
    for key, attr in (("sampling_rate_hz", "rate"), ("duration_s", "duration"),
                      ("oversampling", "oversampling")):
        if getattr(args, attr) is not None:
            fields[key] = getattr(args, attr)
    missing = [opt for opt, key in (("--excite", "excited"), ("--measure", "outputs"))
               if key not in fields]
    if missing:
        raise InputError("railrig test needs " + " and ".join(missing) + " (or a 'test:' "
                         "section in the model file)")
    aa = None
    if args.anti_alias:
        cut, _, order = args.anti_alias.partition(":")
        try:
            aa = AntiAliasFilter(float(cut), int(order) if order else 8)
        except ValueError as err:
            raise InputError(f"--anti-alias '{args.anti_alias}': expected HZ[:ORDER]") from err
    elif "anti_alias" in fields:
        aa = AntiAliasFilter(**fields["anti_alias"])
    fields.pop("anti_alias", None)
    noise = {k: v for k, v in (base.noise.items() if base is not None else [])}
    noise.update(_noise(args.noise, fields["outputs"]))
    fields.pop("noise", None)
    exc_base = fields.pop("excitation", None) or {}
    method = args.method or exc_base.get("method")
    if method is None:
        raise InputError("railrig test needs --method random|stepped-sine (or an excitation "
                         "in the model file's 'test:' section)")
    if method != exc_base.get("method"):
        exc_base = {}
    exc_base.pop("method", None)
    if method == "random":
        for key, attr in (("cutoff_hz", "cutoff"), ("order", "order"),
                          ("correlation", "correlation"), ("seed", "seed")):
            if getattr(args, attr) is not None:
                exc_base[key] = getattr(args, attr)
        if args.rms is not None:
            exc_base["rms"] = args.rms[0] if len(args.rms) == 1 else tuple(args.rms)
        if args.burst:
            exc_base["burst_s"], exc_base["period_s"] = args.burst
        if "cutoff_hz" not in exc_base:
            raise InputError("a random test needs --cutoff HZ")
        if isinstance(exc_base.get("rms"), list):
            exc_base["rms"] = tuple(exc_base["rms"])
        excitation = RandomExcitation(**exc_base)
    else:
        if args.frequencies:
            exc_base["frequencies_hz"] = frequency_list(args.frequencies)
        for key, attr in (("amplitude", "amplitude"), ("tolerance", "tolerance"),
                          ("periods", "periods")):
            if getattr(args, attr) is not None:
                exc_base[key] = getattr(args, attr)
        if "frequencies_hz" not in exc_base:
            raise InputError("a stepped-sine test needs --frequencies")
        exc_base["frequencies_hz"] = tuple(exc_base["frequencies_hz"])
        excitation = SteppedSineExcitation(**exc_base)
    fields.pop("record_drives", None)
    return TestDescription(**fields, anti_alias=aa, noise=noise, excitation=excitation)


def _progress(args) -> bool:
    return sys.stderr.isatty() if args.progress is None else bool(args.progress)


def _load_model(spec: str, set_params):
    from argparse import Namespace

    return model_from_args(Namespace(model=spec, set_params=set_params))


def _read(path: str, args=None) -> xr.Dataset:
    """A recording (checked), or an estimate / FRF dataset written by railrig."""
    from ..identification.recordings import read_recording

    if args is not None and uses_measured_file(args, path):
        return read_measured(path, args)
    p = Path(path)
    if not p.exists():
        raise InputError(f"no such file: {path}")
    if p.suffix.lower() in (".nc", ".nc4", ".netcdf", ".h5", ".hdf5"):
        try:
            with xr.open_dataset(p, engine="h5netcdf") as opened:
                ds = opened.load()
        except (OSError, ValueError) as err:
            raise InputError(f"{path}: cannot be read as netCDF: {err}") from err
        if "H_real" in ds or "frequency" in ds.dims:
            return ds
    return read_recording(p)


def _is_frf(ds: xr.Dataset) -> bool:
    return "H_real" in ds or ("H" in ds and "frequency" in ds.dims)


def _default_nperseg(rec: xr.Dataset) -> int:
    n = rec.sizes["time"]
    return int(2 ** max(int(np.floor(np.log2(max(n // 8, 16)))), 4))


def _estimate(args, rec):
    from ..identification.spectral import estimate

    return estimate(rec, inputs=args.inputs, outputs=args.outputs,
                    drives=getattr(args, "drives", None),
                    nperseg=args.nperseg or _default_nperseg(rec),
                    window=getattr(args, "window", "hann"),
                    overlap=getattr(args, "overlap", 0.5),
                    detrend="constant" if getattr(args, "detrend", True) else False,
                    estimator=args.estimator)


# ----------------------------------------------------------------------------- commands
def _frf_csv(result) -> str:
    """A stepped-sine result as CSV: one row per frequency, output and input, with units."""
    from .common import to_csv

    unit = result.frf.attrs.get("units", "")
    rows = []
    frf = result.frf.transpose("output", "input", "frequency")
    exact = result.exact.transpose("output", "input", "frequency")
    rel = result.relative_error.transpose("output", "input", "frequency")
    for i, o in enumerate(frf["output"].values):
        for j, u in enumerate(frf["input"].values):
            for k, f in enumerate(frf["frequency"].values):
                h, e = complex(frf.values[i, j, k]), complex(exact.values[i, j, k])
                rows.append({"frequency [Hz]": float(f), "output": str(o), "input": str(u),
                             f"H_real [{unit}]": h.real, f"H_imag [{unit}]": h.imag,
                             f"exact_real [{unit}]": e.real, f"exact_imag [{unit}]": e.imag,
                             "relative_error [1]": float(rel.values[i, j, k])})
    return to_csv(rows)


def cmd_test(args) -> int:
    from ..identification.recordings import write_recording
    from ..stand.runtest import run_test

    model = model_from_args(args)
    desc = _description(args, model)
    result = run_test(model, desc, progress=_progress(args))
    lines = [f"test '{desc.name}' on model '{model.name}': {desc.excitation.method}"]
    if isinstance(result, xr.Dataset):
        write_recording(result, args.save)
        lines.append(f"recorded {result.sizes['time']} samples at {desc.sampling_rate_hz:g} Hz "
                     f"({desc.duration_s:g} s), channels: "
                     + ", ".join(f"{n} [{result[n].attrs['units']}] ({result[n].attrs['kind']})"
                                 for n in result.data_vars))
    else:
        from ..stand.randomtest import save_dataset

        if Path(args.save).suffix.lower() == ".csv":
            from ..io import atomic_write_text

            atomic_write_text(args.save, _frf_csv(result))
        else:
            save_dataset(result.to_dataset(), args.save)
        err = result.relative_error.values
        lines.append(f"{len(desc.excitation.frequencies_hz)} frequencies x "
                     f"{len(desc.excited)} input(s): test duration {result.duration_s:.1f} s "
                     f"(waits {float(result.wait_s.sum()):.1f} s, fits "
                     f"{float(result.fit_s.sum()):.1f} s)")
        lim = result.limiting_mode.values
        if np.isfinite(lim).any():
            lines.append(f"the waits are set by the mode at {np.nanmax(lim):.4g} Hz")
        lines.append(f"largest relative error against the exact FRF: {np.nanmax(err):.3g}")
    lines.append(f"saved to {args.save}")
    emit(args, "\n".join(lines))
    return 0


def _compare_exact(args, rec, result):
    from ..equations.statespace import as_system
    from ..stand.randomtest import compare_with_exact, exact_reference

    model = _load_model(args.model, args.set_params)
    system = as_system(model)
    f = result["frequency"].values
    inputs = [str(v) for v in result["input"].values]
    outputs = [str(v) for v in result["output"].values]
    if "simulation_step_s" in rec.attrs:
        exact = exact_reference(system, rec, f, inputs, outputs)
        what = "ZOH-discrete FRF of the simulation"
    else:
        from ..analysis.frequency import frequency_response

        exact = frequency_response(system, f, inputs=inputs, outputs=outputs).data
        what = "continuous FRF of the model"
    return compare_with_exact(result, exact), what


def cmd_estimate(args) -> int:
    from ..identification.modalid import frf_from_dataset, plot_stability_diagram, stability_diagram
    from ..identification.spectral_plots import plot_estimate
    from ..stand.randomtest import plot_autospectra, save_dataset

    if args.format == "netcdf":  # the estimate itself is the result: -o FILE.nc
        if not args.output_file:
            raise InputError("--format netcdf needs -o FILE (.nc)")
        args.save, args.output_file = args.output_file, None
    ds = _read(args.recording, args)
    lines: list[str] = []
    payload: dict = {}
    if _is_frf(ds):  # a stepped-sine FRF: nothing to estimate, report and plot it
        H = frf_from_dataset(ds)
        if ds.attrs.get("model") and not H.attrs.get("model"):  # the plot title names it
            H = H.assign_attrs(model=ds.attrs["model"])
        result = xr.Dataset({"H": H})
        lines.append(f"{args.recording}: FRF ({ds.attrs.get('method', 'saved')}), "
                     f"{H.sizes['frequency']} frequencies, outputs "
                     + ", ".join(map(str, H["output"].values)) + "; inputs "
                     + ", ".join(map(str, H["input"].values)))
        if "relative_error" in ds:
            lines.append(f"largest relative error against the exact FRF: "
                         f"{float(ds['relative_error'].max()):.3g}")
        if args.plot:
            _plot_frf_only(H, args)
        rec = None
    else:
        rec = ds
        result = _estimate(args, rec)
        a = result.attrs
        lines.append(f"{args.recording}: {rec.sizes['time']} samples at "
                     f"{rec.attrs['sampling_rate_hz']:g} Hz; nperseg {a['nperseg']}, "
                     f"window {a['window']}, n_d = {a['n_d']:.1f}, B_e = "
                     f"{a['resolution_bandwidth_hz']:.4g} Hz; estimator {a['estimator']}")
        lines.append(f"zero-coherence level (alpha {a['alpha']:g}): "
                     f"{a['coherence_significance']:.3g}; random error of spectra "
                     f"{a['spectral_density_error']:.3g}")
        lines.append(f"{'output':<22} {'input':<16} {'mean coh':>9} {'min coh':>9} "
                     f"{'median eps|H|':>14}")
        coh = result["ordinary_coherence"]
        eps = result["H_magnitude_error"]
        rows = []
        for o in result["output"].values:
            for i in result["input"].values:
                c = coh.sel(output=o, input=i).values[1:]
                e = eps.sel(output=o, input=i).values[1:]
                rows.append({"output": str(o), "input": str(i),
                             "mean_coherence": float(np.nanmean(c)),
                             "min_coherence": float(np.nanmin(c)),
                             "median_error": float(np.nanmedian(e))})
                lines.append(f"{str(o):<22} {str(i):<16} {rows[-1]['mean_coherence']:9.4f} "
                             f"{rows[-1]['min_coherence']:9.4f} {rows[-1]['median_error']:14.4g}")
        payload["pairs"] = rows
        if args.plot:
            o, i = args.plot_pair or (str(result["output"].values[0]),
                                      str(result["input"].values[0]))
            plot_estimate(result, o, i, args.plot)
        if args.plot_spectra:
            plot_autospectra(result, args.plot_spectra)
        H = result["H"]
    if args.model and rec is not None:
        cmp, what = _compare_exact(args, rec, result)
        rel = cmp["relative_error"].values[..., 1:]
        lines.append(f"against the {what}: median relative error {np.nanmedian(rel):.3g}, "
                     f"median |error|/eps {np.nanmedian(np.abs(cmp['normalised_error'])):.3g}")
        payload["median_relative_error"] = float(np.nanmedian(rel))
    if args.plot_stability:
        f = H["frequency"].values
        lo, hi = args.band if args.band else (f[f > 0].min(), f.max())
        sel = (f >= lo) & (f <= hi) & np.all(np.isfinite(H.values), axis=(0, 1))
        diagram = stability_diagram(H.values[:, :, sel], f[sel], args.max_order)
        plot_stability_diagram(diagram, args.plot_stability)
    if args.save:
        save_dataset(result, args.save)
        lines.append(f"saved to {args.save}")
    for name in ("plot", "plot_spectra", "plot_stability"):
        if getattr(args, name):
            lines.append(f"plot written to {getattr(args, name)}")
    if args.format == "json":
        payload["attrs"] = {k: v for k, v in result.attrs.items()}
        emit(args, to_json(payload))
    else:
        emit(args, "\n".join(lines))
    return 0


def _frf_unit(H: xr.DataArray, output: str, input: str) -> str:
    """``output unit/input unit`` from the coordinates or attributes of a saved FRF."""
    sel = H.sel(output=output, input=input)
    ou = str(sel.coords["output_units"].values) if "output_units" in sel.coords else None
    iu = str(sel.coords["input_units"].values) if "input_units" in sel.coords else None
    if ou is not None and iu is not None:
        return f"{ou or '1'}/{iu or '1'}"
    units = H.attrs.get("units", "")
    return units if units and "/" in units else ""


def _plot_frf_only(H: xr.DataArray, args) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from ..io import atomic_path

    pairs = [tuple(args.plot_pair)] if args.plot_pair else [
        (str(o), str(i)) for o in H["output"].values for i in H["input"].values]
    f = H["frequency"].values
    fig = Figure(figsize=(8, 3.2 * len(pairs) + 1.0), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(pairs), 2, squeeze=False, sharex=True)
    for (o, i), (ax1, ax2) in zip(pairs, axes, strict=True):
        h = H.sel(output=o, input=i).values
        unit = _frf_unit(H, o, i)
        ax1.loglog(f, np.abs(h), "o-", ms=3)
        ax2.semilogx(f, np.degrees(np.unwrap(np.angle(h))), "o-", ms=3)
        ax1.set_ylabel(f"|H| [{unit}]" if unit else "|H|")
        ax1.set_title(f"{o} / {i}", fontsize="small")
        ax2.set_ylabel("phase  [deg]")
        for ax in (ax1, ax2):
            ax.grid(True, which="both", lw=0.4, alpha=0.5)
    for ax in axes[-1]:
        ax.set_xlabel("frequency  [Hz]")
    model = H.attrs.get("model") or H.attrs.get("system")
    fig.suptitle("stepped-sine FRF" + (f" of '{model}'" if model else "")
                 + f", {len(pairs)} channel(s)", fontsize="medium")
    fmt = Path(args.plot).suffix.lower().lstrip(".")
    with atomic_path(args.plot) as tmp:
        fig.savefig(tmp, format=fmt, dpi=150)


def cmd_identify(args) -> int:
    from ..identification.modalid import (
        compare_modes,
        frf_from_dataset,
        identify_modes,
        plot_stability_diagram,
    )

    ds = _read(args.recording, args)
    if args.output_only:
        return run_output_only(args, ds)
    rec = None
    if _is_frf(ds):
        H = frf_from_dataset(ds)
        est = None
        if "H_magnitude_error" in ds:
            est = xr.Dataset({"H": H, "H_magnitude_error": ds["H_magnitude_error"]})
    else:
        rec = ds
        est = _estimate(args, rec)
        H = est["H"]
    payload: dict = {}
    lines: list[str] = []
    if args.modes:
        weights = None
        if est is not None and args.weighted:
            w = 1.0 / (np.abs(est["H"].values) * est["H_magnitude_error"].values)
            weights = np.where(np.isfinite(w), w, 0.0)
        ident = identify_modes(H, band=tuple(args.band) if args.band else None,
                               max_order=args.max_order, order=args.order, weights=weights)
        lines.append(ident.table())
        payload["modes"] = [{"natural_frequency_hz": float(ident.modes["natural_frequency_hz"][k]),
                             "damping_ratio": float(ident.modes["damping_ratio"][k])}
                            for k in range(ident.modes.sizes["mode"])]
        truth = None
        if args.model:
            model = _load_model(args.model, args.set_params)
            cmp = compare_modes(ident, model)
            truth = cmp["true_natural_frequency_hz"].values
            lines.append("")
            lines.append(f"{'mode':>4} {'f_id [Hz]':>10} {'f_true':>10} {'df/f':>9} "
                         f"{'zeta_id':>8} {'zeta':>8} {'dz/z':>8} {'MAC':>6}  model mode")
            for k in range(cmp.sizes["mode"]):
                c = cmp.isel(mode=k)
                lines.append(f"{k + 1:4d} {float(c['natural_frequency_hz']):10.4f} "
                             f"{float(c['true_natural_frequency_hz']):10.4f} "
                             f"{float(c['frequency_error']):9.2e} "
                             f"{float(c['damping_ratio']):8.4f} "
                             f"{float(c['true_damping_ratio']):8.4f} "
                             f"{float(c['damping_error']):8.3f} {float(c['mac']):6.3f}  "
                             f"{int(c['true_mode'])} ({str(c['true_label'].values)})")
                payload["modes"][k].update(
                    true_natural_frequency_hz=float(c["true_natural_frequency_hz"]),
                    true_damping_ratio=float(c["true_damping_ratio"]), mac=float(c["mac"]),
                    true_label=str(c["true_label"].values))
        if args.plot:
            plot_stability_diagram(ident.diagram, args.plot, identified=ident,
                                   true_frequencies=truth)
            lines.append(f"stability diagram written to {args.plot}")
    else:
        from ..identification.updating import identify_parameters

        if not args.model:
            raise InputError("--parameters needs --model MODEL (the model to update)")
        model = _load_model(args.model, args.set_params)
        hold = None
        if args.hold_step == "auto":
            if rec is not None and "simulation_step_s" in rec.attrs:
                hold = float(rec.attrs["simulation_step_s"])
        elif args.hold_step != "none":
            try:
                hold = float(args.hold_step)
            except ValueError as err:
                raise InputError(f"--hold-step '{args.hold_step}': expected auto, none or a "
                                 "number of seconds") from err
        measured = est if est is not None else H
        res = identify_parameters(model, measured, args.parameters,
                                  band=tuple(args.band) if args.band else None,
                                  hold_step_s=hold, bin_step=args.bin_step)
        lines.append(res.table())
        p = res.parameters
        payload["parameters"] = [
            {"name": str(n), "nominal": float(p["nominal"][k]),
             "estimate": float(p["estimate"][k]),
             "standard_error": float(p["standard_error"][k]),
             "lower": float(p["lower"][k]), "upper": float(p["upper"][k])}
            for k, n in enumerate(p["parameter"].values)]
        payload["reduced_chi2"] = float(p.attrs["reduced_chi2"])
    if args.format == "json":
        emit(args, json.dumps(json.loads(to_json(payload)), indent=1))
    else:
        emit(args, "\n".join(lines))
    return 0
