"""Running the cells of an experiment: batches of runs, the local and the Ray backend, the progress bar.

A *batch* is a set of pending runs of ONE cell (same algorithm, instance and parameters), advanced together by
the domain's driver: maze cells by :class:`~ss_taichi.evo.lockstep.LockstepRuns` (each lockstep round simulates
the offspring of every run of the batch in one kernel launch, exactly as ``run maze`` does), soft-robot cells by
:class:`~ss_taichi.softbody.search.SoftSearch` (each generation of every run of the batch is one simulator launch,
exactly as ``run soft`` does). Each run is stored the moment it finishes (one transaction). Runs of a batch are
independent (each owns its random stream), so a run's result does not depend on which batch, backend or process
computed it.

Backends:
    ``local``: batches run one after the other in this process.
    ``ray``: batches are spread over Ray actors (one per worker CPU), each initialising Taichi once; the driver
    polls the actors for finished runs and writes them into the store (only the driver touches the database,
    so workers on other machines need no access to it).
"""

from __future__ import annotations

import socket
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import ss_taichi
from ss_taichi import __version__, runtime
from ss_taichi.errors import InputError
from ss_taichi.experiment.config import Cell, Experiment
from ss_taichi.experiment.store import RunRecord, Store
from ss_taichi.maze.generator import GeneratorParams, generate_mazes
from ss_taichi.maze.instances import resolve_maze

__all__ = ["Batch", "plan_batches", "run_batch", "run_experiment", "resolve_instance"]


#: Set by :func:`request_stop`: the running batch checkpoints after its current round and raises KeyboardInterrupt.
STOP = threading.Event()


def request_stop() -> None:
    STOP.set()


@dataclass(frozen=True)
class Batch:
    cell: Cell
    run_indices: tuple[int, ...]


def plan_batches(cells: list[Cell], store: Store | None, batch_runs: int | None) -> list[Batch]:
    """Pending runs (not in the store) of each cell, split into batches of at most ``batch_runs`` runs.

    A checkpointed batch (interrupted, see :func:`run_batch`) whose runs are all within the cell's ``runs`` comes
    first, as it was, so that it continues from its checkpoint."""
    out = []
    for c in cells:
        done = store.done(c.key) if store is not None else set()
        pending = [i for i in range(c.runs) if i not in done]
        for indices, _ in (store.checkpoints(c.key) if store is not None else []):
            # (runs of the batch stored after the checkpoint finish again, equal, and are not stored twice)
            if all(i < c.runs for i in indices) and all(i in pending or i in done for i in indices) \
                    and any(i in pending for i in indices):
                out.append(Batch(c, tuple(indices)))
                pending = [i for i in pending if i not in set(indices)]
        size = len(pending) if not batch_runs else int(batch_runs)
        for start in range(0, len(pending), max(size, 1)):
            out.append(Batch(c, tuple(pending[start: start + size])))
    return out


# ---------------------------------------------------------------------------------------------- the domains
@lru_cache(maxsize=8)
def _generated(seed: int, count: int, lo: int, hi: int, cell: float, prefix: str):
    return generate_mazes(count, (lo, hi), seed, GeneratorParams(cell=cell), prefix=prefix)


def resolve_instance(cell_or_source: Cell | str, name: str | None = None):
    """The :class:`~ss_taichi.maze.instances.Maze` a maze cell plays (authored name, maze file or generated)."""

    source = cell_or_source.source if isinstance(cell_or_source, Cell) else cell_or_source
    name = cell_or_source.instance if isinstance(cell_or_source, Cell) else name
    if source.startswith("generated:"):
        f = dict(part.split("=", 1) for part in source.split(":")[1:])
        lo, hi = (int(x) for x in f["subdivisions"].split("-"))
        prefix = name.rsplit("_", 1)[0]
        return _generated(int(f["seed"]), int(f["count"]), lo, hi, float(f["cell"]), prefix)[int(f["index"])]
    return resolve_maze(source)


def instance_digest(cell: Cell) -> str | None:
    """SHA-256 of what a maze cell's instance *is* (its walls, start pose and goal, as float32 bytes), so that a
    store notices when a maze file has changed under stored results; ``None`` for soft cells (their instance, the
    resolution, is a parameter and already compared)."""
    import hashlib  # noqa: PLC0415

    import numpy as np  # noqa: PLC0415

    if cell.domain != "maze":
        return None
    maze = resolve_instance(cell)
    pose = np.array([*maze.start, maze.heading, *maze.goal], np.float32)
    return hashlib.sha256(np.ascontiguousarray(maze.walls, np.float32).tobytes() + pose.tobytes()).hexdigest()


class _MazeBatch:
    """The runs of a maze batch: the maze domain's driver on the cell's maze (as ``run maze``); its checkpoint is
    :meth:`~ss_taichi.maze.domain.MazeDomain.driver_state`."""

    def __init__(self, batch: Batch, resume: bytes | None) -> None:
        from ss_taichi.maze.domain import MazeDomain  # noqa: PLC0415  (SciPy import cost)

        cell = batch.cell
        self.domain = MazeDomain()
        self.evaluator = self.domain.evaluator([resolve_instance(cell)], cell.params, cell.options)
        if resume is not None:
            self.driver = self.domain.resume_driver(resume, self.evaluator)
        else:
            self.driver = self.domain.new_driver(cell.params, self.evaluator, root_seed=cell.seed,
                                                 run_indices=list(batch.run_indices))
        self.cell = cell

    @property
    def run_indices(self) -> list[int]:
        return [r.run_index for r in self.driver.runs]

    @property
    def evaluations(self) -> int:
        return self.driver.evaluations

    def step(self) -> bool:
        return self.driver.step()

    def state(self) -> bytes:
        return self.domain.driver_state(self.driver)

    def finished(self) -> list:
        return self.domain.finished_runs(self.driver)

    def record(self, run, **common) -> RunRecord:
        return self.domain.store_record(self.cell, run, self.evaluator, **common)


class _SoftBatch:
    """The runs of a soft-robot batch: one :class:`~ss_taichi.softbody.search.SoftSearch` (as ``run soft``: every
    generation of all runs is one simulator launch); its checkpoint is the pickled search, as ``run soft``'s
    ``checkpoint.pkl``.

    Stored per run (:meth:`record`): ``best`` = best fitness (body lengths), ``solved`` = False (soft robots have no
    goal), ``connections`` / ``hidden_nodes`` of the champion's CPPN; ``metrics``: ``best_fitness``,
    ``best_generation``, ``explored_bins`` (feature-map bins, thesis §4.2.3), ``explored_fraction``, ``bins``,
    ``generations``, ``sample_interval``; ``arrays``: ``best_fitness`` and ``mean_fitness`` (float64 ``(G,)``, per
    generation), ``history`` (``run soft``'s ``history.csv`` rows), ``features`` (its ``features.json``),
    ``champion`` (the fittest robot, ``ss_taichi.robot/1``), ``champion_cppn`` (its genome, ``ss_taichi.cppn/1``)
    and ``champion_trajectory`` (float64 ``(S, 2)``: its behaviour in body lengths, ``sample_interval`` seconds
    apart; thesis Table 4.5) — the three absent when no robot had a voxel — and with ``[soft] record_behaviours``
    ``behaviours`` (float32 ``(G, P, 2S)``: every generation's trajectories, ``run soft``'s ``behaviours.npz``).
    """

    def __init__(self, batch: Batch, resume: bytes | None) -> None:
        from ss_taichi.softbody.domain import SoftDomain  # noqa: PLC0415  (SciPy import cost)

        cell = batch.cell
        self.cell = cell
        self.domain = SoftDomain()
        self.evaluator = self.domain.evaluator([cell.instance], cell.params, cell.options)
        if resume is not None:
            self.search = self.domain.resume_driver(resume, self.evaluator)
        else:
            self.search = self.domain.new_driver(cell.params, self.evaluator, root_seed=cell.seed,
                                                 run_indices=list(batch.run_indices))

    @property
    def run_indices(self) -> list[int]:
        return [r.index for r in self.search.runs]

    @property
    def evaluations(self) -> int:
        return self.search.evaluations

    def step(self) -> bool:
        if self.search.done:
            return False
        self.search.step(self.evaluator)
        return True

    def state(self) -> bytes:
        return self.domain.driver_state(self.search)

    def finished(self) -> list:
        return self.domain.finished_runs(self.search)

    def record(self, run, **common) -> RunRecord:
        return self.domain.store_record(self.cell, run, self.evaluator, **common)


#: Domain -> its batch driver (``step``, ``finished``, ``record``, ``state``, ``evaluations``, ``run_indices``).
DRIVERS = {"maze": _MazeBatch, "soft": _SoftBatch}


def run_batch(batch: Batch, on_record: Callable[[RunRecord], None], on_progress: Callable[[int], None] | None = None,
              *, backend: str = "local", checkpoint: Callable[[bytes, int], None] | None = None,
              checkpoint_every: float = 300.0, resume: bytes | None = None) -> None:
    """Run one batch; ``on_record(record)`` as each run finishes, ``on_progress(evaluations so far)`` per round
    (maze: lockstep round; soft: generation).

    With ``checkpoint``, ``checkpoint(state, evaluations)`` is called every ``checkpoint_every`` seconds with the
    pickled driver state; ``resume`` (such a state) continues the batch from it instead of starting afresh.
    Runs are deterministic, so a continued batch ends with the results of an uninterrupted one."""
    cell = batch.cell
    if cell.domain not in DRIVERS:
        raise InputError(cell.key, "domain", f"expected one of {', '.join(DRIVERS)}, got {cell.domain!r}")
    driver = DRIVERS[cell.domain](batch, resume)
    if sorted(driver.run_indices) != sorted(batch.run_indices):
        raise ValueError(f"checkpoint of {cell.key} holds other runs than the batch {batch.run_indices}")
    started = time.time()
    last = time.monotonic()
    written: set[int] = set()
    n = len(batch.run_indices)

    def flush() -> None:
        for index, run in driver.finished():
            if index not in written:
                written.add(index)
                on_record(driver.record(run, started=started, finished=time.time(), batch_runs=n, backend=backend))

    def save() -> None:
        checkpoint(driver.state(), driver.evaluations)

    while driver.step():
        flush()
        if on_progress is not None:
            on_progress(driver.evaluations)
        if STOP.is_set():  # Ctrl-C / SIGTERM (see request_stop): keep the batch's progress, then stop
            if checkpoint is not None:
                save()
            raise KeyboardInterrupt
        if checkpoint is not None and time.monotonic() - last >= checkpoint_every:
            save()
            last = time.monotonic()
    flush()
    if on_progress is not None:
        on_progress(driver.evaluations)


# ---------------------------------------------------------------------------------------------- progress
class Progress:
    """One bar for the whole experiment: evaluations done of the (shrinking) budget left, runs, successes."""

    def __init__(self, store: Store, cells: list[Cell], *, disable: bool, desc: str) -> None:
        from tqdm import tqdm  # noqa: PLC0415

        keys = {c.key for c in cells}
        done = [r for r in store.runs() if r["cell"] in keys]
        done_keys = {(r["cell"], r["run_index"]) for r in done}
        self.total_runs = sum(c.runs for c in cells)
        self.runs_done = len([1 for c in cells for i in range(c.runs) if (c.key, i) in done_keys])
        runs_of = {c.key: c.runs for c in cells}
        self.solved = sum(r["solved"] for r in done if r["run_index"] < runs_of[r["cell"]])
        # Soft robots have no solution: their part of the bar shows the best fitness stored so far instead.
        self.soft_cells = {c.key for c in cells if c.domain == "soft"}
        self.maze_cells = len(keys) > len(self.soft_cells)
        soft_best = [r["best"] for r in done if r["cell"] in self.soft_cells and r["best"] is not None]
        self.best_soft = max(soft_best) if soft_best else None
        self.base = self.initial = sum(r["evaluations"] for r in done)
        budget = sum(c.max_evaluations for c in cells for i in range(c.runs) if (c.key, i) not in done_keys)
        self.live: dict[object, int] = {}
        self.bar = tqdm(total=self.base + budget, initial=self.base, disable=disable, desc=desc, unit="eval",
                        unit_scale=True, dynamic_ncols=True, mininterval=0.5, file=sys.stderr, smoothing=0.05)
        self.lock = threading.Lock()
        self._show()

    def batch_progress(self, token, evaluations: int) -> None:
        with self.lock:
            self.live[token] = evaluations
            self._show()

    def run_finished(self, rec: RunRecord, budget: int, stored: bool) -> None:
        with self.lock:
            if stored:
                self.runs_done += 1
                self.solved += bool(rec.solved)
                if rec.cell in self.soft_cells and rec.best is not None:
                    self.best_soft = rec.best if self.best_soft is None else max(self.best_soft, rec.best)
                self.bar.total -= budget - rec.evaluations   # a run that stopped early needs no more evaluations
            self._show()

    def batch_finished(self, token) -> None:
        with self.lock:
            self.base += self.live.pop(token, 0)
            self._show()

    def _show(self) -> None:
        self.bar.n = self.base + sum(self.live.values())
        parts = [f"runs {self.runs_done}/{self.total_runs}"]
        if self.maze_cells:
            parts.append(f"solved {self.solved}")
        if self.soft_cells:
            parts.append("best " + ("-" if self.best_soft is None else f"{self.best_soft:.2f} BL"))
        self.bar.set_postfix_str(" ".join(parts), refresh=False)
        self.bar.update(0)

    def close(self) -> None:
        self.bar.close()


# ---------------------------------------------------------------------------------------------- backends
def run_experiment(exp: Experiment, out: Path, *, backend: str = "local", address: str | None = None,
                   batch_runs: int | None = None, arch: str = "cpu", threads: int | None = None,
                   progress: bool = True, ray_workers: int | None = None, checkpoint_every: float = 300.0,
                   discard_changed: bool = False) -> dict:
    """Run every pending run of ``exp`` into ``out/results.sqlite``; returns counts and timings.

    ``discard_changed``: delete the stored results of cells whose maze file changed since they ran (otherwise such a
    store is refused), then run those cells afresh.
    """

    began = time.perf_counter()
    with Store(out) as store:
        conflicts = store.register_cells(exp.cells, exp.name)
        if conflicts:
            raise InputError(out, "", f"holds results of cell {conflicts[0]} with other parameters or seed "
                             f"({len(conflicts)} such cells); use another --out")
        digests = {c.key: instance_digest(c) for c in exp.cells}
        changed = store.check_instances(digests)
        if changed and not discard_changed:
            raise InputError(out, "", f"holds results of cell {changed[0]} run on another version of its maze (the "
                             f"maze file changed; {len(changed)} such cells); use another --out, or "
                             f"--discard-changed to delete those cells' results")
        if changed:
            deleted = store.discard_cells({key: digests[key] for key in changed})
            print(f"discarded {deleted} runs of {len(changed)} cells whose maze file changed: {', '.join(changed)}",
                  file=sys.stderr)
        meta = store.meta()
        if "experiment" not in meta:
            store.set_meta(experiment=exp.name, experiment_file=exp.path, experiment_text=exp.text,
                           created=time.strftime("%Y-%m-%dT%H:%M:%S%z"), created_by_version=__version__)
        if meta.get("experiment", exp.name) != exp.name:
            raise InputError(out, "", f"holds experiment {meta['experiment']!r}, not {exp.name!r}; use another --out")
        store.set_meta(**{f"experiment_text:{exp.name}": exp.text})
        batches = plan_batches(exp.cells, store, batch_runs)
        bar = Progress(store, exp.cells, disable=not progress, desc=exp.name)
        budgets = {c.key: c.max_evaluations for c in exp.cells}
        counts = {"stored": 0, "batches": len(batches)}

        def record(rec: RunRecord) -> None:
            stored = store.write_run(rec)
            counts["stored"] += stored
            bar.run_finished(rec, budgets[rec.cell], stored)

        try:
            if backend == "local":
                _run_local(batches, record, bar, arch, threads, store, checkpoint_every)
            elif backend == "ray":
                _run_ray(batches, record, bar, address, arch, threads, ray_workers)
            else:
                raise InputError("--backend", "", f"expected local or ray, got {backend!r}")
        finally:
            bar.close()
        finished = store.done()
        missing = [(c.key, i) for c in exp.cells for i in range(c.runs) if (c.key, i) not in finished]
    seconds = time.perf_counter() - began
    return {"runs": sum(c.runs for c in exp.cells), "stored_now": counts["stored"], "missing": len(missing),
            "evaluations": bar.base - bar.initial, "seconds": seconds,
            "evaluations_per_second": (bar.base - bar.initial) / max(seconds, 1e-9)}


def _run_local(batches: list[Batch], record, bar: Progress, arch: str, threads: int | None, store: Store,
               checkpoint_every: float) -> None:
    if not batches:
        return

    runtime.init(arch, threads=threads)
    for k, b in enumerate(batches):
        key, runs = b.cell.key, b.run_indices
        state = store.load_checkpoint(key, runs)
        run_batch(b, record, lambda ev, k=k: bar.batch_progress(k, ev), backend="local",
                  checkpoint=lambda blob, ev: store.save_checkpoint(key, runs, blob, ev),
                  checkpoint_every=checkpoint_every, resume=state)
        store.drop_checkpoint(key, runs)
        bar.batch_finished(k)


class _Worker:
    """Body of a Ray actor: one thread owns Taichi (initialised once, and Taichi must stay on the thread that
    initialised it) and runs the batches; :meth:`poll` (answered concurrently) hands out finished runs."""

    def __init__(self, arch: str, threads: int | None) -> None:
        import queue  # noqa: PLC0415

        self.host = socket.gethostname()
        self.lock = threading.Lock()
        self.finished: list[RunRecord] = []
        self.evaluations = 0
        self.jobs: queue.Queue = queue.Queue()
        started, box = threading.Event(), {}
        threading.Thread(target=self._loop, args=(arch, threads, started, box), daemon=True).start()
        started.wait()
        if "error" in box:
            raise box["error"]

    def _loop(self, arch: str, threads: int | None, started: threading.Event, box: dict) -> None:

        try:
            runtime.init(arch, threads=threads)
        except Exception as error:  # noqa: BLE001  (re-raised by __init__)
            box["error"] = error
        started.set()
        while True:
            batch, done, out = self.jobs.get()
            try:
                run_batch(batch, self._record, self._progress, backend="ray")
            except BaseException as error:  # noqa: BLE001  (re-raised by run)
                out["error"] = error
            done.set()

    def _record(self, r: RunRecord) -> None:
        with self.lock:
            self.finished.append(r)

    def _progress(self, evaluations: int) -> None:
        self.evaluations = evaluations

    def run(self, batch: Batch) -> int:
        self.evaluations = 0
        done, out = threading.Event(), {}
        self.jobs.put((batch, done, out))
        done.wait()
        if "error" in out:
            raise out["error"]
        return len(batch.run_indices)

    def poll(self) -> tuple[int, list[RunRecord]]:
        with self.lock:
            out, self.finished = self.finished, []
        return self.evaluations, out


def _run_ray(batches: list[Batch], record, bar: Progress, address: str | None, arch: str, threads: int | None,
             workers: int | None) -> None:
    try:
        import ray  # noqa: PLC0415
    except ImportError:
        raise InputError("--backend", "", "ray is not installed (pip install 'ss_taichi[ray]')") from None
    if not batches:
        return

    package_dir = str(Path(ss_taichi.__file__).resolve().parent)
    owns = not ray.is_initialized()
    if owns:
        try:
            ray.init(address=address, runtime_env={"py_modules": [package_dir],
                                                   "env_vars": {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                                                                "MKL_NUM_THREADS": "1"}},
                     log_to_driver=False, configure_logging=False, include_dashboard=False)
        except (ConnectionError, RuntimeError, ValueError) as error:
            raise InputError("--address", "", f"cannot connect to a Ray cluster at {address!r} ({error})") from None
    try:
        cpus = int(ray.cluster_resources().get("CPU", 1))
        n = max(1, min(workers or cpus, len(batches)))
        actor_cls = ray.remote(num_cpus=1, max_concurrency=2)(_Worker)
        actors = [actor_cls.remote(arch, threads if threads is not None else 1) for _ in range(n)]
        queue = list(batches)
        inflight: dict = {}   # ObjectRef of run() -> (actor, token)
        token = 0

        def submit(actor) -> None:
            nonlocal token
            if queue:
                b = queue.pop(0)
                inflight[actor.run.remote(b)] = (actor, token)
                token += 1

        for a in actors:
            submit(a)
        while inflight:
            ready, _ = ray.wait(list(inflight), num_returns=1, timeout=1.0)
            for ref, (actor, tok) in list(inflight.items()):
                ev, recs = ray.get(actor.poll.remote())
                for r in recs:
                    record(r)
                bar.batch_progress(tok, ev)
            for ref in ready:
                actor, tok = inflight.pop(ref)
                ray.get(ref)  # re-raises a worker's error
                ev, recs = ray.get(actor.poll.remote())
                for r in recs:
                    record(r)
                bar.batch_progress(tok, ev)
                bar.batch_finished(tok)
                submit(actor)
        for a in actors:
            ray.kill(a)
    finally:
        if owns:
            ray.shutdown()

