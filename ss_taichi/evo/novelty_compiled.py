"""The novelty k-nearest-neighbour means of many runs in one compiled call (Numba), bit for bit the reference.

The reference (:func:`ss_taichi.evo.novelty.knn_means_many`) takes the ``k`` smallest distances
``sqrt(dx*dx + dy*dy)`` in increasing order (SciPy's k-d tree for a re-scoring of the population, the sorted
partition of the dense distances otherwise) and averages them with NumPy's pairwise sum. Here every run's
references are sorted by ``x`` once and each query sweeps outwards from its own ``x`` until the gap in ``x`` alone
exceeds its ``k``-th best, keeping the ``k`` smallest squared distances in increasing order: the same values (the
``k`` smallest are a unique multiset, ties included), summed in the same order
(:func:`~ss_taichi.evo.numpy_sums.pairwise_sum`); tests/evo/test_novelty_compiled.py.
"""

from __future__ import annotations

import numba
import numpy as np

from ss_taichi.evo import novelty
from ss_taichi.evo.numpy_sums import pairwise_sum

__all__ = ["knn_means_many"]

_jit = numba.njit(cache=True, nogil=True)

#: up to this many queries in a run, each scans all references; more share one sort of the references by ``x``
BRUTE_FORCE_QUERIES = 8


@_jit
def _offer(best, n, kk, d2):
    """Insert ``d2`` into ``best[:n]`` (increasing, at most ``kk`` kept); returns the new count."""
    if n < kk:
        pos = n
        n += 1
    elif d2 < best[kk - 1]:
        pos = kk - 1
    else:
        return n
    while pos > 0 and best[pos - 1] > d2:
        best[pos] = best[pos - 1]
        pos -= 1
    best[pos] = d2
    return n


@_jit
def _knn_means_kernel(queries, q_start, q_count, refs, r_start, r_count, k, out):
    """For each run ``j``: the mean distance of queries ``q_start[j] : q_start[j] + q_count[j]`` (rows of ``(Q, 2)``
    ``queries``) to their ``min(k, m)`` nearest of references ``r_start[j] : r_start[j] + m`` (``m = r_count[j]``,
    rows of ``(M, 2)`` ``refs``), written into ``out`` ``(Q,)``; 0 where a run has no references."""
    best = np.empty(max(k, 1))
    for j in range(q_count.shape[0]):
        m = r_count[j]
        q0 = q_start[j]
        if m == 0:
            for qi in range(q0, q0 + q_count[j]):
                out[qi] = 0.0
            continue
        kk = min(k, m)
        r0 = r_start[j]
        if q_count[j] <= BRUTE_FORCE_QUERIES:  # a newborn or a few: scan the references, no sort
            for qi in range(q0, q0 + q_count[j]):
                qx = queries[qi, 0]
                qy = queries[qi, 1]
                n = 0
                for t in range(r0, r0 + m):
                    dx = qx - refs[t, 0]
                    dy = qy - refs[t, 1]
                    n = _offer(best, n, kk, dx * dx + dy * dy)
                for t in range(kk):
                    best[t] = np.sqrt(best[t])
                out[qi] = pairwise_sum(best, 0, kk) / kk
            continue
        order = np.argsort(refs[r0:r0 + m, 0])
        sx = np.empty(m)
        sy = np.empty(m)
        for t in range(m):
            sx[t] = refs[r0 + order[t], 0]
            sy[t] = refs[r0 + order[t], 1]
        for qi in range(q0, q0 + q_count[j]):
            qx = queries[qi, 0]
            qy = queries[qi, 1]
            hi = np.searchsorted(sx, qx)
            lo = hi - 1
            n = 0
            while lo >= 0 or hi < m:
                gap_lo = qx - sx[lo] if lo >= 0 else np.inf
                gap_hi = sx[hi] - qx if hi < m else np.inf
                if gap_lo <= gap_hi:
                    if n == kk and gap_lo * gap_lo >= best[kk - 1]:
                        break  # every reference left of lo and right of hi is at least as far in x alone
                    dx = qx - sx[lo]
                    dy = qy - sy[lo]
                    lo -= 1
                else:
                    if n == kk and gap_hi * gap_hi >= best[kk - 1]:
                        break
                    dx = qx - sx[hi]
                    dy = qy - sy[hi]
                    hi += 1
                n = _offer(best, n, kk, dx * dx + dy * dy)
            for t in range(kk):
                best[t] = np.sqrt(best[t])
            out[qi] = pairwise_sum(best, 0, kk) / kk


def knn_means_many(queries: list[np.ndarray], refs: list[np.ndarray], k: int,
                   metric: str = "euclidean") -> list[np.ndarray]:
    """:func:`ss_taichi.evo.novelty.knn_means_many`, compiled: per run ``j``, the mean distance of each of the
    ``(q_j, 2)`` ``queries[j]`` to its ``k`` nearest of the ``(m_j, 2)`` ``refs[j]``, every run in one call.

    Returns ``(q_j,)`` float64 arrays, bit for bit the reference's; other metrics and widths go to the reference.
    """
    if metric != "euclidean" or any(q.ndim != 2 or q.shape[1] != 2 for q in queries) \
            or any(r.ndim != 2 or r.shape[1] != 2 for r in refs):
        return novelty.knn_means_many(queries, refs, k, metric)
    if not queries:
        return []
    q_count = np.fromiter((len(q) for q in queries), np.int64, len(queries))
    r_count = np.fromiter((len(r) for r in refs), np.int64, len(refs))
    q_start = np.zeros_like(q_count)
    np.cumsum(q_count[:-1], out=q_start[1:])
    r_start = np.zeros_like(r_count)
    np.cumsum(r_count[:-1], out=r_start[1:])
    all_q = np.concatenate(queries).astype(np.float64, copy=False)
    all_r = np.concatenate(refs).astype(np.float64, copy=False)
    means = np.empty(len(all_q))
    _knn_means_kernel(all_q, q_start, q_count, all_r, r_start, r_count, int(k), means)
    return [means[a: a + n] for a, n in zip(q_start.tolist(), q_count.tolist())]
