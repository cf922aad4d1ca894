"""Glue between the evolution loop and the maze kernel: evaluator adapter, run summaries, result files.

The evolution side (:mod:`ss_taichi.evo`) asks for ``evaluate(networks, run_index) -> Evaluation``;
:class:`KernelEvaluator` answers with one kernel launch for the offspring of all runs.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ss_taichi.evo.lockstep import Evaluation
from ss_taichi.maze.evaluate import MazeEvaluator
from ss_taichi.maze.instances import Maze
from ss_taichi.statistics import mean_with_ci

__all__ = ["KernelEvaluator", "summarise", "write_results", "distance_of_quality", "generation_rows"]


class KernelEvaluator:
    """Evaluates the offspring of many runs in one launch (the ``ss_taichi.evo`` evaluator protocol).

    Args:
        mazes: the mazes; run ``r`` plays maze ``maze_of_run[r]`` (default: every run in maze 0).
        steps: episode length per maze.
        maze_of_run: ``(n_runs,)`` maze index of each run.
        sensor_layout, round_weights: see :class:`~ss_taichi.maze.evaluate.MazeEvaluator`.
    """

    def __init__(self, mazes: Sequence[Maze], steps: Sequence[int], *, maze_of_run: np.ndarray | None = None,
                 sensor_layout: str = "lehman2011", round_weights: bool = False) -> None:
        self.simulator = MazeEvaluator(list(mazes), list(steps), sensor_layout=sensor_layout,
                                       round_weights=round_weights)
        self.maze_of_run = None if maze_of_run is None else np.asarray(maze_of_run, np.int32)

    def evaluate(self, networks, run_index: np.ndarray) -> Evaluation:
        """Final positions ``(n, 2)``, qualities ``(n,)`` (minus the final distance to the goal, exact: see
        :func:`distance_of_quality`) and goal flags ``(n,)``."""
        maze_index = 0 if self.maze_of_run is None else self.maze_of_run[np.asarray(run_index)]
        rollout = self.simulator.evaluate(networks, maze_index)
        return Evaluation(behaviour=rollout.position.astype(np.float64),
                          quality=-rollout.distance_to_goal.astype(np.float64),
                          solved=rollout.reached_goal.copy())


def distance_of_quality(quality):
    """The maze's final distance to the goal from an evaluation's quality (its negation; exact both ways)."""
    return -quality


def generation_rows(stats) -> list[dict]:
    """Per-generation log rows of a maze run, with qualities shown as goal distances (``best_distance``,
    ``population_best_distance``: the columns of ``run_NNN_generations.csv``)."""
    names = {"best_quality": "best_distance", "population_best_quality": "population_best_distance"}
    return [{names.get(k, k): (distance_of_quality(v) if k in names else v) for k, v in dataclasses.asdict(g).items()}
            for g in stats]


def summarise(results, max_evaluations: int) -> dict:
    """Successes and efficiency of a set of runs (thesis §4.1.3: unsolved runs count at the budget)."""
    solved = [r.evaluations_to_solve for r in results if r.evaluations_to_solve is not None]
    at_budget = [r.evaluations_to_solve if r.evaluations_to_solve is not None else max_evaluations for r in results]
    mean_solved, ci_solved = mean_with_ci(solved)
    mean_all, ci_all = mean_with_ci(at_budget)
    return {
        "runs": len(results),
        "successes": len(solved),
        "mean_evaluations_to_solve": mean_solved,
        "ci95_evaluations_to_solve": ci_solved,
        "mean_evaluations_unsolved_at_budget": mean_all,
        "ci95_evaluations_unsolved_at_budget": ci_all,
        "max_evaluations": int(max_evaluations),
        "mean_champion_connections": float(np.mean([r.connections for r in results])) if results else math.nan,
        "mean_champion_hidden_nodes": float(np.mean([r.hidden_nodes for r in results])) if results else math.nan,
    }


def _finite(value):
    return None if isinstance(value, float) and not math.isfinite(value) else value


def write_results(out: Path, results, summary: dict) -> None:
    """Write ``results.json``, ``runs.csv``, ``runs/run_NNN_champion.json``, ``runs/run_NNN_generations.csv``
    and ``positions.npz`` (every evaluation's final position, per run, for heatmaps)."""
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    rows = []
    positions = {}
    for r in results:
        stem = f"run_{r.run_index:03d}"
        r.champion.to_network().save(runs_dir / f"{stem}_champion.json")
        stats = generation_rows(r.generations)
        if stats:
            with open(runs_dir / f"{stem}_generations.csv", "w", newline="") as handle:
                writer = csv.DictWriter(handle, fieldnames=list(stats[0]))
                writer.writeheader()
                writer.writerows(stats)
        positions[stem] = r.positions
        rows.append({"run": r.run_index, "evaluations": r.evaluations, "evaluations_to_solve": r.evaluations_to_solve,
                     "solved": r.evaluations_to_solve is not None, "champion_distance": distance_of_quality(r.champion_quality),
                     "champion_connections": r.connections, "champion_hidden_nodes": r.hidden_nodes})
    np.savez_compressed(out / "positions.npz", **positions)
    with open(out / "runs.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    clean = {k: _finite(v) for k, v in summary.items()}
    (out / "results.json").write_text(json.dumps({"summary": clean, "runs": rows}, indent=1) + "\n")
