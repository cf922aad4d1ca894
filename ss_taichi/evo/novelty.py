"""Novelty search pieces: behaviour distances, k-nearest-neighbour means and the novelty archive.

Novelty score (thesis Eq. 2.3; Lehman & Stanley 2011): ``rho(x) = (1/k) sum_{i<=k} dist(x, mu_i)`` over the k
nearest behaviours in archive ∪ population, the individual itself included (maze-domain.md §6.2). The archive
follows the original's dynamic threshold (maze-domain.md §6.1, §6.3).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["METRICS", "squared_distances", "pairwise_distance", "trajectory_distance", "knn_mean", "knn_means_many", "KD_TREE_ABOVE", "ArchiveParams", "NoveltyArchive"]

#: ``euclidean`` (thesis §4.1.2) or ``mean_abs`` = (|dx| + |dy|) / 2, the original code's metric (§5);
#: ``trajectory`` = thesis Eq. 4.1 for soft robots: behaviours are flattened ``(S, 2)`` ground-plane trajectories
#: ``(x_0, y_0, x_1, y_1, ...)`` and the distance is the sum over samples of the Euclidean point distances.
METRICS = ("euclidean", "mean_abs", "trajectory")


def squared_distances(a: np.ndarray, b: np.ndarray, out: np.ndarray | None = None,
                      tmp: np.ndarray | None = None) -> np.ndarray:
    """Squared Euclidean distances between ``(n, d)`` and ``(m, d)`` float64 points; returns ``(n, m)``.

    Equal, bit for bit, to ``einsum("nmd,nmd->nm", diff, diff)`` of ``diff = a[:, None] - b[None]``; for ``d <= 2``
    it is computed per dimension (``dx*dx + dy*dy``, the same operations in the same order) without the
    ``(n, m, d)`` temporary, which is about ten times faster. ``out`` and ``tmp`` (``(n, m)`` float64, e.g. from
    :func:`scratch`) are used for the result and the second dimension when ``d <= 2`` (saves the allocations).
    """
    d = a.shape[1]
    if not 1 <= d <= 2 or d != b.shape[1]:
        diff = a[:, None, :] - b[None, :, :]
        return np.einsum("nmd,nmd->nm", diff, diff)
    out = np.subtract(a[:, 0:1], b[:, 0], out=out)
    out *= out
    if d == 2:
        dy = np.subtract(a[:, 1:2], b[:, 1], out=tmp)
        dy *= dy
        out += dy
    return out


_SCRATCH = threading.local()


def scratch(name: str, shape: tuple[int, ...]) -> np.ndarray:
    """A reusable float64 work array of ``shape`` for this thread (contents undefined), valid until the next call
    with the same ``name``. Large temporaries (a few hundred kB) are fresh pages each time they are allocated,
    which costs more than the arithmetic on them; use this only for arrays that do not escape the caller."""
    bufs = getattr(_SCRATCH, "bufs", None)
    if bufs is None:
        bufs = _SCRATCH.bufs = {}
    size = math.prod(shape)
    buf = bufs.get(name)
    if buf is None or buf.size < size:
        buf = bufs[name] = np.empty(size)
    return buf[:size].reshape(shape)


def pairwise_distance(a: np.ndarray, b: np.ndarray, metric: str = "euclidean") -> np.ndarray:
    """Distances between ``(n, d)`` and ``(m, d)`` behaviours; returns ``(n, m)`` float64."""
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    if metric == "euclidean":
        return np.sqrt(squared_distances(a, b))
    if metric == "trajectory":
        return trajectory_distance(a, b)
    diff = a[:, None, :] - b[None, :, :]
    if metric == "mean_abs":
        return np.abs(diff).mean(axis=2)
    raise ValueError(f"unknown metric {metric!r}")


def trajectory_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Thesis Eq. 4.1, ``dist(i, j) = sum_k ||t_ik - t_jk||``, between flattened trajectories.

    Args:
        a: ``(n, 2S)`` trajectories, ``S`` ground-plane points each, stored ``(x_0, y_0, x_1, y_1, ...)``.
        b: ``(m, 2S)`` trajectories with the same ``S``.
    Returns:
        ``(n, m)`` float64 sums over the ``S`` samples of the point-wise Euclidean distances.
    """
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    if a.shape[1] != b.shape[1] or a.shape[1] % 2:
        raise ValueError(f"trajectories must have the same even width 2S, got {a.shape[1]} and {b.shape[1]}")
    ax, ay = a[:, 0::2], a[:, 1::2]
    bx, by = b[:, 0::2], b[:, 1::2]
    dx = ax[:, None, :] - bx[None, :, :]
    dy = ay[:, None, :] - by[None, :, :]
    return np.sqrt(dx * dx + dy * dy).sum(axis=2)


#: :func:`knn_mean` answers with a k-d tree when ``queries x refs`` exceeds this, else from the dense distance matrix;
#: both sum the ``k`` nearest in increasing order.
KD_TREE_ABOVE = 20000


def knn_mean(queries: np.ndarray, refs: np.ndarray, k: int, metric: str = "euclidean") -> np.ndarray:
    """Mean distance of each query to its ``k`` nearest references (all of them if fewer than ``k``).

    Args:
        queries: ``(q, d)`` behaviours.
        refs: ``(m, d)`` reference behaviours (may contain the queries themselves, giving zero distances).
    Returns:
        ``(q,)`` float64; zeros when ``refs`` is empty.
    """
    queries = np.asarray(queries, np.float64)
    refs = np.asarray(refs, np.float64)
    q, m = len(queries), len(refs)
    if m == 0 or q == 0:
        return np.zeros(q)
    kk = min(k, m)
    if q * m <= KD_TREE_ABOVE or metric not in ("euclidean", "mean_abs"):
        d = pairwise_distance(queries, refs, metric)
        if kk < m:
            d = np.partition(d, kk - 1, axis=1)[:, :kk]
        # summed in increasing order, as the k-d tree returns them: np.partition's order depends on the CPU's SIMD
        # (AVX2 or AVX-512), and so would the sum's last bit
        return np.sort(d, axis=1).mean(axis=1)
    # Larger problems: a k-d tree (Minkowski p=2, or p=1 halved for the mean absolute difference).
    p = 2 if metric == "euclidean" else 1
    d, _ = cKDTree(refs).query(queries, k=kk, p=p)
    d = np.asarray(d).reshape(q, kk)
    if metric == "mean_abs":
        d = d / refs.shape[1]
    return d.mean(axis=1)


def knn_means_many(queries: list[np.ndarray], refs: list[np.ndarray], k: int,
                   metric: str = "euclidean") -> list[np.ndarray]:
    """:func:`knn_mean` of several runs: ``queries[j]`` ``(q_j, d)`` against ``refs[j]`` ``(m_j, d)``; returns the
    ``(q_j,)`` means, bit for bit those of :func:`knn_mean` (the reference engine's novelty scores;
    :mod:`ss_taichi.evo.novelty_compiled` is the compiled twin).

    One 2-D query per run (a newborn's novelty): one padded ``(R, M)`` distance matrix and one partition for all
    runs, instead of a call per run.
    """
    if (len(queries) > 1 and all(len(q) == 1 for q in queries) and metric in ("euclidean", "mean_abs")
            and {q.shape[1] for q in queries} | {r.shape[1] for r in refs} == {2}):
        return _knn_means_singles(queries, refs, k, metric)
    return [knn_mean(q, r, k, metric) for q, r in zip(queries, refs)]


def _knn_means_singles(queries: list[np.ndarray], refs: list[np.ndarray], k: int, metric: str) -> list[np.ndarray]:
    """:func:`knn_means_many` for ``(1, 2)`` queries: the runs' references padded with ``inf`` to ``(R, M, 2)``."""
    n_runs, width = len(refs), max(len(r) for r in refs)
    if width == 0:
        return [np.zeros(1) for _ in refs]
    padded = np.full((n_runs, width, refs[0].shape[1]), np.inf)
    for j, r in enumerate(refs):
        padded[j, : len(r)] = r
    q = np.concatenate(queries).astype(np.float64, copy=False)
    with np.errstate(invalid="ignore"):
        if metric == "euclidean":  # dx*dx + dy*dy: squared_distances' operations, batched
            d = padded[:, :, 0] - q[:, 0:1]
            d *= d
            dy = padded[:, :, 1] - q[:, 1:2]
            dy *= dy
            d += dy
            np.sqrt(d, out=d)
        else:
            d = np.abs(padded - q[:, None, :]).mean(axis=2)
    kk = min(k, width)
    # the kk smallest in increasing order (knn_mean's order on any CPU; np.partition's own order depends on its SIMD)
    part = np.sort(np.partition(d, kk - 1, axis=1)[:, :kk], axis=1)
    means = part.sum(axis=1) / kk
    out = list(means[:, None])
    for j, r in enumerate(refs):
        if len(r) < kk:  # fewer references than kk: padding among the kk nearest; the run's own call
            out[j] = knn_mean(queries[j], r, k, metric)
    return out


@dataclass(frozen=True)
class ArchiveParams:
    """Archive constants (maze-domain.md §6.1; thesis Table A.1 initial threshold 6.0)."""

    threshold: float = 6.0
    floor: float = 0.25
    lower_after: int = 10
    lower_factor: float = 0.95
    raise_above: int = 4
    raise_factor: float = 1.2
    metric: str = "euclidean"


class NoveltyArchive:
    """A growing archive of behaviours with the original's dynamic admission threshold.

    Attributes:
        points: ``(size, d)`` archived behaviours (a view of the internal buffer).
        values: ``(size,)`` a value recorded with each point (the individual's quality, for local competition
            against the archive); NaN where :meth:`admission_pass` was given none.
        threshold: current admission threshold.
        added_since_update: admissions since the last :meth:`update_threshold`.
    """

    def __init__(self, params: ArchiveParams, dim: int = 2) -> None:
        self.params = params
        self._buf = np.zeros((64, dim))
        self._values = np.full(64, np.nan)
        self.size = 0
        self.threshold = float(params.threshold)
        self.timeout = 0
        self.added_since_update = 0

    def __setstate__(self, state: dict) -> None:
        if "_vals" in state:  # pickled when the values were the maze's goal distances (quality = minus distance)
            old = state.pop("_vals")
            state["_values"] = None if old is None else -old
        self.__dict__.update(state)

    @property
    def points(self) -> np.ndarray:
        return self._buf[: self.size]

    @property
    def values(self) -> np.ndarray:
        if getattr(self, "_values", None) is None:  # archive pickled before values existed
            self._values = np.full(len(self._buf), np.nan)
        return self._values[: self.size]

    def _append(self, point: np.ndarray, value: float = np.nan) -> None:
        if self.size == 0 and self._buf.shape[1] != point.shape[0]:
            self._buf = np.zeros((64, point.shape[0]))  # the first behaviour fixes the dimension
        if self.size == len(self._buf):
            self._buf = np.concatenate([self._buf, np.zeros_like(self._buf)])
        if getattr(self, "_values", None) is None or len(self._values) < len(self._buf):
            vals = np.full(len(self._buf), np.nan)
            old = getattr(self, "_values", None)
            if old is not None:
                vals[: len(old)] = old
            self._values = vals
        self._buf[self.size] = point
        self._values[self.size] = value
        self.size += 1
        self.added_since_update += 1

    def update_threshold(self) -> None:
        """Once per generation, before admission (§6.3 step 1): lower after 10 empty updates, raise if > 4 added."""
        p = self.params
        a = self.added_since_update
        if a == 0:
            self.timeout += 1
        else:
            self.timeout = 0
        if self.timeout >= p.lower_after:
            self.threshold = max(p.floor, self.threshold * p.lower_factor)
            self.timeout = 0
        if a > p.raise_above:
            self.threshold *= p.raise_factor
        self.added_since_update = 0

    def admission_pass(self, behaviours: np.ndarray, values: np.ndarray | None = None) -> int:
        """Test every behaviour in order (``(n, d)``): admit if nearest-archive distance > threshold (strict).

        An empty archive admits the first one unconditionally; admitted points count for later ones. ``values``
        (``(n,)``, optional) are stored with the admitted points (:attr:`values`). Returns the number admitted.
        """
        behaviours = np.asarray(behaviours, np.float64)
        vals = np.full(len(behaviours), np.nan) if values is None else np.asarray(values, np.float64)
        metric = self.params.metric
        added = 0
        if len(behaviours) == 0:
            return 0
        start = 0
        if self.size == 0:
            self._append(behaviours[0], vals[0])
            added += 1
            start = 1
        # Distances to the archive as it was, then updated incrementally with new admissions.
        nearest = pairwise_distance(behaviours[start:], self.points, metric).min(axis=1)
        for j in range(start, len(behaviours)):
            if nearest[j - start] > self.threshold:
                self._append(behaviours[j], vals[j])
                added += 1
                rest = behaviours[j + 1:]
                if len(rest):
                    dnew = pairwise_distance(rest, behaviours[j: j + 1], metric)[:, 0]
                    np.minimum(nearest[j - start + 1:], dnew, out=nearest[j - start + 1:])
        return added
