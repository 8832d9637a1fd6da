"""``railrig sweep``, ``dataset``, ``train``, ``evaluate``, ``fault-run``, ``diagnose``."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..analysis.numerics import one_thread
from ..errors import InputError
from .common import (
    add_deprecated_alias,
    add_format_argument,
    add_model_argument,
    add_output_argument,
    add_result_file_argument,
    emit,
    model_from_args,
    speed_value,
    to_csv,
)
from .data_commands import add_channels_arguments, read_measured, uses_measured_file

PRESETS = {
    "secondary-dampers": (r"^secondary", ("c",), (2,)),
    "vertical-dampers": (r"^(secondary|primary)", ("c",), (2,)),
    "vertical-suspension": (r"^(secondary|primary)", ("k", "c"), (2,)),
}


def register(sub) -> None:
    p = sub.add_parser("sweep", help="run a modal sweep over a parameter grid or samples "
                       "(Dask; resumable Parquet store)")
    add_model_argument(p)
    add_output_argument(p)
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--grid", action="append", metavar="PATH=V1,V2,...",
                   help="grid axis (repeatable): every combination is a case")
    g.add_argument("--lhs", action="append", metavar="PATH=LOW:HIGH",
                   help="Latin-hypercube range (repeatable), with --samples")
    g.add_argument("--mc", action="append", metavar="PATH=LOW:HIGH",
                   help="Monte Carlo range (repeatable), with --samples")
    p.add_argument("--samples", type=int, default=100, help="number of random cases")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the random samples (same seed, same cases; default 0)")
    p.add_argument("--factor", action="store_true",
                   help="the values are factors on the model's values, not values")
    p.add_argument("--modes", type=int, default=8, help="modes reported per case")
    p.add_argument("--store", metavar="DIR", help="Parquet store (resumes if it exists)")
    _add_scheduler(p)
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("dataset", help="generate a labelled fault dataset with a data card")
    add_model_argument(p)
    p.add_argument("--candidates", nargs="+", metavar="PATH",
                   help="fault paths, e.g. elements.secondary_1L.c[2] (or use --preset)")
    p.add_argument("--preset", choices=sorted(PRESETS), default=None,
                   help="a candidate set: " + ", ".join(sorted(PRESETS)))
    p.add_argument("--conditions", type=int, default=20, help="operating conditions (groups)")
    p.add_argument("--severities", default="0.3:0.7", metavar="S1,S2,...|LOW:HIGH",
                   help="lost fractions of the single faults: comma-separated discrete values "
                   "(each candidate once at each value exactly, e.g. 0.5,0.7), or a range "
                   "LOW:HIGH (each candidate --draws times, severity drawn uniformly in the "
                   "range; default 0.3:0.7)")
    p.add_argument("--draws", type=int, default=2, metavar="N",
                   help="cases per candidate and condition with a --severities range "
                   "(default 2)")
    p.add_argument("--healthy", type=int, default=2, help="healthy cases per condition")
    p.add_argument("--pair", action="append", default=[], metavar="PATH+PATH",
                   help="a double fault to add under every condition (repeatable), e.g. "
                   "'elements.secondary_1L.c[2]+elements.secondary_2R.c[2]'")
    p.add_argument("--payload", default="0:8000", metavar="LOW:HIGH", help="kg")
    p.add_argument("--speed", default="20:50", metavar="LOW:HIGH", help="m/s")
    p.add_argument("--noise", default="0.01:0.05", metavar="LOW:HIGH", help="noise/rms ratio")
    _add_scatter(p, ranges=True)
    p.add_argument("--duration", type=float, default=600.0, help="stand test length, s")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the operating conditions, scatter and noise (default 0)")
    p.add_argument("--features", choices=("exact", "recorded"), default="exact",
                   help="'recorded': features of a full simulated stand test per case (the "
                   "processing of diagnosis time; slower); 'exact': expected features plus "
                   "a modelled test error (default)")
    _add_drive(p)
    p.add_argument("--exclude-channel", action="append", default=[], metavar="NAME|REGEX",
                   help="leave a channel out of the features (repeatable), e.g. 'axlebox'")
    p.add_argument("--check-channels", type=int, default=0, metavar="N",
                   help="first compare recorded and exact features of N simulated healthy "
                   "tests per channel and print the verdict (quantitative reliability check); "
                   "with --drive random it also measures the error floor that the exact "
                   "route adds to the coherence model")
    p.add_argument("--keep-unreliable", action="store_true",
                   help="with --check-channels: keep the channels the check finds unreliable "
                   "(by default they are left out of the features)")
    add_result_file_argument(p, "out", "dataset file (.nc/.parquet)", legacy="--out",
                             required=True)
    p.add_argument("--store", metavar="DIR", help="sweep store (makes generation resumable)")
    _add_scheduler(p, default="serial")
    p.set_defaults(func=cmd_dataset)

    p = sub.add_parser("train", help="train a diagnoser on a dataset and score it on held-out "
                       "operating conditions")
    p.add_argument("dataset", metavar="DATASET", help="file written by 'railrig dataset'")
    p.add_argument("--diagnoser", choices=("neural", "fuzzy", "both"), default="both",
                   help="which diagnoser to train (default both)")
    p.add_argument("--model", help="model of the dataset (for fuzzy rules; default: the model "
                   "stored in the data card, --set changes included)")
    p.add_argument("--set", dest="set_params", action="append", default=[],
                   metavar="PATH=VALUE", help="change a parameter of that model first "
                   "(repeatable)")
    p.add_argument("--seed", type=int, default=0, help="split and network seed")
    p.add_argument("--split", default="0.6,0.2,0.2", help="train,validation,test fractions")
    p.add_argument("--repeats", type=int, default=5, metavar="N",
                   help="also train and test on N splits (seeds SEED..SEED+N-1) and print the "
                   "mean ± std of the test scores, each split trained uncalibrated as with "
                   "--folds 0 (default 5; 0 or 1: only the one split)")
    add_result_file_argument(p, "save", "save the diagnoser (neural: .pkl, fuzzy: .json; with "
                             "'both', FILE gets .neural.pkl / .fuzzy.json)", legacy="--save")
    _add_neural_output_argument(p)
    _add_fuzzy_options(p)
    p.add_argument("--folds", type=int, default=None, metavar="K",
                   help="calibrate the diagnosers as 'railrig evaluate' does: the temperature "
                   "of the confidences (and the fuzzy healthy offset) and the 'unknown' "
                   "threshold fitted on out-of-fold predictions, K folds by operating "
                   "condition of the training part (default: 5, or as many as the training "
                   "part has conditions when fewer; 0: uncalibrated, the confidences are "
                   "then not probabilities); with --split 1,0,0 and the same --seed and "
                   "--folds the saved fuzzy diagnoser is the one 'evaluate' scores")
    p.add_argument("--rules", action="store_true", help="print the fuzzy rule base")
    p.add_argument("--confusion", action="store_true", help="print confusion matrices")
    p.add_argument("--plot", metavar="FILE", help="confusion matrices on the test set "
                   "(.png/.svg/.pdf)")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser(
        "evaluate", help="train, calibrate and score the diagnosers on held-out datasets "
        "(top-1/top-3, severity error, double faults, calibration, confusion)",
        description="Train both diagnosers on DATASET and calibrate them by cross-fitting: "
        "K folds by operating condition, each fold predicted by diagnosers trained on the "
        "others; the temperature of the confidences and the threshold of the 'unknown' "
        "distance test are fitted on those out-of-fold predictions and kept by the "
        "diagnosers trained on all of DATASET. Score them on each held-out dataset (made "
        "with other seeds, scatter and severities) and on sets of faults outside the "
        "candidate set (--novel). "
        "Example: railrig evaluate train.nc --test dampers.nc --test springs.nc "
        "--novel lateral.nc -o evaluation.json --plot reliability.png (then: railrig report "
        "MODEL --evaluation evaluation.json)")
    p.add_argument("dataset", metavar="DATASET", help="training dataset ('railrig dataset')")
    p.add_argument("--test", action="append", required=True, metavar="FILE",
                   help="held-out dataset (repeatable); named by its file name")
    p.add_argument("--diagnoser", choices=("neural", "fuzzy", "both"), default="both",
                   help="which diagnosers (default both)")
    p.add_argument("--model", help="model of the datasets (default: the one stored in the "
                   "training set's data card)")
    p.add_argument("--set", dest="set_params", action="append", default=[],
                   metavar="PATH=VALUE", help="change a parameter of that model first")
    p.add_argument("--novel", action="append", default=[], metavar="FILE",
                   help="held-out dataset of faults outside the candidate set (repeatable; "
                   "same features): its share of answers called unknown is reported")
    p.add_argument("--seed", type=int, default=0, help="fold and network seed")
    p.add_argument("--folds", type=int, default=5, metavar="K",
                   help="folds by operating condition for the cross-fitted calibration "
                   "(default 5)")
    p.add_argument("--false-alarm", type=float, default=0.05, metavar="RATE",
                   help="stated share of in-set cases of new conditions that the distance "
                   "test calls unknown (its threshold is that quantile of the out-of-fold "
                   "distances; default 0.05)")
    p.add_argument("--members", type=int, default=5,
                   help="networks in the neural ensemble (default 5)")
    _add_neural_output_argument(p)
    _add_fuzzy_options(p)
    p.add_argument("--unknown-below", type=float, default=0.0, metavar="CONFIDENCE",
                   help="an answer whose best confidence is below this also counts as "
                   "unknown (default 0: only the distance test)")
    p.add_argument("--confusion", action="store_true", help="print the confusion matrices")
    p.add_argument("--format", choices=("table", "json"), default=None,
                   help="printed result (json: every score, reliability table and confusion "
                   "matrix, what 'railrig report --evaluation FILE' shows; default json when "
                   "-o FILE ends in .json, else table)")
    p.add_argument("--plot", metavar="FILE", help="reliability diagrams (.png/.svg/.pdf)")
    p.add_argument("--save", metavar="DIR", help="save the calibrated diagnosers in DIR as "
                   "neural.pkl and fuzzy.json (DIR is created)")
    add_output_argument(p)
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("fault-run", help="simulate a stand test (track replay, or the "
                       "diagnostic random test) of a faulted vehicle and save the recording",
                       description="Simulate a stand test of a faulted vehicle and save the "
                       "recording (with --drive random the drives are recorded too). Example: "
                       "railrig fault-run coach-on-stand --fault "
                       "'elements.primary_1L.c[2]=0.5' --drive random --duration 120 -o run.nc")
    add_model_argument(p)
    _add_drive(p, default=None)
    p.add_argument("--fault", action="append", default=[], metavar="PATH=FACTOR",
                   help="degrade a parameter (repeatable), e.g. elements.secondary_1L.c[2]=0.3")
    p.add_argument("--diagnoser", metavar="FILE",
                   help="take the feature set (channels, rate) from this diagnoser")
    p.add_argument("--payload", type=float, default=0.0, help="kg")
    p.add_argument("--speed", type=speed_value, default=30.0, metavar="V",
                   help="running speed imitated by the drive, m/s (default 30)")
    p.add_argument("--noise", type=float, default=0.02, help="noise/rms ratio")
    _add_scatter(p, ranges=False)
    p.add_argument("--duration", type=float, default=300.0, help="s")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the drive and the noise (default 0)")
    add_result_file_argument(p, "save", "recording (.nc or .csv)", legacy="--save",
                             required=True)
    p.set_defaults(func=cmd_fault_run)

    p = sub.add_parser("diagnose", help="ranked suspects of a recording, with confidence")
    p.add_argument("recording", metavar="RECORDING", help="recording (.nc or .csv)")
    p.add_argument("--diagnoser", required=True, metavar="FILE",
                   help="diagnoser saved by railrig train (.neural.pkl or .fuzzy.json)")
    p.add_argument("--payload", type=float, default=None,
                   help="kg (default: the recording's payload_kg attribute)")
    p.add_argument("--speed", type=speed_value, default=None, metavar="V",
                   help="m/s (default: the recording's speed_m_s attribute)")
    p.add_argument("--nperseg", type=int, default=None, help="Welch segment, samples")
    p.add_argument("--top", type=int, default=5, help="suspects listed (default 5)")
    add_format_argument(p, ("table", "json"), "table")
    add_deprecated_alias(p, "--json", "--format json", dest="format", mode="const",
                         const="json")
    add_output_argument(p)
    add_channels_arguments(p)
    p.set_defaults(func=cmd_diagnose)


def _add_drive(p, default: str | None = "track") -> None:
    p.add_argument("--drive", choices=("track", "random"), default=default,
                   help="the stand test: 'track' replays the track (band-energy and "
                   "transmissibility features), 'random' drives every actuator with its own "
                   "uncorrelated band-limited noise and records the drives (FRF features, the "
                   "recommended diagnostic test)" + (
                       "; default track" if default else
                       "; default: the diagnoser's, else track"))


def _add_scheduler(p, default=None) -> None:
    p.add_argument("--scheduler", default=default, metavar="ADDRESS",
                   help="'serial', or tcp://HOST:PORT of a Dask cluster (default: "
                   + ("serial" if default == "serial" else "an in-process local cluster") + ")")
    p.add_argument("--workers", type=int, default=2, help="local cluster worker processes")
    p.add_argument("--chunk-size", type=int, default=16, help="cases per Dask task")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _add_scatter(p, ranges: bool) -> None:
    """The variability options shared by ``dataset`` (drift as a range) and ``fault-run``."""
    p.add_argument("--tolerance", type=float, default=0.03 if ranges else 0.0,
                   help="relative scatter (1 sigma) of every suspension parameter, drawn from "
                   "the seed (default " + ("0.03" if ranges else "0") + ")")
    p.add_argument("--damper-tolerance", type=float, default=None, metavar="SIGMA",
                   help="tolerance class of the dampers, if not that of --tolerance")
    if ranges:
        p.add_argument("--damper-drift", default="0:0", metavar="LOW:HIGH",
                       help="common relative change of every damper (oil temperature), drawn "
                       "per condition, e.g. -0.1:0.1 (default none)")
    else:
        p.add_argument("--damper-drift", type=float, default=0.0, metavar="RATIO",
                       help="common relative change of every damper (oil temperature), e.g. "
                       "0.1 = 10 %% more damping")
    p.add_argument("--gain-error", type=float, default=0.0, metavar="SIGMA",
                   help="relative scatter (1 sigma) of each sensor's gain (calibration)")


def parse_severities(text: str, draws: int) -> tuple[list[float], bool]:
    """``--severities``: discrete values ``a,b`` or a range ``LOW:HIGH``; returns the values
    and whether they are a range."""
    try:
        if ":" in text:
            lo, hi = _range(text, "--severities")
            if draws < 1:
                raise InputError(f"--draws must be >= 1, got {draws}")
            return [lo + (hi - lo) * k / max(draws - 1, 1) for k in range(draws)], True
        return [float(v) for v in text.split(",")], False
    except ValueError as err:
        raise InputError(f"--severities '{text}': expected S1,S2,... or LOW:HIGH") from err


def _range(text: str, what: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(":"))
    except ValueError as err:
        raise InputError(f"{what} '{text}': expected LOW:HIGH") from err
    return lo, hi


def _axes(items, what: str, sep: str) -> dict:
    out = {}
    for item in items:
        if "=" not in item:
            raise InputError(f"{what} '{item}': expected PATH=...")
        path, rest = item.split("=", 1)
        if sep == ",":
            try:
                out[path.strip()] = [float(v) for v in rest.split(",")]
            except ValueError as err:
                raise InputError(f"{what} '{item}': values must be numbers") from err
        else:
            out[path.strip()] = _range(rest, what)
    return out


def cmd_sweep(args) -> int:
    from ..diagnosis import sweep

    model = model_from_args(args)
    if args.grid:
        cases = sweep.grid(_axes(args.grid, "--grid", ","))
    elif args.lhs:
        cases = sweep.latin_hypercube(_axes(args.lhs, "--lhs", ":"), args.samples, seed=args.seed)
    else:
        cases = sweep.monte_carlo(_axes(args.mc, "--mc", ":"), args.samples, seed=args.seed)
    for path in cases[0]:
        model.get_parameter(path)  # a wrong path is bad input (exit 2), not 100 failed cases
    res = sweep.run_sweep(model, cases, sweep.modal_summary(args.modes),
                          mode="factor" if args.factor else "value", store=args.store,
                          chunk_size=args.chunk_size, scheduler=args.scheduler,
                          n_workers=args.workers, progress=not args.no_progress)
    print(f"sweep of '{model.name}': {res.n_cases} cases, {res.n_failed} failed; chunks "
          f"computed {len(res.chunks_computed)}, reused {len(res.chunks_reused)}; "
          f"{res.elapsed_s:.1f} s" + (f"; store {res.store}" if res.store else ""),
          file=sys.stderr)
    rows = []
    table = res.table
    freq = res.column("frequency_hz") if "frequency_hz" in table else None
    zeta = res.column("damping_ratio") if "damping_ratio" in table else None
    params = [c for c in table.columns if c.startswith("param:")]
    for i in range(len(table)):
        row = {"case": int(table["case"][i])}
        row.update({c[6:]: float(table[c][i]) for c in params})
        row["status"] = table["status"][i]
        for k in range(args.modes):
            row[f"f{k + 1}_hz"] = float(freq[i, k]) if freq is not None else float("nan")
            row[f"zeta{k + 1}"] = float(zeta[i, k]) if zeta is not None else float("nan")
        row["error"] = table["error"][i]
        rows.append(row)
    emit(args, to_csv(rows))
    return 0


def cmd_dataset(args) -> int:
    from ..diagnosis import build_dataset, save_dataset
    from ..diagnosis.faults import suspension_paths

    model = model_from_args(args)
    if args.preset and args.candidates:
        raise InputError("give --candidates or --preset, not both")
    if args.preset:
        include, fields, comps = PRESETS[args.preset]
        candidates = suspension_paths(model, fields, include=include, components=comps)
    elif args.candidates:
        candidates = list(args.candidates)
    else:
        raise InputError("give --candidates PATH ... or --preset NAME")
    severities, is_range = parse_severities(args.severities, args.draws)
    pairs = []
    for item in args.pair:
        parts = item.split("+")
        if len(parts) != 2 or not all(parts):
            raise InputError(f"--pair '{item}': expected PATH+PATH")
        for path in parts:
            if not path.startswith("inputs."):
                model.get_parameter(path)
        pairs.append((parts[0], parts[1]))
    from ..diagnosis.features import default_feature_set, select_channels

    fs = default_feature_set(model, test=args.drive)
    excluded = list(args.exclude_channel)
    if excluded:
        fs = select_channels(fs, exclude=excluded)
    with one_thread(blas_only=False):
        if args.check_channels:
            from ..diagnosis.dataset import channel_check, channel_check_table

            check = channel_check(model, fs, n_runs=args.check_channels,
                                  duration_s=args.duration, seed=args.seed,
                                  payload_kg=_range(args.payload, "--payload"),
                                  speed_m_s=_range(args.speed, "--speed"),
                                  noise=_range(args.noise, "--noise"))
            print(channel_check_table(check))
            bad = [str(c) for c, ok in zip(check["channel"].values, check["reliable"].values,
                                           strict=True) if not ok]
            if "error_floor" in check:
                import dataclasses

                fs = dataclasses.replace(fs, error_floor=tuple(
                    float(v) for v in check["error_floor"].values))
            if bad and not args.keep_unreliable:
                fs = select_channels(fs, exclude=bad)
                excluded += bad
                print("left out (unreliable; --keep-unreliable keeps them): " + ", ".join(bad))
            elif bad:
                print("kept although unreliable (--keep-unreliable): " + ", ".join(bad))
        ds = build_dataset(model, candidates=candidates, n_conditions=args.conditions,
                           severities=severities, per_severity=is_range, healthy=args.healthy,
                           pairs=pairs, feature_set=fs, features=args.features,
                           damper_tolerance=args.damper_tolerance,
                           damper_drift=_range(args.damper_drift, "--damper-drift"),
                           gain_error=args.gain_error,
                           payload_kg=_range(args.payload, "--payload"),
                           speed_m_s=_range(args.speed, "--speed"),
                           noise=_range(args.noise, "--noise"), tolerance=args.tolerance,
                           duration_s=args.duration, seed=args.seed, scheduler=args.scheduler,
                           store=args.store, chunk_size=args.chunk_size,
                           progress=not args.no_progress)
    if excluded:
        card = json.loads(ds.attrs["data_card"])
        card["excluded_channels"] = excluded
        ds.attrs["data_card"] = json.dumps(card)
    files = save_dataset(ds, args.out)
    print(Path(files[1]).read_text(encoding="utf-8"))
    print("wrote " + ", ".join(str(f) for f in files))
    return 0


def _add_neural_output_argument(p) -> None:
    p.add_argument("--neural-output", choices=("classes", "elements"), default="classes",
                   help="neural outputs: 'classes' (a softmax over the training labels; "
                   "default) or 'elements' (one 'is this element faulty' output per "
                   "candidate, which names pairs not trained on; train with some --pair "
                   "double faults)")
    p.add_argument("--superpose-pairs", action="store_true",
                   help="with --neural-output elements: also train on double faults made by "
                   "superposing the single faults of each operating condition (x_a + x_b - "
                   "healthy mean; 'evaluate' never makes the pairs of its held-out sets)")


def _add_fuzzy_options(p) -> None:
    """The fuzzy diagnoser's options, the same for ``train`` and ``evaluate``."""
    p.add_argument("--fuzzy-inference", choices=("pattern", "rules"), default="pattern",
                   help="fuzzy inference: 'pattern' (every smooth feature against each fault's "
                   "curve from the model; default, the one 'railrig evaluate' scores) or "
                   "'rules' (a few terms per rule)")
    p.add_argument("--fuzzy-metric", choices=("auto", "diagonal", "whitened", "shrunk"),
                   default="auto",
                   help="distance of the pattern inference: 'diagonal' (in units of each "
                   "feature's healthy scatter), 'whitened' (Mahalanobis, by the Ledoit-Wolf "
                   "covariance of the healthy scatter), 'shrunk' (Mahalanobis, by the healthy "
                   "correlation shrunk towards the identity by --fuzzy-shrinkage) or 'auto' "
                   "(default: diagonal or whitened, the one with the smaller out-of-fold "
                   "log-loss of the cross-fitting, calibrated; without folds a quicker "
                   "cross-validation inside the fit; chosen once and kept for every fold)")
    p.add_argument("--fuzzy-shrinkage", type=float, default=0.5, metavar="LAMBDA",
                   help="shrinkage intensity in (0, 1] of --fuzzy-metric shrunk (1: the "
                   "diagonal distance; default 0.5)")


def _check_superpose(args) -> None:
    if args.superpose_pairs and args.neural_output != "elements":
        raise InputError("--superpose-pairs needs --neural-output elements (a softmax over "
                         "classes cannot name pairs it was not trained on)")


def cmd_train(args) -> int:
    from ..diagnosis import FuzzyDiagnoser, NeuralDiagnoser, compare, load_dataset
    from ..diagnosis.dataset import split_by_condition
    from ..diagnosis.fuzzy import fuzzy_trainer
    from ..diagnosis.protocol import cross_fit, distinguishability, distinguishability_line

    ds = load_dataset(args.dataset)
    try:
        fractions = tuple(float(v) for v in args.split.split(","))
    except ValueError as err:
        raise InputError(f"--split '{args.split}': expected three numbers") from err
    parts = split_by_condition(ds, fractions, seed=args.seed)
    kinds = ("neural", "fuzzy") if args.diagnoser == "both" else (args.diagnoser,)
    if args.repeats < 0:
        raise InputError(f"--repeats must be >= 0, got {args.repeats}")
    trainers = {}
    if "neural" in kinds:
        _check_superpose(args)
        trainers["neural"] = lambda train: NeuralDiagnoser(
            seed=args.seed, output=args.neural_output,
            superpose=args.superpose_pairs).fit(train)
    if "fuzzy" in kinds:
        model = _training_model(args, ds)
        trainers["fuzzy"] = lambda train: FuzzyDiagnoser(
            inference=args.fuzzy_inference, metric=args.fuzzy_metric,
            shrinkage=args.fuzzy_shrinkage).fit(train, model)
    folds = _training_folds(args.folds, parts["train"])

    def build(n_folds: int) -> dict:
        out = {}
        for kind, trainer in trainers.items():
            if kind == "fuzzy":  # the trainer evaluate cross-fits (metric chosen once)
                trainer = fuzzy_trainer(parts["train"], model, args.fuzzy_inference,
                                        args.fuzzy_metric, args.fuzzy_shrinkage,
                                        n_folds=n_folds, seed=args.seed)
            if n_folds:
                out[kind], _ = cross_fit(trainer, parts["train"], n_folds=n_folds,
                                         seed=args.seed)
            else:
                out[kind] = trainer(parts["train"])
        return out

    with one_thread(blas_only=False):
        why = ""
        try:
            trained = build(folds)
        except InputError as err:
            if args.folds is not None or not folds:
                raise
            # the default calibration needs each fold's training part to be trainable; a
            # small set is still trained, uncalibrated, and the reason is printed
            why, folds = str(err), 0
            trained = build(0)
        n = {k: int(v.sizes["case"]) for k, v in parts.items()}
        print(f"split by operating condition: train {n['train']}, validation "
              f"{n['validation']}, test {n['test']} cases")
        print(_calibration_line(folds, trained, why))
        if "fuzzy" in trained and trained["fuzzy"].inference == "pattern":
            # what the model says the features can tell apart (as 'evaluate' prints it)
            print(distinguishability_line(distinguishability(trained["fuzzy"])["groups"]))
        for part in ("validation", "test"):
            if n[part] == 0:
                continue
            print(f"{part}:")
            evs = compare(trained, parts[part])
            if part == "test" and args.plot:
                from ..diagnosis import plot_confusion

                plot_confusion(evs, args.plot)
            for ev in evs:
                print("  " + ev.summary())
                if args.confusion and part == "test":
                    print("  confusion (rows true, columns predicted):")
                    print("\n".join("    " + line for line in ev.confusion_table().splitlines()))
        if args.repeats > 1 and n["test"]:
            from ..diagnosis import compare_over_splits

            seeds = range(args.seed, args.seed + args.repeats)
            # each split is trained as with --folds 0: a cross-fitted calibration per split
            # would cost (K + 1) trainings each; the location scores below change only where
            # the healthy offset of the calibration would move a case
            print(f"test, over {args.repeats} splits by operating condition (seeds "
                  f"{args.seed}..{args.seed + args.repeats - 1}; mean ± std; trained "
                  "uncalibrated, as with --folds 0):")
            for spread in compare_over_splits(ds, trainers, seeds, fractions):
                print("  " + spread.summary())
    if args.plot:
        print(f"wrote {args.plot}")
    if args.rules and "fuzzy" in trained:
        print(trained["fuzzy"].rules_text())
    if args.save:
        for kind, diag in trained.items():
            path = args.save
            if len(trained) > 1:
                path = f"{args.save}.{kind}." + ("pkl" if kind == "neural" else "json")
            diag.save(path)
            print(f"saved {kind} diagnoser to {path}")
    return 0


def cmd_evaluate(args) -> int:
    from ..diagnosis import NeuralDiagnoser, load_dataset
    from ..diagnosis.fuzzy import fuzzy_trainer
    from ..diagnosis.protocol import plot_reliability, run_protocol

    train = load_dataset(args.dataset)
    features = [str(v) for v in train["feature"].values]

    def sets_like_training(paths, what: str) -> dict:
        """The datasets of ``paths`` by file stem, each with the training set's features."""
        out = {}
        for path in paths:
            ds = load_dataset(path)
            if [str(v) for v in ds["feature"].values] != features:
                raise InputError(f"{what} '{path}' has other features than '{args.dataset}'"
                                 " (same model, channels and feature options needed)")
            out[Path(path).stem] = ds
        return out

    tests = sets_like_training(args.test, "held-out set")
    novel = sets_like_training(args.novel, "novel set")
    if not 0 < args.false_alarm < 1:
        raise InputError(f"--false-alarm must be in (0, 1), got {args.false_alarm}")
    if args.folds < 2:
        raise InputError(f"--folds must be at least 2, got {args.folds}")
    model = _training_model(args, train)
    trainers = {}
    if args.diagnoser in ("neural", "both"):
        _check_superpose(args)
        # the pairs of the held-out sets stay unseen: never made by superposition
        unseen = sorted({str(v) for ds in (*tests.values(), *novel.values())
                         for v in ds["label"].values if "+" in str(v)})
        trainers["neural"] = lambda t: NeuralDiagnoser(
            seed=args.seed, n_members=args.members, output=args.neural_output,
            superpose=args.superpose_pairs, exclude_pairs=unseen).fit(t)
    if args.diagnoser in ("fuzzy", "both"):
        trainers["fuzzy"] = fuzzy_trainer(train, model, args.fuzzy_inference,
                                          args.fuzzy_metric, args.fuzzy_shrinkage,
                                          n_folds=args.folds, seed=args.seed)
    with one_thread(blas_only=False):
        result = run_protocol(train, tests, model, trainers=trainers,
                              n_folds=args.folds, seed=args.seed,
                              unknown_below=args.unknown_below,
                              false_alarm=args.false_alarm, novel=novel)
    fmt = args.format or ("json" if str(args.output_file or "").lower().endswith(".json")
                          else "table")
    if fmt == "json":
        from ..io.jsonable import to_json

        emit(args, to_json(result.to_dict()))
    else:
        emit(args, result.table(confusion=args.confusion))
    if args.plot:
        plot_reliability(result.scores, args.plot)
        print(f"wrote {args.plot}", file=sys.stderr)
    if args.save:
        Path(args.save).mkdir(parents=True, exist_ok=True)
        for kind, diag in result.diagnosers.items():
            path = str(Path(args.save) / (f"{kind}." + ("pkl" if kind == "neural" else "json")))
            diag.save(path)
            print(f"saved {kind} diagnoser to {path}", file=sys.stderr)
    return 0


#: Folds of the cross-fitted calibration of ``railrig train`` by default (as ``evaluate``)
TRAIN_FOLDS = 5


def _training_folds(requested: int | None, train) -> int:
    """The folds of ``train``'s cross-fitted calibration: ``requested`` (0: none), or by
    default :data:`TRAIN_FOLDS`, fewer when the training part has fewer operating conditions
    (0 below two: nothing to hold out)."""
    conditions = len(set(train["group"].values.tolist())) if train.sizes["case"] else 0
    if requested is None:
        return min(TRAIN_FOLDS, conditions) if conditions >= 2 else 0
    if requested < 0 or requested == 1:
        raise InputError(f"--folds must be 0 (uncalibrated) or at least 2, got {requested}")
    if requested > conditions:
        raise InputError(f"--folds {requested}: the training part has {conditions} operating "
                         f"condition(s); give at most {conditions} folds (or 0: uncalibrated)")
    return requested


def _calibration_line(folds: int, trained: dict, why: str = "") -> str:
    """What ``railrig train`` says about the calibration of the diagnosers it made."""
    if why:
        return (f"not calibrated ({why}; the default cross-fitting needs that, --folds 0 "
                "skips it): the confidences are not probabilities")
    if not folds:
        return ("not calibrated (--folds 0, or fewer than two operating conditions to train "
                "on): the confidences are not probabilities")
    temps = ", ".join(f"{kind} T {getattr(d, 'temperature', 1.0):.3g}"
                      for kind, d in trained.items())
    return (f"calibrated by cross-fitting, {folds} folds by operating condition of the "
            f"training part ({temps})")


def _training_model(args, ds):
    """``--model`` (with ``--set``), else the model stored in the dataset's data card."""
    from ..diagnosis.dataset import model_of
    from .common import parse_assignments

    if args.model:
        return model_from_args(args)
    model = model_of(ds)
    paths = parse_assignments(args.set_params)
    builder = [k for k in paths if "." not in k]
    if builder:
        raise InputError(f"--set {builder[0]}=...: a builder parameter needs --model MODEL "
                         "(without it, --set takes parameter paths such as "
                         "elements.secondary_1L.c[2]=15000)")
    return model.with_parameters(paths) if paths else model


def cmd_fault_run(args) -> int:
    from ..diagnosis import load_diagnoser
    from ..diagnosis.faults import Fault, OperatingCondition, Scenario
    from ..diagnosis.features import FeatureSet, default_feature_set, simulate_run
    from ..identification.recordings import write_recording
    from .common import parse_assignments

    model = model_from_args(args)
    faults = tuple(Fault(p, v) for p, v in parse_assignments(args.fault, "--fault").items())
    for f in faults:
        if f.path.startswith("elements."):
            model.get_parameter(f.path)
    if args.diagnoser:
        fs = FeatureSet.from_dict(load_diagnoser(args.diagnoser).feature_set)
        if args.drive is not None and args.drive != fs.test:
            raise InputError(f"--drive {args.drive}: the diagnoser '{args.diagnoser}' was "
                             f"trained on features of the {fs.test} test")
    else:
        fs = default_feature_set(model, test=args.drive or "track")
    cond = OperatingCondition(payload_kg=args.payload, speed_m_s=args.speed, noise=args.noise,
                              seed=args.seed, tolerance=args.tolerance,
                              damper_tolerance=args.damper_tolerance,
                              damper_drift=args.damper_drift, gain_error=args.gain_error)
    with one_thread(blas_only=False):
        rec = simulate_run(model, Scenario(faults, cond), fs, duration_s=args.duration,
                           seed=args.seed)
    rec.attrs.update({"payload_kg": args.payload, "speed_m_s": args.speed})
    write_recording(rec, args.save)
    print(f"wrote {args.save}: {len(rec.data_vars)} channels, {rec.sizes['time']} samples at "
          f"{rec.attrs['sampling_rate_hz']:g} Hz, scenario {rec.attrs['scenario']}")
    return 0


def cmd_diagnose(args) -> int:
    from ..diagnosis import load_diagnoser
    from ..identification.recordings import read_recording

    diag = load_diagnoser(args.diagnoser)
    rec = (read_measured(args.recording, args) if uses_measured_file(args, args.recording)
           else read_recording(args.recording))
    payload = args.payload if args.payload is not None else rec.attrs.get("payload_kg")
    speed = args.speed if args.speed is not None else rec.attrs.get("speed_m_s")
    if payload is None or speed is None:
        raise InputError("the operating condition is needed: give --payload KG and --speed M/S "
                         "(the recording has no payload_kg/speed_m_s attributes)")
    with one_thread(blas_only=False):
        result = diag.diagnose_recording(rec, payload_kg=float(payload), speed_m_s=float(speed),
                                         nperseg=args.nperseg)
    if args.format == "json":
        emit(args, json.dumps(result.to_dict(), indent=1))
    else:
        emit(args, result.table(args.top))
    return 0
