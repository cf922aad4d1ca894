"""``python -m ss_taichi.report merge SRC_DIR … --out DIR``: copy the finished runs of one or several experiment stores
into one (:meth:`ss_taichi.experiment.store.Store.merge_from`).

Uses: combine the stores of several machines or processes that ran parts of one grid; keep a small copy of a long
measurement without its arrays (``--no-arrays``: every table and ``report compare`` work on it, the heatmaps need
the positions) where it survives the machine, e.g. under version control; carry an interrupted grid to another
machine with its checkpoints (``--checkpoints``) and resume it there with the same ``run experiment`` command. The
sources are only read. A cell registered in two stores with other parameters, or a run whose results differ,
is refused with one line naming the source, and nothing of that source is copied.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

from ss_taichi.cli.common import OneLineErrorParser
from ss_taichi.errors import InputError
from ss_taichi.experiment.store import STORE_NAME, Store

__all__ = ["merge_main"]


def merge_main(argv: Sequence[str]) -> int:
    parser = OneLineErrorParser(prog="python -m ss_taichi.report merge", description=__doc__.splitlines()[0])
    parser.add_argument("sources", type=Path, nargs="+", help="experiment directories (each holds results.sqlite)")
    parser.add_argument("--out", type=Path, required=True, help="the store to merge into (created if absent)")
    parser.add_argument("--no-arrays", action="store_true",
                        help="copy the runs without their arrays (positions, champions): a small copy")
    parser.add_argument("--checkpoints", action="store_true",
                        help="also copy the checkpoints of unfinished batches, to resume them from the copy")
    args = parser.parse_args(list(argv))
    try:
        for source in args.sources:
            if source.resolve() == args.out.resolve():
                raise InputError(source, "", "is the --out store itself")
            if not (source / STORE_NAME).exists():
                raise InputError(source, "", f"no {STORE_NAME} here (not an experiment directory)")
        with Store(args.out) as target:
            for source in args.sources:
                with Store(source, create=False) as store:
                    n = target.merge_from(store, arrays=not args.no_arrays, checkpoints=args.checkpoints)
                print(f"{source}: {n.cells} cells, {n.runs} runs added ({n.runs_present} already there), "
                      f"{n.arrays} arrays, {n.checkpoints} checkpoints")
    except InputError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0
