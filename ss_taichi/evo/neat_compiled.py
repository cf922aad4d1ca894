"""The NEAT birth operators compiled with Numba: crossover and mutation, bit for bit those of :mod:`ss_taichi.evo.neat`.

:mod:`ss_taichi.evo.neat` keeps the readable NumPy implementation, which is the oracle; this module does the same
work on the same gene arrays in compiled loops and draws the same random numbers, in the same order, from the same
``numpy.random.Generator`` (through :mod:`ss_taichi.evo.pcg64`, which draws from the generator's own state with
NumPy's algorithms), so a run makes the same decisions with either (tests/evo/test_neat_compiled.py compares them operator by operator and
whole runs by their genomes). The innovation memory (:class:`~ss_taichi.evo.neat.InnovationTracker`, Python dicts)
stays in Python: only the rare structural mutations touch it (add-node 0.5 %, add-link 10 % of mutations).

Why Numba and not a Taichi kernel for the births: docs/architecture.md, "The birth step" (a birth is a few
microseconds of branchy work on ~20–100 genes; a Taichi launch costs tens of microseconds and its random numbers
are not the run's NumPy stream). Functions are compiled on first use and cached on disk (``cache=True``).

:func:`crossover`, :func:`mutate`, :func:`mate` and :func:`mutated_copy` have the signatures of their reference
twins; :mod:`ss_taichi.evo.engines` names the engines. :func:`mate` and :func:`mutated_copy` make a whole offspring
in one compiled call (the crossover or copy, the mate-only draw and the mutation's compiled part), returning to
Python only for the innovation memory of a structural mutation.
"""

from __future__ import annotations

from functools import lru_cache

import numba
import numpy as np

from ss_taichi.evo import neat
from ss_taichi.evo.neat import WEIGHT_CAP, Genome, InnovationTracker, NeatParams
from ss_taichi.evo.pcg64 import integers, next_double, random_array, stream_state, uniform_array

__all__ = ["crossover", "mutate", "mate", "mutated_copy"]

_jit = numba.njit(cache=True, nogil=True)


# ---------------------------------------------------------------------------------------------- crossover
@_jit
def _crossover_kernel(m_innov, m_src, m_dst, m_w, m_mut, m_en, m_rec,
                      d_innov, d_src, d_dst, d_w, d_mut, d_en, d_rec, words, average, n_sensors, output_ids):
    """Genes of the child of ``mom`` (``m_*``) and ``dad`` (``d_*``), as :func:`ss_taichi.evo.neat.crossover`.

    Returns ``(innov, src, dst, weight, mutnum, enabled, recurrent, hidden)``: the child's ``(G,)`` gene arrays and
    its sorted hidden node ids.
    """
    nm, nd = m_innov.shape[0], d_innov.shape[0]
    same = nm == nd
    if same:
        for i in range(nm):
            if m_innov[i] != d_innov[i]:
                same = False
                break
    n_match = 0
    if same:
        n_match = nm
    else:  # both are sorted: count common innovations by a merge
        i = j = 0
        while i < nm and j < nd:
            if m_innov[i] < d_innov[j]:
                i += 1
            elif d_innov[j] < m_innov[i]:
                j += 1
            else:
                n_match += 1
                i += 1
                j += 1
    if n_match:
        pick_mom = random_array(words, n_match) < 0.5
        disable_draw = random_array(words, n_match) < 0.75
    else:
        pick_mom = np.zeros(0, np.bool_)
        disable_draw = np.zeros(0, np.bool_)
    cap = nm + nd
    innov = np.empty(cap, np.int64)
    src = np.empty(cap, np.int64)
    dst = np.empty(cap, np.int64)
    weight = np.empty(cap)
    mutnum = np.empty(cap)
    enabled = np.empty(cap, np.bool_)
    recurrent = np.empty(cap, np.bool_)
    # the child's links so far, in a hash set (the same test as a scan of them, without its n² cost on long genomes);
    # node ids of 2**31 and more do not fit its keys, and take the scan
    hashed = _fits_link_keys(m_src, m_dst) and _fits_link_keys(d_src, d_dst)
    size = 16
    while size < 2 * cap:
        size *= 2
    seen = np.full(size if hashed else 1, -1, np.int64)
    n = 0
    i = j = k = 0
    while i < nm or j < nd:
        # the next merged gene: (row of mom, row of dad); -1 where that parent has none
        if j >= nd or (i < nm and m_innov[i] < d_innov[j]):
            a, b = i, -1
            i += 1
        elif i >= nm or d_innov[j] < m_innov[i]:
            a, b = -1, j
            j += 1
        else:
            a, b = i, j
            i += 1
            j += 1
        if a >= 0 and b >= 0:
            off = disable_draw[k] and not (m_en[a] and d_en[b])
            if average:
                g_innov, g_src, g_dst, g_rec = m_innov[a], m_src[a], m_dst[a], m_rec[a]
                g_w = (m_w[a] + d_w[b]) / 2.0
                g_mut = (m_mut[a] + d_mut[b]) / 2.0
                g_en = not off
            elif pick_mom[k]:
                g_innov, g_src, g_dst, g_w, g_mut, g_rec = m_innov[a], m_src[a], m_dst[a], m_w[a], m_mut[a], m_rec[a]
                g_en = m_en[a] and not off
            else:
                g_innov, g_src, g_dst, g_w, g_mut, g_rec = d_innov[b], d_src[b], d_dst[b], d_w[b], d_mut[b], d_rec[b]
                g_en = d_en[b] and not off
            k += 1
        elif a >= 0:
            g_innov, g_src, g_dst, g_w, g_mut, g_en, g_rec = m_innov[a], m_src[a], m_dst[a], m_w[a], m_mut[a], \
                m_en[a], m_rec[a]
        else:
            g_innov, g_src, g_dst, g_w, g_mut, g_en, g_rec = d_innov[b], d_src[b], d_dst[b], d_w[b], d_mut[b], \
                d_en[b], d_rec[b]
        # drop a duplicate link: same (src, dst, recurrent), or the reversed pair of two non-recurrent links
        if hashed:
            duplicate = _seen(seen, _link_key(g_src, g_dst, g_rec)) or (
                not g_rec and _seen(seen, _link_key(g_dst, g_src, False)))
        else:
            duplicate = False
            for q in range(n):
                if src[q] == g_src and dst[q] == g_dst and recurrent[q] == g_rec:
                    duplicate = True
                    break
                if not g_rec and not recurrent[q] and src[q] == g_dst and dst[q] == g_src:
                    duplicate = True
                    break
        if duplicate:
            continue
        if hashed:
            _remember(seen, _link_key(g_src, g_dst, g_rec))
        innov[n], src[n], dst[n], weight[n], mutnum[n], enabled[n], recurrent[n] = \
            g_innov, g_src, g_dst, g_w, g_mut, g_en, g_rec
        n += 1
    hidden = _hidden_nodes(src[:n], dst[:n], n_sensors, output_ids)
    return (innov[:n].copy(), src[:n].copy(), dst[:n].copy(), weight[:n].copy(), mutnum[:n].copy(),
            enabled[:n].copy(), recurrent[:n].copy(), hidden)


@_jit
def _fits_link_keys(src, dst):
    """Every node id of the links ``src -> dst`` below 2**31 (so :func:`_link_key` packs them)."""
    for q in range(src.shape[0]):
        if src[q] >= 2**31 or dst[q] >= 2**31:
            return False
    return True


@_jit
def _link_key(src, dst, recurrent):
    """``(src, dst, recurrent)`` of a link as one non-negative int64 (node ids below 2**31)."""
    return ((src << 31) | dst) * 2 + (1 if recurrent else 0)


@_jit
def _slot(table, key):
    """Where ``key`` is, or the empty entry where it would go, in the open-addressing ``table`` (size a power of 2)."""
    mask = table.shape[0] - 1
    at = ((key ^ (key >> 29)) * 0x2545F491) & mask
    while table[at] != -1 and table[at] != key:
        at = (at + 1) & mask
    return at


@_jit
def _seen(table, key):
    return table[_slot(table, key)] == key


@_jit
def _remember(table, key):
    table[_slot(table, key)] = key


@_jit
def _hidden_nodes(src, dst, n_sensors, output_ids):
    """Sorted distinct node ids of the links ``src -> dst`` above the sensors that are not outputs: ``(H,)``."""
    out = np.empty(2 * src.shape[0], np.int64)
    h = 0
    for q in range(2 * src.shape[0]):
        node = src[q] if q < src.shape[0] else dst[q - src.shape[0]]
        if node <= n_sensors:
            continue
        skip = False
        for o in output_ids:
            skip |= node == o
        at = h  # insertion point in the sorted prefix, unless already there
        while at > 0 and out[at - 1] > node:
            at -= 1
        if skip or (at > 0 and out[at - 1] == node):
            continue
        for r in range(h, at, -1):
            out[r] = out[r - 1]
        out[at] = node
        h += 1
    return out[:h].copy()


def crossover(mom: Genome, dad: Genome, rng: np.random.Generator, *, average: bool) -> Genome:
    """:func:`ss_taichi.evo.neat.crossover`, compiled (same child, same random numbers drawn)."""
    lay = mom.layout
    innov, src, dst, weight, mutnum, enabled, recurrent, hidden = _crossover_kernel(
        mom.innov, mom.src, mom.dst, mom.weight, mom.mutnum, mom.enabled, mom.recurrent,
        dad.innov, dad.src, dad.dst, dad.weight, dad.mutnum, dad.enabled, dad.recurrent,
        stream_state(rng).words, bool(average), lay.n_sensors, _output_ids(lay))
    return _genome(innov, src, dst, weight, mutnum, enabled, recurrent, tuple(hidden.tolist()), lay)


def _genome(innov, src, dst, weight, mutnum, enabled, recurrent, hidden: tuple, layout) -> Genome:
    """A :class:`Genome` from arrays that already have its dtypes and a sorted ``hidden`` (skips the conversions)."""
    g = Genome.__new__(Genome)
    g.innov, g.src, g.dst, g.weight, g.mutnum, g.enabled, g.recurrent = innov, src, dst, weight, mutnum, enabled, \
        recurrent
    g.hidden, g.layout = hidden, layout
    return g


@lru_cache(maxsize=8)
def _output_ids(layout) -> np.ndarray:
    """``(n_outputs,)`` int64 output node ids of a (frozen, hashable) layout."""
    return np.array(layout.output_ids, np.int64)


# ----------------------------------------------------------------------------------------------- mutation
@_jit
def _nonstructural_kernel(weight, mutnum, enabled, src, words, buffer, weights_prob, power, toggle_prob, reenable_prob):
    """The non-structural branch of :func:`ss_taichi.evo.neat.mutate`, in place on a genome's ``(G,)`` arrays:
    weight mutation (:func:`~ss_taichi.evo.neat.mutate_weights`), toggle, re-enable, each with its probability."""
    n = weight.shape[0]
    if next_double(words) < weights_prob and n:
        severe = next_double(words) < 0.5
        step = uniform_array(words, -power, power, n)
        u = random_array(words, n)
        tail_from = 0.8 * n
        for i in range(n):
            if severe:
                g, c = 0.3, 0.1
            elif n >= 10 and i > tail_from:
                g, c = 0.5, 0.3
            else:
                g, c = 0.0, 0.0
            w = weight[i]
            if u[i] > g:
                w = w + step[i]
            elif u[i] > c:
                w = step[i]
            weight[i] = min(max(w, -WEIGHT_CAP), WEIGHT_CAP)
            mutnum[i] = weight[i]
    if next_double(words) < toggle_prob and n:
        i = integers(words, buffer, 0, n)
        if enabled[i]:
            for q in range(n):
                if q != i and enabled[q] and src[q] == src[i]:
                    enabled[i] = False
                    break
        else:
            enabled[i] = True
    if next_double(words) < reenable_prob:
        for q in range(n):
            if not enabled[q]:
                enabled[q] = True
                break


@_jit
def _is_recurrent_link(src, dst, enabled, recurrent, potin, potout):
    """:func:`ss_taichi.evo.neat._is_recur`: ``potin == potout`` or ``potout`` reaches ``potin`` over enabled
    non-recurrent links (a depth-first search on the gene list)."""
    if potin == potout:
        return True
    n = src.shape[0]
    stack = np.empty(n + 1, np.int64)
    seen = np.zeros(n, np.bool_)  # gene already followed
    stack[0] = potin
    top = 1
    while top:
        top -= 1
        node = stack[top]
        for q in range(n):
            if dst[q] == node and enabled[q] and not recurrent[q] and not seen[q]:
                seen[q] = True
                if src[q] == potout:
                    return True
                stack[top] = src[q]
                top += 1
    return False


@_jit
def _add_link_search(src, dst, enabled, recurrent, nodes, n_sensors, output_ids, outputs_recurrent, words, buffer,
                     tries,
                     recur_only_prob):
    """The search of :func:`ss_taichi.evo.neat.mutate_add_link`: returns ``(found, n1, n2, do_recur)``.

    ``nodes`` is the genome's sorted ``(N,)`` node ids (:meth:`Genome.node_ids`).
    """
    n_nodes = nodes.shape[0]
    do_recur = next_double(words) < recur_only_prob
    n = src.shape[0]
    for _ in range(tries):
        if do_recur and next_double(words) > 0.5:
            a = integers(words, buffer, n_sensors, n_nodes)
            b = a
        else:
            a = integers(words, buffer, 0, n_nodes)
            b = integers(words, buffer, n_sensors, n_nodes)
        n1, n2 = nodes[a], nodes[b]
        exists = False
        for q in range(n):
            if src[q] == n1 and dst[q] == n2 and recurrent[q] == do_recur:
                exists = True
                break
        if exists:
            continue
        recur = False
        if outputs_recurrent:
            for o in output_ids:
                if n1 == o or n2 == o:
                    recur = True
        if not recur:
            recur = _is_recurrent_link(src, dst, enabled, recurrent, n1, n2)
        if recur == do_recur:
            return True, n1, n2, do_recur
    return False, 0, 0, do_recur


def mutate(genome: Genome, tracker: InnovationTracker, rng: np.random.Generator, p: NeatParams) -> None:
    """:func:`ss_taichi.evo.neat.mutate`, compiled (same genome, same random numbers drawn), in place."""
    if rng.random() < p.mutate_add_node_prob:
        neat.mutate_add_node(genome, tracker, rng, p.add_node_tries)  # rare; its innovation memory is a dict
        return
    st = stream_state(rng)
    if rng.random() < p.mutate_add_link_prob:
        lay = genome.layout
        found, n1, n2, do_recur = _add_link_search(
            genome.src, genome.dst, genome.enabled, genome.recurrent, np.asarray(genome.node_ids(), np.int64),
            lay.n_sensors, _output_ids(lay), p.outputs_recurrent, st.words, st.buffer, p.newlink_tries,
            p.recur_only_prob)
        if found:
            neat.add_found_link(genome, tracker, rng, int(n1), int(n2), bool(do_recur))
    else:
        _nonstructural_kernel(genome.weight, genome.mutnum, genome.enabled, genome.src, st.words, st.buffer,
                              p.mutate_link_weights_prob, p.weight_mut_power, p.mutate_toggle_enable_prob,
                              p.mutate_gene_reenable_prob)


# --------------------------------------------------------------------------- whole offspring in one call
#: what the compiled part of a mutation left for Python (the innovation memory): nothing, a node split, a found link
_DONE, _ADD_NODE, _ADD_LINK = 0, 1, 2


@_jit
def _node_ids(n_sensors, output_ids, hidden):
    """:meth:`Genome.node_ids` as ``(N,)`` int64: the sensors, the outputs and the hidden nodes, sorted."""
    n_out, n_hid = output_ids.shape[0], hidden.shape[0]
    nodes = np.empty(n_sensors + n_out + n_hid, np.int64)
    for i in range(n_sensors):
        nodes[i] = i + 1
    for i in range(n_out):
        nodes[n_sensors + i] = output_ids[i]
    for i in range(n_hid):
        nodes[n_sensors + n_out + i] = hidden[i]
    return np.sort(nodes)


@_jit
def _mutation_step(src, dst, weight, mutnum, enabled, recurrent, hidden, words, buffer, n_sensors, output_ids,
                   outputs_recurrent, add_node_prob, add_link_prob, newlink_tries, recur_only_prob, weights_prob, power,
                   toggle_prob, reenable_prob):
    """:func:`mutate` on a genome's arrays up to the innovation memory: the draws of its branches in the same order,
    the non-structural branch in place. Returns ``(outcome, n1, n2, do_recur)``: ``_ADD_NODE`` (Python splits a
    link), ``_ADD_LINK`` with the link ``n1 -> n2`` found (Python numbers it), or ``_DONE``."""
    if next_double(words) < add_node_prob:
        return _ADD_NODE, 0, 0, False
    if next_double(words) < add_link_prob:
        found, n1, n2, do_recur = _add_link_search(src, dst, enabled, recurrent, _node_ids(n_sensors, output_ids, hidden),
                                                   n_sensors, output_ids, outputs_recurrent, words, buffer,
                                                   newlink_tries, recur_only_prob)
        return (_ADD_LINK if found else _DONE), n1, n2, do_recur
    _nonstructural_kernel(weight, mutnum, enabled, src, words, buffer, weights_prob, power, toggle_prob, reenable_prob)
    return _DONE, 0, 0, False


@_jit
def _mate_kernel(m_innov, m_src, m_dst, m_w, m_mut, m_en, m_rec, d_innov, d_src, d_dst, d_w, d_mut, d_en, d_rec,
                 words, buffer, average, identical, n_sensors, output_ids, mate_only_prob, outputs_recurrent,
                 add_node_prob, add_link_prob, newlink_tries, recur_only_prob, weights_prob, power, toggle_prob,
                 reenable_prob):
    """:func:`ss_taichi.evo.neat.mate` up to the innovation memory: the child's genes (as :func:`_crossover_kernel`
    returns them) and the mutation's outcome (:func:`_mutation_step`)."""
    innov, src, dst, weight, mutnum, enabled, recurrent, hidden = _crossover_kernel(
        m_innov, m_src, m_dst, m_w, m_mut, m_en, m_rec, d_innov, d_src, d_dst, d_w, d_mut, d_en, d_rec, words,
        average, n_sensors, output_ids)
    same = identical
    if not same and m_innov.shape[0] == d_innov.shape[0]:
        same = True
        for i in range(m_innov.shape[0]):
            if m_innov[i] != d_innov[i] or m_mut[i] != d_mut[i]:
                same = False
                break
    outcome, n1, n2, do_recur = _DONE, 0, 0, False
    if next_double(words) > mate_only_prob or same:  # the draw first, as the reference's ``or`` makes it
        outcome, n1, n2, do_recur = _mutation_step(
            src, dst, weight, mutnum, enabled, recurrent, hidden, words, buffer, n_sensors, output_ids,
            outputs_recurrent, add_node_prob, add_link_prob, newlink_tries, recur_only_prob, weights_prob, power,
            toggle_prob, reenable_prob)
    return innov, src, dst, weight, mutnum, enabled, recurrent, hidden, outcome, n1, n2, do_recur


@_jit
def _mutated_copy_kernel(src, dst, weight, mutnum, enabled, recurrent, hidden, words, buffer, n_sensors, output_ids,
                         outputs_recurrent, add_node_prob, add_link_prob, newlink_tries, recur_only_prob, weights_prob,
                         power, toggle_prob, reenable_prob):
    """:func:`_mutation_step` on a copy's arrays, as :func:`mutated_copy` calls it (the one entry from Python, so that
    ``bench search --kernel-times`` can time it without touching what compiled code calls)."""
    return _mutation_step(src, dst, weight, mutnum, enabled, recurrent, hidden, words, buffer, n_sensors, output_ids,
                          outputs_recurrent, add_node_prob, add_link_prob, newlink_tries, recur_only_prob, weights_prob,
                          power, toggle_prob, reenable_prob)


def _finish(child: Genome, outcome: int, n1: int, n2: int, do_recur: bool, tracker: InnovationTracker,
            rng: np.random.Generator, p: NeatParams) -> Genome:
    """The innovation-memory part of a structural mutation the compiled part chose, in Python (its dicts)."""
    if outcome == _ADD_NODE:
        neat.mutate_add_node(child, tracker, rng, p.add_node_tries)
    elif outcome == _ADD_LINK:
        neat.add_found_link(child, tracker, rng, int(n1), int(n2), bool(do_recur))
    return child


def _mutation_args(p: NeatParams) -> tuple:
    return (bool(p.outputs_recurrent), float(p.mutate_add_node_prob), float(p.mutate_add_link_prob),
            int(p.newlink_tries), float(p.recur_only_prob), float(p.mutate_link_weights_prob),
            float(p.weight_mut_power), float(p.mutate_toggle_enable_prob), float(p.mutate_gene_reenable_prob))


def mate(mom: Genome, dad: Genome, tracker: InnovationTracker, rng: np.random.Generator, p: NeatParams, *,
         average: bool, identical: bool = False) -> Genome:
    """:func:`ss_taichi.evo.neat.mate`, compiled (the same child, the same draws)."""
    lay = mom.layout
    st = stream_state(rng)
    innov, src, dst, weight, mutnum, enabled, recurrent, hidden, outcome, n1, n2, do_recur = _mate_kernel(
        mom.innov, mom.src, mom.dst, mom.weight, mom.mutnum, mom.enabled, mom.recurrent,
        dad.innov, dad.src, dad.dst, dad.weight, dad.mutnum, dad.enabled, dad.recurrent,
        st.words, st.buffer, bool(average), bool(identical), lay.n_sensors, _output_ids(lay), float(p.mate_only_prob),
        *_mutation_args(p))
    child = _genome(innov, src, dst, weight, mutnum, enabled, recurrent, tuple(hidden.tolist()), lay)
    return _finish(child, outcome, n1, n2, do_recur, tracker, rng, p)


def mutated_copy(mom: Genome, tracker: InnovationTracker, rng: np.random.Generator, p: NeatParams) -> Genome:
    """:func:`ss_taichi.evo.neat.mutated_copy`, compiled (the same child, the same draws)."""
    child = mom.copy()
    lay = mom.layout
    st = stream_state(rng)
    outcome, n1, n2, do_recur = _mutated_copy_kernel(
        child.src, child.dst, child.weight, child.mutnum, child.enabled, child.recurrent,
        np.asarray(child.hidden, np.int64), st.words, st.buffer, lay.n_sensors, _output_ids(lay), *_mutation_args(p))
    return _finish(child, outcome, n1, n2, do_recur, tracker, rng, p)
