"""MAP-Elites for soft robots (``me``, ``ns-me``, ``ss-me``; thesis §7.1.3, Fig. 7.2) on CPPN-NEAT bodies.

The grid is the thesis' feature map (§4.2.3, Fig. 4.16): the share of the lattice's voxels that are filled × the
share that are bones (passive stiff, blue), ``feature_bins`` (27) cells each (:func:`~ss_taichi.softbody.search.
feature_bins`, so an elite's cell is the feature map's bin); the objective is the soft fitness (the centre of mass'
displacement in body lengths, floored at 0 as objective search floors it); novelty and surprise selection compare
the robots' trajectories (Eq. 4.1), the behaviour the other soft algorithms use: Fig. 7.2's second descriptor
space. A CPPN that decodes to no voxel is not simulated and never enters the grid.

:class:`SoftMapElitesRun` is a :class:`~ss_taichi.softbody.search.SoftRun` to :class:`~ss_taichi.softbody.search.
SoftSearch` (``ask`` / ``decode`` / ``tell``, the same records, outputs and summary), so that a search mixes it
with the other algorithms and simulates every run's batch in one launch; :func:`soft_run` builds either.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ss_taichi.evo.algorithms import MAP_ELITES
from ss_taichi.evo.map_elites import MapElitesRun, MapElitesSettings
from ss_taichi.softbody.cppn import cppn_seed_genome
from ss_taichi.softbody.search import SoftRun, SoftSearchParams, feature_bins, validate_soft

__all__ = ["SoftMapElitesRun", "soft_run", "soft_settings", "descriptors"]


def soft_settings(p: SoftSearchParams) -> MapElitesSettings:
    """The MAP-Elites settings of a soft run: the ``feature_bins`` × ``feature_bins`` feature map (its cell
    centres as descriptors, see :func:`descriptors`), trajectories compared with Eq. 4.1, the fitness floored at 0
    as objective, no goal. The innovation memory is cleared before every batch, as the generational soft loop
    clears it every generation."""
    bins = p.feature_bins
    batch = p.me_batch or p.population_size
    return MapElitesSettings(
        algorithm=p.algorithm, bins=(bins, bins), ranges=((0.0, float(bins)), (0.0, float(bins))),
        population_size=p.population_size, batch=batch, max_evaluations=p.max_evaluations,
        tournament=p.me_tournament, n_ns=p.n_ns, k_ss=p.k_ss, n_ss=p.n_ss, history=p.history, metric="trajectory",
        kmeans_max_iter=p.kmeans_max_iter, empty_predictions="centroid", objective_offset=0.0, objective_floor=0.0,
        stop_at_solution=False, record_behaviour=False,
        neat=dataclasses.replace(p.neat, innovation_reset_births=batch))


def descriptors(robots: list[np.ndarray], bins: int) -> np.ndarray:
    """``(n, 2)`` grid coordinates of ``robots``: the centre ``(row + 0.5, col + 0.5)`` of each one's feature-map
    bin (row = bone share, column = filled share; :func:`~ss_taichi.softbody.search.feature_bins`), so that the
    archive's cell is exactly that bin."""
    if not robots:
        return np.zeros((0, 2))
    filled = np.array([(r > 0).sum() / r.size for r in robots])
    stiff = np.array([(r == 2).sum() / r.size for r in robots])
    return feature_bins(filled, stiff, bins) + 0.5


class SoftMapElitesRun(SoftRun):
    """One soft-robot MAP-Elites run (see the module docstring); ``generation`` counts batches."""

    def __init__(self, params: SoftSearchParams, seed: np.random.SeedSequence, index: int = 0) -> None:
        validate_soft(params)
        if params.algorithm not in MAP_ELITES:
            raise ValueError(f"{params.algorithm!r} is not a MAP-Elites algorithm ({', '.join(MAP_ELITES)})")
        self._start(params, seed, index)
        self.neat = None  # SoftRun.ask hands out ``offspring``
        self.map_elites = MapElitesRun(soft_settings(params), index, self.rng, cppn_seed_genome(),
                                       on_new_genome=self._assign, engine=self.engine)
        self.offspring = self.map_elites.ask()

    def use_engine(self, name: str) -> None:
        super().use_engine(name)
        self.map_elites.engine = self.engine

    @property
    def done(self) -> bool:
        return not self.map_elites.active

    def tell(self, genomes: list, robots: list[np.ndarray], fitness: np.ndarray, behaviour: np.ndarray) -> None:
        """Record the batch (as :class:`SoftRun` does), insert it into the grid and ask for the next one."""
        fitness = np.asarray(fitness, np.float64)
        behaviour = np.asarray(behaviour, np.float64)
        valid = np.array([bool((r > 0).any()) for r in robots])
        self._record(genomes, robots, fitness, behaviour, valid)
        me = self.map_elites
        me.tell(behaviour, descriptors(robots, self.params.feature_bins), fitness, np.zeros(len(robots), bool),
                valid)
        row = me.stats[-1]
        self.history[-1].update(elites=row.elites, coverage=row.coverage, qd_score=row.qd_score, added=row.added)
        self.generation += 1
        self.offspring = me.ask()

    def qd_stats(self) -> dict[str, float]:
        """The grid's pyribs metrics (:meth:`~ss_taichi.evo.map_elites.MapElitesRun.qd_stats`)."""
        return self.map_elites.qd_stats()


def soft_run(params: SoftSearchParams, seed: np.random.SeedSequence, index: int = 0) -> SoftRun:
    """The run of ``params.algorithm``: :class:`SoftMapElitesRun` for MAP-Elites, else
    :class:`~ss_taichi.softbody.search.SoftRun` (:class:`~ss_taichi.softbody.search.SoftSearch`'s ``run_factory``)."""
    return (SoftMapElitesRun if params.algorithm in MAP_ELITES else SoftRun)(params, seed, index)
