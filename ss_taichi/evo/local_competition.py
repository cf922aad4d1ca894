"""Local competition (thesis Algorithm 1, §2.3.3, §3.3.1; Lehman & Stanley 2011b): how many of an individual's
``n_LC`` nearest neighbours in behaviour space it outperforms in quality.

Used as an objective by the quality-diversity algorithms (:class:`~ss_taichi.evo.scorers.MultiObjectiveScorer`).
Qualities are maximised (the maze's: minus the final distance to the goal).

``LocalCompetition(space="prediction")`` (thesis §7.1.3; docs/algorithms.md decision 33) takes the neighbourhood
around the individual's nearest prediction point instead of its behaviour (:func:`prediction_centres`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ss_taichi.evo.novelty import pairwise_distance, scratch, squared_distances

__all__ = ["LC_COUNTS", "LC_SPACES", "LocalCompetition", "local_competition", "lc_counts", "lc_flags",
           "prediction_centres"]

#: How local competition counts (docs/algorithms.md decision 28): ``"not_better"`` = n_LC minus the neighbours
#: closer to the goal (Algorithm 1 as printed); ``"worse"`` = the neighbours farther from it (the thesis' text).
LC_COUNTS = ("not_better", "worse")
#: Where local competition takes the neighbourhood (decision 33): ``"behaviour"`` = the n_LC references nearest the
#: individual's behaviour (Algorithm 1); ``"prediction"`` = the n_LC references nearest the surprise model's
#: prediction point nearest the individual (thesis §7.1.3's "prediction space used by surprise").
LC_SPACES = ("behaviour", "prediction")


def prediction_centres(queries: np.ndarray, points: np.ndarray, metric: str = "euclidean") -> np.ndarray:
    """``(q, d)``: for each ``(q, d)`` query the prediction point of ``(k, d)`` ``points`` nearest it in ``metric``
    (equally near points: the first, in point order). The centre of a prediction-space neighbourhood (decision 33)."""
    points = np.asarray(points, np.float64)
    return points[pairwise_distance(queries, points, metric).argmin(axis=1)]


def local_competition(queries: np.ndarray, query_quality: np.ndarray, refs: np.ndarray, ref_quality: np.ndarray,
                      n: int, metric: str = "euclidean", count: str = "not_better") -> np.ndarray:
    """Local competition, thesis Algorithm 1: ``lc(i) = n - #{j among the n nearest refs : f(i) < f(j)}``.

    ``count="worse"`` scores instead ``#{j among the n nearest refs : f(j) < f(i)}``, the number of neighbours
    ``i`` outperforms, as the thesis' text says (§2.3.3, §3.3.1) and Lehman & Stanley (2011b) compute it. The two
    differ only on ties: a neighbour exactly as close to the goal (a clone, the query itself) counts for ``i`` in
    Algorithm 1 and not in the text (docs/algorithms.md decision 28).

    ``f`` is the quality (the maze's: minus the final distance to the goal, so ``f(i) < f(j)`` iff ``i`` ends
    farther from the goal): lc counts the nearest neighbours whose quality ``i`` at least equals (equal qualities
    count as outperformed, as ``f(i) < f(T_j)`` is strict in Algorithm 1). When the references hold the query itself (the
    population does), it is one of its own nearest (distance 0) and always counts, as in Algorithm 1 where
    ``T = Pop ∪ A`` contains ``i``. Neighbours at equal behaviour distance are taken in reference order (stable).
    With fewer than ``n`` references all of them are used and lc is relative to ``n`` as written.

    Args:
        queries: ``(q, d)`` behaviours; query_quality: ``(q,)`` their qualities.
        refs: ``(m, d)`` neighbour behaviours (finite rows only); ref_quality: ``(m,)``.
        n: neighbourhood size n_LC.
        count: ``"not_better"`` (Algorithm 1) or ``"worse"`` (:data:`LC_COUNTS`).
    Returns:
        ``(q,)`` float64 scores in ``[n - min(n, m), n]`` (``"worse"``: in ``[0, min(n, m)]``).
    """
    queries = np.asarray(queries, np.float64)
    refs = np.asarray(refs, np.float64)
    q, m = len(queries), len(refs)
    if q == 0:
        return np.zeros(0)
    if count not in LC_COUNTS:
        raise ValueError(f"count must be one of {', '.join(LC_COUNTS)}, got {count!r}")
    if m == 0:
        return np.full(q, float(n) if count == "not_better" else 0.0)
    if metric == "euclidean" and n < m:
        return _lc_euclidean(queries, np.asarray(query_quality, np.float64), refs,
                             np.asarray(ref_quality, np.float64), n, count)
    d = pairwise_distance(queries, refs, metric)
    flags = lc_flags(np.asarray(query_quality, np.float64)[:, None], np.asarray(ref_quality, np.float64)[None, :],
                      count)
    return lc_counts(d, flags, n, count)


def lc_flags(query_quality: np.ndarray, ref_quality: np.ndarray, count: str) -> np.ndarray:
    """Flags (broadcast of the two quality arrays) of the neighbours a query's score counts: of higher quality
    (``"not_better"``, whose score is ``n`` minus their number) or of lower quality (``"worse"``, whose score is
    their number). Reference qualities of ``-inf`` (padding) are never flagged."""
    if count == "not_better":
        return ref_quality > query_quality
    return (ref_quality < query_quality) & np.isfinite(ref_quality)


def _lc_score(n: int, counted: np.ndarray, count: str) -> np.ndarray:
    counted = counted.astype(np.float64)
    return float(n) - counted if count == "not_better" else counted


def _lc_euclidean(queries: np.ndarray, query_quality: np.ndarray, refs: np.ndarray, ref_quality: np.ndarray,
                  n: int, count: str) -> np.ndarray:
    """:func:`lc_counts` of the Euclidean distances ``d = sqrt(s)`` (``s`` = :func:`squared_distances`), for
    ``n < len(refs)``, with the square roots and the "better" test only at the few candidates of each row.

    Exact: ``sqrt`` is monotone, so the ``n``-th smallest ``d`` of a row is ``r = sqrt(t)`` for the ``n``-th smallest
    ``s``, ``t``; and ``sqrt(s) <= r`` implies ``s <= t (1 + 2^-50)``, so every entry with ``d <= r`` is among the
    candidates ``s <= t (1 + 1e-14)``, where ``d`` is then computed as :func:`pairwise_distance` does. The selected
    neighbours are the candidates with ``d < r`` plus, in reference order, as many with ``d == r`` as places are
    left (all of them when they fit, as in :func:`lc_counts`).
    """
    q, m = len(queries), len(refs)
    s = squared_distances(queries, refs, scratch("lc_s", (q, m)), scratch("lc_tmp", (q, m)))
    part = scratch("lc_tmp", (q, m))
    part[...] = s
    part.partition(n - 1, axis=1)
    t = part[:, n - 1].copy()
    flat = np.flatnonzero(s <= (t * (1.0 + 1e-14))[:, None])  # row-major: reference order within a row
    rows = flat // m
    cols = flat - rows * m
    dc = np.sqrt(s.reshape(-1).take(flat))
    r = np.sqrt(t)[rows]
    near = dc < r
    eq = dc == r
    need = n - np.bincount(rows[near], minlength=q)
    n_eq = np.bincount(rows[eq], minlength=q)
    eq_rank = np.cumsum(eq) - np.repeat(np.cumsum(n_eq) - n_eq, np.bincount(rows, minlength=q))  # 1, 2, .. in a row
    chosen = near | (eq & (eq_rank <= need[rows]))
    chosen &= lc_flags(query_quality[rows], ref_quality[cols], count)
    return _lc_score(n, np.bincount(rows[chosen], minlength=q), count)


def lc_counts(d: np.ndarray, flags: np.ndarray, n: int, count: str = "not_better") -> np.ndarray:
    """Local-competition scores from ``#{j among the min(n, m) nearest columns of row i of d : flags[i, j]}`` for
    ``(q, m)`` behaviour distances ``d`` (nearest with ties at the boundary taken in column order) and the flags of
    :func:`lc_flags`: ``n`` minus that number (``"not_better"``) or the number itself (``"worse"``).

    Columns that are padding (``d = inf``, flag False) never change a count, so rows of different lengths
    can share one padded matrix (:meth:`MultiObjectiveScorer._local_competition_singles`)."""
    kk = min(n, d.shape[1])
    if kk == d.shape[1]:
        return _lc_score(n, flags.sum(axis=1), count)
    # the kk nearest with ties at the boundary taken in reference order (= a stable argsort's first kk), O(q m)
    kth = np.partition(d, kk - 1, axis=1)[:, kk - 1: kk]
    near = d < kth
    eq = d == kth
    need = kk - near.sum(axis=1, keepdims=True)
    tie = (eq.sum(axis=1, keepdims=True) > need).ravel()  # more equal-distance candidates than places left
    near |= eq
    if tie.any():
        e = eq[tie]
        near[tie] = (d[tie] < kth[tie]) | (e & (np.cumsum(e, axis=1) <= need[tie]))
    return _lc_score(n, (near & flags).sum(axis=1), count)


@dataclass(frozen=True)
class LocalCompetition:
    """Local-competition settings: ``n`` nearest neighbours; ``use_archive`` = neighbours from population ∪
    novelty archive (NS-LC, NSS-LC, NS-SS-LC, SSA-LC) or the population only (SS-LC, thesis §3.3.1); ``count``
    one of :data:`LC_COUNTS`; ``space`` one of :data:`LC_SPACES` (pickles from before it existed read the class
    default, ``"behaviour"``)."""

    n: int = 5
    use_archive: bool = True
    metric: str = "euclidean"
    count: str = "not_better"
    space: str = "behaviour"
