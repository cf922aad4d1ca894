"""The thesis' analyses on run rows of the results store (pure functions; the figures are in ``ss_taichi.report``).

* efficiency: mean evaluations to solve with 95 % CI (:func:`ss_taichi.maze.search.summarise`: unsolved runs
  counted at the budget, thesis §4.1.3, and over the solved runs only);
* robustness: successes over evaluations (Fig. 4.6);
* tournament: percentage of instances where the row algorithm has strictly more successes than the column one,
  with the column averages as last row and the row averages as last column (Tables 4.3, 5.2, 6.3);
* Tukey's HSD between algorithms (``scipy.stats.tukey_hsd``) on evaluations to solve (unsolved at the budget);
* the two tests quoted for every claimed difference between two cells: Fisher's exact test on the successes and
  the two-sided Mann-Whitney U test on the evaluations to solve, unsolved at the budget (:func:`difference_tests`);
* entropy of final positions, Table 4.1: ``H = -(1/log C) sum_i (v_i/V) log(v_i/V)`` over ``C`` grid cells.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from types import SimpleNamespace

import numpy as np

from ss_taichi.statistics import mean_with_ci

__all__ = ["efficiency", "tests_against_quoted", "robustness_curve", "tournament", "tukey", "difference_tests", "position_entropy", "visit_grid",
           "complexity", "ALGORITHM_LABELS", "label"]

#: Names as the thesis prints them.
ALGORITHM_LABELS = {"os": "OS", "rs": "RS", "ns": "NS", "ss": "SS", "ss-r": "SS_r", "ss-np": "SS_np", "nss": "NSS",
                    "ns-ss": "NS-SS", "ns-lc": "NS-LC", "ss-lc": "SS-LC", "nss-lc": "NSS-LC", "ns-ss-lc": "NS-SS-LC",
                    "ssa-lc": "SSA-LC"}


def label(algorithm: str) -> str:
    return ALGORITHM_LABELS.get(algorithm, algorithm)


def efficiency(rows: Sequence[dict]) -> dict:
    """:func:`ss_taichi.maze.search.summarise` of the store rows of one cell."""
    from ss_taichi.maze.search import summarise  # noqa: PLC0415  (Numba, SciPy import cost)

    results = [SimpleNamespace(evaluations_to_solve=r["evaluations_to_solve"],
                               connections=r["connections"] if r["connections"] is not None else math.nan,
                               hidden_nodes=r["hidden_nodes"] if r["hidden_nodes"] is not None else math.nan)
               for r in rows]
    budget = max((r["max_evaluations"] for r in rows), default=0)
    return summarise(results, budget)


def at_budget(rows: Sequence[dict]) -> np.ndarray:
    """Evaluations to solve per run, unsolved runs counted at the budget."""
    return np.asarray([r["evaluations_to_solve"] if r["evaluations_to_solve"] is not None else r["max_evaluations"]
                       for r in rows], np.float64)


def robustness_curve(rows: Sequence[dict], grid: np.ndarray) -> np.ndarray:
    """Successes (runs solved within ``e`` evaluations) for each ``e`` in ``grid``."""
    solved = np.sort([r["evaluations_to_solve"] for r in rows if r["evaluations_to_solve"] is not None])
    return np.searchsorted(solved, np.asarray(grid), side="right")


def tournament(successes: dict[str, dict[str, int]], algorithms: Sequence[str]) -> np.ndarray:
    """``(A+1, A+1)`` percentages: entry ``[i, j]`` = % of instances where algorithm ``i`` has strictly more
    successes than ``j``; row ``A`` = column means, column ``A`` = row means (diagonal excluded); ``nan`` on the
    diagonal. ``successes[instance][algorithm]`` = successes."""
    a = len(algorithms)
    instances = [i for i in successes if all(alg in successes[i] for alg in algorithms)]
    out = np.full((a + 1, a + 1), np.nan)
    if not instances:
        return out
    for i, ai in enumerate(algorithms):
        for j, aj in enumerate(algorithms):
            if i != j:
                out[i, j] = 100.0 * np.mean([successes[k][ai] > successes[k][aj] for k in instances])
    off = ~np.eye(a, dtype=bool)
    for i in range(a):
        out[i, a] = np.mean(out[i, :a][off[i]]) if a > 1 else np.nan
        out[a, i] = np.mean(out[:a, i][off[:, i]]) if a > 1 else np.nan
    return out


def tukey(groups: dict[str, np.ndarray]) -> list[dict]:
    """Tukey's HSD between every pair of groups (``scipy.stats.tukey_hsd``); rows with the mean difference
    (first minus second), its 95 % confidence interval and the adjusted p-value. Needs >= 2 groups of >= 2."""
    names = [n for n, g in groups.items() if len(g) >= 2]
    if len(names) < 2:
        return []
    from scipy.stats import tukey_hsd  # noqa: PLC0415

    data = [np.asarray(groups[n], np.float64) for n in names]
    if all(np.ptp(d) == 0 for d in data) and len({float(d[0]) for d in data}) == 1:
        return [{"a": names[i], "b": names[j], "diff": 0.0, "low": 0.0, "high": 0.0, "p": 1.0}
                for i in range(len(names)) for j in range(i + 1, len(names))]
    res = tukey_hsd(*data)
    ci = res.confidence_interval(0.95)
    out = []
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            out.append({"a": names[i], "b": names[j], "diff": float(data[i].mean() - data[j].mean()),
                        "low": float(ci.low[i, j]), "high": float(ci.high[i, j]), "p": float(res.pvalue[i, j])})
    return out


def difference_tests(rows_a: Sequence[dict], rows_b: Sequence[dict]) -> dict:
    """Two-sided p-values of the difference between two cells' runs: ``fisher_p``, Fisher's exact test on the
    2 x 2 table of solved / unsolved runs, and ``mann_whitney_p``, the Mann-Whitney U test on the evaluations to
    solve with unsolved runs at the budget (:func:`at_budget`). ``nan`` where a side has no runs; 1 where every
    value on both sides is the same (no difference to rank)."""
    if not rows_a or not rows_b:
        return {"fisher_p": math.nan, "mann_whitney_p": math.nan}
    from scipy import stats  # noqa: PLC0415  (SciPy import cost: only when a report compares cells)

    solved_a = sum(r["evaluations_to_solve"] is not None for r in rows_a)
    solved_b = sum(r["evaluations_to_solve"] is not None for r in rows_b)
    table = [[solved_a, len(rows_a) - solved_a], [solved_b, len(rows_b) - solved_b]]
    a, b = at_budget(rows_a), at_budget(rows_b)
    if np.ptp(np.concatenate([a, b])) == 0:
        mann_whitney = 1.0
    else:
        mann_whitney = float(stats.mannwhitneyu(a, b, alternative="two-sided").pvalue)
    return {"fisher_p": float(stats.fisher_exact(table)[1]), "mann_whitney_p": mann_whitney}


def tests_against_quoted(rows: Sequence[dict], *, successes: tuple[int, int] | None = None,
                         mean_ci: tuple[float, float] | None = None, runs: int | None = None) -> dict:
    """Two-sided p-values of a cell's runs against a result known only by its summary (the thesis' text):
    ``fisher_p``, Fisher's exact test of the solved / unsolved runs against ``successes = (solved, runs)``, and
    ``welch_p``, Welch's t-test of the budget-counted evaluations (:func:`at_budget`) against ``mean_ci = (mean,
    95 % CI half-width)`` over ``runs`` runs, the CI read as a Student-t interval (sd = ci / t(0.975, runs - 1) *
    sqrt(runs)). ``nan`` where the summary or the runs are missing, or neither side has any spread."""
    from scipy import stats  # noqa: PLC0415

    out = {"fisher_p": math.nan, "welch_p": math.nan}
    if not rows:
        return out
    if successes is not None:
        solved = sum(r["evaluations_to_solve"] is not None for r in rows)
        k, n = successes
        out["fisher_p"] = float(stats.fisher_exact([[solved, len(rows) - solved], [k, n - k]])[1])
    ours = at_budget(rows)
    if mean_ci is not None and runs is not None and runs > 1 and len(ours) > 1:
        mean, ci = mean_ci
        sd = ci / stats.t.ppf(0.975, runs - 1) * math.sqrt(runs)
        if np.ptp(ours) == 0 and sd == 0:
            return out
        out["welch_p"] = float(stats.ttest_ind_from_stats(ours.mean(), ours.std(ddof=1), len(ours), mean, sd, runs,
                                                          equal_var=False).pvalue)
    return out


def visit_grid(positions: np.ndarray, bounds: tuple[float, float, float, float], cell: float) -> np.ndarray:
    """Counts of final positions per ``cell`` × ``cell`` grid square over the maze box ``(xmin, ymin, xmax, ymax)``:
    an ``(ny, nx)`` array (row = y)."""
    xmin, ymin, xmax, ymax = bounds
    nx, ny = max(1, math.ceil((xmax - xmin) / cell)), max(1, math.ceil((ymax - ymin) / cell))
    if len(positions) == 0:
        return np.zeros((ny, nx), np.int64)
    ix = np.clip(((positions[:, 0] - xmin) / cell).astype(np.int64), 0, nx - 1)
    iy = np.clip(((positions[:, 1] - ymin) / cell).astype(np.int64), 0, ny - 1)
    return np.bincount(iy * nx + ix, minlength=nx * ny).reshape(ny, nx)


def position_entropy(counts: np.ndarray) -> float:
    """Table 4.1: ``H = -(1/log C) sum_i (v_i/V) log(v_i/V)``, ``C`` = number of cells, in [0, 1]."""
    counts = np.asarray(counts, np.float64).ravel()
    c, v = counts.size, counts.sum()
    if c < 2 or v <= 0:
        return math.nan
    p = counts[counts > 0] / v
    return float(-(p * np.log(p)).sum() / math.log(c))


def complexity(rows: Sequence[dict], *, solved_only: bool = True) -> dict:
    """Mean ± 95 % CI of the champions' enabled connections and hidden nodes (solved runs, as Table 4.2)."""

    use = [r for r in rows if r["solved"] or not solved_only]
    conn = mean_with_ci([r["connections"] for r in use if r["connections"] is not None])
    hid = mean_with_ci([r["hidden_nodes"] for r in use if r["hidden_nodes"] is not None])
    return {"n": len(use), "connections": conn[0], "connections_ci": conn[1], "hidden_nodes": hid[0],
            "hidden_nodes_ci": hid[1]}
