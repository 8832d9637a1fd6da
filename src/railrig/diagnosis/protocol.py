"""Evaluation protocol on held-out sets: calibration, top-k location accuracy, severity error,
confusion, reliability, an "unknown" outcome and faults the sensors cannot tell apart.

The protocol
------------
1. The diagnosers are trained on one dataset (one seed family, its own parameter scatter) and
   scored on *held-out* datasets made with other seeds, other scatter (tolerance classes,
   damper drift, sensor gain errors), other severities than the training range, and double
   faults not seen in training.  Held-out sets are passed in, never split from the training
   set.
2. **Calibration.**  The operating-condition groups of the training set are split
   (:func:`railrig.diagnosis.split_by_condition`); the diagnosers are trained on one part and
   the temperature ``T`` of their confidences (:func:`railrig.diagnosis.evaluation.temper`) is
   fitted on the other by minimising the negative log-likelihood of the true labels
   (:func:`calibrate`, Guo et al., ICML 2017, §4.2).  Then they are trained again on the
   whole training set and keep ``T``.
3. **Scores** per held-out set (:func:`score`): top-1 and top-3 location accuracy of single
   faults, severity error (mean absolute lost fraction over the located faults), top-2
   location of double faults (the first two suspects name both elements), the confusion
   matrix, the expected calibration error with its reliability table (10 equal-width
   confidence bins; ECE = ``Σ_b (n_b/N) |acc_b − conf_b|``, M. P. Naeini, G. Cooper,
   M. Hauskrecht, AAAI 2015, eq. 1), the largest confidence given to a wrong answer, and the
   fraction of answers ``unknown`` (best confidence below ``unknown_below``).
4. **Indistinguishable faults** (:func:`distinguishability`): from the model, each
   candidate's feature shift at half its value, in units of the healthy scatter σ
   (``s_e = Δx/σ``, the fuzzy diagnoser's sensitivities).  A candidate with ``‖s_e‖ < 3`` is
   *undetectable* (its whole pattern is within the scatter: it groups with ``healthy``); two
   candidates are *indistinguishable* when ``min_α≥0 ‖s_a − α s_b‖ < 3`` in both directions
   (one fault at some severity produces the other's pattern to within the scatter).  A
   prediction inside the truth's group is counted apart (``indistinguishable``), not as a
   miss, and the groups are printed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import xarray as xr

from ..errors import InputError, ModelError
from .evaluation import Diagnosis, faulty_elements
from .faults import HEALTHY

__all__ = ["calibrate", "expected_calibration_error", "distinguishability", "score",
           "HeldOutScore", "run_protocol", "ProtocolResult", "plot_reliability",
           "DISTINGUISH_SIGMAS"]

DISTINGUISH_SIGMAS = 3.0  # pattern distance (in σ) below which two faults look alike


def _softmax(logit: np.ndarray, temperature: float) -> np.ndarray:
    z = np.asarray(logit, float) / float(temperature)
    z = z - np.max(z, axis=1, keepdims=True)
    q = np.exp(z)
    return q / q.sum(axis=1, keepdims=True)


def calibrate(diagnoser, ds: xr.Dataset) -> float:
    """Fit the temperature of ``diagnoser``'s confidences on ``ds`` (a calibration set of
    conditions it was not trained on) by minimising the negative log-likelihood of the true
    labels; sets ``diagnoser.temperature`` and returns it.  Cases whose label the diagnoser
    does not know are left out."""
    from scipy.optimize import minimize_scalar

    L, labels = diagnoser.log_confidences(ds)
    truth = [str(v) for v in ds["label"].values]
    rows = [k for k, t in enumerate(truth) if t in labels]
    if not rows:
        raise ModelError("calibration set has no case with a label the diagnoser knows")
    cols = np.array([labels.index(truth[k]) for k in rows])
    L = L[rows]

    def nll(log_t: float) -> float:
        Q = _softmax(L, math.exp(log_t))
        return float(-np.mean(np.log(np.maximum(Q[np.arange(len(rows)), cols], 1e-300))))

    best = minimize_scalar(nll, bounds=(math.log(0.05), math.log(1e4)), method="bounded")
    diagnoser.temperature = float(math.exp(best.x))
    return diagnoser.temperature


def expected_calibration_error(confidence: np.ndarray, correct: np.ndarray, n_bins: int = 10
                               ) -> tuple[float, xr.Dataset]:
    """ECE over ``n_bins`` equal-width confidence bins and the reliability table.

    Returns
    -------
    (ece, table)
        ``table`` has dim ``bin`` with ``lower``, ``upper``, ``count``, ``confidence`` (mean
        confidence in the bin) and ``accuracy`` (fraction correct; NaN for an empty bin).
    """
    c = np.asarray(confidence, float)
    ok = np.asarray(correct, bool)
    edges = np.linspace(0.0, 1.0, n_bins + 1)
    which = np.clip(np.digitize(c, edges[1:-1], right=True), 0, n_bins - 1)
    count = np.bincount(which, minlength=n_bins)
    conf = np.full(n_bins, np.nan)
    acc = np.full(n_bins, np.nan)
    for b in range(n_bins):
        m = which == b
        if m.any():
            conf[b], acc[b] = c[m].mean(), ok[m].mean()
    ece = float(np.nansum(count / max(len(c), 1) * np.abs(acc - conf)))
    table = xr.Dataset({"lower": ("bin", edges[:-1]), "upper": ("bin", edges[1:]),
                        "count": ("bin", count), "confidence": ("bin", conf),
                        "accuracy": ("bin", acc)}, coords={"bin": np.arange(n_bins)})
    return ece, table


def distinguishability(fuzzy, *, threshold: float = DISTINGUISH_SIGMAS) -> dict[str, Any]:
    """Which candidates the features cannot tell apart, from a fitted
    :class:`~railrig.diagnosis.FuzzyDiagnoser`'s model sensitivities (see the module
    docstring, 4).

    Returns
    -------
    dict
        ``norm`` {label: ‖s_e‖}, ``undetectable`` (labels), ``groups`` {label: frozenset of
        labels it cannot be told from, itself included; ``healthy`` for undetectable ones}.
    """
    labels = [r["label"] for r in fuzzy.rules]
    smooth = np.asarray(getattr(fuzzy, "smooth", np.ones(len(fuzzy.feature_names), bool)))
    S = np.array([np.where(smooth, r["sensitivity"], 0.0) for r in fuzzy.rules])
    norm = np.linalg.norm(S, axis=1)

    def residual(a: np.ndarray, b: np.ndarray) -> float:
        bb = float(b @ b)
        alpha = max(float(a @ b) / bb, 0.0) if bb > 0 else 0.0
        return float(np.linalg.norm(a - alpha * b))

    undetectable = [lb for lb, n in zip(labels, norm, strict=True) if n < threshold]
    groups: dict[str, frozenset[str]] = {HEALTHY: frozenset({HEALTHY, *undetectable})}
    for i, a in enumerate(labels):
        if a in undetectable:
            groups[a] = groups[HEALTHY]
            continue
        same = {a}
        for j, b in enumerate(labels):
            if i != j and b not in undetectable and residual(S[i], S[j]) < threshold \
                    and residual(S[j], S[i]) < threshold:
                same.add(b)
        groups[a] = frozenset(same)
    return {"norm": dict(zip(labels, map(float, norm), strict=True)),
            "undetectable": undetectable, "groups": groups, "threshold": float(threshold)}


@dataclass(frozen=True)
class HeldOutScore:
    """One diagnoser on one held-out set (see the module docstring, 3).

    Accuracies are fractions of the single-fault (and healthy) cases; ``indistinguishable``
    counts the answers that named another member of the truth's group (not counted correct,
    not counted as a miss in ``top1_distinguishable``).
    """

    name: str
    set_name: str
    n_single: int
    top1: float
    top3: float
    top1_distinguishable: float
    indistinguishable: int
    n_double: int
    double_top2: float
    severity_mae: float
    ece: float
    reliability: xr.Dataset
    max_wrong_confidence: float
    unknown: float
    confusion: xr.DataArray
    temperature: float

    def line(self) -> str:
        dbl = (f"{self.double_top2:6.3f} ({self.n_double})" if self.n_double else
               f"{'-':>6s}     ")
        return (f"{self.set_name:18s} {self.name:7s} {self.n_single:5d} {self.top1:6.3f} "
                f"{self.top3:6.3f} {self.top1_distinguishable:6.3f} {self.indistinguishable:4d}"
                f"  {dbl:12s} {self.severity_mae:6.3f} {self.ece:6.3f} "
                f"{self.max_wrong_confidence:6.2f} {self.unknown:6.3f} {self.temperature:6.2f}")


HEADER = (f"{'held-out set':18s} {'diag.':7s} {'cases':>5s} {'top-1':>6s} {'top-3':>6s} "
          f"{'top-1*':>6s} {'ind.':>4s}  {'double top-2':12s} {'sevMAE':>6s} {'ECE':>6s} "
          f"{'maxwr':>6s} {'unkn.':>6s} {'T':>6s}")


def _in_group(pred: str, truth: str, groups: Mapping[str, frozenset[str]]) -> bool:
    return pred != truth and pred in groups.get(truth, frozenset({truth}))


def score(diagnoser, ds: xr.Dataset, name: str, set_name: str, *,
          groups: Mapping[str, frozenset[str]] | None = None,
          unknown_below: float = 0.0) -> HeldOutScore:
    """Score one diagnoser on one held-out set (see :class:`HeldOutScore`)."""
    truth = [str(v) for v in ds["label"].values]
    diags: list[Diagnosis] = diagnoser.diagnose_dataset(ds)
    groups = groups or {}
    single = [k for k, t in enumerate(truth) if len(faulty_elements(t)) <= 1]
    double = [k for k, t in enumerate(truth) if len(faulty_elements(t)) == 2]
    best = [diags[k].best for k in range(len(diags))]
    hit1 = np.array([best[k].label == truth[k] for k in single], bool)
    hit3 = np.array([truth[k] in [s.label for s in diags[k].suspects[:3]] for k in single],
                    bool)
    ind = np.array([_in_group(best[k].label, truth[k], groups) for k in single], bool)
    conf = np.array([best[k].confidence for k in single])
    ece, table = expected_calibration_error(conf, hit1)
    wrong = conf[~hit1]
    sev = [abs(best[k].severity - float(ds["severity"].values[k])) for k in single
           if truth[k] != HEALTHY and best[k].label == truth[k]]
    dbl = []
    for k in double:
        want = faulty_elements(truth[k])
        named: set[str] = set()
        for s in diags[k].suspects[:2]:
            named |= faulty_elements(s.label)
        dbl.append(want <= named)
    labels = sorted({truth[k] for k in single} | {best[k].label for k in single})
    idx = {lb: i for i, lb in enumerate(labels)}
    C = np.zeros((len(labels), len(labels)), int)
    for k in single:
        C[idx[truth[k]], idx[best[k].label]] += 1
    n_dist = int((~ind).sum())
    return HeldOutScore(
        name=name, set_name=set_name, n_single=len(single),
        top1=float(hit1.mean()) if single else float("nan"),
        top3=float(hit3.mean()) if single else float("nan"),
        top1_distinguishable=float(hit1[~ind].mean()) if n_dist else float("nan"),
        indistinguishable=int(ind.sum()), n_double=len(double),
        double_top2=float(np.mean(dbl)) if dbl else float("nan"),
        severity_mae=float(np.mean(sev)) if sev else float("nan"), ece=ece,
        reliability=table, max_wrong_confidence=float(wrong.max()) if wrong.size else 0.0,
        unknown=float(np.mean(conf < unknown_below)) if single else float("nan"),
        confusion=xr.DataArray(C, dims=("true", "predicted"),
                               coords={"true": labels, "predicted": labels},
                               attrs={"units": "cases"}),
        temperature=float(getattr(diagnoser, "temperature", 1.0)))


@dataclass(frozen=True)
class ProtocolResult:
    """Scores of every diagnoser on every held-out set, with the distinguishability groups."""

    scores: tuple[HeldOutScore, ...]
    groups: Mapping[str, frozenset[str]]
    undetectable: tuple[str, ...]
    n_train: int
    n_calibration: int
    diagnosers: Mapping[str, Any] = field(default_factory=dict)

    def table(self, confusion: bool = False) -> str:
        lines = [f"trained on {self.n_train} cases, temperature fitted on {self.n_calibration} "
                 "held-back cases of other operating conditions, then retrained on all",
                 HEADER]
        lines += [s.line() for s in self.scores]
        lines.append("top-1*: top-1 over the answers that did not name a fault the sensors "
                     "cannot tell from the true one; ind.: such answers; maxwr: largest "
                     "confidence of a wrong answer; unkn.: answers below the unknown "
                     "threshold; T: calibration temperature")
        same = sorted({tuple(sorted(g)) for lb, g in self.groups.items() if len(g) > 1})
        if same:
            lines.append("groups the model says the features cannot tell apart (pattern "
                         f"distance < {DISTINGUISH_SIGMAS:g} sigma): "
                         + "; ".join("{" + ", ".join(g) + "}" for g in same))
        else:
            lines.append("the model says every candidate is distinguishable with these features "
                         f"(pattern distances >= {DISTINGUISH_SIGMAS:g} sigma)")
        if confusion:
            for s in self.scores:
                lines.append(f"confusion, {s.name} on {s.set_name} (rows true, columns "
                             "predicted):")
                lab = [str(v) for v in s.confusion["true"].values]
                lines.append(" " * 26 + " ".join(f"{x[:10]:>10s}" for x in lab))
                for lb, row in zip(lab, s.confusion.values, strict=True):
                    lines.append(f"  {lb[:24]:24s}" + " ".join(f"{int(v):10d}" for v in row))
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        out = []
        for s in self.scores:
            d = {k: getattr(s, k) for k in ("name", "set_name", "n_single", "top1", "top3",
                                            "top1_distinguishable", "indistinguishable",
                                            "n_double", "double_top2", "severity_mae", "ece",
                                            "max_wrong_confidence", "unknown", "temperature")}
            d["reliability"] = {k: s.reliability[k].values.tolist()
                                for k in s.reliability.data_vars}
            d["confusion"] = {"labels": [str(v) for v in s.confusion["true"].values],
                              "counts": s.confusion.values.tolist()}
            out.append(d)
        return {"scores": out, "undetectable": list(self.undetectable),
                "groups": sorted({tuple(sorted(g)) for g in self.groups.values()
                                  if len(g) > 1}),
                "n_train": self.n_train, "n_calibration": self.n_calibration,
                "units": {"severity_mae": "lost fraction (1)", "ece": "1",
                          "confidence": "1"}}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "evaluation") -> ProtocolResult:
        """The result back from :meth:`to_dict` (as ``railrig evaluate --format json``
        writes it; ``null`` numbers are NaN).  The trained diagnosers are not part of it.

        Raises
        ------
        InputError
            A missing or mistyped field, named by ``source`` and its path
            (``scores[1].confusion.counts``).
        """
        def get(d, key, where, kind):
            if not isinstance(d, Mapping) or key not in d:
                raise InputError(f"{source}: {where}{key}: missing (expected the result "
                                 "'railrig evaluate --format json' writes)")
            value = d[key]
            ok = (value is None or isinstance(value, int | float)) if kind is float else \
                isinstance(value, kind) and not (kind is int and isinstance(value, bool))
            if not ok:
                raise InputError(f"{source}: {where}{key}: expected {kind.__name__}, got "
                                 f"{type(value).__name__}")
            return float("nan") if kind is float and value is None else value

        scores = []
        for k, s in enumerate(get(data, "scores", "", list)):
            w = f"scores[{k}]."
            rel = get(s, "reliability", w, dict)
            table = xr.Dataset({name: ("bin", np.array(get(rel, name, w + "reliability.", list),
                                                       dtype=float))
                                for name in ("lower", "upper", "count", "confidence",
                                             "accuracy")})
            table = table.assign(count=table["count"].astype(int)).assign_coords(
                bin=np.arange(table.sizes["bin"]))
            conf = get(s, "confusion", w, dict)
            labels = [str(v) for v in get(conf, "labels", w + "confusion.", list)]
            counts = np.array(get(conf, "counts", w + "confusion.", list), dtype=int).reshape(
                len(labels), len(labels))
            numbers = {key: get(s, key, w, float) for key in (
                "top1", "top3", "top1_distinguishable", "double_top2", "severity_mae", "ece",
                "max_wrong_confidence", "unknown", "temperature")}
            scores.append(HeldOutScore(
                name=get(s, "name", w, str), set_name=get(s, "set_name", w, str),
                n_single=get(s, "n_single", w, int), n_double=get(s, "n_double", w, int),
                indistinguishable=get(s, "indistinguishable", w, int), reliability=table,
                confusion=xr.DataArray(counts, dims=("true", "predicted"),
                                       coords={"true": labels, "predicted": labels},
                                       attrs={"units": "cases"}), **numbers))
        groups = {str(m): frozenset(map(str, g)) for g in get(data, "groups", "", list)
                  for m in g}
        return cls(tuple(scores), groups, tuple(map(str, get(data, "undetectable", "", list))),
                   get(data, "n_train", "", int), get(data, "n_calibration", "", int))


def run_protocol(train: xr.Dataset, heldout: Mapping[str, xr.Dataset], model, *,
                 trainers: Mapping[str, Callable[[xr.Dataset], Any]] | None = None,
                 calibration_fraction: float = 0.3, seed: int = 0,
                 unknown_below: float = 0.0) -> ProtocolResult:
    """Train, calibrate and score (see the module docstring).

    Parameters
    ----------
    train : xarray.Dataset
        The training set.
    heldout : mapping of name to dataset
        Held-out sets (other seeds, scatter, severities, combinations).
    model : Model
        The nominal model (fuzzy rules and distinguishability).
    trainers : mapping of name to callable, optional
        ``trainer(train_set) -> diagnoser``; default a neural ensemble of five networks and
        the fuzzy rule base.
    calibration_fraction : float
        Share of the training conditions held back to fit the temperature.
    seed : int
        Seed of that split and of the networks.
    unknown_below : float
        Best confidence below which an answer counts as ``unknown``.
    """
    from .dataset import split_by_condition
    from .fuzzy import FuzzyDiagnoser
    from .neural import NeuralDiagnoser

    if not heldout:
        raise ModelError("run_protocol: give at least one held-out set")
    if trainers is None:
        trainers = {"neural": lambda t: NeuralDiagnoser(seed=seed, n_members=5).fit(t),
                    "fuzzy": lambda t: FuzzyDiagnoser(inference="pattern").fit(t, model)}
    parts = split_by_condition(train, (1 - calibration_fraction, 0.0, calibration_fraction),
                               seed=seed)
    fitted = {}
    for name, trainer in trainers.items():
        temperature = calibrate(trainer(parts["train"]), parts["test"])
        diag = trainer(train)
        diag.temperature = temperature
        fitted[name] = diag
    fz = fitted.get("fuzzy") or FuzzyDiagnoser().fit(train, model)
    dist = distinguishability(fz)
    scores = []
    for set_name, ds in heldout.items():
        for name, diag in fitted.items():
            scores.append(score(diag, ds, name, set_name, groups=dist["groups"],
                                unknown_below=unknown_below))
    return ProtocolResult(tuple(scores), dist["groups"], tuple(dist["undetectable"]),
                          int(train.sizes["case"]), int(parts["test"].sizes["case"]),
                          fitted)


def plot_reliability(scores: Sequence[HeldOutScore], path):
    """Reliability diagrams (accuracy against confidence per bin, with the bin counts), one
    panel per diagnoser and held-out set; written atomically.  Returns the figure."""
    from ..plotting import plt, save_figure

    scores = list(scores)
    if not scores:
        raise ModelError("plot_reliability: nothing to draw")
    fig, axes = plt.subplots(1, len(scores), figsize=(2.8 * len(scores) + 0.6, 3.2),
                             squeeze=False)
    for ax, s in zip(axes[0], scores, strict=True):
        t = s.reliability
        mid = 0.5 * (t["lower"].values + t["upper"].values)
        ax.bar(mid, np.nan_to_num(t["accuracy"].values), width=0.09, color="tab:blue",
               alpha=0.7, label="accuracy")
        ax.plot([0, 1], [0, 1], "k--", lw=0.8, label="perfect calibration")
        for x, n in zip(mid, t["count"].values, strict=True):
            if n:
                ax.text(x, 0.02, str(int(n)), ha="center", fontsize=6, color="white")
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_xlabel("confidence")
        ax.set_ylabel("accuracy")
        ax.set_title(f"{s.name}, {s.set_name}\nECE {s.ece:.3f}, T {s.temperature:.2f}",
                     fontsize=8)
    axes[0][0].legend(fontsize=6, loc="upper left")
    fig.tight_layout()
    save_figure(fig, path)
    return fig
