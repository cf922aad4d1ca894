"""Surprise search pieces: seeded k-means, the prediction models and the deviation scores.

Thesis ch. 3, Algorithm 2 and Eqs. 3.1–3.2 (Gravina, Liapis & Yannakakis): the behaviours of each generation are
clustered into ``k_SS`` centroids; the predictive model ``m`` extrapolates the last ``h`` generations' centroids
into expected behaviours ``p``; an individual's surprise is its mean distance to the ``n_SS`` nearest predictions.
Centroids are seeded from the previous generation's so that cluster ``j`` of generation ``t`` continues cluster
``j`` of generation ``t-1`` (this correspondence is what makes the linear prediction meaningful, thesis Fig. 4.3).

The thesis' future work (§7.1.1) adds, as options (docs/algorithms.md decisions 31 and 32): other prediction models
``m`` (a least-squares quadratic, and an ensemble of models weighted by their past accuracy,
:data:`SURPRISE_MODELS`) and a non-distance deviation (a predicted heatmap of the behaviours, Fig. 7.1,
:data:`SURPRISE_DEVIATIONS`). The defaults (``linear``, ``distance``) are the thesis' Algorithm 2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction
from functools import lru_cache

import numpy as np

from ss_taichi.evo.novelty import knn_mean, pairwise_distance, squared_distances

__all__ = ["SURPRISE_MODELS", "SURPRISE_DEVIATIONS", "HEATMAP_CELL", "ENSEMBLE_SMOOTHING", "ENSEMBLE_EPSILON",
           "kmeans", "linear_prediction", "quadratic_prediction", "predict", "ensemble_members",
           "prediction_error", "ensemble_weights", "heatmap_shape", "heatmap_cells", "heatmap", "surprise_scores",
           "SurpriseModel"]

#: The prediction model ``m`` of Eq. 3.1 (docs/algorithms.md decision 31): ``linear`` = the thesis' (``h = 2``: two
#: points; ``h > 2``: least-squares line); ``quadratic`` = least-squares parabola through the last ``h >= 3``;
#: ``ensemble`` = persistence, linear and (``h >= 3``) quadratic at once, weighted by their past accuracy.
SURPRISE_MODELS = ("linear", "quadratic", "ensemble")
#: How an individual deviates from the expected behaviour (decision 32): ``distance`` = Eq. 3.2 (mean distance to
#: the ``n_SS`` nearest predictions); ``heatmap`` = ``1 - H_t(cell of its behaviour)`` on a predicted heatmap of the
#: behaviours (thesis §7.1.1, Fig. 7.1).
SURPRISE_DEVIATIONS = ("distance", "heatmap")
#: Side of a heatmap cell in behaviour units: the grid of the package's heatmap and entropy analysis (the report's
#: ``--cell`` default, :func:`ss_taichi.report.write_report`; thesis Table 4.1), reused by the heatmap deviation.
HEATMAP_CELL = 5.0
#: Ensemble (decision 31): each model's error is smoothed as ``E <- (1 - beta) E + beta e`` with this ``beta``, and
#: its weight is ``(1 / (E + epsilon))`` normalised to sum 1.
ENSEMBLE_SMOOTHING = 0.5
ENSEMBLE_EPSILON = 1e-12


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


@lru_cache(maxsize=64)
def _extrapolation_weights(h: int, degree: int) -> tuple[float, ...]:
    """Weights ``w`` (oldest first) with ``sum_i w_i y_i`` = the least-squares polynomial of ``degree`` through
    ``(i, y_i)``, ``i = 0 .. h-1``, evaluated at ``i = h`` (one step ahead). Solved in exact rational arithmetic,
    so the weights are the exact ones rounded once (``h = 3``, degree 2: exactly ``(1, -3, 3)``)."""
    n = degree + 1
    # normal equations (V^T V) a = v, v = (1, h, h^2, ...): then w_i = sum_j a_j i^j
    gram = [[Fraction(sum(i ** (r + c) for i in range(h))) for c in range(n)] for r in range(n)]
    rhs = [Fraction(h) ** r for r in range(n)]
    for col in range(n):  # Gauss-Jordan; V^T V is positive definite for h > degree, so pivots are non-zero
        piv = gram[col][col]
        for r in range(n):
            if r != col and gram[r][col]:
                f = gram[r][col] / piv
                gram[r] = [a - f * b for a, b in zip(gram[r], gram[col])]
                rhs[r] -= f * rhs[col]
    a = [rhs[r] / gram[r][r] for r in range(n)]
    return tuple(float(sum(a[j] * Fraction(i) ** j for j in range(n))) for i in range(h))


def quadratic_prediction(history: list[np.ndarray], h: int) -> np.ndarray:
    """Quadratic prediction model (thesis §7.1.1, "a quadratic or cubic regression"; decision 31): the least-squares
    parabola through the last ``h >= 3`` observations of each cluster (each entry), evaluated one step ahead.

    ``h = 3`` interpolates: ``p = 3 c_t - 3 c_{t-1} + c_{t-2}``. Arrays of any shape (``(k, d)`` centroid sets,
    ``(ny, nx)`` heatmaps), newest last; returns one of the same shape.
    """
    if h < 3:
        raise ValueError(f"a quadratic prediction needs h >= 3, got {h}")
    if len(history) < h:
        raise ValueError(f"need {h} generations of centroids, have {len(history)}")
    stack = np.stack(history[-h:])
    return np.tensordot(np.array(_extrapolation_weights(h, 2)), stack, axes=(0, 0))


def predict(model: str, history: list[np.ndarray], h: int) -> np.ndarray:
    """Prediction of one model: ``persistence`` (``p = c_t``), ``linear`` (:func:`linear_prediction`) or
    ``quadratic`` (:func:`quadratic_prediction`) from the last ``h`` observations (newest last); a new array."""
    if model == "linear":
        return linear_prediction(history, h)
    if model == "quadratic":
        return quadratic_prediction(history, h)
    if model == "persistence":
        return np.array(history[-1], np.float64, copy=True)
    raise ValueError(f"unknown prediction model {model!r}")


def ensemble_members(h: int) -> tuple[str, ...]:
    """The models of ``surprise_model="ensemble"`` for history ``h >= 2`` (decision 31): persistence and linear,
    and quadratic when ``h >= 3`` allows it."""
    if h < 2:
        raise ValueError(f"an ensemble needs h >= 2, got {h}")
    return ("persistence", "linear", "quadratic") if h >= 3 else ("persistence", "linear")


def _matched_distance(a: np.ndarray, b: np.ndarray, metric: str) -> np.ndarray:
    """``(k,)`` distances between row ``j`` of ``a`` and row ``j`` of ``b`` (``(k, d)`` each) in ``metric``."""
    diff = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    if metric == "euclidean":
        return np.sqrt((diff * diff).sum(axis=1))
    if metric == "mean_abs":
        return np.abs(diff).mean(axis=1)
    if metric == "trajectory":  # Eq. 4.1: sum over samples of the point distances
        return np.sqrt(diff[:, 0::2] ** 2 + diff[:, 1::2] ** 2).sum(axis=1)
    raise ValueError(f"unknown metric {metric!r}")


def prediction_error(predicted: np.ndarray, actual: np.ndarray, deviation: str = "distance",
                     metric: str = "euclidean", joined: np.ndarray | None = None) -> float:
    """How far one model's prediction for a generation was from that generation (decision 31).

    ``distance``: the mean, over the clusters the generation's behaviours joined (``joined`` ``(k,)`` bool; all when
    ``None``), of the ``metric`` distance between cluster ``j``'s predicted point and its actual centroid (cluster
    ``j`` continues cluster ``j``; an empty cluster's kept centroid is no observation). ``heatmap``: the mean
    absolute difference of the ``(ny, nx)`` predicted and actual maps over all cells.
    """
    if deviation == "heatmap":
        return float(np.abs(np.asarray(predicted) - np.asarray(actual)).mean())
    d = _matched_distance(predicted, actual, metric)
    if joined is not None and joined.any():
        d = d[joined]
    return float(d.mean())


def ensemble_weights(errors: np.ndarray) -> np.ndarray:
    """``(M,)`` weights ``w_m = (1 / (E_m + epsilon)) / sum_l (1 / (E_l + epsilon))`` of smoothed errors ``E``
    (decision 31): inversely proportional to each model's error, summing to 1."""
    inv = 1.0 / (np.asarray(errors, np.float64) + ENSEMBLE_EPSILON)
    return inv / inv.sum()


def heatmap_shape(bounds, cell: float) -> tuple[int, int]:
    """``(ny, nx)`` cells of side ``cell`` covering the behaviour box ``((x0, x1), (y0, y1))``, as the heatmap
    analysis grids it (``ss_taichi.experiment.analysis.visit_grid``: ``ceil(extent / cell)``, at least 1)."""
    (x0, x1), (y0, y1) = bounds
    return max(1, math.ceil((y1 - y0) / cell)), max(1, math.ceil((x1 - x0) / cell))


def heatmap_cells(points: np.ndarray, bounds, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """``(row, column)`` cell indices ``(n,)`` each of ``(n, 2)`` behaviours (row = y), as ``visit_grid`` bins them:
    ``floor((x - x0) / cell)`` clipped into the grid (a behaviour outside the box falls in the nearest edge cell)."""
    (x0, _), (y0, _) = bounds
    ny, nx = heatmap_shape(bounds, cell)
    points = np.asarray(points, np.float64)
    ix = np.clip(((points[:, 0] - x0) / cell).astype(np.int64), 0, nx - 1)
    iy = np.clip(((points[:, 1] - y0) / cell).astype(np.int64), 0, ny - 1)
    return iy, ix


def heatmap(points: np.ndarray, bounds, cell: float) -> np.ndarray:
    """Normalised heatmap ``(ny, nx)`` of one generation's ``(n, 2)`` behaviours (decision 32): the count of
    behaviours per cell divided by the largest count, so the most visited cell is 1 and unvisited cells 0 (all
    zeros for no behaviours)."""
    ny, nx = heatmap_shape(bounds, cell)
    iy, ix = heatmap_cells(points, bounds, cell)
    counts = np.bincount(iy * nx + ix, minlength=ny * nx).astype(np.float64).reshape(ny, nx)
    top = counts.max()
    return counts / top if top > 0 else counts


def surprise_scores(queries: np.ndarray, predictions: np.ndarray, n_ss: int, metric: str = "euclidean") -> np.ndarray:
    """Eq. 3.2: mean distance of each ``(q, d)`` query to its ``n_ss`` nearest ``(k, d)`` predictions."""
    return knn_mean(queries, predictions, n_ss, metric)


@dataclass
class SurpriseModel:
    """Per-run surprise state: observation history and current predictions.

    Attributes:
        history: observations of past generations, newest last (at most ``max(h, 2)`` kept, one more with
            ``predict_from="previous"``): ``(k, d)`` centroid sets, or with ``deviation="heatmap"`` ``(ny, nx)``
            normalised heatmaps (:func:`heatmap`).
        predictions: the expected behaviours, or ``None`` while fewer than ``h`` generations exist: ``(k, d)``
            points; ``model="ensemble"``: ``(M, k, d)``, one set per model of :func:`ensemble_members`;
            ``deviation="heatmap"``: the predicted map ``(ny, nx)`` (ensemble: ``(M, ny, nx)``), clipped to [0, 1].
        weights: ``(M,)`` the ensemble's model weights (sum 1; equal until the first error is known), else ``None``.
        errors: ``(M,)`` the ensemble's smoothed prediction errors, ``None`` until the first is known.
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
    #: The prediction model m (:data:`SURPRISE_MODELS`, decision 31).
    model: str = "linear"
    #: The deviation (:data:`SURPRISE_DEVIATIONS`, decision 32); ``heatmap`` needs ``bounds`` and 2-D behaviours.
    deviation: str = "distance"
    #: Heatmap cell side in behaviour units (``deviation="heatmap"``).
    cell: float = HEATMAP_CELL
    #: Behaviour distance of the ensemble's prediction errors (the scorer's metric).
    metric: str = "euclidean"
    weights: np.ndarray | None = None
    errors: np.ndarray | None = None

    def update(self, behaviours: np.ndarray, rng: np.random.Generator) -> None:
        """Observe ``(n, d)`` behaviours of the generation just completed (cluster them, or map them with
        ``deviation="heatmap"``) and refresh the predictions."""
        self.generations += 1
        if self.mode == "random":
            (x0, x1), (y0, y1) = self.bounds
            self.predictions = np.column_stack([rng.uniform(x0, x1, self.k), rng.uniform(y0, y1, self.k)])
            return
        if self.deviation == "heatmap":  # no clusters (thesis Fig. 7.1: k_SS = 1, the map of all behaviours)
            observation = heatmap(behaviours, self.bounds, self.cell)
            empty = np.zeros(0, bool)
        else:
            init = self.history[-1] if self.history else None
            observation, labels = kmeans(behaviours, self.k, rng, init=init, max_iter=self.max_iter)
            empty = np.bincount(labels, minlength=self.k) == 0
        lag = 1 if self.predict_from == "previous" else 0
        keep = max(self.h, 2) + lag
        self.history.append(observation)
        self.empty_history.append(empty)
        del self.history[: max(0, len(self.history) - keep)]
        del self.empty_history[: max(0, len(self.empty_history) - keep)]
        if self.mode == "current":
            self.predictions = observation.copy()
        elif len(self.history) - lag >= self.h:
            inputs = self.history[: len(self.history) - lag]
            if self.model == "ensemble":
                self._update_ensemble(inputs, lag)
                return
            predictions = (linear_prediction(inputs, self.h) if self.model == "linear"
                           else predict(self.model, inputs, self.h))
            if self.deviation == "heatmap":
                np.clip(predictions, 0.0, 1.0, out=predictions)
            elif self.empty_predictions == "hold" and self.predictions is not None:
                empty = self.empty_history[-1 - lag]  # the newest clustering the prediction used
                predictions[empty] = self.predictions[empty]
            self.predictions = predictions  # a new array: scorers cache predictions by identity
        else:
            self.predictions = None

    def _update_ensemble(self, inputs: list[np.ndarray], lag: int) -> None:
        """Decision 31: first score the predictions made at the previous update (for the generation whose
        observation is now the newest input, ``inputs[-1]``) against it, smooth each model's error and re-weight;
        then predict with every model."""
        members = ensemble_members(self.h)
        if self.predictions is not None:
            joined = None if self.deviation == "heatmap" else ~self.empty_history[-1 - lag]
            err = np.array([prediction_error(self.predictions[m], inputs[-1], self.deviation, self.metric, joined)
                            for m in range(len(members))])
            self.errors = err if self.errors is None else (
                (1.0 - ENSEMBLE_SMOOTHING) * self.errors + ENSEMBLE_SMOOTHING * err)
            self.weights = ensemble_weights(self.errors)
        elif self.weights is None:
            self.weights = np.full(len(members), 1.0 / len(members))
        predictions = np.stack([predict(m, inputs, self.h) for m in members])
        if self.deviation == "heatmap":
            np.clip(predictions, 0.0, 1.0, out=predictions)
        elif self.empty_predictions == "hold" and self.predictions is not None:
            empty = self.empty_history[-1 - lag]
            predictions[:, empty] = self.predictions[:, empty]
        self.predictions = predictions

    @property
    def plain(self) -> bool:
        """One ``(k, d)`` set of prediction points scored by distance (the thesis' surprise, any single model)."""
        return self.model != "ensemble" and self.deviation == "distance"

    def prediction_points(self) -> np.ndarray:
        """``(k, d)`` prediction points (ensemble: every model's, ``(M k, d)``, model by model); distance only."""
        if self.deviation != "distance":
            raise ValueError("a heatmap deviation has no prediction points")
        return self.predictions.reshape(-1, self.predictions.shape[-1])

    def scores(self, queries: np.ndarray, n: int, metric: str = "euclidean",
               extra_refs: np.ndarray | None = None) -> np.ndarray:
        """``(q,)`` surprise of ``(q, d)`` behaviours against the current predictions (not ``None``).

        ``distance``: Eq. 3.2, the mean distance to the ``n`` nearest predictions (∪ ``extra_refs``, SSA-LC's
        archive). ``heatmap``: ``1 - H_t(cell)`` (thesis §7.1.1). ``ensemble``: the weighted sum over the models of
        these deviations, ``sum_m w_m s_m(i)`` (weights sum to 1; decision 31).
        """
        if self.deviation == "heatmap":
            if extra_refs is not None:
                raise ValueError("a heatmap deviation takes no extra references")
            iy, ix = heatmap_cells(queries, self.bounds, self.cell)
            if self.model != "ensemble":
                return 1.0 - self.predictions[iy, ix]
            parts = [1.0 - p[iy, ix] for p in self.predictions]
        else:
            sets = self.predictions if self.model == "ensemble" else [self.predictions]
            parts = [surprise_scores(queries, p if extra_refs is None else np.concatenate([p, extra_refs]), n, metric)
                     for p in sets]
            if self.model != "ensemble":
                return parts[0]
        out = self.weights[0] * parts[0]
        for w, part in zip(self.weights[1:], parts[1:]):
            out += w * part
        return out

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.__dict__.setdefault("empty_history", [])  # checkpoints from before the field existed
        for name, before in (("model", "linear"), ("deviation", "distance"), ("cell", HEATMAP_CELL),
                             ("metric", "euclidean"), ("weights", None), ("errors", None)):
            self.__dict__.setdefault(name, before)

    def distances(self, queries: np.ndarray) -> np.ndarray:
        """``(q, k)`` distances to the predictions (for inspection and tests; ensemble: ``(q, M k)``)."""
        return pairwise_distance(queries, self.prediction_points())
