"""``railrig frf``, ``psd``, ``simulate``: frequency, spectral and time responses."""

from __future__ import annotations

import io
import os

import numpy as np

from ..analysis.frequency import METHODS, frequency_response, singular_state_matrix
from ..analysis.signals import Chirp, Impulse, Ramp, Sine, Step, from_csv
from ..analysis.stochastic import output_psd, track_delays
from ..analysis.timeresp import simulate
from ..equations.statespace import state_space
from ..errors import InputError, ModelError, check_labels
from ..io import atomic_path
from ..io.jsonable import to_json
from ..vehicle.track import band_limited_psd, track_spectrum, white_noise_psd
from .common import (
    add_channel_arguments,
    add_format_argument,
    add_model_argument,
    add_output_argument,
    add_speed_argument,
    emit,
    model_from_args,
    to_csv,
)


def register(sub) -> None:
    p = sub.add_parser("frf", help="frequency responses (amplitude and phase) between inputs "
                       "and outputs")
    add_model_argument(p)
    add_output_argument(p)
    add_channel_arguments(p)
    p.add_argument("--frequency", default="0.1:30:300", metavar="FMIN:FMAX:N",
                   help="frequency grid in Hz (default 0.1:30:300)")
    p.add_argument("--log", action="store_true", help="logarithmic frequency spacing")
    add_format_argument(p, ("table", "json", "csv", "netcdf"), "table")
    p.add_argument("--plot", nargs="+", metavar="FILE",
                   help="also draw the FRF to FILE (.png/.svg/.pdf), kind --plot-kind")
    p.add_argument("--plot-kind", choices=("bode", "nyquist"), default="bode",
                   help="bode: |H| and phase against frequency; nyquist: Im H against Re H "
                   "(default bode)")
    add_speed_argument(p)
    p.add_argument("--method", choices=METHODS, default="auto",
                   help="solver: modal (eigen-decomposition), schur (real Schur form), "
                   "sparse (one sparse LU of sI - A per frequency, large models), direct "
                   "(one dense solve per frequency), auto (chosen by size and sparsity)")
    p.set_defaults(func=cmd_frf)

    p = sub.add_parser("psd", help="output spectral densities and RMS values to random input")
    add_model_argument(p)
    add_output_argument(p)
    p.add_argument("--spectrum", required=True, metavar="SPEC",
                   help="track:class=5,direction=vertical | white:level=G | "
                   "band:level=G,f_low=F1,f_high=F2 (G in unit^2/Hz)")
    add_speed_argument(p, help="running speed V, m/s (track spectra; sets the input delays)")
    add_channel_arguments(p, inputs_help="driven input (repeatable; default: all inputs)")
    p.add_argument("--frequency", default="0.1:30:3000", metavar="FMIN:FMAX:N",
                   help="integration grid in Hz (default 0.1:30:3000)")
    p.add_argument("--independent", action="store_true",
                   help="inputs are independent copies of the spectrum (no delays)")
    add_format_argument(p, ("table", "json", "csv"), "table")
    p.set_defaults(func=cmd_psd)

    p = sub.add_parser("simulate", help="time response to step, impulse, sine, chirp or "
                       "sampled inputs")
    add_model_argument(p)
    add_output_argument(p)
    p.add_argument("--input", dest="inputs", action="append", default=[],
                   metavar="NAME=SIGNAL",
                   help="step[:amplitude=A,start=T] | impulse[:area=A,time=T] | "
                   "ramp:slope=S | sine:f=F,amplitude=A,phase=RAD | "
                   "chirp:f0=F0,f1=F1,duration=T,amplitude=A,method=linear|log | "
                   "FILE.csv[:COLUMN] (repeatable)")
    p.add_argument("--duration", type=float, required=True, help="simulated time, s")
    p.add_argument("--dt", type=float, required=True, help="time step, s")
    p.add_argument("--output", dest="outputs", action="extend", nargs="+", metavar="NAME",
                   help="output label (repeatable; default: all outputs)")
    p.add_argument("--method", choices=("foh", "zoh"), default="foh",
                   help="input hold between samples: foh = linear (first-order hold), zoh = "
                   "constant (zero-order hold) (default foh)")
    add_format_argument(p, ("csv", "netcdf"), "csv")
    p.add_argument("--plot", metavar="FILE", help="plot the outputs to FILE (.png/.svg/.pdf)")
    p.set_defaults(func=cmd_simulate)


# ----------------------------------------------------------------------------- parsing
def parse_grid(text: str, log: bool = False) -> np.ndarray:
    """``FMIN:FMAX:N`` → N frequencies (Hz), linear or logarithmic."""
    parts = text.split(":")
    try:
        if len(parts) != 3:
            raise ValueError
        f0, f1, n = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError as err:
        raise InputError(f"--frequency '{text}': expected FMIN:FMAX:N, e.g. 0.1:30:300") from err
    if n < 1 or f1 < f0 or f0 < 0:
        raise InputError(f"--frequency '{text}': need 0 ≤ FMIN ≤ FMAX and N ≥ 1")
    if log:
        if f0 <= 0:
            raise InputError(f"--frequency '{text}': a logarithmic grid needs FMIN > 0")
        return np.geomspace(f0, f1, n)
    return np.linspace(f0, f1, n)


def _options(spec: str, what: str, allowed: dict[str, type]) -> dict:
    out: dict = {}
    if not spec:
        return out
    for item in spec.split(","):
        if "=" not in item:
            raise InputError(f"{what}: '{item}' is not KEY=VALUE")
        k, v = (s.strip() for s in item.split("=", 1))
        if k not in allowed:
            raise InputError(f"{what}: unknown option '{k}'; expected one of "
                             + ", ".join(f"'{a}'" for a in allowed))
        try:
            out[k] = allowed[k](v)
        except ValueError as err:
            raise InputError(f"{what}: option '{k}={v}' is not a valid "
                             f"{allowed[k].__name__}") from err
    return out


def parse_signal(name: str, spec: str):
    """A Signal from the ``--input NAME=SPEC`` syntax."""
    what = f"--input {name}={spec}"
    kind, _, opts = spec.partition(":")
    kind = kind.strip()
    if kind == "step":
        o = _options(opts, what, {"amplitude": float, "start": float})
        return Step(o.get("amplitude", 1.0), o.get("start", 0.0))
    if kind == "impulse":
        o = _options(opts, what, {"area": float, "time": float})
        return Impulse(o.get("area", 1.0), o.get("time", 0.0))
    if kind == "ramp":
        o = _options(opts, what, {"slope": float, "start": float})
        return Ramp(o.get("slope", 1.0), o.get("start", 0.0))
    if kind == "sine":
        o = _options(opts, what, {"f": float, "amplitude": float, "phase": float,
                                  "start": float})
        if "f" not in o:
            raise InputError(f"{what}: a sine needs f=FREQUENCY (Hz)")
        return Sine(o["f"], o.get("amplitude", 1.0), o.get("phase", 0.0), o.get("start", 0.0))
    if kind == "chirp":
        o = _options(opts, what, {"f0": float, "f1": float, "duration": float,
                                  "amplitude": float, "method": str, "start": float})
        missing = [k for k in ("f0", "f1", "duration") if k not in o]
        if missing:
            raise InputError(f"{what}: a chirp needs " + ", ".join(missing))
        return Chirp(o["f0"], o["f1"], o["duration"], o.get("amplitude", 1.0),
                     o.get("method", "linear"), 0.0, o.get("start", 0.0))
    if kind.lower().endswith(".csv"):
        column = opts or None
        if column is None:
            sigs = from_csv(kind)
            if name in sigs:
                return sigs[name]
            if len(sigs) == 1:
                return next(iter(sigs.values()))
            raise InputError(f"{what}: the file has columns "
                             + ", ".join(f"'{c}'" for c in sigs)
                             + f"; name one as {kind}:COLUMN")
        return from_csv(kind, [column])[column]
    raise InputError(f"{what}: unknown signal '{kind}'; expected step, impulse, ramp, sine, "
                     "chirp or a .csv file")


def parse_spectrum(spec: str, speed: float | None):
    """``--spectrum`` → (callable f -> PSD, unit text, is_track)."""
    kind, _, opts = spec.partition(":")
    what = f"--spectrum {spec}"
    if kind == "track":
        o = _options(opts, what, {"class": int, "direction": str})
        ts = track_spectrum(o.get("class", 5), o.get("direction", "vertical"))
        if speed is None:
            raise InputError(f"{what}: a track spectrum needs --speed V (m/s)")
        return (lambda f: ts.temporal(f, speed)), "m^2/Hz", True
    if kind == "white":
        o = _options(opts, what, {"level": float})
        if "level" not in o:
            raise InputError(f"{what}: needs level=G (unit^2/Hz)")
        return (lambda f: white_noise_psd(f, o["level"])), "unit^2/Hz", False
    if kind == "band":
        o = _options(opts, what, {"level": float, "f_low": float, "f_high": float})
        missing = [k for k in ("level", "f_low", "f_high") if k not in o]
        if missing:
            raise InputError(f"{what}: needs " + ", ".join(missing))
        return (lambda f: band_limited_psd(f, o["level"], o["f_low"], o["f_high"])), \
            "unit^2/Hz", False
    raise InputError(f"{what}: unknown spectrum '{kind}'; expected track, white or band")


# ----------------------------------------------------------------------------- handlers
def _netcdf_bytes(ds) -> bytes:
    buf = io.BytesIO()
    ds.to_netcdf(buf, engine="h5netcdf")
    return buf.getvalue()


def _frf_table(frf) -> str:
    lines = []
    ph = frf.phase_deg.values
    mag = np.abs(frf.values)
    units = frf.channel_units()
    for o, on in enumerate(frf.outputs):
        for i, inn in enumerate(frf.inputs):
            lines.append(f"{on} / {inn}")
            lines.append(f"{'f [Hz]':>12} {'|H| [' + units[o, i] + ']':>16} "
                         f"{'phase [deg]':>12}")
            for k, f in enumerate(frf.frequency):
                lines.append(f"{f:12.5g} {mag[o, i, k]:16.6g} {ph[o, i, k]:12.2f}")
            lines.append("")
    return "\n".join(lines)


def _plot_target(args) -> tuple[str, str]:
    """(kind, file) of ``--plot FILE [--plot-kind K]``; the old ``--plot KIND FILE`` is still
    read, with a deprecation note."""
    values = list(args.plot)
    if len(values) == 1:
        return args.plot_kind, values[0]
    if len(values) == 2 and values[0] in ("bode", "nyquist"):
        import sys

        print(f"railrig: note: '--plot {values[0]} FILE' is deprecated, use '--plot FILE "
              f"--plot-kind {values[0]}'", file=sys.stderr)
        return values[0], values[1]
    raise InputError(f"--plot {' '.join(values)}: expected one FILE (and --plot-kind "
                     "bode|nyquist)")


def refuse_zero_frequency(system, f: np.ndarray, name: str) -> None:
    """0 Hz in the grid of a model whose ``A`` is singular (rigid-body modes): the response
    there is unbounded (1/(m s²) of a free mass), and a computed number would be rounding
    noise (~1e29), so the grid is refused with the reason."""
    if np.any(f == 0) and singular_state_matrix(system):
        raise InputError(f"0 Hz in the frequency grid: model '{name}' has rigid-body modes "
                         "(A is singular), so the response at 0 Hz is unbounded; start the "
                         "grid above 0 Hz, e.g. --frequency 0.01:30:300")


def cmd_frf(args) -> int:
    model = model_from_args(args)
    system = state_space(model, speed=args.speed)
    f = parse_grid(args.frequency, args.log)
    check_labels("input", args.inputs or [], system.inputs)
    check_labels("output", args.outputs or [], system.outputs)
    if not system.inputs or not system.outputs:
        what = "inputs" if not system.inputs else "outputs"
        raise ModelError(f"model '{model.name}' has no {what}: there is no frequency response "
                         "to compute (declare inputs: and outputs: in the model file)")
    refuse_zero_frequency(system, f, model.name)
    frf = frequency_response(system, f, inputs=args.inputs, outputs=args.outputs,
                             method=args.method)
    if args.plot:
        kind, path = _plot_target(args)
        frf.plot(kind, path, **({"xscale": "log" if args.log else "linear"}
                                if kind == "bode" else {}))
    if args.format == "json":
        emit(args, to_json(frf.to_dict()))
    elif args.format == "csv":
        emit(args, to_csv(frf.to_rows()))
    elif args.format == "netcdf":
        if not args.output_file:
            raise InputError("--format netcdf needs -o FILE")
        emit(args, _netcdf_bytes(frf.to_dataset()))
    else:
        emit(args, _frf_table(frf))
    return 0


def cmd_psd(args) -> int:
    model = model_from_args(args)
    system = state_space(model, speed=args.speed)
    psd_fn, _, is_track = parse_spectrum(args.spectrum, args.speed)
    inputs = list(args.inputs) if args.inputs else list(system.inputs)
    check_labels("input", inputs, system.inputs)
    if not inputs:
        raise ModelError(f"model '{model.name}' has no inputs to drive")
    f = parse_grid(args.frequency)
    refuse_zero_frequency(system, f, model.name)
    if args.independent:
        source = {name: psd_fn for name in inputs}
        delays = None
    else:
        source = psd_fn
        delays = track_delays(model, args.speed, inputs) if is_track else None
    res = output_psd(system, source, f, delays=delays, inputs=inputs, outputs=args.outputs)
    if args.format == "json":
        r = res.rms()
        emit(args, to_json({"frequency_hz": f, "outputs": list(res.outputs),
                            "psd": res.psd.values, "rms": r.values,
                            "units": list(r.coords["units"].values),
                            "delays_s": delays or {}}))
    elif args.format == "csv":
        emit(args, to_csv(res.to_rows()))
    else:
        head = f"response of '{model.name}' to {args.spectrum}"
        if args.speed is not None:
            head += f" at {args.speed:g} m/s"
        if delays:
            head += "\ninput delays [s]: " + ", ".join(f"{k} {v:.4g}" for k, v in delays.items())
        emit(args, head + "\n\n" + res.table())
    return 0


def cmd_simulate(args) -> int:
    model = model_from_args(args)
    system = state_space(model)
    if not args.dt > 0 or not args.duration > 0:
        raise InputError(f"--duration and --dt must be > 0 s (got {args.duration}, {args.dt})")
    n = int(round(args.duration / args.dt)) + 1
    if n < 2:
        raise InputError("--duration must be at least one --dt")
    signals = {}
    for item in args.inputs:
        if "=" not in item:
            raise InputError(f"--input '{item}': expected NAME=SIGNAL")
        name, spec = item.split("=", 1)
        signals[name.strip()] = parse_signal(name.strip(), spec.strip())
    check_labels("input", list(signals), system.inputs)
    t = np.arange(n) * args.dt
    res = simulate(system, t, signals, method=args.method, outputs=args.outputs)
    if args.plot:
        res.plot(args.plot)
    if args.format == "netcdf":
        if not args.output_file:
            raise InputError("--format netcdf needs -o FILE")
        with atomic_path(os.fspath(args.output_file)) as tmp:
            res.data.to_netcdf(tmp, engine="h5netcdf")
    else:
        emit(args, res.to_csv())
    return 0
