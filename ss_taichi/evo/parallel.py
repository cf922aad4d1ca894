"""Lock-stepped runs whose NEAT bookkeeping is spread over worker processes.

:class:`ParallelLockstepRuns` has the interface of :class:`~ss_taichi.evo.lockstep.LockstepRuns`, but the runs live
in ``workers`` processes (each holds a ``LockstepRuns`` over its share of the run indices, without an evaluator).
Each round: every worker runs its birth events and reproduction in parallel and sends back compact genome specs;
the parent compiles them to :class:`~ss_taichi.networks.Network` objects, makes the ONE evaluator call, and sends
each worker its slice of the evaluation, which the workers then score and insert in parallel. The simulation and
the bookkeeping phases alternate, so both can use all cores.

Results are identical to the in-process driver (every run owns its random stream and nothing is shared between
runs); only the wall-clock time changes. Workers are started with the ``spawn`` method (safe next to a Taichi
runtime in the parent) and must be closed: use the object as a context manager or call :meth:`close`.
"""

from __future__ import annotations

import multiprocessing as mp
import time
from collections.abc import Callable, Sequence

import numpy as np

from ss_taichi import pickles
from ss_taichi.evo.lockstep import (
    STATE_VERSION,
    Evaluation,
    LockstepRuns,
    _as_callable,
    checked_evaluation,
    run_rounds,
)
from ss_taichi.evo.neat import Layout, SpecBatch
from ss_taichi.evo.params import SteadyStateParams
from ss_taichi.evo.steady_state import RunResult

__all__ = ["ParallelLockstepRuns"]


def _worker(conn, blob: bytes) -> None:
    driver: LockstepRuns = pickles.loads(blob)
    while True:
        cmd, arg = conn.recv()
        try:
            if cmd == "init_propose":
                out = driver._initial_propose()
            elif cmd == "init_tell":
                driver._initial_tell(arg)
                out = driver.any_active
            elif cmd == "propose":
                out = driver._round_propose()
            elif cmd == "tell":
                driver._round_tell(arg)
                out = driver.any_active
            elif cmd == "results":
                out = driver.results()
            elif cmd == "evaluations":
                out = driver.evaluations
            elif cmd == "progress":
                out = driver.progress()
            elif cmd == "state":
                out = pickles.dumps(driver)
            elif cmd == "engine":
                out = driver.use_engine(arg)
            elif cmd == "close":
                conn.send(("ok", None))
                return
            else:
                raise ValueError(f"unknown command {cmd!r}")
            conn.send(("ok", out))
        except Exception as error:  # forwarded to the parent, which re-raises
            conn.send(("error", error))


class ParallelLockstepRuns:
    """Same API as :class:`LockstepRuns` (``step``, ``run``, ``results``, ``state_dict``), plus ``workers``.

    Runs are dealt round-robin to the workers; per-run results come back in run order.
    """

    def __init__(self, params: SteadyStateParams, evaluator, *, root_seed: int, n_runs: int | None = None,
                 run_indices: Sequence[int] | None = None, workers: int = 2, layout: Layout | None = None,
                 engine: str = "compiled", _parts: list[bytes] | None = None) -> None:
        self.params = params.validate()
        self.evaluator = evaluator
        self.layout = layout or Layout()
        self.root_seed = int(root_seed)
        if _parts is None:
            if (n_runs is None) == (run_indices is None):
                raise ValueError("give exactly one of n_runs and run_indices")
            indices = list(range(n_runs)) if run_indices is None else [int(i) for i in run_indices]
            workers = max(1, min(int(workers), len(indices)))
            shares = [indices[w::workers] for w in range(workers)]
            _parts = [pickles.dumps(LockstepRuns(self.params, None, root_seed=root_seed, run_indices=sh,
                                                layout=self.layout, engine=engine)) for sh in shares]
            self.run_indices = indices
        ctx = mp.get_context("spawn")
        self._conns, self._procs = [], []
        for blob in _parts:
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_worker, args=(child, blob), daemon=True)
            proc.start()
            child.close()
            self._conns.append(parent)
            self._procs.append(proc)
        self.initialised = False
        self._active = True
        self.rounds = 0
        self.eval_seconds = 0.0
        self.total_seconds = 0.0

    # ------------------------------------------------------------------------------------ plumbing
    def use_engine(self, name: str) -> None:
        """Make every run's births with the operators called ``name`` from now on (the same decisions)."""
        self._call("engine", [name] * len(self._conns))

    def _call(self, cmd: str, args=None) -> list:
        args = args if args is not None else [None] * len(self._conns)
        for conn, a in zip(self._conns, args):
            conn.send((cmd, a))
        out = []
        for conn in self._conns:
            status, value = conn.recv()
            if status == "error":
                raise value
            out.append(value)
        return out

    def _evaluate_parts(self, parts: list) -> list[Evaluation | None]:
        specs, owners, sizes = [], [], []
        for part in parts:
            if part is None:
                sizes.append(0)
                continue
            sp, ow = part
            specs += sp
            owners.append(ow)
            sizes.append(len(sp))
        nets = SpecBatch(self.layout, specs)
        t = time.perf_counter()
        ev = _as_callable(self.evaluator)(nets, np.concatenate(owners) if owners else np.zeros(0, np.int64))
        self.eval_seconds += time.perf_counter() - t
        ev = checked_evaluation(ev, len(nets))
        b, d, r = ev.behaviour, ev.quality, ev.solved
        out, start = [], 0
        for size in sizes:
            out.append(Evaluation(b[start: start + size], d[start: start + size], r[start: start + size])
                       if size else None)
            start += size
        return out

    # ------------------------------------------------------------------------------------------ API
    def step(self) -> bool:
        t0 = time.perf_counter()
        if not self.initialised:
            evs = self._evaluate_parts(self._call("init_propose"))
            self._active = any(self._call("init_tell", evs))
            self.initialised = True
        else:
            parts = self._call("propose")
            if all(p is None for p in parts):
                self._active = False
                return False
            evs = self._evaluate_parts(parts)
            todo = [i for i, p in enumerate(parts) if p is not None]
            for i in todo:
                self._conns[i].send(("tell", evs[i]))
            active = False
            for i in todo:
                status, value = self._conns[i].recv()
                if status == "error":
                    raise value
                active |= value
            self._active = active
            self.rounds += 1
        self.total_seconds += time.perf_counter() - t0
        return self._active

    @property
    def any_active(self) -> bool:
        return self._active

    def run(self, max_rounds: int | None = None, callback: Callable | None = None) -> list[RunResult]:
        """Step until every run has stopped (or ``max_rounds``); ``callback(self)`` after each round."""
        return run_rounds(self, max_rounds, callback)

    def results(self) -> list[RunResult]:
        res = [r for part in self._call("results") for r in part]
        return sorted(res, key=lambda r: self.run_indices.index(r.run_index))

    @property
    def evaluations(self) -> int:
        return int(sum(self._call("evaluations")))

    def progress(self) -> dict[str, int]:
        """The workers' :meth:`LockstepRuns.progress` counters, summed."""
        parts = self._call("progress")
        return {key: int(sum(p[key] for p in parts)) for key in parts[0]}

    def state_dict(self) -> dict:
        """Picklable checkpoint; :meth:`from_state_dict` resumes with the same worker split."""
        meta = {"params": self.params, "root_seed": self.root_seed, "layout": self.layout,
                "run_indices": self.run_indices, "initialised": self.initialised, "active": self._active,
                "rounds": self.rounds}
        return {"version": STATE_VERSION, "parallel": meta, "parts": self._call("state")}

    @classmethod
    def from_state_dict(cls, state: dict, evaluator) -> ParallelLockstepRuns:
        if state.get("version") != STATE_VERSION or "parallel" not in state:
            raise ValueError("not a ParallelLockstepRuns checkpoint of a supported version")
        m = state["parallel"]
        obj = cls(m["params"], evaluator, root_seed=m["root_seed"], layout=m["layout"], _parts=state["parts"])
        obj.run_indices = m["run_indices"]
        obj.initialised = m["initialised"]
        obj._active = m["active"]
        obj.rounds = m["rounds"]
        return obj

    def close(self) -> None:
        """Stop the worker processes (idempotent)."""
        for conn, proc in zip(self._conns, self._procs):
            try:
                conn.send(("close", None))
                conn.recv()
            except (OSError, EOFError, BrokenPipeError):
                pass
            proc.join(timeout=5)
            if proc.is_alive():
                proc.terminate()
        self._conns, self._procs = [], []

    def __enter__(self) -> ParallelLockstepRuns:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass
