"""``python -m ss_taichi.bench search``: the whole search loop (NEAT bookkeeping, scoring, simulation).

Runs ``--runs`` independent runs of one algorithm in lockstep on the kernel for ``--generations``
generations and reports evaluations per second, split into simulation and everything else, and the memory the
search state took (the growth of the process's peak resident memory while the driver was built and run).

``--grown FILE`` times the same loop late in long runs, where genomes have grown: the runs start from the
checkpoint ``FILE`` (made on first use by running ``--grow-generations`` generations, untimed, with a progress bar,
and kept for the next benchmark) and are timed for ``--generations`` more.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import time
from pathlib import Path

from ss_taichi import pickles
from ss_taichi.cli.common import (
    add_arch_flag,
    add_engine_flag,
    print_json,
    progress_bar,
    require_positive,
    seed_value,
    start_runtime,
)
from ss_taichi.errors import InputError
from ss_taichi.files import atomic_write

__all__ = ["add_parser"]


def add_parser(subparsers) -> None:
    from ss_taichi.evo.algorithms import ALGORITHMS  # noqa: PLC0415  (SciPy, NumPy import cost)

    parser = subparsers.add_parser("search", help="whole search loop: evaluations per second")
    parser.add_argument("--maze", default="medium", help="maze name or file (default medium)")
    parser.add_argument("--algo", dest="algorithm", choices=ALGORITHMS, default="ss")
    parser.add_argument("--runs", type=int, default=50, help="runs in lockstep (default 50)")
    parser.add_argument("--generations", type=int, default=4, help="generations to run (default 4)")
    parser.add_argument("--offspring-per-step", type=int, default=1, help="offspring per run per launch (default 1)")
    parser.add_argument("--workers", type=int, default=1, help="processes for the NEAT bookkeeping (default 1)")
    parser.add_argument("--seed", type=seed_value, default=0, help="root seed (default 0)")
    parser.add_argument("--fake-evaluator", action="store_true",
                        help="time the search driver alone, with a cheap stand-in for the simulator")
    parser.add_argument("--grown", type=Path, metavar="FILE",
                        help="start from grown populations: the checkpoint FILE (made on first use by running "
                             "--grow-generations generations first, untimed, and kept)")
    parser.add_argument("--grow-generations", type=int, default=300,
                        help="generations that make the --grown checkpoint (default 300)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    add_arch_flag(parser)
    add_engine_flag(parser)
    parser.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from ss_taichi.evo.engine_warm_up import compile_engine  # noqa: PLC0415  (NumPy, Numba, SciPy import cost)
    from ss_taichi.evo.lockstep import WeightHashEvaluator  # noqa: PLC0415  (NumPy, Numba, SciPy import cost)
    from ss_taichi.evo.params import apply_overrides  # noqa: PLC0415  (SciPy, NumPy import cost)
    from ss_taichi.maze.domain import MazeDomain  # noqa: PLC0415  (NumPy, Numba, SciPy import cost)

    require_positive(args, "runs", "generations", "workers", "grow_generations")
    if args.grown is not None and args.workers > 1:
        raise InputError("--grown", "", "times the in-process driver only; use --workers 1")
    domain = MazeDomain()
    maze = domain.resolve(args.maze)
    params = domain.default_params(maze.name, args.algorithm)
    # Never stop early, so every run does the same work; positions are not kept.
    params = apply_overrides(params, {"generations": args.generations, "offspring_per_step": args.offspring_per_step,
                                      "stop_at_solution": False})
    params = dataclasses.replace(params, record_positions=False)
    info = start_runtime(args)
    compile_engine()  # untimed: Numba compiles the engine (or loads its cache) here, not inside the timing
    if args.fake_evaluator:  # the driver alone: a cheap deterministic stand-in whose goal is never reached
        evaluator = WeightHashEvaluator(goal=(299.0, 1.0), radius=0.5)
    else:
        evaluator = domain.evaluator([maze], params, {})
        domain.new_driver(params, evaluator, root_seed=args.seed + 1, run_indices=[0, 1]).step()  # compile; untimed
    grown = None
    if args.grown is not None:
        grown = _grown_driver(args, domain, maze.name, params, evaluator)
    peak_before = _peak_rss_bytes()
    if grown is not None:
        driver, start = grown
    else:
        driver, start = domain.new_driver(params, evaluator, root_seed=args.seed, run_indices=list(range(args.runs)),
                                          workers=args.workers), None
    driver.use_engine(args.engine)
    evaluations_before, simulation_before, rounds_before = driver.evaluations, driver.eval_seconds, driver.rounds
    began, cpu = time.perf_counter(), time.process_time()
    try:
        driver.run()
        evaluations = driver.evaluations - evaluations_before
    finally:
        if args.workers > 1:
            driver.close()
    wall, cpu = time.perf_counter() - began, time.process_time() - cpu
    state_growth = max(0, _peak_rss_bytes() - peak_before) if args.workers == 1 and grown is None else None
    simulation = driver.eval_seconds - simulation_before
    result = {
        "benchmark": "search", "maze": maze.name, "algorithm": args.algorithm, "arch": info.arch,
        "runs": args.runs, "generations": args.generations, "offspring_per_step": args.offspring_per_step,
        "workers": args.workers, "evaluations": evaluations, "seconds": wall, "rounds": driver.rounds - rounds_before,
        "evaluations_per_second": evaluations / wall,
        "simulation_seconds": simulation,
        "search_state_bytes": state_growth,
        "bookkeeping_seconds": wall - simulation,
        "grown_from": None if start is None else {"checkpoint": str(args.grown), **start},
        "parent_process_cpu_seconds": cpu, "cpu_count": os.cpu_count(),
    }
    if args.json:
        print_json(result)
    else:
        grown_text = "" if start is None else (
            f" from generation {start['generation']} (mean {start['mean_connections']:.1f} links, "
            f"{start['mean_hidden']:.1f} hidden nodes)")
        print(f"{args.algorithm} on {maze.name}, {args.runs} runs x {args.generations} generations{grown_text}: "
              f"{result['evaluations_per_second']:,.0f} evaluations/s ({evaluations:,} in {wall:.1f} s, "
              f"{args.workers} bookkeeping process(es); "
              f"simulation {simulation:.1f} s, NEAT bookkeeping and scoring "
              f"{result['bookkeeping_seconds']:.1f} s)"
              + (f"; search state {state_growth / 2**20:,.0f} MiB" if state_growth is not None else ""))
    return 0


def _grown_driver(args: argparse.Namespace, domain, maze: str, params, evaluator) -> tuple:
    """The driver of the ``--grown`` checkpoint, with ``--generations`` more generations of budget, and the state it
    starts from (its generation and the population's mean links and hidden nodes). Makes the checkpoint first when
    the file does not exist: ``--runs`` runs of ``--algo`` on ``--maze`` for ``--grow-generations`` generations."""
    path = args.grown
    wanted = {"maze": maze, "algorithm": args.algorithm, "runs": args.runs, "seed": args.seed}
    if not path.exists():
        grow = dataclasses.replace(params, generations=args.grow_generations)
        driver = domain.new_driver(grow, evaluator, root_seed=args.seed, run_indices=list(range(args.runs)))
        driver.use_engine(args.engine)
        with progress_bar(args.runs * grow.max_evaluations, desc=f"growing {path.name}") as bar:
            while driver.step():
                bar.update(driver.evaluations - bar.n)
        atomic_write(path, pickles.dumps({"bench": "search", **wanted, "driver": domain.driver_state(driver)}))
    try:
        stored = pickles.loads(path.read_bytes())
        held = {key: stored[key] for key in wanted}
        driver = domain.resume_driver(stored["driver"], evaluator)
    except Exception as error:  # not a checkpoint of this benchmark: one line, exit 2
        raise InputError(path, "", f"is not a bench search --grown checkpoint ({type(error).__name__}: {error})"
                         ) from None
    if held != wanted:
        raise InputError(path, "", f"holds {held}; this benchmark needs {wanted} (give another FILE to grow one)")
    first = driver.runs[0]
    generation = first.params.generations
    more = dataclasses.replace(first.params, generations=generation + args.generations)
    driver.params = more
    for run in driver.runs:
        run.params = more
    genomes = [run.genomes[s] for run in driver.runs for s in run.order]
    start = {"generation": generation,
             "mean_connections": sum(g.n_connections for g in genomes) / len(genomes),
             "mean_hidden": sum(g.n_hidden for g in genomes) / len(genomes)}
    return driver, start


def _peak_rss_bytes() -> int:
    """This process's peak resident memory so far (``ru_maxrss``, KiB on Linux): the search state is the growth of
    the peak while the driver is built and run (in-process driver only; worker processes hold it otherwise)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
