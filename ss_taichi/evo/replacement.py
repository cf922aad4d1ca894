"""The replacement policies of the steady-state loop: who breeds and who is removed.

Multi-objective algorithms (NS-SS, NS-LC, SS-LC, NSS-LC, NS-SS-LC, SSA-LC; thesis §3.3, Fig. 3.2, §5.1.1, §6.1.1)
run the same steady-state NEAT loop as the single-score ones (:mod:`ss_taichi.evo.steady_state`); only *who breeds* and
*who is removed* change. That choice is a :class:`ReplacementPolicy` picked by the algorithm
(:data:`ss_taichi.evo.algorithms.REGISTRY`):

* :class:`SpeciesReplacement` -- rtNEAT (maze-domain.md §7.3): roulette over species averages, removal of the
  lowest fitness / species size.
* :class:`ParetoReplacement` -- steady-state NSGA-II (Deb et al. 2002; Li et al. 2017): after each birth the
  population plus the offspring is sorted into non-dominated fronts and the worst individual -- last front,
  smallest crowding distance -- is removed, which is the offspring itself when it is the worst ("replaced if the
  offspring is better"). ``survival="nsga3"`` removes the individual that pymoo's NSGA-III reference-direction
  survival drops instead (thesis §7.1.3). Parents (``breeding``, docs/algorithms.md decisions 19 and 30): by
  default rtNEAT's, as :class:`SpeciesReplacement` chooses them, on a NEAT fitness that orders individuals as
  NSGA-II's crowded comparison does (:func:`~ss_taichi.evo.nsga2.crowded_fitness`: the thesis' steady-state NEAT
  loop with NSGA-II's ranking, §5.1.1, §6.1.1, Appendix A.1); ``"tournament"``: two binary tournaments on
  (rank, crowding distance) over the whole population.

Ranks and crowding distances come from :mod:`ss_taichi.evo.nsga2` (the pymoo boundary, where the maximised scores
are negated).

Fronts after an insertion: the removed individual is in the last front, so it dominates nobody and the ranks of
the others do not change; the ranks of ``P + 1`` individuals are therefore recomputed once per birth (a full sort,
≈ 0.1 ms at P = 250, the same fronts Li et al.'s ENLU update produces) and crowding distances are computed per front
only when needed (a tournament between equal ranks, or the removal); with species breeding the NEAT fitness of the
whole population is recomputed (all fronts' crowding distances in one pass,
:func:`~ss_taichi.evo.nsga2.crowding_by_front`) once before each breeding that follows a change of scores or
population.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ss_taichi.evo.nsga2 import binary_tournament, pareto_ranks

if TYPE_CHECKING:  # pragma: no cover
    from ss_taichi.evo.neat import Genome
    from ss_taichi.evo.steady_state import SteadyStateRun

__all__ = [
    "ReplacementPolicy",
    "SpeciesReplacement",
    "ParetoReplacement",
    "SURVIVALS",
    "TIE_BREAKS",
    "BREEDINGS",
]

SURVIVALS = ("nsga2", "nsga3")
#: Who is removed when several last-front individuals share the smallest crowding distance.
TIE_BREAKS = ("newborn", "oldest")
#: Who breeds under the Pareto replacement (docs/algorithms.md decisions 19 and 30): "species" = rtNEAT's species
#: roulette and in-species reproduction on the crowded-comparison fitness; "tournament" = binary tournaments.
BREEDINGS = ("species", "tournament")


class ReplacementPolicy:
    """Who breeds and who is removed in a :class:`~ss_taichi.evo.steady_state.SteadyStateRun` (stateless; per-run state
    is created by :meth:`new_state` and kept in ``run.policy_state``)."""

    name = ""

    def new_state(self, run: SteadyStateRun) -> Any:
        return None

    def scores_changed(self, run: SteadyStateRun) -> None:
        """Some scores of ``run`` were (re)set: derived rankings are stale."""

    def refresh_fitness(self, run: SteadyStateRun) -> None:
        """Bring ``run.fitness`` (and the species averages) up to date where the policy derives the NEAT fitness
        from the scores; nothing for policies whose fitness is the score itself. The loop calls it before rtNEAT
        reads the fitness outside breeding (the initial ranking of the species, the generation log)."""

    def breed(self, run: SteadyStateRun) -> Genome:
        """One offspring genome of ``run``."""
        raise NotImplementedError

    def insert(self, run: SteadyStateRun, slot: int) -> None:
        """The evaluated, scored offspring in ``slot`` joins: remove the worst (possibly the offspring)."""
        raise NotImplementedError


class SpeciesReplacement(ReplacementPolicy):
    """rtNEAT (maze-domain.md §7.3): species roulette breeding, removal of the lowest fitness / species size."""

    name = "rtneat"

    def breed(self, run):
        return run.reproduce_one(run.choose_species())

    def insert(self, run, slot):
        sp = run.sp_by_id[int(run.spid[slot])]
        if run.remove_worst() is not sp:
            run.estimate(sp)


class _ParetoState:
    """Per-run cache: ranks of the alive slots, the crowding distances of the fronts computed so far, and whether
    ``run.fitness`` holds the crowded-comparison fitness of the current scores and population (species breeding)."""

    #: a class default, so that states pickled before species breeding existed read as stale
    fitness_valid = False

    def __init__(self, capacity: int, survival: str, n_obj: int, partitions: int) -> None:
        self.rank = np.zeros(capacity, np.int64)
        self.valid = False
        self.fitness_valid = False
        self.crowd: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # rank -> (slots, crowding)
        self.nsga3 = None
        if survival == "nsga3":
            from pymoo.algorithms.moo.nsga3 import ReferenceDirectionSurvival  # noqa: PLC0415
            from pymoo.util.ref_dirs import get_reference_directions  # noqa: PLC0415

            ref = get_reference_directions("das-dennis", n_obj, n_partitions=partitions)
            self.nsga3 = ReferenceDirectionSurvival(ref)  # keeps the ideal / nadir estimates of the run


class ParetoReplacement(ReplacementPolicy):
    """Steady-state NSGA-II / NSGA-III replacement on the run's ``(C, m)`` objective vectors (module docstring).

    Args:
        survival: ``"nsga2"`` (last front, smallest crowding distance) or ``"nsga3"`` (pymoo's reference-direction
            survival of ``P`` out of ``P + 1``).
        tie_break: among equally worst individuals remove the ``"newborn"`` if it is one of them (an offspring
            only replaces an individual it beats), else the oldest; ``"oldest"`` always removes the oldest.
        nsga3_partitions: Das-Dennis partitions of the NSGA-III reference directions.
        breeding: who breeds (:data:`BREEDINGS`; docs/algorithms.md decision 30). ``"species"``: every
            individual's NEAT fitness (``run.fitness``, which the species roulette, the in-species ranking and the
            species averages read) is :func:`~ss_taichi.evo.nsga2.crowded_fitness` of its front and crowding
            distance (NSGA-III: of its front only), refreshed for the whole population and every species before
            a breeding whenever scores or population changed; the parents then come from
            :meth:`~ss_taichi.evo.steady_state.SteadyStateRun.choose_species` and
            :meth:`~ss_taichi.evo.steady_state.SteadyStateRun.reproduce_one`, exactly as in
            :class:`SpeciesReplacement`. ``"tournament"``: two parents by independent binary tournaments over the
            whole population (NSGA-III: rank, then a coin flip, as pymoo's NSGA-III selection has no crowding),
            crossed with rtNEAT's mutate-only / crossover probabilities whatever their species
            (:meth:`~ss_taichi.evo.steady_state.SteadyStateRun.breed`); ``run.fitness`` then holds the first
            objective (logs only).

    Removal is NSGA-II's (or NSGA-III's) under both (:meth:`worst`, :meth:`insert`).
    """

    name = "nsga"

    def __init__(self, survival: str = "nsga2", tie_break: str = "newborn", nsga3_partitions: int = 12,
                 breeding: str = "species") -> None:
        if survival not in SURVIVALS:
            raise ValueError(f"survival must be one of {SURVIVALS}, got {survival!r}")
        if tie_break not in TIE_BREAKS:
            raise ValueError(f"tie_break must be one of {TIE_BREAKS}, got {tie_break!r}")
        if breeding not in BREEDINGS:
            raise ValueError(f"breeding must be one of {BREEDINGS}, got {breeding!r}")
        self.survival = survival
        self.tie_break = tie_break
        self.nsga3_partitions = nsga3_partitions
        self.breeding = breeding

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update({"breeding": "tournament", **state})  # pickled before species breeding existed

    def new_state(self, run):
        return _ParetoState(run.capacity, self.survival, run.objectives.shape[1], self.nsga3_partitions)

    def scores_changed(self, run):
        st = run.policy_state
        st.valid = False
        st.fitness_valid = False

    # ------------------------------------------------------------------------------------ ranking
    def _ranks(self, run) -> tuple[np.ndarray, _ParetoState]:
        st = run.policy_state
        order = np.asarray(run.order, np.int64)
        if not st.valid:
            st.rank[order] = pareto_ranks(run.objectives[order])
            st.crowd = {}
            st.valid = True
        return order, st

    def _crowding(self, run, st: _ParetoState, order: np.ndarray, r: int) -> tuple[np.ndarray, np.ndarray]:
        got = st.crowd.get(r)
        if got is None:
            from ss_taichi.evo.engines import ENGINES  # noqa: PLC0415  (Numba, SciPy import cost)

            slots = order[st.rank[order] == r]
            got = st.crowd[r] = (slots, ENGINES[run.engine].crowding_distances(run.objectives[slots]))
        return got

    def _tournament(self, run, order: np.ndarray, st: _ParetoState) -> int:
        rng = run.rng
        if len(order) == 1:
            return int(order[0])
        n = len(order)
        i = int(rng.integers(n))
        j = int(rng.integers(n - 1))
        j += j >= i  # two distinct competitors
        a, b = int(order[i]), int(order[j])
        def crowding_of(s: int) -> float:
            slots, cd = self._crowding(run, st, order, int(st.rank[s]))
            return float(cd[np.flatnonzero(slots == s)[0]])

        return binary_tournament(a, b, st.rank, crowding_of if self.survival == "nsga2" else None, rng)

    def parents(self, run) -> tuple[int, int]:
        """Two parent slots, each the winner of a binary tournament."""
        order, st = self._ranks(run)
        return self._tournament(run, order, st), self._tournament(run, order, st)

    def breed(self, run):
        if self.breeding == "species":
            self.refresh_fitness(run)
            return run.reproduce_one(run.choose_species())
        mom, dad = self.parents(run)
        return run.breed(mom, dad)

    def refresh_fitness(self, run):
        """Species breeding: ``run.fitness`` of the alive slots := :func:`~ss_taichi.evo.nsga2.crowded_fitness` of
        their fronts and crowding distances (NSGA-III: fronts only), and every species re-estimated, unless nothing
        changed since the last refresh. Tournament breeding: nothing (``fitness`` keeps the first objective)."""
        st = run.policy_state
        if self.breeding != "species" or st.fitness_valid:
            return
        # deferred: params imports this module, and the engines bring in Numba and SciPy
        from ss_taichi.evo.engines import ENGINES  # noqa: PLC0415  (Numba, SciPy import cost)

        ops = ENGINES[run.engine]  # the reference engine's NumPy or the compiled engine's twins (the same values)
        order, st = self._ranks(run)
        rank = st.rank[order]
        crowding = ops.crowding_by_front(run.objectives[order], rank) if self.survival == "nsga2" else None
        run.fitness[order] = ops.crowded_fitness(rank, crowding)
        ops.refresh_species_averages(run)
        st.fitness_valid = True

    # -------------------------------------------------------------------------------------- removal
    def worst(self, run, newborn: int | None = None) -> int:
        """The slot to remove from the current population (``newborn`` = the offspring just added)."""
        order, st = self._ranks(run)
        if self.survival == "nsga3":
            return self._nsga3_worst(run, order, st)
        last = int(st.rank[order].max())
        slots, cd = self._crowding(run, st, order, last)
        ties = slots[cd == cd.min()]
        if self.tie_break == "newborn" and newborn is not None and newborn in ties:
            return int(newborn)
        return int(ties[np.argmin(run.stamp[ties])])

    def _nsga3_worst(self, run, order: np.ndarray, st: _ParetoState) -> int:
        from pymoo.core.population import Population  # noqa: PLC0415
        from pymoo.core.problem import Problem  # noqa: PLC0415

        F = -run.objectives[order]  # pymoo minimises
        problem = Problem(n_var=1, n_obj=F.shape[1])
        pop = Population.new("F", F)
        keep = st.nsga3.do(problem, pop, n_survive=len(order) - 1, random_state=run.rng, return_indices=True)
        dropped = np.setdiff1d(np.arange(len(order)), np.asarray(keep, np.int64))
        return int(order[int(dropped[0])])

    def insert(self, run, slot):
        victim = self.worst(run, newborn=slot)
        st = run.policy_state
        newborn_species = run.sp_by_id[int(run.spid[slot])]
        removed_from = run.remove(victim)
        st.crowd.pop(int(st.rank[victim]), None)  # ranks stay valid: the victim (last front) dominates nobody
        st.fitness_valid = False  # its front's crowding distances and size changed (and maybe the number of fronts)
        if newborn_species is not removed_from and victim != slot:
            run.estimate(newborn_species)  # tournament: species averages are only logged (species: refreshed later)
