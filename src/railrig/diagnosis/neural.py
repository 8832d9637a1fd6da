"""Neural-network diagnoser: which element is faulty (classification) and how badly
(regression), with scikit-learn multi-layer perceptrons, seeded and reproducible.

Classifier
    Inputs are the feature vector and the known operating condition (payload in 10 t, speed in
    50 m/s — both are set on the stand), standardised (``StandardScaler`` in a ``Pipeline``).
    Its class probabilities are the suspects' confidences.

Element outputs (``output="elements"``)
    A softmax over fault classes can only name classes it was trained on, and it gives a
    class all of its probability when the features match that class well: on a double fault
    ``a + b`` whose ``a`` dominates the features, the second suspect is then an unrelated
    element with confidence near 0.  With ``output="elements"`` the network has one logistic
    output per candidate element instead, ``s_e = P(element e is faulty | x)``, trained with
    the summed binary cross-entropy on indicator targets (a single fault ``a``: ``y_a = 1``,
    a double fault ``a + b``: ``y_a = y_b = 1``, healthy: all 0).  This is *binary
    relevance* (M.-L. Zhang, Z.-H. Zhou, "A review on multi-label learning algorithms", IEEE
    Trans. Knowledge and Data Engineering 26(8), 2014, 1819–1837: one binary problem per
    label), the binary problems sharing one hidden layer (scikit-learn's ``MLPClassifier``
    on an indicator matrix: logistic outputs, summed binary cross-entropy): each
    output learns "is this element faulty, whatever else is", so a pair never seen in
    training is scored through its two elements, each of which was seen faulty alone and
    with other partners.  Binary relevance ignores correlations between the labels (the
    review's main criticism of it), which here is what lets it generalise to unseen pairs.
    The ensemble averages ``s_e`` over its members.  The hypotheses
    "healthy", every single element and every pair of elements get the log score of the
    binary-relevance joint with the outputs independent,
    ``ln P(H) = Σ_{e∈H} ln s_e + Σ_{e∉H} ln(1 − s_e)``, normalised over those hypotheses
    (the best hypothesis is the set ``{e : s_e > ½}`` when it has at most two elements, the
    prediction of binary relevance); these are the confidences, tempered like the classes'
    ones.  A single-fault answer names one element, a double-fault answer ``a+b`` names
    both.  To learn pairs, the training set holds double faults (``--pair``; a seeded random
    subset of all pairs), and ``superpose=True`` adds pairs made from the single faults of
    each operating condition (:func:`superposed_pairs`): with them the outputs of weak
    elements (the coach's primary dampers, 8–9 σ) stay alive beside a strong fault
    (35–70 σ), which the exact pair part alone did not teach (docs/diagnosis-and-sweeps.md
    §6: the coach's held-out pairs 0.55 / 0.45 → 0.90 / 0.90 top-2).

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
from .evaluation import FORMAT, Diagnosis, RecordingDiagnoser, Suspect, faulty_elements, temper
from .faults import HEALTHY

__all__ = ["NeuralDiagnoser", "OUTPUTS", "ALPHA", "element_hypotheses", "hypothesis_confidences",
           "superposed_pairs"]

OUTPUTS = ("classes", "elements")  # softmax over fault labels, or one logistic per element
#: default L2 penalty of the classifier per output.  The element outputs need the stronger
#: one: with 1e-3 their logistic outputs saturate at 0 or 1, the members of an ensemble
#: disagree on pairs not trained on, and on the small exact-feature set of the tests the
#: unseen pairs were named in 0.53 of the cases and single faults in 0.89 (top-1), against
#: 0.69 and 1.00 with 0.1 and 0.67 and 1.00 with 1.0
ALPHA = {"classes": 1e-3, "elements": 0.1}
PROBABILITY_FLOOR = 1e-15  # element probabilities are kept in [f, 1 - f]: |log-odds| <= 34.5


def _condition(payload_kg: np.ndarray, speed_m_s: np.ndarray) -> np.ndarray:
    return np.column_stack([np.atleast_1d(np.asarray(payload_kg, float)) / 1e4,
                            np.atleast_1d(np.asarray(speed_m_s, float)) / 50.0])


def _inputs(features: np.ndarray, payload_kg: np.ndarray, speed_m_s: np.ndarray) -> np.ndarray:
    f = np.atleast_2d(np.asarray(features, float))
    return np.hstack([f, _condition(payload_kg, speed_m_s)])


def _design(payload_kg: np.ndarray, speed_m_s: np.ndarray) -> np.ndarray:
    c = _condition(payload_kg, speed_m_s)
    return np.column_stack([np.ones(len(c)), c])


def element_hypotheses(elements: list[str], trained: set[str] | frozenset[str] = frozenset()
                       ) -> list[str]:
    """The suspects of the element outputs: ``healthy``, every element, every pair ``a+b``
    (in the order of ``elements``; a pair is named as in ``trained``, the training set's
    labels, where that set holds it)."""
    seen = {faulty_elements(t): t for t in trained if len(faulty_elements(t)) == 2}
    pairs = [seen.get(frozenset((a, b)), f"{a}+{b}")
             for i, a in enumerate(elements) for b in elements[i + 1:]]
    return [HEALTHY, *elements, *pairs]


def hypothesis_confidences(element_p: np.ndarray) -> np.ndarray:
    """Confidences of the hypotheses of :func:`element_hypotheses` from the probabilities
    ``s_e`` that each element is faulty (cases × elements, in ``(0, 1)``): the joint of
    independent outputs, ``ln P(H) = Σ_{e∈H} ln s_e + Σ_{e∉H} ln(1 − s_e)``, normalised
    over healthy, the single elements and the pairs.  The common term ``Σ_e ln(1 − s_e)``
    cancels, leaving the sum of the log-odds ``ln s_e − ln(1 − s_e)`` of H's elements.

    Returns
    -------
    numpy.ndarray
        (cases × (1 + n + n(n − 1)/2)), rows summing to 1.
    """
    S = np.atleast_2d(np.asarray(element_p, float))
    logit = np.log(S) - np.log1p(-S)
    i, j = np.triu_indices(S.shape[1], k=1)
    score = np.hstack([np.zeros((len(S), 1)), logit, logit[:, i] + logit[:, j]])
    score -= score.max(axis=1, keepdims=True)
    Q = np.exp(score)
    return Q / Q.sum(axis=1, keepdims=True)


def superposed_pairs(train: xr.Dataset, per_group: int | None = None, *,
                     exclude: set[frozenset[str]] | frozenset[frozenset[str]] = frozenset(),
                     seed: int = 0) -> tuple[np.ndarray, list[str], np.ndarray, np.ndarray]:
    """Double-fault cases made from the single faults of a training set by superposition.

    Within one operating-condition group every case shares the condition's scatter draws
    (tolerances, drift, payload, speed, sensor gains), so ``x_a − x̄_h`` is the shift of
    element ``a``'s fault under that condition (``x̄_h`` the mean of the group's healthy
    cases).  To first order in the parameters the shifts of two faults add (the first-order
    Taylor term of the features in the parameter vector is linear), so
    ``x_ab ≈ x̄_h + (x_a − x̄_h) + (x_b − x̄_h) = x_a + x_b − x̄_h``; the random error of such
    a case has ``2 + 1/n_h`` times the variance of a recorded one.  On the coach's random
    test (exact features, 50 % + 50 % lost, docs/diagnosis-and-sweeps.md §6) the
    second-order remainder ``‖s_ab − s_a − s_b‖`` is small against the weaker fault's own
    shift ``‖s_b‖`` (both in units of the healthy scatter).

    Parameters
    ----------
    train : xarray.Dataset
        A labelled dataset with healthy cases and single faults in the same groups.
    per_group : int, optional
        Pairs drawn per group (default: as many as the group's single-fault cases).  Each
        draw is a pair of two different elements chosen uniformly among the pairs the group
        can make (never one in ``exclude``), then one case of each element.
    exclude : set of frozenset of str
        Pairs (as sets of element labels) never made, e.g. the held-out pairs.
    seed : int
        Seed of the draws.

    Returns
    -------
    (features, labels, payload_kg, speed_m_s)
        Arrays of the made cases (labels ``"a+b"`` in the training set's element order).
    """
    labels = np.array([str(v) for v in train["label"].values])
    groups = train["group"].values
    X = np.asarray(train["features"].values, float)
    rng = np.random.default_rng([int(seed), 23])
    out_x, out_l, out_p, out_v = [], [], [], []
    for g in np.unique(groups):
        rows = np.flatnonzero(groups == g)
        healthy = rows[labels[rows] == HEALTHY]
        single = {}
        for k in rows:
            if len(faulty_elements(labels[k])) == 1:
                single.setdefault(labels[k], []).append(k)
        if not len(healthy) or len(single) < 2:
            continue
        names = sorted(single)
        pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]
                 if frozenset((a, b)) not in exclude]
        if not pairs:
            continue
        n = sum(len(v) for v in single.values()) if per_group is None else int(per_group)
        ref = X[healthy].mean(axis=0)
        for j in rng.integers(0, len(pairs), n):
            a, b = pairs[j]
            ka, kb = rng.choice(single[a]), rng.choice(single[b])
            out_x.append(X[ka] + X[kb] - ref)
            out_l.append(f"{a}+{b}")
            out_p.append(float(train["payload_kg"].values[ka]))
            out_v.append(float(train["speed_m_s"].values[ka]))
    width = X.shape[1]
    return (np.array(out_x).reshape(-1, width), out_l, np.array(out_p), np.array(out_v))


MIN_SEVERITY_CASES = 3  # fewer faulty cases of a label: its severity is their mean


class NeuralDiagnoser(RecordingDiagnoser):
    """MLP classifier (faulty element) + one small MLP regressor per fault label (severity).

    Parameters
    ----------
    hidden : tuple of int
        Hidden-layer sizes of both networks.
    alpha : float, optional
        L2 penalty of the classifier; default :data:`ALPHA` of the ``output``.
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
    output : {"classes", "elements"}
        ``"classes"``: a softmax over the training set's labels (a double fault is a class of
        its own, known only if it was trained).  ``"elements"``: one logistic output per
        candidate element (binary relevance, see the module docstring); the suspects are
        ``healthy``, every element and every pair of elements.
    superpose : bool
        ``output="elements"``: add double faults made by superposing the training set's
        single faults within each operating condition (:func:`superposed_pairs`, as many
        per group as the group has single faults) to the classifier's training cases.
    exclude_pairs : iterable of str, optional
        Pairs (labels ``"a+b"``) never made by superposition, e.g. those of held-out sets.
    """

    kind = "neural"
    _built = "trained on"

    def __init__(self, hidden: tuple[int, ...] = (64, 32), alpha: float | None = None,
                 seed: int = 0,
                 max_iter: int = 2000, severity_alpha: float = 1.0,
                 severity_hidden: tuple[int, ...] = (16,), n_members: int = 1,
                 temperature: float = 1.0, output: str = "classes", superpose: bool = False,
                 exclude_pairs=()):
        if output not in OUTPUTS:
            raise InputError(f"output must be one of {', '.join(OUTPUTS)}, got {output!r}")
        if superpose and output != "elements":
            raise InputError("superposed pairs need output='elements' (a softmax over classes "
                             "cannot name the pairs it was not trained on)")
        self.superpose = bool(superpose)
        self.exclude_pairs = sorted({"+".join(sorted(faulty_elements(str(p))))
                                     for p in exclude_pairs})
        self.hidden = tuple(int(h) for h in hidden)
        self.alpha = float(ALPHA[output] if alpha is None else alpha)
        self.severity_alpha = float(severity_alpha)
        self.severity_hidden = tuple(int(h) for h in severity_hidden)
        self.seed = int(seed)
        self.max_iter = int(max_iter)
        self.n_members = int(n_members)
        self.temperature = float(temperature)
        self.output = output
        self.classifier: Any = None  # a Pipeline / VotingClassifier, or a list of Pipelines
        self.elements: list[str] = []  # output="elements": the candidate elements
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
            if self.output == "elements":
                self.elements = sorted(set().union(*(faulty_elements(t) for t in y)))
                if len(self.elements) < 2:
                    raise InputError("element outputs need faults of at least two elements "
                                     f"in the training set, got {self.elements or 'none'}")
                Y = np.array([[e in faulty_elements(t) for e in self.elements] for t in y],
                             dtype=int)
                if (Y.sum(axis=0) == len(y)).any():
                    raise InputError("training set: an element is faulty in every case; "
                                     "give healthy cases and other faults too")
                if self.superpose:
                    Fs, ls, ps, vs = superposed_pairs(
                        train, exclude={faulty_elements(p) for p in self.exclude_pairs},
                        seed=self.seed)
                    if not ls:
                        raise InputError("superposed pairs need healthy cases and single "
                                         "faults of two elements in one operating condition")
                    X = np.vstack([X, _inputs(Fs, ps, vs)])
                    Y = np.vstack([Y, [[e in faulty_elements(t) for e in self.elements]
                                       for t in ls]])
                self.classifier = [m.fit(X, Y) for _, m in members]
            elif len(members) == 1:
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
            severity_labels = sorted(set(y) - {HEALTHY})
            if self.output == "elements":  # one regressor per element, from its single faults
                severity_labels = [e for e in self.elements if (y == e).any()]
            for label in severity_labels:
                mine = y == label
                if mine.sum() < MIN_SEVERITY_CASES:
                    self.regressors[label] = float(target[mine].mean())
                    continue
                use = mine | healthy
                self.regressors[label] = make_pipeline(StandardScaler(), MLPRegressor(
                    hidden_layer_sizes=self.severity_hidden, alpha=self.severity_alpha,
                    solver="lbfgs", max_iter=self.max_iter, random_state=self.seed)).fit(
                    R[use], target[use])
        if self.output == "elements":
            self.labels = element_hypotheses(self.elements, set(y))
        else:
            self.labels = [str(c) for c in self.classifier.classes_]
        return self

    def element_probabilities(self, ds: xr.Dataset) -> xr.DataArray:
        """``output="elements"``: the ensemble's ``P(element faulty)``, dims
        ``("case", "element")`` (dimensionless, 0–1; they need not sum to 1)."""
        self._check()
        if self.output != "elements":
            raise InputError("element_probabilities needs a diagnoser with output='elements'")
        X = _inputs(ds["features"].values, ds["payload_kg"].values, ds["speed_m_s"].values)
        return xr.DataArray(self._element_p(X), dims=("case", "element"),
                            coords={"element": list(self.elements)}, attrs={"units": "1"})

    def _element_p(self, X: np.ndarray) -> np.ndarray:
        P = np.mean([m.predict_proba(X) for m in self.classifier], axis=0)
        return np.clip(P.reshape(len(X), len(self.elements)), PROBABILITY_FLOOR,
                       1.0 - PROBABILITY_FLOOR)

    def _probabilities(self, X: np.ndarray) -> np.ndarray:
        """Untempered confidences (cases × :attr:`labels`), summing to 1 per case."""
        if self.output != "elements":
            return self.classifier.predict_proba(X)
        return hypothesis_confidences(self._element_p(X))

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
        P = self._probabilities(X)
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
        P = temper(self._probabilities(X), self.temperature)
        sev = self.severities(F, payload, speed)
        # output="elements": a pair's severity is its first element's, as if that element
        # were the only fault (the fuzzy pair rules report theirs the same way)
        first = [lb if lb in sev else lb.split("+")[0] for lb in self.labels]
        out = []
        for k, p in enumerate(P):
            order = np.argsort(-p, kind="stable")
            out.append(Diagnosis(tuple(
                Suspect(self.labels[i], float(p[i]), 0.0 if self.labels[i] == HEALTHY
                        else float(sev[first[i]][k]) if first[i] in sev else float("nan"))
                for i in order), self.kind))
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
               "output": self.output, "elements": self.elements,
               "superpose": self.superpose, "exclude_pairs": self.exclude_pairs,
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
                  doc.get("temperature", 1.0), doc.get("output", "classes"),
                  doc.get("superpose", False), doc.get("exclude_pairs", ()))
        out.elements = list(doc.get("elements", []))
        out.classifier, out.regressors = doc["classifier"], doc["regressors"]
        out.baseline = doc["baseline"]
        out.feature_names, out.feature_set = doc["feature_names"], doc["feature_set"]
        out.labels = doc["labels"]
        if doc.get("novelty") is not None:
            from .novelty import NoveltyTest

            out.novelty = NoveltyTest.from_dict(doc["novelty"])
        return out
