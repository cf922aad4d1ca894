"""Steady-state NEAT (rtNEAT) population for one run, split into phases so that many runs can be lock-stepped.

Follows maze-domain.md §7.2–§7.4 (the benchmark's real-time loop): roulette over species averages, uniform
parents from the top 40 %, one offspring per birth, removal of the lowest fitness ÷ species size (newborn
eligible), compatibility threshold ±0.1 toward 16 species every 12 births (floor 0.3), re-scoring and
re-speciation every 12 births, model/archive update every population-size births.

Speed: genomes never change after birth, so pairwise compatibilities are cached in a ``(capacity, capacity)``
matrix (NaN = unknown) and re-speciation is vectorised between the (rare) organisms that change species — the
result is identical to the original's sequential first-match pass. A driver of many runs can stack their gene
tables and caches in a :class:`DenseStore` and speciate all newborns in one call (:func:`first_match_many`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ss_taichi.evo.algorithms import build_policy
from ss_taichi.evo.neat import (
    Genome,
    InnovationTracker,
    Layout,
    compatibility_many,
    crossover,
    mutate,
    seed_genome,
    spawn_genome,
)
from ss_taichi.evo.moo import ReplacementPolicy, SpeciesReplacement
from ss_taichi.evo.params import SteadyStateParams
from ss_taichi.evo.scorers import ScoreBatch, Scorer

__all__ = ["Species", "Child", "GenerationStats", "RunResult", "SteadyStateRun", "DenseStore", "first_match_many"]


def _distances_to_qualities(state: dict, names: dict[str, str]) -> None:
    """Convert a pickled state from before qualities (when runs kept the maze's goal distances, quality = minus
    the distance, exactly) in place: ``names`` maps the old attribute to the new one."""
    for old, new in names.items():
        if old in state:
            state[new] = -state.pop(old)


@dataclass
class Species:
    """A species: ``members`` are population slots; ``members[0]`` is the representative (``first()``).

    New members are appended; the list is re-sorted by fitness whenever the species reproduces (``rank()``).
    """

    id: int
    members: list[int] = field(default_factory=list)
    average: float = 0.0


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


class SteadyStateRun:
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
            ``(C, 1)``, for single scores); ``fitness`` then holds the first objective (logs only).
        policy: who breeds and who is removed (:mod:`ss_taichi.evo.moo`; default from the algorithm,
            :func:`~ss_taichi.evo.algorithms.build_policy`); ``policy_state`` its per-run cache.
    """

    def __init__(self, params: SteadyStateParams, scorer: Scorer, run_index: int, seed_sequence: np.random.SeedSequence,
                 layout: Layout | None = None, policy: ReplacementPolicy | None = None) -> None:
        self.params = params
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
        self._present = None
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

    # ------------------------------------------------------------------------------- population basics
    def _take_slot(self, genome: Genome, invalidate: bool = True) -> int:
        """Put ``genome`` in a free slot and append it to ``order``; returns the slot.

        ``invalidate=False``: the caller clears the slot's cache row and column itself
        (:meth:`DenseStore.invalidate`, for many runs at once) before any compatibility is cached for it.
        """
        s = self.free.pop()
        self.genomes[s] = genome
        self.order.append(s)
        self.alive[s] = True
        self.stamp[s] = self._next_stamp
        self._next_stamp += 1
        if invalidate:
            self.compat[s, :] = np.nan
            self.compat[:, s] = np.nan
            self.compat[s, s] = 0.0
        self._write_dense(s, genome)
        return s

    # Dense per-slot gene tables (innovation-indexed) make one-vs-many compatibility a few array ops.
    # They are derived data: dropped from pickles and rebuilt on load.
    def _ensure_dense(self) -> None:
        if getattr(self, "_present", None) is None:
            width = max(256, 2 * self.tracker.next_innov)
            self._present = np.zeros((self.capacity, width), bool)
            self._mut = np.zeros((self.capacity, width))
            self._glen = np.zeros(self.capacity, np.int64)
            self._empty_writes = 0  # gene-less genomes written (never, in practice): enables the general path
            for s, g in enumerate(self.genomes):
                if g is not None:
                    self._write_dense(s, g)

    def _write_dense(self, slot: int, g: Genome) -> None:
        self._ensure_dense()
        need = int(g.innov[-1]) + 1 if len(g) else 1
        if need > self._present.shape[1] and getattr(self, "_store", None) is not None:
            self._store.grow(need)
        elif need > self._present.shape[1]:
            width = max(need, 2 * self._present.shape[1])
            pres = np.zeros((self.capacity, width), bool)
            pres[:, : self._present.shape[1]] = self._present
            mut = np.zeros((self.capacity, width))
            mut[:, : self._mut.shape[1]] = self._mut
            self._present, self._mut = pres, mut
        self._present[slot] = False
        self._present[slot, g.innov] = True
        self._mut[slot, g.innov] = g.mutnum
        self._glen[slot] = len(g)
        if not len(g):
            self._empty_writes += 1

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for k in ("_present", "_mut", "_glen", "_empty_writes", "_store"):
            state.pop(k, None)
        return state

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
        self._present = None
        self._ensure_dense()

    def _compat_one_many(self, a: int, slots: np.ndarray) -> np.ndarray:
        """Compatibility (maze-domain.md §7.6) of the genome in slot ``a`` with those in ``slots``: ``(n,)``."""
        g = self.genomes[a]
        p = self.neat
        n_genes = len(g)
        if (n_genes == 0 or p.disjoint_coeff != p.excess_coeff
                or (self._empty_writes and (self._glen[slots] == 0).any())):
            return compatibility_many(g, [self.genomes[s] for s in slots], p)
        # flat take() on the (C, W) tables is cheaper than 2-D fancy indexing; ufunc.reduce skips the wrappers
        flat = (slots * self._present.shape[1])[:, None] + g.innov
        pres = self._present.reshape(-1).take(flat)
        diff = self._mut.reshape(-1).take(flat)
        diff -= g.mutnum
        np.abs(diff, out=diff)
        diff *= pres
        n_match = np.add.reduce(pres, axis=1)  # int64 counts
        sum_diff = np.add.reduce(diff, axis=1)
        unmatched = n_genes + self._glen[slots] - 2 * n_match  # D + E (equal coefficients)
        wbar = sum_diff / np.maximum(n_match, 1)  # 0 when nothing matches
        return p.disjoint_coeff * unmatched + p.mutdiff_coeff * wbar

    def _pair(self, a: int, b: int) -> float:
        v = self.compat[a, b]
        if v != v:  # NaN: unknown
            v = float(self._compat_one_many(a, np.array([b]))[0])
            self.compat[a, b] = self.compat[b, a] = v
        return float(v)

    def population_behaviour(self) -> np.ndarray:
        """``(P', 2)`` behaviours in population order."""
        return self.behaviour[self.order]

    def population_quality(self) -> np.ndarray:
        """``(P',)`` qualities in population order."""
        return self.quality[self.order]

    def _compat_block(self, rows: list[int], cols: list[int]) -> np.ndarray:
        """``(len(rows), len(cols))`` compatibilities, filling the cache where unknown."""
        ri = np.asarray(rows, np.int64)
        ci = np.asarray(cols, np.int64)
        cap = self.capacity
        block = self.compat.reshape(-1).take((ri * cap)[:, None] + ci)  # = compat[np.ix_(ri, ci)], faster
        missing = np.isnan(block)
        if missing.any():
            miss_cols = np.flatnonzero(missing.any(axis=0))
            miss_rows = np.flatnonzero(missing.any(axis=1))
            if len(miss_cols) <= len(miss_rows):
                for j in miss_cols:
                    col = int(ci[j])
                    need = ri[missing[:, j]]
                    vals = self._compat_one_many(col, need)
                    self.compat[need, col] = vals
                    self.compat[col, need] = vals
                    block[missing[:, j], j] = vals
            else:
                for i in miss_rows:
                    row = int(ri[i])
                    need = ci[missing[i]]
                    vals = self._compat_one_many(row, need)
                    self.compat[row, need] = vals
                    self.compat[need, row] = vals
                    block[i, missing[i]] = vals
        return block

    def _compat_column(self, rows: np.ndarray, col: int) -> np.ndarray:
        """``(len(rows),)`` compatibilities with the genome in slot ``col`` (cache-filling fast path)."""
        vals = self.compat[rows, col]
        miss = vals != vals
        if miss.any():
            need = rows[miss]
            got = self._compat_one_many(col, need)
            vals[miss] = got
            self.compat[need, col] = got
            self.compat[col, need] = got
        return vals

    def _estimate(self, sp: Species) -> None:
        m = sp.members
        sp.average = float(np.add.reduce(self.fitness.take(m))) / len(m) if m else 0.0

    def refresh_species_averages(self) -> None:
        """Re-estimate every species' average from the current scores (``species_refresh``)."""
        for sp in self.species:
            self._estimate(sp)

    def _new_species(self) -> Species:
        self.last_species_id += 1
        sp = Species(self.last_species_id)
        self.species.append(sp)
        self.sp_by_id[sp.id] = sp
        return sp

    def _drop_species(self, sp: Species) -> None:
        self.species.remove(sp)
        del self.sp_by_id[sp.id]

    def _first_match(self, slot: int) -> Species | None:
        """First species (list order) whose representative is within the threshold (maze-domain.md §7.4).

        Called for newborns, whose cache row is empty: the distances to all representatives are computed in one
        call (and cached for the next re-speciation).
        """
        species = self.species
        if not species:
            return None
        reps = np.array([sp.members[0] for sp in species], np.int64)
        vals = self._compat_one_many(slot, reps)
        self.compat[slot, reps] = vals
        self.compat[reps, slot] = vals
        first = int((vals < self.compat_threshold).argmax())
        return species[first] if vals[first] < self.compat_threshold else None

    def _join(self, slot: int, sp: Species) -> None:
        sp.members.append(slot)
        self.spid[slot] = sp.id
        if sp.id >= len(self.sp_size):
            self.sp_size = np.concatenate([self.sp_size, np.zeros(max(sp.id + 1, len(self.sp_size)))])
        self.sp_size[sp.id] += 1

    def _leave(self, slot: int, sp: Species) -> None:
        sp.members.remove(slot)
        self.sp_size[sp.id] -= 1

    # -------------------------------------------------------------------------------- initialisation
    def initial_networks(self) -> list:
        """Spawn and speciate ``P`` randomised seed genomes (§7.2 steps 1–2); return their networks."""
        return [g.to_network() for g in self.initial_genomes()]

    def initial_genomes(self) -> list[Genome]:
        """Spawn and speciate ``P`` randomised seed genomes (§7.2 steps 1–2); return them in population order."""
        out = []
        for _ in range(self.params.population_size):
            s = self.spawn_slot()
            self._join(s, self._first_match(s) or self._new_species())
            out.append(self.genomes[s])
        return out

    def spawn_slot(self, invalidate: bool = True) -> int:
        """One randomised seed genome (§7.2 step 1) put into a slot (see :meth:`_take_slot`); returns the slot."""
        return self._take_slot(spawn_genome(self.seed, self.rng, self.neat.spawn_weight_range), invalidate)

    def record_evaluations(self, slots: list[int], behaviour: np.ndarray, quality: np.ndarray,
                           solved: np.ndarray) -> None:
        """Store evaluation results for ``slots`` (in birth order) and track solution / champion.

        ``behaviour`` ``(n, d)``, ``quality`` ``(n,)`` (maximised), ``solved`` ``(n,)`` bool."""
        if self.params.record_positions:
            need = self.evaluations + len(slots)
            if need > len(self._positions):
                grow = np.zeros((max(need, 2 * len(self._positions), 256), 2), np.float32)
                grow[: self.evaluations] = self._positions[: self.evaluations]
                self._positions = grow
            self._positions[self.evaluations: need] = behaviour[: len(slots)]
        ring = len(self._recent)
        for k, s in enumerate(slots):
            self._recent[self.evaluations % ring] = behaviour[k]
            self.evaluations += 1
            self.behaviour[s] = behaviour[k]
            self.quality[s] = quality[k]
            if self.solved_at is None and solved[k]:
                self.solved_at = self.evaluations
                self.champion = self.genomes[s]
                self.champion_quality = float(quality[k])
            elif self.solved_at is None and quality[k] > self.champion_quality:
                self.champion = self.genomes[s]
                self.champion_quality = float(quality[k])
            self.best_quality = max(self.best_quality, float(quality[k]))

    def recent_births(self) -> np.ndarray:
        """``(min(E, P), 2)`` behaviours of the last ``P`` evaluations, oldest first (at a generation boundary: the
        generation's births, whether they survived or not; before the first boundary: the initial population)."""
        ring = len(self._recent)
        if self.evaluations <= ring:
            return self._recent[: self.evaluations].copy()
        return np.roll(self._recent, -(self.evaluations % ring), axis=0)

    def score_batch(self, slots: list[int]) -> ScoreBatch:
        s = np.asarray(slots, np.int64)
        return ScoreBatch(s, self.behaviour[s], self.quality[s], self.behaviour, self.quality)

    def set_scores(self, slots, scores: np.ndarray) -> None:
        """``(q,)`` scores, or ``(q, m)`` objective vectors (``fitness`` then takes the first objective)."""
        s = np.asarray(slots, np.int64)
        scores = np.asarray(scores, np.float64)
        if scores.ndim == 2:
            self.objectives[s] = scores
            self.fitness[s] = scores[:, 0]
            self.policy.scores_changed(self)
        else:
            self.fitness[s] = scores

    def finish_initial(self) -> None:
        """§7.2 step 5: rank each species' members by fitness and compute the averages; first log row."""
        for sp in self.species:
            self._rank(sp)
            self._estimate(sp)
        if self.solved_at is not None and self.params.stops_at_solution:
            self.stopped = True
        self.log_generation()

    # ------------------------------------------------------------------------------------ events
    def needs_model_update(self, n: int) -> bool:
        return n % self.params.population_size == 0

    def needs_rescore(self, n: int) -> bool:
        return n % self.neat.compat_period == 0

    def adjust_and_respeciate(self) -> None:
        """§7.3 step 2.2–2.3: threshold ±step toward the target, floor, then re-speciate everyone."""
        nsp = len(self.species)
        if nsp < self.neat.species_target:
            self.compat_threshold -= self.neat.compat_step
        elif nsp > self.neat.species_target:
            self.compat_threshold += self.neat.compat_step
        self.compat_threshold = max(self.compat_threshold, self.neat.compat_floor)
        self.respeciate()

    def respeciate(self) -> None:
        """Sequential first-match reassignment of every organism in population order (``reassign_species``).

        Vectorised: the (organism x representative) test matrix is computed once and patched column-wise
        after each switch (new species: new column; representative left: its column recomputed; species
        emptied: column dropped), so the outcome equals the original's one-by-one pass.
        """
        order = np.asarray(self.order, np.int64)
        thr = self.compat_threshold
        species = self.species  # the live list; kept aligned with the columns of ``ok``
        ok = self._compat_block(order, [sp.members[0] for sp in species]) < thr
        has = ok.any(axis=1)
        first = np.where(has, ok.argmax(axis=1), -1)  # first matching species of each organism
        pos_of = np.full(self.last_species_id + 1, -1, np.int64)
        pos_of[[sp.id for sp in species]] = np.arange(len(species))
        cur = pos_of[self.spid[order]]  # current species index of each organism
        touched: dict[int, Species] = {}  # averages are re-estimated once at the end (fitness is fixed here)
        # Positions still to switch, in order. Moving organism j only changes cur[j]; the list is recomputed from
        # j + 1 only when ``first`` / ``cur`` change elsewhere (new species, representative left, species emptied).
        pending = np.flatnonzero(first != cur).tolist()
        k = 0
        while k < len(pending):
            j = pending[k]
            k += 1
            slot = int(order[j])
            old_col = int(cur[j])
            old = species[old_col]
            was_rep = old.members[0] == slot
            stale = False
            if first[j] >= 0:
                new_col = int(first[j])
                new = species[new_col]
            else:
                new = self._new_species()
                new_col = len(species) - 1
                col = self._compat_column(order, slot) < thr
                ok = np.concatenate([ok, col[:, None]], axis=1)
                upd = (first == -1) & col
                first[upd] = new_col
                stale = True
            self._leave(slot, old)
            self._join(slot, new)
            cur[j] = new_col
            if not old.members:
                stale = True
                self._drop_species(old)
                ok = np.delete(ok, old_col, axis=1)
                redo = first == old_col
                first[first > old_col] -= 1
                cur[cur > old_col] -= 1
                if redo.any():
                    sub = ok[redo]
                    first[redo] = np.where(sub.any(axis=1), sub.argmax(axis=1), -1)
            else:
                touched[old.id] = old
                if was_rep:
                    stale = True
                    ok[:, old_col] = self._compat_column(order, old.members[0]) < thr
                    redo = (first == -1) | (first >= old_col)
                    sub = ok[redo]
                    first[redo] = np.where(sub.any(axis=1), sub.argmax(axis=1), -1)
            touched[new.id] = new
            if stale:
                pending = (j + 1 + np.flatnonzero(first[j + 1:] != cur[j + 1:])).tolist()
                k = 0
        for sp in touched.values():
            if sp.members:
                self._estimate(sp)

    # ---------------------------------------------------------------------------------- reproduction
    def _choose_species(self) -> Species:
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

    def _rank(self, sp: Species) -> np.ndarray:
        """``Species::rank``: sort the member list in place, fittest first (this also makes the fittest member
        the representative, ``first()``). Stable, so ties keep list order (the C++ ``std::sort`` is unstable)."""
        members = np.asarray(sp.members, np.int64)
        ranked = members[np.argsort(-self.fitness[members], kind="stable")]
        sp.members = ranked.tolist()
        return ranked

    def _reproduce_one(self, sp: Species) -> Genome:
        """``Species::reproduce_one`` (maze-domain.md §7.4)."""
        p = self.neat
        rng = self.rng
        ranked = self._rank(sp)
        pool = math.floor((len(ranked) - 1) * p.survival_thresh)
        if pool == 0 or rng.random() < p.mutate_only_prob:
            mom = int(ranked[rng.integers(0, pool + 1)])
            child = self.genomes[mom].copy()
            mutate(child, self.tracker, rng, p)
            return child
        mom = int(ranked[rng.integers(0, pool + 1)])
        if rng.random() > p.interspecies_mate_rate:
            dad = int(ranked[rng.integers(0, pool + 1)])
        else:
            other = sp
            tries = 0
            while other is sp and tries < 5:
                mult = min(rng.standard_normal() / 4.0, 1.0)
                idx = int(np.floor(mult * (len(self.species) - 1.0) + 0.5))
                other = self.species[min(max(idx, 0), len(self.species) - 1)]
                tries += 1
            dad = other.members[0]
        average = not (rng.random() < p.mate_multipoint_prob)
        child = crossover(self.genomes[mom], self.genomes[dad], rng, average=average)
        gm, gd = self.genomes[mom], self.genomes[dad]
        # δ = 0 exactly iff same innovations and equal mutation numbers (no need to compute δ)
        same = mom == dad or (gm.innov.shape == gd.innov.shape and bool((gm.innov == gd.innov).all())
                              and bool((gm.mutnum == gd.mutnum).all()))
        if rng.random() > p.mate_only_prob or same:
            mutate(child, self.tracker, rng, p)
        return child

    def propose(self, count: int) -> list[Child]:
        """Produce ``count`` offspring from the current state (§7.3 steps 3–4)."""
        reset = self.neat.innovation_reset_births
        kids = []
        for k in range(count):
            if reset and (self.births + k) % reset == 0:
                self.tracker.clear()
            kids.append(Child(self.policy.breed(self)))
        return kids

    def _breed(self, mom: int, dad: int) -> Genome:
        """One offspring of the parents in slots ``mom`` and ``dad`` (chosen by a policy), with rtNEAT's operator
        probabilities: mutation only with ``mutate_only_prob`` (of ``mom``); else crossover (multipoint with
        ``mate_multipoint_prob``, else averaging), then mutation unless ``mate_only_prob`` says mating only (always
        mutated when both parents are identical)."""
        p = self.neat
        rng = self.rng
        gm, gd = self.genomes[mom], self.genomes[dad]
        if mom == dad or rng.random() < p.mutate_only_prob:
            child = gm.copy()
            mutate(child, self.tracker, rng, p)
            return child
        average = not (rng.random() < p.mate_multipoint_prob)
        child = crossover(gm, gd, rng, average=average)
        same = (gm.innov.shape == gd.innov.shape and bool((gm.innov == gd.innov).all())
                and bool((gm.mutnum == gd.mutnum).all()))
        if rng.random() > p.mate_only_prob or same:
            mutate(child, self.tracker, rng, p)
        return child

    def place(self, child: Child) -> int:
        """Add the offspring to the population and to the first compatible species (or a new one)."""
        s = self._take_slot(child.genome)
        sp = self._first_match(s) or self._new_species()
        self._join(s, sp)
        return s

    def insert(self, slot: int) -> None:
        """After the offspring was evaluated and scored: re-estimate its species, stop or remove the worst.

        The average only depends on the species' own members, so when the worst is removed it is computed after
        the removal, once, and skipped when ``remove_worst`` already re-estimated that same species.
        """
        self.births += 1
        if self.solved_at is not None and self.params.stops_at_solution:
            self.stopped = True
            self._estimate(self.sp_by_id[int(self.spid[slot])])
            return
        self.policy.insert(self, slot)

    def remove_worst(self) -> Species:
        """Remove the organism with the lowest fitness ÷ species size; ties go to the earliest (§7.3 step 7).

        Computed over all slots (free ones masked to +inf); the earliest in ``order`` is the smallest stamp.
        Returns the victim's species (re-estimated, or dropped if it became empty).
        """
        key = np.divide(self.fitness, self.sp_size[self.spid], out=np.full(self.capacity, np.inf),
                        where=self.alive)
        low = key.min()
        ties = (key == low).nonzero()[0]
        if low == np.inf:  # every organism at +inf: free slots tie too
            ties = ties[self.alive[ties]]
        if ties.size == 1:
            victim = int(ties[0])
        elif ties.size:
            victim = int(ties[np.argmin(self.stamp[ties])])
        else:  # NaN keys: the first NaN in population order, as argmin over ``order`` would pick
            order = np.asarray(self.order, np.int64)
            victim = int(order[int(np.argmin(key[order]))])
        return self._remove_slot(victim)

    def _remove_slot(self, victim: int) -> Species:
        """Remove the organism in slot ``victim``; returns its species (re-estimated, or dropped if emptied)."""
        sp = self.sp_by_id[int(self.spid[victim])]
        self._leave(victim, sp)
        if sp.members:
            self._estimate(sp)
        else:
            self._drop_species(sp)
        self.order.remove(victim)
        self.alive[victim] = False
        self.spid[victim] = -1
        self.genomes[victim] = None
        self.behaviour[victim] = np.inf
        self.free.append(victim)
        return sp

    # -------------------------------------------------------------------------------------- logging
    def log_generation(self) -> None:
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


class DenseStore:
    """The dense gene tables of several runs in one array each, so that one NumPy call can serve all runs.

    ``present`` ``(R, C, W)`` bool, ``mut`` ``(R, C, W)`` float64, ``glen`` ``(R, C)`` int64; run ``j``'s
    ``_present`` / ``_mut`` / ``_glen`` are the views ``present[j]`` / ``mut[j]`` / ``glen[j]`` (same contents as
    its own tables would have; only the storage is shared). The compatibility caches are stacked the same way:
    ``compat`` ``(R, C, C)``, run ``j``'s ``compat`` is ``compat[j]``. Not pickled: each run pickles its own
    arrays and the driver re-stacks them on load.
    """

    def __init__(self, runs: list[SteadyStateRun]) -> None:
        self.runs = list(runs)
        for r in self.runs:
            r._ensure_dense()
        self.capacity = self.runs[0].capacity
        self.compat = np.stack([r.compat for r in self.runs])
        self.compat_flat = self.compat.reshape(-1)
        for j, r in enumerate(self.runs):
            r.compat = self.compat[j]
        width = max(r._present.shape[1] for r in self.runs)
        self._allocate(width)

    def _allocate(self, width: int) -> None:
        n, cap = len(self.runs), self.capacity
        present = np.zeros((n, cap, width), bool)
        mut = np.zeros((n, cap, width))
        glen = np.zeros((n, cap), np.int64)
        for j, r in enumerate(self.runs):
            w = r._present.shape[1]
            present[j, :, :w] = r._present
            mut[j, :, :w] = r._mut
            glen[j] = r._glen
        self.present, self.mut, self.glen = present, mut, glen
        self.present_flat, self.mut_flat, self.glen_flat = present.reshape(-1), mut.reshape(-1), glen.reshape(-1)
        for j, r in enumerate(self.runs):
            r._present, r._mut, r._glen = present[j], mut[j], glen[j]
            r._store, r._store_index = self, j

    @property
    def width(self) -> int:
        return self.present.shape[2]

    def grow(self, need: int) -> None:
        """Widen every run's tables to at least ``need`` innovations (doubling)."""
        self._allocate(max(need, 2 * self.width))

    def invalidate(self, runs: list[SteadyStateRun], slots: list[int]) -> None:
        """Forget the cached compatibilities of newborn ``slots[i]`` in ``runs[i]`` (row and column NaN, self 0)."""
        j = np.array([r._store_index for r in runs], np.int64)
        s = np.array(slots, np.int64)
        self.compat[j, s, :] = np.nan
        self.compat[j, :, s] = np.nan
        self.compat[j, s, s] = 0.0


def first_match_many(runs: list[SteadyStateRun], slots: list[int]) -> list[Species | None]:
    """:meth:`SteadyStateRun._first_match` of newborn ``slots[i]`` in ``runs[i]``, for all runs in few calls.

    Runs sharing one :class:`DenseStore` are computed together: the (newborn gene x representative) terms of all
    runs form one flat array, ordered so that the rows of newborns with equal gene counts G are one contiguous
    ``(rows, G)`` block; each block is reduced along its rows exactly as the per-run call reduces its
    ``(reps, G)`` array (same values, bit for bit). Anything else takes the per-run path.
    """
    out: list[Species | None] = [None] * len(runs)
    store = getattr(runs[0], "_store", None) if runs else None
    p = runs[0].neat if runs else None
    batch = []  # (gene count, i)
    for i, (r, slot) in enumerate(zip(runs, slots)):
        if not r.species:
            continue
        n_genes = len(r.genomes[slot])
        if (store is None or getattr(r, "_store", None) is not store or r.neat is not p or n_genes == 0
                or r._empty_writes or p.disjoint_coeff != p.excess_coeff):
            out[i] = r._first_match(slot)
        else:
            batch.append((n_genes, i))
    if not batch:
        return out
    batch.sort()  # by gene count (stable in i): equal-G newborns are adjacent
    cap, width = store.capacity, store.width
    tasks = [i for _, i in batch]
    genes = np.array([g for g, _ in batch], np.int64)  # (T,) gene count of each newborn
    rep_list: list[int] = []
    counts = []
    for i in tasks:
        species = runs[i].species
        rep_list.extend(sp.members[0] for sp in species)
        counts.append(len(species))
    rep_slot = np.array(rep_list, np.int64)  # (N,) representative slot of each row
    counts_a = np.array(counts, np.int64)
    run_of_row = np.repeat(np.array([runs[i]._store_index for i in tasks], np.int64), counts_a)
    rows = run_of_row * cap + rep_slot  # global slot of each row
    newborns = [runs[i].genomes[slots[i]] for i in tasks]
    g_row = np.repeat(genes, counts_a)  # (N,) gene count of each row
    n_elem = int(g_row.sum())
    row_start = np.cumsum(g_row) - g_row  # first element of each row
    gene_start = np.repeat(np.cumsum(genes) - genes, counts_a)  # first gene (in the concatenation) of its newborn
    gene_idx = np.arange(n_elem) - np.repeat(row_start - gene_start, g_row)
    innov = np.concatenate([g.innov for g in newborns])[gene_idx]
    flat = np.repeat(rows * width, g_row) + innov
    pres = store.present_flat.take(flat)
    diff = store.mut_flat.take(flat)
    diff -= np.concatenate([g.mutnum for g in newborns])[gene_idx]
    np.abs(diff, out=diff)
    diff *= pres
    n_match = np.empty(len(rows), np.int64)
    sum_diff = np.empty(len(rows))
    r0 = e0 = 0
    bounds = np.flatnonzero(np.diff(genes)) + 1  # task index where the gene count changes
    for t0, t1 in zip([0, *bounds.tolist()], [*bounds.tolist(), len(tasks)]):
        g = int(genes[t0])
        n = int(counts_a[t0:t1].sum())
        e1 = e0 + n * g
        n_match[r0: r0 + n] = np.add.reduce(pres[e0:e1].reshape(n, g), axis=1)
        sum_diff[r0: r0 + n] = np.add.reduce(diff[e0:e1].reshape(n, g), axis=1)
        r0, e0 = r0 + n, e1
    unmatched = g_row + store.glen_flat.take(rows) - 2 * n_match
    wbar = sum_diff / np.maximum(n_match, 1)
    vals = p.disjoint_coeff * unmatched + p.mutdiff_coeff * wbar
    ok = (vals < np.repeat([runs[i].compat_threshold for i in tasks], counts_a)).tolist()
    # cache both (newborn, rep) and (rep, newborn) of all runs with one put() each on the stacked caches
    run_off = run_of_row * (cap * cap)
    newborn = np.repeat(np.array([slots[i] for i in tasks], np.int64), counts_a)
    store.compat_flat.put(run_off + newborn * cap + rep_slot, vals)
    store.compat_flat.put(run_off + rep_slot * cap + newborn, vals)
    start = 0
    for i, n in zip(tasks, counts):
        seg = ok[start: start + n]
        start += n
        out[i] = runs[i].species[seg.index(True)] if True in seg else None
    return out
