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
from pathlib import Path

import ss_taichi
from ss_taichi import __version__, runtime
from ss_taichi.domains import DOMAINS, get_domain
from ss_taichi.errors import InputError
from ss_taichi.experiment.config import Cell, Experiment
from ss_taichi.experiment.store import RunRecord, Store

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
def resolve_instance(cell_or_source: Cell | str, name: str | None = None):
    """The instance a cell plays (its domain's :meth:`~ss_taichi.domains.Domain.resolve`; a bare source is a
    maze's: authored name, maze file or ``generated:...``)."""
    if isinstance(cell_or_source, Cell):
        return get_domain(cell_or_source.domain).resolve(cell_or_source.source, cell_or_source.instance)
    return get_domain("maze").resolve(cell_or_source, name)


def instance_digest(cell: Cell) -> str | None:
    """What the cell's instance *is*, as its domain digests it (:meth:`~ss_taichi.domains.Domain.instance_digest`),
    so that a store notices an instance that changed under stored results."""
    return get_domain(cell.domain).instance_digest(cell.source, cell.instance)


class _Batch:
    """The runs of one batch, driven by its cell's domain (:mod:`ss_taichi.domains`): the domain's evaluator and
    driver (as ``run maze`` / ``run soft`` make them), checkpointed as the domain's driver state."""

    def __init__(self, batch: Batch, resume: bytes | None) -> None:
        cell = batch.cell
        self.cell = cell
        self.domain = get_domain(cell.domain)
        self.evaluator = self.domain.evaluator([resolve_instance(cell)], cell.params, cell.options)
        if resume is not None:
            self.driver = self.domain.resume_driver(resume, self.evaluator)
        else:
            self.driver = self.domain.new_driver(cell.params, self.evaluator, root_seed=cell.seed,
                                                 run_indices=list(batch.run_indices))

    @property
    def run_indices(self) -> list[int]:
        return self.domain.run_indices(self.driver)

    @property
    def evaluations(self) -> int:
        return self.driver.evaluations

    def step(self) -> bool:
        return self.domain.advance(self.driver, self.evaluator)

    def state(self) -> bytes:
        return self.domain.driver_state(self.driver)

    def finished(self) -> list:
        return self.domain.finished_runs(self.driver)

    def record(self, run, **common) -> RunRecord:
        return RunRecord(**self.domain.store_record(self.cell, run, self.evaluator), **common)


def run_batch(batch: Batch, on_record: Callable[[RunRecord], None], on_progress: Callable[[int], None] | None = None,
              *, backend: str = "local", checkpoint: Callable[[bytes, int], None] | None = None,
              checkpoint_every: float = 300.0, resume: bytes | None = None,
              on_resume: Callable[[int], None] | None = None) -> None:
    """Run one batch; ``on_record(record)`` as each run finishes, ``on_progress(evaluations so far)`` per round
    (maze: lockstep round; soft: generation).

    With ``checkpoint``, ``checkpoint(state, evaluations)`` is called every ``checkpoint_every`` seconds with the
    pickled driver state; ``resume`` (such a state) continues the batch from it instead of starting afresh, and
    ``on_resume(evaluations)`` then hears, before any work, how many evaluations the state already holds.
    Runs are deterministic, so a continued batch ends with the results of an uninterrupted one."""
    cell = batch.cell
    if cell.domain not in DOMAINS:
        raise InputError(cell.key, "domain", f"expected one of {', '.join(DOMAINS)}, got {cell.domain!r}")
    driver = _Batch(batch, resume)
    if sorted(driver.run_indices) != sorted(batch.run_indices):
        raise ValueError(f"checkpoint of {cell.key} holds other runs than the batch {batch.run_indices}")
    if resume is not None and on_resume is not None:
        on_resume(driver.evaluations)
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

    def batch_resumed(self, token, evaluations: int) -> None:
        """Batch ``token`` continues from a checkpoint holding ``evaluations``: done before, so counted like the
        stored runs (in the bar, not in its rate, ETA or the summary's evaluations per second)."""
        with self.lock:
            self.live[token] = evaluations
            self.initial += evaluations
            if not self.bar.disable:  # a disabled tqdm keeps no counts
                self.bar.initial += evaluations
                self.bar.n = self.bar.last_print_n = self.base + sum(self.live.values())  # tqdm's rate starts here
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
                  checkpoint_every=checkpoint_every, resume=state, on_resume=lambda ev, k=k: bar.batch_resumed(k, ev))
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

