"""``python -m ss_taichi.report DIR --out REPORT``: figures (PNG) and tables (Markdown, CSV) from an experiment store.

Reads ``DIR/results.sqlite`` (written by ``python -m ss_taichi.run experiment``) and writes, for the maze runs:
efficiency (mean evaluations to solve, 95 % CI; Fig. 4.5; next to the thesis' quoted values for the shipped
thesis experiments, :mod:`ss_taichi.experiment.thesis`), robustness (successes over evaluations; Fig. 4.6),
the tournament table (Tables 4.3 / 5.2 / 6.3), Tukey's HSD between algorithms, heatmaps of final positions of a
typical run with their entropy H (Table 4.1) and the entropy of every run, and genomic complexity (Table 4.2);
for the soft-robot runs: mean best fitness and explored feature-map bins per resolution and algorithm (95 % CI),
fitness over generations and best fitness over resolution (Fig. 4.12-4.13), robustness over distance thresholds
(Fig. 4.14), explored bins and typical feature maps (Fig. 4.15-4.16) and the champions' trail metrics (Table 4.5).
``REPORT/index.md`` links everything; the sections of a domain without runs are left out.
"""

from __future__ import annotations

import csv
import math
import sys
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ss_taichi.cli.common import OneLineErrorParser
from ss_taichi.errors import InputError
from ss_taichi.experiment.thesis import thesis_efficiency

__all__ = ["main", "write_report"]

#: Above this many instances the per-instance figures are replaced by figures pooled over all instances.
MAX_PANELS = 8
#: Distance thresholds of the soft-robot robustness curves, body lengths (thesis Fig. 4.14: "from 5 to 15").
SOFT_THRESHOLDS = tuple(range(5, 16))
COLOURS = {"os": "tab:gray", "rs": "tab:olive", "ns": "tab:blue", "ss": "tab:red", "ss-r": "tab:purple",
           "ss-np": "tab:orange", "nss": "tab:green", "ns-ss": "tab:cyan", "ns-lc": "navy", "ss-lc": "darkred",
           "nss-lc": "darkgreen", "ns-ss-lc": "darkcyan", "ssa-lc": "tab:pink"}


def main(argv: Sequence[str] | None = None) -> int:
    parser = OneLineErrorParser(prog="python -m ss_taichi.report", description=__doc__.splitlines()[0])
    parser.add_argument("dir", type=Path, help="experiment directory (holds results.sqlite)")
    parser.add_argument("--out", type=Path, required=True, help="report folder (created)")
    parser.add_argument("--cell", type=float, default=5.0,
                        help="grid cell side for heatmaps and entropy, in maze units (default 5)")
    parser.add_argument("--no-heatmaps", action="store_true", help="skip heatmaps and entropies (faster)")
    args = parser.parse_args(argv)
    try:
        if not args.cell > 0:
            raise InputError("--cell", "", f"expected a positive number, got {args.cell}")
        index = write_report(args.dir, args.out, cell=args.cell, heatmaps=not args.no_heatmaps)
    except InputError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(f"report in {index}")
    return 0


# ---------------------------------------------------------------------------------------------- helpers
def _fmt(x: float, ci: float | None = None, *, k: bool = True, digits: int = 1) -> str:
    if x is None or not math.isfinite(x):
        return "–"
    text = f"{x / 1000:.{digits}f}k" if k else f"{x:.{digits}f}"
    if ci is not None and math.isfinite(ci):
        text += f" ± {ci / 1000:.{digits}f}k" if k else f" ± {ci:.{digits}f}"
    return text


def _md_table(header: list[str], rows: list[list]) -> str:
    out = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out) + "\n"


def _write_csv(path: Path, header: list[str], rows: list[list]) -> None:
    with open(path, "w", newline="") as handle:
        w = csv.writer(handle)
        w.writerow(header)
        w.writerows(rows)


class _Series:
    """One line / bar of the figures: an algorithm, with its variant when the experiment has several."""

    def __init__(self, algorithm: str, variant: str, many_variants: bool) -> None:
        from ss_taichi.experiment.analysis import label  # noqa: PLC0415

        self.algorithm, self.variant = algorithm, variant
        self.name = label(algorithm) + (f" [{variant}]" if many_variants else "")
        self.key = (algorithm, variant)


def _plt():
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    plt.rcParams.update({"font.size": 10, "axes.titlesize": 11, "axes.labelsize": 10, "legend.fontsize": 8.5})
    return plt


def _grid(n: int) -> tuple[int, int]:
    cols = min(n, 2 if n <= 4 else 4)
    return math.ceil(n / cols), cols


# ---------------------------------------------------------------------------------------------- report
def write_report(directory: Path, out: Path, *, cell: float = 5.0, heatmaps: bool = True) -> Path:
    """Write the report of the store in ``directory`` into ``out``; returns the index file."""
    from ss_taichi.experiment.store import Store  # noqa: PLC0415

    with Store(directory, create=False) as store:
        meta = store.meta()
        cells = store.cells()
        rows = store.runs()
        out.mkdir(parents=True, exist_ok=True)
        sections = [f"# Report: {meta.get('experiment', directory.name)}\n",
                    f"Store: `{directory / 'results.sqlite'}` — {len(rows)} finished runs in {len(cells)} cells "
                    f"(experiment file `{meta.get('experiment_file', '?')}`).\n"]
        if rows:
            sections.append(f"Computed by ss_taichi {', '.join(sorted({r['version'] for r in rows}))}; "
                            f"{sum(r['evaluations'] for r in rows):,} evaluations.\n")
        _write_runs_csv(out / "runs.csv", rows)
        sections.append("All runs, one row each: [runs.csv](runs.csv).\n")
        maze_rows = [r for r in rows if r["domain"] == "maze"]
        if maze_rows:
            sections += _maze_report(store, cells, maze_rows, out, cell, heatmaps)
        soft_rows = [r for r in rows if r["domain"] == "soft"]
        if soft_rows:
            sections += _soft_report(store, cells, soft_rows, out)
        if not rows:
            sections.append("No finished runs yet.\n")
    index = out / "index.md"
    index.write_text("\n".join(sections))
    return index


def _write_runs_csv(path: Path, rows: list[dict]) -> None:
    cols = ["cell", "domain", "instance", "algorithm", "variant", "run_index", "seed", "evaluations",
            "max_evaluations", "solved", "evaluations_to_solve", "best", "connections", "hidden_nodes", "seconds",
            "backend", "host", "version"]
    _write_csv(path, cols, [[r[c] for c in cols] for r in rows])


def _group(cells: list[dict], rows: list[dict], domain: str):
    """``(cells of the domain, instances with runs, series, {(instance, algorithm, variant): rows})``, in the
    order the cells were registered."""
    cells = [c for c in cells if c["domain"] == domain]
    instances = list(dict.fromkeys(c["instance"] for c in cells if any(r["instance"] == c["instance"] for r in rows)))
    many = len({c["variant"] for c in cells}) > 1
    series = []
    for c in cells:
        s = _Series(c["algorithm"], c["variant"], many)
        if s.key not in [x.key for x in series]:
            series.append(s)
    by = defaultdict(list)
    for r in rows:
        by[r["instance"], r["algorithm"], r["variant"]].append(r)
    return cells, instances, series, by


def _with_runs(instances, series, by):
    """``(instance, series, its rows)`` for every instance and series that has runs."""
    for inst in instances:
        for s in series:
            rr = by.get((inst, *s.key), [])
            if rr:
                yield inst, s, rr


def _maze_report(store, cells: list[dict], rows: list[dict], out: Path, cell: float, heatmaps: bool) -> list[str]:
    from ss_taichi.experiment import analysis as A  # noqa: PLC0415

    cells, instances, series, by = _group(cells, rows, "maze")
    budgets = {c["instance"]: c["max_evaluations"] for c in cells}
    sec = ["## Maze navigation\n"]

    # -- efficiency ------------------------------------------------------------------------------------------
    experiment = cells[0]["experiment"] if cells else ""
    quoted = {(inst, s.key): thesis_efficiency(experiment, inst, s.algorithm) if s.variant == "default" else None
              for inst, s, _ in _with_runs(instances, series, by)}
    sources = sorted({q[0] for q in quoted.values() if q})
    header = ["maze", "algorithm", "runs", "successes", "evaluations to solve (solved runs)",
              "evaluations, unsolved at budget"] + ([f"thesis ({', '.join(sources)})"] if sources else []) + ["budget"]
    table, csv_rows = [], []
    for inst, s, rr in _with_runs(instances, series, by):
        e = A.efficiency(rr)
        q = quoted[(inst, s.key)]
        table.append([inst, s.name, e["runs"], e["successes"],
                      _fmt(e["mean_evaluations_to_solve"], e["ci95_evaluations_to_solve"]),
                      _fmt(e["mean_evaluations_unsolved_at_budget"], e["ci95_evaluations_unsolved_at_budget"])]
                     + ([_fmt(q[1], q[2]) if q else "–"] if sources else []) + [f"{e['max_evaluations']:,}"])
        csv_rows.append([inst, s.algorithm, s.variant, e["runs"], e["successes"], e["mean_evaluations_to_solve"],
                         e["ci95_evaluations_to_solve"], e["mean_evaluations_unsolved_at_budget"],
                         e["ci95_evaluations_unsolved_at_budget"], e["max_evaluations"],
                         q[1] if q else None, q[2] if q else None])
    _write_csv(out / "efficiency.csv", ["maze", "algorithm", "variant", "runs", "successes", "mean_solved",
                                        "ci95_solved", "mean_at_budget", "ci95_at_budget", "budget",
                                        "thesis_mean", "thesis_ci95"], csv_rows)
    (out / "efficiency.md").write_text(_md_table(header, table))
    _efficiency_figure(out / "efficiency.png", instances, series, by)
    quoted_note = (" The thesis column gives the mean and 95 % CI the dissertation's text quotes for "
                   f"{', '.join(sources)} (same measure; – where the text gives no number)." if sources else "")
    sec += ["### Efficiency\n",
            "Mean evaluations to solve with 95 % confidence intervals (Student t); the thesis' measure (Fig. 4.5) "
            "counts runs without a solution at the budget." + quoted_note + " Table: [efficiency.md](efficiency.md), "
            "[efficiency.csv](efficiency.csv).\n", _md_table(header, table), "![efficiency](efficiency.png)\n"]

    # -- robustness ------------------------------------------------------------------------------------------
    _robustness_figure(out / "robustness.png", instances, series, by, budgets)
    sec += ["### Robustness\n", "Successes (runs that found the goal) within a number of evaluations (Fig. 4.6).\n",
            "![robustness](robustness.png)\n"]

    # -- tournament --------------------------------------------------------------------------------------------
    if len(series) >= 2:
        succ = {inst: {s.name: sum(r["solved"] for r in by[(inst, *s.key)]) for s in series if by.get((inst, *s.key))}
                for inst in instances}
        names = [s.name for s in series]
        t = A.tournament(succ, names)
        n_inst = sum(all(n in succ[i] for n in names) for i in instances)
        head = ["row beats column (% of mazes)"] + names + ["average"]
        trows = [[name] + [("–" if not math.isfinite(v) else f"{v:.0f}%") for v in t[i]] for i, name in
                 enumerate(names + ["average"])]
        (out / "tournament.md").write_text(_md_table(head, trows))
        _write_csv(out / "tournament.csv", ["row"] + names + ["average"],
                   [[name] + [None if not math.isfinite(v) else round(v, 2) for v in t[i]]
                    for i, name in enumerate(names + ["average"])])
        counted = (f"the {n_inst} maze{'s' if n_inst != 1 else ''} with runs of every algorithm" if n_inst else
                   "the mazes with runs of every algorithm (none yet: the table fills in as the experiment completes)")
        sec += ["### Tournament\n",
                f"Percentage of {counted} for which the algorithm in a row has strictly more successes than "
                "the algorithm in a column; last row and last column: averages of each column and each row "
                "(form of Tables 4.3, 5.2, 6.3). [tournament.md](tournament.md), [tournament.csv](tournament.csv).\n",
                _md_table(head, trows)]

    # -- Tukey HSD ---------------------------------------------------------------------------------------------
    head = ["maze", "A", "B", "mean A − B (evaluations)", "95 % CI", "p (Tukey HSD)", "significant (p < 0.05)"]
    trows, crows = [], []
    scopes = [(inst, [inst]) for inst in instances] + ([("all mazes", instances)] if len(instances) > 1 else [])
    for scope, insts in scopes:
        groups = {s.name: A.at_budget([r for i in insts for r in by.get((i, *s.key), [])]) for s in series}
        for t in A.tukey(groups):
            trows.append([scope, t["a"], t["b"], _fmt(t["diff"]), f"[{_fmt(t['low'])}, {_fmt(t['high'])}]",
                          f"{t['p']:.3g}", "yes" if t["p"] < 0.05 else "no"])
            crows.append([scope, t["a"], t["b"], t["diff"], t["low"], t["high"], t["p"]])
    if trows:
        (out / "tukey.md").write_text(_md_table(head, trows))
        _write_csv(out / "tukey.csv", ["maze", "a", "b", "diff", "ci_low", "ci_high", "p"], crows)
        sec += ["### Pairwise significance (Tukey's HSD)\n",
                "On evaluations to solve with unsolved runs counted at the budget, per maze and pooled. "
                "[tukey.md](tukey.md), [tukey.csv](tukey.csv).\n", _md_table(head, trows)]

    # -- heatmaps and entropy ----------------------------------------------------------------------------------
    if heatmaps:
        sec += _heatmaps(store, cells, instances, series, by, out, cell)

    # -- genomic complexity ------------------------------------------------------------------------------------
    head = ["maze", "algorithm", "solved runs", "connections", "hidden nodes"]
    crow, ccsv = [], []
    for inst, s, rr in _with_runs(instances, series, by):
        c = A.complexity(rr)
        crow.append([inst, s.name, c["n"], _fmt(c["connections"], c["connections_ci"], k=False),
                     _fmt(c["hidden_nodes"], c["hidden_nodes_ci"], k=False)])
        ccsv.append([inst, s.algorithm, s.variant, c["n"], c["connections"], c["connections_ci"],
                     c["hidden_nodes"], c["hidden_nodes_ci"]])
    (out / "complexity.md").write_text(_md_table(head, crow))
    _write_csv(out / "complexity.csv", ["maze", "algorithm", "variant", "solved_runs", "connections",
                                        "connections_ci95", "hidden_nodes", "hidden_nodes_ci95"], ccsv)
    _complexity_figure(out / "complexity.png", instances, series, by)
    sec += ["### Genomic complexity\n",
            "Enabled connections and hidden nodes of the solution networks (solved runs; mean ± 95 % CI; "
            "Table 4.2). [complexity.md](complexity.md), [complexity.csv](complexity.csv).\n",
            _md_table(head, crow), "![complexity](complexity.png)\n"]
    return sec


# ---------------------------------------------------------------------------------------------- soft robots
def _soft_report(store, cells: list[dict], rows: list[dict], out: Path) -> list[str]:
    """Soft-robot section: ``soft_fitness.{md,csv}`` (mean best fitness and explored bins, 95 % CI, per resolution
    and algorithm), ``soft_generations.png`` (fitness over generations), ``soft_resolutions.png``, then
    :func:`_soft_robustness`, :func:`_soft_structures` and :func:`_soft_behaviour`."""
    from ss_taichi.maze.search import mean_with_ci  # noqa: PLC0415

    cells, instances, series, by = _group(cells, rows, "soft")
    head = ["resolution", "algorithm", "runs", "best fitness (body lengths)", "explored bins", "generations"]
    table, csv_rows = [], []
    for inst, s, rr in _with_runs(instances, series, by):
        fit = mean_with_ci([r["best"] for r in rr if r["best"] is not None])
        bins = mean_with_ci([r["metrics"]["explored_bins"] for r in rr if "explored_bins" in r["metrics"]])
        n_bins = max((r["metrics"].get("bins", 0) for r in rr), default=0)
        gens = min(r["metrics"].get("generations", 0) for r in rr)
        table.append([inst, s.name, len(rr), _fmt(*fit, k=False, digits=2), _fmt(*bins, k=False)
                      + (f" of {n_bins}" if n_bins else ""), gens])
        csv_rows.append([inst, s.algorithm, s.variant, len(rr), fit[0], fit[1], bins[0], bins[1], n_bins, gens])
    (out / "soft_fitness.md").write_text(_md_table(head, table))
    _write_csv(out / "soft_fitness.csv", ["resolution", "algorithm", "variant", "runs", "mean_best_fitness",
                                          "ci95_best_fitness", "mean_explored_bins", "ci95_explored_bins", "bins",
                                          "generations"], csv_rows)
    _soft_generations_figure(store, out / "soft_generations.png", instances, series, by)
    sec = ["## Soft robots\n", "### Best fitness\n",
           "Fitness of each run's fittest robot (ground-plane displacement of the centre of mass in body lengths, "
           "thesis §4.2.2) and the feature-map bins its sampled individuals filled (§4.2.3), mean ± 95 % CI "
           "(Student t). [soft_fitness.md](soft_fitness.md), [soft_fitness.csv](soft_fitness.csv).\n",
           _md_table(head, table), "### Fitness over generations\n",
           "Mean over runs of the best fitness found so far (solid, 95 % CI band) and of the population's mean "
           "fitness (dashed), per resolution.\n", "![fitness over generations](soft_generations.png)\n"]
    if len(instances) > 1:
        _soft_resolution_figure(out / "soft_resolutions.png", instances, series, by)
        sec += ["### Best fitness over resolution\n", "![best fitness over resolution](soft_resolutions.png)\n"]
    sec += _soft_robustness(out, instances, series, by)
    sec += _soft_structures(store, out, instances, series, by)
    sec += _soft_behaviour(store, out, instances, series, by)
    return sec


def _soft_robustness(out: Path, instances, series, by) -> list[str]:
    """Fig. 4.14: runs whose fittest robot covers at least each distance threshold."""
    from matplotlib.ticker import MaxNLocator  # noqa: PLC0415

    rows, csv_rows = [], []
    plt = _plt()
    nr, nc = _grid(len(instances))
    fig, axes = plt.subplots(nr, nc, figsize=(4.2 * nc, 3.2 * nr), squeeze=False)
    for ax, inst in zip(axes.flat, instances):
        for s in series:
            best = [r["best"] for r in by.get((inst, *s.key), []) if r["best"] is not None]
            if not best:
                continue
            counts = [int(sum(b >= t for b in best)) for t in SOFT_THRESHOLDS]
            rows.append([inst, s.name, len(best)] + counts)
            csv_rows.append([inst, s.algorithm, s.variant, len(best)] + counts)
            ax.plot(SOFT_THRESHOLDS, counts, marker="o", ms=3, color=COLOURS.get(s.algorithm, "tab:brown"),
                    label=f"{s.name} ({len(best)} runs)")
        n_runs = max((len(by.get((inst, *s.key), [])) for s in series), default=1)
        ax.set_ylim(-0.02 * max(n_runs, 1), max(n_runs, 1) * 1.05)
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel("distance threshold (body lengths)")
        ax.set_ylabel(f"successful runs (of {n_runs})")
        ax.set_title(f"{inst} lattice")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right")
    for ax in list(axes.flat)[len(instances):]:
        ax.set_visible(False)
    fig.suptitle("Robustness: runs whose fittest robot covers at least the threshold", fontsize=10.5)
    fig.tight_layout()
    fig.savefig(out / "soft_robustness.png", dpi=120)
    plt.close(fig)
    head = ["resolution", "algorithm", "runs"] + [f"≥ {t}" for t in SOFT_THRESHOLDS]
    (out / "soft_robustness.md").write_text(_md_table(head, rows))
    _write_csv(out / "soft_robustness.csv",
               ["resolution", "algorithm", "variant", "runs"] + [f"ge_{t}" for t in SOFT_THRESHOLDS], csv_rows)
    return ["### Robustness over distance thresholds\n",
            f"Runs whose fittest robot covered at least {SOFT_THRESHOLDS[0]}, {SOFT_THRESHOLDS[1]}, …, "
            f"{SOFT_THRESHOLDS[-1]} body lengths (Fig. 4.14). [soft_robustness.md](soft_robustness.md), "
            "[soft_robustness.csv](soft_robustness.csv).\n", "![robustness](soft_robustness.png)\n"]


def _soft_structures(store, out: Path, instances, series, by) -> list[str]:
    """Fig. 4.15 (explored feature-map bins, normalised) and Fig. 4.16 (the feature map of a typical run)."""
    from ss_taichi.maze.search import mean_with_ci  # noqa: PLC0415
    from ss_taichi.softbody.search import feature_map  # noqa: PLC0415  (SciPy import cost)

    plt = _plt()
    fig, ax = plt.subplots(figsize=(max(5.0, 0.5 * len(instances) * max(1, len(series)) + 2), 3.6))
    width = 0.8 / max(1, len(series))
    x = np.arange(len(instances))
    for j, s in enumerate(series):
        stats_ = [mean_with_ci([r["metrics"]["explored_fraction"] * 100 for r in by.get((i, *s.key), [])
                                if "explored_fraction" in r["metrics"]]) for i in instances]
        m = np.array([v[0] for v in stats_])
        ci = np.array([0.0 if not math.isfinite(v[1]) else v[1] for v in stats_])
        ax.bar(x + (j - (len(series) - 1) / 2) * width, m, width, yerr=ci, capsize=3,
               color=COLOURS.get(s.algorithm, "tab:brown"), label=s.name)
    ax.set_xticks(x, instances)
    ax.set_xlabel("lattice resolution")
    ax.set_ylabel("explored bins (% of the map)")
    ax.set_title("Explored feature-map bins, mean ± 95 % CI")
    ax.grid(alpha=0.3, axis="y")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "soft_explored_bins.png", dpi=120)
    plt.close(fig)

    # one typical run (median explored bins) per resolution and algorithm
    panels = []
    for inst in instances[:MAX_PANELS]:
        for s in series:
            rr = sorted((r for r in by.get((inst, *s.key), []) if "explored_bins" in r["metrics"]),
                        key=lambda r: (r["metrics"]["explored_bins"], r["run_index"]))
            if rr:
                typical = rr[(len(rr) - 1) // 2]
                feats = store.array(typical["cell"], typical["run_index"], "features")
                if feats is not None:
                    panels.append((inst, s, typical, feature_map(feats["samples"], int(feats["bins"]))))
    if panels:
        rows_ = sorted({p[0] for p in panels}, key=instances.index)
        cols = [s for s in series if any(p[1] is s for p in panels)]
        fig, axes = plt.subplots(len(rows_), len(cols), figsize=(3.0 * len(cols) + 1.2, 2.9 * len(rows_) + 0.6),
                                 squeeze=False, layout="constrained")
        top = max(float(np.nanmax(p[3])) if np.isfinite(p[3]).any() else 0.0 for p in panels) or 1.0
        for ax in axes.flat:
            ax.set_visible(False)
        for inst, s, typical, fmap in panels:
            ax = axes[rows_.index(inst), cols.index(s)]
            ax.set_visible(True)
            n = fmap.shape[0]
            im = ax.imshow(np.ma.masked_invalid(fmap), origin="lower", cmap="coolwarm", vmin=0.0, vmax=top,
                           extent=(0, 100, 0, 100), interpolation="nearest")
            ax.set_facecolor("white")
            ax.set_title(f"{inst}, {s.name}, run {typical['run_index']}: "
                         f"{typical['metrics']['explored_bins']} of {n * n} bins", fontsize=8.5)
            if rows_.index(inst) == len(rows_) - 1:
                ax.set_xlabel("filled voxels (%)")
            if cols.index(s) == 0:
                ax.set_ylabel("stiff (blue) voxels (%)")
        fig.colorbar(im, ax=axes.ravel().tolist(), shrink=0.8, label="best fitness in the bin (body lengths)")
        fig.suptitle("Feature maps of a typical run (median explored bins); white = no robot", fontsize=10.5)
        fig.savefig(out / "soft_feature_maps.png", dpi=110)
        plt.close(fig)
    return ["### Structural variety\n",
            "Feature-map bins (27 × 27: filled voxels × stiff voxels, §4.2.3) that the individuals sampled every "
            "10th generation filled, as a share of the map (Fig. 4.15), and the map of a typical run of each "
            "algorithm, coloured by the best fitness in each bin (Fig. 4.16).\n",
            "![explored bins](soft_explored_bins.png)\n"] + (
        ["![feature maps](soft_feature_maps.png)\n"] if panels else [])


def _soft_behaviour(store, out: Path, instances, series, by) -> list[str]:
    """Table 4.5: trail length, deviation from the straight path, maximum and mean velocity of the champions."""
    from ss_taichi.maze.search import mean_with_ci  # noqa: PLC0415
    from ss_taichi.softbody.analysis import trajectory_metrics  # noqa: PLC0415

    names = ("length", "deviation", "max_velocity", "mean_velocity")
    head = ["resolution", "algorithm", "runs", "trajectory length (body lengths)", "deviation (body lengths)",
            "max velocity (body lengths/s)", "mean velocity (body lengths/s)"]
    table, csv_rows = [], []
    for inst, s, rr in _with_runs(instances, series, by):
        got = []
        for r in rr:
            traj = store.array(r["cell"], r["run_index"], "champion_trajectory")
            if traj is not None and "sample_interval" in r["metrics"]:
                got.append(trajectory_metrics(traj, r["metrics"]["sample_interval"]))
        if not got:
            continue
        stats_ = [mean_with_ci([g[n] for g in got]) for n in names]
        table.append([inst, s.name, len(got)] + [_fmt(*v, k=False, digits=2) for v in stats_])
        csv_rows.append([inst, s.algorithm, s.variant, len(got)] + [x for v in stats_ for x in v])
    if not table:
        return ["### Behaviour of the champions\n",
                "Not available: the runs of this store did not record their champion's trajectory (stores written "
                "before 2026-12-15).\n"]
    (out / "soft_behaviour.md").write_text(_md_table(head, table))
    _write_csv(out / "soft_behaviour.csv", ["resolution", "algorithm", "variant", "runs"]
               + [f"{n}{suffix}" for n in names for suffix in ("", "_ci95")], csv_rows)
    return ["### Behaviour of the champions\n",
            "Per run, the fittest robot's centre-of-mass trail on the ground (its behaviour, sampled at the "
            "simulator's rate): trail length, mean distance of the samples from the straight segment start → end, "
            "and the largest and the mean speed between consecutive samples; mean ± 95 % CI over runs (Table 4.5). "
            "[soft_behaviour.md](soft_behaviour.md), [soft_behaviour.csv](soft_behaviour.csv).\n",
            _md_table(head, table)]


def _soft_generations_figure(store, path: Path, instances, series, by) -> None:
    from matplotlib.ticker import MaxNLocator  # noqa: PLC0415

    from ss_taichi.maze.search import mean_with_ci  # noqa: PLC0415

    plt = _plt()
    nr, nc = _grid(len(instances))
    fig, axes = plt.subplots(nr, nc, figsize=(4.6 * nc, 3.4 * nr), squeeze=False)
    for ax, inst in zip(axes.flat, instances):
        for s in series:
            rr = by.get((inst, *s.key), [])
            best = [store.array(r["cell"], r["run_index"], "best_fitness") for r in rr]
            mean = [store.array(r["cell"], r["run_index"], "mean_fitness") for r in rr]
            best = [np.maximum.accumulate(b) for b in best if b is not None and len(b)]
            mean = [m for m in mean if m is not None and len(m)]
            if not best:
                continue
            g = min(len(b) for b in best)
            b = np.stack([x[:g] for x in best])     # (runs, generations)
            m, half = np.array([mean_with_ci(b[:, t]) for t in range(g)]).T
            colour = COLOURS.get(s.algorithm, "tab:brown")
            x = np.arange(g)
            ax.plot(x, m, color=colour, lw=1.6, label=f"{s.name} ({len(b)} runs)")
            if len(b) > 1:
                ax.fill_between(x, m - half, m + half, color=colour, alpha=0.18, lw=0)
            if mean:
                gm = min(g, min(len(y) for y in mean))
                ax.plot(np.arange(gm), np.stack([y[:gm] for y in mean]).mean(axis=0), color=colour, lw=1, ls="--")
        ax.set_xlabel("generation")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_ylabel("fitness (body lengths)")
        ax.grid(alpha=0.3)
        ax.set_title(f"{inst} lattice")
        ax.legend(loc="upper left")
    for ax in list(axes.flat)[len(instances):]:
        ax.set_visible(False)
    fig.suptitle("Fitness over generations\nbest so far (solid, 95 % CI) and population mean (dashed)",
                 fontsize=10.5)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _soft_resolution_figure(path: Path, instances, series, by) -> None:
    from ss_taichi.maze.search import mean_with_ci  # noqa: PLC0415

    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.6, 3.6))
    x = np.arange(len(instances))
    for j, s in enumerate(series):
        stats_ = [mean_with_ci([r["best"] for r in by.get((i, *s.key), []) if r["best"] is not None])
                  for i in instances]
        m = np.array([v[0] for v in stats_])
        ci = np.array([0.0 if not math.isfinite(v[1]) else v[1] for v in stats_])
        ax.errorbar(x + (j - (len(series) - 1) / 2) * 0.06, m, yerr=ci, color=COLOURS.get(s.algorithm, "tab:brown"),
                    marker="o", ms=4, capsize=3, lw=1.4, label=s.name)
    ax.set_xticks(x, instances)
    ax.set_xlabel("lattice resolution")
    ax.set_ylabel("best fitness (body lengths)")
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title("Best fitness per resolution, mean ± 95 % CI")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _panels(instances: list[str]) -> list[tuple[str, list[str]]]:
    if len(instances) <= MAX_PANELS:
        return [(i.replace("_", " "), [i]) for i in instances]
    return [(f"all {len(instances)} mazes pooled", instances)]


def _efficiency_figure(path: Path, instances, series, by) -> None:
    from ss_taichi.experiment import analysis as A  # noqa: PLC0415
    from ss_taichi.maze.search import mean_with_ci  # noqa: PLC0415

    plt = _plt()
    panels = _panels(instances)
    nr, nc = _grid(len(panels))
    fig, axes = plt.subplots(nr, nc, figsize=(4.6 * nc, 3.4 * nr), squeeze=False)
    for ax, (title, insts) in zip(axes.flat, panels):
        names, means, cis, colours, solved, budget = [], [], [], [], [], 0
        for s in series:
            rr = [r for i in insts for r in by.get((i, *s.key), [])]
            if not rr:
                continue
            m, ci = mean_with_ci(A.at_budget(rr))
            names.append(s.name)
            means.append(m / 1000)
            cis.append(0 if not math.isfinite(ci) else ci / 1000)
            colours.append(COLOURS.get(s.algorithm, "tab:brown"))
            solved.append(f"{sum(r['solved'] for r in rr)}/{len(rr)}")
            budget = max(budget, max(r["max_evaluations"] for r in rr))
        x = np.arange(len(names))
        ax.bar(x, means, yerr=cis, color=colours, capsize=4, edgecolor="black", lw=0.5)
        for xi, m, ci, sv in zip(x, means, cis, solved):
            ax.text(xi, m + ci + budget / 1000 * 0.02, sv, ha="center", va="bottom", fontsize=8)
        ax.axhline(budget / 1000, color="black", ls=":", lw=1, label=f"budget ({budget / 1000:.0f}k evaluations)")
        ax.set_xticks(x, names, rotation=30 if len(names) > 4 else 0, ha="right" if len(names) > 4 else "center")
        ax.set_ylabel("evaluations to solve (×1000)")
        ax.set_ylim(0, max([budget / 1000] + [m + c for m, c in zip(means, cis)]) * 1.25)
        ax.set_title(f"{title} maze" if len(insts) == 1 else title)
        ax.legend(loc="upper right", framealpha=0.9)
    for ax in list(axes.flat)[len(panels):]:
        ax.set_visible(False)
    fig.suptitle("Efficiency: mean evaluations to solve, 95 % CI\n(unsolved runs counted at the budget; "
                 "labels: solved/runs)", fontsize=10.5)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _robustness_figure(path: Path, instances, series, by, budgets) -> None:
    from matplotlib.ticker import MaxNLocator  # noqa: PLC0415

    from ss_taichi.experiment import analysis as A  # noqa: PLC0415

    plt = _plt()
    panels = _panels(instances)
    nr, nc = _grid(len(panels))
    fig, axes = plt.subplots(nr, nc, figsize=(4.6 * nc, 3.4 * nr), squeeze=False)
    for ax, (title, insts) in zip(axes.flat, panels):
        budget = max(budgets.get(i, 0) for i in insts)
        grid = np.linspace(0, budget, 401)
        n_runs = 0
        for s in series:
            rr = [r for i in insts for r in by.get((i, *s.key), [])]
            if not rr:
                continue
            n_runs = max(n_runs, len(rr))
            ax.step(grid / 1000, A.robustness_curve(rr, grid), where="post", color=COLOURS.get(s.algorithm),
                    lw=1.6, label=f"{s.name} ({sum(r['solved'] for r in rr)}/{len(rr)})")
        ax.set_xlabel("evaluations (×1000)")
        ax.set_ylabel(f"successes (of {n_runs} runs)")
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlim(0, budget / 1000)
        ax.set_ylim(0, max(n_runs, 1) * 1.05)
        ax.grid(alpha=0.3)
        ax.set_title(f"{title} maze" if len(insts) == 1 else title)
        ax.legend(loc="upper left")
    for ax in list(axes.flat)[len(panels):]:
        ax.set_visible(False)
    fig.suptitle("Robustness: successes over evaluations", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _complexity_figure(path: Path, instances, series, by) -> None:
    from ss_taichi.experiment import analysis as A  # noqa: PLC0415

    plt = _plt()
    panels = _panels(instances)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), squeeze=False)
    series = [s for s in series if any(r["solved"] for _, insts in panels for i in insts for r in by.get((i, *s.key), []))]
    width = 0.8 / max(len(series), 1)
    for k, (what, ylabel) in enumerate((("connections", "enabled connections"), ("hidden_nodes", "hidden nodes"))):
        ax = axes[0, k]
        for j, s in enumerate(series):
            means, cis = [], []
            for _, insts in panels:
                c = A.complexity([r for i in insts for r in by.get((i, *s.key), [])])
                means.append(c[what] if math.isfinite(c[what]) else 0)
                cis.append(c[what + "_ci"] if math.isfinite(c[what + "_ci"]) else 0)
            x = np.arange(len(panels)) + (j - (len(series) - 1) / 2) * width
            ax.bar(x, means, width, yerr=cis, capsize=2, color=COLOURS.get(s.algorithm), edgecolor="black", lw=0.4,
                   label=s.name)
        ax.set_xticks(np.arange(len(panels)), [t for t, _ in panels])
        ax.set_ylabel(f"{ylabel} (solution networks)")
        ax.set_title(f"Genomic complexity: {ylabel}")
        if series:
            ax.legend(ncol=2)
        else:
            ax.text(0.5, 0.5, "no solved runs", ha="center", va="center", transform=ax.transAxes)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _heatmaps(store, cells, instances, series, by, out: Path, cell: float) -> list[str]:
    from matplotlib.colors import LogNorm  # noqa: PLC0415

    from ss_taichi.experiment import analysis as A  # noqa: PLC0415
    from ss_taichi.experiment.runner import resolve_instance  # noqa: PLC0415
    from ss_taichi.maze.plot import draw_maze  # noqa: PLC0415
    from ss_taichi.maze.search import mean_with_ci  # noqa: PLC0415

    plt = _plt()
    sources = {c["instance"]: c["source"] for c in cells}
    head = ["maze", "algorithm", "runs", "H (mean ± 95 % CI, all runs)", "H (solved runs)", "H (unsolved runs)"]
    trows, crows, figs = [], [], []
    for inst in instances:
        maze = resolve_instance(sources[inst], inst)
        bounds = maze.bounds()
        typical = []
        for s in series:
            rr = by.get((inst, *s.key), [])
            if not rr:
                continue
            hs = {}
            for r in rr:
                pos = store.array(r["cell"], r["run_index"], "positions")
                if pos is not None and len(pos):
                    hs[r["run_index"]] = A.position_entropy(A.visit_grid(pos, bounds, cell))
            if not hs:
                continue
            solved = [r for r in rr if r["solved"] and r["run_index"] in hs]
            unsolved = [r for r in rr if not r["solved"] and r["run_index"] in hs]
            m, ci = mean_with_ci(list(hs.values()))
            ms = mean_with_ci([hs[r["run_index"]] for r in solved])
            mu = mean_with_ci([hs[r["run_index"]] for r in unsolved])
            trows.append([inst, s.name, len(hs), _h(m, ci), _h(*ms), _h(*mu)])
            crows.append([inst, s.algorithm, s.variant, len(hs), m, ci, ms[0], mu[0]])
            # typical run: the solved run with the median evaluations to solve, else the median-distance run
            pool = sorted(solved, key=lambda r: r["evaluations_to_solve"]) or sorted(
                [r for r in rr if r["run_index"] in hs], key=lambda r: r["best"] if r["best"] is not None else 0)
            pick = pool[(len(pool) - 1) // 2]
            typical.append((s, pick, hs[pick["run_index"]]))
        if not typical:
            continue
        n = len(typical)
        nc = min(n, 3)
        nr = math.ceil(n / nc)
        xmin, ymin, xmax, ymax = bounds
        aspect = (ymax - ymin) / max(xmax - xmin, 1e-9)
        fig, axes = plt.subplots(nr, nc, figsize=(4.6 * nc, (3.6 * max(aspect, 0.45) + 1.0) * nr + 0.6),
                                 squeeze=False)
        im = None
        for ax, (s, r, h) in zip(axes.flat, typical):
            pos = store.array(r["cell"], r["run_index"], "positions")
            grid = A.visit_grid(pos, bounds, cell).astype(float)
            grid[grid == 0] = np.nan   # white: no robot ended there
            im = ax.imshow(grid, extent=(xmin, xmin + grid.shape[1] * cell, ymin + grid.shape[0] * cell, ymin),
                           cmap="viridis", norm=LogNorm(vmin=1, vmax=np.nanmax(grid)), interpolation="nearest")
            draw_maze(ax, maze)
            when = (f"solved at E = {r['evaluations_to_solve']:,}" if r["solved"]
                    else f"unsolved, {r['evaluations']:,} evaluations")
            ax.set_title(f"{s.name}, run {r['run_index']}: {when}\nH = {h:.2f}", fontsize=9.5)
            fig.colorbar(im, ax=ax, fraction=0.046, pad=0.03, label="final positions per cell")
        for ax in list(axes.flat)[n:]:
            ax.set_visible(False)
        fig.suptitle(f"{inst.replace('_', ' ')} maze: final positions of all evaluations\nof a typical run "
                     f"({cell:g} × {cell:g} unit cells; white = never)", fontsize=10.5)
        fig.tight_layout()
        name = f"heatmap_{inst}.png"
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        figs.append(name)
    if not trows:
        return []
    (out / "entropy.md").write_text(_md_table(head, trows))
    _write_csv(out / "entropy.csv", ["maze", "algorithm", "variant", "runs", "h_mean", "h_ci95", "h_solved",
                                     "h_unsolved"], crows)
    sec = ["### Behavioural space: heatmaps and entropy\n",
           f"Heatmaps aggregate the final positions of all evaluations of a typical run (the solved run with the "
           f"median evaluations to solve; Table 4.1). Entropy H = −(1/log C) Σ (v_i/V) log(v_i/V) over the C "
           f"cells of a {cell:g}-unit grid covering the maze. [entropy.md](entropy.md), "
           "[entropy.csv](entropy.csv).\n", _md_table(head, trows)]
    sec += [f"![{f}]({f})\n" for f in figs]
    return sec


def _h(m: float, ci: float) -> str:
    if not math.isfinite(m):
        return "–"
    return f"{m:.3f}" + (f" ± {ci:.3f}" if math.isfinite(ci) else "")


if __name__ == "__main__":
    sys.exit(main())
