"""MAP-Elites on NEAT genomes, with uniform, novelty or surprise selection of the elites (thesis §7.1.3, Fig. 7.2).

MAP-Elites (Mouret & Clune 2015, as the thesis describes it in §7.1.3): a descriptor space is cut into a grid; a
random initial population is evaluated and each solution is kept in its descriptor's cell if the cell is empty or
the solution is better than the one stored there; then, repeatedly, elites are selected as parents, varied by
crossover and/or mutation, evaluated, and inserted the same way, until the budget of evaluations is spent.

=========  =========================================================================  ==========================
name       who breeds                                                                 thesis
=========  =========================================================================  ==========================
``me``     elites drawn uniformly                                                     §7.1.3 ("uniformly selected")
``ns-me``  tournament on the elites' novelty (Eq. 2.3, the n_NS nearest other elites)  the known baseline
``ss-me``  tournament on the elites' surprise (Eq. 3.2) against the k_SS-cluster        §7.1.3, Fig. 7.2 ("surprise
           linear prediction (Eq. 3.1, h batches) of the recent offspring batches     map"); Gravina et al. 2019c
=========  =========================================================================  ==========================

An evaluation gives, per offspring, a *descriptor* (where it goes in the grid), a *behaviour* (what novelty and
surprise compare; for the maze the same final position, for soft robots the trajectory while the grid is the
morphology: the "two different descriptor spaces" of Fig. 7.2), a *quality* (maximised) and a *solved* flag; nothing
here knows a domain. The grid and its QD metrics are pyribs' :class:`ribs.archives.GridArchive` (imported when a
run is built, not with this module: it costs seconds); each elite's ``solution`` in the archive is a one-element
genome id whose genome, behaviour and quality this module keeps in :attr:`MapElitesRun.elites`.

Rounds: every active run asks for a batch of offspring (``batch`` of them, default the population size, so that a
round is one generation of evaluations; the first round is the random initial population); a driver evaluates all
runs' batches in one evaluator call and tells each run its results. :class:`MapElitesRuns` is that driver for the
evaluator protocol of :mod:`ss_taichi.evo.lockstep` (networks in, :class:`~ss_taichi.evo.lockstep.Evaluation` out,
descriptor = behaviour); a domain with another evaluator drives :class:`MapElitesRun` itself (soft robots:
``ss_taichi.softbody.map_elites``). docs/algorithms.md, decisions 34-41, has what the thesis leaves open.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ss_taichi import pickles
from ss_taichi.errors import InputError
from ss_taichi.evo.algorithms import MAP_ELITES, PYRIBS_HINT, pyribs_available, require_pyribs
from ss_taichi.evo.engines import ENGINES
from ss_taichi.evo.lockstep import _as_callable, checked_evaluation, run_rounds
from ss_taichi.evo.neat import Genome, GenomeBatch, InnovationTracker, Layout, NeatParams, seed_genome, spawn_genome
from ss_taichi.evo.novelty import knn_mean
from ss_taichi.evo.steady_state import RunResult
from ss_taichi.evo.surprise import SurpriseModel, surprise_scores

__all__ = ["MAP_ELITES", "SELECTION_OF", "SELECTIONS", "PYRIBS_HINT", "pyribs_available", "require_pyribs",
           "MapElitesSettings", "UniformSelection", "NoveltySelection", "SurpriseSelection", "tournament", "breed",
           "Elite", "MapElitesGeneration", "MapElitesRun", "MapElitesRuns", "STATE_VERSION"]

#: Which selection policy (:data:`SELECTIONS`) each MAP-Elites algorithm (:data:`MAP_ELITES`) breeds with.
SELECTION_OF = {"me": "uniform", "ns-me": "novelty", "ss-me": "surprise"}
STATE_VERSION = 1


def _grid_archive(bins: Sequence[int], ranges: Sequence[tuple[float, float]], algorithm: str):
    """A pyribs grid of ``bins`` cells per dimension over ``ranges``; each elite's solution is its genome id."""
    try:
        from ribs.archives import GridArchive  # noqa: PLC0415  (pyribs import cost)
    except ImportError:
        raise InputError("--algo", "", f"{algorithm} (MAP-Elites) needs pyribs, which could not be imported: "
                         f"{PYRIBS_HINT}") from None
    # Objectives are >= the domain's floor (maze 0.1, soft 0), so the QD score needs no offset; the archive's own
    # random generator is never used (parents are drawn from the run's stream), its seed only fixes it.
    return GridArchive(solution_dim=1, dims=list(bins), ranges=[tuple(r) for r in ranges], seed=0)


@dataclass(frozen=True)
class MapElitesSettings:
    """What one MAP-Elites run needs to know (built from a domain's parameters: :meth:`from_steady_state`, or the
    soft robots' glue).

    Attributes:
        algorithm: ``me``, ``ns-me`` or ``ss-me`` (:data:`MAP_ELITES`).
        bins, ranges: cells per descriptor dimension and each dimension's ``(low, high)`` (values outside go to
            the border cells, as pyribs clips them).
        population_size: the random initial population (the first batch).
        batch: offspring per round after it.
        max_evaluations: the budget, the initial population included.
        tournament: selection tournament size for the novelty / surprise policies (1 = uniform).
        n_ns, k_ss, n_ss, history, metric, kmeans_max_iter, empty_predictions: the novelty and surprise
            parameters (thesis Eq. 2.3, Eqs. 3.1-3.2, as the other algorithms use them).
        objective_offset, objective_floor: the archive's objective is ``max(quality + offset, floor)``, what
            objective search maximises.
        stop_at_solution: stop a run after the batch in which one of its offspring solved the task.
        record_behaviour: keep every evaluation's behaviour (the maze's ``positions``).
        neat: the NEAT operator parameters (the run's own).
    """

    algorithm: str
    bins: tuple[int, ...]
    ranges: tuple[tuple[float, float], ...]
    population_size: int
    batch: int
    max_evaluations: int
    tournament: int
    n_ns: int
    k_ss: int
    n_ss: int
    history: int
    metric: str
    kmeans_max_iter: int
    empty_predictions: str
    objective_offset: float
    objective_floor: float
    stop_at_solution: bool
    record_behaviour: bool
    neat: NeatParams

    @classmethod
    def from_steady_state(cls, p) -> MapElitesSettings:
        """From a :class:`~ss_taichi.evo.params.SteadyStateParams` (a domain's subclass): the grid is the behaviour
        box ``behaviour_bounds`` cut into ``me_bins`` cells per axis; objective as objective search's."""
        return cls(algorithm=p.algorithm, bins=(p.me_bins,) * len(p.behaviour_bounds),
                   ranges=tuple(tuple(float(v) for v in r) for r in p.behaviour_bounds),
                   population_size=p.population_size, batch=p.me_batch or p.population_size,
                   max_evaluations=p.max_evaluations, tournament=p.me_tournament, n_ns=p.n_ns, k_ss=p.k_ss,
                   n_ss=p.n_ss, history=p.history, metric=p.metric, kmeans_max_iter=p.kmeans_max_iter,
                   empty_predictions=p.empty_cluster_prediction, objective_offset=type(p).OBJECTIVE_OFFSET,
                   objective_floor=type(p).OBJECTIVE_FLOOR, stop_at_solution=p.stops_at_solution,
                   record_behaviour=p.record_positions, neat=p.neat)


# ------------------------------------------------------------------------------------------- selection policies
class UniformSelection:
    """MAP-Elites' own selection: every elite equally likely (thesis §7.1.3: "uniformly selected")."""

    name = "uniform"

    def __init__(self, settings: MapElitesSettings) -> None:
        self.settings = settings

    def new_state(self) -> Any:
        return None

    def observe(self, state, behaviour: np.ndarray, rng: np.random.Generator) -> None:
        """Nothing to learn from an evaluated batch ``(n, d)``."""

    def scores(self, state, behaviour: np.ndarray, rng: np.random.Generator) -> np.ndarray | None:
        """``None``: no score, parents are drawn uniformly."""
        return None


class NoveltySelection(UniformSelection):
    """Novelty of each elite (Eq. 2.3): mean distance to the ``n_NS`` nearest elites' behaviours, itself included as
    in the package's novelty score; the grid is the memory of where search has been, so no separate archive."""

    name = "novelty"

    def scores(self, state, behaviour: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        s = self.settings
        return knn_mean(behaviour, behaviour, s.n_ns, s.metric)


class SurpriseSelection(UniformSelection):
    """Surprise of each elite (Eq. 3.2) against what the model expects of the next batch (the "surprise map" of
    Fig. 7.2): after every evaluated batch its behaviours are clustered into ``k_SS`` centroids seeded from the
    previous batch's (:class:`~ss_taichi.evo.surprise.SurpriseModel`) and the last ``h`` clusterings are extrapolated
    one batch ahead (Eq. 3.1); an elite's score is its mean distance to the ``n_SS`` nearest predictions. Until ``h``
    batches exist the scores are U[0, 1) (Algorithm 2 lines 2-4), i.e. uniform selection."""

    name = "surprise"

    def new_state(self) -> SurpriseModel:
        s = self.settings
        return SurpriseModel(k=s.k_ss, h=s.history, max_iter=s.kmeans_max_iter, empty_predictions=s.empty_predictions,
                             predict_from="newest")

    def observe(self, state: SurpriseModel, behaviour: np.ndarray, rng: np.random.Generator) -> None:
        if len(behaviour):
            state.update(behaviour, rng)

    def scores(self, state: SurpriseModel, behaviour: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        if state.predictions is None:
            return rng.random(len(behaviour))
        return surprise_scores(behaviour, state.predictions, self.settings.n_ss, self.settings.metric)


#: Selection policy name -> class (``SELECTION_OF`` says which algorithm uses which).
SELECTIONS = {c.name: c for c in (UniformSelection, NoveltySelection, SurpriseSelection)}


def tournament(n: int, scores: np.ndarray | None, count: int, size: int, rng: np.random.Generator) -> np.ndarray:
    """``(count,)`` indices (into ``n`` elites) of the parents.

    With ``scores`` ``None`` or ``size <= 1`` each pick is uniform over the elites; otherwise ``scores`` ``(n,)``
    (maximised) and each pick draws ``min(size, n)`` distinct elites and takes the highest score (ties: the first
    drawn), so with ``size >= 2`` the lowest-scored elite is never chosen.
    """
    if scores is None or size <= 1:
        return rng.integers(n, size=count)
    t = min(size, n)
    entrants = np.argsort(rng.random((count, n)), axis=1, kind="stable")[:, :t]  # t distinct elites per pick
    return entrants[np.arange(count), np.argmax(np.asarray(scores)[entrants], axis=1)]


def breed(mom: Genome, dad: Genome, same_elite: bool, tracker: InnovationTracker, rng: np.random.Generator,
          p: NeatParams, engine: str = "compiled") -> Genome:
    """One offspring with rtNEAT's operator probabilities, as every other algorithm of the package breeds
    (:meth:`ss_taichi.evo.steady_state.SteadyStateRun.breed`): mutation only (of ``mom``) with ``mutate_only_prob``
    or when both parents are the same elite; else crossover (multipoint with ``mate_multipoint_prob``, else
    averaging), then mutation unless ``mate_only_prob`` says mating only (always when the parents' genes match)."""
    ops = ENGINES[engine]
    if same_elite or rng.random() < p.mutate_only_prob:
        child = mom.copy()
        ops.mutate(child, tracker, rng, p)
        return child
    average = not (rng.random() < p.mate_multipoint_prob)
    child = ops.crossover(mom, dad, rng, average=average)
    same = (mom.innov.shape == dad.innov.shape and bool((mom.innov == dad.innov).all())
            and bool((mom.mutnum == dad.mutnum).all()))
    if rng.random() > p.mate_only_prob or same:
        ops.mutate(child, tracker, rng, p)
    return child


# ----------------------------------------------------------------------------------------------------- one run
@dataclass
class Elite:
    """What the run keeps of an elite beside the archive: its genome, behaviour ``(d,)`` and quality."""

    genome: Genome
    behaviour: np.ndarray
    quality: float


@dataclass
class MapElitesGeneration:
    """One round's log row (after its batch was inserted): pyribs' QD metrics of the grid (``archive.stats``) and
    the run's progress. ``added`` = offspring of the batch that are elites after it; ``best_quality`` = the
    champion's quality (the best evaluated so far, or the first solver's; the maze shows it as a distance)."""

    generation: int
    evaluations: int
    batch: int
    added: int
    elites: int
    coverage: float
    qd_score: float
    objective_max: float
    objective_mean: float
    best_quality: float
    solved: bool


class MapElitesRun:
    """One MAP-Elites run: the grid, the elites' genomes, the selection policy's state, its random stream.

    Use :meth:`ask` for the batch to evaluate, then :meth:`tell` with its results; :attr:`active` says whether more
    rounds are due. Everything is picklable (the pyribs archive included).

    Args:
        settings: see :class:`MapElitesSettings`.
        run_index: the run's index (its stream is the caller's ``rng``).
        rng: the run's generator (shared with the caller where the domain draws too, e.g. CPPN activations).
        seed: the seed genome; the initial population is ``population_size`` randomised copies of it.
        on_new_genome: called with every new genome (the soft robots assign CPPN activations there).
        engine: the birth operators (:data:`~ss_taichi.evo.engines.ENGINES`).
    """

    def __init__(self, settings: MapElitesSettings, run_index: int, rng: np.random.Generator, seed: Genome, *,
                 on_new_genome: Callable[[Genome], None] | None = None, engine: str = "compiled") -> None:
        if settings.algorithm not in MAP_ELITES:
            raise ValueError(f"unknown MAP-Elites algorithm {settings.algorithm!r}; expected one of "
                             f"{', '.join(MAP_ELITES)}")
        self.settings = settings
        self.run_index = int(run_index)
        self.rng = rng
        self.seed = seed
        self.on_new_genome = on_new_genome
        self.engine = ENGINES[engine].name
        self.archive = _grid_archive(settings.bins, settings.ranges, settings.algorithm)
        self.elites: dict[int, Elite] = {}
        self.next_id = 0
        self.tracker = InnovationTracker.for_seed(seed)
        self.selection = SELECTIONS[SELECTION_OF[settings.algorithm]](settings)
        self.selection_state = self.selection.new_state()
        self.evaluations = 0
        self.generation = 0
        self.solved_at: int | None = None
        self.stopped = False
        self.champion: Genome | None = None
        self.champion_quality = -math.inf
        self.stats: list[MapElitesGeneration] = []
        self._behaviours: list[np.ndarray] = []
        self._pending: list[Genome] | None = None

    # ------------------------------------------------------------------------------------------- state
    @property
    def budget_left(self) -> int:
        return self.settings.max_evaluations - self.evaluations

    @property
    def active(self) -> bool:
        return not self.stopped and self.budget_left > 0

    def elite_ids(self) -> np.ndarray:
        """``(E,)`` genome ids of the elites, in cell-index order (the order selection indexes)."""
        data = self.archive.data(["index", "solution"])
        order = np.argsort(data["index"], kind="stable")
        return data["solution"][order, 0].astype(np.int64)

    def qd_stats(self) -> dict[str, float]:
        """pyribs' metrics of the grid now: ``elites``, ``coverage``, ``qd_score``, ``objective_max``,
        ``objective_mean`` (the last two NaN while the grid is empty)."""
        st = self.archive.stats
        return {"elites": int(st.num_elites), "coverage": float(st.coverage), "qd_score": float(st.qd_score),
                "objective_max": math.nan if st.obj_max is None else float(st.obj_max),
                "objective_mean": math.nan if st.obj_mean is None else float(st.obj_mean)}

    # --------------------------------------------------------------------------------------- ask / tell
    def ask(self) -> list[Genome]:
        """The next batch: the random initial population first, then ``min(batch, budget left)`` offspring of
        parents chosen by the selection policy (``[]`` when the run is not active)."""
        if not self.active:
            return []
        s = self.settings
        rng = self.rng
        if self.generation == 0:
            kids = [spawn_genome(self.seed, rng, s.neat.spawn_weight_range)
                    for _ in range(min(s.population_size, self.budget_left))]
        else:
            count = min(s.batch, self.budget_left)
            ids = self.elite_ids()
            if len(ids) == 0:  # nothing was inserted (e.g. no valid robot yet): start again from random genomes
                kids = [spawn_genome(self.seed, rng, s.neat.spawn_weight_range) for _ in range(count)]
            else:
                behaviour = np.stack([self.elites[int(i)].behaviour for i in ids])
                scores = self.selection.scores(self.selection_state, behaviour, rng)
                parents = tournament(len(ids), scores, 2 * count, s.tournament, rng)
                reset = s.neat.innovation_reset_births
                kids = []
                for k in range(count):
                    if reset and (self.evaluations + k) % reset == 0:
                        self.tracker.clear()
                    mom, dad = int(ids[parents[k]]), int(ids[parents[count + k]])
                    kids.append(breed(self.elites[mom].genome, self.elites[dad].genome, mom == dad, self.tracker,
                                      rng, s.neat, self.engine))
        if self.on_new_genome is not None:
            for g in kids:
                self.on_new_genome(g)
        self._pending = kids
        return kids

    def tell(self, behaviour: np.ndarray, descriptor: np.ndarray, quality: np.ndarray, solved: np.ndarray,
             valid: np.ndarray | None = None) -> None:
        """Insert the evaluated batch of :meth:`ask`.

        Args:
            behaviour: ``(n, d)`` what novelty / surprise compare.
            descriptor: ``(n, m)`` the grid coordinates (``m = len(bins)``).
            quality: ``(n,)`` maximised; the archive's objective is ``max(quality + offset, floor)``.
            solved: ``(n,)`` bool.
            valid: ``(n,)`` bool, which offspring may enter the grid (default all; soft robots without voxels not).
        """
        kids = self._pending
        if kids is None:
            raise RuntimeError("tell() without a pending ask()")
        self._pending = None
        n = len(kids)
        s = self.settings
        behaviour = np.asarray(behaviour, np.float64).reshape(n, -1)
        descriptor = np.asarray(descriptor, np.float64).reshape(n, len(s.bins))
        quality = np.asarray(quality, np.float64).reshape(n)
        solved = np.asarray(solved, bool).reshape(n)
        valid = np.ones(n, bool) if valid is None else np.asarray(valid, bool).reshape(n)
        start = self.evaluations
        self.evaluations += n
        if s.record_behaviour:
            self._behaviours.append(behaviour.astype(np.float32))
        hits = np.flatnonzero(solved)
        if self.solved_at is None and len(hits):
            first = int(hits[0])
            self.solved_at = start + first + 1  # 1-based, in evaluation order (decision 12)
            self.champion, self.champion_quality = kids[first], float(quality[first])
        if self.solved_at is None and n:
            best = int(np.argmax(quality))
            if quality[best] > self.champion_quality:
                self.champion, self.champion_quality = kids[best], float(quality[best])
        ids = np.arange(self.next_id, self.next_id + n, dtype=np.int64)
        self.next_id += n
        added = 0
        keep = np.flatnonzero(valid)
        if len(keep):
            objective = np.maximum(quality[keep] + s.objective_offset, s.objective_floor)
            self.archive.add(ids[keep, None].astype(np.float64), objective, descriptor[keep])
            for j in keep:
                self.elites[int(ids[j])] = Elite(kids[j], behaviour[j].copy(), float(quality[j]))
            alive = set(self.elite_ids().tolist())
            for gid in [g for g in self.elites if g not in alive]:  # replaced, or never entered
                del self.elites[gid]
            added = sum(int(i) in alive for i in ids)
            self.selection.observe(self.selection_state, behaviour[keep], self.rng)
        if self.solved_at is not None and s.stop_at_solution:
            self.stopped = True
        q = self.qd_stats()
        self.stats.append(MapElitesGeneration(
            generation=self.generation, evaluations=self.evaluations, batch=n, added=added, elites=q["elites"],
            coverage=q["coverage"], qd_score=q["qd_score"], objective_max=q["objective_max"],
            objective_mean=q["objective_mean"], best_quality=self.champion_quality,
            solved=self.solved_at is not None))
        self.generation += 1

    # ----------------------------------------------------------------------------------------------- results
    def positions(self) -> np.ndarray:
        """``(evaluations, d)`` float32 behaviours of every evaluation (empty unless ``record_behaviour``)."""
        if not self._behaviours:
            return np.zeros((0, len(self.settings.ranges)), np.float32)
        return np.concatenate(self._behaviours)

    def result(self) -> RunResult:
        """The run's outcome in the form every maze algorithm reports (``generations``: the
        :class:`MapElitesGeneration` rows)."""
        champion = self.champion if self.champion is not None else self.seed
        return RunResult(run_index=self.run_index, evaluations=self.evaluations, evaluations_to_solve=self.solved_at,
                         champion=champion, champion_quality=self.champion_quality, generations=list(self.stats),
                         positions=self.positions(), connections=champion.n_connections,
                         hidden_nodes=champion.n_hidden)


# --------------------------------------------------------------------------------------------- many runs
class MapElitesRuns:
    """Many MAP-Elites runs advanced together, one evaluator call per round for all their batches (the evaluator
    protocol of :mod:`ss_taichi.evo.lockstep`; the descriptor is the evaluation's behaviour).

    The interface of :class:`~ss_taichi.evo.lockstep.LockstepRuns`: ``step()``, ``run()``, ``results()``,
    ``progress()``, ``evaluations``, ``any_active``, ``initialised``, ``use_engine``, ``state_dict()`` /
    :meth:`from_state_dict`. Run ``i`` draws from ``SeedSequence(root_seed, spawn_key=(i,))``, so its result does
    not depend on which runs share its rounds.

    Args:
        params: a :class:`~ss_taichi.evo.params.SteadyStateParams` (a domain's subclass) with a MAP-Elites
            ``algorithm``.
        evaluator: ``evaluate(networks, run_index) -> Evaluation`` (not pickled; pass it to :meth:`from_state_dict`).
    """

    def __init__(self, params, evaluator, *, root_seed: int, n_runs: int | None = None,
                 run_indices: Sequence[int] | None = None, layout: Layout | None = None,
                 engine: str = "compiled") -> None:
        self.params = params.validate()
        if (n_runs is None) == (run_indices is None):
            raise ValueError("give exactly one of n_runs and run_indices")
        indices = list(range(n_runs)) if run_indices is None else [int(i) for i in run_indices]
        self.root_seed = int(root_seed)
        self.settings = MapElitesSettings.from_steady_state(self.params)
        self.layout = layout or Layout()
        seed = seed_genome(self.layout)
        self.runs = [MapElitesRun(self.settings, i, np.random.default_rng(np.random.SeedSequence(self.root_seed,
                                                                                                  spawn_key=(i,))),
                                  seed, engine=engine) for i in indices]
        self.evaluator = evaluator
        self.rounds = 0
        self.eval_seconds = 0.0
        self.total_seconds = 0.0

    def use_engine(self, name: str) -> None:
        """Make every run's births with the operators called ``name`` from now on (the same decisions)."""
        for run in self.runs:
            run.engine = ENGINES[name].name

    @property
    def initialised(self) -> bool:
        return self.rounds > 0

    @property
    def any_active(self) -> bool:
        return any(r.active for r in self.runs)

    @property
    def evaluations(self) -> int:
        return sum(r.evaluations for r in self.runs)

    def step(self) -> bool:
        """One round: every active run's batch, one evaluator call; returns whether any run is still active."""
        t0 = time.perf_counter()
        runs = [r for r in self.runs if r.active]
        if not runs:
            return False
        batches = [r.ask() for r in runs]
        genomes = [g for b in batches for g in b]
        owners = np.repeat(np.asarray([r.run_index for r in runs], np.int64), [len(b) for b in batches])
        t = time.perf_counter()
        ev = _as_callable(self.evaluator)(GenomeBatch(self.layout, genomes), owners)
        self.eval_seconds += time.perf_counter() - t
        ev = checked_evaluation(ev, len(genomes))
        start = 0
        for r, b in zip(runs, batches):
            sl = slice(start, start + len(b))
            r.tell(ev.behaviour[sl], ev.behaviour[sl], ev.quality[sl], ev.solved[sl])
            start += len(b)
        self.rounds += 1
        self.total_seconds += time.perf_counter() - t0
        return self.any_active

    def run(self, max_rounds: int | None = None, callback: Callable | None = None) -> list[RunResult]:
        """Step until every run has stopped (or ``max_rounds``); ``callback(self)`` after each round."""
        return run_rounds(self, max_rounds, callback)

    def results(self) -> list[RunResult]:
        return [r.result() for r in self.runs]

    def progress(self) -> dict[str, int]:
        """As :meth:`ss_taichi.evo.lockstep.LockstepRuns.progress`."""
        budget = self.params.max_evaluations
        return {"evaluations": self.evaluations,
                "left": sum(budget - r.evaluations for r in self.runs if r.active),
                "solved": sum(r.solved_at is not None for r in self.runs),
                "active": sum(bool(r.active) for r in self.runs), "runs": len(self.runs)}

    def qd_summary(self) -> dict[str, float]:
        """Means over the runs of the final grid's pyribs metrics: ``mean_qd_score``, ``mean_coverage``,
        ``mean_elites``."""
        stats = [r.qd_stats() for r in self.runs]
        return {"mean_qd_score": float(np.mean([s["qd_score"] for s in stats])) if stats else math.nan,
                "mean_coverage": float(np.mean([s["coverage"] for s in stats])) if stats else math.nan,
                "mean_elites": float(np.mean([s["elites"] for s in stats])) if stats else math.nan}

    # ---------------------------------------------------------------------------------------- checkpoints
    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["evaluator"] = None
        return state

    def state_dict(self) -> dict:
        """Everything needed to resume (grids, genomes, surprise models, random streams), as picklable data."""
        return {"version": STATE_VERSION, "map_elites": pickles.dumps(self)}

    @classmethod
    def from_state_dict(cls, state: dict, evaluator) -> MapElitesRuns:
        if state.get("version") != STATE_VERSION or "map_elites" not in state:
            raise ValueError(f"not a MAP-Elites checkpoint of version {STATE_VERSION}")
        obj = pickles.loads(state["map_elites"])
        obj.evaluator = evaluator
        return obj
