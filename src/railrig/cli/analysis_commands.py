"""``railrig sensitivity``, ``railrig reduce``, ``railrig structure``."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from ..analysis.controllability import RANK_TOL, structure_analysis
from ..analysis.coupling import subsystems
from ..analysis.placement import rank_actuators, rank_sensors
from ..analysis.reduction import balanced_truncation, compare, guyan, lock, modal_truncation
from ..analysis.sensitivity import (
    eigen_sensitivity,
    frequency_response_derivative,
    parameter_units,
    real_eigenvalue_sensitivity,
)
from ..equations.statespace import state_space
from ..errors import InputError
from ..io import atomic_write_bytes, atomic_write_text
from ..io.jsonable import to_json
from ..model.modelfile import save_model
from .common import (
    add_channel_arguments,
    add_deprecated_alias,
    add_format_argument,
    add_model_argument,
    add_output_argument,
    add_speed_argument,
    emit,
    model_from_args,
)


def register(sub) -> None:
    p = sub.add_parser("sensitivity", help="eigenvalue, frequency and damping sensitivities "
                       "to model parameters")
    add_model_argument(p)
    add_output_argument(p)
    p.add_argument("--mode", type=int, action="append", default=None, metavar="K",
                   help="mode number (repeatable; default all modes)")
    p.add_argument("--parameter", action="append", nargs="+", default=None, metavar="PATH",
                   help="parameter path(s), e.g. elements.secondary_1L.k[2] (default: every "
                   "non-zero stiffness and damping, every mass, inertia and position)")
    p.add_argument("--top", type=int, default=5, help="parameters listed per mode (table)")
    p.add_argument("--of", dest="target", choices=("modes", "real-eigenvalues", "frf"),
                   default="modes",
                   help="modes: eigenvalue, frequency and damping of the oscillatory modes "
                   "(default); real-eigenvalues: the over-damped eigenvalues and time "
                   "constants; frf: dH/dp of the frequency responses (--input, --output, "
                   "--frequency)")
    add_channel_arguments(p, inputs_help="frf: input (repeatable; default all)",
                          outputs_help="frf: output (repeatable; default all)")
    p.add_argument("--frequency", default="0.5:20:40", metavar="FMIN:FMAX:N",
                   help="frf: frequency grid in Hz (default 0.5:20:40)")
    add_format_argument(p, ("table", "json"), "table")
    add_speed_argument(p)
    p.set_defaults(func=cmd_sensitivity)

    p = sub.add_parser("reduce", help="reduce a model (lock, Guyan, modal, balanced) and "
                       "compare it with the full one")
    add_model_argument(p)
    p.add_argument("-o", "--output-file", dest="reduced_file", metavar="FILE.yaml|FILE.npz",
                   help="write the reduced model (the main result): lock → a railrig/1 model "
                   "file (.yaml); others → the reduced state space (.yaml or .npz); the "
                   "comparison with the full model goes to standard output")
    p.add_argument("--method", required=True, choices=("lock", "guyan", "modal", "balanced"),
                   help="lock: hold DOFs fixed; guyan: static condensation on --keep; modal: "
                   "modal truncation; balanced: balanced truncation (Hankel singular values)")
    p.add_argument("--keep", nargs="+", default=None, metavar="DOF",
                   help="guyan: master coordinates, e.g. carbody.z carbody.ry")
    p.add_argument("--lock-dof", nargs="+", default=[], metavar="DOF",
                   help="lock: DOFs to hold fixed, e.g. wheelset_1.x")
    p.add_argument("--lock-body", nargs="+", default=[], metavar="BODY",
                   help="lock: bodies to hold fixed")
    p.add_argument("--max-frequency", type=float, default=None, metavar="HZ",
                   help="modal: keep the modes up to this natural frequency")
    p.add_argument("--modes", nargs="+", type=int, default=None, metavar="K",
                   help="modal: keep these mode numbers")
    p.add_argument("--static-correction", action="store_true",
                   help="modal: add the dropped modes' static contribution")
    p.add_argument("--order", type=int, default=None, help="balanced: states to keep")
    p.add_argument("--tol", type=float, default=None,
                   help="balanced: keep Hankel singular values above TOL × the largest")
    p.add_argument("--band", nargs=2, type=float, default=(0.1, 50.0), metavar=("F_LO", "F_HI"),
                   help="frequency band of the FRF error, Hz (default 0.1 50)")
    p.add_argument("--input", dest="inputs", action="extend", nargs="+", metavar="NAME",
                   help="input to keep (repeatable; default all)")
    p.add_argument("--output", dest="outputs", action=_OutputOrOldFile, nargs="+",
                   metavar="NAME", help="output to keep (repeatable; default all)")
    add_deprecated_alias(p, "--inputs", "--input", dest="inputs", mode="extend",
                         metavar="NAME")
    add_deprecated_alias(p, "--outputs", "--output", dest="outputs", mode="extend",
                         metavar="NAME")
    p.add_argument("--plot", metavar="FILE", default=None,
                   help="also draw |H| full vs reduced (first output/input) and the FRF error "
                   "(.png/.svg/.pdf)")
    add_format_argument(p, ("table", "json"), "table")
    add_speed_argument(p)
    p.set_defaults(func=cmd_reduce, output_file=None)

    p = sub.add_parser("structure", help="controllability and observability: which modes the "
                       "inputs can excite and the outputs can see (Kalman decomposition)")
    add_model_argument(p)
    add_output_argument(p)
    add_channel_arguments(p, inputs_help="actuator to judge (repeatable; default all inputs)",
                          outputs_help="sensor to judge (repeatable; default all outputs)",
                          legacy=("--inputs", "--outputs"))
    p.add_argument("--in-phase", action="store_true",
                   help="drive all chosen inputs with one common signal")
    p.add_argument("--signal", action="append", default=None, metavar="IN=W,IN=W",
                   help="one combined drive signal: weights of the chosen inputs, e.g. "
                   "rig_z_1L=1,rig_z_1R=-1 (repeatable; unnamed inputs get 0)")
    p.add_argument("--rank-actuators", action="store_true",
                   help="also rank a unit force/moment on every DOF by how well it excites "
                   "the modes (--modes)")
    p.add_argument("--rank-sensors", action="store_true",
                   help="also rank a displacement sensor on every DOF by how well it sees "
                   "the modes (--modes)")
    p.add_argument("--modes", nargs="+", type=int, default=None, metavar="K",
                   help="modes of interest for the rankings (default all)")
    p.add_argument("--subsystems", action="store_true",
                   help="also list the decoupled / weakly coupled subsystems")
    p.add_argument("--tol", type=float, default=RANK_TOL,
                   help=f"relative rank tolerance (default {RANK_TOL:g})")
    add_format_argument(p, ("table", "json"), "table")
    add_speed_argument(p)
    p.set_defaults(func=cmd_structure)


class _OutputOrOldFile(argparse.Action):
    """``reduce --output NAME``: an output channel; ``--output FILE.yaml|FILE.npz`` is the old
    spelling of ``-o FILE`` (the reduced model), accepted with a deprecation note."""

    def __call__(self, parser, namespace, values, option_string=None):
        if len(values) == 1 and values[0].endswith((".yaml", ".yml", ".npz")):
            print(f"railrig: note: '--output {values[0]}' for the reduced model is "
                  "deprecated, use '-o FILE' (--output now names output channels)",
                  file=sys.stderr)
            namespace.reduced_file = values[0]
            return
        setattr(namespace, self.dest, [*(getattr(namespace, self.dest, None) or []), *values])


# --------------------------------------------------------------------------- sensitivity
def cmd_sensitivity(args) -> int:
    model = model_from_args(args)
    params = None
    if args.parameter:
        params = [p for group in args.parameter for p in group]
    if args.target == "real-eigenvalues":
        return _real_sensitivity(args, model, params)
    if args.target == "frf":
        return _frf_sensitivity(args, model, params)
    res = eigen_sensitivity(model, params, modes=args.mode, speed=args.speed)
    if args.format == "json":
        emit(args, to_json(res.to_dict()))
    else:
        head = (f"sensitivity of '{model.name}': {len(res.modes)} mode(s), "
                f"{len(res.parameters)} parameter(s); normalised (p/f) df/dp and (p/zeta) "
                "dzeta/dp\n")
        emit(args, head + "\n" + res.table(top=args.top))
    return 0


def _real_sensitivity(args, model, params) -> int:
    ds = real_eigenvalue_sensitivity(model, params, speed=args.speed)
    if args.format == "json":
        emit(args, to_json({
            "model": model.name, "parameters": list(ds["parameter"].values),
            "parameter_units": list(ds["units"].values), "values": ds["value"].values,
            "real_modes": [{"number": int(k), "label": str(ds["label"].values[i]),
                            "eigenvalue": float(ds["eigenvalue"].values[i]),
                            "time_constant_s": float(ds["time_constant"].values[i]),
                            "d_eigenvalue": ds["d_eigenvalue"].values[i],
                            "d_time_constant": ds["d_time_constant"].values[i]}
                           for i, k in enumerate(ds["real_mode"].values)],
            "units": {"eigenvalue": "1/s", "time_constant": "s",
                      "d_eigenvalue": "1/s per parameter unit",
                      "d_time_constant": "s per parameter unit"}}))
        return 0
    lines = [f"sensitivity of the real (over-damped) eigenvalues of '{model.name}': "
             f"{ds.sizes['real_mode']} eigenvalue(s), {ds.sizes['parameter']} parameter(s)", ""]
    norm = ds["normalised_time_constant"].values
    for i, k in enumerate(ds["real_mode"].values):
        lines.append(f"real mode {int(k)} ({ds['label'].values[i]}): lambda = "
                     f"{float(ds['eigenvalue'].values[i]):.6g} 1/s, tau = "
                     f"{float(ds['time_constant'].values[i]):.6g} s")
        lines.append(f"  {'parameter':44} {'value':>11}  {'dlambda/dp [1/s per unit]':>26}  "
                     f"{'(p/tau)dtau/dp':>14}")
        order = np.argsort(-np.nan_to_num(np.abs(norm[i]), nan=-1.0), kind="stable")
        for j in order[:args.top]:
            lines.append(f"  {ds['parameter'].values[j]:44} {ds['value'].values[j]:11.4g}  "
                         f"{ds['d_eigenvalue'].values[i, j]:26.4g}  {norm[i, j]:+14.4f}")
    emit(args, "\n".join(lines))
    return 0


def _frf_sensitivity(args, model, params) -> int:
    from .response_commands import parse_grid

    if not params or len(params) != 1:
        raise InputError("--of frf needs exactly one --parameter PATH")
    path = params[0]
    f = parse_grid(args.frequency)
    ds = frequency_response_derivative(model, path, f, inputs=args.inputs,
                                       outputs=args.outputs, speed=args.speed)
    system = state_space(model, speed=args.speed)
    out_u = dict(zip(system.outputs, system.output_units, strict=True))
    in_u = dict(zip(system.inputs, system.input_units, strict=True))
    p_unit = parameter_units(path) or "1"
    value = float(ds.attrs["value"])
    H, dH = ds["response"].values, ds["derivative"].values
    outs, ins = [str(v) for v in ds["output"].values], [str(v) for v in ds["input"].values]
    units = [[f"{out_u[o] or '1'}/{in_u[i] or '1'}" for i in ins] for o in outs]
    with np.errstate(divide="ignore", invalid="ignore"):
        # (p/|H|) d|H|/dp with d|H|/dp = Re(conj(H) dH/dp) / |H|
        norm = value * np.real(np.conj(H) * dH) / np.abs(H) ** 2
    if args.format == "json":
        emit(args, to_json({"model": model.name, "parameter": path, "value": value,
                            "parameter_unit": p_unit, "frequency_hz": f,
                            "frequency_unit": "Hz", "outputs": outs, "inputs": ins,
                            "output_units": [out_u[o] or "1" for o in outs],
                            "input_units": [in_u[i] or "1" for i in ins],
                            "units": units,
                            "derivative_units": [[f"{u}/({p_unit})" for u in row]
                                                 for row in units],
                            "real": H.real, "imag": H.imag, "derivative_real": dH.real,
                            "derivative_imag": dH.imag, "normalised_magnitude": norm}))
        return 0
    lines = [f"dH/dp of '{model.name}' for {path} = {value:.6g} {p_unit}", ""]
    for a, o in enumerate(outs):
        for b, i in enumerate(ins):
            lines.append(f"{o} / {i}")
            lines.append(f"{'f [Hz]':>10} {'|H| [' + units[a][b] + ']':>18} "
                         f"{'|dH/dp| [' + units[a][b] + '/(' + p_unit + ')]':>28} "
                         f"{'(p/|H|)d|H|/dp':>15}")
            for k, fk in enumerate(f):
                lines.append(f"{fk:10.4g} {abs(H[a, b, k]):18.6g} {abs(dH[a, b, k]):28.6g} "
                             f"{norm[a, b, k]:+15.4f}")
            lines.append("")
    emit(args, "\n".join(lines))
    return 0


# --------------------------------------------------------------------------- reduce
def cmd_reduce(args) -> int:
    model = model_from_args(args)
    target = args.reduced_file
    if target and not target.endswith((".yaml", ".yml", ".npz")):
        raise InputError(f"-o '{target}': expected a .yaml or .npz file name for the reduced "
                         "model")
    if args.method == "lock":
        if not (args.lock_dof or args.lock_body):
            raise InputError("--method lock needs --lock-dof and/or --lock-body")
        from ..analysis.reduction import ReducedModel

        new = lock(model, args.lock_dof, args.lock_body)
        full = state_space(model, speed=args.speed).select(args.inputs, args.outputs)
        red_sys = state_space(new, speed=args.speed).select(args.inputs, args.outputs)
        red = ReducedModel("lock", red_sys, full, model=new,
                           info={"locked_dofs": args.lock_dof, "locked_bodies": args.lock_body})
    elif args.method == "guyan":
        if not args.keep:
            raise InputError("--method guyan needs --keep with the master coordinates")
        red = guyan(model, args.keep, speed=args.speed)
        red = _select(red, args)
    else:
        system = state_space(model, speed=args.speed).select(args.inputs, args.outputs)
        if args.method == "modal":
            red = modal_truncation(system, max_frequency=args.max_frequency, keep=args.modes,
                                   static_correction=args.static_correction)
        else:
            red = balanced_truncation(system, order=args.order, tol=args.tol)
    cmp_ = compare(red, band=tuple(args.band))
    if args.plot:
        cmp_.plot(args.plot)
    if target:
        if target.endswith(".npz"):
            atomic_write_bytes(target, red.to_npz_bytes())
        elif red.model is not None:
            save_model(red.model, target)
        else:
            import yaml

            from ..io.jsonable import to_plain

            atomic_write_text(target, yaml.safe_dump(to_plain(red.to_dict(), finite=True),
                                                     sort_keys=False))
    if args.format == "json":
        out = cmp_.to_dict()
        out["written"] = target
        out["reduced_system"] = {**red.system.to_dict(),
                                 "input_units": list(red.system.input_units),
                                 "output_units": list(red.system.output_units)}
        if red.hankel_singular_values is not None:
            out["hankel_singular_values"] = red.hankel_singular_values.tolist()
        emit(args, to_json(out))
    else:
        text = cmp_.table()
        if red.hankel_singular_values is not None:
            hsv = red.hankel_singular_values
            text += ("\n\nHankel singular values (stable part): "
                     + ", ".join(f"{v:.3g}" for v in hsv[:12]) + (" ..." if hsv.size > 12
                                                                  else ""))
        if target:
            text += f"\n\nreduced model written to {target}"
        emit(args, text)
    return 0


def _select(red, args):
    import dataclasses

    if args.inputs is None and args.outputs is None:
        return red
    return dataclasses.replace(red, system=red.system.select(args.inputs, args.outputs),
                               full=red.full.select(args.inputs, args.outputs))


# --------------------------------------------------------------------------- structure
def _signals(args, inputs: list[str]) -> np.ndarray | str | None:
    if args.in_phase and args.signal:
        raise InputError("give --in-phase or --signal, not both")
    if args.in_phase:
        return "in-phase"
    if not args.signal:
        return None
    G = np.zeros((len(inputs), len(args.signal)))
    for j, text in enumerate(args.signal):
        for item in text.split(","):
            if "=" not in item:
                raise InputError(f"--signal '{text}': expected INPUT=WEIGHT,INPUT=WEIGHT")
            name, w = item.split("=", 1)
            name = name.strip()
            if name not in inputs:
                raise InputError(f"--signal '{text}': '{name}' is not one of the chosen "
                                 f"inputs; expected one of {', '.join(inputs)}")
            try:
                G[inputs.index(name), j] = float(w)
            except ValueError as err:
                raise InputError(f"--signal '{text}': weight '{w}' is not a number") from err
    return G


def cmd_structure(args) -> int:
    model = model_from_args(args)
    system = state_space(model, speed=args.speed)
    chosen = list(args.inputs) if args.inputs else list(system.inputs)
    combo = _signals(args, chosen)
    names = None
    if combo is not None and not isinstance(combo, str):
        names = [f"signal_{j + 1}({s})" for j, s in enumerate(args.signal)]
    res = structure_analysis(system, inputs=args.inputs, outputs=args.outputs,
                             input_combination=combo, signal_names=names, tol=args.tol)
    extra_text = []
    out = res.to_dict()
    if args.rank_actuators:
        rk = rank_actuators(system, args.modes, "dofs")
        out["actuator_ranking"] = rk.to_dict()
        extra_text.append(rk.table())
    if args.rank_sensors:
        rk = rank_sensors(system, args.modes, "dofs")
        out["sensor_ranking"] = rk.to_dict()
        extra_text.append(rk.table())
    if args.subsystems:
        sub = subsystems(model, speed=args.speed)
        out["subsystems"] = sub.to_dict()
        extra_text.append(sub.table())
    if args.format == "json":
        emit(args, to_json(out))
    else:
        emit(args, "\n\n".join([res.table(), *extra_text]))
    return 0
