"""The NEAT fitness of species breeding under NSGA-II compiled with Numba: bit for bit
:func:`ss_taichi.evo.nsga2.crowding_by_front` and :func:`ss_taichi.evo.nsga2.crowded_fitness` (the reference
engine's NumPy versions, the oracle; the compiled engine's, :mod:`ss_taichi.evo.engines`). A population of 250 has
some 10-30 fronts of a few points each, where NumPy's per-call overhead is most of the work: compiled loops over
the fronts cost a fraction of it (docs/algorithms.md decision 30).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["crowding_by_front", "crowding_distances", "crowded_fitness"]

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")  # NumPy's division: x / nan, inf / inf give nan


@_jit
def _fronts(rank, n_fronts):
    """``(rows, start)``: the rows of front ``f`` are ``rows[start[f]:start[f + 1]]``, in row order."""
    n = rank.shape[0]
    start = np.zeros(n_fronts + 1, np.int64)
    for i in range(n):
        start[rank[i] + 1] += 1
    for f in range(n_fronts):
        start[f + 1] += start[f]
    fill = start[:-1].copy()
    rows = np.empty(n, np.int64)
    for i in range(n):
        rows[fill[rank[i]]] = i
        fill[rank[i]] += 1
    return rows, start


@_jit
def _before(a, b):
    """NumPy's sort order of floats: ``a`` before ``b`` (NaN last)."""
    return a < b or (b != b and a == a)


@_jit
def _stable_order(values, size, order):
    """``order[:size]`` := ``np.argsort(values[:size], kind="stable")`` (equal values keep their order, NaN last):
    insertion sort for the small fronts that are the rule, NumPy's merge sort above 32 values."""
    if size > 32:
        order[:size] = np.argsort(values[:size], kind="mergesort")
        return
    for j in range(size):
        key = values[j]
        i = j
        while i > 0 and _before(key, values[order[i - 1]]):
            order[i] = order[i - 1]
            i -= 1
        order[i] = j


@_jit
def front_crowding(G, rank, n_fronts):
    """Crowding distance of each row of the ``(n, m)`` *minimised* objectives ``G`` within its front, as pymoo's
    ``calc_crowding_distance`` computes it for the front's rows in row order (stable sort per objective, gaps to the
    neighbours with ``-inf`` / ``inf`` past the ends, divided by the front's range, NaN counts 0, the two gaps added,
    summed over the objectives in order, divided by ``m``); fronts of one or two rows are ``inf``. ``(n,)``."""
    n, m = G.shape
    out = np.full(n, np.inf)
    rows, start = _fronts(rank, n_fronts)
    total = np.empty(n)  # work buffers, used front by front
    column = np.empty(n)
    order = np.empty(n, np.int64)
    for f in range(n_fronts):
        size = start[f + 1] - start[f]
        if size <= 2:
            continue
        members = rows[start[f]: start[f + 1]]
        total[:size] = 0.0
        for k in range(m):
            for j in range(size):
                column[j] = G[members[j], k]
            _stable_order(column, size, order)
            low, high = column[order[0]], column[order[size - 1]]
            norm = high - low  # = max - min (a NaN sorts last and propagates, as in np.max)
            if norm == 0:
                norm = np.nan
            for j in range(size):
                v = column[order[j]]
                previous = column[order[j - 1]] if j > 0 else -np.inf
                following = column[order[j + 1]] if j < size - 1 else np.inf
                to_last = (v - previous) / norm
                to_next = (following - v) / norm
                if to_last != to_last:
                    to_last = 0.0
                if to_next != to_next:
                    to_next = 0.0
                total[order[j]] += to_last + to_next  # 0.0 + t0 = t0, then in objective order, as np.sum
        for j in range(size):
            out[members[j]] = total[j] / m
    return out


@_jit
def front_fitness(rank, crowding, n_fronts):
    """``(n_fronts - rank_i) + #{j in i's front : crowding_j < crowding_i} / |front|`` for every row. ``(n,)``."""
    n = rank.shape[0]
    out = np.empty(n)
    rows, start = _fronts(rank, n_fronts)
    values = np.empty(n)
    order = np.empty(n, np.int64)
    for f in range(n_fronts):
        size = start[f + 1] - start[f]
        members = rows[start[f]: start[f + 1]]
        for j in range(size):
            values[j] = crowding[members[j]]
        _stable_order(values, size, order)
        below = 0
        for j in range(size):
            if j > 0 and values[order[j]] != values[order[j - 1]]:
                below = j  # the members before this one all have smaller crowding distances
            out[members[order[j]]] = float(n_fronts - f) + below / size
    return out


def crowding_by_front(F: np.ndarray, rank: np.ndarray) -> np.ndarray:
    """:func:`ss_taichi.evo.nsga2.crowding_by_front`, compiled: ``(n,)`` crowding distances of the ``(n, m)``
    maximised objectives ``F`` within their fronts ``rank`` ``(n,)``."""
    rank = np.ascontiguousarray(rank, np.int64)
    if len(rank) == 0:
        return np.zeros(0)
    return front_crowding(-np.ascontiguousarray(F, np.float64), rank, int(rank.max()) + 1)


def crowding_distances(F: np.ndarray) -> np.ndarray:
    """:func:`ss_taichi.evo.nsga2.crowding_distances` (pymoo's ``"cd"`` of one front ``(n, m)``), compiled: the
    one-front case of :func:`crowding_by_front`, bit for bit pymoo's values without its per-call set-up."""
    return crowding_by_front(F, np.zeros(len(F), np.int64))


def crowded_fitness(rank: np.ndarray, crowding: np.ndarray | None = None) -> np.ndarray:
    """:func:`ss_taichi.evo.nsga2.crowded_fitness`, compiled: ``(n,)`` ``(R - rank) + q`` (``q = 0`` without
    ``crowding``)."""
    rank = np.ascontiguousarray(rank, np.int64)
    if len(rank) == 0:
        return np.zeros(0)
    fronts = int(rank.max()) + 1
    if crowding is None:
        return (fronts - rank).astype(np.float64)
    return front_fitness(rank, np.ascontiguousarray(crowding, np.float64), fronts)
