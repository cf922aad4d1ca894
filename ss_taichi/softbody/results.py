"""Run summaries and result files of the soft-robot search (``run soft``'s ``results.json``, ``runs.csv`` and
per-run folders; docs/soft_evolution.md), as :mod:`ss_taichi.maze.search` holds the maze's."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from ss_taichi.statistics import mean_with_ci

__all__ = ["summarise", "write_results"]


def summarise(search) -> dict:
    """Per-algorithm mean (95 % CI, Student t) of the fittest robot's fitness and of the explored bins."""

    rows = [r.summary() for r in search.runs]
    out = {}
    for algo in dict.fromkeys(r["algorithm"] for r in rows):
        sel = [r for r in rows if r["algorithm"] == algo]
        fit, fit_ci = mean_with_ci([r["best_fitness"] for r in sel])
        bins, bins_ci = mean_with_ci([r["explored_bins"] for r in sel])
        nb = search.runs[0].params.feature_bins ** 2
        out[algo] = {"runs": len(sel), "mean_best_fitness": fit, "ci95_best_fitness": fit_ci,
                     "mean_explored_bins": bins, "ci95_explored_bins": bins_ci, "bins": nb,
                     "mean_explored_fraction": bins / nb,
                     "generations": int(min(r["generations"] for r in sel))}
    return {"runs": rows, "by_algorithm": out}


def write_results(out: Path, search, evaluator, seconds: float) -> dict:
    """Write ``results.json``, ``runs.csv`` and the per-run folders; returns the summary."""
    summary = summarise(search)
    summary.update(complete=bool(search.done), seconds=seconds, evaluations=search.evaluations, simulated=search.simulated,
                   diverged=evaluator.diverged, simulation_seconds=search.wall_simulation,
                   fitness="ground-plane COM displacement start->end / body length "
                           f"({search.runs[0].params.body_length})")
    (out / "results.json").write_text(json.dumps(summary, indent=1) + "\n")
    with open(out / "runs.csv", "w", newline="") as handle:
        w = csv.DictWriter(handle, fieldnames=list(summary["runs"][0]))
        w.writeheader()
        w.writerows(summary["runs"])
    for run in search.runs:
        d = out / "runs" / f"{run.index:03d}-{run.params.algorithm}"
        d.mkdir(parents=True, exist_ok=True)
        outputs = run.outputs()
        keys = sorted({k for h in outputs["history"] for k in h}, key=lambda k: (k != "generation", k))
        with open(d / "history.csv", "w", newline="") as handle:
            w = csv.DictWriter(handle, fieldnames=keys)
            w.writeheader()
            w.writerows(outputs["history"])
        if outputs["champion"] is not None:
            (d / "best_robot.json").write_text(json.dumps(outputs["champion"]) + "\n")
            (d / "best_cppn.json").write_text(json.dumps(outputs["champion_cppn"]) + "\n")
        if outputs["champion_trajectory"] is not None:
            interval = 1.0 / evaluator.params.sample_rate
            with open(d / "best_trajectory.csv", "w", newline="") as handle:
                w = csv.writer(handle)
                w.writerow(["time_s", "x_body_lengths", "y_body_lengths"])
                w.writerows([round(i * interval, 9), x, y] for i, (x, y) in enumerate(outputs["champion_trajectory"]))
        np.savez_compressed(d / "behaviours.npz", behaviours=np.stack(run.behaviours))
        (d / "features.json").write_text(json.dumps(outputs["features"]) + "\n")
    return summary
