"""``python -m ss_taichi.bench search``: the whole search loop (NEAT bookkeeping, scoring, simulation).

Runs ``--runs`` independent runs of one algorithm in lockstep on the kernel for ``--generations``
generations and reports evaluations per second, split into simulation and everything else, and the memory the
search state took (the growth of the process's peak resident memory while the driver was built and run).

``--grown FILE`` times the same loop late in long runs, where genomes have grown: the runs start from the
checkpoint ``FILE`` (made on first use by running ``--grow-generations`` generations, untimed, with a progress bar,
and kept for the next benchmark) and are timed for ``--generations`` more.

``--kernel-times`` also times every call of the compiled engine's kernels (:data:`ENGINE_KERNELS`, each call from
Python wrapped in a clock; ~0.3 µs per call of its own): the part of the bookkeeping that is compiled work, which an
engine without any Python per birth would still spend (issue 18's sizing).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import importlib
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

__all__ = ["ENGINE_KERNELS", "add_parser"]

#: The compiled engine's kernels as ``(module, function)``: the functions the steady-state loop's Python wrappers call
#: (``--kernel-times``; none of them is called from compiled code, which a wrapper in its place would break).
ENGINE_KERNELS = (
    ("ss_taichi.evo.speciation_compiled", "_respeciate_kernel"),
    ("ss_taichi.evo.speciation_compiled", "_first_match_kernel"),
    ("ss_taichi.evo.speciation_compiled", "_pick_parents_kernel"),
    ("ss_taichi.evo.speciation_compiled", "_averages"),
    ("ss_taichi.evo.novelty_compiled", "_knn_means_kernel"),
    ("ss_taichi.evo.neat_compiled", "_mate_kernel"),
    ("ss_taichi.evo.neat_compiled", "_mutated_copy_kernel"),
    ("ss_taichi.evo.population_compiled", "_worst_slot"),
    ("ss_taichi.evo.nsga2_compiled", "front_crowding"),
    ("ss_taichi.evo.nsga2_compiled", "front_fitness"),
)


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
    parser.add_argument("--kernel-times", action="store_true",
                        help="also time the compiled engine's kernels (the compiled part of the bookkeeping)")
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
    for flag, on in (("--grown", args.grown is not None), ("--kernel-times", args.kernel_times)):
        if on and args.workers > 1:
            raise InputError(flag, "", "times the in-process driver only; use --workers 1")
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
    births_before = sum(r.births for r in driver.runs) if args.workers == 1 else 0
    kernels: dict[str, list] = {}
    began, cpu = time.perf_counter(), time.process_time()
    try:
        with _timed_kernels(kernels) if args.kernel_times else contextlib.nullcontext():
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
    if args.kernel_times:
        births = sum(r.births for r in driver.runs) - births_before
        result["births"] = births
        result["kernel_seconds"] = {name: seconds for name, (seconds, _) in kernels.items()}
        result["kernel_calls"] = {name: calls for name, (_, calls) in kernels.items()}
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
        if args.kernel_times:
            _print_kernel_times(kernels, result["births"], result["bookkeeping_seconds"])
    return 0


@contextlib.contextmanager
def _timed_kernels(totals: dict[str, list]):
    """Wrap every :data:`ENGINE_KERNELS` function in a clock while the block runs: ``totals[name]`` becomes
    ``[seconds, calls]`` (only calls from Python are seen, which is every call the engine's wrappers make)."""
    originals = []
    for module_name, name in ENGINE_KERNELS:
        module = importlib.import_module(module_name)
        kernel = getattr(module, name)
        entry = totals.setdefault(name, [0.0, 0])

        def timed(*args, _kernel=kernel, _entry=entry):
            began = time.perf_counter()
            try:
                return _kernel(*args)
            finally:
                _entry[0] += time.perf_counter() - began
                _entry[1] += 1

        originals.append((module, name, kernel))
        setattr(module, name, timed)
    try:
        yield totals
    finally:
        for module, name, kernel in originals:
            setattr(module, name, kernel)


def _print_kernel_times(kernels: dict[str, list], births: int, bookkeeping: float) -> None:
    total = sum(seconds for seconds, _ in kernels.values())
    per = max(births, 1)
    print(f"compiled kernels: {total:.2f} s of the {bookkeeping:.1f} s of bookkeeping ({1e6 * total / per:.1f} µs "
          f"per birth, {births:,} births)")
    for name, (seconds, calls) in sorted(kernels.items(), key=lambda item: -item[1][0]):
        if calls:
            print(f"  {name:24s} {seconds:6.2f} s {calls:8,} calls {1e6 * seconds / calls:8.1f} µs/call "
                  f"{1e6 * seconds / per:6.1f} µs/birth")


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
