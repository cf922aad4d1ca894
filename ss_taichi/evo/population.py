"""The population store of a steady-state run: slots, evaluation results, gene tables and the compatibility cache.

A run's population lives in ``C`` slots (``C`` = population + offspring per step); :class:`PopulationStore` is the
part of :class:`~ss_taichi.evo.steady_state.SteadyStateRun` that owns them: which slots are taken and in what
order, each slot's genome, behaviour, quality and score, the evaluation log (final behaviours of every
evaluation), and the derived data that make speciation fast.

Speed: genomes never change after birth, so pairwise compatibilities are cached in a ``(C, C)`` matrix (NaN =
unknown), and gene tables (each slot's innovations and mutation numbers in one row, padded) make one-vs-many
compatibility (maze-domain.md §7.6) a few array operations. A driver of many runs can stack their gene tables and
caches in a :class:`DenseStore` and speciate all newborns in one call
(:func:`ss_taichi.evo.speciation.first_match_many`). The tables are as wide as the longest genome, not as the
innovation count, which grows all run long (about 11 innovations per generation of ``ns``).
"""

from __future__ import annotations

import numpy as np

from ss_taichi.evo.neat import Genome, compatibility_many
from ss_taichi.evo.scorers import ScoreBatch

__all__ = ["PopulationStore", "DenseStore", "GENE_PAD", "gene_lookup", "state_bytes", "worst_slot"]

#: pads each gene-table row past its genes, so that every row stays sorted (innovation numbers are far smaller)
GENE_PAD = np.int64(2**32 - 1)
#: the gene tables' initial width (genes per row), doubled whenever a genome outgrows it
GENE_WIDTH = 32


def gene_lookup(gene_innov: np.ndarray, gene_mut: np.ndarray, rows: np.ndarray, element_row: np.ndarray,
                element_innov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each element ``e``: whether row ``rows[element_row[e]]`` of the ``(N, G)`` gene tables holds innovation
    ``element_innov[e]``, and that gene's mutation number (0.0 where it does not): ``(E,)`` bool, ``(E,)`` float64.

    One binary search over the selected rows laid end to end (row ``i``'s keys are ``i · 2³² + innovation``, and
    the :data:`GENE_PAD` padding keeps them sorted)."""
    keys = (gene_innov[rows] + (np.arange(len(rows), dtype=np.int64) << 32)[:, None]).reshape(-1)
    query = (np.asarray(element_row, np.int64) << 32) + element_innov
    pos = np.searchsorted(keys, query)
    np.minimum(pos, keys.size - 1, out=pos)
    present = keys.take(pos) == query
    mut = gene_mut[rows].reshape(-1).take(pos)
    mut[~present] = 0.0
    return present, mut


def worst_slot(fitness: np.ndarray, sp_size: np.ndarray, spid: np.ndarray, alive: np.ndarray,
               stamp: np.ndarray) -> int:
    """The slot :meth:`~ss_taichi.evo.steady_state.SteadyStateRun.remove_worst` removes: the lowest fitness ÷ species size among the occupied
    slots (``alive``), ties to the smallest ``stamp`` (the earliest in population order); with NaN keys the first
    NaN in population order. Arrays are the run's ``(C,)`` slot arrays (``sp_size`` by species id)."""
    key = np.divide(fitness, sp_size[spid], out=np.full(len(fitness), np.inf), where=alive)
    low = key.min()
    ties = (key == low).nonzero()[0]
    if low == np.inf:  # every organism at +inf: free slots tie too
        ties = ties[alive[ties]]
    if ties.size == 1:
        return int(ties[0])
    if ties.size:
        return int(ties[np.argmin(stamp[ties])])
    nan = np.flatnonzero(alive & np.isnan(key))  # NaN keys: the first in population order (smallest stamp)
    return int(nan[np.argmin(stamp[nan])])


def state_bytes(population: int, offspring_per_step: int = 1, width: int = GENE_WIDTH) -> int:
    """Lower bound on the bytes one steady-state run holds: its ``(C, C)`` float64 compatibility cache and its
    ``(C, W)`` gene tables (int64 innovations + float64 mutation numbers) for ``C = population +
    offspring_per_step`` slots and ``W`` genes per row (32 at the start, growing with the longest genome), plus
    about 2 KB per genome."""
    capacity = int(population) + int(offspring_per_step)
    return capacity * capacity * 8 + capacity * int(width) * 16 + capacity * 2048


class PopulationStore:
    """Slots, results and gene tables of one run (a mixin of :class:`~ss_taichi.evo.steady_state.SteadyStateRun`,
    which creates the attributes below in its ``__init__``).

    Attributes (``C`` = capacity):
        genomes: ``C`` slots (``None`` = free); ``order`` lists the occupied slots in population order (``alive``,
            ``stamp``: the same as flags and insertion counters; ``free``: the free slots, next last).
        behaviour: ``(C, 2)`` behaviours (``inf`` for free slots); ``quality`` (the evaluation's, ``-inf`` for
            free slots), ``fitness`` (the score that selection uses): ``(C,)``.
        objectives: ``(C, m)`` objective vectors of multi-objective scorers.
        compat: ``(C, C)`` cached compatibilities (NaN = not computed yet).
    """

    def take_slot(self, genome: Genome, invalidate: bool = True) -> int:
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

    # Gene tables: row s holds slot s's innovations (increasing, padded with GENE_PAD) and mutation numbers, and
    # _glen[s] its gene count. They are derived data: dropped from pickles and rebuilt on load.
    def _gene_width(self) -> int:
        """Genes per row the tables hold (or will hold when :meth:`_ensure_dense` builds them)."""
        table = getattr(self, "_gene_innov", None)
        if table is not None:
            return table.shape[1]
        longest = max((len(g) for g in self.genomes if g is not None), default=0)
        return max(GENE_WIDTH, 2 * longest)

    def _ensure_dense(self) -> None:
        if getattr(self, "_gene_innov", None) is None:
            width = self._gene_width()
            self._gene_innov = np.full((self.capacity, width), GENE_PAD, np.int64)
            self._gene_mut = np.zeros((self.capacity, width))
            self._glen = np.zeros(self.capacity, np.int64)
            self._empty_writes = 0  # gene-less genomes written (never, in practice): enables the general path
            for s, g in enumerate(self.genomes):
                if g is not None:
                    self._write_dense(s, g)

    def _write_dense(self, slot: int, g: Genome) -> None:
        self._ensure_dense()
        n = len(g)
        if n > self._gene_innov.shape[1] and getattr(self, "_store", None) is not None:
            self._store.grow(n)
        elif n > self._gene_innov.shape[1]:
            width = max(n, 2 * self._gene_innov.shape[1])
            innov = np.full((self.capacity, width), GENE_PAD, np.int64)
            innov[:, : self._gene_innov.shape[1]] = self._gene_innov
            mut = np.zeros((self.capacity, width))
            mut[:, : self._gene_mut.shape[1]] = self._gene_mut
            self._gene_innov, self._gene_mut = innov, mut
        row_innov = self._gene_innov[slot]
        row_innov[:n] = g.innov
        row_innov[n:] = GENE_PAD
        self._gene_mut[slot, :n] = g.mutnum
        self._glen[slot] = n
        if not n:
            self._empty_writes += 1

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for k in ("_gene_innov", "_gene_mut", "_glen", "_empty_writes", "_store", "_present", "_mut"):
            state.pop(k, None)
        return state

    def _compat_one_many(self, a: int, slots: np.ndarray) -> np.ndarray:
        """Compatibility (maze-domain.md §7.6) of the genome in slot ``a`` with those in ``slots``: ``(n,)``."""
        g = self.genomes[a]
        p = self.neat
        n_genes = len(g)
        if (n_genes == 0 or p.disjoint_coeff != p.excess_coeff
                or (self._empty_writes and (self._glen[slots] == 0).any())):
            return compatibility_many(g, [self.genomes[s] for s in slots], p)
        n, n_genes_a = len(slots), n_genes
        pres, diff = gene_lookup(self._gene_innov, self._gene_mut, slots, np.repeat(np.arange(n), n_genes_a),
                                 np.tile(g.innov, n))
        pres = pres.reshape(n, n_genes_a)
        diff = diff.reshape(n, n_genes_a)  # ufunc.reduce below skips the wrappers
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



class DenseStore:
    """The dense gene tables of several runs in one array each, so that one NumPy call can serve all runs.

    ``gene_innov`` ``(R, C, W)`` int64, ``gene_mut`` ``(R, C, W)`` float64, ``glen`` ``(R, C)`` int64; run ``j``'s
    ``_gene_innov`` / ``_gene_mut`` / ``_glen`` are the views ``gene_innov[j]`` / ``gene_mut[j]`` / ``glen[j]``
    (same contents as its own tables would have; only the storage is shared; ``gene_innov_rows`` and
    ``gene_mut_rows`` are the ``(R·C, W)`` views, row ``j·C + s`` for slot ``s`` of run ``j``). The compatibility
    caches are stacked the same way: ``compat`` ``(R, C, C)``, run ``j``'s ``compat`` is ``compat[j]``. Not pickled:
    each run pickles its own arrays and the driver re-stacks them on load.
    """

    def __init__(self, runs: list[PopulationStore]) -> None:
        self.runs = list(runs)
        self.capacity = cap = self.runs[0].capacity
        # Stacked one run at a time, each run's own arrays freed as it gets its view: the peak memory is the stack
        # plus one run's arrays, not twice the stack (1,000 runs of population 250: ~0.5 GB each way).
        self.compat = np.empty((len(self.runs), cap, cap))
        for j, r in enumerate(self.runs):
            self.compat[j] = r.compat
            r.compat = self.compat[j]
        self.compat_flat = self.compat.reshape(-1)
        self._allocate(max(r._gene_width() for r in self.runs))

    def _allocate(self, width: int) -> None:
        n, cap = len(self.runs), self.capacity
        innov = np.full((n, cap, width), GENE_PAD, np.int64)
        mut = np.zeros((n, cap, width))
        glen = np.zeros((n, cap), np.int64)
        for j, r in enumerate(self.runs):
            r._ensure_dense()  # a no-op when the run already has (views of) its tables
            w = r._gene_innov.shape[1]
            innov[j, :, :w] = r._gene_innov
            mut[j, :, :w] = r._gene_mut
            glen[j] = r._glen
            r._gene_innov, r._gene_mut, r._glen = innov[j], mut[j], glen[j]  # frees the run's own tables at once
        self.gene_innov, self.gene_mut, self.glen = innov, mut, glen
        self.gene_innov_rows = innov.reshape(n * cap, width)
        self.gene_mut_rows = mut.reshape(n * cap, width)
        self.glen_flat = glen.reshape(-1)
        for j, r in enumerate(self.runs):
            r._store, r._store_index = self, j

    @property
    def width(self) -> int:
        return self.gene_innov.shape[2]

    def grow(self, need: int) -> None:
        """Widen every run's tables to at least ``need`` genes per row (doubling)."""
        self._allocate(max(need, 2 * self.width))

    def invalidate(self, runs: list[PopulationStore], slots: list[int]) -> None:
        """Forget the cached compatibilities of newborn ``slots[i]`` in ``runs[i]`` (row and column NaN, self 0)."""
        j = np.array([r._store_index for r in runs], np.int64)
        s = np.array(slots, np.int64)
        self.compat[j, s, :] = np.nan
        self.compat[j, :, s] = np.nan
        self.compat[j, s, s] = 0.0
