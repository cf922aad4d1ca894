"""Generational NSGA-II pieces (Deb et al. 2002) for NS-SS on soft robots (thesis §5.2.1).

Objectives are **maximised** everywhere in this module (novelty and surprise); they are negated only at the
pymoo calls, which minimise (``libraries.md`` §1.1–§1.2). Kept small and self-contained: non-dominated ranks
and crowding distances, rank-and-crowding survival, and the binary tournament on (rank, crowding).
"""

from __future__ import annotations

import numpy as np

__all__ = ["ranks_and_crowding", "survival", "tournament"]


def ranks_and_crowding(objectives: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Non-dominated rank (0 = first front) and crowding distance of each row.

    Args:
        objectives: ``(n, m)`` objective values, larger is better.
    Returns:
        ``rank (n,)`` int64 and ``crowding (n,)`` float64 (``inf`` at each front's extremes and for fronts of at
        most two points; computed within each front, as in NSGA-II).
    """
    from pymoo.operators.survival.rank_and_crowding.metrics import calc_crowding_distance  # noqa: PLC0415
    from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting  # noqa: PLC0415

    f = -np.asarray(objectives, np.float64)  # pymoo minimises
    n = f.shape[0]
    rank = np.zeros(n, np.int64)
    crowding = np.zeros(n)
    if n == 0:
        return rank, crowding
    fronts = NonDominatedSorting().do(f)
    for r, front in enumerate(fronts):
        front = np.asarray(front, np.int64)
        rank[front] = r
        crowding[front] = np.inf if len(front) <= 2 else calc_crowding_distance(f[front])
    return rank, crowding


def survival(objectives: np.ndarray, n_survive: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of the ``n_survive`` NSGA-II survivors of ``(n, m)`` maximised objectives.

    Whole fronts are taken in rank order; the front that does not fit is truncated by descending crowding
    distance, ties broken by a random permutation from ``rng``. Returns ``(n_survive,)`` int64, sorted by
    (rank, -crowding).
    """
    rank, crowding = ranks_and_crowding(objectives)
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
