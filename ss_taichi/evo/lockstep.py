"""Advance many independent steady-state runs in lockstep, with one batched evaluation per round.

A steady-state run produces one offspring at a time, which alone would leave a batched simulator idle. Each
round of :class:`LockstepRuns`, every active run proposes its next ``offspring_per_step`` offspring, ONE call to
the injected evaluator simulates all of them, then each run scores and inserts its offspring (scoring is batched
across runs). ``offspring_per_step = 1`` is the exact steady-state loop of maze-domain.md §7.3; ``B > 1`` is an
approximation: the ``B`` offspring of a round are all bred from the same population, and inserted one after the
other (each with its own birth events, scoring and removal of the worst).

Seeding: run ``i`` draws from ``np.random.default_rng(np.random.SeedSequence(root_seed, spawn_key=(i,)))``
(identical to ``SeedSequence(root_seed).spawn(n)[i]``), and nothing in a run depends on other runs, so a run's
result is the same whether it is advanced alone or with any other runs.

Evaluator protocol::

    evaluator.evaluate(networks: list[Network], run_index: np.ndarray) -> Evaluation
    # or any callable with the same signature

``run_index[j]`` is the run that owns ``networks[j]``; the evaluation holds ``behaviour (n, d)`` (the behaviour
characterisation, e.g. the maze's final position), ``quality (n,)`` (maximised: what objective search and local
competition compare; the maze reports minus the final distance to the goal) and ``solved (n,)`` bool. The domain
(:mod:`ss_taichi.domains`) supplies the evaluator; nothing here knows what a maze or a robot is.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ss_taichi import pickles
from ss_taichi.evo.algorithms import build_scorer
from ss_taichi.evo.engines import ENGINES
from ss_taichi.evo.neat import GenomeBatch, Layout
from ss_taichi.evo.params import SteadyStateParams
from ss_taichi.evo.population import DenseStore
from ss_taichi.evo.steady_state import RunResult, SteadyStateRun
from ss_taichi.networks import Network

__all__ = ["Evaluation", "Evaluator", "LockstepRuns", "WeightHashEvaluator", "STATE_VERSION", "run_rounds"]

STATE_VERSION = 1


@dataclass
class Evaluation:
    """Batch evaluation result: ``behaviour (n, d)``, ``quality (n,)`` (maximised), ``solved (n,)`` bool."""

    behaviour: np.ndarray
    quality: np.ndarray
    solved: np.ndarray


class Evaluator(Protocol):
    def evaluate(self, networks: list[Network], run_index: np.ndarray) -> Evaluation: ...


class WeightHashEvaluator:
    """Cheap deterministic stand-in for the simulator (tests and driver benchmarks; no Taichi).

    The final position is ``centre + half * tanh(sum_c w_c * (a_c, b_c))`` over enabled connections, with fixed
    pseudo-random coefficients ``a_c, b_c`` per (src, dst) pair; quality is minus the distance to ``goal``, and
    ``solved`` means within ``radius`` of it (a maze-like test problem).
    """

    def __init__(self, goal=(270.0, 100.0), box=((0.0, 300.0), (0.0, 150.0)), radius: float = 5.0) -> None:
        self.goal = np.asarray(goal, np.float64)
        (x0, x1), (y0, y1) = box
        self.centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
        self.half = np.array([(x1 - x0) / 2, (y1 - y0) / 2])
        self.radius = radius
        self.calls = 0

    def evaluate(self, networks: list[Network], run_index: np.ndarray) -> Evaluation:
        self.calls += 1
        out = np.zeros((len(networks), 2))
        for j, net in enumerate(networks):
            sx = sy = 0.0
            for c in net.connections:
                if c.enabled:
                    h = c.src * 0.7548776662 + c.dst * 0.5698402910
                    sx += c.weight * np.cos(h * 12.9898)
                    sy += c.weight * np.sin(h * 78.233)
            out[j] = (sx, sy)
        behaviour = self.centre + self.half * np.tanh(out / 2.0)
        dist = np.linalg.norm(behaviour - self.goal, axis=1)
        return Evaluation(behaviour, -dist, dist < self.radius)


def checked_evaluation(ev: Evaluation, n: int) -> Evaluation:
    """``ev`` as float64 / bool arrays, after checking that it answers ``n`` networks (``ValueError`` if not)."""
    b = np.asarray(ev.behaviour, np.float64)
    q = np.asarray(ev.quality, np.float64)
    s = np.asarray(ev.solved, bool)
    if b.shape != (n, 2) or q.shape != (n,) or s.shape != (n,):
        raise ValueError(f"evaluator returned shapes {b.shape}, {q.shape}, {s.shape}; expected ({n}, 2), "
                         f"({n},), ({n},)")
    return Evaluation(b, q, s)


def _as_callable(evaluator) -> Callable[[list[Network], np.ndarray], Evaluation]:
    if evaluator is None:
        raise ValueError("an evaluator is required")
    fn = getattr(evaluator, "evaluate", None)
    return fn if callable(fn) else evaluator


class LockstepRuns:
    """Many independent runs of one algorithm, advanced together.

    Args:
        params: the experiment (a domain's :class:`~ss_taichi.evo.params.SteadyStateParams`).
        evaluator: see the module docstring (not pickled; pass it again to :meth:`from_state_dict`).
        root_seed: the experiment's root seed.
        n_runs: number of runs (indices ``0 .. n_runs-1``), or
        run_indices: explicit run indices (e.g. ``[7]`` to replay run 7 alone).
        engine: the birth operators (:data:`~ss_taichi.evo.engines.ENGINES`: ``compiled`` or ``reference``,
            the same decisions).

    Attributes:
        runs: the :class:`~ss_taichi.evo.steady_state.SteadyStateRun` objects; :meth:`results` summarises them.
        rounds, eval_seconds, total_seconds: counters for throughput reports.
    """

    def __init__(self, params: SteadyStateParams, evaluator: Evaluator | Callable, *, root_seed: int,
                 n_runs: int | None = None, run_indices: Sequence[int] | None = None,
                 layout: Layout | None = None, engine: str = "compiled") -> None:
        self.params = params.validate()
        if (n_runs is None) == (run_indices is None):
            raise ValueError("give exactly one of n_runs and run_indices")
        indices = list(range(n_runs)) if run_indices is None else [int(i) for i in run_indices]
        self.root_seed = int(root_seed)
        self.scorer = build_scorer(self.params)
        self.scorer.use_engine(ENGINES[engine])
        self.runs = [SteadyStateRun(self.params, self.scorer, i,
                                    np.random.SeedSequence(self.root_seed, spawn_key=(i,)), layout,
                                    engine=engine)
                     for i in indices]
        self._stack()
        self.evaluator = evaluator
        self._pending = None
        self.initialised = False
        self.rounds = 0
        self.eval_seconds = 0.0
        self.total_seconds = 0.0

    def use_engine(self, name: str) -> None:
        """Make every run's births with the operators called ``name`` from now on
        (:data:`~ss_taichi.evo.engines.ENGINES`; the same decisions)."""
        for run in self.runs:
            run.engine = ENGINES[name].name
        self.scorer.use_engine(ENGINES[name])

    # --------------------------------------------------------------------------------------- helpers
    def _stack(self) -> None:
        """Share one :class:`DenseStore` between the runs (batched newborn speciation)."""
        self._store = DenseStore(self.runs) if self.runs else None

    def _speciate(self, runs: list[SteadyStateRun], slots: list[int]) -> None:
        """Finish :meth:`SteadyStateRun.place` for newborn ``slots[i]`` of ``runs[i]`` (taken with
        ``invalidate=False``): clear their cache rows, join the first compatible species or a new one. The
        compatibilities of all runs' newborns are computed in one batch (the engine's ``first_match_many``)."""
        self._store.invalidate(runs, slots)
        for r, s, sp in zip(runs, slots, ENGINES[runs[0].engine].first_match_many(runs, slots)):
            r.join(s, sp or r.new_species())

    def _evaluate(self, networks: list[Network], owners: np.ndarray) -> Evaluation:
        t = time.perf_counter()
        ev = _as_callable(self.evaluator)(networks, owners)
        self.eval_seconds += time.perf_counter() - t
        return checked_evaluation(ev, len(networks))

    def _score(self, runs: list[SteadyStateRun], slots: list[list[int]], *, rescore: bool) -> None:
        scores = self.scorer.score([r.scorer_state for r in runs], [r.score_batch(s) for r, s in zip(runs, slots)],
                                   [r.rng for r in runs], rescore=rescore)
        for r, s, v in zip(runs, slots, scores):
            r.set_scores(s, v)

    def _rescore(self, runs: list[SteadyStateRun]) -> None:
        if runs:
            self._score(runs, [list(r.order) for r in runs], rescore=True)
            for r in runs:
                if r.params.species_refresh:  # default off: the original leaves the averages stale (§7.3)
                    r.refresh_species_averages()

    def _events(self, runs: list[SteadyStateRun]) -> None:
        """Birth events for each run's next birth ``n`` (maze-domain.md §7.3 steps 1–2), batched over runs.

        At a generation boundary the runs whose model changed are re-scored when the scorer asks for it (thesis
        Fig. 3.2); at ``n = 0`` a surprise model built from the same initial population by ``begin`` is not
        updated again (docs/algorithms.md decision 29), and a run whose models all stayed as they were is not
        re-scored for it. The periodic re-score every ``compat_period`` births (``n = 0`` included) is separate."""
        up = [r for r in runs if r.needs_model_update(r.births)]
        if up:
            for r in up:
                if r.births > 0:
                    r.log_generation()
            changed = self.scorer.update_model([r.scorer_state for r in up], [r.population_behaviour() for r in up],
                                               [r.rng for r in up], initial=False,
                                               qualities=[r.population_quality() for r in up],
                                               births=[r.recent_births() for r in up],
                                               birth_counts=[r.births for r in up])
            if self.scorer.rescore_after_update:
                self._rescore(up if changed is None else [r for r, c in zip(up, changed) if c])
        rs = [r for r in runs if r.needs_rescore(r.births)]
        if rs:
            self._rescore([r for r in rs if r.params.periodic_rescore])
            for r in rs:
                r.adjust_and_respeciate()

    # ------------------------------------------------------------------------------ round phases
    # Each round is split into a propose phase (events, reproduction) and a tell phase (placement, scoring,
    # removal) around the single evaluator call, so that ParallelLockstepRuns can run the phases in workers.
    def _initial_propose(self) -> tuple[list, np.ndarray]:
        """Spawn the initial populations; returns ``(genomes, owners)``."""
        runs = self.runs
        if runs:  # = r.initial_genomes() for each run, with the speciation of the k-th genomes batched over runs
            for _ in range(self.params.population_size):
                self._speciate(runs, [r.spawn_slot(invalidate=False) for r in runs])
        genomes, owners = [], []
        for r in runs:
            genomes += [r.genomes[s] for s in r.order]
            owners += [r.run_index] * len(r.order)
        return genomes, np.asarray(owners, np.int64)

    def _initial_tell(self, ev: Evaluation) -> None:
        """Evaluate results of the initial populations → first scoring (maze-domain.md §7.2)."""
        start = 0
        for r in self.runs:
            p = len(r.order)
            sl = slice(start, start + p)
            r.record_evaluations(list(r.order), ev.behaviour[sl], ev.quality[sl], ev.solved[sl])
            start += p
        runs = self.runs
        self.scorer.begin([r.scorer_state for r in runs], [r.population_behaviour() for r in runs],
                          [r.rng for r in runs], qualities=[r.population_quality() for r in runs])
        self._score(runs, [list(r.order) for r in runs], rescore=False)
        self.scorer.update_model([r.scorer_state for r in runs], [r.population_behaviour() for r in runs],
                                 [r.rng for r in runs], initial=True,
                                 qualities=[r.population_quality() for r in runs])
        for r in runs:
            r.finish_initial()
        self.initialised = True

    def _round_propose(self) -> tuple[list, np.ndarray] | None:
        """Birth events and reproduction for every active run; returns ``(genomes, owners)`` or None."""
        runs = [r for r in self.runs if r.active]
        if not runs:
            self._pending = None
            return None
        b = self.params.offspring_per_step
        counts = [min(b, r.budget_left) for r in runs]
        self._events(runs)
        kids = [r.propose(c) for r, c in zip(runs, counts)]
        self._pending = (runs, counts, kids)
        return [k.genome for ks in kids for k in ks], np.repeat(np.asarray([r.run_index for r in runs], np.int64), counts)

    def _round_tell(self, ev: Evaluation) -> None:
        """Insert the evaluated offspring of the pending round, one birth at a time."""
        runs, counts, kids = self._pending
        self._pending = None
        offsets = np.concatenate([[0], np.cumsum(counts)])
        for i in range(max(counts)):
            live = [j for j, r in enumerate(runs) if counts[j] > i and not r.stopped]
            if not live:
                break
            live_runs = [runs[j] for j in live]
            if i > 0:
                self._events(live_runs)
            new = [runs[j].take_slot(kids[j][i].genome, invalidate=False) for j in live]  # r.place(), batched
            self._speciate(live_runs, new)
            slots = []
            for j, s in zip(live, new):
                r = runs[j]
                row = offsets[j] + i
                r.record_evaluations([s], ev.behaviour[row: row + 1], ev.quality[row: row + 1],
                                     ev.solved[row: row + 1])
                slots.append([s])
            self._score(live_runs, slots, rescore=False)
            for r, s in zip(live_runs, slots):
                r.insert(s[0])
        for r in runs:
            if not r.active:
                r.log_generation()
        self.rounds += 1

    def _compile(self, genomes: list) -> GenomeBatch:
        """The networks of ``genomes`` for the evaluator: packed straight from their gene arrays."""
        return GenomeBatch(self.runs[0].layout if self.runs else Layout(), genomes)

    # ------------------------------------------------------------------------------------------ API
    def initialise(self) -> None:
        """Spawn, evaluate and score the initial populations (maze-domain.md §7.2)."""
        genomes, owners = self._initial_propose()
        self._initial_tell(self._evaluate(self._compile(genomes), owners))

    def step(self) -> bool:
        """One lockstep round; returns whether any run is still active."""
        t0 = time.perf_counter()
        if not self.initialised:
            self.initialise()
        else:
            out = self._round_propose()
            if out is None:
                return False
            genomes, owners = out
            self._round_tell(self._evaluate(self._compile(genomes), owners))
        self.total_seconds += time.perf_counter() - t0
        return self.any_active

    @property
    def any_active(self) -> bool:
        return any(r.active for r in self.runs)

    def run(self, max_rounds: int | None = None, callback: Callable[[LockstepRuns], Any] | None = None
            ) -> list[RunResult]:
        """Step until every run has stopped (or ``max_rounds``); ``callback(self)`` after each round."""
        return run_rounds(self, max_rounds, callback)

    def results(self) -> list[RunResult]:
        """Per-run results, in run order."""
        return [r.result() for r in self.runs]

    def progress(self) -> dict[str, int]:
        """Cheap counters for progress displays: ``evaluations`` done, ``left`` (budget still open to the
        active runs), ``solved``, ``active`` and ``runs``."""
        budget = self.params.max_evaluations
        return {"evaluations": self.evaluations,
                "left": sum(budget - r.evaluations for r in self.runs if r.active),
                "solved": sum(r.solved_at is not None for r in self.runs),
                "active": sum(bool(r.active) for r in self.runs), "runs": len(self.runs)}

    @property
    def evaluations(self) -> int:
        return sum(r.evaluations for r in self.runs)

    # ---------------------------------------------------------------------------------- checkpoints
    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["evaluator"] = None
        state.pop("_store", None)  # derived; re-stacked on load
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._stack()

    def state_dict(self) -> dict:
        """Everything needed to resume (genomes, archives, surprise models, RNG states), as picklable data."""
        return {"version": STATE_VERSION, "driver": pickles.dumps(self)}

    @classmethod
    def from_state_dict(cls, state: dict, evaluator: Evaluator | Callable) -> LockstepRuns:
        if state.get("version") != STATE_VERSION:
            raise ValueError(f"unsupported checkpoint version {state.get('version')!r}")
        obj = pickles.loads(state["driver"])
        obj.evaluator = evaluator
        return obj


def run_rounds(driver, max_rounds: int | None = None, callback: Callable[[Any], Any] | None = None
               ) -> list[RunResult]:
    """Drive any lockstep driver (``step()``/``results()``) until it stops or ``max_rounds`` rounds ran."""
    k = 0
    while (max_rounds is None or k < max_rounds) and driver.step():
        k += 1
        if callback is not None:
            callback(driver)
    return driver.results()
