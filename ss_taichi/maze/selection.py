"""Selecting deceptive generated mazes (thesis §6.1.2) and the success tournament between algorithms (Table 6.3).

Selection: candidate mazes come from :func:`~ss_taichi.maze.generator.generate_mazes` (recursive division, a
subdivision count drawn per maze, 5–12 in the thesis). A candidate is **kept** when

1. objective search finds no solution in ``R`` runs, and
2. "vanilla" NS-LC (n_LC = n_NS = 15, Lehman & Stanley 2011b) finds a solution in at least one of ``R`` runs,

with the thesis' budget of 600 generations of 250 and 300 simulation steps (all parameters). Candidates are taken
in index order, a chunk of ``batch_mazes`` at a time: all runs of one algorithm on all mazes of the chunk are one
:class:`~ss_taichi.evo.lockstep.LockstepRuns` (run ``maze * R + r``), whose offspring are simulated in one kernel
launch per step (the kernel takes a maze index per robot). Objective search stops every run of a maze as soon as
one of them solves it (the maze is rejected anyway); NS-LC runs go to their first solution or the budget, so the
number of NS-LC successes (the S of thesis Fig. 6.1) is exact.

Seeds: maze ``i`` is the generator's maze ``i`` of the root seed; run ``r`` of algorithm ``a`` on maze ``i`` uses
``SeedSequence(root_a, spawn_key=(i * R + r,))`` with ``root_a`` derived from the root seed and the algorithm name,
so results do not depend on the chunk size or on interruptions.

Resuming: ``selection.json`` records every finished maze (its phase results and verdict) after each phase of each
chunk, and ``checkpoint.pkl`` holds the running phase's driver (written every ``checkpoint_every`` seconds and, on
SIGTERM / Ctrl-C, after the step in progress); a restarted selection skips finished mazes and continues the running
phase exactly from its checkpoint.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import signal
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ss_taichi import pickles
from ss_taichi.evo.params import apply_overrides
from ss_taichi.files import atomic_write
from ss_taichi.maze.domain import MazeDomain
from ss_taichi.maze.generator import GeneratorParams, generate_mazes
from ss_taichi.maze.instances import load_maze
from ss_taichi.maze.params import SearchParams, defaults_for

__all__ = ["SelectionParams", "algorithm_seed", "run_on_mazes", "select_mazes", "tournament", "tournament_table"]

STATE = "selection.json"
CHECKPOINT = "checkpoint.pkl"


@dataclass(frozen=True)
class SelectionParams:
    """Parameters of a selection (thesis §6.1.2 defaults).

    Attributes:
        candidates: candidate mazes generated (thesis: "more than 800").
        keep: stop once this many mazes are kept (thesis: 60).
        runs: R, runs per algorithm and maze (thesis: 50).
        generations, population_size, episode_steps: the budget (600 x 250, 300 steps).
        subdivisions: inclusive range of subdivision counts (5–12).
        n_lc, n_ns: vanilla NS-LC neighbourhoods (15, 15).
        batch_mazes: mazes advanced together in one driver (memory: ~1 MB per run).
        cell: generator cell size.
        indices: inclusive range ``(first, last)`` of the candidate indices this selection tests, or None for all.
            A shard: disjoint ranges run on several machines (same seed and parameters) give each maze the verdict
            an unsharded selection gives it, because a maze's runs depend only on the root seed, the algorithm and
            the maze index; ``keep`` then counts the shard's kept mazes.
    """

    candidates: int = 800
    keep: int = 60
    runs: int = 50
    generations: int = 600
    population_size: int = 250
    episode_steps: int = 300
    subdivisions: tuple[int, int] = (5, 12)
    n_lc: int = 15
    n_ns: int = 15
    batch_mazes: int = 4
    cell: float = 25.0
    indices: tuple[int, int] | None = None

    def search_params(self, algorithm: str) -> SearchParams:
        over = {"generations": self.generations, "population_size": self.population_size,
                "episode_steps": self.episode_steps, "stop_at_solution": True, "record_positions": False}
        if algorithm == "ns-lc":
            over.update(n_lc=self.n_lc, n_ns=self.n_ns)
        return apply_overrides(defaults_for("generated", algorithm), over)


def algorithm_seed(root: int, algorithm: str) -> int:
    """The root seed of ``algorithm``'s runs in a selection or tournament with root seed ``root``."""
    tag = int.from_bytes(hashlib.sha256(algorithm.encode()).digest()[:4], "little")
    return int(np.random.SeedSequence([int(root), tag]).generate_state(1, np.uint64)[0] >> 1)


def run_on_mazes(params: SearchParams, mazes: Sequence, maze_ids: Sequence[int], runs: int, root_seed: int, *,
                 stop_maze_on_success: bool = False, checkpoint: Path | None = None, checkpoint_every: float = 60.0,
                 tag: str = "", sensor_layout: str = "lehman2011", driver_factory: Callable | None = None,
                 evaluator=None, on_step: Callable[[dict], None] | None = None) -> dict[int, dict]:
    """Run ``runs`` runs of ``params.algorithm`` on each maze, all in one lock-stepped driver.

    Args:
        mazes: the mazes; ``maze_ids[j]`` is maze ``j``'s global index (seeds: run ``maze_ids[j] * runs + r``).
        stop_maze_on_success: stop all runs of a maze at its first solution (objective-search screening).
        checkpoint: file for the driver's state (resumed from when it holds the same ``tag``).
        evaluator: override the kernel evaluator (tests); it must accept ``maze_of_run``-style run indices.
        on_step: called with the driver's ``progress()`` counters (evaluations, left, solved, active, runs) once
            before the first step, after every step and once at the end (a progress bar).
    Returns:
        ``{maze_id: {"successes", "runs_finished", "evaluations", "mean_evaluations_to_solve"}}``.
    """
    domain = MazeDomain()
    ids = [int(i) for i in maze_ids]
    indices = [m * runs + r for m in ids for r in range(runs)]
    if evaluator is None:
        maze_of_run = np.zeros(max(indices) + 1, np.int32)
        for j, m in enumerate(ids):
            maze_of_run[m * runs: (m + 1) * runs] = j
        evaluator = domain.evaluator(list(mazes), params, {"sensor_layout": sensor_layout}, instance_of_run=maze_of_run)
    driver = None
    if checkpoint is not None and checkpoint.exists():
        state = pickles.loads(checkpoint.read_bytes())
        if state.get("tag") == tag:
            driver = domain.resume_driver(state["driver"], evaluator)
    if driver is None:
        driver = (driver_factory(params, evaluator, root_seed=root_seed, run_indices=indices) if driver_factory
                  else domain.new_driver(params, evaluator, root_seed=root_seed, run_indices=indices))
    maze_of = {m * runs + r: m for m in ids for r in range(runs)}

    def save() -> None:
        if checkpoint is not None:
            atomic_write(checkpoint, pickles.dumps({"tag": tag, "driver": driver.state_dict()}))

    def screen() -> None:
        if not stop_maze_on_success:
            return
        solved = {maze_of[r.run_index] for r in driver.runs if r.solved_at is not None}
        for r in driver.runs:
            if maze_of[r.run_index] in solved:
                r.stopped = True

    # SIGTERM / Ctrl-C only raise a flag: the checkpoint is written between two steps, never from a half-done
    # step, so a resumed phase continues exactly where the interrupted one stopped.
    stop = []
    handlers = {}
    for sig in (signal.SIGTERM, signal.SIGINT):
        try:
            handlers[sig] = signal.signal(sig, lambda signum, frame: stop.append(signum))
        except ValueError:  # not the main thread: signals stay as they are
            pass
    def report() -> None:
        if on_step is not None:
            on_step(driver.progress())

    last = time.monotonic()
    try:
        screen()
        report()
        while driver.step():
            screen()
            report()
            if stop:
                save()
                raise KeyboardInterrupt
            if time.monotonic() - last >= checkpoint_every:
                save()
                last = time.monotonic()
    finally:
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
    report()  # the last step (the one that found nothing more to do) may still have evaluated
    out: dict[int, dict] = {}
    for m in ids:
        mine = [r for r in driver.runs if maze_of[r.run_index] == m]
        solved = [r.solved_at for r in mine if r.solved_at is not None]
        out[m] = {"successes": len(solved), "runs": runs, "evaluations": int(sum(r.evaluations for r in mine)),
                  "mean_evaluations_to_solve": float(np.mean(solved)) if solved else None}
    return out


def _phase_callback(on_step: Callable[[str, dict], None] | None, phase: str) -> Callable[[dict], None] | None:
    """``on_step`` with the phase's name bound (None stays None)."""
    return None if on_step is None else (lambda counters: on_step(phase, counters))


def _load_state(out: Path, config: dict) -> dict:
    path = out / STATE
    if path.exists():
        state = json.loads(path.read_text())
        if state["config"] != config:
            raise ValueError(f"{path} was written with other parameters; use another --out or the same flags")
        return state
    return {"config": config, "mazes": {}, "seconds": 0.0}


def _save_state(out: Path, state: dict) -> None:
    atomic_write(out / STATE, (json.dumps(state, indent=1) + "\n").encode())


def select_mazes(sel: SelectionParams, seed: int, out: Path, *, sensor_layout: str = "lehman2011",
                 checkpoint_every: float = 60.0, log: Callable[[str], None] = print,
                 max_chunks: int | None = None, evaluator_factory: Callable | None = None,
                 on_step: Callable[[str, dict], None] | None = None) -> dict:
    """Run (or continue) a selection into ``out``; returns the state (``selection.json``'s content).

    Writes each kept maze as ``out/<name>.txt`` and the table ``out/selected.csv`` (name, subdivisions, A* length,
    NS-LC successes; thesis Table 6.1 columns) and ``out/summary.md`` (Table 6.1 layout) when finished.
    ``max_chunks`` stops after that many chunks (for benchmarks and tests); ``evaluator_factory(algorithm, mazes,
    maze_ids, runs, steps)`` overrides the kernel evaluator (tests); ``on_step(phase, counters)`` follows every
    step of every phase (see :func:`run_on_mazes`; ``phase`` names the algorithm and the chunk's mazes).
    """

    out.mkdir(parents=True, exist_ok=True)
    config = {"seed": int(seed), **{k: list(v) if isinstance(v, tuple) else v
                                    for k, v in dataclasses.asdict(sel).items()}, "sensor_layout": sensor_layout}
    if sel.indices is None:
        del config["indices"]  # unsharded: the same state file as before shards existed
        tested = range(sel.candidates)
    else:
        first, last = sel.indices
        if not 0 <= first <= last < sel.candidates:
            raise ValueError(f"indices {first}-{last} outside the candidates 0-{sel.candidates - 1}")
        tested = range(first, last + 1)
    state = _load_state(out, config)
    _save_state(out, state)
    mazes = generate_mazes(sel.candidates, sel.subdivisions, seed, GeneratorParams(cell=sel.cell))
    started = time.perf_counter()
    chunks = 0
    runs = sel.runs

    def kept() -> int:
        return sum(1 for v in state["mazes"].values() if v.get("verdict") == "kept")

    def evaluator_for(algorithm, chunk_mazes, ids, steps):
        if evaluator_factory is None:
            return None
        return evaluator_factory(algorithm, chunk_mazes, ids, runs, steps)

    while kept() < sel.keep:
        todo = [i for i in tested if str(i) not in state["mazes"]
                or "verdict" not in state["mazes"][str(i)]]
        if not todo:
            break
        if max_chunks is not None and chunks >= max_chunks:
            break
        chunk = todo[: sel.batch_mazes]
        t0 = time.perf_counter()
        for i in chunk:
            meta = mazes[i].meta
            state["mazes"].setdefault(str(i), {"name": mazes[i].name, "subdivisions": meta["subdivisions"],
                                               "astar_length": meta["astar_length"]})
        # phase 1: objective search must never solve
        need_os = [i for i in chunk if "os_successes" not in state["mazes"][str(i)]]
        if need_os:
            p, phase = sel.search_params("os"), f"os:{need_os}"
            res = run_on_mazes(p, [mazes[i] for i in need_os], need_os, runs, algorithm_seed(seed, "os"),
                               stop_maze_on_success=True, checkpoint=out / CHECKPOINT,
                               checkpoint_every=checkpoint_every, tag=phase, sensor_layout=sensor_layout,
                               evaluator=evaluator_for("os", [mazes[i] for i in need_os], need_os, p.episode_steps),
                               on_step=_phase_callback(on_step, phase))
            for i, r in res.items():
                rec = state["mazes"][str(i)]
                rec["os_successes"] = r["successes"]
                rec["os_evaluations"] = r["evaluations"]
                if r["successes"] > 0:
                    rec["verdict"] = "rejected: objective search solved it"
            _save_state(out, state)
        # phase 2: vanilla NS-LC must solve at least once
        need_lc = [i for i in chunk if "verdict" not in state["mazes"][str(i)]]
        if need_lc:
            p, phase = sel.search_params("ns-lc"), f"ns-lc:{need_lc}"
            res = run_on_mazes(p, [mazes[i] for i in need_lc], need_lc, runs, algorithm_seed(seed, "ns-lc"),
                               checkpoint=out / CHECKPOINT, checkpoint_every=checkpoint_every,
                               tag=phase, sensor_layout=sensor_layout,
                               evaluator=evaluator_for("ns-lc", [mazes[i] for i in need_lc], need_lc, p.episode_steps),
                               on_step=_phase_callback(on_step, phase))
            for i, r in res.items():
                rec = state["mazes"][str(i)]
                rec["nslc_successes"] = r["successes"]
                rec["nslc_evaluations"] = r["evaluations"]
                rec["nslc_mean_evaluations_to_solve"] = r["mean_evaluations_to_solve"]
                rec["verdict"] = "kept" if r["successes"] > 0 else "rejected: NS-LC never solved it"
                if r["successes"] > 0:
                    m = mazes[i]
                    m.save(out / f"{m.name}.txt", comment=(
                        f"ss_taichi selected maze {m.name}: recursive division, seed {seed}, index {i}, "
                        f"{m.meta['subdivisions']} subdivisions, A* length {m.meta['astar_length']:g}, "
                        f"NS-LC {r['successes']}/{runs}"))
        state["seconds"] = float(state.get("seconds", 0.0)) + (time.perf_counter() - t0)
        _save_state(out, state)
        if (out / CHECKPOINT).exists():
            (out / CHECKPOINT).unlink()
        chunks += 1
        done = sum(1 for v in state["mazes"].values() if "verdict" in v)
        log(f"mazes {chunk}: " + ", ".join(f"{state['mazes'][str(i)]['name']} {state['mazes'][str(i)]['verdict']}"
                                          for i in chunk)
            + f" | {done} tested, {kept()} kept, {state['seconds']:.0f} s")
    write_selection_tables(out, state)
    state["finished_in_call_s"] = time.perf_counter() - started
    return state


def write_selection_tables(out: Path, state: dict) -> None:
    """``selected.csv`` (one row per kept maze) and ``summary.md`` (Table 6.1 layout plus the tested count)."""
    rows = [v for _, v in sorted(state["mazes"].items(), key=lambda kv: int(kv[0])) if v.get("verdict") == "kept"]
    lines = ["name,file,subdivisions,astar_length,nslc_successes,runs"]
    runs = state["config"]["runs"]
    for v in rows:
        lines.append(f"{v['name']},{v['name']}.txt,{v['subdivisions']},{v['astar_length']:.1f},"
                     f"{v['nslc_successes']},{runs}")
    (out / "selected.csv").write_text("\n".join(lines) + "\n")
    tested = [v for v in state["mazes"].values() if "verdict" in v]
    by = {}
    for v in rows:
        by.setdefault(v["subdivisions"], []).append(v["astar_length"])
    keys = sorted(by)
    md = [f"Tested {len(tested)} candidate mazes, kept {len(rows)} "
          f"(objective search 0/{runs}, NS-LC >= 1/{runs}); {state.get('seconds', 0):.0f} s of selection.", ""]
    if keys:
        md += ["| Subdivisions | " + " | ".join(str(k) for k in keys) + " |",
               "| --- |" + " --- |" * len(keys),
               "| # Mazes | " + " | ".join(str(len(by[k])) for k in keys) + " |",
               "| A* length | " + " | ".join(f"{np.mean(by[k]):.0f}" for k in keys) + " |"]
    (out / "summary.md").write_text("\n".join(md) + "\n")


def tournament(algorithms: Sequence[str], maze_files: Sequence[Path], runs: int, seed: int, out: Path, *,
               overrides: dict | None = None, sensor_layout: str = "lehman2011", checkpoint_every: float = 60.0,
               log: Callable[[str], None] = print, evaluator_factory: Callable | None = None,
               on_step: Callable[[str, dict], None] | None = None) -> dict:
    """Run every algorithm ``runs`` times on every maze (one driver per algorithm, all mazes together) and write
    ``out/successes.csv`` and ``out/tournament.md`` (thesis Table 6.3) for ``algorithms``.

    Each algorithm keeps its own files: its results in ``out/results/ALGO.json`` once it has finished and its
    running driver in ``out/checkpoint-ALGO.pkl``, so a killed call resumes without repeating finished algorithms,
    and several processes (or machines sharing the folder) may run disjoint ``algorithms`` into the same ``out``;
    a last call naming them all finds every result and writes the full table. Run seeds depend on the root seed,
    the algorithm's name and the maze index only, never on which call ran it. ``out/tournament.json`` holds the
    parameters every call must share (mazes, runs, seed, overrides, sensor layout); each ``results/ALGO.json``
    also records the seconds its run took. ``on_step(algorithm, counters)`` follows every step (see
    :func:`run_on_mazes`).
    Returns ``{"config": ..., "results": {algorithm: {maze name: result}}, "seconds": {...}}``.
    """

    out.mkdir(parents=True, exist_ok=True)
    (out / "results").mkdir(exist_ok=True)
    mazes = [load_maze(f) for f in maze_files]
    config = {"mazes": [m.name for m in mazes], "runs": runs, "seed": seed, "overrides": overrides or {},
              "sensor_layout": sensor_layout}
    path = out / "tournament.json"
    if path.exists():
        if json.loads(path.read_text())["config"] != config:
            raise ValueError(f"{path} was written with other parameters; use another --out or the same flags")
    else:
        atomic_write(path, (json.dumps({"config": config}, indent=1) + "\n").encode())
    ids = list(range(len(mazes)))
    results, seconds = {}, {}
    for algo in algorithms:
        result_file = out / "results" / f"{algo}.json"
        if result_file.exists():
            done = json.loads(result_file.read_text())
            results[algo], seconds[algo] = done["results"], done["seconds"]
            continue
        p = apply_overrides(defaults_for("generated", algo), {"stop_at_solution": True, "record_positions": False,
                                                              **(overrides or {})})
        t0 = time.perf_counter()
        ev = None if evaluator_factory is None else evaluator_factory(algo, mazes, ids, runs, p.episode_steps)
        checkpoint = out / f"checkpoint-{algo}.pkl"
        res = run_on_mazes(p, mazes, ids, runs, algorithm_seed(seed, algo), checkpoint=checkpoint,
                           checkpoint_every=checkpoint_every, tag=f"tournament:{algo}", sensor_layout=sensor_layout,
                           evaluator=ev, on_step=_phase_callback(on_step, algo))
        results[algo] = {mazes[i].name: r for i, r in res.items()}
        seconds[algo] = time.perf_counter() - t0
        atomic_write(result_file, (json.dumps({"results": results[algo], "seconds": seconds[algo]}, indent=1)
                                   + "\n").encode())
        if checkpoint.exists():
            checkpoint.unlink()
        log(f"{algo}: " + ", ".join(f"{mazes[i].name} {r['successes']}/{runs}" for i, r in res.items()))
    names = [m.name for m in mazes]
    with open(out / "successes.csv", "w") as handle:
        handle.write("maze," + ",".join(algorithms) + "\n")
        for n in names:
            handle.write(n + "," + ",".join(str(results[a][n]["successes"]) for a in algorithms) + "\n")
    (out / "tournament.md").write_text(tournament_table(
        {a: [results[a][n]["successes"] for n in names] for a in algorithms}) + "\n")
    return {"config": config, "results": results, "seconds": seconds}


def tournament_table(successes: dict[str, Sequence[int]]) -> str:
    """Thesis Table 6.3: percentage of mazes where the row algorithm has strictly more successes than the column
    one; last column = row average, last row = column average (diagonal excluded)."""
    algos = list(successes)
    s = {a: np.asarray(v) for a, v in successes.items()}
    n = len(next(iter(s.values())))
    pct = {(a, b): 100.0 * float(np.mean(s[a] > s[b])) if n else float("nan") for a in algos for b in algos if a != b}
    head = "| | " + " | ".join(a.upper() for a in algos) + " | Average |"
    lines = [head, "| --- |" + " --- |" * (len(algos) + 1)]
    for a in algos:
        cells = [("—" if a == b else f"{pct[(a, b)]:.1f}%") for b in algos]
        avg = np.mean([pct[(a, b)] for b in algos if b != a])
        lines.append(f"| {a.upper()} | " + " | ".join(cells) + f" | {avg:.1f}% |")
    col = [np.mean([pct[(a, b)] for a in algos if a != b]) for b in algos]
    lines.append("| Average | " + " | ".join(f"{c:.1f}%" for c in col) + " | — |")
    return "\n".join(lines)
