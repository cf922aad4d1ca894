"""NSGA-II pieces (Deb et al. 2002), the package's pymoo boundary: non-dominated ranks, crowding distances,
rank-and-crowding survival and binary tournaments on (rank, crowding).

Used by the steady-state Pareto replacement (:mod:`ss_taichi.evo.replacement`; thesis §3.3, Fig. 3.2) and by the
generational NS-SS of the soft robots (thesis §5.2.1). Objectives are **maximised** everywhere in this package;
they are negated only at the pymoo calls here, which minimise (``libraries.md`` §1.1–§1.2). Ranks come from
pymoo's non-dominated sorting (in pymoo 0.6.2 ``NonDominatedSorting`` is ``moocore.pareto_rank``, called directly,
see :func:`_pareto_rank`; pin ``moocore>=0.3.2`` for duplicate rows), crowding distances from pymoo's ``"cd"``
crowding function.
"""

from __future__ import annotations

import numpy as np

__all__ = ["pareto_ranks", "crowding_distances", "rank_and_crowding", "binary_tournament", "survival", "tournament"]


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
