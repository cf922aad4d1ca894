"""Speciation of a steady-state run (maze-domain.md §7.4-§7.6): species, first-match placement, re-speciation.

:class:`Species` is the package's one species record (the steady-state loop keeps ``members[0]`` as the
representative; the generational loop of the soft robots keeps a ``representative`` genome and its stagnation
counters). :class:`Speciation` is the part of :class:`~ss_taichi.evo.steady_state.SteadyStateRun` that assigns
slots to species: the first species (list order) whose representative is within the compatibility threshold, or a
new one; re-speciation of everyone in population order (vectorised, with the same outcome as the original's
one-by-one pass); the threshold's adjustment toward the species target. :func:`first_match_many` places the
newborns of many runs at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ss_taichi.evo.population import gene_lookup

if TYPE_CHECKING:  # pragma: no cover
    from ss_taichi.evo.neat import Genome
    from ss_taichi.evo.steady_state import SteadyStateRun

__all__ = ["Species", "Speciation", "batchable_newborns", "first_match_many", "rank_members", "pick_parents",
           "species_average", "MUTATE_ONLY", "MATE", "MATE_OTHER_SPECIES"]

#: what :func:`pick_parents` chose: mutate ``mom``; cross ``mom`` with ``dad`` of the same species; cross ``mom`` with
#: another species' representative (the caller draws it: a normal variate, rarely needed)
MUTATE_ONLY, MATE, MATE_OTHER_SPECIES = 0, 1, 2


@dataclass(eq=False)
class Species:
    """A species (compared by identity).

    Attributes:
        id: species id (increasing in creation order within a run).
        members: population slots (steady state: ``members[0]`` is the representative, ``first()``; new members
            are appended and the list is re-sorted by fitness whenever the species reproduces, ``rank()``) or
            population indices (generational loop).
        average: average fitness of the members (the steady-state roulette, maze-domain.md §7.3).
        representative: the genome new genomes are compared with (generational loop; ``None`` in the steady state,
            whose representative is ``members[0]``).
        age, best, stagnant: generations lived, best fitness so far, generations without improvement
            (generational loop).
    """

    id: int
    members: list[int] = field(default_factory=list)
    average: float = 0.0
    representative: Genome | None = None
    age: int = 0
    best: float = -math.inf
    stagnant: int = 0

    def __setstate__(self, state: dict) -> None:
        if "sid" in state:  # pickled by the generational loop's own species class, which named the id ``sid``
            state["id"] = state.pop("sid")
        self.__dict__.update({"average": 0.0, "representative": None, "age": 0, "best": -math.inf, "stagnant": 0,
                              **state})


def species_average(fitness: np.ndarray, members: list[int]) -> float:
    """The average fitness of a species (maze-domain.md §7.3's ``Species::estimate_average``): NumPy's pairwise sum
    of ``fitness[members]`` in member order, over their number (``members`` not empty)."""
    return float(np.add.reduce(fitness.take(members))) / len(members)


class Speciation:
    """Species assignment of one run (a mixin of :class:`~ss_taichi.evo.steady_state.SteadyStateRun`; uses the
    :class:`~ss_taichi.evo.population.PopulationStore` attributes and ``species``, ``sp_by_id``, ``spid``,
    ``sp_size``, ``last_species_id``, ``compat_threshold``)."""

    def estimate(self, sp: Species) -> None:
        m = sp.members
        sp.average = self._species_average(self.fitness, m) if m else 0.0

    def _species_average(self, fitness: np.ndarray, members: list[int]) -> float:
        """:func:`species_average` (a steady-state run computes it with its engine's twin)."""
        return species_average(fitness, members)

    def refresh_species_averages(self) -> None:
        """Re-estimate every species' average from the current scores (``species_refresh``)."""
        for sp in self.species:
            self.estimate(sp)

    def new_species(self) -> Species:
        self.last_species_id += 1
        sp = Species(self.last_species_id)
        self.species.append(sp)
        self.sp_by_id[sp.id] = sp
        return sp

    def drop_species(self, sp: Species) -> None:
        self.species.remove(sp)
        del self.sp_by_id[sp.id]

    def first_match(self, slot: int) -> Species | None:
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

    def join(self, slot: int, sp: Species) -> None:
        sp.members.append(slot)
        self.spid[slot] = sp.id
        if sp.id >= len(self.sp_size):
            self.sp_size = np.concatenate([self.sp_size, np.zeros(max(sp.id + 1, len(self.sp_size)))])
        self.sp_size[sp.id] += 1

    def leave(self, slot: int, sp: Species) -> None:
        sp.members.remove(slot)
        self.sp_size[sp.id] -= 1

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
                new = self.new_species()
                new_col = len(species) - 1
                col = self._compat_column(order, slot) < thr
                ok = np.concatenate([ok, col[:, None]], axis=1)
                upd = (first == -1) & col
                first[upd] = new_col
                stale = True
            self.leave(slot, old)
            self.join(slot, new)
            cur[j] = new_col
            if not old.members:
                stale = True
                self.drop_species(old)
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
                self.estimate(sp)

    def rank_species(self, sp: Species) -> np.ndarray:
        """``Species::rank``: sort the member list in place, fittest first (this also makes the fittest member
        the representative, ``first()``); :func:`rank_members`."""
        ranked = rank_members(sp.members, self.fitness)
        sp.members = ranked.tolist()
        return ranked


def rank_members(members, fitness: np.ndarray) -> np.ndarray:
    """``Species::rank`` of the slots ``members`` (a sequence of ints): ``(n,)`` int64, fittest first. Stable, so
    ties keep list order (the C++ ``std::sort`` is unstable)."""
    members = np.asarray(members, np.int64)
    return members[np.argsort(-fitness[members], kind="stable")]


def pick_parents(members, fitness: np.ndarray, rng: np.random.Generator, p) -> tuple[np.ndarray, int, int, int, bool]:
    """The choices of ``Species::reproduce_one`` (maze-domain.md §7.4) before any operator runs, in its order of
    random draws: rank the species (:func:`rank_members`), take the pool of the top ``survival_thresh``, then mutation
    only (always when the pool is one organism), or a mother from the pool and, unless ``interspecies_mate_rate``
    says another species, a father from the pool and averaging unless ``mate_multipoint_prob``.

    Args:
        members: the species' slots in list order; fitness: ``(C,)`` by slot; p: the run's ``NeatParams``.

    Returns:
        ``(ranked, kind, mom, dad, average)``: ``(n,)`` the ranked slots; :data:`MUTATE_ONLY` (``mom``),
        :data:`MATE` (``mom``, ``dad``, ``average``) or :data:`MATE_OTHER_SPECIES` (``mom``; the caller draws the
        other species and then ``average``); ``dad = -1`` and ``average = False`` where they are not chosen here.
    """
    ranked = rank_members(members, fitness)
    pool = math.floor((len(ranked) - 1) * p.survival_thresh)
    if pool == 0 or rng.random() < p.mutate_only_prob:
        return ranked, MUTATE_ONLY, int(ranked[rng.integers(0, pool + 1)]), -1, False
    mom = int(ranked[rng.integers(0, pool + 1)])
    if rng.random() > p.interspecies_mate_rate:
        dad = int(ranked[rng.integers(0, pool + 1)])
        return ranked, MATE, mom, dad, not (rng.random() < p.mate_multipoint_prob)
    return ranked, MATE_OTHER_SPECIES, mom, -1, False



def batchable_newborns(runs: list[SteadyStateRun], slots: list[int]) -> tuple[list[Species | None], list[int]]:
    """The common part of :func:`first_match_many` and its compiled twin: places the newborns that cannot be batched
    (a run without species, a gene-less genome, a run outside the shared :class:`DenseStore`, unequal disjoint and
    excess coefficients) one run at a time, and returns ``(out, tasks)``: ``out[i]`` the species found for
    ``runs[i]`` so far (``None`` also for the runs still to place) and the indices ``i`` still to place, in order."""
    out: list[Species | None] = [None] * len(runs)
    store = getattr(runs[0], "_store", None) if runs else None
    p = runs[0].neat if runs else None
    tasks = []
    for i, (r, slot) in enumerate(zip(runs, slots)):
        if not r.species:
            continue
        if (store is None or getattr(r, "_store", None) is not store or r.neat is not p or len(r.genomes[slot]) == 0
                or r._empty_writes or p.disjoint_coeff != p.excess_coeff):
            out[i] = r.first_match(slot)
        else:
            tasks.append(i)
    return out, tasks


def first_match_many(runs: list[SteadyStateRun], slots: list[int]) -> list[Species | None]:
    """:meth:`SteadyStateRun.first_match` of newborn ``slots[i]`` in ``runs[i]``, for all runs in few calls.

    Runs sharing one :class:`DenseStore` are computed together: the (newborn gene x representative) terms of all
    runs form one flat array, ordered so that the rows of newborns with equal gene counts G are one contiguous
    ``(rows, G)`` block; each block is reduced along its rows exactly as the per-run call reduces its
    ``(reps, G)`` array (same values, bit for bit). Anything else takes the per-run path
    (:func:`batchable_newborns`).
    """
    out, todo = batchable_newborns(runs, slots)
    if not todo:
        return out
    store, p = runs[0]._store, runs[0].neat
    batch = sorted((len(runs[i].genomes[slots[i]]), i) for i in todo)  # by gene count: equal-G newborns adjacent
    cap = store.capacity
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
    pres, diff = gene_lookup(store.gene_innov_rows, store.gene_mut_rows, rows, np.repeat(np.arange(len(rows)), g_row),
                             innov)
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
