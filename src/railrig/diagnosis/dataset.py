"""Labelled fault datasets with a data card.

A dataset is an :class:`xarray.Dataset` with dims ``("case", "feature")``:

* ``features`` (case, feature): the feature vectors (see :mod:`railrig.diagnosis.features`);
* per case: ``label`` (the faulty parameter's label, e.g. ``secondary_1L.c[2]``, ``healthy``,
  or ``a+b`` for double faults), ``factor`` (remaining fraction, 1 when healthy),
  ``severity`` (``1 − factor``), ``group`` (operating-condition group), ``payload_kg``,
  ``speed_m_s``, ``noise``, ``tolerance``, ``seed``;
* ``attrs["data_card"]``: the data card as JSON (how the data were made);
* ``attrs["sweep"]``: JSON ``{"n_chunks", "chunks_computed", "chunks_reused"}`` of the sweep
  that produced it (a resumed build reuses the chunks already in its store).

Two feature routes (``features=``):

* ``"recorded"`` — every case is a full simulated stand test of ``duration_s`` seconds
  (:func:`railrig.diagnosis.features.simulate_faulted_run`: drive synthesis, time simulation,
  anti-alias filter, decimation, sensor noise and gain errors) whose features are computed by
  :func:`railrig.diagnosis.features.features_from_recording`, the processing of diagnosis time;
* ``"exact"`` — the expectation of what a stand test measures, plus a *modelled* random
  error of a test of ``duration_s`` seconds (:func:`measurement_error`).  How far that model
  is from the error of recorded features is measured per channel by :func:`channel_check`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ..errors import InputError
from ..io import atomic_path, atomic_write_text
from ..model import Model
from .faults import HEALTHY, fault_scenarios, sample_conditions, suspension_paths
from .features import (
    FeatureAnalysis,
    FeatureSet,
    RecordedFeatureAnalysis,
    default_feature_set,
    select_channels,
)

__all__ = ["DataCard", "build_dataset", "save_dataset", "load_dataset", "measurement_error",
           "split_by_condition", "feature_error_sd", "channel_check", "model_of"]


@dataclass(frozen=True)
class DataCard:
    """How a dataset was made (written beside it as Markdown and JSON)."""

    model: str
    candidates: tuple[str, ...]
    severities: tuple[float, ...]
    n_conditions: int
    payload_kg: tuple[float, float]
    speed_m_s: tuple[float, float]
    noise: tuple[float, float]
    tolerance: float
    duration_s: float
    seed: int
    n_cases: int
    n_failed: int
    labels: dict[str, int]
    feature_set: dict[str, Any]
    railrig_version: str
    pairs: tuple[tuple[str, str], ...] = ()
    random_severity: bool = True
    features: str = "exact"
    damper_tolerance: float | None = None
    damper_drift: tuple[float, float] = (0.0, 0.0)
    gain_error: float = 0.0
    excluded_channels: tuple[str, ...] = ()
    model_document: dict[str, Any] | None = None
    notes: str = ("Features are the exact expectation of the stand test's spectra (G_yy = H S_uu "
                  "H^H + noise floor) plus the random error of a test of duration_s seconds "
                  "(band energy relative error 1/sqrt(B T)). Operating-condition groups are "
                  "kept apart by split_by_condition.")
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=1)

    def to_markdown(self) -> str:
        fs = self.feature_set
        lines = [
            f"# Data card: fault dataset of model '{self.model}'", "",
            f"- cases: {self.n_cases} ({self.n_failed} failed and dropped), "
            f"{self.n_conditions} operating-condition groups",
            "- labels: " + ", ".join(f"{k} ({v})" for k, v in sorted(self.labels.items())),
            f"- fault candidates ({len(self.candidates)}): " + ", ".join(self.candidates),
            (f"- severities (lost fraction, drawn uniformly between): {list(self.severities)}"
             if self.random_severity else
             f"- severities (lost fraction, each of): {list(self.severities)}"),
            f"- double faults: {[list(p) for p in self.pairs] or 'none'}",
            f"- payload {self.payload_kg[0]:g}–{self.payload_kg[1]:g} kg, imitated speed "
            f"{self.speed_m_s[0]:g}–{self.speed_m_s[1]:g} m/s, sensor noise ratio "
            f"{self.noise[0]:g}–{self.noise[1]:g}, parameter tolerance {self.tolerance:g} (1 σ)"
            + ("" if self.damper_tolerance is None else
               f", damper tolerance {self.damper_tolerance:g} (1 σ)")
            + (f", damper drift {self.damper_drift[0]:g}–{self.damper_drift[1]:g}"
               if tuple(self.damper_drift) != (0.0, 0.0) else "")
            + (f", sensor gain error {self.gain_error:g} (1 σ)" if self.gain_error else ""),
            "- features: " + ("computed from a full simulated stand test per case (the "
                              "processing of diagnosis time)" if self.features == "recorded"
                              else "exact expectation plus modelled test error")
            + (f"; channels left out: {', '.join(self.excluded_channels)}"
               if self.excluded_channels else ""),
            f"- simulated test duration {self.duration_s:g} s at "
            f"{fs['sampling_rate_hz']:g} Hz; seed {self.seed}",
            (f"- features ({len(fs['names'])}): band energies of {len(fs['channels'])} "
             f"acceleration channels in bands {fs['bands']} Hz, transmissibilities of "
             f"{len(fs['pairs'])} adjacent-body pairs, {len(fs['peaks'])} identified modes "
             "(peak frequency, half-power damping)" if fs.get("test", "track") == "track" else
             f"- features ({len(fs['names'])}): FRF band means (log10 magnitude, phase) from "
             f"{len(fs['drives'])} uncorrelated random drives to {len(fs['channels'])} "
             f"acceleration channels in bands {fs['bands']} Hz (Welch segments "
             f"{fs['segment_s']:g} s, multiple-input H1)"
             + ("; training error = coherence model plus the error floor measured on "
                "recordings" if fs.get("error_floor") else "")),
            (f"- drive: {fs['drive']}" if fs.get("test", "track") == "track" else
             f"- drive: diagnostic random test, {fs['random_drive']}"),
            f"- railrig {self.railrig_version}", "", self.notes, "",
        ]
        return "\n".join(lines)


def feature_error_sd(fs: FeatureSet, duration_s: float) -> np.ndarray:
    """The modelled standard deviation of each feature's random error (see
    :func:`measurement_error`); for peak features the *relative* standard deviation."""
    sd = []
    for _c in fs.channels:
        for lo, hi in fs.bands:
            sd.append(0.4343 / math.sqrt((hi - lo) * duration_s))
    for _ in fs.pairs:
        for lo, hi in fs.bands:
            sd.append(0.4343 * math.sqrt(2) / 2 / math.sqrt((hi - lo) * duration_s))
    rel = 0.1 / math.sqrt(12 * duration_s / 10.0)
    return np.array(sd + [rel] * (2 * len(fs.peaks)))


def measurement_error(features: np.ndarray, fs: FeatureSet, duration_s: float,
                      rng: np.random.Generator) -> np.ndarray:
    """Add the random error of a stand test of ``duration_s`` seconds to expected features.

    A band energy estimated from a record of length T over a band of width B has the
    normalised random error ``1/sqrt(B T)`` (Bendat & Piersol, 4th ed., §8.5.4: ``n_d = B T``
    independent averages), i.e. ``0.4343/sqrt(B T)`` in log10; a transmissibility (half the
    difference of two such logs) ``0.4343·sqrt(2)/(2 sqrt(B T))`` (independence assumed);
    identified frequencies scatter by the grid resolution ``1/T_seg`` (10 s segments) over
    ``sqrt(12 n_d)``, damping ratios by the same relative amount.

    Parameters
    ----------
    features : ndarray, shape (n_cases, n_features)
    fs : FeatureSet
    duration_s : float
        Record length, s; ``inf`` adds nothing.
    rng : numpy.random.Generator
    """
    x = np.array(features, float, copy=True)
    if not math.isfinite(duration_s):
        return x
    sd = []
    for _c in fs.channels:
        for lo, hi in fs.bands:
            sd.append(0.4343 / math.sqrt((hi - lo) * duration_s))
    for _ in fs.pairs:
        for lo, hi in fs.bands:
            sd.append(0.4343 * math.sqrt(2) / 2 / math.sqrt((hi - lo) * duration_s))
    n_peaks = len(fs.peaks)
    sd_arr = np.array(sd + [0.0] * (2 * n_peaks))
    x = x + rng.standard_normal(x.shape) * sd_arr
    if n_peaks:
        n_d = duration_s / 10.0
        rel = 0.1 / math.sqrt(12 * n_d)  # 0.1 Hz grid of a 10-s segment, relative to ~1 Hz
        x[:, -2 * n_peaks:] *= 1 + rel * rng.standard_normal((x.shape[0], 2 * n_peaks))
    return x


def build_dataset(model: Model, *, candidates: Sequence[str], n_conditions: int = 20,
                  severities: Sequence[float] = (0.3, 0.7), per_severity: bool = True,
                  healthy: int = 2, pairs: Sequence[tuple[str, str]] = (),
                  payload_kg: tuple[float, float] = (0.0, 8000.0),
                  speed_m_s: tuple[float, float] = (20.0, 50.0),
                  noise: tuple[float, float] = (0.01, 0.05), tolerance: float = 0.03,
                  duration_s: float = 600.0, seed: int = 0,
                  feature_set: FeatureSet | None = None, scheduler: Any = "serial",
                  store: str | Path | None = None, chunk_size: int = 8,
                  progress: bool = False, damper_tolerance: float | None = None,
                  damper_drift: tuple[float, float] = (0.0, 0.0), gain_error: float = 0.0,
                  features: str = "exact", exclude_channels: Sequence[str] = ()
                  ) -> xr.Dataset:
    """Generate a labelled fault dataset by a sweep (serial or on Dask).

    Parameters
    ----------
    model : Model
        The nominal vehicle on the stand.
    candidates : sequence of str
        Fault paths (see :func:`railrig.diagnosis.faults.suspension_paths`).
    n_conditions : int
        Operating conditions (groups), Latin hypercube over the ranges below.
    severities : sequence of float
        Lost fractions.  With ``per_severity`` (a *range*) each candidate appears once per
        entry, its severity drawn uniformly between the smallest and largest; without it
        (*discrete values*) each candidate appears once at each value exactly.
    healthy : int
        Healthy cases per condition.
    pairs : sequence of (str, str)
        Double faults (middle severity).
    payload_kg, speed_m_s, noise, tolerance
        Operating variability (see :mod:`railrig.diagnosis.faults`).
    duration_s : float
        Length of the stand test whose random error is added (s).
    seed : int
        Seeds everything (conditions, severities, tolerance draws, test error).
    feature_set : FeatureSet, optional
        Default :func:`railrig.diagnosis.features.default_feature_set`.
    scheduler, store, chunk_size, progress
        Passed to :func:`railrig.diagnosis.sweep.run_sweep` (a store makes the generation
        resumable).
    damper_tolerance, damper_drift, gain_error
        Damper tolerance class, damper drift range and sensor gain error (see
        :mod:`railrig.diagnosis.faults`).
    features : {"exact", "recorded"}
        The feature route (see the module docstring).
    exclude_channels : sequence of str
        Channels (names or regular expressions) left out of the feature set
        (:func:`railrig.diagnosis.features.select_channels`).

    Returns
    -------
    xarray.Dataset
        See the module docstring.
    """
    from .. import __version__
    from .faults import build_case
    from .sweep import run_sweep

    if not candidates:
        raise InputError("build_dataset: give at least one fault candidate path")
    for p in candidates:
        if not p.startswith("inputs."):
            model.get_parameter(p)  # LabelError names the valid ones
    if features not in ("exact", "recorded"):
        raise InputError(f"features must be 'exact' or 'recorded', got {features!r}")
    fs = feature_set or default_feature_set(model)
    if exclude_channels:
        fs = select_channels(fs, exclude=exclude_channels)
    inst = fs.instrument(model)
    conds = sample_conditions(n_conditions, seed=seed, payload_kg=payload_kg,
                              speed_m_s=speed_m_s, noise=noise, tolerance=tolerance,
                              damper_tolerance=damper_tolerance, damper_drift=damper_drift,
                              gain_error=gain_error)
    scen = fault_scenarios(list(candidates), conds, severities=severities, healthy=healthy,
                           pairs=pairs, seed=seed, random_severity=per_severity)
    analysis = (FeatureAnalysis(fs, duration_s=float(duration_s)) if features == "exact" else
                RecordedFeatureAnalysis(fs, duration_s=float(duration_s), seed=int(seed)))
    res = run_sweep(inst, [s.to_values() for s in scen], analysis, builder=build_case,
                    scheduler=scheduler, store=store, chunk_size=chunk_size, progress=progress)
    table = res.table
    ok = (table["status"] == "ok").to_numpy()
    names = fs.names
    X = table.loc[ok, names].to_numpy(float)
    if features == "exact" and fs.test == "random":
        # the per-case coherence model plus the measured error floor (see channel_check)
        sd = table.loc[ok, [f"sd:{n}" for n in names]].to_numpy(float)
        if fs.error_floor:
            sd = np.sqrt(sd ** 2 + np.asarray(fs.error_floor, float)[None, :] ** 2)
        if math.isfinite(duration_s):
            X = X + np.random.default_rng([int(seed), 4]).standard_normal(X.shape) * sd
    elif features == "exact":
        X = measurement_error(X, fs, duration_s, np.random.default_rng([int(seed), 4]))
    kept = [s for s, good in zip(scen, ok, strict=True) if good]
    labels = [s.label for s in kept]
    factor = [float(np.prod([f.factor for f in s.faults])) if s.faults else 1.0 for s in kept]
    card = DataCard(
        model=model.name, candidates=tuple(candidates), severities=tuple(map(float, severities)),
        n_conditions=int(n_conditions), payload_kg=tuple(payload_kg), speed_m_s=tuple(speed_m_s),
        noise=tuple(noise), tolerance=float(tolerance), duration_s=float(duration_s),
        seed=int(seed), n_cases=len(kept), n_failed=int((~ok).sum()),
        labels={k: labels.count(k) for k in sorted(set(labels))}, feature_set=fs.to_dict(),
        railrig_version=__version__, pairs=tuple(tuple(p) for p in pairs),
        random_severity=bool(per_severity), features=features,
        damper_tolerance=None if damper_tolerance is None else float(damper_tolerance),
        damper_drift=tuple(float(v) for v in damper_drift), gain_error=float(gain_error),
        excluded_channels=tuple(exclude_channels), model_document=_document(model),
        notes=_NOTES["random" if features == "exact" and fs.test == "random" else features])
    c = [s.condition for s in kept]
    ds = xr.Dataset(
        {"features": (("case", "feature"), X, {"units": "see coordinate 'feature_units'"})},
        coords={
            "case": np.arange(len(kept)), "feature": names,
            "feature_units": ("feature", list(
                _units(fs))),
            "label": ("case", labels), "factor": ("case", factor),
            "severity": ("case", [1.0 - v for v in factor]),
            "group": ("case", [s.group for s in kept]),
            "payload_kg": ("case", [x.payload_kg for x in c], {"units": "kg"}),
            "speed_m_s": ("case", [x.speed_m_s for x in c], {"units": "m/s"}),
            "noise": ("case", [x.noise for x in c]),
            "tolerance": ("case", [x.tolerance for x in c]),
            "seed": ("case", [x.seed for x in c]),
            "damper_drift": ("case", [x.damper_drift for x in c]),
            "gain_error": ("case", [x.gain_error for x in c]),
        },
        attrs={"data_card": card.to_json(), "format": "railrig-fault-dataset/1",
               # how this call ran (not part of the data card: a resumed or distributed build
               # gives the same data)
               "sweep": json.dumps({"n_chunks": res.meta["n_chunks"],
                                    "chunks_computed": list(res.chunks_computed),
                                    "chunks_reused": list(res.chunks_reused)})})
    return ds


_NOTES = {
    "exact": DataCard.notes,
    "random": ("Features are the exact FRF band means of the diagnostic random test (the "
               "model's FRF smoothed by the Welch window kernel) plus a random error of a test "
               "of duration_s seconds: the coherence model of the multiple-input H1 estimate "
               "per case (sensor noise and the window leakage of modes narrower than a bin), "
               "and the error floor measured by the channel check when the feature set "
               "carries one. Operating-condition groups are kept apart by "
               "split_by_condition."),
    "recorded": ("Features are computed from a full simulated stand test of duration_s seconds "
                 "per case (drive synthesis, time simulation, anti-alias filter, decimation, "
                 "sensor noise and gain errors, Welch spectra): the processing of diagnosis "
                 "time. Operating-condition groups are kept apart by split_by_condition."),
}


def _document(model: Model) -> dict[str, Any] | None:
    """The model as a plain document (so that a dataset carries the model it was made from,
    ``--set`` changes included), or ``None`` if it does not survive the round trip."""
    from ..model.modelfile import model_from_dict, model_to_dict

    try:
        doc = model_to_dict(model)
        json.dumps(doc)
        back = model_from_dict(doc)
    except Exception:  # noqa: BLE001 - a model that cannot be written is stored by name
        return None
    same = all(back.get_parameter(p) == model.get_parameter(p)
               for p in suspension_paths(model))
    return doc if same else None


def model_of(ds: xr.Dataset) -> Model:
    """The model a dataset was made from: its stored document, else the library model or file
    its data card names."""
    from ..model.modelfile import model_from_dict
    from ..sources import load_model

    card = card_of(ds)
    doc = card.get("model_document")
    if doc:
        return model_from_dict(doc, source=f"data card of model '{card['model']}'")
    return load_model(card["model"])


def _units(fs: FeatureSet) -> list[str]:
    if fs.test == "random":
        return ["log10((m/s2)/m)", "rad"] * (len(fs.names) // 2)
    u = ["log10((m/s2)^2)"] * (len(fs.channels) * len(fs.bands))
    return u + ["log10(1)"] * (len(fs.pairs) * len(fs.bands)) + ["Hz", "1"] * len(fs.peaks)


def card_of(ds: xr.Dataset) -> dict[str, Any]:
    """The data card of a dataset, as a dict."""
    if "data_card" not in ds.attrs:
        raise InputError("dataset has no data card (attrs['data_card']); was it made by "
                         "build_dataset?")
    return json.loads(ds.attrs["data_card"])


def feature_set_of(ds: xr.Dataset) -> FeatureSet:
    """The :class:`FeatureSet` a dataset was made with."""
    return FeatureSet.from_dict(card_of(ds)["feature_set"])


def save_dataset(ds: xr.Dataset, path: str | Path) -> list[Path]:
    """Write ``ds`` to netCDF (``.nc``) or Parquet (``.parquet``), atomically, with the data
    card beside it as ``PATH.card.md`` and ``PATH.card.json``.  Returns the files written."""
    path = Path(path)
    card = card_of(ds)
    if path.suffix == ".parquet":
        frame = ds["features"].to_pandas()
        for name in ("label", "factor", "severity", "group", "payload_kg", "speed_m_s", "noise",
                     "tolerance", "seed", "damper_drift", "gain_error"):
            if name in ds.coords:
                frame.insert(0, name, ds[name].values)
        with atomic_path(path) as tmp:
            frame.to_parquet(tmp)
    elif path.suffix in (".nc", ".nc4"):
        with atomic_path(path) as tmp:
            ds.to_netcdf(tmp, engine="h5netcdf")
    else:
        raise InputError(f"dataset file '{path}': expected a .nc or .parquet name")
    md = path.with_name(path.name + ".card.md")
    js = path.with_name(path.name + ".card.json")
    atomic_write_text(md, DataCard(**_tuples(card)).to_markdown())
    atomic_write_text(js, json.dumps(card, indent=1) + "\n")
    return [path, md, js]


def _tuples(card: dict[str, Any]) -> dict[str, Any]:
    return dict(card)


def load_dataset(path: str | Path) -> xr.Dataset:
    """Read a dataset written by :func:`save_dataset` (netCDF, or Parquet with its card)."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"dataset file '{path}' does not exist")
    if path.suffix == ".parquet":
        import pandas as pd

        frame = pd.read_parquet(path)
        js = path.with_name(path.name + ".card.json")
        if not js.exists():
            raise InputError(f"dataset '{path}': its data card '{js}' is missing")
        card = json.loads(js.read_text(encoding="utf-8"))
        names = card["feature_set"]["names"]
        fs = FeatureSet.from_dict(card["feature_set"])
        coords = {n: ("case", frame[n].to_numpy()) for n in
                  ("label", "factor", "severity", "group", "payload_kg", "speed_m_s", "noise",
                   "tolerance", "seed", "damper_drift", "gain_error") if n in frame}
        return xr.Dataset({"features": (("case", "feature"), frame[names].to_numpy(float))},
                          coords={"case": np.arange(len(frame)), "feature": names,
                                  "feature_units": ("feature", _units(fs)), **coords},
                          attrs={"data_card": json.dumps(card),
                                 "format": "railrig-fault-dataset/1"})
    with xr.open_dataset(path, engine="h5netcdf") as f:
        ds = f.load()
    if ds.attrs.get("format") != "railrig-fault-dataset/1":
        raise InputError(f"'{path}' is not a railrig fault dataset (format "
                         f"{ds.attrs.get('format')!r})")
    return ds


def split_by_condition(ds: xr.Dataset, fractions: tuple[float, float, float] = (0.6, 0.2, 0.2),
                       seed: int = 0) -> dict[str, xr.Dataset]:
    """Split into ``train``/``validation``/``test`` by operating-condition group: no condition
    appears in two parts, so a diagnoser is judged on conditions it has never seen."""
    if len(fractions) != 3 or any(f < 0 for f in fractions) or not sum(fractions) > 0:
        raise InputError(f"fractions must be three numbers >= 0, got {fractions}")
    groups = np.unique(ds["group"].values)
    if len(groups) < 3:
        raise InputError(f"need at least 3 operating-condition groups to split, got "
                         f"{len(groups)}")
    order = np.random.default_rng([int(seed), 5]).permutation(groups)
    w = np.asarray(fractions, float) / sum(fractions)
    n_test = max(1, int(round(w[2] * len(groups)))) if w[2] > 0 else 0
    n_val = max(1, int(round(w[1] * len(groups)))) if w[1] > 0 else 0
    test_g, val_g, train_g = (order[:n_test], order[n_test:n_test + n_val],
                              order[n_test + n_val:])
    out = {}
    for name, g in (("train", train_g), ("validation", val_g), ("test", test_g)):
        mask = np.isin(ds["group"].values, g)
        out[name] = ds.isel(case=np.flatnonzero(mask))
    return out


def is_healthy(label: str) -> bool:
    return label == HEALTHY


RELIABILITY_THRESHOLD = 3.0  # rms of z over a channel's energy features; see channel_check


def channel_check(model: Model, fs: FeatureSet, *, n_runs: int = 3, duration_s: float = 600.0,
                  seed: int = 0, payload_kg: tuple[float, float] = (0.0, 8000.0),
                  speed_m_s: tuple[float, float] = (20.0, 50.0),
                  noise: tuple[float, float] = (0.01, 0.05),
                  threshold: float = RELIABILITY_THRESHOLD,
                  recording_gains: Mapping[str, float] | None = None) -> xr.Dataset:
    """How well the exact route plus the modelled test error describes recorded features.

    For ``n_runs`` healthy operating conditions (Latin hypercube, no parameter scatter) a full
    simulated stand test of ``duration_s`` seconds is run and its features are compared with
    the exact features of the same faulted model: ``z = (recorded − exact) / sd``, ``sd`` the
    modelled random error (:func:`feature_error_sd`; relative for peak features).  If the
    error model holds, ``z`` is standard normal.  A channel is *unreliable* when the rms of
    ``z`` over its band energies (``4 n_runs`` values for four bands) exceeds ``threshold``
    (default 3): for standard normal ``z`` the mean square of 12 values exceeds 9 with a
    probability below 1e-15 (χ²₁₂ > 108), so a flagged channel has a systematic error, not
    bad luck.

    ``recording_gains`` {channel: gain} multiplies recorded channels only, a calibration
    error the exact route does not know of (what the check sees of a miscalibrated sensor:
    a gain ``g`` shifts every log magnitude of the channel by ``log10 g``).

    Returns
    -------
    xarray.Dataset
        ``z`` (run, feature); per feature ``mean_z``, ``rms_z``; per channel ``rms_z`` of its
        energies (``channel_rms_z``) and ``reliable`` (bool); ``attrs["threshold"]``.
    """
    from .faults import Scenario, apply_scenario
    from .features import case_seed, features_from_recording, simulate_faulted_run
    from .features import expected_features as _exact

    conds = sample_conditions(int(n_runs), seed=seed, payload_kg=payload_kg,
                              speed_m_s=speed_m_s, noise=noise, tolerance=0.0)
    inst = fs.instrument(model)
    gains = dict(recording_gains or {})
    unknown = sorted(set(gains) - set(fs.channels))
    if unknown:
        raise InputError(f"channel_check: recording_gains names {', '.join(unknown)}, not a "
                         f"channel of the feature set ({', '.join(fs.channels)})")
    if fs.test == "random":
        return _random_channel_check(inst, fs, conds, duration_s, seed, threshold, gains)
    sd = feature_error_sd(fs, duration_s)
    n_peak = 2 * len(fs.peaks)
    rows = []
    for cond in conds:
        sc = Scenario((), cond)
        fm = apply_scenario(inst, sc)
        rec = _regain(simulate_faulted_run(fm, fs, duration_s=duration_s,
                                           seed=case_seed(sc, seed)), gains)
        x_rec = features_from_recording(rec, fs).values
        x_ex = _exact(inst, sc, fs).values
        scale = sd.copy()
        if n_peak:
            scale[-n_peak:] = sd[-n_peak:] * np.abs(x_ex[-n_peak:])
        rows.append((x_rec - x_ex) / scale)
    z = np.array(rows)
    nb = len(fs.bands)
    ch_rms = np.array([float(np.sqrt(np.mean(z[:, i * nb:(i + 1) * nb] ** 2)))
                       for i in range(len(fs.channels))])
    return xr.Dataset(
        {"z": (("run", "feature"), z), "mean_z": ("feature", z.mean(axis=0)),
         "rms_z": ("feature", np.sqrt(np.mean(z ** 2, axis=0))),
         "channel_rms_z": ("channel", ch_rms), "reliable": ("channel", ch_rms <= threshold)},
        coords={"run": np.arange(len(conds)), "feature": fs.names,
                "channel": list(fs.channels)},
        attrs={"threshold": float(threshold), "duration_s": float(duration_s),
               "units": "z in units of the modelled standard deviation"})


def _regain(recording: xr.Dataset, gains: Mapping[str, float]) -> xr.Dataset:
    """``recording`` with the channels of ``gains`` multiplied by their gain."""
    if not gains:
        return recording
    return recording.assign({c: recording[c] * float(g) for c, g in gains.items()})


def _random_channel_check(inst: Model, fs: FeatureSet, conds, duration_s: float, seed: int,
                          threshold: float, gains: Mapping[str, float]) -> xr.Dataset:
    """:func:`channel_check` of the random test: ``z = (recorded − exact)/sd`` with ``sd``
    the coherence model of each case (:mod:`railrig.diagnosis.frftest`); a channel's verdict
    is the rms of z over its FRF magnitudes.  Also the *error floor* per feature,
    ``sqrt(max(mean d² − mean sd², 0))`` over the runs (d = recorded − exact): the part of the
    error the coherence model does not explain."""
    from .faults import Scenario, apply_scenario
    from .features import (
        case_seed,
        faulted_features,
        feature_channel,
        features_from_recording,
        simulate_faulted_run,
    )

    d_rows, sd_rows = [], []
    for cond in conds:
        sc = Scenario((), cond)
        fm = apply_scenario(inst, sc)
        rec = _regain(simulate_faulted_run(fm, fs, duration_s=duration_s,
                                           seed=case_seed(sc, seed)), gains)
        x_rec = features_from_recording(rec, fs).values
        ex = faulted_features(fm, fs, duration_s)
        d_rows.append(x_rec - ex.values)
        sd_rows.append(ex["sd"].values)
    d, sd = np.array(d_rows), np.array(sd_rows)
    z = d / sd
    names = fs.names
    floor = np.sqrt(np.maximum(np.mean(d ** 2, axis=0) - np.mean(sd ** 2, axis=0), 0.0))
    ch_rms = np.array([float(np.sqrt(np.mean(z[:, [k for k, n in enumerate(names)
                                                   if feature_channel(n) == c
                                                   and n.startswith("frf_magnitude")]] ** 2)))
                       for c in fs.channels])
    return xr.Dataset(
        {"z": (("run", "feature"), z), "mean_z": ("feature", z.mean(axis=0)),
         "rms_z": ("feature", np.sqrt(np.mean(z ** 2, axis=0))),
         "error_floor": ("feature", floor),
         "channel_rms_z": ("channel", ch_rms), "reliable": ("channel", ch_rms <= threshold)},
        coords={"run": np.arange(len(conds)), "feature": names, "channel": list(fs.channels)},
        attrs={"threshold": float(threshold), "duration_s": float(duration_s),
               "test": "random", "units": "z in units of the modelled standard deviation"})


def channel_check_table(check: xr.Dataset) -> str:
    """One line per channel: rms z of its band energies and the verdict."""
    lines = [f"channel check: recorded minus exact features over {check.sizes['run']} "
             f"simulated {check.attrs['duration_s']:g}-s tests, in units of the modelled "
             f"error (unreliable above rms z {check.attrs['threshold']:g})",
             f"  {'channel':34s} {'rms z':>8s}  verdict"]
    for c, r, ok in zip(check["channel"].values, check["channel_rms_z"].values,
                        check["reliable"].values, strict=True):
        lines.append(f"  {c!s:34s} {r:8.2f}  {'ok' if ok else 'UNRELIABLE'}")
    from .features import feature_channel

    q = (0.05, 0.25, 0.5, 0.75, 0.95)
    normal = (-1.645, -0.674, 0.0, 0.674, 1.645)  # standard normal quantiles
    z = check["z"].values
    names = [str(v) for v in check["feature"].values]
    for verdict in (True, False):
        chans = [str(c) for c, ok in zip(check["channel"].values, check["reliable"].values,
                                         strict=True) if bool(ok) == verdict]
        lead = "frf_magnitude:" if check.attrs.get("test") == "random" else "energy:"
        cols = [k for k, n in enumerate(names) if n.startswith(lead)
                and feature_channel(n) in chans]
        if cols:
            got = np.quantile(z[:, cols].ravel(), q)
            lines.append(f"  {lead[:-1]} z of the {'reliable' if verdict else 'unreliable'} "
                         f"channels ({z[:, cols].size} values), quantiles 5/25/50/75/95 %: "
                         + " ".join(f"{v:+.2f}" for v in got) + "  (assumed N(0, 1): "
                         + " ".join(f"{v:+.2f}" for v in normal) + ")")
    return "\n".join(lines)
