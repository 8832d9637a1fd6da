"""Diagnoses, evaluation (accuracy, confusion matrix, severity error) and loading diagnosers."""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ..errors import InputError
from .faults import HEALTHY

__all__ = ["Suspect", "Diagnosis", "Evaluation", "SplitSpread", "evaluate", "compare",
           "compare_over_splits", "faulty_elements", "load_diagnoser", "plot_confusion", "FORMAT"]

FORMAT = "railrig-diagnoser/1"


def temper(P: np.ndarray, temperature: float) -> np.ndarray:
    """Temperature scaling of confidences (C. Guo, G. Pleiss, Y. Sun, K. Q. Weinberger, "On
    calibration of modern neural networks", ICML 2017, eq. in §4.2, applied to the log
    confidences as logits): ``p_i ∝ exp(ln p_i / T)``, rows summing to 1.  ``T > 1`` softens
    over-confident answers; ``T = 1`` returns ``P`` unchanged.  Zero confidences stay zero."""
    P = np.atleast_2d(np.asarray(P, float))
    if temperature == 1.0:
        return P
    with np.errstate(divide="ignore"):
        logit = np.log(np.maximum(P, 0.0)) / float(temperature)
    logit -= logit.max(axis=1, keepdims=True)
    Q = np.exp(logit)
    return Q / Q.sum(axis=1, keepdims=True)


@dataclass(frozen=True)
class Suspect:
    """One candidate explanation: ``label`` (faulty parameter or ``healthy``), ``confidence``
    (0–1, the suspects' confidences sum to 1) and the estimated ``severity`` (lost fraction
    0–1; 0 for ``healthy``)."""

    label: str
    confidence: float
    severity: float


@dataclass(frozen=True)
class Diagnosis:
    """Suspects ranked by confidence, most likely first."""

    suspects: tuple[Suspect, ...]
    diagnoser: str
    #: the feature vector is far from the training cases of the best suspect's class
    #: (:class:`railrig.diagnosis.novelty.NoveltyTest`): "unknown / not in the candidate set"
    unknown: bool = False
    #: Mahalanobis distance to that class over the test's threshold (> 1: unknown); NaN when
    #: the diagnoser has no novelty test
    novelty: float = float("nan")

    @property
    def best(self) -> Suspect:
        return self.suspects[0]

    def table(self, n: int = 5) -> str:
        """A few lines for people: rank, suspect, confidence, estimated severity."""
        lines = [f"diagnosis ({self.diagnoser}):", "  rank  suspect                   "
                 "confidence  severity (lost fraction)"]
        for i, s in enumerate(self.suspects[:n], start=1):
            sev = "-" if s.label == HEALTHY else f"{s.severity:.2f}"
            lines.append(f"  {i:4d}  {s.label:24s}  {s.confidence:10.2f}  {sev}")
        if self.unknown:
            lines.append(f"  UNKNOWN: the features are unlike the training cases of "
                         f"'{self.best.label}' (distance {self.novelty:.2f} x the threshold): "
                         "a fault outside the candidate set, or a condition not trained for")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {"diagnoser": self.diagnoser, "unknown": bool(self.unknown),
                "novelty": None if math.isnan(self.novelty) else float(self.novelty),
                "suspects": [vars(s) for s in self.suspects]}


@dataclass(frozen=True)
class Evaluation:
    """How well a diagnoser did on a labelled set.

    Attributes
    ----------
    accuracy : float
        Fraction of cases whose most likely suspect is the true label.
    top2_accuracy : float
        Fraction whose true label is among the two most likely.
    chance : float
        Accuracy of always guessing the most frequent label of the set.
    severity_mae : float
        Mean absolute error of the estimated lost fraction over the faulty cases whose fault
        was located (dimensionless, 0–1).
    confusion : xarray.DataArray
        Counts, dims ``("true", "predicted")``.
    n_multiple : int
        Cases with several faults at once (labels ``a+b``).
    multiple_located : float
        Fraction of those whose every faulty element is named among the first ``n`` suspects,
        ``n`` the number of faults (a suspect ``a+b`` names both); NaN without such cases.
    """

    name: str
    n_cases: int
    accuracy: float
    top2_accuracy: float
    chance: float
    severity_mae: float
    confusion: xr.DataArray
    n_multiple: int = 0
    multiple_located: float = float("nan")

    def summary(self) -> str:
        text = (f"{self.name:8s} accuracy {self.accuracy:.3f}  top-2 {self.top2_accuracy:.3f}  "
                f"chance {self.chance:.3f}  severity MAE {self.severity_mae:.3f}  "
                f"({self.n_cases} cases)")
        if self.n_multiple:
            text += (f"; double faults: both elements in the top suspects "
                     f"{self.multiple_located:.3f} ({self.n_multiple} cases)")
        return text

    def confusion_table(self) -> str:
        c = self.confusion
        labels = [str(v) for v in c["true"].values]
        short = [lb[:12] for lb in labels]
        head = " " * 26 + " ".join(f"{s:>12s}" for s in short)
        rows = [head] + [f"{lb[:24]:24s}  " + " ".join(f"{int(v):12d}" for v in row)
                         for lb, row in zip(labels, c.values, strict=True)]
        return "\n".join(rows)


def faulty_elements(label: str) -> frozenset[str]:
    """The faulty parameters named by a label: ``"a+b"`` → ``{a, b}``, ``"healthy"`` → ``{}``."""
    return frozenset() if label == HEALTHY else frozenset(label.split("+"))


def located(diag: Diagnosis, truth: str) -> bool:
    """Every faulty element of ``truth`` is named by the first ``n`` suspects (``n`` faults)."""
    want = faulty_elements(truth)
    named: set[str] = set()
    for s in diag.suspects[:len(want)]:
        named |= faulty_elements(s.label)
    return want <= named


def evaluate(diagnoser, ds: xr.Dataset, name: str | None = None) -> Evaluation:
    """Score ``diagnoser`` (neural or fuzzy) on a labelled dataset.

    Besides the single-label scores, cases with several faults (labels ``a+b``) are scored by
    whether the first ``n`` suspects name all ``n`` faulty elements: a diagnoser trained on
    single faults only can locate a double fault by its two most likely suspects.
    """
    truth = [str(v) for v in ds["label"].values]
    diags = diagnoser.diagnose_dataset(ds)
    pred = [d.best.label for d in diags]
    top2 = [truth[i] in [s.label for s in d.suspects[:2]] for i, d in enumerate(diags)]
    labels = sorted(set(truth) | set(pred) | set(getattr(diagnoser, "labels", [])))
    idx = {lb: i for i, lb in enumerate(labels)}
    conf = np.zeros((len(labels), len(labels)), dtype=int)
    for t, p in zip(truth, pred, strict=True):
        conf[idx[t], idx[p]] += 1
    sev_err = [abs(d.best.severity - float(s)) for d, t, s in
               zip(diags, truth, ds["severity"].values, strict=True)
               if t != HEALTHY and d.best.label == t]
    counts = {lb: truth.count(lb) for lb in set(truth)}
    multi = [located(d, t) for d, t in zip(diags, truth, strict=True)
             if len(faulty_elements(t)) > 1]
    return Evaluation(
        name=name or getattr(diagnoser, "kind", type(diagnoser).__name__),
        n_cases=len(truth),
        accuracy=float(np.mean([p == t for p, t in zip(pred, truth, strict=True)])),
        top2_accuracy=float(np.mean(top2)),
        chance=max(counts.values()) / len(truth),
        severity_mae=float(np.mean(sev_err)) if sev_err else float("nan"),
        confusion=xr.DataArray(conf, dims=("true", "predicted"),
                               coords={"true": labels, "predicted": labels},
                               attrs={"units": "cases"}),
        n_multiple=len(multi),
        multiple_located=float(np.mean(multi)) if multi else float("nan"))


def compare(diagnosers: Mapping[str, Any] | Sequence[Any], ds: xr.Dataset) -> list[Evaluation]:
    """Evaluate several diagnosers on the same set (one :class:`Evaluation` each)."""
    items = diagnosers.items() if isinstance(diagnosers, Mapping) else [
        (getattr(d, "kind", type(d).__name__), d) for d in diagnosers]
    return [evaluate(d, ds, name) for name, d in items]


@dataclass(frozen=True)
class SplitSpread:
    """Scores of one diagnoser over several train/validation/test splits.

    The split by operating condition decides which conditions are tested; on a small dataset
    the scores swing with it.  Each tuple holds one value per split seed (same order as
    ``seeds``); the properties give the mean and the sample standard deviation (``ddof=1``,
    0 for a single seed).  ``severity_mae`` entries are NaN for a split without a located
    fault, ``multiple_located`` ones (see :class:`Evaluation`) for a split without double
    faults; the mean and standard deviation skip them.
    """

    name: str
    part: str
    seeds: tuple[int, ...]
    n_cases: tuple[int, ...]
    accuracy: tuple[float, ...]
    top2_accuracy: tuple[float, ...]
    chance: tuple[float, ...]
    severity_mae: tuple[float, ...]
    multiple_located: tuple[float, ...] = ()

    @staticmethod
    def _stats(values: Sequence[float]) -> tuple[float, float]:
        v = np.asarray([x for x in values if not math.isnan(x)], float)
        if v.size == 0:
            return float("nan"), float("nan")
        return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0

    def mean_std(self, score: str) -> tuple[float, float]:
        """``(mean, std)`` of ``"accuracy"``, ``"top2_accuracy"``, ``"chance"`` or
        ``"severity_mae"`` over the splits."""
        if score not in ("accuracy", "top2_accuracy", "chance", "severity_mae",
                         "multiple_located"):
            raise InputError(f"unknown score '{score}'; expected accuracy, top2_accuracy, "
                             "chance, severity_mae or multiple_located")
        return self._stats(getattr(self, score))

    def summary(self) -> str:
        def ms(score: str) -> str:
            m, s = self.mean_std(score)
            return f"{m:.3f} ± {s:.3f}"

        lo, hi = min(self.n_cases), max(self.n_cases)
        n = f"{lo}" if lo == hi else f"{lo}–{hi}"
        text = (f"{self.name:8s} accuracy {ms('accuracy')}  top-2 {ms('top2_accuracy')}  "
                f"chance {ms('chance')}  severity MAE {ms('severity_mae')}  "
                f"({len(self.seeds)} splits, {n} {self.part} cases each)")
        if not math.isnan(self.mean_std("multiple_located")[0]):
            text += f"; double faults located {ms('multiple_located')}"
        return text


def compare_over_splits(ds: xr.Dataset,
                        trainers: Mapping[str, Callable[[xr.Dataset], Any]],
                        seeds: Iterable[int] = range(5),
                        fractions: tuple[float, float, float] = (0.6, 0.2, 0.2),
                        part: str = "test") -> list[SplitSpread]:
    """Train and score diagnosers on several splits by operating condition.

    Parameters
    ----------
    ds : xarray.Dataset
        The whole labelled dataset.
    trainers : mapping of name to callable
        ``trainer(train_set) -> diagnoser``, e.g.
        ``{"neural": lambda t: NeuralDiagnoser(seed=0).fit(t)}``; every diagnoser is trained
        afresh on each split's ``train`` part.
    seeds : iterable of int
        Split seeds (:func:`railrig.diagnosis.split_by_condition`).
    fractions : (float, float, float)
        Train, validation and test fractions of the operating-condition groups.
    part : {"test", "validation"}
        The part that is scored.

    Returns
    -------
    list of SplitSpread
        One per trainer, in the order given.
    """
    from .dataset import split_by_condition

    if part not in ("test", "validation"):
        raise InputError(f"part must be 'test' or 'validation', got '{part}'")
    seeds = tuple(int(s) for s in seeds)
    if not seeds:
        raise InputError("compare_over_splits: give at least one split seed")
    scores: dict[str, list[Evaluation]] = {name: [] for name in trainers}
    for seed in seeds:
        parts = split_by_condition(ds, fractions, seed=seed)
        if parts[part].sizes["case"] == 0:
            raise InputError(f"split seed {seed}: the {part} part is empty; give it a "
                             "fraction > 0")
        for name, train in trainers.items():
            scores[name].append(evaluate(train(parts["train"]), parts[part], name))
    return [SplitSpread(
        name=name, part=part, seeds=seeds, n_cases=tuple(e.n_cases for e in evs),
        accuracy=tuple(e.accuracy for e in evs),
        top2_accuracy=tuple(e.top2_accuracy for e in evs),
        chance=tuple(e.chance for e in evs),
        severity_mae=tuple(e.severity_mae for e in evs),
        multiple_located=tuple(e.multiple_located for e in evs))
        for name, evs in scores.items()]


def load_diagnoser(path: str | Path):
    """Load a diagnoser saved by ``NeuralDiagnoser.save`` or ``FuzzyDiagnoser.save``."""
    from .fuzzy import FuzzyDiagnoser
    from .neural import NeuralDiagnoser

    path = Path(path)
    if not path.exists():
        raise InputError(f"diagnoser file '{path}' does not exist")
    head = path.read_bytes()[:1]
    if head == b"{":
        doc = json.loads(path.read_text(encoding="utf-8"))
        if doc.get("format") != FORMAT or doc.get("kind") != "fuzzy":
            raise InputError(f"'{path}' is not a railrig fuzzy diagnoser (format "
                             f"{doc.get('format')!r}, kind {doc.get('kind')!r})")
        return FuzzyDiagnoser.from_dict(doc)
    return NeuralDiagnoser.load(path)


def plot_confusion(evaluations: Sequence[Evaluation], path: str | Path | None = None):
    """Confusion matrices side by side (rows true, columns predicted, counts), one panel per
    evaluation, titled with accuracy and severity error; written atomically with ``path``
    (.png/.svg/.pdf).  Returns the figure."""
    from ..plotting import plt, save_figure

    evaluations = list(evaluations)
    if not evaluations:
        raise InputError("plot_confusion: give at least one evaluation")
    n = len(evaluations)
    size = max(len(e.confusion["true"]) for e in evaluations)
    fig, axes = plt.subplots(1, n, figsize=(1.2 + 0.75 * size * n + 1.0 * n, 1.6 + 0.6 * size),
                             squeeze=False)
    for ax, ev in zip(axes[0], evaluations, strict=True):
        c = ev.confusion.values
        labels = [str(v) for v in ev.confusion["true"].values]
        ax.imshow(c, cmap="Blues", vmin=0, vmax=max(1, c.max()))
        for i in range(c.shape[0]):
            for j in range(c.shape[1]):
                ax.text(j, i, str(int(c[i, j])), ha="center", va="center",
                        color="white" if c[i, j] > 0.6 * c.max() else "black", fontsize=9)
        ax.set_xticks(range(len(labels)), labels, rotation=45, ha="right", fontsize=8)
        ax.set_yticks(range(len(labels)), labels, fontsize=8)
        ax.set_xlabel("predicted")
        ax.set_ylabel("true")
        sev = "n/a" if ev.severity_mae != ev.severity_mae else f"{ev.severity_mae:.3f}"
        double = (f"\ndouble faults located {ev.multiple_located:.2f} ({ev.n_multiple} cases)"
                  if ev.n_multiple else "")
        ax.set_title(f"{ev.name}: accuracy {ev.accuracy:.2f} (chance {ev.chance:.2f})\n"
                     f"severity MAE {sev}, {ev.n_cases} cases{double}", fontsize=9)
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path)
    return fig


class RecordingDiagnoser:
    """What both diagnosers share: diagnose a whole dataset or a recording through their own
    ``_rank_many`` / ``rank`` (features named ``feature_names``, built by ``feature_set``)."""

    feature_names: list[str]
    feature_set: dict
    #: distance test for answers outside the candidate set
    #: (:class:`railrig.diagnosis.novelty.NoveltyTest`), set by
    #: :func:`railrig.diagnosis.protocol.cross_fit`; None: every answer is "known"
    novelty = None

    def diagnose_dataset(self, ds: xr.Dataset) -> list[Diagnosis]:
        """One diagnosis per case of a dataset with the same features."""
        if [str(v) for v in ds["feature"].values] != self.feature_names:
            raise InputError(f"the dataset's features differ from those the diagnoser was "
                             f"{self._built}")
        return self._flagged(ds["features"].values, ds["payload_kg"].values,
                             ds["speed_m_s"].values)

    def _flagged(self, F, payload, speed) -> list[Diagnosis]:
        """``_rank_many``, then the novelty test of each answer (if the diagnoser has one)."""
        F = np.atleast_2d(np.asarray(F, float))
        payload, speed = np.atleast_1d(payload), np.atleast_1d(speed)
        diags = self._rank_many(F, payload, speed)
        if self.novelty is None:
            return diags
        unknown, ratio = self.novelty.unknown(F, payload, speed, [d.best.label for d in diags])
        return [Diagnosis(d.suspects, d.diagnoser, bool(u), float(r))
                for d, u, r in zip(diags, unknown, ratio, strict=True)]

    def diagnose_recording(self, recording: xr.Dataset, *, payload_kg: float,
                           speed_m_s: float, nperseg: int | None = None) -> Diagnosis:
        """Features of a recording (measured or simulated), then ``rank``."""
        from .features import FeatureSet, features_from_recording

        fs = FeatureSet.from_dict(self.feature_set)
        feats = features_from_recording(recording, fs, nperseg=nperseg)
        if len(feats.values) != len(self.feature_names):
            raise InputError(f"expected {len(self.feature_names)} features, got "
                             f"{len(feats.values)}")
        return self._flagged(feats.values, np.array([float(payload_kg)]),
                             np.array([float(speed_m_s)]))[0]

