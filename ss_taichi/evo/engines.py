"""The engines: which implementation makes a steady-state run's births, re-speciations and NSGA-II fitness.

``compiled`` (the default: :mod:`ss_taichi.evo.neat_compiled`, :mod:`ss_taichi.evo.speciation_compiled`, Numba) and
``reference`` (:mod:`ss_taichi.evo.neat` and :class:`~ss_taichi.evo.speciation.Speciation`, NumPy: the oracle)
make the same decisions from the same seeds, bit for bit (tests/evo/test_engines.py); docs/architecture.md, "The
birth step", has the measurements behind the compiled one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ss_taichi.evo import (
    neat,
    neat_compiled,
    novelty,
    novelty_compiled,
    nsga2,
    nsga2_compiled,
    population,
    population_compiled,
    speciation_compiled,
)
from ss_taichi.evo.speciation import Speciation, first_match_many, pick_parents, species_average

__all__ = ["Engine", "ENGINES", "ENGINE_NAMES", "get_engine"]


@dataclass(frozen=True)
class Engine:
    """Implementations with the reference signatures: ``crossover(mom, dad, rng, *, average)``,
    ``mutate(genome, tracker, rng, params)`` (:mod:`ss_taichi.evo.neat`), ``respeciate(run)``
    (:meth:`~ss_taichi.evo.speciation.Speciation.respeciate`), ``worst_slot(fitness, sp_size, spid, alive, stamp)``
    (:func:`~ss_taichi.evo.population.worst_slot`), ``first_match_many(runs, slots)``
    (:func:`~ss_taichi.evo.speciation.first_match_many`), ``crowding_by_front(F, rank)`` and
    ``crowded_fitness(rank, crowding)`` (:mod:`ss_taichi.evo.nsga2`) and ``refresh_species_averages(run)``
    (:meth:`~ss_taichi.evo.speciation.Speciation.refresh_species_averages`), the last three for species breeding
    under NSGA-II, and ``knn_means_many(queries, refs, k, metric)`` (:func:`~ss_taichi.evo.novelty.knn_means_many`:
    the novelty scores of every run of a re-scoring), and ``pick_parents(members, fitness, rng, params)``
    (:func:`~ss_taichi.evo.speciation.pick_parents`: the ranking and the parents of an in-species birth), and
    ``species_average(fitness, members)`` (:func:`~ss_taichi.evo.speciation.species_average`), and
    ``crowding_distances(F)`` (:func:`~ss_taichi.evo.nsga2.crowding_distances`: one front's, for the removal), and
    ``mate(mom, dad, tracker, rng, params, *, average, identical)`` and ``mutated_copy(mom, tracker, rng, params)``
    (:func:`~ss_taichi.evo.neat.mate`, :func:`~ss_taichi.evo.neat.mutated_copy`: a steady-state birth's offspring
    once its parents are chosen)."""

    name: str
    crossover: Callable
    mutate: Callable
    respeciate: Callable
    worst_slot: Callable
    first_match_many: Callable
    crowding_by_front: Callable
    crowded_fitness: Callable
    refresh_species_averages: Callable
    knn_means_many: Callable
    pick_parents: Callable
    species_average: Callable
    crowding_distances: Callable
    mate: Callable
    mutated_copy: Callable


ENGINES = {
    "compiled": Engine("compiled", neat_compiled.crossover, neat_compiled.mutate, speciation_compiled.respeciate,
                       population_compiled.worst_slot, speciation_compiled.first_match_many,
                       nsga2_compiled.crowding_by_front, nsga2_compiled.crowded_fitness,
                       speciation_compiled.refresh_species_averages, novelty_compiled.knn_means_many,
                       speciation_compiled.pick_parents, speciation_compiled.species_average,
                       nsga2_compiled.crowding_distances, neat_compiled.mate, neat_compiled.mutated_copy),
    "reference": Engine("reference", neat.crossover, neat.mutate, Speciation.respeciate, population.worst_slot,
                        first_match_many, nsga2.crowding_by_front, nsga2.crowded_fitness,
                        Speciation.refresh_species_averages, novelty.knn_means_many, pick_parents,
                        species_average, nsga2.crowding_distances, neat.mate, neat.mutated_copy),
}
ENGINE_NAMES = tuple(ENGINES)


def get_engine(name: str) -> Engine:
    """The engine called ``name`` (``compiled`` or ``reference``); ValueError naming the choices otherwise."""
    try:
        return ENGINES[name]
    except KeyError:
        raise ValueError(f"unknown engine {name!r}; expected one of {', '.join(ENGINE_NAMES)}") from None

