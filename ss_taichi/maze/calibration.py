"""Calibration bands of the very hard and extremely hard mazes (issue 20) and the rules that judge a design by them.

The thesis shows these two mazes only as pictures (Fig. 4.1c-d); a design of ours replaces one when, with that
maze's chapter-4 parameters (Table A.2: 500 or 1000 steps, 250,000 evaluations), its A* length and the baselines'
results fall into the bands below. The bands come from the thesis' numbers (§4.1.3, 100 runs) widened to what 20
runs can tell apart; surprise search is the outcome the maze is built to measure and is never a criterion.

* A* length (:func:`ss_taichi.maze.astar.shortest_path`, the project's convention): 442 (very hard) or 552
  (extremely hard) units, ± 3 %; the outer size the hard maze's; the goal reachable by the robot. Checked first:
  a design that fails them is not run.
* Objective search and random search: 0 solved.
* Novelty search: very hard 13-19 of 20 solved with a budget-counted mean (unsolved runs counted at the budget,
  thesis §4.1.3) of 95k-140k evaluations; extremely hard 6-14 of 20 with 155k-200k.

Judging (:func:`judge`): with exactly the band's number of runs (20) a criterion is ``PASS`` or ``FAIL`` on the
point values. With any other number of runs (a screen of 5) a criterion is ``consistent`` or ``inconsistent``:
the success count is consistent when its exact (Clopper-Pearson) 95 % interval for the success probability meets
the band's success rates (13/20-19/20, 6/20-14/20; the zero band is met only by zero successes), and the
budget-counted mean is consistent when its Student-t 95 % interval meets the band of means (a single run: when
the value lies in the band). A screen can thus reject a design (all runs solved early, or none solved), never
accept one: that takes the 20-run confirmation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ss_taichi.maze.astar import DEFAULT_CLEARANCE, shortest_path
from ss_taichi.maze.instances import ROBOT_RADIUS, Maze, resolve_maze
from ss_taichi.statistics import mean_with_ci

__all__ = ["Band", "BANDS", "TARGETS", "PASS", "FAIL", "CONSISTENT", "INCONSISTENT", "band_distance",
           "clopper_pearson", "check_geometry", "judge", "overall", "BOX_TOLERANCE", "ROBOT_CLEARANCE"]

PASS, FAIL, CONSISTENT, INCONSISTENT = "PASS", "FAIL", "consistent", "inconsistent"
#: Clearance of the robot's centre from every wall (its radius plus half a unit), for the reachability check and
#: the travel length (docs/maze.md, "Travel length, for designing mazes").
ROBOT_CLEARANCE = ROBOT_RADIUS + 0.5
#: How far (maze units) each side of a design's wall box may lie from the hard maze's.
BOX_TOLERANCE = 10.0


@dataclass(frozen=True)
class Band:
    """What a design must measure to replace the authored maze ``target``.

    Attributes:
        target: the maze it replaces (its chapter-4 parameters are the calibration's).
        astar: the thesis' A* length; ``astar_tolerance`` the relative band around it.
        runs: the runs the success and mean bands are stated for.
        ns_successes: inclusive range of novelty-search successes in ``runs`` runs.
        ns_mean: inclusive range of novelty search's budget-counted mean evaluations.
        zero: algorithms that must solve nothing.
        outer_like: the authored maze whose outer size a design keeps.
    """

    target: str
    astar: float
    ns_successes: tuple[int, int]
    ns_mean: tuple[float, float]
    astar_tolerance: float = 0.03
    runs: int = 20
    zero: tuple[str, ...] = ("os", "rs")
    outer_like: str = "hard"

    @property
    def astar_range(self) -> tuple[float, float]:
        return self.astar * (1 - self.astar_tolerance), self.astar * (1 + self.astar_tolerance)

    def criteria(self, algorithm: str) -> bool:
        """Whether ``algorithm``'s results are judged (the baselines); any other is reported only."""
        return algorithm == "ns" or algorithm in self.zero


BANDS = {
    "very_hard": Band("very_hard", 442.0, (13, 19), (95_000.0, 140_000.0)),
    "extremely_hard": Band("extremely_hard", 552.0, (6, 14), (155_000.0, 200_000.0)),
}
TARGETS = tuple(BANDS)


def clopper_pearson(successes: int, runs: int, confidence: float = 0.95) -> tuple[float, float]:
    """Exact two-sided ``confidence`` interval of a success probability from ``successes`` of ``runs``."""
    from scipy.stats import beta  # noqa: PLC0415  (SciPy import cost)

    alpha = 1.0 - confidence
    low = 0.0 if successes == 0 else float(beta.ppf(alpha / 2, successes, runs - successes + 1))
    high = 1.0 if successes == runs else float(beta.ppf(1 - alpha / 2, successes + 1, runs - successes))
    return low, high


def check_geometry(maze: Maze, band: Band) -> dict:
    """The checks made before anything runs: the A* length in the band, the robot able to reach the goal (A* at
    :data:`ROBOT_CLEARANCE`), and the outer size: each side of the walls' box within :data:`BOX_TOLERANCE` units
    of the hard maze's (issue 20: "same outer size as hard"; the hard maze's box is 3..195 x 5..202, the behaviour
    box 0..200 x 0..200). Also the travel length (octile metric at the robot's radius), for the designer. ``ok``
    is whether the design may run."""
    key = (np.ascontiguousarray(maze.walls, np.float32).tobytes(), tuple(maze.start), tuple(maze.goal))
    length, travel, reachable = _lengths(key)
    low, high = band.astar_range
    box = maze.bounds()
    reference = resolve_maze(band.outer_like).bounds()
    box_ok = all(abs(a - b) <= BOX_TOLERANCE for a, b in zip(box, reference, strict=True))
    astar_ok = math.isfinite(length) and low <= length <= high
    return {"astar": length if math.isfinite(length) else None, "astar_range": [low, high],
            "astar_verdict": PASS if astar_ok else FAIL, "reachable_by_robot": bool(reachable),
            "travel_length": travel if math.isfinite(travel) else None, "box": list(box),
            "reference_box": list(reference), "box_verdict": PASS if box_ok else FAIL,
            "ok": bool(astar_ok and reachable and box_ok)}


@lru_cache(maxsize=32)
def _lengths(key: tuple) -> tuple[float, float, bool]:
    """A* length, travel length and reachability of the maze ``key`` (walls' float32 bytes, start, goal): cached,
    since a calibration repeated to resume checks the same designs again."""
    walls = np.frombuffer(key[0], np.float32).reshape(-1, 4)
    maze = Maze(walls, key[1], 0.0, key[2])
    return (shortest_path(maze, DEFAULT_CLEARANCE).length, shortest_path(maze, ROBOT_RADIUS, "octile").length,
            shortest_path(maze, ROBOT_CLEARANCE).solvable)


def _meets(interval: tuple[float, float], band: tuple[float, float]) -> bool:
    return interval[0] <= band[1] and band[0] <= interval[1]


def band_distance(successes: int, runs: int, mean: float, band: Band) -> float:
    """How far novelty search's point estimates lie from the centre of ``band``, for ranking screened designs:
    the larger of the success rate's and the budget-counted mean's distances from their band's centre, each in
    half-widths of that band (0: the centre of both; 1: the edge of one, the other no farther out). A screen's
    verdicts cannot tell designs apart (a 5-run interval meets most bands); this says which to confirm first."""
    lo, hi = (v / band.runs for v in band.ns_successes)
    rate = abs(successes / runs - (lo + hi) / 2) / ((hi - lo) / 2)
    m_lo, m_hi = band.ns_mean
    return max(rate, abs(mean - (m_lo + m_hi) / 2) / ((m_hi - m_lo) / 2))


def judge(algorithm: str, evaluations_to_solve: Sequence[int | None], budget: int, band: Band) -> dict:
    """Statistics and verdicts of one algorithm's runs (``None`` = unsolved) against ``band`` (module docstring).

    Returns ``runs``, ``successes``, the budget-counted mean and its 95 % half-width (``mean``, ``ci``), the solved
    runs' mean and half-width (``solved_mean``, ``solved_ci``), and per criterion its band and verdict
    (``successes_band``/``successes_verdict``, ``mean_band``/``mean_verdict``; ``None`` where the algorithm has no
    such criterion), ``rule`` (``exact`` or ``screen``), ``verdict`` (the worst of its criteria) and, for novelty
    search, ``band_distance`` (:func:`band_distance`; ``None`` otherwise).
    """
    runs = len(evaluations_to_solve)
    solved = [int(e) for e in evaluations_to_solve if e is not None]
    at_budget = [int(e) if e is not None else int(budget) for e in evaluations_to_solve]
    mean, ci = mean_with_ci(at_budget)
    solved_mean, solved_ci = mean_with_ci(solved)
    k = len(solved)
    exact = runs == band.runs
    out = {"algorithm": algorithm, "runs": runs, "successes": k, "budget": int(budget), "mean": mean, "ci": ci,
           "solved_mean": solved_mean, "solved_ci": solved_ci, "rule": "exact" if exact else "screen",
           "successes_band": None, "successes_verdict": None, "successes_interval": None,
           "mean_band": None, "mean_verdict": None, "verdict": None, "band_distance": None}
    if runs == 0 or not band.criteria(algorithm):
        return out
    good, bad = (PASS, FAIL) if exact else (CONSISTENT, INCONSISTENT)
    if algorithm in band.zero:
        out["successes_band"] = [0, 0]
        out["successes_verdict"] = good if k == 0 else bad   # one success rules out a zero success rate
    else:
        lo, hi = band.ns_successes
        out["successes_band"] = [lo, hi]
        interval = clopper_pearson(k, runs)
        out["successes_interval"] = list(interval)
        ok = lo <= k <= hi if exact else _meets(interval, (lo / band.runs, hi / band.runs))
        out["successes_verdict"] = good if ok else bad
        out["mean_band"] = list(band.ns_mean)
        out["band_distance"] = band_distance(k, runs, mean, band)
        if exact or not math.isfinite(ci):
            ok = band.ns_mean[0] <= mean <= band.ns_mean[1]
        else:
            ok = _meets((mean - ci, mean + ci), band.ns_mean)
        out["mean_verdict"] = good if ok else bad
    verdicts = [v for v in (out["successes_verdict"], out["mean_verdict"]) if v is not None]
    out["verdict"] = bad if bad in verdicts else good
    return out


def overall(geometry: dict, judged: Sequence[dict], band: Band) -> str:
    """One design's verdict: ``FAIL`` (geometry, or a criterion failed on the band's run count), ``PASS`` (every
    criterion of every baseline passed on ``band.runs`` runs), else ``inconsistent`` / ``consistent`` (a screen,
    or baselines missing) or ``incomplete`` (no runs yet)."""
    if not geometry["ok"]:
        return FAIL
    verdicts = {j["algorithm"]: j["verdict"] for j in judged if j["verdict"] is not None}
    if FAIL in verdicts.values():
        return FAIL
    if INCONSISTENT in verdicts.values():
        return INCONSISTENT
    if not verdicts:
        return "incomplete"
    needed = ("ns", *band.zero)
    if all(verdicts.get(a) == PASS for a in needed):
        return PASS
    return CONSISTENT

