"""Helpers shared by the report's domain sections: number formats, Markdown and CSV tables, the series of
a store's cells, matplotlib set-up and panel layouts.
"""

from __future__ import annotations

import csv
import math
from collections import defaultdict
from pathlib import Path

from ss_taichi.experiment.analysis import label

__all__ = ['MAX_PANELS', 'SOFT_THRESHOLDS', 'COLOURS']

#: Above this many instances the per-instance figures are replaced by figures pooled over all instances.
MAX_PANELS = 8
#: Distance thresholds of the soft-robot robustness curves, body lengths (thesis Fig. 4.14: "from 5 to 15").
SOFT_THRESHOLDS = tuple(range(5, 16))
COLOURS = {"os": "tab:gray", "rs": "tab:olive", "ns": "tab:blue", "ss": "tab:red", "ss-r": "tab:purple",
           "ss-np": "tab:orange", "nss": "tab:green", "ns-ss": "tab:cyan", "ns-lc": "navy", "ss-lc": "darkred",
           "nss-lc": "darkgreen", "ns-ss-lc": "darkcyan", "ssa-lc": "tab:pink"}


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


def _panels(instances: list[str]) -> list[tuple[str, list[str]]]:
    if len(instances) <= MAX_PANELS:
        return [(i.replace("_", " "), [i]) for i in instances]
    return [(f"all {len(instances)} mazes pooled", instances)]
