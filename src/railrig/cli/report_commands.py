"""``railrig report`` (self-contained HTML, optional PDF) and ``railrig view`` (local viewer)."""

from __future__ import annotations

import sys
from pathlib import Path

from ..errors import InputError
from .common import add_model_argument, model_from_args, speed_value


def register(sub) -> None:
    p = sub.add_parser("report", help="write a self-contained HTML report (and a PDF)",
                       description="Write one self-contained HTML file with the model summary, "
                       "a 3-D schematic, the animated modes, Bode plots and the "
                       "controllability verdict; print where it is and the mode table.")
    add_model_argument(p)
    p.add_argument("-o", "--output-file", dest="output_file", metavar="FILE",
                   help="HTML file to write (default: MODELNAME.html in the current directory)")
    p.add_argument("--pdf", metavar="FILE", help="also write a static PDF with the same content")
    p.add_argument("--analyses", metavar="LIST",
                   help="comma-separated sections to include (default: every default section; "
                   "see --list-analyses)")
    p.add_argument("--channel", dest="bode_channels", action="append", default=[],
                   metavar="INPUT:OUTPUT",
                   help="Bode-plot channel (repeatable; default: the first input to the first "
                   "six outputs)")
    p.add_argument("--speed", type=speed_value, default=None, metavar="V",
                   help="running speed, m/s (also the speed imitated by the stochastic and "
                   "comfort sections; default there 160 km/h)")
    p.add_argument("--track-class", dest="track_class", type=int, default=5,
                   help="FRA/AAR track class of the stochastic section (5 or 6; default 5)")
    p.add_argument("--recording", metavar="FILE",
                   help="recording (netCDF/CSV, railrig.identification.recordings layout) for the "
                   "identification section instead of its simulated test, and the run the "
                   "diagnosis section diagnoses")
    p.add_argument("--diagnoser", metavar="FILE",
                   help="diagnoser saved by 'railrig train': adds the diagnosis section "
                   "(needs --recording)")
    p.add_argument("--payload", type=float, default=None,
                   help="payload of the diagnosed run, kg (default: the recording's)")
    p.add_argument("--evaluation", metavar="FILE",
                   help="diagnosis evaluation written by 'railrig evaluate ... -o FILE.json': "
                   "adds the evaluation section (per-set scores, confusion matrices, "
                   "reliability diagrams)")
    p.add_argument("--list-analyses", action="store_true",
                   help="list the report sections available and exit")
    p.add_argument("--quiet", action="store_true", help="print only the path(s) written")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("view", help="browse the model, its modes and FRFs in a local web app",
                       description="Serve an interactive viewer of the model on this machine "
                       "(127.0.0.1 by default): 3-D model, animated modes with an amplitude "
                       "slider, FRF of a chosen input and output, parameter editor.")
    add_model_argument(p)
    p.add_argument("--port", type=int, default=8050,
                   help="TCP port (default 8050; 0 picks a free one)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1: this machine only)")
    p.add_argument("--speed", type=speed_value, default=None, metavar="V",
                   help="running speed, m/s")
    p.set_defaults(func=cmd_view)


def cmd_report(args) -> int:
    from ..report import available_sections, build_report

    if args.list_analyses:
        for name, spec in available_sections().items():
            tag = "always" if spec.always else ("default" if spec.default else "on request")
            print(f"{name:<18} {tag:<10} {spec.title}")
        return 0
    model = model_from_args(args)
    analyses = None
    if args.analyses is not None:
        analyses = [a for a in args.analyses.split(",") if a.strip()]
    if args.speed is not None and not args.speed > 0:
        raise InputError(f"--speed {args.speed}: expected a positive speed in m/s")
    if args.track_class not in (5, 6):
        raise InputError(f"--track-class {args.track_class}: expected 5 or 6")
    for opt in ("recording", "diagnoser", "evaluation"):
        value = getattr(args, opt)
        if value is not None and not Path(value).exists():
            raise InputError(f"--{opt} {value}: no such file")
    if args.diagnoser and not args.recording:
        raise InputError("--diagnoser needs --recording FILE: the run to diagnose")
    report = build_report(model, analyses=analyses, channels=args.bode_channels or None,
                          speed=args.speed, track_class=args.track_class,
                          recording=args.recording, diagnoser=args.diagnoser,
                          payload=args.payload, evaluation=args.evaluation)
    out = Path(args.output_file or f"{model.name}.html")
    if out.parent and not out.parent.exists():
        raise InputError(f"-o {out}: directory '{out.parent}' does not exist")
    report.write_html(out)
    written = [out]
    if args.pdf:
        pdf = Path(args.pdf)
        if pdf.parent and not pdf.parent.exists():
            raise InputError(f"--pdf {pdf}: directory '{pdf.parent}' does not exist")
        report.write_pdf(pdf)
        written.append(pdf)
    if args.quiet:
        print("\n".join(str(p) for p in written))
        return 0
    lines = [f"report of '{model.name}' written to {out.resolve()}"]
    if args.pdf:
        lines.append(f"PDF written to {Path(args.pdf).resolve()}")
    if report.skipped:
        lines.append("not available in this installation: " + ", ".join(report.skipped))
    names = [s.name for s in report.sections]
    if "modes" in names:
        modal = report.context.modal
        lines += ["", f"modes of '{model.name}' ({model.n_dofs} DOF, "
                  f"{report.context.system.n_states} states)", "", modal.table()]
    if "controllability" in names:
        from ..report.sections.controllability import verdict_text

        c, o = verdict_text(report.section("controllability").data)
        lines += ["", c] + ([o] if o else [])
    lines += _where_run_lines(report, names)
    print("\n".join(lines))
    return 0


def _where_run_lines(report, names) -> list[str]:
    """A few lines per section "where run": RMS values, identified modes, suspects."""
    lines: list[str] = []
    if "stochastic" in names:
        d = report.section("stochastic").data
        if "reason" in d:
            lines += ["", "stochastic response not computed: " + d["reason"]]
        else:
            lines += ["", f"RMS when running at {d['speed']:.4g} m/s over an FRA class "
                      f"{d['track_class']} track ({d['band'][0]:g}-{d['band'][1]:g} Hz):"]
            for r in d["rows"]:
                if r["reached"]:
                    lines.append(f"  {r['output']:<24} {r['rms']:12.4g}  {r['unit']}")
            n_not = sum(not r["reached"] for r in d["rows"])
            if n_not:
                lines.append(f"  ({n_not} output(s) not reached by the excitation)")
    if "identification" in names:
        d = report.section("identification").data
        if "reason" in d:
            lines += ["", f"identification not computed from {d['name']}: {d['reason']}"]
        elif d["modes"]:
            lines += ["", f"identified modes ({d['source']}, pLSCF order {d['order']}):"]
            for k, m in enumerate(d["modes"], start=1):
                true = (f"  true {m['f_true']:.4f} Hz, zeta {m['zeta_true']:.4f}, MAC "
                        f"{m['mac']:.2f}: {m['mode']} ({m['label']})" if "f_true" in m else "")
                lines.append(f"  {k:2d}  {m['f_id']:8.4f} Hz  zeta {m['zeta_id']:.4f}{true}")
        else:
            lines += ["", "identification: no modes identified (" + d["ident_reason"] + ")"]
    if "evaluation" in names:
        from ..report.sections.evaluation import HEADERS, score_rows

        d = report.section("evaluation").data
        lines += ["", f"evaluation of the diagnosers ({d['source']}): " + ", ".join(
            HEADERS[1:7])]
        for row in score_rows(d):
            lines.append("  " + "  ".join(row[:7]))
    if "diagnosis" in names:
        d = report.section("diagnosis").data
        lines += ["", f"diagnosis ({d['diagnoser']}): rank, suspect, confidence, severity"]
        for k, sus in enumerate(d["suspects"][:5], start=1):
            sev = "-" if sus["severity"] is None else f"{sus['severity']:.2f}"
            lines.append(f"  {k:2d}  {sus['label']:<24} {sus['confidence']:6.2f}  {sev}")
    return lines


def cmd_view(args) -> int:
    from ..viewer import serve

    model = model_from_args(args)
    if not 0 <= args.port <= 65535:
        raise InputError(f"--port {args.port}: expected 0 … 65535")
    try:
        server = serve(model, host=args.host, port=args.port, speed=args.speed)
    except OSError as err:
        raise InputError(f"cannot listen on {args.host}:{args.port}: {err.strerror or err}") \
            from err
    host, port = server.server_address[:2]
    print(f"railrig viewer of '{model.name}' at http://{host}:{port}/  (Ctrl-C to stop)",
          flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        print("railrig: viewer stopped", file=sys.stderr)
    finally:
        server.server_close()
    return 0
