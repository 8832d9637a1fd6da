"""``railrig stability``: eigenvalues against speed and the linear critical speed."""

from __future__ import annotations

import math

from ..errors import InputError, ModelError
from ..io.jsonable import to_json
from ..vehicle.stability import (
    LATERAL,
    critical_speed,
    critical_speed_sensitivity,
    default_parameters,
    plot_least_damping,
)
from ..vehicle.wheelrail import with_wheelrail
from .common import (
    add_format_argument,
    add_model_argument,
    add_output_argument,
    add_speed_argument,
    emit,
    model_from_args,
)


def register(sub) -> None:
    p = sub.add_parser("stability", help="eigenvalues against running speed, linear critical "
                       "speed (hunting) on track or on a roller rig")
    add_model_argument(p)
    add_output_argument(p)
    add_speed_argument(p, many=True, required=True,
                       help="speed grid in m/s: VMIN:VMAX:N (N evenly spaced, e.g. 10:120:23) "
                       "or a list V1,V2,... (at least 2 speeds)")
    p.add_argument("--conicity", type=float, nargs="+", metavar="LAMBDA",
                   help="equivalent conicity of every wheelset (one run per value)")
    p.add_argument("--threshold", type=float, default=0.0,
                   help="damping ratio defining the critical speed (default 0: neutral)")
    p.add_argument("--lateral", action="store_true",
                   help="consider only lateral modes (y, roll, yaw), e.g. with --threshold > 0")
    p.add_argument("--max-frequency", type=float, default=None, metavar="HZ",
                   help="consider only modes up to this damped frequency (Hz)")
    p.add_argument("--sensitivity", action="store_true",
                   help="also the sensitivity of the critical speed to conicity, creep, "
                   "primary and secondary suspension")
    p.add_argument("--plot", metavar="FILE", help="write the root locus as a PNG")
    add_format_argument(p, ("table", "json"), "json")
    p.set_defaults(func=cmd_stability)


def cmd_stability(args) -> int:
    speeds = args.speed
    if len(speeds) < 2:
        raise InputError(f"--speed {speeds[0]:g}: the critical speed needs at least 2 speeds; "
                         "give VMIN:VMAX:N or V1,V2,...")
    model = model_from_args(args)
    if "wheelsets" not in model.extensions:
        raise ModelError(f"model '{model.name}' has no 'wheelsets' section; the running "
                         "stability needs the wheel–rail contact (see docs/wheel-rail-and-"
                         "stability.md), e.g. the library model coach-on-track")
    conicities = args.conicity or [None]
    for c in conicities:
        if c is not None and (c < 0 or not math.isfinite(c)):
            raise InputError(f"--conicity {c}: expected a number >= 0")
    if args.max_frequency is not None and not args.max_frequency > 0:
        raise InputError(f"--max-frequency {args.max_frequency}: expected a frequency > 0 Hz")
    filters = {"directions": LATERAL if args.lateral else None,
               "max_frequency_hz": args.max_frequency}
    runs, loci, crits, labels = [], [], [], []
    for c in conicities:
        m = model if c is None else with_wheelrail(model, conicity=c)
        crit = critical_speed(m, speeds=speeds, threshold=args.threshold, **filters)
        run = {"conicity": c, "critical": crit.to_dict(), "speeds": crit.locus.table()}
        if args.sensitivity:
            if crit.speed is None:
                run["sensitivity"] = None
            else:
                sens = critical_speed_sensitivity(m, default_parameters(m),
                                                  threshold=args.threshold, critical=crit,
                                                  **filters)
                run["sensitivity"] = [s.to_dict() for s in sens.items]
        runs.append(run)
        loci.append(crit.locus)
        crits.append(crit)
        labels.append("model conicity" if c is None else f"λ = {c:g}")
    if args.plot:
        if len(loci) == 1:
            loci[0].plot(args.plot, critical=crits[0])
        else:
            plot_least_damping(args.plot, loci, crits, labels)
    doc = {"model": model.name, "threshold": args.threshold,
           "modes": {"directions": (list(filters["directions"]) if filters["directions"]
                                    else None),
                     "max_frequency_hz": args.max_frequency},
           "support": model.extensions["wheelsets"].support, "runs": runs}
    if args.format == "json":
        emit(args, to_json(doc))
    else:
        lines = [f"model {model.name} ({doc['support']}), threshold ζ = {args.threshold:g}",
                 f"{'conicity':>10}  {'V_crit m/s':>10}  {'km/h':>7}  {'f Hz':>6}  status"]
        for c, crit in zip(conicities, crits, strict=True):
            v = "-" if crit.speed is None else f"{crit.speed:10.2f}"
            kmh = "-" if crit.speed is None else f"{3.6 * crit.speed:7.1f}"
            f = "-" if crit.frequency_hz is None else f"{crit.frequency_hz:6.2f}"
            cc = "model" if c is None else f"{c:g}"
            lines.append(f"{cc:>10}  {v:>10}  {kmh:>7}  {f:>6}  {crit.status}")
        for run in runs:
            if run.get("sensitivity"):
                cc = "model" if run["conicity"] is None else f"{run['conicity']:g}"
                lines.append(f"  sensitivity at conicity {cc} (elasticity = d ln V_crit / "
                             "d ln p):")
            for s in run.get("sensitivity") or []:
                lines.append(f"    {s['name']:<40} elasticity {s['elasticity']:+.3f}")
        emit(args, "\n".join(lines))
    return 0
