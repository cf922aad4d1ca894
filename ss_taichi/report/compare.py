"""``python -m ss_taichi.report compare DIR:CELL DIR:CELL …``: cells of one or several stores side by side, each
against the first, with the tests docs/results.md quotes for every claimed difference.

Each argument names a store folder (holding ``results.sqlite``) and one of its cells, e.g.
``runs/ch4:maze/hard/ss/default``. A row gives the cell's successes, its mean evaluations to solve with unsolved
runs counted at the budget (the thesis' measure, §4.1.3) and over the solved runs only, each with its 95 % CI,
and, from the second row on, Fisher's exact p on the successes and the Mann-Whitney p on the budget-counted
evaluations against the first row (:func:`ss_taichi.experiment.analysis.difference_tests`). ``--runs N`` keeps the
runs with index below N of every cell (a 20-run row of a 50-run cell is its first 20 runs). Where a cell is one of
a shipped thesis experiment's (``experiments/``) for which the thesis' text states a result
(:mod:`ss_taichi.experiment.thesis`), a last column gives it and tests the cell against it: Fisher's exact p on
the successes, Welch's p on the budget-counted evaluations (:func:`ss_taichi.experiment.analysis.tests_against_quoted`).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

from ss_taichi.cli.common import OneLineErrorParser
from ss_taichi.errors import InputError
from ss_taichi.experiment import analysis as A
from ss_taichi.experiment.store import Store
from ss_taichi.experiment.thesis import THESIS_RUNS, thesis_efficiency, thesis_successes
from ss_taichi.report._common import _fmt, _md_table

__all__ = ["compare_main", "compare_table", "cell_runs"]

HEADER = ["store", "cell", "solved", "evaluations, unsolved at the budget", "solved runs only",
          "against the first (Fisher, Mann-Whitney)"]


def cell_runs(spec: str, *, runs: int | None = None) -> tuple[str, str, list[dict]]:
    """``(store folder, cell, run rows)`` of ``"DIR:CELL"``; an :class:`InputError` naming the argument when the
    folder holds no store, the cell is not in it, or it has no finished runs. Each row has the store's experiment
    name as ``"experiment"``."""
    directory, colon, cell = spec.rpartition(":")
    if not colon or not directory or not cell:
        raise InputError(spec, "", "expected DIR:CELL, a store folder and one of its cells, "
                                   "e.g. runs/ch4:maze/hard/ss/default")
    with Store(Path(directory), create=False) as store:
        cells = [c["cell"] for c in store.cells()]
        if cell not in cells:
            shown = ", ".join(cells[:8]) + (f" and {len(cells) - 8} more" if len(cells) > 8 else "")
            raise InputError(spec, "", f"no cell {cell!r} in this store (it has {shown or 'no cells'})")
        experiment = next(c["experiment"] for c in store.cells() if c["cell"] == cell)
        rows = [{**r, "experiment": experiment} for r in store.runs(cell=cell) if runs is None or r["run_index"] < runs]
    if not rows:
        raise InputError(spec, "", "the cell has no finished runs" + (f" below run {runs}" if runs else ""))
    return directory, cell, rows


def compare_table(specs: Sequence[str], *, runs: int | None = None) -> str:
    """The Markdown table of ``specs`` (``"DIR:CELL"`` each), every row tested against the first, and against the
    thesis where it states a result for the cell."""
    cells = [cell_runs(spec, runs=runs) for spec in specs]
    first = cells[0][2]
    table, quoted_any = [], False
    for k, (directory, cell, rows) in enumerate(cells):
        e = A.efficiency(rows)
        against = "—"
        if k:
            d = A.difference_tests(rows, first)
            against = f"Fisher p = {d['fisher_p']:.2g}, MW p = {d['mann_whitney_p']:.2g}"
        quoted = _against_thesis(rows)
        quoted_any |= quoted != "–"
        table.append([directory, cell, f"{e['successes']}/{e['runs']}",
                      _fmt(e["mean_evaluations_unsolved_at_budget"], e["ci95_evaluations_unsolved_at_budget"]),
                      _fmt(e["mean_evaluations_to_solve"], e["ci95_evaluations_to_solve"]), against, quoted])
    if not quoted_any:
        return _md_table(HEADER, [row[:-1] for row in table])
    return _md_table([*HEADER, "the thesis (its runs), and against it (Fisher, Welch)"], table)


def _against_thesis(rows: Sequence[dict]) -> str:
    """``"k/n, mean ± ci: Fisher p = …, Welch p = …"`` for a cell of a thesis experiment whose result the text
    states, else ``"–"``."""
    r0 = rows[0]
    experiment, maze, algorithm = r0["experiment"], r0["instance"], r0["algorithm"]
    if r0["variant"] != "default" or experiment not in THESIS_RUNS:
        return "–"
    successes = thesis_successes(experiment, maze, algorithm)
    efficiency = thesis_efficiency(experiment, maze, algorithm)
    if successes is None and efficiency is None:
        return "–"
    mean_ci = None if efficiency is None else efficiency[1:]
    p = A.tests_against_quoted(rows, successes=successes, mean_ci=mean_ci, runs=THESIS_RUNS[experiment])
    said = [f"{successes[0]}/{successes[1]}" if successes else f"{THESIS_RUNS[experiment]} runs"]
    if mean_ci is not None:
        said.append(_fmt(*mean_ci))
    tests = [f"{name} p = {p[key]:.2g}" for name, key in (("Fisher", "fisher_p"), ("Welch", "welch_p"))
             if p[key] == p[key]]
    return ", ".join(said) + (": " + ", ".join(tests) if tests else "")


def compare_main(argv: Sequence[str]) -> int:
    parser = OneLineErrorParser(prog="python -m ss_taichi.report compare", description="Cells of one or several stores side by side, each against the first: successes, "
                                "evaluations to solve (unsolved at the budget, and solved runs only) with 95 % CIs, "
                                "Fisher's exact p on the successes and the Mann-Whitney p on the budget-counted "
                                "evaluations.")
    parser.add_argument("cells", nargs="+", metavar="DIR:CELL", help="a store folder and one of its cells")
    parser.add_argument("--runs", type=int, default=None, help="only the runs with index below N of every cell")
    args = parser.parse_args(argv)
    try:
        if args.runs is not None and args.runs < 1:
            raise InputError("--runs", "", f"expected a positive number of runs, got {args.runs}")
        print(compare_table(args.cells, runs=args.runs), end="")
    except InputError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0
