"""Neural-network diagnoser: which element is faulty (classification) and how badly
(regression), with scikit-learn multi-layer perceptrons, seeded and reproducible.

Classifier
    Inputs are the feature vector and the known operating condition (payload in 10 t, speed in
    50 m/s — both are set on the stand), standardised (``StandardScaler`` in a ``Pipeline``).
    Its class probabilities are the suspects' confidences.

Severity regressors
    One small MLP per fault label (not one for all labels): the same features move in a
    different pattern for each element, and one network over all of them has to learn that
    pattern as well as the size.  Their inputs are the *deviations from normal behaviour*:
    every feature minus its healthy baseline, a least-squares fit in ``1, p, v`` over the
    healthy training cases (the features are log10 band energies and transmissibilities, so
    payload and speed shift them roughly linearly), plus ``p, v``; then standardised.
    The target is ``ln(factor)`` (a lost fraction ``s`` has ``factor = 1 − s``): the features
    are close to linear in the logarithm of a parameter, not in its loss.  Each regressor
    learns from its label's faulty cases and the healthy ones (``ln 1 = 0`` anchors the
    intact end).  Scored by :func:`~railrig.diagnosis.evaluate` on held-out operating
    conditions (mean ± std over five split seeds), this took the severity error from
    0.105 ± 0.017 (one MLP (64, 32) for all labels on the raw inputs; predicting the training
    mean gives 0.103) to 0.085 ± 0.011 on the 10-condition example dataset of
    docs/diagnosis-and-sweeps.md, and from 0.062 ± 0.009 to 0.046 ± 0.014 on a 30-condition one
    (mean predictor 0.110): more operating conditions help more than any regressor choice.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ..errors import InputError
from .evaluation import FORMAT, Diagnosis, RecordingDiagnoser, Suspect, temper
from .faults import HEALTHY

__all__ = ["NeuralDiagnoser"]


def _condition(payload_kg: np.ndarray, speed_m_s: np.ndarray) -> np.ndarray:
    return np.column_stack([np.atleast_1d(np.asarray(payload_kg, float)) / 1e4,
                            np.atleast_1d(np.asarray(speed_m_s, float)) / 50.0])


def _inputs(features: np.ndarray, payload_kg: np.ndarray, speed_m_s: np.ndarray) -> np.ndarray:
    f = np.atleast_2d(np.asarray(features, float))
    return np.hstack([f, _condition(payload_kg, speed_m_s)])


def _design(payload_kg: np.ndarray, speed_m_s: np.ndarray) -> np.ndarray:
    c = _condition(payload_kg, speed_m_s)
    return np.column_stack([np.ones(len(c)), c])


MIN_SEVERITY_CASES = 3  # fewer faulty cases of a label: its severity is their mean


class NeuralDiagnoser(RecordingDiagnoser):
    """MLP classifier (faulty element) + one small MLP regressor per fault label (severity).

    Parameters
    ----------
    hidden : tuple of int
        Hidden-layer sizes of both networks.
    alpha : float
        L2 penalty of the classifier.
    severity_alpha : float
        L2 penalty of the severity regressors (strong: each learns from a few cases; 1.0
        against 10 or 1e-3 was best on the example datasets).
    severity_hidden : tuple of int
        Hidden-layer sizes of each severity regressor (small: few cases per label).
    seed : int
        ``random_state`` of both networks (same data, same seed → same diagnoser).
    max_iter : int
        Upper bound on training epochs (L-BFGS iterations).
    n_members : int
        Classifiers in the ensemble (seeds ``seed … seed + n_members − 1``, probabilities
        averaged: soft voting).  An ensemble's confidences are better calibrated than one
        network's, which tends to put all its probability on one class.
    temperature : float
        Calibration temperature ``T`` of the confidences, ``p ∝ p_raw^(1/T)``
        (:func:`railrig.diagnosis.calibrate`); 1 = as trained.
    """

    kind = "neural"
    _built = "trained on"

    def __init__(self, hidden: tuple[int, ...] = (64, 32), alpha: float = 1e-3, seed: int = 0,
                 max_iter: int = 2000, severity_alpha: float = 1.0,
                 severity_hidden: tuple[int, ...] = (16,), n_members: int = 1,
                 temperature: float = 1.0):
        self.hidden = tuple(int(h) for h in hidden)
        self.alpha = float(alpha)
        self.severity_alpha = float(severity_alpha)
        self.severity_hidden = tuple(int(h) for h in severity_hidden)
        self.seed = int(seed)
        self.max_iter = int(max_iter)
        self.n_members = int(n_members)
        self.temperature = float(temperature)
        self.classifier: Any = None
        self.regressors: dict[str, Any] = {}  # label -> Pipeline, or float (mean ln factor)
        self.baseline: np.ndarray | None = None  # (3, n_features): healthy features in 1, p, v
        self.feature_names: list[str] = []
        self.feature_set: dict[str, Any] | None = None
        self.labels: list[str] = []

    def fit(self, train: xr.Dataset) -> NeuralDiagnoser:
        """Train on a labelled dataset (see :mod:`railrig.diagnosis.dataset`)."""
        import warnings

        from sklearn.exceptions import ConvergenceWarning
        from sklearn.neural_network import MLPClassifier, MLPRegressor
        from sklearn.pipeline import make_pipeline
        from sklearn.preprocessing import StandardScaler

        from .dataset import card_of

        X = _inputs(train["features"].values, train["payload_kg"].values,
                    train["speed_m_s"].values)
        y = np.array([str(v) for v in train["label"].values])
        if len(set(y)) < 2:
            raise InputError("training set needs at least two labels")
        self.feature_names = [str(v) for v in train["feature"].values]
        self.feature_set = card_of(train)["feature_set"]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)  # max_iter bounds the work
            members = [(f"m{k}", make_pipeline(StandardScaler(), MLPClassifier(
                hidden_layer_sizes=self.hidden, alpha=self.alpha, solver="lbfgs",
                max_iter=self.max_iter, random_state=self.seed + k)))
                for k in range(max(self.n_members, 1))]
            if len(members) == 1:
                self.classifier = members[0][1].fit(X, y)
            else:
                from sklearn.ensemble import VotingClassifier

                self.classifier = VotingClassifier(members, voting="soft").fit(X, y)
            healthy = y == HEALTHY
            if healthy.sum() >= 3:
                self.baseline, *_ = np.linalg.lstsq(
                    _design(train["payload_kg"].values[healthy],
                            train["speed_m_s"].values[healthy]),
                    train["features"].values[healthy], rcond=None)
            else:  # no normal behaviour to learn: deviations from zero
                self.baseline = np.zeros((3, len(self.feature_names)))
            R = self._deviations(train["features"].values, train["payload_kg"].values,
                                 train["speed_m_s"].values)
            target = np.log(np.asarray(train["factor"].values, float))
            self.regressors = {}
            for label in sorted(set(y) - {HEALTHY}):
                mine = y == label
                if mine.sum() < MIN_SEVERITY_CASES:
                    self.regressors[label] = float(target[mine].mean())
                    continue
                use = mine | healthy
                self.regressors[label] = make_pipeline(StandardScaler(), MLPRegressor(
                    hidden_layer_sizes=self.severity_hidden, alpha=self.severity_alpha,
                    solver="lbfgs", max_iter=self.max_iter, random_state=self.seed)).fit(
                    R[use], target[use])
        self.labels = [str(c) for c in self.classifier.classes_]
        return self

    def _deviations(self, F: np.ndarray, payload: np.ndarray, speed: np.ndarray) -> np.ndarray:
        """Features minus their healthy baseline at ``(p, v)``, then ``p, v``."""
        F = np.atleast_2d(np.asarray(F, float))
        return np.hstack([F - _design(payload, speed) @ self.baseline,
                          _condition(payload, speed)])

    def severities(self, F: np.ndarray, payload: np.ndarray, speed: np.ndarray
                   ) -> dict[str, np.ndarray]:
        """Estimated lost fraction (0–1) of each fault label, if that label were the fault,
        shape (n_cases,) each."""
        self._check()
        R = self._deviations(F, payload, speed)
        out = {}
        for label, reg in self.regressors.items():
            ln_f = np.full(len(R), reg) if isinstance(reg, float) else reg.predict(R)
            out[label] = np.clip(1.0 - np.exp(ln_f), 0.0, 1.0)
        return out

    def log_confidences(self, ds: xr.Dataset) -> tuple[np.ndarray, list[str]]:
        """Untempered log confidences (cases × :attr:`labels`)."""
        self._check()
        X = _inputs(ds["features"].values, ds["payload_kg"].values, ds["speed_m_s"].values)
        P = self.classifier.predict_proba(X)
        return np.log(np.maximum(P, 1e-300)), list(self.labels)

    def _check(self) -> None:
        if self.classifier is None:
            raise InputError("the neural diagnoser is not trained; call fit() or load one")

    def rank(self, features: np.ndarray, payload_kg: float, speed_m_s: float) -> Diagnosis:
        """Ranked suspects for one feature vector under a known operating condition."""
        return self._rank_many(np.atleast_2d(features), np.array([payload_kg]),
                               np.array([speed_m_s]))[0]

    def _rank_many(self, F: np.ndarray, payload: np.ndarray, speed: np.ndarray
                   ) -> list[Diagnosis]:
        self._check()
        X = _inputs(F, payload, speed)
        if X.shape[1] != len(self.feature_names) + 2:
            raise InputError(f"expected {len(self.feature_names)} features, got "
                             f"{X.shape[1] - 2}")
        P = temper(self.classifier.predict_proba(X), self.temperature)
        sev = self.severities(F, payload, speed)
        out = []
        for k, p in enumerate(P):
            order = np.argsort(-p, kind="stable")
            out.append(Diagnosis(tuple(
                Suspect(self.labels[i], float(p[i]), 0.0 if self.labels[i] == HEALTHY
                        else float(sev[self.labels[i]][k])) for i in order), self.kind))
        return out

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path) -> None:
        """Pickle the trained diagnoser atomically, with format and library versions."""
        import sklearn

        from .. import __version__
        from ..io import atomic_write_bytes

        self._check()
        doc = {"format": FORMAT, "kind": self.kind, "railrig": __version__,
               "sklearn": sklearn.__version__, "hidden": self.hidden, "alpha": self.alpha,
               "seed": self.seed, "max_iter": self.max_iter,
               "severity_alpha": self.severity_alpha,
               "severity_hidden": self.severity_hidden, "classifier": self.classifier,
               "n_members": self.n_members, "temperature": self.temperature,
               "regressors": self.regressors, "baseline": self.baseline,
               "feature_names": self.feature_names,
               "feature_set": self.feature_set, "labels": self.labels,
               "novelty": None if self.novelty is None else self.novelty.to_dict()}
        atomic_write_bytes(path, pickle.dumps(doc, protocol=pickle.HIGHEST_PROTOCOL))

    @classmethod
    def load(cls, path: str | Path) -> NeuralDiagnoser:
        """Load a diagnoser saved by :meth:`save`; refuse another format or scikit-learn
        version (pickled estimators are only valid with the version that wrote them).

        Only load files you trust: unpickling can run code.
        """
        import sklearn

        try:
            doc = pickle.loads(Path(path).read_bytes())
        except Exception as err:  # noqa: BLE001
            raise InputError(f"'{path}' is not a railrig diagnoser file: {err}") from err
        if not isinstance(doc, dict) or doc.get("format") != FORMAT or doc.get("kind") != "neural":
            raise InputError(f"'{path}' is not a railrig neural diagnoser")
        if doc["sklearn"] != sklearn.__version__:
            raise InputError(f"diagnoser '{path}' was saved with scikit-learn {doc['sklearn']}; "
                             f"this is {sklearn.__version__}: retrain it")
        if "regressors" not in doc:
            raise InputError(f"diagnoser '{path}' was saved by an older railrig (one severity "
                             "regressor for all labels): retrain it")
        out = cls(doc["hidden"], doc["alpha"], doc["seed"], doc["max_iter"],
                  doc["severity_alpha"], doc["severity_hidden"], doc.get("n_members", 1),
                  doc.get("temperature", 1.0))
        out.classifier, out.regressors = doc["classifier"], doc["regressors"]
        out.baseline = doc["baseline"]
        out.feature_names, out.feature_set = doc["feature_names"], doc["feature_set"]
        out.labels = doc["labels"]
        if doc.get("novelty") is not None:
            from .novelty import NoveltyTest

            out.novelty = NoveltyTest.from_dict(doc["novelty"])
        return out
