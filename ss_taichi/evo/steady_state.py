"""Steady-state NEAT (rtNEAT) for one run, split into phases so that many runs can be lock-stepped.

Follows maze-domain.md §7.2–§7.4 (the benchmark's real-time loop): roulette over species averages, uniform
parents from the top 40 %, one offspring per birth, removal of the lowest fitness ÷ species size (newborn
eligible), compatibility threshold ±0.1 toward 16 species every 12 births (floor 0.3), re-scoring and
re-speciation every 12 births, model/archive update every population-size births. Who breeds and who is removed
is the run's replacement policy (:mod:`ss_taichi.evo.replacement`), which uses the public methods here
(:meth:`SteadyStateRun.choose_species`, :meth:`~SteadyStateRun.reproduce_one`, :meth:`~SteadyStateRun.breed`,
:meth:`~SteadyStateRun.remove`, :meth:`~SteadyStateRun.remove_worst`, ``estimate``).

The run is three concepts in three modules: the population store (:mod:`ss_taichi.evo.population`), speciation
(:mod:`ss_taichi.evo.speciation`) and this loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ss_taichi.evo.algorithms import build_policy
from ss_taichi.evo.engines import ENGINES
from ss_taichi.evo.neat import Genome, InnovationTracker, Layout, seed_genome, spawn_genome
from ss_taichi.evo.params import SteadyStateParams
from ss_taichi.evo.population import PopulationStore
from ss_taichi.evo.replacement import ReplacementPolicy, SpeciesReplacement
from ss_taichi.evo.scorers import Scorer
from ss_taichi.evo.speciation import MATE_OTHER_SPECIES, MUTATE_ONLY, Speciation, Species

__all__ = ["Child", "GenerationStats", "RunResult", "SteadyStateRun"]


def _distances_to_qualities(state: dict, names: dict[str, str]) -> None:
    """Convert a pickled state from before qualities (when runs kept the maze's goal distances, quality = minus
    the distance, exactly) in place: ``names`` maps the old attribute to the new one."""
    for old, new in names.items():
        if old in state:
            state[new] = -state.pop(old)


@dataclass
class Child:
    """An offspring waiting for evaluation (its network is compiled by the driver)."""

    genome: Genome


@dataclass
class GenerationStats:
    """One row of the per-generation log (recorded at every multiple of ``P`` births and at the end)."""

    births: int
    evaluations: int
    best_quality: float         # best (largest) quality over all evaluations so far
    population_best_quality: float
    mean_score: float
    n_species: int
    compat_threshold: float
    archive_size: float = float("nan")
    mean_connections: float = float("nan")
    mean_hidden: float = float("nan")

    def __setstate__(self, state: dict) -> None:
        _distances_to_qualities(state, {"best_distance": "best_quality",
                                        "population_best_distance": "population_best_quality"})
        self.__dict__.update(state)


@dataclass
class RunResult:
    """Per-run outcome.

    Attributes:
        run_index: index of the run (its seed is ``SeedSequence(root, spawn_key=(run_index,))``).
        evaluations: evaluations performed.
        evaluations_to_solve: evaluations up to and including the first solver, or ``None``.
        champion: the first solver's genome, else the genome of the highest quality seen.
        champion_quality: its quality (the domain's maximised measure, e.g. minus the maze's goal distance).
        generations: per-generation statistics.
        positions: ``(evaluations, 2)`` float32 final positions of every evaluation (empty if not recorded).
        connections, hidden_nodes: champion complexity (enabled links, hidden nodes).
    """

    run_index: int
    evaluations: int
    evaluations_to_solve: int | None
    champion: Genome
    champion_quality: float
    generations: list[GenerationStats]
    positions: np.ndarray
    connections: int
    hidden_nodes: int


class SteadyStateRun(PopulationStore, Speciation):
    """One rtNEAT run, split into phases so that a driver can lock-step many runs
    (:class:`ss_taichi.evo.lockstep.LockstepRuns` does this; see its ``_initial_*`` / ``_round_*`` phases).

    Order of calls: ``initial_genomes()`` → evaluate → ``record_evaluations`` → scorer ``begin`` / score /
    ``update_model(initial=True)`` → ``finish_initial()``. Then per birth ``n``: the batched events
    (:meth:`needs_model_update`, :meth:`needs_rescore`, :meth:`adjust_and_respeciate`), ``propose(B)`` → evaluate
    → for each child ``place`` → ``record_evaluations`` → score → ``insert``.

    Attributes (``C`` = capacity = population + offspring per step):
        genomes: ``C`` slots (``None`` = free); ``order`` lists the occupied slots in population order.
        behaviour: ``(C, 2)`` final positions (``inf`` for free slots); ``quality`` (the evaluation's, ``-inf`` for
            free slots), ``fitness`` (the score that selection uses): ``(C,)``.
        species: species in creation order; ``spid``: ``(C,)`` species id of each slot.
        compat: ``(C, C)`` cached compatibilities (NaN = not computed yet).
        objectives: ``(C, m)`` objective vectors of multi-objective scorers (``m = scorer.n_objectives``; unused,
            ``(C, 1)``, for single scores); ``fitness`` then holds the policy's NEAT fitness (species breeding:
            the crowded-comparison scalar, refreshed before each breeding and log row,
            :meth:`~ss_taichi.evo.replacement.ParetoReplacement.refresh_fitness`; tournament breeding: the first
            objective, logs only).
        policy: who breeds and who is removed (:mod:`ss_taichi.evo.replacement`; default from the algorithm,
            :func:`~ss_taichi.evo.algorithms.build_policy`); ``policy_state`` its per-run cache.
        engine: the birth operators' implementation, a name of :data:`~ss_taichi.evo.engines.ENGINES`
            (``compiled``, the default, or ``reference``: the same decisions).
    """

    #: a class default, so that runs pickled before engines existed read as compiled (the same decisions)
    engine: str = "compiled"

    def __init__(self, params: SteadyStateParams, scorer: Scorer, run_index: int, seed_sequence: np.random.SeedSequence,
                 layout: Layout | None = None, policy: ReplacementPolicy | None = None, engine: str = "compiled") -> None:
        self.params = params
        self.engine = ENGINES[engine].name
        self.neat = params.neat
        self.scorer = scorer
        self.run_index = int(run_index)
        self.rng = np.random.default_rng(seed_sequence)
        self.layout = layout or Layout()
        p = params.population_size
        self.capacity = cap = p + params.offspring_per_step
        self.genomes: list[Genome | None] = [None] * cap
        self.behaviour = np.full((cap, 2), np.inf)  # free slots are infinitely far (novelty k-NN)
        self.quality = np.full(cap, -np.inf)
        self.fitness = np.zeros(cap)
        self.objectives = np.zeros((cap, max(1, int(getattr(scorer, "n_objectives", 1)))))
        self.spid = np.full(cap, -1, np.int64)
        self.order: list[int] = []
        self.alive = np.zeros(cap, bool)  # slot is in ``order``
        self.stamp = np.zeros(cap, np.int64)  # insertion counter: ``order`` is sorted by it
        self._next_stamp = 0
        self.free: list[int] = list(range(cap - 1, -1, -1))
        self.species: list[Species] = []
        self.sp_by_id: dict[int, Species] = {}
        self.last_species_id = 0
        self.sp_size = np.zeros(64)  # species id -> member count (vectorised remove_worst)
        self.compat = np.full((cap, cap), np.nan)
        self._gene_innov = None
        self.compat_threshold = float(self.neat.compat_threshold)
        seed = seed_genome(self.layout)
        self.seed = seed
        self.tracker = InnovationTracker.for_seed(seed)
        self.scorer_state = scorer.new_state(cap)
        self.births = 0
        self.evaluations = 0
        self.solved_at: int | None = None
        self.stopped = False
        self.champion: Genome | None = None
        self.champion_quality = -np.inf
        self.best_quality = -np.inf
        self.stats: list[GenerationStats] = []
        self._positions = np.zeros((0, 2), np.float32)
        self._recent = np.zeros((p, 2))  # ring buffer: behaviours of the last P evaluations (recent_births)
        self.policy = policy if policy is not None else build_policy(params)
        self.policy_state = self.policy.new_state(self)

    def __setstate__(self, state: dict) -> None:
        _distances_to_qualities(state, {"distance": "quality", "champion_distance": "champion_quality",
                                        "best_distance": "best_quality"})
        self.__dict__.update(state)
        if "policy" not in state:  # checkpoint of an earlier version: rtNEAT
            self.policy = SpeciesReplacement()
            self.policy_state = None
            self.objectives = np.zeros((self.capacity, 1))
        if "alive" not in state:  # checkpoint of an earlier version: derive the slot flags from ``order``
            self.alive = np.zeros(self.capacity, bool)
            self.alive[self.order] = True
            self.stamp = np.zeros(self.capacity, np.int64)
            self.stamp[self.order] = np.arange(len(self.order))
            self._next_stamp = len(self.order)
        if "_recent" not in state:  # checkpoint of an earlier version (the model then clustered the population)
            self._recent = np.zeros((self.params.population_size, 2))
        self._gene_innov = None
        self._ensure_dense()

    def respeciate(self) -> None:
        """:meth:`Speciation.respeciate`, by this run's engine (the same outcome)."""
        ENGINES[self.engine].respeciate(self)

    def _species_average(self, fitness: np.ndarray, members: list[int]) -> float:
        """:meth:`Speciation.estimate`'s average, by this run's engine (the same value, bit for bit)."""
        return ENGINES[self.engine].species_average(fitness, members)

    # -------------------------------------------------------------------------------- initialisation
    def initial_networks(self) -> list:
        """Spawn and speciate ``P`` randomised seed genomes (§7.2 steps 1–2); return their networks."""
        return [g.to_network() for g in self.initial_genomes()]

    def initial_genomes(self) -> list[Genome]:
        """Spawn and speciate ``P`` randomised seed genomes (§7.2 steps 1–2); return them in population order."""
        out = []
        for _ in range(self.params.population_size):
            s = self.spawn_slot()
            self.join(s, self.first_match(s) or self.new_species())
            out.append(self.genomes[s])
        return out

    def spawn_slot(self, invalidate: bool = True) -> int:
        """One randomised seed genome (§7.2 step 1) put into a slot (see :meth:`take_slot`); returns the slot."""
        return self.take_slot(spawn_genome(self.seed, self.rng, self.neat.spawn_weight_range), invalidate)

    def finish_initial(self) -> None:
        """§7.2 step 5: rank each species' members by fitness and compute the averages; first log row (a policy
        that derives the fitness from the scores refreshes it first, :meth:`ReplacementPolicy.refresh_fitness`)."""
        self.policy.refresh_fitness(self)
        for sp in self.species:
            self.rank_species(sp)
            self.estimate(sp)
        if self.solved_at is not None and self.params.stops_at_solution:
            self.stopped = True
        self.log_generation()

    # ------------------------------------------------------------------------------------ events
    def needs_model_update(self, n: int) -> bool:
        return n % self.params.population_size == 0

    def needs_rescore(self, n: int) -> bool:
        return n % self.neat.compat_period == 0

    # ---------------------------------------------------------------------------------- reproduction
    def choose_species(self) -> Species:
        """Roulette wheel on species averages (``choose_parent_species``; averages may be stale, §7.3)."""
        species = self.species
        total = 0.0
        for sp in species:
            total += sp.average
        marble = self.rng.random() * total
        spin = species[0].average
        k = 0
        while spin < marble and k + 1 < len(species):  # the original's spin loop
            k += 1
            spin += species[k].average
        return species[k]

    def reproduce_one(self, sp: Species) -> Genome:
        """``Species::reproduce_one`` (maze-domain.md §7.4)."""
        p = self.neat
        rng = self.rng
        ops = ENGINES[self.engine]
        ranked, kind, mom, dad, average = ops.pick_parents(sp.members, self.fitness, rng, p)
        sp.members = ranked.tolist()  # Species::rank: the fittest member represents the species from now on
        if kind == MUTATE_ONLY:
            return ops.mutated_copy(self.genomes[mom], self.tracker, rng, p)
        if kind == MATE_OTHER_SPECIES:
            other = sp
            tries = 0
            while other is sp and tries < 5:
                mult = min(rng.standard_normal() / 4.0, 1.0)
                idx = int(np.floor(mult * (len(self.species) - 1.0) + 0.5))
                other = self.species[min(max(idx, 0), len(self.species) - 1)]
                tries += 1
            dad = other.members[0]
            average = not (rng.random() < p.mate_multipoint_prob)
        return ops.mate(self.genomes[mom], self.genomes[dad], self.tracker, rng, p, average=average,
                        identical=mom == dad)

    def propose(self, count: int) -> list[Child]:
        """Produce ``count`` offspring from the current state (§7.3 steps 3–4)."""
        reset = self.neat.innovation_reset_births
        kids = []
        for k in range(count):
            if reset and (self.births + k) % reset == 0:
                self.tracker.clear()
            kids.append(Child(self.policy.breed(self)))
        return kids

    def breed(self, mom: int, dad: int) -> Genome:
        """One offspring of the parents in slots ``mom`` and ``dad`` (chosen by a policy), with rtNEAT's operator
        probabilities: mutation only with ``mutate_only_prob`` (of ``mom``); else crossover (multipoint with
        ``mate_multipoint_prob``, else averaging), then mutation unless ``mate_only_prob`` says mating only (always
        mutated when both parents are identical)."""
        p = self.neat
        rng = self.rng
        gm, gd = self.genomes[mom], self.genomes[dad]
        ops = ENGINES[self.engine]
        if mom == dad or rng.random() < p.mutate_only_prob:
            return ops.mutated_copy(gm, self.tracker, rng, p)
        average = not (rng.random() < p.mate_multipoint_prob)
        return ops.mate(gm, gd, self.tracker, rng, p, average=average)

    def place(self, child: Child) -> int:
        """Add the offspring to the population and to the first compatible species (or a new one)."""
        s = self.take_slot(child.genome)
        sp = self.first_match(s) or self.new_species()
        self.join(s, sp)
        return s

    def insert(self, slot: int) -> None:
        """After the offspring was evaluated and scored: re-estimate its species, stop or remove the worst.

        The average only depends on the species' own members, so when the worst is removed it is computed after
        the removal, once, and skipped when ``remove_worst`` already re-estimated that same species.
        """
        self.births += 1
        if self.solved_at is not None and self.params.stops_at_solution:
            self.stopped = True
            self.estimate(self.sp_by_id[int(self.spid[slot])])
            return
        self.policy.insert(self, slot)

    def remove_worst(self) -> Species:
        """Remove the organism with the lowest fitness ÷ species size; ties go to the earliest (§7.3 step 7).

        The victim is chosen by the run's engine (:func:`~ss_taichi.evo.population.worst_slot`, or its compiled twin). Returns the victim's
        species (re-estimated, or dropped if it became empty).
        """
        return self.remove(ENGINES[self.engine].worst_slot(self.fitness, self.sp_size, self.spid, self.alive,
                                                           self.stamp))

    def remove(self, victim: int) -> Species:
        """Remove the organism in slot ``victim``; returns its species (re-estimated, or dropped if emptied)."""
        sp = self.sp_by_id[int(self.spid[victim])]
        self.leave(victim, sp)
        if sp.members:
            self.estimate(sp)
        else:
            self.drop_species(sp)
        self.order.remove(victim)
        self.alive[victim] = False
        self.spid[victim] = -1
        self.genomes[victim] = None
        self.behaviour[victim] = np.inf
        self.free.append(victim)
        return sp

    # -------------------------------------------------------------------------------------- logging
    def log_generation(self) -> None:
        self.policy.refresh_fitness(self)  # mean_score: the fitness selection uses (a no-op unless derived)
        order = self.order
        conns = [self.genomes[s].n_connections for s in order]
        hid = [self.genomes[s].n_hidden for s in order]
        st = self.scorer.stats(self.scorer_state)
        self.stats.append(GenerationStats(
            births=self.births, evaluations=self.evaluations, best_quality=float(self.best_quality),
            population_best_quality=float(self.quality[order].max()),
            mean_score=float(self.fitness[order].mean()), n_species=len(self.species),
            compat_threshold=self.compat_threshold, archive_size=st.get("archive_size", float("nan")),
            mean_connections=float(np.mean(conns)), mean_hidden=float(np.mean(hid))))

    @property
    def budget_left(self) -> int:
        return self.params.max_evaluations - self.evaluations

    @property
    def active(self) -> bool:
        return not self.stopped and self.budget_left > 0

    def result(self) -> RunResult:
        champ = self.champion if self.champion is not None else self.genomes[self.order[0]]
        pos = self._positions[: self.evaluations].copy() if self.params.record_positions else np.zeros((0, 2))
        return RunResult(self.run_index, self.evaluations, self.solved_at, champ, float(self.champion_quality),
                         list(self.stats), pos, champ.n_connections, champ.n_hidden)
