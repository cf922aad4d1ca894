"""``python -m ss_taichi.run soft``: evolve voxel soft robots with CPPN-NEAT (os, ns, ss, nss, ns-ss).

Thesis defaults (§4.2, §5.2, Table A.5): lattice 10³, population 30, 1000 generations. ``--algo`` takes one
algorithm or a comma-separated list; ``--runs`` runs of each are advanced together and every generation of all of
them is simulated in one kernel launch. The run directory holds ``config.json`` (root seed and every parameter),
``checkpoint.pkl`` (written atomically after every generation and on SIGTERM / Ctrl-C; ``--resume`` continues
exactly where it stopped), and at the end ``results.json``, ``runs.csv`` and ``runs/<i>-<algo>/`` with
``history.csv`` (per-generation best and mean fitness), ``best_robot.json`` (robot format ``ss_taichi.robot/1``),
``best_cppn.json``, ``best_trajectory.csv`` (the champion's centre-of-mass trail on the ground, its behaviour: time,
x, y in body lengths from the start, rotated so that the trail's mean lies on the x axis; thesis Table 4.5's
metrics come from it, ``ss_taichi.softbody.analysis.trajectory_metrics``), ``behaviours.npz`` (every generation's
trajectories) and ``features.json`` (every 10th generation's filled fraction, stiff fraction and fitness: the
feature maps of thesis §4.2.3).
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

from ss_taichi import __version__, machine
from ss_taichi.cli.common import (
    add_arch_flag,
    add_engine_flag,
    add_search_flags,
    parse_overrides,
    print_json,
    progress_bar,
    require_positive,
    seed_value,
    set_items_named,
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
from ss_taichi.physics import softbody_cost

__all__ = ["add_parser"]

CHECKPOINT = "checkpoint.pkl"
#: The flags that define a run (recorded in config.json; ``--resume --out DIR`` alone takes them from there).
RUN_FLAGS = ("resolution", "algorithms", "runs", "model", "population_size", "generations", "n_ns", "k_ss", "n_ss",
             "history", "surprise_model", "lam", "archive_threshold", "overrides")


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("soft", help="evolve voxel soft robots with CPPN-NEAT (os, ns, ss, nss, ns-ss; "
                              "MAP-Elites me, ns-me, ss-me)",
                              description=__doc__.splitlines()[0])
    p.add_argument("--res", dest="resolution", type=int, default=10, help="lattice resolution n (n³ voxels; 10)")
    p.add_argument("--algo", "--algorithm", dest="algorithms", default="ns-ss",
                   help="os, ns, ss, nss, ns-ss, me, ns-me, ss-me or a comma-separated list (default ns-ss)")
    p.add_argument("--runs", type=int, default=1, help="runs per algorithm, advanced together (default 1)")
    p.add_argument("--seed", type=seed_value, default=None, help="root seed (default: fresh entropy, recorded)")
    p.add_argument("--out", type=Path, default=None, help="run directory (default runs/soft-<algos>-res<n>-seed<S>)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run whose checkpoint is in --out, with its recorded flags (--resume --out DIR "
                   "alone; a flag given with it must have the recorded value)")
    p.add_argument("--model", choices=("mass-spring", "fem"), default="mass-spring", help="simulation model")
    p.add_argument("--max-generations", type=int, default=None,
                   help="stop after this many generations in this call, leaving a checkpoint (continue with --resume)")
    g = p.add_argument_group("algorithm parameters (defaults: thesis Table A.5)")
    g.add_argument("--population", dest="population_size", type=int, help="population size (30)")
    g.add_argument("--generations", type=int, help="generations, the initial one included (1000)")
    add_search_flags(g, {"n_ns": "10", "k_ss": "15", "n_ss": "4", "history": "2", "surprise_model": "linear",
                         "lam": "0.6"})
    g.add_argument("--archive-threshold", dest="archive_threshold", type=float,
                   help="initial novelty-archive threshold, Eq. 4.1 units (20)")
    g.add_argument("--set", dest="overrides", action="append", default=[], metavar="NAME=VALUE",
                   help="any other parameter, e.g. --set body_length=bbox or --set mutate_add_node_prob=0.05")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true",
                   help="print only a JSON summary on stdout (per algorithm: runs, mean and 95%% CI of the best "
                   "fitness and of the explored bins); messages go to stderr")
    add_arch_flag(p)
    add_engine_flag(p)
    mark_run_flags(p, RUN_FLAGS)
    p.set_defaults(func=_run)


def _algorithms(text: str) -> list[str]:
    from ss_taichi.softbody.search import MAP_ELITES, SOFT_ALGORITHMS  # noqa: PLC0415  (NumPy, Numba, SciPy import cost)

    known = SOFT_ALGORITHMS + MAP_ELITES
    names = [a.strip() for a in text.split(",") if a.strip()]
    if not names:
        raise InputError("--algo", "", f"expected one or more of {', '.join(known)}")
    for name in names:
        if name not in known:
            raise InputError("--algo", "", f"expected one of {', '.join(known)}, got {name!r}")
    if len(set(names)) != len(names):
        raise InputError("--algo", "", f"an algorithm is listed twice: {text!r}")
    return names


def _params(args: argparse.Namespace, algorithm: str):
    from ss_taichi.evo.params import apply_overrides  # noqa: PLC0415  (SciPy, NumPy import cost)
    from ss_taichi.softbody.search import SoftSearchParams, validate_soft  # noqa: PLC0415  (NumPy, Numba, SciPy import cost)

    params = SoftSearchParams(algorithm=algorithm)
    flags = {k: getattr(args, k) for k in ("resolution", "population_size", "generations", "n_ns", "k_ss", "n_ss",
                                           "history", "lam", "archive_threshold")}
    if algorithm in ("ss", "nss", "ns-ss"):  # --surprise-model: the listed algorithms that have a prediction model
        flags["surprise_model"] = args.surprise_model
    params = apply_overrides(params, flags, validate_soft)
    overrides = parse_overrides(args.overrides)
    if "algorithm" in overrides:
        raise InputError("--set", "algorithm", "use --algo")
    with set_items_named(overrides):
        return apply_overrides(params, overrides, validate_soft)


def _jsonable(obj) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(obj)))


def _run(args: argparse.Namespace) -> int:
    if args.max_generations is not None and args.max_generations < 0:
        raise InputError("--max-generations", "", f"expected a non-negative integer, got {args.max_generations}")
    stored = start_run_flags(args, "soft", CHECKPOINT, _recorded_params)
    require_positive(args, "runs", "resolution")
    refuse_beyond_memory(args.resolution, 1)  # a lattice too large for one robot, before the costly imports
    algos = _algorithms(args.algorithms)
    per_algo = [_params(args, a) for a in algos]
    refuse_beyond_memory(args.resolution, args.runs * sum(p.population_size for p in per_algo))
    params_list = [p for p in per_algo for _ in range(args.runs)]
    config_params = {p.algorithm: _jsonable(p) for p in per_algo}
    config = {"command": "soft", "ss_taichi_version": __version__, "runs": args.runs, "algorithms": algos,
              "model": args.model, "arch": args.arch, "params": config_params,
              "seeding": "run i (algorithm-major order) uses numpy SeedSequence(seed).spawn(n_runs)[i]",
              "flags": recorded_flags(args, per_algo[0]), "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    seed, config = open_run_dir(
        args, CHECKPOINT, lambda s: Path("runs") / f"soft-{'+'.join(algos)}-res{args.resolution}-seed{s}",
        lambda c: (_completed_params(per_algo, c), c.get("runs"), c.get("model")) == (config_params, args.runs,
                                                                                      args.model),
        config, stored)
    info = start_runtime(args)
    from ss_taichi.evo.engine_warm_up import EngineWarmUp  # noqa: PLC0415  (NumPy, Numba, SciPy import cost)
    from ss_taichi.softbody.domain import SoftDomain  # noqa: PLC0415  (NumPy, Numba, SciPy import cost)

    domain = SoftDomain()
    evaluator = domain.evaluator([args.resolution], per_algo[0], {"model": args.model})
    if args.resume:
        search = load_checkpoint(args.out / CHECKPOINT, lambda state: domain.resume_driver(state, evaluator))
    else:
        search = domain.new_driver(params_list, evaluator, root_seed=seed, run_indices=list(range(len(params_list))))
    if not info.is_gpu:
        announce_duration(args, search.runs, info.threads)
    warm_up = EngineWarmUp(search, args.engine)  # the reference engine until the compiled one is ready
    try:
        return _drive(args, domain, search, evaluator, config, warm_up)
    finally:
        warm_up.close()


#: Above this estimate (seconds) the announced run time comes with a warning.
LONG_RUN_SECONDS = 3600.0


def refuse_beyond_memory(resolution: int, robots: int) -> None:
    """Refuse (``--res``) a run whose ``robots`` robots of ``resolution³`` voxels, simulated in one launch, need
    more memory than is available (:func:`ss_taichi.physics.softbody_cost.estimate_bytes`; no check where the
    available memory is unknown)."""
    available = machine.available_memory()
    needed = softbody_cost.estimate_bytes(resolution, robots)
    if available is not None and needed > available:
        raise InputError("--res", "", f"a launch of {robots} robot{'s' if robots > 1 else ''} of {resolution}³ "
                         f"voxels needs about {_gib(needed)} of memory, more than the {_gib(available)} available; "
                         "lower --res, --population or --runs")


def _gib(n_bytes: int) -> str:
    return f"{n_bytes / 2**30:,.1f} GiB"


def announce_duration(args: argparse.Namespace, runs, threads: int | None) -> None:
    """One stderr line with the estimated wall time of the generations left (``runs``: the driver's runs, with
    ``params`` and ``generation``), a warning when above :data:`LONG_RUN_SECONDS`
    (:func:`ss_taichi.physics.softbody_cost.estimate_seconds`, every robot a full lattice: an upper bound)."""
    episodes = sum(max(0, r.params.generations - r.generation) * r.params.population_size for r in runs)
    seconds = softbody_cost.estimate_seconds(episodes, args.resolution, softbody_cost.episode_steps(args.model),
                                             machine.cpu_cores(threads))
    line = (f"estimated run time: at most about {softbody_cost.describe_duration(seconds)} on this machine "
            f"({episodes:,} robot-episodes of up to {args.resolution}³ voxels)")
    if seconds > LONG_RUN_SECONDS:
        line += "; warning: more than an hour (stop early with --max-generations, continue with --resume)"
    print(line, file=sys.stderr)


def _completed_params(per_algo: list, config: dict):
    """A run's recorded ``params`` (one table per algorithm) with the fields added since at their old behaviour
    (:func:`~ss_taichi.evo.params.completed_record`, e.g. ``surprise_model``), to compare with ``per_algo``'s."""
    from ss_taichi.evo.params import completed_record  # noqa: PLC0415  (SciPy, NumPy import cost)

    recorded = config.get("params")
    if not isinstance(recorded, dict):
        return recorded
    by_name = {p.algorithm: p for p in per_algo}
    return {a: completed_record(by_name[a], r) if a in by_name and isinstance(r, dict) else r
            for a, r in recorded.items()}


def _recorded_params(config: dict) -> dict:
    """The recorded parameters of the first algorithm (flags and ``--set`` apply to every algorithm alike)."""
    per_algorithm = config.get("params") or {}
    return next(iter(per_algorithm.values()), {}) if isinstance(per_algorithm, dict) else {}


def _drive(args, domain, search, evaluator, config: dict, warm_up) -> int:
    total = max(r.params.generations for r in search.runs)
    done = min(r.generation for r in search.runs)
    bar = progress_bar(total, done, disable=args.no_progress, desc=f"soft res{args.resolution} {args.algorithms}",
                       unit="gen")

    elapsed = ElapsedTime(config, search.evaluations)
    began, evals0 = time.perf_counter(), search.evaluations  # this process's rate, for the progress bar

    def checkpoint() -> None:
        atomic_write(args.out / CHECKPOINT, domain.driver_state(search))
        elapsed.save(args.out, search.evaluations)

    previous_term = signal.signal(signal.SIGTERM, _terminate)
    steps = 0
    try:
        while not search.done and (args.max_generations is None or steps < args.max_generations):
            search.step(evaluator)
            steps += 1
            warm_up.poll()
            checkpoint()
            rate = (search.evaluations - evals0) / max(time.perf_counter() - began, 1e-9)
            best = max(r.best_fitness for r in search.runs)
            bar.n = min(r.generation for r in search.runs)
            bar.set_postfix_str(f"best {best:.2f} BL, {rate:.1f} eval/s", refresh=False)
            bar.update(0)
    except KeyboardInterrupt:
        bar.close()
        print(f"interrupted: checkpoint of generation {min(r.generation for r in search.runs)} saved; continue "
              f"with python -m ss_taichi.run soft --resume --out {args.out}", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous_term)
    bar.close()
    summary = domain.write_results(args.out, search, evaluator, seconds=elapsed.totals(search.evaluations)[0])
    if not search.done:
        print(f"stopped after {steps} generations: checkpoint and partial results saved; continue with "
              f"python -m ss_taichi.run soft --resume --out {args.out}", file=sys.stderr)
    if args.json:
        print_json(_json_summary(args, search, summary))
        return 0
    for algo, row in summary["by_algorithm"].items():
        ci = row["ci95_best_fitness"]  # NaN for a single run: then no interval is printed
        print(f"{algo}: mean best fitness {row['mean_best_fitness']:.2f}" + (f" ± {ci:.2f}" if math.isfinite(ci) else "")
              + " body "
              f"lengths, explored bins {row['mean_explored_bins']:.1f} of {row['bins']} ({row['runs']} runs)")
    print(f"results in {args.out}/ (results.json, runs.csv, runs/, config.json)")
    return 0


def _json_summary(args, search, summary: dict) -> dict:
    """``--json``: the statistics per algorithm (of the generations done so far when the run is not complete;
    NaN, e.g. the interval of a single run, as null)."""
    keys = ("runs", "generations", "mean_best_fitness", "ci95_best_fitness", "mean_explored_bins",
            "ci95_explored_bins", "bins")
    return {"command": "soft", "out": str(args.out), "complete": bool(search.done), "resolution": args.resolution,
            "algorithms": {algo: {k: row[k] for k in keys} for algo, row in summary["by_algorithm"].items()},
            "evaluations": summary["evaluations"], "seconds": summary["seconds"]}


def _terminate(signum, frame):  # noqa: ARG001
    raise KeyboardInterrupt  # SIGTERM (a scheduler's kill) saves a checkpoint like Ctrl-C
