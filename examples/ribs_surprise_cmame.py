"""Surprise-driven CMA-ME against pyribs' improvement ranker on the linear-projection sphere benchmark.

The benchmark is the one of Fontaine et al. 2020 (CMA-ME, §4) as pyribs' ``examples/sphere.py`` sets it up: a
``dim``-dimensional sphere with its optimum moved to ``x_i = 0.4 * 5.12``, objectives normalised to [0, 100]
(100 at the optimum, 0 at the far corner of [-5.12, 5.12]^dim); two measures, the sums of the first and of the
last ``dim/2`` coordinates after each coordinate outside [-5.12, 5.12] is folded back in as ``5.12 / x_i``; a
100 x 100 ``GridArchive`` over ``[-dim/2 * 5.12, dim/2 * 5.12]^2``; ``EvolutionStrategyEmitter``s (CMA-ES,
``sigma0 = 0.5``, batch 36, x0 = 0, "filter" selection, "no_improvement" restarts) that differ only in their
ranker. Every arm gets the same iterations, emitters and batch size (equal evaluations) and, per replicate, the
same archive and emitter seeds.

Outputs under ``--out``: ``results.json`` (configuration, per-run finals, per-ranker means with 95 % confidence
intervals and Mann-Whitney U p-values of the first ranker against each other), ``runs.csv`` (one row per run),
``curves.csv`` (QD score and coverage every ``--log-every`` iterations) and ``curves.png``.

Example (docs/ribs.md has the measured table)::

    python examples/ribs_surprise_cmame.py --rankers surprise,imp,2imp --seeds 10 --iterations 1000 --out out/ribs
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from ribs.archives import GridArchive
from ribs.emitters import EvolutionStrategyEmitter
from ribs.schedulers import Scheduler
from scipy import stats

from ss_taichi.evo.ribs_surprise import SurpriseRanker

#: ranker name -> what ``EvolutionStrategyEmitter(ranker=...)`` gets, built from the parsed arguments.
RANKERS: dict[str, Callable[[argparse.Namespace], object]] = {
    "surprise": lambda args: SurpriseRanker(k=args.k, n=args.n, h=args.h),
    "imp": lambda args: "imp",  # pyribs ImprovementRanker
    "2imp": lambda args: "2imp",  # pyribs TwoStageImprovementRanker (pyribs' default CMA-ME ranker)
}
BOUND = 5.12  # the sphere's box, Fontaine 2020 §4


def sphere_linear_projection(solutions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fontaine 2020 §4 sphere with clipped linear-projection measures.

    Args:
        solutions: ``(batch, dim)``.
    Returns:
        ``(objectives (batch,), measures (batch, 2))``; objectives are 100 at ``x_i = 2.048`` and 0 at
        ``x_i = -5.12``.
    """
    solutions = np.asarray(solutions, np.float64)
    dim = solutions.shape[1]
    shift = 0.4 * BOUND
    worst = (-BOUND - shift) ** 2 * dim
    objectives = (1.0 - np.sum(np.square(solutions - shift), axis=1) / worst) * 100.0
    outside = np.abs(solutions) > BOUND
    folded = np.where(outside, BOUND / np.where(outside, solutions, 1.0), solutions)
    measures = np.column_stack([folded[:, : dim // 2].sum(axis=1), folded[:, dim // 2:].sum(axis=1)])
    return objectives, measures


def make_scheduler(ranker: str, run_seed: np.random.SeedSequence, args: argparse.Namespace) -> Scheduler:
    """The archive and ``args.emitters`` CMA-ES emitters ranked by ``ranker``, seeded from ``run_seed``."""
    archive_seed, *emitter_seeds = run_seed.spawn(1 + args.emitters)
    half_range = args.dim / 2 * BOUND
    archive = GridArchive(solution_dim=args.dim, dims=(args.grid, args.grid), ranges=[(-half_range, half_range)] * 2,
                          seed=archive_seed)
    emitters = [EvolutionStrategyEmitter(archive, x0=np.zeros(args.dim), sigma0=args.sigma0,
                                         ranker=RANKERS[ranker](args), selection_rule=args.selection_rule,
                                         restart_rule=args.restart_rule, batch_size=args.batch_size, seed=seed)
                for seed in emitter_seeds]
    return Scheduler(archive, emitters)


def run(ranker: str, replicate: int, run_seed: np.random.SeedSequence, args: argparse.Namespace) -> dict:
    """One run; returns its final QD score and coverage, restarts, seconds and the logged curve."""
    scheduler = make_scheduler(ranker, run_seed, args)
    archive = scheduler.archive
    per_iteration = args.emitters * args.batch_size
    curve = [(0, 0, 0.0, 0.0)]
    start = time.perf_counter()
    for iteration in range(1, args.iterations + 1):
        solutions = scheduler.ask()
        objectives, measures = sphere_linear_projection(solutions)
        scheduler.tell(objectives, measures)
        if iteration % args.log_every == 0 or iteration == args.iterations:
            curve.append((iteration, iteration * per_iteration, float(archive.stats.qd_score),
                          float(archive.stats.coverage)))
    return {"ranker": ranker, "replicate": replicate, "qd_score": curve[-1][2], "coverage": curve[-1][3],
            "evaluations": args.iterations * per_iteration,
            "restarts": int(sum(e.restarts for e in scheduler.emitters)),
            "seconds": time.perf_counter() - start, "curve": curve}


def mean_ci95(values) -> tuple[float, float]:
    """Mean and the half-width of its 95 % Student-t confidence interval (0 for one value)."""
    values = np.asarray(values, np.float64)
    if len(values) < 2:
        return float(values.mean()), 0.0
    half = stats.t.ppf(0.975, len(values) - 1) * values.std(ddof=1) / np.sqrt(len(values))
    return float(values.mean()), float(half)


def summarise(runs: list[dict], rankers: list[str]) -> dict:
    """Per ranker: mean and 95 % CI of final QD score and coverage; Mann-Whitney U (two-sided) of the first
    ranker against each other one."""
    out = {}
    for ranker in rankers:
        mine = [r for r in runs if r["ranker"] == ranker]
        entry = {"runs": len(mine)}
        for metric in ("qd_score", "coverage"):
            mean, half = mean_ci95([r[metric] for r in mine])
            entry[metric] = {"mean": mean, "ci95": half}
        out[ranker] = entry
    first = rankers[0]
    for other in rankers[1:]:
        out[other]["mann_whitney_vs_" + first] = {
            metric: float(stats.mannwhitneyu([r[metric] for r in runs if r["ranker"] == first],
                                             [r[metric] for r in runs if r["ranker"] == other],
                                             alternative="two-sided").pvalue)
            for metric in ("qd_score", "coverage")}
    return out


def plot(runs: list[dict], rankers: list[str], path: Path) -> None:
    """QD score and coverage against evaluations: mean over replicates with a 95 % CI band, one line per ranker."""
    fig = Figure(figsize=(10, 4))  # no pyplot: no backend, no global figure state
    axes = fig.subplots(1, 2)
    for ranker in rankers:
        curves = np.array([r["curve"] for r in runs if r["ranker"] == ranker], np.float64)  # (runs, points, 4)
        for axis, column, label in ((axes[0], 2, "QD score"), (axes[1], 3, "coverage")):
            stats_ = [mean_ci95(curves[:, p, column]) for p in range(curves.shape[1])]
            mean = np.array([s[0] for s in stats_])
            half = np.array([s[1] for s in stats_])
            axis.plot(curves[0, :, 1], mean, label=ranker)
            axis.fill_between(curves[0, :, 1], mean - half, mean + half, alpha=0.25)
            axis.set_xlabel("evaluations")
            axis.set_ylabel(label)
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rankers", default="surprise,imp",
                   help=f"comma-separated, first is compared with the others; from {', '.join(RANKERS)}")
    p.add_argument("--seeds", type=int, default=10, help="replicates per ranker")
    p.add_argument("--seed", type=int, default=0, help="root seed; replicate i uses SeedSequence(seed).spawn()[i]")
    p.add_argument("--iterations", type=int, default=1000)
    p.add_argument("--dim", type=int, default=20, help="sphere dimension (even)")
    p.add_argument("--grid", type=int, default=100, help="archive cells per measure")
    p.add_argument("--emitters", type=int, default=15)
    p.add_argument("--batch-size", type=int, default=36)
    p.add_argument("--sigma0", type=float, default=0.5)
    p.add_argument("--selection-rule", choices=("filter", "mu"), default="filter")
    p.add_argument("--restart-rule", default="no_improvement", help="no_improvement, basic or an iteration count")
    p.add_argument("--k", type=int, default=15, help="SurpriseRanker clusters per batch (thesis k_SS)")
    p.add_argument("--n", type=int, default=4, help="SurpriseRanker nearest predictions (thesis n_SS)")
    p.add_argument("--h", type=int, default=2, help="SurpriseRanker history in batches (thesis h)")
    p.add_argument("--log-every", type=int, default=50, help="iterations between curve points")
    p.add_argument("--out", type=Path, required=True, help="output directory (created)")
    args = p.parse_args(argv)
    args.rankers = [r.strip() for r in args.rankers.split(",") if r.strip()]
    unknown = [r for r in args.rankers if r not in RANKERS]
    if unknown or not args.rankers or len(set(args.rankers)) < len(args.rankers):
        p.error(f"--rankers: give distinct names from {', '.join(RANKERS)} (unknown: {unknown})")
    for name in ("seeds", "iterations", "dim", "grid", "emitters", "batch_size", "log_every"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be positive")
    if args.dim % 2:
        p.error("--dim must be even (two measures of dim/2 coordinates each)")
    if args.restart_rule.isdigit():
        args.restart_rule = int(args.restart_rule)
    elif args.restart_rule not in ("no_improvement", "basic"):
        p.error("--restart-rule: no_improvement, basic or a positive integer")
    try:
        SurpriseRanker(k=args.k, n=args.n, h=args.h)
    except ValueError as e:
        p.error(f"--k/--n/--h: {e}")
    return args


def main(argv: list[str] | None = None) -> dict:
    """Runs every ranker on every replicate, writes the outputs under ``--out`` and returns results.json's dict."""
    args = parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    run_seeds = np.random.SeedSequence(args.seed).spawn(args.seeds)
    runs = []
    for replicate, run_seed in enumerate(run_seeds):
        for ranker in args.rankers:
            # the same SeedSequence for every ranker: spawn() on a copy keeps the arms' seeds identical
            result = run(ranker, replicate, np.random.SeedSequence(run_seed.entropy, spawn_key=run_seed.spawn_key),
                         args)
            runs.append(result)
            print(f"{ranker:>8} replicate {replicate}: QD score {result['qd_score']:.1f}, coverage "
                  f"{result['coverage']:.4f}, restarts {result['restarts']}, {result['seconds']:.1f} s", flush=True)
    summary = summarise(runs, args.rankers)
    config = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}
    results = {"command": " ".join(["python", "examples/ribs_surprise_cmame.py", *(argv or sys.argv[1:])]),
               "config": config, "summary": summary,
               "runs": [{k: v for k, v in r.items() if k != "curve"} for r in runs]}
    (args.out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    fields = ["ranker", "replicate", "evaluations", "qd_score", "coverage", "restarts", "seconds"]
    with (args.out / "runs.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(runs)
    with (args.out / "curves.csv").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["ranker", "replicate", "iteration", "evaluations", "qd_score", "coverage"])
        for r in runs:
            writer.writerows([r["ranker"], r["replicate"], *point] for point in r["curve"])
    plot(runs, args.rankers, args.out / "curves.png")
    for ranker, entry in summary.items():
        line = (f"{ranker:>8}: QD score {entry['qd_score']['mean']:.0f} ± {entry['qd_score']['ci95']:.0f}, coverage "
                f"{entry['coverage']['mean']:.4f} ± {entry['coverage']['ci95']:.4f}")
        for key, p in entry.items():
            if key.startswith("mann_whitney"):
                line += f"; Mann-Whitney p (QD {p['qd_score']:.3g}, coverage {p['coverage']:.3g})"
        print(line)
    return results


if __name__ == "__main__":
    main()
