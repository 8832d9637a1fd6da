"""``railrig twist``, ``railrig rotation`` and ``railrig replicate``: the stand's acceptance
tests and the drive-signal iteration."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..io.jsonable import to_json
from .common import (
    add_model_argument,
    add_output_argument,
    add_speed_argument,
    emit,
    model_from_args,
    parse_assignments,
    to_csv,
)


def register(sub) -> None:
    p = sub.add_parser(
        "twist", help="wheel unloading dQ/Q0 on a twist rig (safety against derailment)",
        description="Static wheel loads and the wheel unloading ratio dQ/Q0 of every wheel when "
        "the rig's wheel supports impose a twist g (per mille) over a base, with the worst "
        "wheel against the limit and the torsional stiffness implied.  Example: "
        "railrig twist coach --twist 5 --base wheelbase --format table")
    add_model_argument(p)
    add_output_argument(p)
    p.add_argument("--twist", type=float, required=True, metavar="G",
                   help="twist g in per mille (mm of cross-level per m of base); negative "
                   "lowers the supports instead of raising them")
    p.add_argument("--base", default="wheelbase", metavar="B",
                   help="base: 'wheelbase' (bogie wheelbase 2a+), 'centres' (bogie-centre "
                   "distance 2a*, axle distance of a two-axle wagon) or a length in m "
                   "(default wheelbase)")
    p.add_argument("--pattern", choices=("wheel", "diagonal"), default="wheel",
                   help="'wheel': the supports on one side of one end of the base move by "
                   "g B (one wheel, or one bogie side); 'diagonal': that side and the opposite "
                   "side of the other end move by g B / 2 (default wheel)")
    p.add_argument("--side", choices=("L", "R"), default="L",
                   help="side moved at --end (L: left, y > 0; default L)")
    p.add_argument("--end", choices=("front", "rear"), default="front",
                   help="end of the base moved (default front)")
    p.add_argument("--limit", type=float, default=0.6,
                   help="limit of dQ/Q0 (default 0.6, EN 14363 / UIC 530-2)")
    p.add_argument("--sensitivity", action="store_true",
                   help="also the sensitivities d(dQ/Q0)/d(ln p) of the worst wheel to the "
                   "stiffness parameters (element families, or --parameter)")
    p.add_argument("--parameter", dest="parameter", action="append", default=None,
                   metavar="PATH",
                   help="parameter path or glob for --sensitivity, e.g. "
                   "'elements.primary_*.k[2]' (repeatable; default every stiffness family)")
    p.add_argument("--step", type=float, default=1e-3,
                   help="relative step of the central differences of --sensitivity "
                   "(default 1e-3)")
    p.add_argument("--format", choices=("table", "json", "csv"), default="table",
                   help="table (default), json, or csv (one row per wheel)")
    p.set_defaults(func=cmd_twist)

    p = sub.add_parser(
        "rotation", help="bogie rotational resistance: yaw moment and X-factor",
        description="Turn a bogie (with its wheelsets, on the rig's turntable) against the "
        "held carbody by an angle at a rate: yaw moment from the elements that join them, "
        "X = M_z / (2a+ Q0), and optionally the moment-angle loop of a harmonic rotation.  "
        "Example: railrig rotation coach --set yaw_damper_c=3e5 --angle 0.01 --rate 0.005")
    add_model_argument(p)
    add_output_argument(p)
    p.add_argument("--angle", type=float, required=True, metavar="A",
                   help="yaw angle of the bogie against the carbody, rad (positive about +z)")
    p.add_argument("--rate", type=float, default=0.0, metavar="W",
                   help="angular rate, rad/s (default 0: quasi-static)")
    p.add_argument("--bogie", default="bogie_1", help="the bogie frame body (default bogie_1)")
    p.add_argument("--limit", type=float, default=None,
                   help="limit of |X| for a verdict (no default: the acceptance rules set it)")
    p.add_argument("--loop-frequency", dest="loop_frequency", type=float, default=None,
                   metavar="HZ", help="also the moment-angle loop of a harmonic rotation of "
                   "amplitude --angle at this frequency")
    p.add_argument("--plot", metavar="FILE",
                   help="write the moment-angle loop as a PNG (needs --loop-frequency)")
    p.add_argument("--format", choices=("table", "json"), default="table",
                   help="table (default) or json")
    p.set_defaults(func=cmd_rotation)

    p = sub.add_parser(
        "replicate", help="drive-signal iteration: drives that reproduce target responses",
        description="Time-waveform replication on a simulated rig: identify the FRF from the "
        "drives to the control channels by a random test, invert it per frequency "
        "(regularised), and iterate drive <- drive + gain H+ (target - response) on the true "
        "rig, reporting errors per channel and band and the actuator demand against its "
        "limits.  Example: railrig replicate freight-wagon-hydraulic-stand --set hydraulic=0 "
        "--set exciters_per_axle=1 --target running --speed 25 --channels "
        "a_floor_front_z,a_floor_rear_z --iterations 6 --gain 0.8 --plot rep.png")
    add_model_argument(p)
    add_output_argument(p)
    p.add_argument("--target", dest="target_file", required=True, metavar="FILE",
                   help="target recording (netCDF/CSV, railrig recording layout, channels "
                   "named after model outputs or mapped by --channels), or 'running' for the "
                   "model's response to the running imitation at --speed")
    p.add_argument("--channels", required=True, metavar="MAP",
                   help="control channels: model outputs 'OUT1,OUT2', pairs "
                   "'RECORDED=OUTPUT,...', or a JSON/YAML file holding a mapping "
                   "{recorded channel: model output}")
    p.add_argument("--iterations", type=int, default=6, metavar="N",
                   help="drive updates after the first drive (default 6)")
    p.add_argument("--gain", type=float, default=0.8, metavar="B",
                   help="iteration gain beta, 0 < beta <= 1 (default 0.8)")
    p.add_argument("--drive", dest="drives", action="append", default=None, metavar="INPUT",
                   help="actuator drive input (repeatable; default every rig_* input)")
    p.add_argument("--true-rig", dest="true_rig", metavar="MODEL",
                   help="the rig the iteration runs on, if not MODEL (file or library name)")
    p.add_argument("--true-set", dest="true_set", action="append", default=[],
                   metavar="PATH=VALUE",
                   help="parameter change of the true rig (model paths; repeatable)")
    p.add_argument("--frf", choices=("identify", "exact"), default="identify",
                   help="FRF from a simulated random test on MODEL (default) or the exact "
                   "discrete FRF")
    p.add_argument("--nperseg", type=int, default=1024,
                   help="FRF length N (samples per segment; default 1024)")
    p.add_argument("--method", choices=("tikhonov", "tsvd"), default="tikhonov",
                   help="regularised inverse (default tikhonov)")
    p.add_argument("--regularisation", type=float, default=1e-2, metavar="EPS",
                   help="regularisation relative to the largest singular value per frequency "
                   "(default 1e-2)")
    p.add_argument("--band", metavar="FMIN:FMAX",
                   help="control band, Hz (default 2 fs/N to 0.4 fs)")
    p.add_argument("--noise", type=float, default=0.0, metavar="REL",
                   help="measurement noise on the control channels, as a fraction of each "
                   "target's RMS (default 0)")
    p.add_argument("--mode", choices=("transient", "periodic"), default="transient",
                   help="the true rig plays the drive from rest (default) or in a loop")
    add_speed_argument(p, help="running speed for --target running, m/s")
    p.add_argument("--duration", type=float, default=40.0,
                   help="record length for --target running, s (default 40)")
    p.add_argument("--fs", type=float, default=100.0,
                   help="sampling rate for --target running, Hz (default 100)")
    p.add_argument("--stroke-limit", dest="stroke_limit", type=float, default=0.1,
                   help="actuator stroke limit, m peak (default 0.1)")
    p.add_argument("--flow-limit", dest="flow_limit", type=float, default=1.05e-3,
                   help="rated servo-valve flow, m^3/s (default 1.05e-3 = 63 l/min)")
    p.add_argument("--supply-pressure", dest="supply_pressure", type=float, default=21e6,
                   help="supply pressure, Pa (default 21e6)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random test and noise")
    p.add_argument("--plot", metavar="FILE",
                   help="PNG of target vs achieved per channel and error vs iteration")
    p.add_argument("--save", metavar="DIR",
                   help="write drive.nc (final drives) and achieved.nc (last response)")
    p.add_argument("--quiet", action="store_true", help="no progress on standard error")
    p.add_argument("--format", choices=("table", "json"), default="table",
                   help="table (default) or json")
    p.set_defaults(func=cmd_replicate)


# ----------------------------------------------------------------------------- twist
def _base(text: str):
    if text in ("wheelbase", "centres"):
        return text
    try:
        return float(text)
    except ValueError as err:
        raise InputError(f"--base '{text}': expected 'wheelbase', 'centres' or a length in "
                         "m") from err


def cmd_twist(args) -> int:
    from ..stand.twist import twist_sensitivity, twist_test

    model = model_from_args(args)
    base = _base(args.base)
    kw = {"pattern": args.pattern, "side": args.side, "end": args.end, "limit": args.limit}
    res = twist_test(model, args.twist, base, **kw)
    sens = (twist_sensitivity(model, args.twist, base, parameters=args.parameter,
                              step=args.step, **kw) if args.sensitivity else None)
    if args.format == "json":
        out = res.to_dict()
        if sens is not None:
            out["sensitivity"] = _sensitivity_rows(sens)
        emit(args, to_json(out))
    elif args.format == "csv":
        rows = res.to_dict()["wheels"]
        emit(args, "# units: x,y,support_displacement m; static_load,load,unloading N; "
             "unloading_ratio 1\n" + to_csv(rows))
    else:
        text = res.table()
        if sens is not None:
            text += "\n\n" + _sensitivity_table(sens)
        emit(args, text)
    return 0


def _sensitivity_rows(sens) -> list[dict[str, Any]]:
    return [{"parameter": str(p), "members": int(sens["members"].sel(parameter=p)),
             "value": float(sens["value"].sel(parameter=p)),
             "sensitivity": float(sens["worst_sensitivity"].sel(parameter=p)),
             "elasticity": float(sens["worst_elasticity"].sel(parameter=p))}
            for p in sens["parameter"].values]


def _sensitivity_table(sens) -> str:
    rows = sorted(_sensitivity_rows(sens), key=lambda r: -abs(r["sensitivity"]))
    lines = [f"sensitivity of dQ/Q0 of wheel {sens.attrs['worst_wheel']} "
             f"({sens.attrs['worst_ratio']:.4f}) to the parameters (central differences, "
             f"step {sens.attrs['step']:g}):", "",
             f"{'parameter':>34} {'n':>3} {'value':>11} {'d(r)/d(ln p)':>13} "
             f"{'elasticity':>11}", "-" * 76]
    for r in rows:
        lines.append(f"{r['parameter']:>34} {r['members']:3d} {r['value']:11.4g} "
                     f"{r['sensitivity']:13.4e} {r['elasticity']:11.4f}")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- rotation
def cmd_rotation(args) -> int:
    from ..stand.rotation import rotation_loop, rotation_test

    model = model_from_args(args)
    res = rotation_test(model, args.angle, args.rate, bogie=args.bogie, limit=args.limit)
    loop = None
    if args.plot and args.loop_frequency is None:
        raise InputError("--plot draws the moment-angle loop: give --loop-frequency too")
    if args.loop_frequency is not None:
        loop = rotation_loop(res, abs(args.angle), args.loop_frequency)
    if args.format == "json":
        out = res.to_dict()
        if loop is not None:
            out["loop"] = {"frequency": loop.attrs["frequency"],
                           "amplitude": loop.attrs["amplitude"],
                           "frf_magnitude": loop.attrs["frf_magnitude"],
                           "frf_phase_deg": loop.attrs["frf_phase_deg"],
                           "dissipated_energy": loop.attrs["dissipated_energy"],
                           "units": {"frequency": "Hz", "amplitude": "rad",
                                     "frf_magnitude": "N m/rad", "frf_phase_deg": "deg",
                                     "dissipated_energy": "J"}}
        emit(args, to_json(out))
    else:
        text = res.table()
        if loop is not None:
            text += (f"\n\nharmonic rotation {loop.attrs['amplitude']:g} rad at "
                     f"{loop.attrs['frequency']:g} Hz: |H| = {loop.attrs['frf_magnitude']:.5g} "
                     f"N m/rad, phase {loop.attrs['frf_phase_deg']:.4g} deg, energy per cycle "
                     f"{loop.attrs['dissipated_energy']:.5g} J")
        emit(args, text)
    if args.plot:
        _plot_loop(loop, res, args.plot)
    return 0


def _plot_loop(loop, res, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..io import atomic_path

    fig, ax = plt.subplots(figsize=(6, 4.5), constrained_layout=True)
    ax.plot(1e3 * loop["angle"].values, 1e-3 * loop["moment"].values, color="tab:blue")
    ax.set_xlabel("yaw angle [mrad]")
    ax.set_ylabel("yaw moment M_z [kN m]")
    ax.set_title(f"{res.bogie} of '{res.model_name}': {loop.attrs['frequency']:g} Hz, "
                 f"{loop.attrs['dissipated_energy']:.3g} J per cycle", fontsize=9)
    ax.grid(True, alpha=0.3)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


# ----------------------------------------------------------------------------- replicate
def channel_map(text: str) -> tuple[list[str], dict[str, str] | None]:
    """Control channels and the recorded → model-output map from ``--channels``.

    ``OUT1,OUT2`` (recorded channels named after model outputs), ``REC=OUT,...`` pairs, or a
    JSON/YAML file holding a mapping ``{recorded channel: model output}``.
    """
    path = Path(text)
    if path.suffix.lower() in (".json", ".yaml", ".yml") and path.is_file():
        import yaml

        try:
            raw = yaml.safe_load(path.read_text(encoding="utf-8"))
        except yaml.YAMLError as err:
            raise InputError(f"{path}: not a JSON/YAML channel map: {err}") from err
        if not isinstance(raw, dict) or not raw or not all(
                isinstance(k, str) and isinstance(v, str) for k, v in raw.items()):
            raise InputError(f"{path}: expected a mapping of recorded channel names to model "
                             "output names")
        return list(raw.values()), dict(raw)
    items = [s.strip() for s in text.split(",") if s.strip()]
    if not items:
        raise InputError("--channels: expected at least one model output")
    if any("=" in s for s in items):
        bad = [s for s in items if s.count("=") != 1]
        if bad:
            raise InputError(f"--channels: expected RECORDED=OUTPUT pairs, got {bad[0]!r}")
        pairs = dict(s.split("=", 1) for s in items)
        return list(pairs.values()), pairs
    return items, None


def _band(text: str | None):
    if text is None:
        return None
    try:
        lo, hi = (float(v) for v in text.split(":"))
    except ValueError as err:
        raise InputError(f"--band '{text}': expected FMIN:FMAX in Hz, e.g. 0.5:20") from err
    if not 0 < lo < hi:
        raise InputError(f"--band '{text}': expected 0 < FMIN < FMAX")
    return lo, hi


def cmd_replicate(args) -> int:
    import numpy as np

    from ..identification.recordings import read_recording, write_recording
    from ..sources import load_model
    from ..stand.replication import (
        ActuatorLimits,
        replicate,
        running_target,
        target_from_recording,
    )

    model = model_from_args(args)
    channels, mapping = channel_map(args.channels)
    if args.target_file == "running":
        if args.speed is None or not args.speed > 0:
            raise InputError("--target running needs --speed V (m/s, > 0)")
        target = running_target(model, args.speed, channels, duration=args.duration, fs=args.fs,
                                seed=args.seed)
    else:
        if not Path(args.target_file).is_file():
            raise InputError(f"--target '{args.target_file}': no such file")
        target = target_from_recording(read_recording(args.target_file), channels,
                                       channel_map=mapping)
    true_rig = None
    if args.true_rig or args.true_set:
        true_rig = load_model(args.true_rig) if args.true_rig else model
        changes = parse_assignments(args.true_set, "--true-set")
        if changes:
            true_rig = true_rig.with_parameters(changes)
    rms = {c: float(np.sqrt(np.mean(target[c].values ** 2))) for c in channels}
    if not args.noise >= 0:
        raise InputError(f"--noise must be >= 0 (got {args.noise})")
    noise = {c: args.noise * rms[c] for c in channels}

    def progress(it: int, errors: dict[str, float]) -> None:
        if not args.quiet:
            worst = max(errors, key=errors.get)
            print(f"iteration {it}: relative RMS error max {errors[worst]:.4g} ({worst})",
                  file=sys.stderr, flush=True)

    res = replicate(model, target, drives=args.drives, true_rig=true_rig,
                    iterations=args.iterations, gain=args.gain, frf=args.frf,
                    nperseg=args.nperseg, method=args.method,
                    regularisation=args.regularisation, band=_band(args.band), noise=noise,
                    mode=args.mode, seed=args.seed,
                    limits=ActuatorLimits(stroke=args.stroke_limit, rated_flow=args.flow_limit,
                                          supply_pressure=args.supply_pressure),
                    progress=progress)
    emit(args, to_json(res.to_dict()) if args.format == "json" else res.table())
    if args.plot:
        res.plot(args.plot)
    if args.save:
        out = Path(args.save)
        out.mkdir(parents=True, exist_ok=True)
        for name, ds in (("drive", res.drive), ("achieved", res.achieved)):
            rec = ds.assign_attrs(sampling_rate_hz=float(target.attrs["sampling_rate_hz"]))
            write_recording(rec, out / f"{name}.nc")
    return 0 if all(math.isfinite(float(e)) for e in res.final_error.values) else 1
