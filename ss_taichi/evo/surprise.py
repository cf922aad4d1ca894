"""Surprise search pieces: seeded k-means, the prediction model and the deviation score.

Thesis ch. 3, Algorithm 2 and Eqs. 3.1–3.2 (Gravina, Liapis & Yannakakis): the behaviours of each generation are
clustered into ``k_SS`` centroids; the predictive model ``m`` extrapolates the last ``h`` generations' centroids
into expected behaviours ``p``; an individual's surprise is its mean distance to the ``n_SS`` nearest predictions.
Centroids are seeded from the previous generation's so that cluster ``j`` of generation ``t`` continues cluster
``j`` of generation ``t-1`` (this correspondence is what makes the linear prediction meaningful, thesis Fig. 4.3).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ss_taichi.evo.novelty import knn_mean, pairwise_distance, squared_distances

__all__ = ["kmeans", "linear_prediction", "surprise_scores", "SurpriseModel"]


def kmeans(points: np.ndarray, k: int, rng: np.random.Generator, init: np.ndarray | None = None,
           max_iter: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """Lloyd's k-means with optional seeded centroids.

    Args:
        points: ``(n, d)`` behaviours.
        k: number of clusters.
        init: ``(k, d)`` starting centroids (the previous generation's); ``None`` picks ``k`` random points
            (without replacement when ``k <= n``).
        max_iter: iteration cap; stops earlier when assignments no longer change.
    Returns:
        ``(centroids (k, d), labels (n,))``. A cluster left empty keeps its previous centroid.
    """
    points = np.asarray(points, np.float64)
    n = len(points)
    if init is None:
        idx = rng.choice(n, size=k, replace=k > n)
        centroids = points[idx].copy()
    else:
        centroids = np.array(init, np.float64, copy=True)
    labels = np.full(n, -1)
    for _ in range(max_iter):
        new = squared_distances(points, centroids).argmin(axis=1)
        if np.array_equal(new, labels):
            break
        labels = new
        counts = np.bincount(labels, minlength=k)
        nonempty = counts > 0
        for dim in range(points.shape[1]):
            sums = np.bincount(labels, weights=points[:, dim], minlength=k)
            centroids[nonempty, dim] = sums[nonempty] / counts[nonempty]
    return centroids, labels


def linear_prediction(history: list[np.ndarray], h: int) -> np.ndarray:
    """Prediction model ``m`` of Eq. 3.1 from the last ``h`` centroid sets, newest last.

    ``h = 2``: one-step linear regression of two points, ``p = c_t + (c_t - c_{t-1})`` (thesis §4.1.2).
    ``h = 1``: no trend can be fitted, so ``p = c_t`` (persistence); see docs/algorithms.md.
    ``h > 2``: least-squares line through the last ``h`` centroids of each cluster, evaluated one step ahead.
    Returns ``(k, d)``.
    """
    if len(history) < h:
        raise ValueError(f"need {h} generations of centroids, have {len(history)}")
    if h == 1:
        return history[-1].copy()
    if h == 2:
        return 2.0 * history[-1] - history[-2]
    stack = np.stack(history[-h:])  # (h, k, d)
    t = np.arange(h, dtype=np.float64)
    tc = t - t.mean()
    slope = np.tensordot(tc, stack - stack.mean(axis=0), axes=(0, 0)) / (tc @ tc)
    return stack.mean(axis=0) + slope * (h - t.mean())


def surprise_scores(queries: np.ndarray, predictions: np.ndarray, n_ss: int, metric: str = "euclidean") -> np.ndarray:
    """Eq. 3.2: mean distance of each ``(q, d)`` query to its ``n_ss`` nearest ``(k, d)`` predictions."""
    return knn_mean(queries, predictions, n_ss, metric)


@dataclass
class SurpriseModel:
    """Per-run surprise state: centroid history and current predictions.

    Attributes:
        history: centroid sets ``(k, d)`` of past generations, newest last (at most ``max(h, 2)`` kept, one more
            with ``predict_from="previous"``).
        predictions: ``(k, d)`` expected behaviours, or ``None`` while fewer than ``h`` generations exist.
        generations: number of model updates so far.
        birth_scores: see the field comment.
    """

    k: int
    h: int
    mode: str = "predict"  # "predict" (SS), "random" (SS_r), "current" (SS_np)
    bounds: tuple[tuple[float, float], tuple[float, float]] | None = None
    max_iter: int = 100
    #: Prediction of a cluster left empty by this generation: "centroid" = extrapolated from its kept centroid
    #: (which equals that centroid), "hold" = its previous prediction, unmoved (thesis §7.1.1; decision 26).
    empty_predictions: str = "centroid"
    #: Which clusterings predict (decision 27): "newest" = the last h, this generation's included; "previous" = the
    #: h before this generation's (Algorithm 2 lines 1 and 6-7: b_g is stored, p comes from b_{g-h} .. b_{g-1}).
    predict_from: str = "newest"
    history: list[np.ndarray] = field(default_factory=list)
    #: Per ``history`` entry, newest last: ``(k,)`` bool, the clusters no behaviour of that generation joined.
    empty_history: list[np.ndarray] = field(default_factory=list)
    predictions: np.ndarray | None = None
    generations: int = 0
    #: ``(capacity,)`` each population slot's surprise at birth (``SurpriseScorer(rescore_against="birth")``), or None.
    birth_scores: np.ndarray | None = None

    def update(self, behaviours: np.ndarray, rng: np.random.Generator) -> None:
        """Cluster ``(n, d)`` behaviours of the generation just completed and refresh the predictions."""
        self.generations += 1
        if self.mode == "random":
            (x0, x1), (y0, y1) = self.bounds
            self.predictions = np.column_stack([rng.uniform(x0, x1, self.k), rng.uniform(y0, y1, self.k)])
            return
        init = self.history[-1] if self.history else None
        centroids, labels = kmeans(behaviours, self.k, rng, init=init, max_iter=self.max_iter)
        lag = 1 if self.predict_from == "previous" else 0
        keep = max(self.h, 2) + lag
        self.history.append(centroids)
        self.empty_history.append(np.bincount(labels, minlength=self.k) == 0)
        del self.history[: max(0, len(self.history) - keep)]
        del self.empty_history[: max(0, len(self.empty_history) - keep)]
        if self.mode == "current":
            self.predictions = centroids.copy()
        elif len(self.history) - lag >= self.h:
            predictions = linear_prediction(self.history[: len(self.history) - lag], self.h)
            if self.empty_predictions == "hold" and self.predictions is not None:
                empty = self.empty_history[-1 - lag]  # the newest clustering the prediction used
                predictions[empty] = self.predictions[empty]
            self.predictions = predictions  # a new array: scorers cache predictions by identity
        else:
            self.predictions = None

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.__dict__.setdefault("empty_history", [])  # checkpoints from before the field existed

    def distances(self, queries: np.ndarray) -> np.ndarray:
        """``(q, k)`` distances to the predictions (for inspection and tests)."""
        return pairwise_distance(queries, self.predictions)
