"""The maze section of the report: efficiency next to the thesis (Fig. 4.5), robustness (Fig. 4.6), the
tournament (Tables 4.3 / 5.2 / 6.3), Tukey's HSD, heatmaps and entropies (Table 4.1), genomic complexity (Table 4.2).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ss_taichi.experiment import analysis as A
from ss_taichi.experiment.runner import resolve_instance
from ss_taichi.experiment.thesis import thesis_efficiency
from ss_taichi.maze.plot import draw_maze
from ss_taichi.report._common import (
    COLOURS,
    _fmt,
    _grid,
    _group,
    _md_table,
    _panels,
    _plt,
    _with_runs,
    _write_csv,
)
from ss_taichi.statistics import mean_with_ci

__all__ = ["maze_section"]


def maze_section(store, cells: list[dict], rows: list[dict], out: Path, *, cell: float = 5.0,
                 heatmaps: bool = True) -> list[str]:

    cells, instances, series, by = _group(cells, rows, "maze")
    budgets = {c["instance"]: c["max_evaluations"] for c in cells}
    sec = ["## Maze navigation\n"]

    # -- efficiency ------------------------------------------------------------------------------------------
    experiment = cells[0]["experiment"] if cells else ""
    quoted = {(inst, s.key): thesis_efficiency(experiment, inst, s.algorithm) if s.variant == "default" else None
              for inst, s, _ in _with_runs(instances, series, by)}
    sources = sorted({q[0] for q in quoted.values() if q})
    # the thesis' measure first, its quoted figure beside it, the solved-only mean after them (issue 19 item 5)
    header = (["maze", "algorithm", "runs", "successes", "evaluations, unsolved at budget"]
              + ([f"thesis ({', '.join(sources)})"] if sources else []) + ["evaluations to solve (solved runs only)",
                                                                            "budget"])
    table, csv_rows = [], []
    for inst, s, rr in _with_runs(instances, series, by):
        e = A.efficiency(rr)
        q = quoted[(inst, s.key)]
        table.append([inst, s.name, e["runs"], e["successes"],
                      _fmt(e["mean_evaluations_unsolved_at_budget"], e["ci95_evaluations_unsolved_at_budget"])]
                     + ([_fmt(q[1], q[2]) if q else "–"] if sources else [])
                     + [_fmt(e["mean_evaluations_to_solve"], e["ci95_evaluations_to_solve"]),
                        f"{e['max_evaluations']:,}"])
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
            "Mean evaluations to solve with 95 % confidence intervals (Student t). The headline column is the "
            "thesis' measure (Fig. 4.5): runs without a solution count at the budget; the mean over solved runs "
            "only follows it." + quoted_note + " Table: [efficiency.md](efficiency.md), "
            "[efficiency.csv](efficiency.csv).\n", _md_table(header, table), "![efficiency](efficiency.png)\n"]

    # -- quality diversity (the MAP-Elites cells: archive metrics stored per run) ---------------------------------
    qd_cells = [(inst, s, [r["metrics"] for r in rr if "qd_score" in r["metrics"]])
                for inst, s, rr in _with_runs(instances, series, by)]
    qd_cells = [(inst, s, m) for inst, s, m in qd_cells if m]
    if qd_cells:
        head = ["maze", "algorithm", "runs", "QD score", "coverage (% of cells)", "elites"]
        table, csv_rows = [], []
        for inst, s, m in qd_cells:
            score, cover, elites = (mean_with_ci([x[key] for x in m]) for key in ("qd_score", "coverage", "elites"))
            table.append([inst, s.name, len(m), _fmt(*score), _fmt(cover[0] * 100, cover[1] * 100, k=False),
                          _fmt(*elites, k=False)])
            csv_rows.append([inst, s.algorithm, s.variant, len(m), *score, *cover, *elites])
        _write_csv(out / "quality_diversity.csv", ["maze", "algorithm", "variant", "runs", "qd_score", "ci95_qd_score",
                                                   "coverage", "ci95_coverage", "elites", "ci95_elites"], csv_rows)
        (out / "quality_diversity.md").write_text(_md_table(head, table))
        sec += ["### Quality diversity (MAP-Elites)\n",
                "The archive of each MAP-Elites run when it ended (at its first solution, or at the budget): QD "
                "score (the sum of the elites' objectives), coverage and elites, mean ± 95 % CI over the runs "
                "(docs/algorithms.md decisions 34-41). [quality_diversity.md](quality_diversity.md), "
                "[quality_diversity.csv](quality_diversity.csv).\n", _md_table(head, table)]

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
    head = ["maze", "A", "B", "mean A − B (evaluations)", "95 % CI", "p (Tukey HSD)", "significant (p < 0.05)",
            "p (Fisher, successes)", "p (Mann-Whitney)"]
    trows, crows = [], []
    scopes = [(inst, [inst]) for inst in instances] + ([("all mazes", instances)] if len(instances) > 1 else [])
    for scope, insts in scopes:
        runs_of = {s.name: [r for i in insts for r in by.get((i, *s.key), [])] for s in series}
        for t in A.tukey({name: A.at_budget(rr) for name, rr in runs_of.items()}):
            d = A.difference_tests(runs_of[t["a"]], runs_of[t["b"]])
            trows.append([scope, t["a"], t["b"], _fmt(t["diff"]), f"[{_fmt(t['low'])}, {_fmt(t['high'])}]",
                          f"{t['p']:.3g}", "yes" if t["p"] < 0.05 else "no", f"{d['fisher_p']:.2g}",
                          f"{d['mann_whitney_p']:.2g}"])
            crows.append([scope, t["a"], t["b"], t["diff"], t["low"], t["high"], t["p"], d["fisher_p"],
                          d["mann_whitney_p"]])
    if trows:
        (out / "tukey.md").write_text(_md_table(head, trows))
        _write_csv(out / "tukey.csv", ["maze", "a", "b", "diff", "ci_low", "ci_high", "p", "fisher_p",
                                       "mann_whitney_p"], crows)
        sec += ["### Pairwise significance (Tukey's HSD, Fisher, Mann-Whitney)\n",
                "Tukey's HSD and Mann-Whitney on evaluations to solve with unsolved runs counted at the budget, "
                "Fisher's exact test on the successes, per maze and pooled; \"significant\" is Tukey's. "
                "[tukey.md](tukey.md), [tukey.csv](tukey.csv). Cells of different stores: "
                "`python -m ss_taichi.report compare DIR:CELL DIR:CELL …`.\n", _md_table(head, trows)]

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


def _efficiency_figure(path: Path, instances, series, by) -> None:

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
