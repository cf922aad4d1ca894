"""Soft-robot evolution with CPPN-NEAT: os, ns, ss, nss and ns-ss (thesis §4.2, §5.2; Table A.5).

NumPy only: the simulator is injected as an *evaluator* ``evaluate(robots) -> (fitness (n,), behaviour (n, 2S))``
(:class:`ss_taichi.softbody.evaluate.RobotEvaluator` on Taichi). :class:`SoftSearch` advances many runs (any mix of
algorithms) generation by generation and evaluates every run's new individuals in **one** evaluator call.

=========  =================================================================  ==========================
name       score (maximised)                                                  thesis
=========  =================================================================  ==========================
``os``     displacement of the COM, start to end, in body lengths              §4.2.2, Fig. 4.11a
``ns``     novelty, n_NS = 10 nearest of archive ∪ population, Eq. 4.1        §4.2.2, Eq. 2.3
``ss``     surprise, k_SS = 15 trajectory clusters, h = 2, n_SS = 4, Eq. 4.1  §4.2.2, Eqs. 3.1–3.2
``nss``    λ·novelty + (1 − λ)·surprise, λ = 0.6                              §5.2.1, Eq. 3.3
``ns-ss``  NSGA-II on (novelty, surprise)                                     §5.2.1
=========  =================================================================  ==========================

The scorers are those of the maze work (:mod:`ss_taichi.evo.scorers`) with the behaviour metric ``trajectory``
(Eq. 4.1). os, ns, ss and nss select with generational NEAT (:mod:`ss_taichi.evo.generational`); ns-ss replaces
NEAT's speciated selection by NSGA-II's (μ + λ) survival (:mod:`ss_taichi.evo.nsga2`) with the same NEAT variation
operators. Generation protocol of the scorers (per run, after the generation's evaluation): generation 0 calls
``begin`` (the surprise model clusters generation 0), ``score`` and ``update_model(initial=True)`` (first archive
pass); generation t >= 1 calls ``score`` then ``update_model(initial=False)``. The surprise of generation t is
therefore measured against the linear prediction from the clusters of generations t−2 and t−1 (thesis §4.2.2);
generations 0 and 1 get random scores (Algorithm 2). A CPPN that decodes to no voxel is not simulated: its
trajectory is the start point repeated, its fitness 0, and its score the lowest possible, 0.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ss_taichi.errors import flag_of, require
from ss_taichi.evo import nsga2
from ss_taichi.evo.algorithms import MAP_ELITES
from ss_taichi.evo.engines import ENGINES
from ss_taichi.evo.generational import GenerationalNEAT, GenerationalParams, soft_neat_params
from ss_taichi.evo.neat import InnovationTracker, NeatParams, spawn_genome
from ss_taichi.evo.novelty import ArchiveParams
from ss_taichi.evo.params import validate_map_elites, validate_neat, validate_surprise_model
from ss_taichi.evo.scorers import (
    NoveltyScorer,
    NoveltySurpriseScorer,
    ObjectiveScorer,
    ScoreBatch,
    Scorer,
    SurpriseScorer,
)
from ss_taichi.softbody.cppn import (
    ActivationTable,
    cppn_seed_genome,
    decode,
    genome_to_dict,
    lattice_inputs,
    make_feed_forward,
)
from ss_taichi.softbody.robot import robot_to_dict

__all__ = ["SOFT_ALGORITHMS", "SoftSearchParams", "validate_soft", "SoftRun", "SoftSearch", "feature_bins",
           "feature_map", "explored_bins"]

SOFT_ALGORITHMS = ("os", "ns", "ss", "nss", "ns-ss")
BODY_LENGTHS = ("lattice", "bbox")


@dataclass(frozen=True)
class SoftSearchParams:
    """Every parameter of a soft-robot experiment (frozen; change with ``algorithms.apply_overrides``).

    Thesis sources in the comments; the decisions the thesis leaves open are described in
    ``docs/soft_evolution.md``.
    """

    algorithm: str = "ns-ss"
    resolution: int = 10                # lattice n × n × n, thesis 3..10
    population_size: int = 30           # Table A.5
    generations: int = 1000             # Table A.5 (generation 0 included)
    n_ns: int = 10                      # Table A.5 n_NS
    k_ss: int = 15                      # Table A.5 k_SS
    n_ss: int = 4                       # §4.2.2 text (Table A.5 lists "h 4": read as n_SS, see docs)
    history: int = 2                    # h, §4.2.2 text
    #: The surprise prediction model m (thesis §7.1.1; docs/algorithms.md decision 31): linear (the thesis'),
    #: quadratic (h >= 3) or ensemble (h >= 2); ss, nss and ns-ss.
    surprise_model: str = "linear"
    lam: float = 0.6                    # λ, Table A.5 / §5.2.1
    nss_normalise: str = "none"         # Eq. 3.3 is unnormalised
    archive_threshold: float = 20.0     # decision: 0.5 body lengths per sample × 40 samples (docs)
    archive_floor: float = 0.5
    archive_lower_after: int = 10
    archive_lower_factor: float = 0.95
    archive_raise_above: int = 4
    archive_raise_factor: float = 1.2
    kmeans_max_iter: int = 100
    bias_value: float = 1.0             # CPPN bias input (decision; Cheney used 0.3)
    body_length: str = "lattice"        # fitness normaliser: lattice side (thesis §4.2.3) or filled bounding box
    feature_every: int = 10             # §4.2.3: individuals of every 10th generation
    feature_bins: int = 27              # §4.2.3: 27 × 27 feature map
    dropoff_age: int = 15               # Table A.5
    elitism_min_size: int = 5           # Table A.5 smallest species size with elitism
    copy_champion: bool = True          # Table A.5 force copy generation champion
    #: MAP-Elites (``me``, ``ns-me``, ``ss-me``; ss_taichi.softbody.map_elites, docs/algorithms.md decisions
    #: 34-41): offspring per batch (None = population_size: a batch is a generation) and selection tournament size.
    me_batch: int | None = None
    me_tournament: int = 2
    neat: NeatParams = field(default_factory=soft_neat_params)

    @property
    def max_evaluations(self) -> int:
        """Budget of one run: ``generations * population_size`` evaluations (generation 0 included)."""
        return self.generations * self.population_size

    @property
    def archive(self) -> ArchiveParams:
        return ArchiveParams(self.archive_threshold, self.archive_floor, self.archive_lower_after,
                             self.archive_lower_factor, self.archive_raise_above, self.archive_raise_factor,
                             "trajectory")

    @property
    def loop(self) -> GenerationalParams:
        return GenerationalParams(self.population_size, self.dropoff_age, 0.01, self.elitism_min_size,
                                  self.copy_champion)


def validate_soft(p: SoftSearchParams) -> SoftSearchParams:
    """Raise :class:`InputError` (source = the flag) for out-of-range values; return ``p``."""
    need = require

    def integer(name: str, low: int) -> None:
        v = getattr(p, name)
        need(isinstance(v, int) and not isinstance(v, bool) and v >= low, name,
             f"must be an integer >= {low}, got {v!r}")

    known = SOFT_ALGORITHMS + MAP_ELITES
    need(p.algorithm in known, "algorithm", f"expected one of {', '.join(known)}, got {p.algorithm!r}")
    integer("resolution", 1)
    integer("population_size", 2)
    integer("generations", 1)
    integer("n_ns", 1)
    integer("k_ss", 1)
    integer("n_ss", 1)
    integer("history", 1)
    integer("kmeans_max_iter", 1)
    integer("feature_every", 1)
    integer("feature_bins", 1)
    integer("dropoff_age", 1)
    integer("elitism_min_size", 1)
    integer("archive_lower_after", 1)
    integer("archive_raise_above", 0)
    need(p.n_ss <= p.k_ss, "n_ss", f"must be <= k_ss ({p.k_ss})")
    need(p.k_ss <= p.population_size, "k_ss", f"must be <= {flag_of('population_size')} ({p.population_size})")
    validate_surprise_model(p, ("ss", "nss", "ns-ss"))
    need(0.0 <= p.lam <= 1.0, "lam", f"must be in [0, 1], got {p.lam!r}")
    need(p.nss_normalise in ("none", "running_max"), "nss_normalise",
         f"expected none or running_max, got {p.nss_normalise!r}")
    need(p.body_length in BODY_LENGTHS, "body_length", f"expected one of {', '.join(BODY_LENGTHS)}, "
         f"got {p.body_length!r}")
    need(isinstance(p.archive_threshold, (int, float)) and p.archive_threshold > 0, "archive_threshold",
         f"must be > 0, got {p.archive_threshold!r}")
    need(0 < p.archive_floor <= p.archive_threshold, "archive_floor",
         f"must be in (0, archive_threshold ({p.archive_threshold})], got {p.archive_floor!r}")
    need(0 < p.archive_lower_factor <= 1, "archive_lower_factor", f"must be in (0, 1], got {p.archive_lower_factor!r}")
    need(p.archive_raise_factor >= 1, "archive_raise_factor", f"must be >= 1, got {p.archive_raise_factor!r}")
    need(math.isfinite(p.bias_value), "bias_value", f"must be finite, got {p.bias_value!r}")
    need(p.neat.recur_only_prob == 0.0, "recur_only_prob", "must be 0: CPPNs are feed-forward")
    need(not p.neat.outputs_recurrent, "outputs_recurrent", "must be false for CPPNs")
    validate_map_elites(p)
    validate_neat(p.neat)
    return p


def feature_bins(filled: np.ndarray, stiff: np.ndarray, bins: int = 27) -> np.ndarray:
    """Feature-map bin ``(row = stiff, col = filled)`` of each individual (thesis §4.2.3, Fig. 4.16).

    Args:
        filled: ``(n,)`` fraction of the lattice's voxels that are filled, in [0, 1].
        stiff: ``(n,)`` fraction of the lattice's voxels that are passive stiff (blue), in [0, 1].
    Returns:
        ``(n, 2)`` int64 bin indices in ``0..bins-1`` (a fraction of 1 falls in the last bin).
    """
    f = np.minimum((np.asarray(filled) * bins).astype(np.int64), bins - 1)
    s = np.minimum((np.asarray(stiff) * bins).astype(np.int64), bins - 1)
    return np.stack([s, f], axis=1)


def feature_map(samples: list[dict], bins: int = 27) -> np.ndarray:
    """``(bins, bins)`` best fitness per feature-map bin (row = stiff fraction, column = filled fraction; NaN =
    empty) of the sampled individuals ``samples`` (records with ``filled``, ``stiff``, ``fitness``, ``valid``
    lists, as :class:`SoftRun` keeps every ``feature_every`` generations; thesis §4.2.3, Fig. 4.16)."""
    out = np.full((bins, bins), np.nan)
    for rec in samples:
        idx = feature_bins(np.asarray(rec["filled"]), np.asarray(rec["stiff"]), bins)
        for (r, c), f, v in zip(idx, rec["fitness"], rec["valid"]):
            if v and not out[r, c] >= f:
                out[r, c] = f
    return out


def explored_bins(filled: np.ndarray, stiff: np.ndarray, valid: np.ndarray | None = None, bins: int = 27) -> int:
    """Number of distinct feature-map bins holding at least one (valid) individual."""
    idx = feature_bins(filled, stiff, bins)
    if valid is not None:
        idx = idx[np.asarray(valid, bool)]
    return int(len({(int(a), int(b)) for a, b in idx}))


class SoftRun:
    """One evolutionary run (all its state is picklable; randomness only from its own generator).

    Use :meth:`ask` for the genomes to evaluate this generation, then :meth:`tell` with their results.
    """

    #: The champion's behaviour as ``(S, 2)`` ground-plane points (body lengths, start at the origin, rotated as the
    #: behaviour is); a class default so that runs pickled before it existed read as "not recorded".
    best_trajectory: np.ndarray | None = None
    #: the birth operators (:data:`~ss_taichi.evo.engines.ENGINES`; ``reference`` makes the same decisions); a
    #: class default for runs pickled before engines existed
    engine: str = "compiled"

    def use_engine(self, name: str) -> None:
        """Make births with the operators called ``name`` (:data:`~ss_taichi.evo.engines.ENGINES`)."""
        self.engine = ENGINES[name].name
        if self.neat is not None:
            self.neat.engine = self.engine

    def _start(self, params: SoftSearchParams, seed: np.random.SeedSequence, index: int) -> None:
        """The state every soft run starts with (this class and the MAP-Elites run): its stream from ``seed``,
        counters, records and the champion, none yet."""
        self.params = params
        self.index = index
        self.seed_entropy = seed.entropy
        self.seed_spawn_key = tuple(seed.spawn_key)
        self.rng = np.random.default_rng(seed)
        self.activations = ActivationTable()
        self.generation = 0
        self.evaluations = 0
        self.history: list[dict] = []
        self.behaviours: list[np.ndarray] = []
        self.features: list[dict] = []
        self.best_fitness = -math.inf
        self.best_robot: np.ndarray | None = None
        self.best_genome: dict | None = None
        self.best_generation = -1
        self._inputs = lattice_inputs(params.resolution, params.bias_value)

    def __init__(self, params: SoftSearchParams, seed: np.random.SeedSequence, index: int = 0) -> None:
        validate_soft(params)
        if params.algorithm in MAP_ELITES:
            raise ValueError(f"{params.algorithm} is run by ss_taichi.softbody.map_elites.SoftMapElitesRun "
                             "(SoftSearch(..., run_factory=soft_run), as SoftDomain.new_driver builds it)")
        self._start(params, seed, index)
        seed_genome = cppn_seed_genome()
        p = params
        if p.algorithm == "ns-ss":
            self.neat = None
            self.novelty = NoveltyScorer(k=p.n_ns, archive=p.archive)
            self.surprise = SurpriseScorer(k=p.k_ss, n=p.n_ss, h=p.history, metric="trajectory",
                                           max_iter=p.kmeans_max_iter, model=p.surprise_model)
            self.nov_state = self.novelty.new_state(2 * p.population_size)
            self.sur_state = self.surprise.new_state(2 * p.population_size)
            self.tracker = InnovationTracker.for_seed(seed_genome)
            self.parents: list = []
            self.parent_behaviour = np.zeros((0, 0))
            self.parent_fitness = np.zeros(0)
            self.parent_valid = np.zeros(0, bool)
            self.offspring = [spawn_genome(seed_genome, self.rng, p.neat.spawn_weight_range)
                              for _ in range(p.population_size)]
        else:
            self.neat = GenerationalNEAT(p.neat, p.loop, seed_genome, self.rng,
                                         on_new_genome=self._assign)
            self.scorer = self._scorer()
            self.state = self.scorer.new_state(p.population_size)

    # ------------------------------------------------------------------------------------------ set-up
    def _assign(self, genome) -> None:
        self.activations.assign(genome, self.rng)

    def _scorer(self) -> Scorer:
        p = self.params
        surprise = SurpriseScorer(k=p.k_ss, n=p.n_ss, h=p.history, metric="trajectory", max_iter=p.kmeans_max_iter,
                                  model=p.surprise_model)
        if p.algorithm == "os":
            # the fitness itself, floored at 0 (ObjectiveScorer: max(quality + offset, floor), quality = fitness)
            return ObjectiveScorer(offset=0.0, floor=0.0)
        if p.algorithm == "ns":
            return NoveltyScorer(k=p.n_ns, archive=p.archive)
        if p.algorithm == "ss":
            return surprise
        return NoveltySurpriseScorer(NoveltyScorer(k=p.n_ns, archive=p.archive), surprise, lam=p.lam,
                                     normalise=p.nss_normalise)

    @property
    def done(self) -> bool:
        return self.generation >= self.params.generations

    def ask(self) -> list:
        """The genomes to evaluate in this generation (``population_size`` of them), made feed-forward.

        Crossover and re-enabled links can close a cycle; :func:`~ss_taichi.softbody.cppn.make_feed_forward` disables
        the closing links in place here, before decoding (no random numbers are drawn, so doing it here rather than
        at birth gives the same runs, and a checkpoint taken before this rule existed resumes like a fresh run)."""
        genomes = self.offspring if self.neat is None else self.neat.population
        for g in genomes:
            make_feed_forward(g)
        return genomes

    def decode(self, genomes: list) -> list[np.ndarray]:
        """``(n, n, n)`` int8 lattices of ``genomes`` (all zeros for a CPPN without voxels)."""
        res = self.params.resolution
        return [decode(g, self.activations.names, res, self.params.bias_value, self._inputs) for g in genomes]

    # ---------------------------------------------------------------------------------------------- tell
    def _score(self, scorer: Scorer, state, population: np.ndarray, behaviour: np.ndarray,
               fitness: np.ndarray) -> np.ndarray:
        batch = ScoreBatch(slots=np.arange(len(behaviour)), behaviour=behaviour, quality=fitness,
                           population=population)
        return scorer.score([state], [batch], [self.rng], rescore=False)[0]

    def _update(self, scorer: Scorer, state, behaviour: np.ndarray) -> None:
        scorer.update_model([state], [behaviour], [self.rng], initial=self.generation == 0)

    def tell(self, genomes: list, robots: list[np.ndarray], fitness: np.ndarray, behaviour: np.ndarray) -> None:
        """Record the generation's results and breed the next one.

        Args:
            genomes: the list returned by :meth:`ask`.
            robots: their decoded lattices.
            fitness: ``(P,)`` displacement in body lengths (0 for empty robots).
            behaviour: ``(P, 2S)`` trajectories (zeros for empty robots).
        """
        fitness = np.asarray(fitness, np.float64)
        behaviour = np.asarray(behaviour, np.float64)
        valid = np.array([bool((r > 0).any()) for r in robots])
        self._record(genomes, robots, fitness, behaviour, valid)
        if self.neat is None:
            self._tell_nsga(genomes, fitness, behaviour, valid)
        else:
            if self.generation == 0:
                self.scorer.begin([self.state], [behaviour], [self.rng])
            scores = self._score(self.scorer, self.state, behaviour, behaviour, fitness)
            scores = np.where(valid & np.isfinite(scores), np.maximum(scores, 0.0), 0.0)
            self._update(self.scorer, self.state, behaviour)
            self.history[-1]["mean_score"] = float(scores.mean())
            self.neat.reproduce(scores)
            self.history[-1]["species"] = len(self.neat.species)
            self.history[-1]["compat_threshold"] = self.neat.threshold
            self.history[-1].update(self.scorer.stats(self.state))
        self.generation += 1

    def _tell_nsga(self, offspring: list, fitness: np.ndarray, behaviour: np.ndarray, valid: np.ndarray) -> None:
        p = self.params
        if self.generation == 0:
            self.surprise.begin([self.sur_state], [behaviour], [self.rng])
        pool = list(self.parents) + list(offspring)
        pool_b = behaviour if not self.parents else np.concatenate([self.parent_behaviour, behaviour])
        pool_f = fitness if not self.parents else np.concatenate([self.parent_fitness, fitness])
        pool_valid = valid if not self.parents else np.concatenate([self.parent_valid, valid])
        nov = self._score(self.novelty, self.nov_state, pool_b, pool_b, pool_f)
        sur = self._score(self.surprise, self.sur_state, pool_b, pool_b, pool_f)
        objectives = np.where(pool_valid[:, None], np.column_stack([nov, sur]), -1.0)  # empty robots: dominated
        keep = nsga2.survival(objectives, p.population_size, self.rng) if self.parents else np.arange(len(pool))
        self.parents = [pool[i] for i in keep]
        self.parent_behaviour, self.parent_fitness = pool_b[keep], pool_f[keep]
        self.parent_valid = pool_valid[keep]
        self._update(self.novelty, self.nov_state, behaviour)          # archive: the newly evaluated individuals
        self._update(self.surprise, self.sur_state, self.parent_behaviour)  # clusters: the surviving generation
        self.history[-1].update(mean_novelty=float(nov.mean()), mean_surprise=float(sur.mean()),
                                **self.novelty.stats(self.nov_state))
        rank, crowd = nsga2.rank_and_crowding(objectives[keep])
        self.tracker.clear()
        winners = nsga2.tournament(rank, crowd, 2 * p.population_size, self.rng)
        children = []
        ops = ENGINES[self.engine]
        for j in range(p.population_size):
            mom, dad = self.parents[int(winners[2 * j])], self.parents[int(winners[2 * j + 1])]
            if self.rng.random() < p.neat.mutate_only_prob:
                child = mom.copy()
                ops.mutate(child, self.tracker, self.rng, p.neat)
            else:
                child = ops.crossover(mom, dad, self.rng, average=self.rng.random() < p.neat.mate_multipoint_avg_prob)
                if self.rng.random() >= p.neat.mate_only_prob or mom is dad:
                    ops.mutate(child, self.tracker, self.rng, p.neat)
            self.activations.assign(child, self.rng)
            children.append(child)
        self.offspring = children

    def _record(self, genomes, robots, fitness, behaviour, valid) -> None:
        p = self.params
        self.evaluations += len(genomes)
        best = int(np.argmax(fitness))
        if fitness[best] > self.best_fitness:
            self.best_fitness = float(fitness[best])
            self.best_robot = robots[best].copy()
            self.best_genome = genome_to_dict(genomes[best], self.activations.of(genomes[best]))
            self.best_generation = self.generation
            self.best_trajectory = behaviour[best].reshape(-1, 2).copy()  # (S, 2) body lengths, for Table 4.5
        self.history.append({"generation": self.generation, "best_fitness": float(fitness.max()),
                             "mean_fitness": float(fitness.mean()), "best_so_far": self.best_fitness,
                             "empty": int((~valid).sum())})
        self.behaviours.append(behaviour.astype(np.float32))
        if self.generation % p.feature_every == 0:
            n = p.resolution ** 3
            self.features.append({
                "generation": self.generation,
                "filled": [float((r > 0).sum() / n) for r in robots],
                "stiff": [float((r == 2).sum() / n) for r in robots],
                "fitness": [float(f) for f in fitness],
                "valid": [bool(v) for v in valid],
            })

    # -------------------------------------------------------------------------------------------- results
    def explored_bins(self) -> int:
        """Distinct 27 × 27 feature-map bins of the sampled individuals (every ``feature_every`` generations)."""
        filled = np.concatenate([f["filled"] for f in self.features]) if self.features else np.zeros(0)
        stiff = np.concatenate([f["stiff"] for f in self.features]) if self.features else np.zeros(0)
        valid = np.concatenate([f["valid"] for f in self.features]) if self.features else np.zeros(0, bool)
        return explored_bins(filled, stiff, valid, self.params.feature_bins)

    def feature_map(self) -> np.ndarray:
        """``(bins, bins)`` best fitness per bin (row = stiff fraction, column = filled fraction; NaN = empty)."""
        return feature_map(self.features, self.params.feature_bins)

    def outputs(self) -> dict:
        """What ``run soft`` keeps of a run, as plain (JSON-able) data.

        Keys: ``history`` (one dict per generation: ``generation``, ``best_fitness``, ``mean_fitness``,
        ``best_so_far``, ``empty`` and the scorer's statistics), ``features`` (``{bins, samples, explored_bins}``,
        the feature-map samples of every ``feature_every``-th generation), ``champion`` (the fittest robot as an
        ``ss_taichi.robot/1`` document) and ``champion_cppn`` (its ``ss_taichi.cppn/1`` genome); both champions
        are ``None`` when no robot of the run had a voxel; ``champion_trajectory`` (its ``(S, 2)`` behaviour as
        nested lists, or ``None``).
        """
        found = self.best_robot is not None and bool((self.best_robot > 0).any())
        return {"history": self.history,
                "features": {"bins": self.params.feature_bins, "samples": self.features,
                             "explored_bins": self.explored_bins()},
                "champion": robot_to_dict(self.best_robot) if found else None,
                "champion_cppn": self.best_genome if found else None,
                "champion_trajectory": (self.best_trajectory.tolist()
                                        if found and self.best_trajectory is not None else None)}

    def summary(self) -> dict:
        return {"run": self.index, "algorithm": self.params.algorithm, "generations": self.generation,
                "evaluations": self.evaluations, "best_fitness": self.best_fitness,
                "best_generation": self.best_generation, "explored_bins": self.explored_bins(),
                "explored_fraction": self.explored_bins() / self.params.feature_bins ** 2}


class SoftSearch:
    """Many soft-robot runs advanced together; each generation is one evaluator call for all of them.

    Args:
        params_list: one :class:`SoftSearchParams` per run (algorithms may differ; resolutions may differ).
        root_seed: the experiment's root seed; run ``i`` uses ``SeedSequence(root_seed, spawn_key=(i,))``
            (= ``SeedSequence(root_seed).spawn(n)[i]``).
        run_indices: the index ``i`` of each run (default ``0 … n-1``), so that a subset of the runs of a
            seed (a batch of ``run experiment``) gets the same streams as in one search of all of them.
        cache_size: lattices whose results are remembered (the simulation is deterministic and independent of
            the batch, so an identical lattice, e.g. a copied champion or a mutant whose weights changed no
            voxel, is not simulated again; Cheney's code caches phenotypes the same way). 0 disables it.
        engine: the birth operators (:data:`~ss_taichi.evo.engines.ENGINES`: ``compiled`` or ``reference``,
            the same decisions).
        run_factory: ``(params, seed sequence, index) -> run`` (default :class:`SoftRun`;
            ``ss_taichi.softbody.map_elites.soft_run`` also builds the MAP-Elites runs).
    """

    def __init__(self, params_list: list[SoftSearchParams], root_seed: int, *, run_indices: list[int] | None = None,
                 cache_size: int = 20000, engine: str = "compiled", run_factory=None) -> None:
        self.root_seed = int(root_seed)
        indices = list(range(len(params_list))) if run_indices is None else [int(i) for i in run_indices]
        if len(indices) != len(params_list) or len(set(indices)) != len(indices):
            raise ValueError(f"run_indices {run_indices!r} must be {len(params_list)} distinct indices")
        make = SoftRun if run_factory is None else run_factory
        self.runs = [make(p, np.random.SeedSequence(self.root_seed, spawn_key=(i,)), i)
                     for p, i in zip(params_list, indices)]
        self.use_engine(engine)
        self.wall_simulation = 0.0
        self.wall_total = 0.0
        self.cache_size = cache_size
        self._cache: dict[bytes, tuple[float, np.ndarray]] = {}
        self.simulated = 0

    def use_engine(self, name: str) -> None:
        """Make every run's births with the operators called ``name`` from now on (the same decisions)."""
        for run in self.runs:
            run.use_engine(name)

    @property
    def done(self) -> bool:
        return all(r.done for r in self.runs)

    @property
    def evaluations(self) -> int:
        return sum(r.evaluations for r in self.runs)

    def step(self, evaluate) -> int:
        """Advance every unfinished run by one generation; returns the number of robots simulated.

        ``evaluate(robots)`` receives the non-empty lattices of all runs (possibly none) and returns
        ``(fitness (n,), behaviour (n, 2S))``.
        """
        t0 = time.perf_counter()
        active = [r for r in self.runs if not r.done]
        asked = [(r, r.ask()) for r in active]
        decoded = [r.decode(g) for r, g in asked]
        keys = [[_lattice_key(robot) for robot in robots] for robots in decoded]
        todo: dict[bytes, np.ndarray] = {}
        for robots, ks in zip(decoded, keys):
            for robot, key in zip(robots, ks):
                if key is not None and key not in self._cache and key not in todo:
                    todo[key] = robot
        ts = time.perf_counter()
        fit_new, beh_new = evaluate(list(todo.values()))
        self.wall_simulation += time.perf_counter() - ts
        self.simulated += len(todo)
        fresh = {key: (float(f), b) for key, f, b in zip(todo, fit_new, beh_new)}
        width = beh_new.shape[1]
        for (run, genomes), robots, ks in zip(asked, decoded, keys):
            n = len(robots)
            fitness, behaviour = np.zeros(n), np.zeros((n, width))
            for j, key in enumerate(ks):
                if key is not None:
                    fitness[j], behaviour[j] = fresh[key] if key in fresh else self._cache[key]
            run.tell(genomes, robots, fitness, behaviour)
        if self.cache_size > 0:
            self._cache.update(fresh)
            while len(self._cache) > self.cache_size:  # oldest first (dicts keep insertion order)
                self._cache.pop(next(iter(self._cache)))
        self.wall_total += time.perf_counter() - t0
        return len(todo)


def _lattice_key(robot: np.ndarray) -> bytes | None:
    """Cache key of a lattice (shape and materials); ``None`` for an empty lattice (never simulated)."""
    if not (robot > 0).any():
        return None
    return bytes(robot.shape) + np.ascontiguousarray(robot, np.int8).tobytes()
