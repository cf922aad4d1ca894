"""Lock-stepped runs whose NEAT bookkeeping is spread over worker processes.

:class:`ParallelLockstepRuns` has the interface of :class:`~ss_taichi.evo.lockstep.LockstepRuns`, but the runs live
in ``workers`` processes (each holds a ``LockstepRuns`` over its share of the run indices, without an evaluator).

The simulation and the bookkeeping are pipelined across the workers' shares: while the parent simulates the
offspring of one share (one evaluator call), the other workers insert the offspring they were sent and breed
their next ones. Each step, the parent takes the workers in turn: it waits for worker ``i``'s offspring (bred while
the parent simulated the others), simulates them, and sends the evaluation back with the order to insert it and
breed the next round (``tell_propose``). So on ``n`` cores the simulation of one share overlaps the bookkeeping of
the others, instead of the two phases alternating (measured in BENCHMARKS.md, "Two cores"); the price is one
evaluator call per share instead of one for all runs.

Results are identical to the in-process driver (every run owns its random stream, nothing is shared between
runs, and a network's evaluation does not depend on the others in its batch); only the wall-clock time changes. Workers are started with the ``spawn`` method (safe next to a Taichi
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

#: A worker's next offspring are still to be bred (after the initial round, and in checkpoints of earlier versions).
PROPOSE = "propose"


def _as_specs(proposal):
    """A driver's ``(genomes, owners)`` proposal as ``(specs, owners)``: what travels to the parent (compact)."""
    return None if proposal is None else ([g.spec() for g in proposal[0]], proposal[1])


def _worker(conn, blob: bytes) -> None:
    driver: LockstepRuns = pickles.loads(blob)
    while True:
        cmd, arg = conn.recv()
        try:
            if cmd == "init_propose":
                out = _as_specs(driver._initial_propose())
            elif cmd == "init_tell":
                driver._initial_tell(arg)
                out = driver.any_active
            elif cmd == "propose":
                out = (_as_specs(driver._round_propose()), driver.progress())
            elif cmd == "tell_propose":  # insert this round's evaluated offspring, then breed the next round's
                driver._round_tell(arg)
                out = (_as_specs(driver._round_propose()), driver.progress())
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

    Between steps each worker holds its next round's offspring, bred but not yet evaluated (``_parts[i]``: their
    ``(specs, owners)``; ``None`` once its runs are all done; ``PROPOSE`` when it has yet to breed them), and may
    still be breeding them (``_in_flight[i]``). Every call that needs the workers' state first waits for them.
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
        self._parts: list = [PROPOSE] * len(self._conns)
        self._in_flight = [False] * len(self._conns)
        self._progress: list[dict | None] = [None] * len(self._conns)
        self.rounds = 0
        self.eval_seconds = 0.0
        self.total_seconds = 0.0

    # ------------------------------------------------------------------------------------ plumbing
    def use_engine(self, name: str) -> None:
        """Make every run's births with the operators called ``name`` from now on (the same decisions)."""
        self._call("engine", [name] * len(self._conns))

    def _send(self, i: int, cmd: str, arg=None) -> None:
        """Order worker ``i`` to breed (``propose``, ``tell_propose``); its answer is read by :meth:`_receive`."""
        self._conns[i].send((cmd, arg))
        self._in_flight[i] = True

    def _receive(self, i: int) -> None:
        """Wait for worker ``i``'s next offspring if it is still breeding them."""
        if self._in_flight[i]:
            self._in_flight[i] = False
            status, value = self._conns[i].recv()
            if status == "error":
                raise value
            self._parts[i], self._progress[i] = value

    def _drain(self) -> None:
        for i in range(len(self._conns)):
            self._receive(i)

    def _call(self, cmd: str, args=None) -> list:
        """Send every worker ``cmd`` (after waiting for the offspring they are breeding) and collect the answers."""
        self._drain()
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
        """One round of every worker's runs; returns whether any run was still active (then one more step finds
        out whether they all stopped)."""
        t0 = time.perf_counter()
        if not self.initialised:
            evs = self._evaluate_parts(self._call("init_propose"))
            self._active = any(self._call("init_tell", evs))
            self.initialised = True
            self.total_seconds += time.perf_counter() - t0
            return self._active
        for i in range(len(self._conns)):  # those without offspring yet breed them, all at once
            if self._parts[i] == PROPOSE and not self._in_flight[i]:
                self._send(i, "propose")
        simulated = False
        for i in range(len(self._conns)):
            self._receive(i)  # bred while the parent simulated the other shares
            part = self._parts[i]
            if part is None:
                continue
            self._parts[i] = PROPOSE  # consumed; the answer to tell_propose replaces it
            (ev,) = self._evaluate_parts([part])
            self._send(i, "tell_propose", ev)
            simulated = True
        self._active = simulated
        if simulated:
            self.rounds += 1
        self.total_seconds += time.perf_counter() - t0
        return self._active

    @property
    def any_active(self) -> bool:
        if not self.initialised:
            return self._active
        self._drain()
        return any(part is not None for part in self._parts)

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
        """The workers' :meth:`LockstepRuns.progress` counters, summed: as each worker last reported them (a round
        behind for a worker still breeding; asking it would stop the pipeline)."""
        if any(p is None for p in self._progress):
            self._progress = self._call("progress")
        parts = self._progress
        return {key: int(sum(p[key] for p in parts)) for key in parts[0]}

    def state_dict(self) -> dict:
        """Picklable checkpoint; :meth:`from_state_dict` resumes with the same worker split."""
        parts = self._call("state")  # waits for the offspring being bred: they are part of the state
        meta = {"params": self.params, "root_seed": self.root_seed, "layout": self.layout,
                "run_indices": self.run_indices, "initialised": self.initialised, "active": self._active,
                "rounds": self.rounds, "pending": list(self._parts)}
        return {"version": STATE_VERSION, "parallel": meta, "parts": parts}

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
        obj._parts = list(m.get("pending", [PROPOSE] * len(obj._conns)))  # earlier versions: nothing bred ahead
        return obj

    def close(self) -> None:
        """Stop the worker processes (idempotent)."""
        for i, (conn, proc) in enumerate(zip(self._conns, self._procs)):
            try:
                if self._in_flight[i]:
                    conn.recv()  # the answer to the last order (an error there does not matter any more)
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
