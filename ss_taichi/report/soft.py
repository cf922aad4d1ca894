"""The soft-robot section of the report: best fitness and explored feature-map bins per resolution (95 % CI),
fitness over generations and over resolution (Fig. 4.12-4.13), robustness over distance thresholds (Fig. 4.14),
explored bins and feature maps (Fig. 4.15-4.16), the champions' trail metrics (Table 4.5).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ss_taichi.report._common import (
    COLOURS,
    MAX_PANELS,
    SOFT_THRESHOLDS,
    _fmt,
    _grid,
    _group,
    _md_table,
    _plt,
    _with_runs,
    _write_csv,
)
from ss_taichi.softbody.analysis import trajectory_metrics
from ss_taichi.statistics import mean_with_ci

__all__ = ["soft_section"]


def soft_section(store, cells: list[dict], rows: list[dict], out: Path, **options) -> list[str]:
    """Soft-robot section (``options``: the maze section's, not used here): ``soft_fitness.{md,csv}`` (mean best fitness and explored bins, 95 % CI, per resolution
    and algorithm), ``soft_generations.png`` (fitness over generations), ``soft_resolutions.png``, then
    :func:`_soft_robustness`, :func:`_soft_structures` and :func:`_soft_behaviour`."""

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
    from ss_taichi.softbody.search import feature_map  # noqa: PLC0415  (Numba, SciPy import cost)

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
