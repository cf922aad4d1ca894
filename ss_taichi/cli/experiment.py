"""``python -m ss_taichi.run experiment FILE --out DIR``: run a grid of runs described by a TOML experiment file.

Every finished run is stored in ``DIR/results.sqlite`` (one transaction per run). Running the same command again
skips the stored runs and redoes the interrupted ones, so a killed experiment is resumed by repeating it; raising
``--runs`` adds runs to every cell. ``python -m ss_taichi.report DIR --out REPORT`` turns the store into figures
and tables. File format, store schema and backends: ``docs/experiments.md``.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
from pathlib import Path

from ss_taichi.cli.common import add_arch_flag, require_positive
from ss_taichi.errors import InputError
from ss_taichi.files import check_output_dir

__all__ = ["add_parser"]


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("experiment", help="run a TOML experiment file (grid of runs) into a results store",
                              description=__doc__.splitlines()[0])
    p.add_argument("file", type=Path, help="experiment file (see experiments/ and docs/experiments.md)")
    p.add_argument("--out", type=Path, required=True, help="experiment directory (holds results.sqlite)")
    p.add_argument("--runs", type=int, default=None, help="runs per cell (default: the file's runs)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local (default): this process; ray: spread batches over a Ray cluster's workers")
    p.add_argument("--address", default=None,
                   help="Ray cluster address HOST:PORT (default: RAY_ADDRESS, else a local Ray instance)")
    p.add_argument("--ray-workers", type=int, default=None, help="Ray actors (default: the cluster's CPUs)")
    p.add_argument("--batch-runs", type=int, default=None,
                   help="at most this many runs per batch (default: all pending runs of a cell in one batch)")
    p.add_argument("--instances", default=None,
                   help="comma-separated subset of the file's mazes / resolutions to run now (default all)")
    p.add_argument("--algorithms", default=None, help="comma-separated subset of the file's algorithms (default all)")
    p.add_argument("--variants", default=None, help="comma-separated subset of the file's variants (default all)")
    p.add_argument("--checkpoint-every", type=float, default=300.0,
                   help="seconds between checkpoints of a running batch in the store (local backend; default 300)")
    p.add_argument("--dry-run", action="store_true", help="list the cells and pending runs, run nothing")
    p.add_argument("--discard-changed", action="store_true",
                   help="delete the stored results of cells whose maze file changed since they ran, and rerun them "
                        "(without it such a store is refused)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_arch_flag(p)
    p.set_defaults(func=_run)


def _subset(cells, attr: str, text: str | None, flag: str):
    if text is None:
        return cells
    wanted = [t.strip() for t in text.split(",") if t.strip()]
    known = list(dict.fromkeys(getattr(c, attr) for c in cells))
    for w in wanted:
        if w not in known:
            raise InputError(flag, "", f"{w!r} is not in the experiment (expected some of {', '.join(known)})")
    return [c for c in cells if getattr(c, attr) in wanted]


def _run(args: argparse.Namespace) -> int:
    from ss_taichi.experiment.config import load_experiment  # noqa: PLC0415  (NumPy import cost)
    from ss_taichi.experiment.runner import plan_batches, run_experiment  # noqa: PLC0415  (NumPy import cost)
    from ss_taichi.experiment.store import STORE_NAME, Store  # noqa: PLC0415  (NumPy import cost)

    require_positive(args, *(name for name in ("batch_runs", "ray_workers", "checkpoint_every")
                             if getattr(args, name) is not None))
    check_output_dir(args.out, "--out")
    exp = load_experiment(args.file, runs=args.runs)
    cells = _subset(exp.cells, "instance", args.instances, "--instances")
    cells = _subset(cells, "algorithm", args.algorithms, "--algorithms")
    exp.cells = _subset(cells, "variant", args.variants, "--variants")
    if args.dry_run:
        store = Store(args.out) if (args.out / STORE_NAME).exists() else None
        batches = plan_batches(exp.cells, store, args.batch_runs)
        if store is not None:
            store.close()
        pending = sum(len(b.run_indices) for b in batches)
        for c in exp.cells:
            print(f"{c.key}: seed {c.seed}, {c.runs} runs, budget {c.max_evaluations:,} evaluations")
        print(f"{len(exp.cells)} cells, {pending} of {sum(c.runs for c in exp.cells)} runs pending "
              f"in {len(batches)} batches")
        return 0
    from ss_taichi.experiment.runner import STOP  # noqa: PLC0415  (NumPy import cost)

    STOP.clear()
    # Ctrl-C or SIGTERM: the running batch checkpoints after its current round and the command stops (exit 130);
    # a second signal stops at once (finished runs are stored either way).
    previous = {sig: signal.signal(sig, _stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        summary = run_experiment(exp, args.out, backend=args.backend, address=args.address, batch_runs=args.batch_runs,
                                 arch=args.arch, threads=args.threads, progress=not args.no_progress,
                                 ray_workers=args.ray_workers, checkpoint_every=args.checkpoint_every,
                                 discard_changed=args.discard_changed)
    except KeyboardInterrupt:
        print(f"interrupted: finished runs are stored; repeat the command to resume ({args.out})", file=sys.stderr)
        return 130
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    _print_summary(exp, args.out)
    rate = summary["evaluations_per_second"]
    print(f"{summary['stored_now']} runs stored now, {summary['runs'] - summary['missing']}/{summary['runs']} done; "
          f"{summary['seconds']:.0f} s, {rate:,.0f} evaluations/s" if math.isfinite(rate) else "")
    print(f"results in {args.out}/results.sqlite; report: python -m ss_taichi.report {args.out} --out REPORT")
    return 0 if summary["missing"] == 0 else 1


def _stop(signum, frame):  # noqa: ARG001
    from ss_taichi.experiment.runner import STOP, request_stop  # noqa: PLC0415  (NumPy import cost)

    if STOP.is_set():
        raise KeyboardInterrupt
    request_stop()


def _print_summary(exp, out: Path) -> None:
    from ss_taichi.experiment.store import Store  # noqa: PLC0415  (NumPy import cost)

    with Store(out) as store:
        rows = store.runs()
    from ss_taichi.statistics import mean_with_ci  # noqa: PLC0415  (NumPy import cost)

    for c in exp.cells:
        mine = [r for r in rows if r["cell"] == c.key and r["run_index"] < c.runs]
        if c.domain == "soft":
            mean, ci = mean_with_ci([r["best"] for r in mine if r["best"] is not None])
            best = "–" if not math.isfinite(mean) else f"{mean:.2f}" + (f" ± {ci:.2f}" if math.isfinite(ci) else "")
            print(f"  {c.key}: {len(mine)} runs, mean best fitness {best} body lengths")
        else:
            print(f"  {c.key}: {sum(r['solved'] for r in mine)}/{len(mine)} solved")
