"""NSGA-II pieces (Deb et al. 2002), the package's pymoo boundary: non-dominated ranks, crowding distances,
rank-and-crowding survival, binary tournaments on (rank, crowding), and the scalar NEAT fitness that orders
individuals as the crowded comparison does (:func:`crowded_fitness`).

Used by the steady-state Pareto replacement (:mod:`ss_taichi.evo.replacement`; thesis §3.3, Fig. 3.2) and by the
generational NS-SS of the soft robots (thesis §5.2.1). Objectives are **maximised** everywhere in this package;
they are negated only at the pymoo calls here, which minimise (``libraries.md`` §1.1–§1.2). Ranks come from
pymoo's non-dominated sorting (in pymoo 0.6.2 ``NonDominatedSorting`` is ``moocore.pareto_rank``, called directly,
see :func:`_pareto_rank`; pin ``moocore>=0.3.2`` for duplicate rows), crowding distances from pymoo's ``"cd"``
crowding function.
"""

from __future__ import annotations

import numpy as np

__all__ = ["pareto_ranks", "crowding_distances", "crowding_by_front", "crowded_fitness", "rank_and_crowding",
           "binary_tournament", "survival", "tournament"]


def pareto_ranks(F: np.ndarray) -> np.ndarray:
    """Non-dominated rank (0 = first front) of each row of the ``(n, m)`` *maximised* objectives ``F``.

    Calls pymoo's :class:`NonDominatedSorting` on ``-F``; equal rows get equal ranks. Returns ``(n,)`` int64.
    """
    F = np.asarray(F, np.float64)
    if len(F) == 0:
        return np.zeros(0, np.int64)
    return np.asarray(_pareto_rank()(-F), np.int64)


def _pareto_rank():
    """pymoo 0.6.2's ``NonDominatedSorting().do`` (no dominator) is ``moocore.pareto_rank`` followed by a Python
    loop that turns ranks into fronts and back; the ranks are taken from ``moocore.pareto_rank`` directly (same
    numbers, ~4x faster at P = 250; ``tests/evo/test_replacement.py`` checks the two agree). Older pymoo without that
    delegation falls back to ``NonDominatedSorting``."""
    try:
        from moocore import pareto_rank  # noqa: PLC0415

        return pareto_rank
    except ImportError:  # pragma: no cover
        from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting  # noqa: PLC0415

        return lambda G: NonDominatedSorting().do(G, return_rank=True)[1]


def crowding_distances(F: np.ndarray) -> np.ndarray:
    """Crowding distance of each row of one front ``(n, m)`` (maximised objectives), from pymoo's ``"cd"``.

    pymoo conventions: extremes of each objective get ``inf``; gaps are normalised per objective by its range (an
    objective with zero range contributes 0) and summed over objectives divided by ``m``; fronts of one or two
    points are all ``inf``; duplicate rows are not filtered (ties are ordered stably by row).
    """
    from pymoo.operators.survival.rank_and_crowding.metrics import get_crowding_function  # noqa: PLC0415

    F = np.asarray(F, np.float64)
    if len(F) == 0:
        return np.zeros(0)
    return np.asarray(get_crowding_function("cd").do(-F), np.float64)


def crowding_by_front(F: np.ndarray, rank: np.ndarray) -> np.ndarray:
    """Crowding distance of each row of the ``(n, m)`` maximised objectives ``F`` within its front (``rank``:
    ``(n,)`` front numbers 0 .. R - 1, every front non-empty, e.g. :func:`pareto_ranks`), for all fronts in one
    pass. Returns ``(n,)``.

    Equal, bit for bit, to :func:`crowding_distances` of each front's rows taken in row order (tested): it is
    pymoo's ``calc_crowding_distance`` on ``-F`` written out over all fronts at once -- per objective a stable sort
    (pymoo's ``mergesort``) within each front, the gaps to the previous and next value (``-inf`` / ``inf`` past
    the ends), each divided by the front's range of that objective (a NaN quotient, i.e. a zero range or
    ``inf / inf``, counts 0), the two gaps added, the objectives summed in order (as ``np.sum`` over an ``(n, m)``
    array does) and divided by ``m``; fronts of one or two rows are all ``inf``. The readable NumPy version (the
    reference engine's); :func:`ss_taichi.evo.nsga2_compiled.crowding_by_front` is its compiled twin.
    """
    G = -np.asarray(F, np.float64)  # pymoo minimises
    rank = np.asarray(rank, np.int64)
    n, m = G.shape
    out = np.full(n, np.inf)
    if n == 0:
        return out
    rows = np.flatnonzero(np.bincount(rank)[rank] > 2)
    if not rows.size:
        return out
    G, front = G[rows], rank[rows]
    # Sorted by front, every objective's order has the same front labels: the segment bounds are computed once.
    labels = np.sort(front)
    first = np.ones(len(rows), bool)
    first[1:] = labels[1:] != labels[:-1]
    last = np.ones(len(rows), bool)
    last[:-1] = first[1:]
    segment = np.cumsum(first) - 1  # (rows,) front segment of each sorted position
    seg_first, seg_last = np.flatnonzero(first)[segment], np.flatnonzero(last)[segment]
    terms = np.empty((len(rows), m))
    for k in range(m):
        order = np.lexsort((G[:, k], front))  # by front, then value; stable: ties in row order (pymoo's mergesort)
        v = G[order, k]
        previous = np.concatenate(([-np.inf], v[:-1]))
        previous[first] = -np.inf
        following = np.concatenate((v[1:], [np.inf]))
        following[last] = np.inf
        norm = v[seg_last] - v[seg_first]  # = max - min of the front (a NaN sorts last and propagates, as in np.max)
        norm[norm == 0] = np.nan
        with np.errstate(invalid="ignore"):
            to_last = (v - previous) / norm
            to_next = (following - v) / norm
        to_last[np.isnan(to_last)] = 0.0
        to_next[np.isnan(to_next)] = 0.0
        terms[order, k] = to_last + to_next
    out[rows] = np.sum(terms, axis=1) / m
    return out


def crowded_fitness(rank: np.ndarray, crowding: np.ndarray | None = None) -> np.ndarray:
    """A positive scalar per individual that orders individuals exactly as NSGA-II's crowded comparison does: a
    lower front first, then, within a front, a larger crowding distance; equal (front, crowding) pairs get equal
    values (docs/algorithms.md decision 30).

    With ``R = rank.max() + 1`` fronts, individual ``i`` of front ``r_i`` (``n_r`` members) gets::

        fitness_i = (R - r_i) + q_i,   q_i = #{j in front r_i : crowding_j < crowding_i} / n_r  in [0, 1)

    so the last front lies in [1, 2) and the first in [R, R + 1); ``inf`` crowding distances (a front's extremes,
    every member of a front of one or two) are equal to each other and larger than any finite one.
    ``crowding=None`` ranks by front only (``q = 0``: NSGA-III's selection, which has no crowding).

    Args:
        rank: ``(n,)`` front numbers 0 .. R - 1, every front non-empty (as :func:`pareto_ranks` gives).
        crowding: ``(n,)`` crowding distances within the fronts (:func:`crowding_by_front`; not NaN, which finite
            objectives never give), or None.

    Returns ``(n,)`` float64. The readable NumPy version (the reference engine's);
    :func:`ss_taichi.evo.nsga2_compiled.crowded_fitness` is its compiled twin.
    """
    rank = np.asarray(rank, np.int64)
    n = len(rank)
    if n == 0:
        return np.zeros(0)
    fitness = (int(rank.max()) + 1 - rank).astype(np.float64)
    if crowding is None:
        return fitness
    crowding = np.asarray(crowding, np.float64)
    order = np.lexsort((crowding, rank))  # by front, then crowding distance (stable)
    r, c = rank[order], crowding[order]
    position = np.arange(n)
    new_front = np.ones(n, bool)
    new_front[1:] = r[1:] != r[:-1]
    new_value = new_front.copy()
    new_value[1:] |= c[1:] != c[:-1]
    front_start = np.maximum.accumulate(np.where(new_front, position, 0))
    value_start = np.maximum.accumulate(np.where(new_value, position, 0))  # the first of equal crowding values
    below = np.empty(n, np.int64)
    below[order] = value_start - front_start  # members of the front with a smaller crowding distance
    return fitness + below / np.bincount(rank)[rank]


def rank_and_crowding(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(ranks, crowding)`` of every row of ``F`` (maximised), crowding computed within each front."""
    rank = pareto_ranks(F)
    crowd = np.zeros(len(F))
    for r in np.unique(rank):
        idx = np.flatnonzero(rank == r)
        crowd[idx] = crowding_distances(F[idx])
    return rank, crowd


def binary_tournament(a: int, b: int, rank: np.ndarray, crowding, rng: np.random.Generator) -> int:
    """NSGA-II's crowded comparison of individuals ``a`` and ``b`` (indices into ``rank``): the lower rank wins,
    then the larger crowding distance (``crowding(i)`` is called only for equal ranks; ``None`` skips it), then a
    coin flip (pymoo's ``compare(..., return_random_if_equal=True)`` semantics).

    The comparisons are pymoo's ``compare`` written out (it draws nothing unless values are equal, and then only
    with ``return_random_if_equal``; calling it costs more than the rest of a tournament)."""
    ra, rb = rank[a], rank[b]
    if ra < rb:
        return int(a)
    if ra > rb:
        return int(b)
    if crowding is not None:
        ca, cb = crowding(a), crowding(b)
        if ca > cb:
            return int(a)
        if ca < cb:
            return int(b)
    return int(a if rng.random() < 0.5 else b)



def survival(objectives: np.ndarray, n_survive: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of the ``n_survive`` NSGA-II survivors of ``(n, m)`` maximised objectives.

    Whole fronts are taken in rank order; the front that does not fit is truncated by descending crowding
    distance, ties broken by a random permutation from ``rng``. Returns ``(n_survive,)`` int64, sorted by
    (rank, -crowding).
    """
    rank, crowding = rank_and_crowding(objectives)
    n = len(rank)
    if n_survive > n:
        raise ValueError(f"n_survive ({n_survive}) exceeds the {n} candidates")
    perm = rng.permutation(n)
    order = perm[np.lexsort((-crowding[perm], rank[perm]))]
    return order[:n_survive].astype(np.int64)


def tournament(rank: np.ndarray, crowding: np.ndarray, n_select: int, rng: np.random.Generator) -> np.ndarray:
    """Binary tournaments: lower rank wins, then larger crowding, then a coin flip. Returns ``(n_select,)``."""
    n = len(rank)
    a = rng.integers(n, size=n_select)
    b = rng.integers(n, size=n_select)
    coin = rng.random(n_select) < 0.5
    a_wins = (rank[a] < rank[b]) | ((rank[a] == rank[b]) & (
        (crowding[a] > crowding[b]) | ((crowding[a] == crowding[b]) & coin)))
    return np.where(a_wins, a, b).astype(np.int64)
