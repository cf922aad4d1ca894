"""Generational NEAT with speciation and fitness sharing (Stanley & Miikkulainen 2002; thesis §4.2.3, Table A.5).

The genome operators (mutation, crossover, compatibility, innovation tracking) are the maze work's
(:mod:`ss_taichi.evo.neat`); this module adds the generational loop that the soft-robot experiments use
("unlike the previous domain, the selection mechanism is generational", thesis §4.2.3):

1. :meth:`GenerationalNEAT.speciate`: each genome joins the first species whose representative is closer than the
   compatibility threshold δ_t (``c1·D + c2·E + c3·W̄``, Table A.5 c1 = c2 = 2, c3 = 1, δ_t = 6), else founds a
   species. Afterwards δ_t moves by the compatibility modifier (0.3) toward ``species_target`` (8) species: up when
   there are more species, down when fewer (never below ``compat_floor``).
2. Fitness sharing: a member's adjusted score is ``score / species size``; a species that has not improved its
   best score for ``dropoff_age`` (15) generations has it multiplied by 0.01, unless it holds the overall champion.
   Offspring are allotted in proportion to the species' summed adjusted scores (largest remainders).
3. Within a species the best ``survival_thresh`` (0.2, at least one) are parents. Species of at least
   ``elitism_min_size`` (5) members copy their champion unchanged; the overall champion is always copied
   (Table A.5 "force copy generation champion"). Other offspring are a mutated copy of a parent with probability
   ``mutate_only_prob`` (0.25), else a crossover of two parents (another species' champion as the second parent
   with ``interspecies_mate_rate``), mutated unless ``mate_only_prob`` says otherwise.
4. The innovation memory is cleared every generation (the same structural mutation within one generation gets
   the same innovation number).

Scores must be finite and ``>= 0`` (larger is better). Documented simplifications: "age significance" is 1.0
(no bonus for young species), as in Table A.5; the per-link "adult link age" weight-mutation schedule of Gauci's
HyperNEAT is replaced by the maze code's weight mutation (:func:`ss_taichi.evo.neat.mutate_weights`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ss_taichi.evo.engines import ENGINES
from ss_taichi.evo.neat import (
    Genome,
    InnovationTracker,
    NeatParams,
    compatibility_many,
    spawn_genome,
)
from ss_taichi.evo.speciation import Species

__all__ = ["GenerationalParams", "GenerationalNEAT", "soft_neat_params"]


def soft_neat_params(**changes) -> NeatParams:
    """NEAT genome parameters of thesis Table A.5 (CPPN-NEAT for soft robots).

    c1 = c2 = 2 (disjoint, excess), c3 = 1 (weight difference), δ_t = 6 with modifier 0.3 toward 8 species,
    add-link 0.05, add-node 0.03, link-weight mutation 0.8 with power 2.5, mutate-only 0.25, survival 0.2.
    CPPNs are feed-forward: no recurrent links, and links into outputs are ordinary links.
    """
    base = NeatParams(
        weight_mut_power=2.5, disjoint_coeff=2.0, excess_coeff=2.0, mutdiff_coeff=1.0,
        compat_threshold=6.0, compat_floor=0.3, compat_step=0.3, species_target=8, compat_period=1,
        survival_thresh=0.2, mutate_only_prob=0.25, mutate_link_weights_prob=0.8,
        mutate_add_node_prob=0.03, mutate_add_link_prob=0.05, recur_only_prob=0.0, outputs_recurrent=False,
    )
    return replace(base, **changes)


@dataclass(frozen=True)
class GenerationalParams:
    """Loop parameters of generational NEAT that the genome parameters do not cover (Table A.5).

    Attributes:
        population_size: genomes per generation (30).
        dropoff_age: generations without improvement after which a species is penalised (15).
        dropoff_factor: the penalty on its adjusted scores (0.01, NEAT's value).
        elitism_min_size: smallest species whose champion is copied unchanged (5).
        copy_champion: copy the generation's overall champion unchanged (Table A.5: 1).
    """

    population_size: int = 30
    dropoff_age: int = 15
    dropoff_factor: float = 0.01
    elitism_min_size: int = 5
    copy_champion: bool = True


class GenerationalNEAT:
    """Speciation and reproduction of one population (NumPy only; all randomness from ``rng``).

    Args:
        neat: genome parameters (:func:`soft_neat_params`).
        loop: loop parameters.
        seed_genome: the start genome; the initial population are copies with U[-r, r] weights
            (``r = neat.spawn_weight_range``).
        rng: the run's generator.
        on_new_genome: called with every new offspring (e.g. to draw CPPN activations of new nodes).
    """

    #: the birth operators (:data:`~ss_taichi.evo.engines.ENGINES`; ``reference`` makes the same decisions); a
    #: class default for loops pickled before engines existed
    engine: str = "compiled"

    def __init__(self, neat: NeatParams, loop: GenerationalParams, seed_genome: Genome, rng: np.random.Generator,
                 on_new_genome=None) -> None:
        self.neat = neat
        self.loop = loop
        self.rng = rng
        self.on_new_genome = on_new_genome
        self.tracker = InnovationTracker.for_seed(seed_genome)
        self.threshold = float(neat.compat_threshold)
        self.species: list[Species] = []
        self._next_sid = 1
        self.population = [spawn_genome(seed_genome, rng, neat.spawn_weight_range)
                           for _ in range(loop.population_size)]

    # ------------------------------------------------------------------------------------------ speciation
    def speciate(self) -> list[int]:
        """Assign every genome of :attr:`population` to a species; returns ``(P,)`` species ids."""
        for sp in self.species:
            sp.members = []
        sids = []
        for i, genome in enumerate(self.population):
            placed = None
            if self.species:
                d = compatibility_many(genome, [sp.representative for sp in self.species], self.neat)
                close = np.flatnonzero(d < self.threshold)
                if close.size:
                    placed = self.species[int(close[0])]
            if placed is None:
                placed = Species(self._next_sid, representative=genome)
                self._next_sid += 1
                self.species.append(placed)
            placed.members.append(i)
            sids.append(placed.id)
        self.species = [sp for sp in self.species if sp.members]
        n = len(self.species)
        if n > self.neat.species_target:
            self.threshold += self.neat.compat_step
        elif n < self.neat.species_target:
            self.threshold = max(self.neat.compat_floor, self.threshold - self.neat.compat_step)
        return sids

    # ---------------------------------------------------------------------------------------- reproduction
    def _allot(self, shares: np.ndarray, sizes: np.ndarray, total: int) -> np.ndarray:
        """Offspring per species by largest remainders of ``total · share / Σ share`` (sizes if all are 0)."""
        weights = shares if shares.sum() > 0 else sizes.astype(np.float64)
        exact = total * weights / weights.sum()
        counts = np.floor(exact).astype(np.int64)
        rest = total - int(counts.sum())
        if rest > 0:
            counts[np.argsort(-(exact - counts), kind="stable")[:rest]] += 1
        return counts

    def _mutated(self, genome: Genome) -> Genome:
        return ENGINES[self.engine].mutated_copy(genome, self.tracker, self.rng, self.neat)

    def _offspring(self, parents: list[Genome], others: list[Genome]) -> Genome:
        p, rng = self.neat, self.rng
        if len(parents) == 1 and not others or rng.random() < p.mutate_only_prob:
            child = self._mutated(parents[int(rng.integers(len(parents)))])
        else:
            mom = parents[int(rng.integers(len(parents)))]
            if others and rng.random() < p.interspecies_mate_rate:
                dad = others[int(rng.integers(len(others)))]
            else:
                dad = parents[int(rng.integers(len(parents)))]
            ops = ENGINES[self.engine]
            child = ops.crossover(mom, dad, rng, average=rng.random() < p.mate_multipoint_avg_prob)
            if rng.random() >= p.mate_only_prob or mom is dad:
                ops.mutate(child, self.tracker, rng, p)
        if self.on_new_genome is not None:
            self.on_new_genome(child)
        return child

    def reproduce(self, scores: np.ndarray) -> list[Genome]:
        """Replace :attr:`population` by the next generation, given ``(P,)`` scores (finite, >= 0).

        Speciates the current population first (so species reflect the genomes that were scored). Returns the
        new population (also stored in :attr:`population`).
        """
        scores = np.asarray(scores, np.float64)
        if scores.shape != (len(self.population),) or not np.isfinite(scores).all() or (scores < 0).any():
            raise ValueError("scores must be a finite, non-negative (P,) array aligned with the population")
        self.speciate()
        self.tracker.clear()
        champion = int(np.argmax(scores))
        shares, sizes = [], []
        for sp in self.species:
            members = np.asarray(sp.members)
            best = float(scores[members].max())
            sp.age += 1
            if best > sp.best:
                sp.best, sp.stagnant = best, 0
            else:
                sp.stagnant += 1
            adjusted = scores[members].sum() / len(members)
            if sp.stagnant >= self.loop.dropoff_age and champion not in sp.members:
                adjusted *= self.loop.dropoff_factor
            shares.append(adjusted)
            sizes.append(len(members))
        n_total = self.loop.population_size
        counts = self._allot(np.asarray(shares), np.asarray(sizes), n_total)
        champions = [self.population[sp.members[int(np.argmax(scores[sp.members]))]] for sp in self.species]
        elites: list[Genome] = []
        children: list[Genome] = []
        if self.loop.copy_champion:
            elites.append(self.population[champion].copy())
        for k, (sp, count) in enumerate(zip(self.species, counts)):
            if count <= 0:
                continue
            order = sorted(sp.members, key=lambda i: -scores[i])
            n_par = max(1, int(math.ceil(self.neat.survival_thresh * len(order))))
            parents = [self.population[i] for i in order[:n_par]]
            others = [c for j, c in enumerate(champions) if j != k]
            start = 0
            if len(sp.members) >= self.loop.elitism_min_size:
                if not (self.loop.copy_champion and order[0] == champion):
                    elites.append(self.population[order[0]].copy())
                start = 1
            elif self.loop.copy_champion and champion in sp.members:
                start = 1  # the champion's copy counts toward its species' allotment
            for _ in range(start, int(count)):
                children.append(self._offspring(parents, others))
        new = elites + children
        while len(new) < n_total:  # slots left when allotted species had too few members to fill them
            new.append(self._offspring([self.population[champion]], []))
        # Representatives for the next generation: a random member of each species as scored (NEAT).
        for sp in self.species:
            sp.representative = self.population[int(sp.members[int(self.rng.integers(len(sp.members)))])]
        # Elites first; if species elitism overshoots the allotment, the last children are dropped.
        self.population = new[:n_total]
        return self.population
