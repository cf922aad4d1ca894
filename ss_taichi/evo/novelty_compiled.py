"""The novelty k-nearest-neighbour means of many runs in one compiled call (Numba), bit for bit the reference.

The reference (:func:`ss_taichi.evo.novelty.knn_means_many`) takes the ``k`` smallest distances
``sqrt(dx*dx + dy*dy)`` in increasing order (SciPy's k-d tree for a re-scoring of the population, the sorted
partition of the dense distances otherwise) and averages them with NumPy's pairwise sum. Here a newborn (or a few queries) scans its run's references, and the
periodic re-scoring buckets every run's references into a uniform grid once and visits, for each query, the rings
of cells around its own until no unvisited cell can hold a nearer reference, keeping the ``k`` smallest squared
distances in increasing order: the same values (the ``k`` smallest are a unique multiset, ties included), summed in
the same order (:func:`~ss_taichi.evo.numpy_sums.pairwise_sum`); tests/evo/test_novelty_compiled.py. (The grid
replaced a sweep of the references sorted by ``x``, 2.2x slower on maze populations, whose end points line up
along walls: BENCHMARKS.md, "Issue 18, fourth pass".)
"""

from __future__ import annotations

import numba
import numpy as np

from ss_taichi.evo import novelty
from ss_taichi.evo.numpy_sums import pairwise_sum

__all__ = ["knn_means_many"]

_jit = numba.njit(cache=True, nogil=True)

#: up to this many queries in a run, each scans all references; more share one grid of the references
BRUTE_FORCE_QUERIES = 8
#: references per grid cell, on average (2-4 measured level on maze populations, docs/prototypes/knn_sweep.py)
POINTS_PER_CELL = 3.0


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
def _scan(qx, qy, px, py, a, b, best, n, kk):
    """Offer the squared distances from ``(qx, qy)`` to points ``a : b`` of ``px`` / ``py``; returns the count."""
    for t in range(a, b):
        dx = qx - px[t]
        dy = qy - py[t]
        n = _offer(best, n, kk, dx * dx + dy * dy)
    return n


@_jit
def _grid_queries(queries, q0, n_queries, refs, r0, m, kk, out, best):
    """The means of queries ``q0 : q0 + n_queries`` over their ``kk`` nearest of references ``r0 : r0 + m``, through
    a uniform grid of about ``m / POINTS_PER_CELL`` cells over the references' bounding box: each query visits the
    rings of cells around its own until every unvisited cell is at least as far as its ``kk``-th best (the gap is
    shrunk by a relative 1e-7, so that a reference rounded into a neighbouring cell is never missed: stopping later
    only costs time). Queries with a non-finite coordinate scan every reference."""
    x0 = np.inf
    x1 = -np.inf
    y0 = np.inf
    y1 = -np.inf
    for t in range(r0, r0 + m):
        x0 = min(x0, refs[t, 0])
        x1 = max(x1, refs[t, 0])
        y0 = min(y0, refs[t, 1])
        y1 = max(y1, refs[t, 1])
    px = np.empty(m)
    py = np.empty(m)
    if not (np.isfinite(x0) and np.isfinite(x1) and np.isfinite(y0) and np.isfinite(y1)):
        gx = gy = 1  # a reference at infinity: one cell, i.e. a scan of them all
        sx = sy = 1.0
    else:
        w = max(x1 - x0, 1e-12)
        h = max(y1 - y0, 1e-12)
        side = np.sqrt(w * h * POINTS_PER_CELL / m)
        gx = min(int(w / side) + 1, 4 * m + 1)
        gy = min(int(h / side) + 1, 4 * m + 1)
        sx = w / gx
        sy = h / gy
    start = np.zeros(gx * gy + 1, np.int64)
    cell = np.empty(m, np.int64)
    for t in range(m):
        cx = min(max(int((refs[r0 + t, 0] - x0) / sx), 0), gx - 1) if gx > 1 else 0
        cy = min(max(int((refs[r0 + t, 1] - y0) / sy), 0), gy - 1) if gy > 1 else 0
        cell[t] = cy * gx + cx
        start[cell[t] + 1] += 1
    for c in range(gx * gy):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    for t in range(m):  # the references bucketed by cell, in input order within a cell
        c = cell[t]
        px[fill[c]] = refs[r0 + t, 0]
        py[fill[c]] = refs[r0 + t, 1]
        fill[c] += 1
    margin = 1e-7 * (1.0 + max(abs(x0), abs(x1), abs(y0), abs(y1))) if gx * gy > 1 else 0.0
    for qi in range(q0, q0 + n_queries):
        qx = queries[qi, 0]
        qy = queries[qi, 1]
        if gx * gy == 1 or not (np.isfinite(qx) and np.isfinite(qy)):
            n = _scan(qx, qy, px, py, 0, m, best, 0, kk)
        else:
            cx = min(max(int(np.floor((qx - x0) / sx)), 0), gx - 1)
            cy = min(max(int(np.floor((qy - y0) / sy)), 0), gy - 1)
            n = 0
            r = 0
            while True:  # ring r: the cells at Chebyshev distance r from the query's
                xlo, xhi, ylo, yhi = cx - r, cx + r, cy - r, cy + r
                for yy in range(max(ylo, 0), min(yhi, gy - 1) + 1):
                    row = yy * gx
                    if yy == ylo or yy == yhi:
                        n = _scan(qx, qy, px, py, start[row + max(xlo, 0)], start[row + min(xhi, gx - 1) + 1],
                                  best, n, kk)
                    else:
                        if xlo >= 0:
                            n = _scan(qx, qy, px, py, start[row + xlo], start[row + xlo + 1], best, n, kk)
                        if xhi < gx and xhi != xlo:
                            n = _scan(qx, qy, px, py, start[row + xhi], start[row + xhi + 1], best, n, kk)
                gap = np.inf  # to the nearest side of the visited block that has cells beyond it
                if xlo > 0:
                    gap = min(gap, qx - (x0 + xlo * sx))
                if xhi < gx - 1:
                    gap = min(gap, x0 + (xhi + 1) * sx - qx)
                if ylo > 0:
                    gap = min(gap, qy - (y0 + ylo * sy))
                if yhi < gy - 1:
                    gap = min(gap, y0 + (yhi + 1) * sy - qy)
                if gap == np.inf:
                    break  # every cell visited
                gap -= margin
                if n == kk and gap > 0 and gap * gap >= best[kk - 1]:
                    break
                r += 1
        for t in range(kk):
            best[t] = np.sqrt(best[t])
        out[qi] = pairwise_sum(best, 0, kk) / kk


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
        _grid_queries(queries, q0, q_count[j], refs, r0, m, kk, out, best)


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
