"""An "unknown / not in the candidate set" outcome: a distance test of the feature vector
against the training distribution of the class a diagnoser names.

The test
--------
For every training class ``c`` (``healthy`` and each candidate fault) the features are
standardised (``u = (x − mean) / sd`` over the whole training set), their dependence on the
known operating condition is removed by a least-squares fit in ``1, p, v`` over the class's
cases (payload ``p`` in 10 t, speed ``v`` in 50 m/s, as in the diagnosers' baselines), and the
covariance ``Σ_c`` of the residuals ``r`` is estimated with Ledoit–Wolf shrinkage towards a
scaled identity (O. Ledoit, M. Wolf, "A well-conditioned estimator for large-dimensional
covariance matrices", J. Multivariate Analysis 88 (2004) 365–411, eq. 14; a class has
fewer cases than features, so the sample covariance is singular).  A case that the diagnoser
assigns to class ``c`` gets the Mahalanobis distance

    d = sqrt( (r − μ_c)ᵀ Σ_c⁻¹ (r − μ_c) )

to that class (P. C. Mahalanobis, Proc. Nat. Inst. Sci. India 2 (1936) 49–55).  A label the
test has no cluster for (a double fault ``a+b`` from the fuzzy pair rules) is judged against
the nearest class.  The answer is *unknown* when ``d`` exceeds the threshold ``d*``.

``d*`` is not a χ² quantile: the shrinkage estimate, the in-sample condition fit and
non-Gaussian clusters (a fault's severity range stretches its cluster along a curve) make the
χ² law a poor guide.  It is set from *out-of-fold* distances instead
(:func:`railrig.diagnosis.protocol.cross_fit`): each fold's diagnoser and distance test are
fitted without that fold's operating conditions, its cases' distances to the class the fold's
diagnoser named are collected, and ``d*`` is their ``1 − α`` empirical quantile, ``α`` the
stated false-alarm rate (the share of in-set cases of *new* conditions called unknown).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import InputError

__all__ = ["NoveltyTest", "FALSE_ALARM"]

FALSE_ALARM = 0.05  # default share of in-set cases of new conditions called unknown


def _design(payload_kg: np.ndarray, speed_m_s: np.ndarray) -> np.ndarray:
    p = np.atleast_1d(np.asarray(payload_kg, float)) / 1e4
    v = np.atleast_1d(np.asarray(speed_m_s, float)) / 50.0
    return np.column_stack([np.ones_like(p), p, v])


class NoveltyTest:
    """Mahalanobis distance of a feature vector to a training class (see the module
    docstring).

    Attributes
    ----------
    labels : list of str
        Classes with a cluster.
    threshold : float
        ``d*`` (1); NaN until :meth:`set_threshold`.
    false_alarm : float
        ``α`` the threshold was set for.
    """

    def __init__(self):
        self.labels: list[str] = []
        self.mean: np.ndarray | None = None
        self.scale: np.ndarray | None = None
        self.coef: dict[str, np.ndarray] = {}
        self.points: dict[str, np.ndarray] = {}  # standardised residuals of the training cases
        self.location: dict[str, np.ndarray] = {}
        self.precision: dict[str, np.ndarray] = {}
        self.threshold = float("nan")
        self.false_alarm = float("nan")

    def fit(self, features: np.ndarray, payload_kg: np.ndarray, speed_m_s: np.ndarray,
            labels: Sequence[str]) -> NoveltyTest:
        """Fit one cluster per class of the training cases."""
        F = np.atleast_2d(np.asarray(features, float))
        y = np.array([str(v) for v in labels])
        if F.shape[0] != len(y):
            raise InputError(f"novelty test: {F.shape[0]} feature rows but {len(y)} labels")
        self.mean = F.mean(axis=0)
        sd = F.std(axis=0)
        self.scale = np.where(sd > 0, sd, 1.0)
        U = (F - self.mean) / self.scale
        D = _design(payload_kg, speed_m_s)
        self.labels, self.coef, self.points = [], {}, {}
        for label in sorted(set(y)):
            mine = y == label
            if mine.sum() < 2:
                continue  # one case gives no spread: no cluster, judged by the nearest class
            # the condition fit needs more cases than its 3 coefficients, else the mean only
            Dm = D[mine] if mine.sum() > 2 * D.shape[1] else D[mine][:, :1]
            c, *_ = np.linalg.lstsq(Dm, U[mine], rcond=None)
            coef = np.zeros((D.shape[1], F.shape[1]))
            coef[:c.shape[0]] = c
            self.labels.append(label)
            self.coef[label] = coef
            self.points[label] = U[mine] - D[mine] @ coef
        if not self.labels:
            raise InputError("novelty test: no class has two training cases")
        self._covariances()
        return self

    def _covariances(self) -> None:
        from sklearn.covariance import LedoitWolf

        self.location, self.precision = {}, {}
        for label in self.labels:
            lw = LedoitWolf().fit(self.points[label])
            self.location[label] = lw.location_
            self.precision[label] = lw.precision_

    def distance(self, features: np.ndarray, payload_kg: np.ndarray, speed_m_s: np.ndarray,
                 labels: Sequence[str]) -> np.ndarray:
        """Mahalanobis distance ``d`` (1) of each case to the cluster of its label (the
        nearest cluster for a label without one), shape (n_cases,)."""
        if self.mean is None:
            raise InputError("the novelty test is not fitted")
        F = np.atleast_2d(np.asarray(features, float))
        if F.shape[1] != len(self.mean):
            raise InputError(f"novelty test: expected {len(self.mean)} features, got "
                             f"{F.shape[1]}")
        U = (F - self.mean) / self.scale
        D = _design(payload_kg, speed_m_s)
        d2 = {}
        for label in self.labels:
            r = U - D @ self.coef[label] - self.location[label]
            d2[label] = np.einsum("ij,jk,ik->i", r, self.precision[label], r)
        nearest = np.min(np.array(list(d2.values())), axis=0)
        out = np.array([d2[str(lb)][k] if str(lb) in d2 else nearest[k]
                        for k, lb in enumerate(labels)])
        return np.sqrt(np.maximum(out, 0.0))

    def set_threshold(self, out_of_fold: np.ndarray, false_alarm: float = FALSE_ALARM
                      ) -> float:
        """``d*`` = the ``1 − false_alarm`` empirical quantile of out-of-fold distances."""
        d = np.asarray(out_of_fold, float)
        d = d[np.isfinite(d)]
        if not 0 < false_alarm < 1:
            raise InputError(f"false-alarm rate must be in (0, 1), got {false_alarm}")
        if d.size == 0:
            raise InputError("novelty test: no out-of-fold distance to set the threshold")
        self.threshold = float(np.quantile(d, 1.0 - false_alarm, method="higher"))
        self.false_alarm = float(false_alarm)
        return self.threshold

    def unknown(self, features, payload_kg, speed_m_s, labels) -> tuple[np.ndarray, np.ndarray]:
        """``(is_unknown, d / d*)`` of each case."""
        if not np.isfinite(self.threshold):
            raise InputError("the novelty test has no threshold; call set_threshold()")
        ratio = self.distance(features, payload_kg, speed_m_s, labels) / self.threshold
        return ratio > 1.0, ratio

    # ------------------------------------------------------------------ files
    def to_dict(self) -> dict[str, Any]:
        """Plain lists (the covariances are refitted from the stored residuals on load:
        Ledoit–Wolf is deterministic)."""
        return {"labels": self.labels, "mean": self.mean.tolist(),
                "scale": self.scale.tolist(),
                "coef": {k: v.tolist() for k, v in self.coef.items()},
                "points": {k: v.tolist() for k, v in self.points.items()},
                "threshold": self.threshold, "false_alarm": self.false_alarm}

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> NoveltyTest:
        out = cls()
        try:
            out.labels = [str(v) for v in doc["labels"]]
            out.mean = np.asarray(doc["mean"], float)
            out.scale = np.asarray(doc["scale"], float)
            out.coef = {k: np.asarray(doc["coef"][k], float) for k in out.labels}
            out.points = {k: np.asarray(doc["points"][k], float) for k in out.labels}
            out.threshold = float(doc["threshold"])
            out.false_alarm = float(doc["false_alarm"])
        except (KeyError, TypeError, ValueError) as err:
            raise InputError(f"diagnoser file: 'novelty' is malformed ({err})") from err
        out._covariances()
        return out
