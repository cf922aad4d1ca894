"""``python -m ss_taichi.bench search``: the whole search loop (NEAT bookkeeping, scoring, simulation).

Runs ``--runs`` independent runs of one algorithm in lockstep on the kernel for ``--generations``
generations and reports evaluations per second, split into simulation and everything else, and the memory the
search state took (the growth of the process's peak resident memory while the driver was built and run).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import time

from ss_taichi.cli.common import add_arch_flag, add_engine_flag, print_json, require_positive, seed_value, start_runtime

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
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    add_arch_flag(parser)
    add_engine_flag(parser)
    parser.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from ss_taichi.evo.engine_warm_up import compile_engine  # noqa: PLC0415  (NumPy, Numba, SciPy import cost)
    from ss_taichi.evo.lockstep import WeightHashEvaluator  # noqa: PLC0415  (NumPy, Numba, SciPy import cost)
    from ss_taichi.evo.params import apply_overrides  # noqa: PLC0415  (SciPy, NumPy import cost)
    from ss_taichi.maze.domain import MazeDomain  # noqa: PLC0415  (NumPy, Numba, SciPy import cost)

    require_positive(args, "runs", "generations", "workers")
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
    peak_before = _peak_rss_bytes()
    driver = domain.new_driver(params, evaluator, root_seed=args.seed, run_indices=list(range(args.runs)),
                               workers=args.workers)
    driver.use_engine(args.engine)
    began, cpu = time.perf_counter(), time.process_time()
    try:
        driver.run()
        evaluations = driver.evaluations
    finally:
        if args.workers > 1:
            driver.close()
    wall, cpu = time.perf_counter() - began, time.process_time() - cpu
    state_growth = max(0, _peak_rss_bytes() - peak_before) if args.workers == 1 else None
    result = {
        "benchmark": "search", "maze": maze.name, "algorithm": args.algorithm, "arch": info.arch,
        "runs": args.runs, "generations": args.generations, "offspring_per_step": args.offspring_per_step,
        "workers": args.workers, "evaluations": evaluations, "seconds": wall, "rounds": driver.rounds,
        "evaluations_per_second": evaluations / wall,
        "simulation_seconds": driver.eval_seconds,
        "search_state_bytes": state_growth,
        "bookkeeping_seconds": wall - driver.eval_seconds,
        "parent_process_cpu_seconds": cpu, "cpu_count": os.cpu_count(),
    }
    if args.json:
        print_json(result)
    else:
        print(f"{args.algorithm} on {maze.name}, {args.runs} runs x {args.generations} generations: "
              f"{result['evaluations_per_second']:,.0f} evaluations/s ({evaluations:,} in {wall:.1f} s, "
              f"{args.workers} bookkeeping process(es); "
              f"simulation {driver.eval_seconds:.1f} s, NEAT bookkeeping and scoring "
              f"{result['bookkeeping_seconds']:.1f} s)"
              + (f"; search state {state_growth / 2**20:,.0f} MiB" if state_growth is not None else ""))
    return 0


def _peak_rss_bytes() -> int:
    """This process's peak resident memory so far (``ru_maxrss``, KiB on Linux): the search state is the growth of
    the peak while the driver is built and run (in-process driver only; worker processes hold it otherwise)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
