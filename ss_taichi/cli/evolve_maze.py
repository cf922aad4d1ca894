"""``python -m ss_taichi.run maze``: evolve maze controllers with one of the divergent-search algorithms.

Many runs (seeds) advance in lockstep; each round simulates the offspring of every active run in
one kernel launch. The run directory holds ``config.json`` (root seed, every parameter, package
version), a checkpoint written atomically every ``--checkpoint-every`` seconds (``--resume``
continues a killed run from it), and, at the end, ``results.json``, ``runs.csv``, the champions as
network files, per-generation statistics and every evaluation's final position.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import signal
import sys
import time
from pathlib import Path

from ss_taichi import __version__
from ss_taichi.cli.common import (
    BEHAVIOUR_METRIC_CHOICES,
    LC_SPACE_CHOICES,
    MAZE_ALGORITHM_CHOICES,
    SURPRISE_DEVIATION_CHOICES,
    add_arch_flag,
    add_engine_flag,
    add_search_flags,
    parse_overrides,
    print_json,
    progress_bar,
    require_positive,
    seed_value,
    set_items_named,
    show_driver_progress,
    start_runtime,
)
from ss_taichi.cli.run_dir import (
    ElapsedTime,
    load_checkpoint,
    mark_run_flags,
    open_run_dir,
    recorded_flags,
    start_run_flags,
)
from ss_taichi.errors import InputError
from ss_taichi.files import atomic_write
from ss_taichi.machine import available_memory

__all__ = ["add_parser"]

CHECKPOINT = "checkpoint.pkl"
#: The flags that define a run (recorded in config.json; ``--resume --out DIR`` alone takes them from there).
RUN_FLAGS = ("maze", "algorithm", "runs", "chapter", "population_size", "generations", "episode_steps", "n_ns",
             "k_ss", "n_ss", "history", "surprise_model", "surprise_deviation", "lam", "n_lc", "lc_space", "moea", "metric", "archive_threshold", "offspring_per_step",
             "overrides", "sensor_layout", "round_weights", "no_positions")


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("maze", help="evolve maze controllers (os, rs, ns, ss, ss-r, ss-np, nss and the "
                              "multi-objective ns-ss, ns-lc, ss-lc, nss-lc, ns-ss-lc, ssa-lc; MAP-Elites me, ns-me, ss-me)",
                              description=__doc__.splitlines()[0])
    p.add_argument("--maze", default="medium", help="authored maze name or maze file (default medium)")
    p.add_argument("--algo", "--algorithm", dest="algorithm", default="ss", choices=MAZE_ALGORITHM_CHOICES,
                   help="search algorithm (default ss)")
    p.add_argument("--runs", type=int, default=10, help="independent runs advanced together (default 10)")
    p.add_argument("--seed", type=seed_value, default=None, help="root seed (default: fresh entropy, recorded)")
    p.add_argument("--out", type=Path, default=None, help="run directory (default runs/<maze>-<algo>-seed<S>)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run whose checkpoint is in --out, with its recorded flags (--resume --out DIR "
                   "alone; a flag given with it must have the recorded value)")
    p.add_argument("--workers", type=int, default=1,
                   help="processes for the NEAT bookkeeping (default 1 = in-process; results are identical)")
    p.add_argument("--checkpoint-every", type=float, default=60.0, help="seconds between checkpoints (default 60)")
    p.add_argument("--max-rounds", type=int, default=None,
                   help="stop after this many lockstep rounds, leaving a checkpoint (continue with --resume)")
    p.add_argument("--chapter", type=int, choices=(4, 5, 6), default=None,
                   help="parameter table: 4 = Table A.2, 5 = Table A.3, 6 = Tables A.4/6.2 (default 6 for the "
                   "multi-objective algorithms, 5 for nss, else 4)")
    g = p.add_argument_group("algorithm parameters (defaults: thesis Tables A.1-A.3 for the maze)")
    g.add_argument("--population", dest="population_size", type=int, help="population size (250)")
    g.add_argument("--generations", type=int, help="budget in generations of --population births")
    g.add_argument("--steps", dest="episode_steps", type=int, help="simulation steps per evaluation")
    add_search_flags(g)
    g.add_argument("--surprise-deviation", dest="surprise_deviation", choices=SURPRISE_DEVIATION_CHOICES,
                   help="surprise: deviation from the prediction (distance = thesis Eq. 3.2; heatmap = 1 - H_t on a "
                   "predicted heatmap of --set heatmap_cell=5 unit cells, thesis Fig. 7.1)")
    g.add_argument("--n-lc", dest="n_lc", type=int, help="local competition: nearest neighbours n_LC")
    g.add_argument("--lc-space", dest="lc_space", choices=LC_SPACE_CHOICES,
                   help="local competition neighbourhood: around the behaviour (thesis) or around the nearest "
                   "surprise prediction (ss-lc, nss-lc, ns-ss-lc)")
    g.add_argument("--moea", choices=("nsga2", "nsga3"),
                   help="multi-objective replacement: steady-state NSGA-II (default) or NSGA-III survival")
    g.add_argument("--metric", choices=BEHAVIOUR_METRIC_CHOICES, help="behaviour distance (euclidean = thesis, mean_abs = original code)")
    g.add_argument("--archive-threshold", dest="archive_threshold", type=float, help="initial archive threshold")
    g.add_argument("--offspring-per-step", dest="offspring_per_step", type=int,
                   help="offspring per run per kernel launch (1 = exact steady state)")
    g.add_argument("--set", dest="overrides", action="append", default=[], metavar="NAME=VALUE",
                   help="any other parameter, e.g. --set mutate_add_node_prob=0.01 (repeatable)")
    s = p.add_argument_group("simulation")
    s.add_argument("--sensor-layout", choices=("lehman2011", "fixed"), default="lehman2011")
    s.add_argument("--round-weights", action="store_true", help="round weights to 1/1000 like the original")
    s.add_argument("--no-positions", action="store_true", help="do not record every evaluation's final position")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true",
                   help="print only a JSON summary on stdout (per algorithm: runs, solved, mean and 95%% CI of the "
                   "evaluations to solve, and with unsolved runs counted at the budget); messages go to stderr")
    add_arch_flag(p)
    add_engine_flag(p)
    mark_run_flags(p, RUN_FLAGS)
    p.set_defaults(func=_run)


def _params(args: argparse.Namespace, maze, recorded: dict | None = None):
    """The run's parameters from the flags; ``recorded``: the parameters in the ``config.json`` of the run that
    ``--resume`` continues (fields it lacks take their value from before they existed, as its checkpoint does)."""
    from ss_taichi.evo.params import apply_overrides, as_recorded_before  # noqa: PLC0415  (SciPy, NumPy import cost)
    from ss_taichi.maze.domain import MazeDomain  # noqa: PLC0415  (NumPy, Numba, SciPy import cost)

    params = MazeDomain().default_params(maze, args.algorithm, chapter=args.chapter)
    if recorded is not None:
        params = as_recorded_before(params, recorded)
    params = apply_overrides(params, args)
    overrides = parse_overrides(args.overrides)
    with set_items_named(overrides):
        params = apply_overrides(params, overrides)
    if args.no_positions:
        params = dataclasses.replace(params, record_positions=False)
    return params


def _run(args: argparse.Namespace) -> int:
    from ss_taichi.evo.engine_warm_up import EngineWarmUp  # noqa: PLC0415  (NumPy, Numba, SciPy import cost)
    from ss_taichi.maze.domain import MazeDomain  # noqa: PLC0415  (NumPy, Numba, SciPy import cost)
    from ss_taichi.maze.instances import resolve_maze  # noqa: PLC0415  (NumPy import cost)

    if args.max_rounds is not None and args.max_rounds < 0:
        raise InputError("--max-rounds", "", f"expected a non-negative integer, got {args.max_rounds}")
    stored = start_run_flags(args, "maze", CHECKPOINT, lambda c: c.get("params") or {})
    require_positive(args, "runs", "workers", "checkpoint_every")
    from ss_taichi.evo.algorithms import MAP_ELITES  # noqa: PLC0415  (NumPy, SciPy import cost)

    if args.algorithm in MAP_ELITES and args.workers > 1:  # its driver has no process-parallel form
        raise InputError("--workers", "", f"MAP-Elites (--algo {args.algorithm}) runs in one process; expected 1, "
                         f"got {args.workers}")
    maze = resolve_maze(args.maze)
    params = _params(args, maze, None if stored is None else stored.get("params") or {})
    _refuse_beyond_memory(args.runs, params)
    config = {"command": "maze", "ss_taichi_version": __version__, "runs": args.runs,
              "maze": maze.name, "maze_source": str(maze.source), "sensor_layout": args.sensor_layout,
              "round_weights": args.round_weights, "arch": args.arch, "params": _jsonable(params),
              "flags": recorded_flags(args, params), "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    seed, config = open_run_dir(
        args, CHECKPOINT, lambda s: Path("runs") / f"{maze.name}-{args.algorithm}-seed{s}",
        lambda c: (_recorded_params(params, c), c.get("runs"), c.get("maze")) == (_jsonable(params), args.runs,
                                                                                 maze.name),
        config, stored)
    start_runtime(args)
    evaluator = MazeDomain().evaluator([maze], params, {"sensor_layout": args.sensor_layout,
                                                        "round_weights": args.round_weights})
    driver = _make_driver(args, params, evaluator, seed)
    warm_up = EngineWarmUp(driver, args.engine)  # the reference engine until the compiled one is ready
    try:
        return _drive(args, params, driver, maze, config, warm_up)
    finally:
        warm_up.close()
        if hasattr(driver, "close"):
            driver.close()


def _refuse_beyond_memory(runs: int, params) -> None:
    """Refuse (``--population``) runs whose search state alone (:func:`ss_taichi.evo.population.state_bytes`) needs
    more memory than is available (no check where that is unknown)."""
    from ss_taichi.evo.population import state_bytes  # noqa: PLC0415  (NumPy, SciPy import cost)

    needed, available = runs * state_bytes(params.population_size, params.offspring_per_step), available_memory()
    if available is not None and needed > available:
        raise InputError("--population", "", f"{runs} run{'s' if runs > 1 else ''} of population "
                         f"{params.population_size} need at least {needed / 2**30:,.1f} GiB of memory, more than the "
                         f"{available / 2**30:,.1f} GiB available; lower --population or --runs")


def _make_driver(args, params, evaluator, seed: int):
    """The maze domain's driver: in-process, or process-parallel with ``--workers`` > 1 (identical results).

    A checkpoint resumes with the driver that wrote it (its format says which)."""
    from ss_taichi.maze.domain import MazeDomain  # noqa: PLC0415  (NumPy, Numba, SciPy import cost)

    domain = MazeDomain()
    if args.resume:
        return load_checkpoint(args.out / CHECKPOINT, lambda state: domain.resume_driver(state, evaluator))
    return domain.new_driver(params, evaluator, root_seed=seed, run_indices=list(range(args.runs)),
                             workers=args.workers)


def _drive(args, params, driver, maze, config: dict, warm_up) -> int:
    from ss_taichi.maze.domain import MazeDomain  # noqa: PLC0415  (NumPy, Numba, SciPy import cost)

    bar = progress_bar(args.runs * params.max_evaluations, driver.evaluations, disable=args.no_progress,
                       desc=f"{args.algorithm} {maze.name}")
    last_checkpoint = time.monotonic()
    elapsed = ElapsedTime(config, driver.evaluations)

    def checkpoint() -> None:
        atomic_write(args.out / CHECKPOINT, MazeDomain().driver_state(driver))
        elapsed.save(args.out, driver.evaluations)

    previous_term = signal.signal(signal.SIGTERM, _terminate)
    rounds = 0
    try:
        while (args.max_rounds is None or rounds < args.max_rounds) and driver.step():
            rounds += 1
            warm_up.poll()
            show_driver_progress(bar, driver.progress())
            if time.monotonic() - last_checkpoint >= args.checkpoint_every:
                checkpoint()
                last_checkpoint = time.monotonic()
    except KeyboardInterrupt:
        checkpoint()
        bar.close()
        print(f"interrupted: checkpoint saved; continue with python -m ss_taichi.run maze --resume --out {args.out}",
              file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous_term)
    if driver.any_active or not driver.initialised:
        checkpoint()
        bar.close()
        print(f"stopped after {rounds} rounds: checkpoint saved; continue with python -m ss_taichi.run maze --resume "
              f"--out {args.out}", file=sys.stderr)
        if args.json:
            print_json({"command": "maze", "out": str(args.out), "complete": False, "evaluations": driver.evaluations})
        return 0
    show_driver_progress(bar, driver.progress())
    bar.close()
    checkpoint()
    seconds, timed_evaluations = elapsed.totals(driver.evaluations)
    summary = MazeDomain().write_results(args.out, driver, None, seconds=seconds,
                                         timed_evaluations=timed_evaluations)
    if args.json:
        print_json(_json_summary(args, maze, summary))
        return 0
    mean, ci = summary["mean_evaluations_to_solve"], summary["ci95_evaluations_to_solve"]
    efficiency = "no run solved the maze" if not math.isfinite(mean) else (
        f"mean evaluations to solve {mean:,.0f}" + (f" ± {ci:,.0f} (95% CI)" if math.isfinite(ci) else ""))
    print(f"{args.algorithm} on {maze.name}: {summary['successes']}/{summary['runs']} runs solved; {efficiency}; "
          f"{summary['evaluations_per_second']:,.0f} evaluations/s")
    print(f"results in {args.out}/ (results.json, runs.csv, runs/, positions.npz, config.json)")
    return 0


def _json_summary(args, maze, summary: dict) -> dict:
    """``--json``: the finished run's statistics per algorithm (thesis §4.1.3; NaN, e.g. no run solved, as null)."""
    row = {"runs": summary["runs"], "solved": summary["successes"],
           "mean_evaluations_to_solve": summary["mean_evaluations_to_solve"],
           "ci95_evaluations_to_solve": summary["ci95_evaluations_to_solve"],
           "mean_evaluations_unsolved_at_budget": summary["mean_evaluations_unsolved_at_budget"],
           "ci95_evaluations_unsolved_at_budget": summary["ci95_evaluations_unsolved_at_budget"],
           "max_evaluations": summary["max_evaluations"]}
    return {"command": "maze", "out": str(args.out), "complete": True, "maze": maze.name,
            "algorithms": {args.algorithm: row}, "evaluations": summary["evaluations"],
            "seconds": summary["seconds"], "evaluations_per_second": summary["evaluations_per_second"]}


def _terminate(signum, frame):  # noqa: ARG001
    raise KeyboardInterrupt  # SIGTERM (a scheduler's kill) saves a checkpoint like Ctrl-C


def _jsonable(params) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(params)))


def _recorded_params(params, config: dict) -> dict | None:
    """The parameters of a run's ``config.json``, with the fields added since at their old behaviour
    (:func:`~ss_taichi.evo.params.completed_record`), to compare with ``params``; None if none were recorded."""
    from ss_taichi.evo.params import completed_record  # noqa: PLC0415  (SciPy, NumPy import cost)

    recorded = config.get("params")
    return completed_record(params, recorded) if isinstance(recorded, dict) else None

