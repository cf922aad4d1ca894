"""``python -m ss_taichi.report DIR --out REPORT``: figures (PNG) and tables (Markdown, CSV) from an experiment store.

Reads ``DIR/results.sqlite`` (written by ``python -m ss_taichi.run experiment``) and writes, for the maze runs:
efficiency (mean evaluations to solve, 95 % CI; Fig. 4.5; next to the thesis' quoted values for the shipped
thesis experiments, :mod:`ss_taichi.experiment.thesis`), robustness (successes over evaluations; Fig. 4.6),
the tournament table (Tables 4.3 / 5.2 / 6.3), Tukey's HSD between algorithms, heatmaps of final positions of a
typical run with their entropy H (Table 4.1) and the entropy of every run, and genomic complexity (Table 4.2);
for the soft-robot runs: mean best fitness and explored feature-map bins per resolution and algorithm (95 % CI),
fitness over generations and best fitness over resolution (Fig. 4.12-4.13), robustness over distance thresholds
(Fig. 4.14), explored bins and typical feature maps (Fig. 4.15-4.16) and the champions' trail metrics (Table 4.5).
``REPORT/index.md`` links everything; the sections of a domain without runs are left out. One module per domain's
section (:mod:`ss_taichi.report.maze`, :mod:`ss_taichi.report.soft`).

``python -m ss_taichi.report compare DIR:CELL DIR:CELL …`` prints cells of one or several stores side by side,
each tested against the first (Fisher, Mann-Whitney; :mod:`ss_taichi.report.compare`).
``python -m ss_taichi.report merge SRC_DIR … --out DIR [--no-arrays] [--checkpoints]`` copies the finished runs of
stores into one (:mod:`ss_taichi.report.merge`).
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence
from pathlib import Path

from ss_taichi.cli.common import OneLineErrorParser
from ss_taichi.domains import DOMAINS, get_domain
from ss_taichi.errors import InputError
from ss_taichi.experiment.store import Store
from ss_taichi.report._common import _write_runs_csv
from ss_taichi.report.compare import compare_main
from ss_taichi.report.merge import merge_main

__all__ = ["main", "write_report"]


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["compare"]:
        return compare_main(argv[1:])
    if argv[:1] == ["merge"]:
        return merge_main(argv[1:])
    parser = OneLineErrorParser(prog="python -m ss_taichi.report", description=__doc__.splitlines()[0],
                                epilog="python -m ss_taichi.report compare DIR:CELL DIR:CELL ...: cells of one or "
                                       "several stores side by side, each tested against the first (compare --help); "
                                       "python -m ss_taichi.report merge SRC_DIR ... --out DIR: copy stores' finished "
                                       "runs into one (merge --help)")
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


def write_report(directory: Path, out: Path, *, cell: float = 5.0, heatmaps: bool = True) -> Path:
    """Write the report of the store in ``directory`` into ``out``; returns the index file."""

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
        for name in DOMAINS:  # each domain's section, over its own runs (a domain without runs has none)
            mine = [r for r in rows if r["domain"] == name]
            if mine:
                sections += _section(get_domain(name))(store, cells, mine, out, cell=cell, heatmaps=heatmaps)
        if not rows:
            sections.append("No finished runs yet.\n")
    index = out / "index.md"
    index.write_text("\n".join(sections))
    return index


def _section(domain):
    """The report section a domain names (``"module:function"``, :attr:`~ss_taichi.domains.Domain.report_section`)."""
    module, _, function = domain.report_section.partition(":")
    return getattr(importlib.import_module(module), function)
