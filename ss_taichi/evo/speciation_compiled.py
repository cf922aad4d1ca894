"""Re-speciation of a steady-state run compiled with Numba: bit for bit :meth:`Speciation.respeciate` (and every
species' average at once, bit for bit :meth:`Speciation.refresh_species_averages`).

The reference (:meth:`ss_taichi.evo.speciation.Speciation.respeciate`) reassigns every organism in population order
to the first species whose representative is within the threshold (the original's ``reassign_species``), with a
vectorised (organism × representative) test matrix patched after each switch. This module runs the same pass in one
compiled call and reproduces not only its decisions but its compatibility cache: which pairs it computes, from
whose genes (the sum of mutation-number differences runs over one genome's genes, and NumPy's pairwise summation
makes its last bit depend on that genome), and in what order entries are overwritten. So later decisions that read
the cache are the reference's too. ``tests/evo/test_engines.py`` compares whole runs with both.

Compatibility (maze-domain.md §7.6, Table A.1), from genome ``a``'s genes against genome ``b``'s gene-table row:
``δ = c_d · (G_a + G_b − 2 M) + c_w · (Σ_matching |mutnum_a − mutnum_b|) / max(M, 1)`` with ``M`` matching genes (the
fast path of :meth:`~ss_taichi.evo.population.PopulationStore._compat_one_many`, used when ``c_d == c_e``); other
cases take the reference.
"""

from __future__ import annotations

import itertools
import math

import numba
import numpy as np

from ss_taichi.evo.nsga2_compiled import _stable_order
from ss_taichi.evo.numpy_sums import pairwise_sum
from ss_taichi.evo.pcg64 import integers, next_double, stream_state
from ss_taichi.evo.speciation import MATE, MATE_OTHER_SPECIES, MUTATE_ONLY, Speciation, batchable_newborns

__all__ = ["first_match_many", "pick_parents", "respeciate", "refresh_species_averages"]

_jit = numba.njit(cache=True, nogil=True)


# Every pass compares one genome with many. Instead of merging two sorted gene lists per pair (a branch per gene
# that mispredicts often), the fixed genome's genes are entered in a table indexed by innovation number and the
# other genome's genes are looked up in it: the same matches, the same |mutnum differences| at the same positions
# of ``a``'s genes, so the same pairwise sum, bit for bit (2.3x faster per pair than the merge on 25–45-gene genomes).
@_jit
def _innovation_table(gene_innov, glen, rows):
    """``(I,)`` int64 table of ``-1`` large enough for every innovation of the genomes in ``rows`` (slots)."""
    top = 0
    for j in range(rows.shape[0]):
        n = glen[rows[j]]
        if n:
            top = max(top, gene_innov[rows[j], n - 1])  # rows are sorted by innovation
    return np.full(top + 1, -1, np.int64)


@_jit
def _enter(table, innov, n, on):
    """Enter the genes ``innov[:n]`` in ``table`` (their positions; ``on = False``: remove them again)."""
    for i in range(n):
        table[innov[i]] = i if on else -1


@_jit
def _compat_from(table, a_mut, n_a, b_innov, b_mut, n_b, disjoint, mutdiff, scratch):
    """δ of genome ``a``, whose ``n_a`` genes are entered in ``table``, against genome ``b`` (``b_innov``, ``b_mut``,
    ``n_b`` genes): summed over ``a``'s genes, as the reference sums them (the module docstring's formula)."""
    for i in range(n_a):
        scratch[i] = 0.0
    n_match = 0
    size = table.shape[0]
    for t in range(n_b):
        w = b_innov[t]
        if w < size:
            i = table[w]
            if i >= 0:
                n_match += 1
                scratch[i] = abs(b_mut[t] - a_mut[i])
    sum_diff = pairwise_sum(scratch, 0, n_a)
    unmatched = n_a + n_b - 2 * n_match
    return disjoint * unmatched + mutdiff * (sum_diff / max(n_match, 1))


@_jit
def _column(order, col, gene_innov, gene_mut, glen, compat, disjoint, mutdiff, scratch, table, out):
    """``_compat_column(order, col)``: ``out[j]`` = δ(order[j], col), computing unknown entries from ``col``'s genes
    and caching them both ways (``table``: an empty innovation table, left empty)."""
    n_col = glen[col]
    _enter(table, gene_innov[col], n_col, True)
    for j in range(order.shape[0]):
        s = order[j]
        v = compat[s, col]
        if v != v:
            v = _compat_from(table, gene_mut[col], n_col, gene_innov[s], gene_mut[s], glen[s], disjoint, mutdiff,
                             scratch)
            compat[s, col] = v
            compat[col, s] = v
        out[j] = v
    _enter(table, gene_innov[col], n_col, False)


@_jit
def _respeciate_kernel(order, gene_innov, gene_mut, glen, compat, disjoint, mutdiff, threshold, spid, sp_size, members,
                       counts, live, n_live, sp_id, last_id):
    """The reference's re-speciation pass on array state, in place.

    Species are local indices ``k`` (the run's species in list order first, new ones appended): ``sp_id[k]``,
    ``members[k, :counts[k]]`` (representative first), ``live[:n_live]`` the species list in order. ``spid`` and
    ``sp_size`` are the run's arrays (by slot, by species id). Returns ``(n_live, number of species, last_id,
    touched)`` where ``touched[k]`` marks the species whose averages must be re-estimated.
    """
    n = order.shape[0]
    n_species = n_live
    touched = np.zeros(members.shape[0], np.bool_)
    max_genes = 0
    for j in range(n):
        max_genes = max(max_genes, glen[order[j]])
    scratch = np.empty(max_genes + 1)
    ok = np.zeros((n, members.shape[0]), np.bool_)  # ok[j, k]: organism j within the threshold of k's representative
    # the initial (organism x representative) block, filled column- or row-wise like _compat_block
    missing = np.zeros((n, n_live), np.bool_)
    block = np.empty((n, n_live))
    miss_rows = np.zeros(n, np.bool_)
    miss_cols = np.zeros(n_live, np.bool_)
    for c in range(n_live):  # the cache is symmetric: read each representative's row (contiguous), not columns
        rep_row = compat[members[live[c], 0]]
        for j in range(n):
            v = rep_row[order[j]]
            block[j, c] = v
            if v != v:
                missing[j, c] = True
                miss_rows[j] = True
                miss_cols[c] = True
    table = _innovation_table(gene_innov, glen, order)
    if miss_cols.sum() <= miss_rows.sum():
        for c in range(n_live):
            if not miss_cols[c]:
                continue
            rep = members[live[c], 0]
            n_rep = glen[rep]
            _enter(table, gene_innov[rep], n_rep, True)
            for j in range(n):
                if missing[j, c]:
                    s = order[j]
                    v = _compat_from(table, gene_mut[rep], n_rep, gene_innov[s], gene_mut[s], glen[s], disjoint,
                                     mutdiff, scratch)  # δ(rep, s)
                    compat[s, rep] = v
                    compat[rep, s] = v
                    block[j, c] = v
            _enter(table, gene_innov[rep], n_rep, False)
    else:
        for j in range(n):
            if not miss_rows[j]:
                continue
            s = order[j]
            n_s = glen[s]
            _enter(table, gene_innov[s], n_s, True)
            for c in range(n_live):
                if missing[j, c]:
                    rep = members[live[c], 0]
                    v = _compat_from(table, gene_mut[s], n_s, gene_innov[rep], gene_mut[rep], glen[rep], disjoint,
                                     mutdiff, scratch)  # δ(s, rep)
                    compat[s, rep] = v
                    compat[rep, s] = v
                    block[j, c] = v
            _enter(table, gene_innov[s], n_s, False)
    cur = np.empty(n, np.int64)  # local species index of each organism
    local_of_id = np.full(last_id + n + 2, -1, np.int64)
    for c in range(n_live):
        local_of_id[sp_id[live[c]]] = live[c]
        for j in range(n):
            ok[j, live[c]] = block[j, c] < threshold
    for j in range(n):
        cur[j] = local_of_id[spid[order[j]]]
    column = np.empty(n)
    for j in range(n):
        first = -1
        for c in range(n_live):
            if ok[j, live[c]]:
                first = live[c]
                break
        if first == cur[j]:
            continue
        slot = order[j]
        old = cur[j]
        was_rep = members[old, 0] == slot
        if first < 0:  # a new species, represented by this organism
            last_id += 1
            first = n_species
            n_species += 1
            sp_id[first] = last_id
            counts[first] = 0
            live[n_live] = first
            n_live += 1
            _column(order, slot, gene_innov, gene_mut, glen, compat, disjoint, mutdiff, scratch, table, column)
            for r in range(n):
                ok[r, first] = column[r] < threshold
        # leave the old species (keeping its members' order), join the new one at the end
        at = 0
        while members[old, at] != slot:
            at += 1
        for q in range(at, counts[old] - 1):
            members[old, q] = members[old, q + 1]
        counts[old] -= 1
        sp_size[sp_id[old]] -= 1
        members[first, counts[first]] = slot
        counts[first] += 1
        spid[slot] = sp_id[first]
        sp_size[sp_id[first]] += 1
        cur[j] = first
        if counts[old] == 0:  # dropped from the species list
            at = 0
            while live[at] != old:
                at += 1
            for q in range(at, n_live - 1):
                live[q] = live[q + 1]
            n_live -= 1
        else:
            touched[old] = True
            if was_rep:  # its next member represents it now
                _column(order, members[old, 0], gene_innov, gene_mut, glen, compat, disjoint, mutdiff, scratch,
                        table, column)
                for r in range(n):
                    ok[r, old] = column[r] < threshold
        touched[first] = True
    return n_live, n_species, last_id, touched


@_jit
def _first_match_kernel(store_index, newborn, rep_start, rep_slot, threshold, gene_innov, gene_mut, glen, compat,
                        disjoint, mutdiff):
    """Place the newborns of many runs: task ``t`` is newborn slot ``newborn[t]`` of run ``store_index[t]`` (the
    index into the stacked gene tables ``gene_innov`` / ``gene_mut`` ``(R, C, W)``, ``glen`` ``(R, C)`` and
    ``compat`` ``(R, C, C)``), to be compared with the representatives ``rep_slot[rep_start[t]:rep_start[t + 1]]``
    in species-list order. Every compatibility is cached both ways, as the reference caches them. Returns ``(T,)``
    the position of the first representative within ``threshold[t]`` (``-1``: none)."""
    n_tasks = newborn.shape[0]
    first = np.full(n_tasks, -1, np.int64)
    max_genes = 0
    top = 0  # the largest innovation of a newborn: the size of the innovation table
    for t in range(n_tasks):
        n = glen[store_index[t], newborn[t]]
        max_genes = max(max_genes, n)
        if n:
            top = max(top, gene_innov[store_index[t], newborn[t], n - 1])
    scratch = np.empty(max_genes + 1)
    table = np.full(top + 1, -1, np.int64)
    for t in range(n_tasks):
        run, slot = store_index[t], newborn[t]
        innov_r, mut_r, glen_r, compat_r = gene_innov[run], gene_mut[run], glen[run], compat[run]
        n_slot = glen_r[slot]
        _enter(table, innov_r[slot], n_slot, True)
        for q in range(rep_start[t], rep_start[t + 1]):
            rep = rep_slot[q]
            v = _compat_from(table, mut_r[slot], n_slot, innov_r[rep], mut_r[rep], glen_r[rep], disjoint, mutdiff,
                             scratch)  # δ(newborn, rep)
            compat_r[slot, rep] = v
            compat_r[rep, slot] = v
            if first[t] < 0 and v < threshold[t]:
                first[t] = q - rep_start[t]
        _enter(table, innov_r[slot], n_slot, False)
    return first


def first_match_many(runs: list, slots: list[int]) -> list:
    """:func:`~ss_taichi.evo.speciation.first_match_many` (the newborns of many runs placed in their first compatible
    species, ``None`` = a new one), compiled: one call for all runs sharing a
    :class:`~ss_taichi.evo.population.DenseStore`, with the same compatibilities, bit for bit, and the same cache."""
    out, tasks = batchable_newborns(runs, slots)
    if not tasks:
        return out
    store, p = runs[0]._store, runs[0].neat
    reps: list[int] = []
    starts = [0]
    for i in tasks:
        reps.extend([sp.members[0] for sp in runs[i].species])
        starts.append(len(reps))
    first = _first_match_kernel(
        np.array([runs[i]._store_index for i in tasks], np.int64), np.array([slots[i] for i in tasks], np.int64),
        np.array(starts, np.int64), np.array(reps, np.int64),
        np.array([runs[i].compat_threshold for i in tasks], np.float64), store.gene_innov, store.gene_mut, store.glen,
        store.compat, float(p.disjoint_coeff), float(p.mutdiff_coeff))
    for i, f in zip(tasks, first.tolist()):
        if f >= 0:
            out[i] = runs[i].species[f]
    return out


def _compiled_path_applies(run, lengths: np.ndarray) -> bool:
    p = run.neat
    return (p.disjoint_coeff == p.excess_coeff and not getattr(run, "_empty_writes", 0) and len(lengths) > 0
            and bool(run.species) and bool(lengths.all()))


def respeciate(run) -> None:
    """:meth:`~ss_taichi.evo.speciation.Speciation.respeciate` of ``run`` (a steady-state run), compiled; the
    reference where its fast compatibility path does not apply (unequal disjoint and excess coefficients, or
    gene-less genomes)."""
    run._ensure_dense()
    order = np.asarray(run.order, np.int64)
    lengths = run._glen[order]  # gene counts (the dense tables keep them)
    if not _compiled_path_applies(run, lengths):
        Speciation.respeciate(run)
        return
    n = len(order)
    species = run.species
    n_old = len(species)
    rows = n_old + n
    members = np.empty((rows, n + 1), np.int64)  # only members[k, :counts[k]] is read
    counts = np.zeros(rows, np.int64)
    for k, sp in enumerate(species):
        counts[k] = len(sp.members)
        members[k, : counts[k]] = sp.members
    sp_id = np.zeros(rows, np.int64)
    sp_id[:n_old] = [sp.id for sp in species]
    live = np.zeros(rows, np.int64)
    live[:n_old] = np.arange(n_old)
    need = run.last_species_id + n + 2
    if len(run.sp_size) < need:
        run.sp_size = np.concatenate([run.sp_size, np.zeros(need - len(run.sp_size))])
    p = run.neat
    n_live, n_species, last_id, touched = _respeciate_kernel(
        order, run._gene_innov, run._gene_mut, run._glen, run.compat, float(p.disjoint_coeff), float(p.mutdiff_coeff), float(run.compat_threshold), run.spid, run.sp_size,
        members, counts, live, n_old, sp_id, int(run.last_species_id))
    # back to Species objects: the old ones keep their identity, new ones are made like new_species() makes them
    objects = list(species)
    for k in range(n_old, n_species):
        sp = run.new_species()  # ids come out in the kernel's order: last_species_id + 1, + 2, ...
        assert sp.id == sp_id[k]
        objects.append(sp)
    for k, sp in enumerate(objects):
        sp.members = members[k, : counts[k]].tolist()
    for k in range(n_species):
        if counts[k] == 0:
            del run.sp_by_id[objects[k].id]
    run.species[:] = [objects[k] for k in live[:n_live]]
    assert run.last_species_id == last_id
    for k in np.flatnonzero(touched):
        if counts[k]:
            run.estimate(objects[k])


@_jit
def _averages(fitness, members, counts, out):
    """``out[k]`` = the mean fitness of species ``k``, whose members are the next ``counts[k]`` entries of
    ``members``: NumPy's pairwise sum of the members' fitness in member order over their number, as
    :meth:`Speciation.estimate` computes it (0 for an empty species)."""
    values = np.empty(members.shape[0])
    start = 0
    for k in range(counts.shape[0]):
        n = counts[k]
        for j in range(n):
            values[start + j] = fitness[members[start + j]]
        out[k] = pairwise_sum(values, start, n) / n if n else 0.0
        start += n


def species_average(fitness: np.ndarray, members: list[int]) -> float:
    """:func:`~ss_taichi.evo.speciation.species_average`, compiled: the same pairwise sum (about half the cost of
    NumPy's reduction, whose set-up dominates a dozen values)."""
    return pairwise_sum(fitness.take(members), 0, len(members)) / len(members)


def refresh_species_averages(run) -> None:
    """:meth:`Speciation.refresh_species_averages`, compiled: every species of ``run`` re-estimated in one call."""
    species = run.species
    if not species:
        return
    counts = np.array([len(sp.members) for sp in species], np.int64)
    members = np.fromiter(itertools.chain.from_iterable(sp.members for sp in species), np.int64, int(counts.sum()))
    out = np.empty(len(species))
    _averages(run.fitness, members, counts, out)
    for sp, average in zip(species, out.tolist()):
        sp.average = average


@_jit
def _pick_parents_kernel(members, fitness, words, buffer, survival_thresh, mutate_only_prob, interspecies_mate_rate,
                         mate_multipoint_prob):
    """:func:`~ss_taichi.evo.speciation.pick_parents` on ``(n,)`` int64 ``members``, drawing from the run's stream
    (``words``, ``buffer``: :class:`~ss_taichi.evo.pcg64.StreamState`): a stable sort of minus the fitness (the
    permutation of NumPy's stable argsort), then the reference's draws in its order."""
    n = members.shape[0]
    keys = np.empty(n)
    for i in range(n):
        keys[i] = -fitness[members[i]]
    order = np.empty(n, np.int64)
    _stable_order(keys, n, order)
    ranked = members[order]
    pool = math.floor((n - 1) * survival_thresh)
    if pool == 0 or next_double(words) < mutate_only_prob:
        return ranked, MUTATE_ONLY, ranked[integers(words, buffer, 0, pool + 1)], -1, False
    mom = ranked[integers(words, buffer, 0, pool + 1)]
    if next_double(words) > interspecies_mate_rate:
        dad = ranked[integers(words, buffer, 0, pool + 1)]
        return ranked, MATE, mom, dad, not (next_double(words) < mate_multipoint_prob)
    return ranked, MATE_OTHER_SPECIES, mom, -1, False


def pick_parents(members, fitness: np.ndarray, rng: np.random.Generator, p) -> tuple[np.ndarray, int, int, int, bool]:
    """:func:`~ss_taichi.evo.speciation.pick_parents`, compiled: the same choices from the same draws."""
    st = stream_state(rng)
    ranked, kind, mom, dad, average = _pick_parents_kernel(
        np.asarray(members, np.int64), fitness, st.words, st.buffer, float(p.survival_thresh),
        float(p.mutate_only_prob), float(p.interspecies_mate_rate), float(p.mate_multipoint_prob))
    return ranked, int(kind), int(mom), int(dad), bool(average)
