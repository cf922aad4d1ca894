"""NEAT genomes (the maze controllers, the soft robots' CPPNs): innovations, mutation, crossover, compatibility.

One concept in one module: the genome and its operators (longer than most modules because every operator of
the benchmark's rtNEAT copy is here, each beside the data layout it works on).

The operators follow the benchmark's rtNEAT copy as described in ``maze-domain.md`` §7.4–§7.6 and §8
(Lehman's Novelty Search C++, on which the thesis' software is built, thesis Appendix A / Table A.1).
Genes are stored as small parallel NumPy arrays sorted by innovation number, which keeps the per-birth
bookkeeping lean and lets compatibility be vectorised one-against-many (:func:`compatibility_many`).

Documented departures (see ``docs/algorithms.md``):

* Trait mutations change no behaviour (plasticity is off) and draw no random numbers here.
* Random numbers come from a ``numpy.random.Generator``; runs are therefore not bit-identical to the C++.
* The recurrence test of add-link is an exact reachability test (the original caps its recursion at
  ``nodes**2`` visits, which only matters for pathological genomes).
* A reused split innovation whose node id is already present in the genome (the same gene split twice
  after a re-enable) gets fresh ids instead of duplicating a node.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, ClassVar

import numpy as np

from ss_taichi.networks import ACTIVATIONS, KIND_CODES, Connection, FlatNetworks, Network, Node

__all__ = [
    "Layout",
    "NeatParams",
    "Genome",
    "InnovationTracker",
    "seed_genome",
    "network_from_spec",
    "SpecBatch",
    "GenomeBatch",
    "spawn_genome",
    "mutate",
    "mutate_weights",
    "mutate_add_node",
    "mutate_add_link",
    "add_found_link",
    "mutate_toggle_enable",
    "mutate_gene_reenable",
    "crossover",
    "mate",
    "mutated_copy",
    "compatibility",
    "compatibility_many",
    "WEIGHT_CAP",
]

#: Weights are clamped to ``[-WEIGHT_CAP, WEIGHT_CAP]`` after every weight mutation (maze-domain.md §7.5).
WEIGHT_CAP = 3.0


@dataclass(frozen=True)
class Layout:
    """Fixed node ids of a controller: bias 1, inputs 2..n_inputs+1, seed hidden, outputs (maze-domain.md §8)."""

    n_inputs: int = 10
    n_outputs: int = 2

    @property
    def n_sensors(self) -> int:
        return self.n_inputs + 1

    @property
    def seed_hidden(self) -> int:
        return self.n_sensors + 1

    @property
    def output_ids(self) -> tuple[int, ...]:
        return tuple(range(self.n_sensors + 2, self.n_sensors + 2 + self.n_outputs))

    @property
    def first_free_node(self) -> int:
        return self.n_sensors + 2 + self.n_outputs


@dataclass(frozen=True)
class NeatParams:
    """rtNEAT parameters (maze.ne, maze-domain.md §9; thesis Table A.1). Validation lives in ``algorithms``."""

    weight_mut_power: float = 0.8
    disjoint_coeff: float = 1.0
    excess_coeff: float = 1.0
    mutdiff_coeff: float = 3.0
    compat_threshold: float = 4.0
    compat_floor: float = 0.3
    compat_step: float = 0.1
    species_target: int = 16
    compat_period: int = 12
    survival_thresh: float = 0.4
    mutate_only_prob: float = 0.3
    mutate_link_weights_prob: float = 0.6
    mutate_toggle_enable_prob: float = 0.1
    mutate_gene_reenable_prob: float = 0.05
    mutate_add_node_prob: float = 0.005
    mutate_add_link_prob: float = 0.10
    interspecies_mate_rate: float = 0.001
    mate_multipoint_prob: float = 0.6
    mate_multipoint_avg_prob: float = 0.4
    mate_only_prob: float = 0.2
    recur_only_prob: float = 0.2
    newlink_tries: int = 40
    add_node_tries: int = 20
    spawn_weight_range: float = 1.0
    #: Births after which the innovation memory is cleared; 0 = never (the real-time loop never clears it).
    innovation_reset_births: int = 0
    #: Links touching an output count as recurrent, the rule the maze code's comment states ("CONSIDER connections
    #: out of outputs recurrent"). Its test compares a node's NEURON / SENSOR type with OUTPUT, a value of another
    #: enum, so in the C++ it never fires: False (the default) is what the original does (docs/algorithms.md
    #: decision 48); True applies the rule as intended. CPPNs need False.
    outputs_recurrent: bool = False

    #: Fields whose default changed, at their default before (:func:`~ss_taichi.evo.params.as_recorded_before`: a
    #: run directory recorded with that value resumes with it, as its checkpoint does).
    EARLIER_DEFAULTS: ClassVar[dict[str, Any]] = {"outputs_recurrent": True}


class Genome:
    """A NEAT genome: genes sorted by innovation number, plus the list of hidden node ids.

    Attributes (``G`` = number of genes):
        innov: ``(G,)`` int64 innovation numbers, strictly increasing.
        src, dst: ``(G,)`` int64 node ids of each link.
        weight: ``(G,)`` float64 link weights.
        mutnum: ``(G,)`` float64 mutation numbers (the weight after the last weight mutation, §7.6).
        enabled: ``(G,)`` bool.
        recurrent: ``(G,)`` bool recurrence flag (bookkeeping only; activation ignores it).
        hidden: sorted tuple of hidden node ids.
    """

    __slots__ = ("innov", "src", "dst", "weight", "mutnum", "enabled", "recurrent", "hidden", "layout")

    def __init__(self, innov, src, dst, weight, mutnum, enabled, recurrent, hidden, layout: Layout) -> None:
        self.innov = np.asarray(innov, dtype=np.int64)
        self.src = np.asarray(src, dtype=np.int64)
        self.dst = np.asarray(dst, dtype=np.int64)
        self.weight = np.asarray(weight, dtype=np.float64)
        self.mutnum = np.asarray(mutnum, dtype=np.float64)
        self.enabled = np.asarray(enabled, dtype=bool)
        self.recurrent = np.asarray(recurrent, dtype=bool)
        self.hidden = tuple(sorted(hidden))
        self.layout = layout

    # ------------------------------------------------------------------ basics
    def __len__(self) -> int:
        return int(self.innov.shape[0])

    def copy(self) -> Genome:
        g = Genome.__new__(Genome)  # the arrays are already typed and ``hidden`` sorted: skip __init__
        g.innov, g.src, g.dst = self.innov.copy(), self.src.copy(), self.dst.copy()
        g.weight, g.mutnum = self.weight.copy(), self.mutnum.copy()
        g.enabled, g.recurrent = self.enabled.copy(), self.recurrent.copy()
        g.hidden, g.layout = self.hidden, self.layout
        return g

    def __getstate__(self):
        return {k: getattr(self, k) for k in self.__slots__}

    def __setstate__(self, state) -> None:
        for k, v in state.items():
            object.__setattr__(self, k, v)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Genome):
            return NotImplemented
        return (self.hidden == other.hidden and self.layout == other.layout
                and all(np.array_equal(getattr(self, k), getattr(other, k))
                        for k in ("innov", "src", "dst", "weight", "mutnum", "enabled", "recurrent")))

    __hash__ = None  # mutable arrays

    def node_ids(self) -> list[int]:
        """All node ids sorted (the original's node list order: sensors, seed hidden, outputs, added)."""
        lay = self.layout
        return sorted([*range(1, lay.n_sensors + 1), *lay.output_ids, *self.hidden])

    @property
    def n_connections(self) -> int:
        """Number of enabled links (genome complexity as reported in the thesis)."""
        return int(np.count_nonzero(self.enabled))

    @property
    def n_hidden(self) -> int:
        return len(self.hidden)

    def insert_genes(self, innov, src, dst, weight, mutnum, enabled, recurrent) -> None:
        """Insert genes keeping innovation order (the original's ``add_gene``)."""
        innov = np.atleast_1d(np.asarray(innov, np.int64))
        pos = np.searchsorted(self.innov, innov)
        self.innov = np.insert(self.innov, pos, innov)
        self.src = np.insert(self.src, pos, src)
        self.dst = np.insert(self.dst, pos, dst)
        self.weight = np.insert(self.weight, pos, weight)
        self.mutnum = np.insert(self.mutnum, pos, mutnum)
        self.enabled = np.insert(self.enabled, pos, enabled)
        self.recurrent = np.insert(self.recurrent, pos, recurrent)

    # ----------------------------------------------------------------- compile
    def to_network(self) -> Network:
        """Compile to a :class:`Network`: nodes sorted by id, connections in gene (innovation) order."""
        return network_from_spec(self.layout, self.spec())

    def spec(self) -> tuple:
        """Compact, cheaply picklable phenotype description (see :func:`network_from_spec`)."""
        return (self.hidden, self.src.tolist(), self.dst.tolist(), self.weight.tolist(), self.enabled.tolist())


def network_from_spec(layout: Layout, spec: tuple) -> Network:
    """Build the :class:`Network` of a :meth:`Genome.spec` ``(hidden, src, dst, weight, enabled)``."""
    hidden, src, dst, weight, enabled = spec
    return Network(_nodes(layout, tuple(hidden)), tuple(map(Connection, src, dst, weight, enabled)))


class _PhenotypeBatch(Sequence):
    """A batch of phenotype descriptions (``items``), read as a sequence of :class:`Network` objects compiled
    lazily by :meth:`_network`; slices are batches of the same kind."""

    def __init__(self, layout: Layout, items: Sequence) -> None:
        self.layout = layout
        self.items = list(items)

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return type(self)(self.layout, self.items[i])
        return self._network(self.items[i])

    def _network(self, item) -> Network:
        raise NotImplementedError


class SpecBatch(_PhenotypeBatch):
    """A batch of :meth:`Genome.spec` phenotypes, read as a sequence of :class:`Network` objects.

    Items are compiled lazily (:func:`network_from_spec`); :meth:`to_flat` gives the batch's
    :class:`~ss_taichi.networks.FlatNetworks` straight from the specs, which is what
    :func:`~ss_taichi.networks.pack_networks` uses — so the evaluation path builds no objects.
    """

    def _network(self, item) -> Network:
        return network_from_spec(self.layout, item)

    def to_flat(self) -> FlatNetworks:
        specs, chain = self.items, itertools.chain.from_iterable
        total = sum(len(sp[1]) for sp in specs)
        return _flat_networks(
            self.layout, [sp[0] for sp in specs], np.fromiter((len(sp[1]) for sp in specs), np.int64, len(specs)),
            np.fromiter(chain(sp[1] for sp in specs), np.int64, total),
            np.fromiter(chain(sp[2] for sp in specs), np.int64, total),
            np.fromiter(chain(sp[3] for sp in specs), np.float64, total),
            np.fromiter(chain(sp[4] for sp in specs), bool, total))


class GenomeBatch(_PhenotypeBatch):
    """A batch of :class:`Genome` phenotypes, read as a sequence of :class:`Network` objects, whose
    :meth:`to_flat` concatenates the genomes' own gene arrays (no :meth:`Genome.spec` lists in between): the same
    :class:`~ss_taichi.networks.FlatNetworks` as a :class:`SpecBatch` of the genomes' specs."""

    def _network(self, item) -> Network:
        return network_from_spec(self.layout, item.spec())

    def to_flat(self) -> FlatNetworks:
        genomes = self.items

        def joined(field: str, dtype) -> np.ndarray:
            parts = [getattr(g, field) for g in genomes]
            return np.concatenate(parts).astype(dtype, copy=False) if parts else np.zeros(0, dtype)

        return _flat_networks(self.layout, [g.hidden for g in genomes],
                              np.fromiter((len(g.src) for g in genomes), np.int64, len(genomes)),
                              joined("src", np.int64), joined("dst", np.int64), joined("weight", np.float64),
                              joined("enabled", bool))


def _flat_networks(layout: Layout, hidden: Sequence, link_count: np.ndarray, src: np.ndarray, dst: np.ndarray,
                   weight: np.ndarray, enabled: np.ndarray) -> FlatNetworks:
    """:class:`~ss_taichi.networks.FlatNetworks` of networks with hidden-node sets ``hidden[i]`` and the
    ``link_count[i]`` links of network ``i`` next in ``src`` / ``dst`` / ``weight`` / ``enabled``."""
    node_arrays = [_node_arrays(layout, tuple(h)) for h in hidden]
    none = np.zeros(0, np.int64)
    return FlatNetworks(
        node_count=np.fromiter((a[0].size for a in node_arrays), np.int64, len(node_arrays)),
        node_id=np.concatenate([a[0] for a in node_arrays]) if node_arrays else none,
        node_kind=np.concatenate([a[1] for a in node_arrays]) if node_arrays else none,
        node_activation=np.concatenate([a[2] for a in node_arrays]) if node_arrays else none,
        link_count=link_count, link_src=src, link_dst=dst, link_weight=weight, link_enabled=enabled)


@lru_cache(maxsize=4096)
def _node_arrays(layout: Layout, hidden: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(ids, kind codes, activation codes)`` of :func:`_nodes` (cached like it)."""
    nodes = _nodes(layout, hidden)
    return (np.array([n.id for n in nodes], np.int64), np.array([KIND_CODES[n.kind] for n in nodes], np.int64),
            np.array([ACTIVATIONS[n.activation] for n in nodes], np.int64))


@lru_cache(maxsize=4096)
def _nodes(layout: Layout, hidden: tuple[int, ...]) -> tuple[Node, ...]:
    """Nodes sorted by id for a hidden-id set (few distinct sets per run: cached)."""
    return tuple(sorted(_static_nodes(layout) + tuple(_hidden_node(h) for h in hidden), key=lambda n: n.id))


@lru_cache(maxsize=8)
def _static_nodes(layout: Layout) -> tuple[Node, ...]:
    sensors = (Node(1, "bias", "identity"),) + tuple(Node(i, "input", "identity")
                                                     for i in range(2, layout.n_sensors + 1))
    return sensors + tuple(Node(i, "output", "sigmoid") for i in layout.output_ids)


@lru_cache(maxsize=4096)
def _hidden_node(node_id: int) -> Node:
    return Node(node_id, "hidden", "sigmoid")


def seed_genome(layout: Layout | None = None) -> Genome:
    """The 11 -> 1 -> 2 start genome with zero weights (maze-domain.md §8; innovations 1..13)."""
    layout = layout or Layout()
    h = layout.seed_hidden
    src = [*range(1, layout.n_sensors + 1), *([h] * layout.n_outputs)]
    dst = [*([h] * layout.n_sensors), *layout.output_ids]
    g = len(src)
    return Genome(np.arange(1, g + 1), src, dst, np.zeros(g), np.zeros(g), np.ones(g, bool),
                  np.zeros(g, bool), (h,), layout)


def spawn_genome(seed: Genome, rng: np.random.Generator, weight_range: float = 1.0) -> Genome:
    """A copy of ``seed`` with every weight replaced by U[-weight_range, weight_range] (§7.2); mutnum = weight."""
    g = seed.copy()
    g.weight = rng.uniform(-weight_range, weight_range, len(g))
    g.mutnum = g.weight.copy()
    return g


class InnovationTracker:
    """Per-run innovation memory (the original's ``pop->innovations`` list, kept as dicts).

    The same structural mutation in the same run gets the same innovation number(s): a new link is keyed by
    ``(src, dst, recurrent)`` and also reuses the first occurrence's weight, as the original does; a node split
    is keyed by ``(src, dst, split innovation)`` and reuses the new node id and both innovation numbers.
    The original real-time loop never clears this memory, so neither do we by default
    (``NeatParams.innovation_reset_births`` > 0 clears it every that many births, like generational NEAT).
    """

    def __init__(self, next_innov: int, next_node: int) -> None:
        self.next_innov = int(next_innov)
        self.next_node = int(next_node)
        self.links: dict[tuple[int, int, bool], tuple[int, float]] = {}
        self.splits: dict[tuple[int, int, int], tuple[int, int, int]] = {}

    @classmethod
    def for_seed(cls, seed: Genome) -> InnovationTracker:
        return cls(int(seed.innov.max()) + 1, seed.layout.first_free_node)

    def clear(self) -> None:
        self.links.clear()
        self.splits.clear()


# ---------------------------------------------------------------------------------------- mutations
def mutate_weights(genome: Genome, rng: np.random.Generator, power: float = 0.8) -> None:
    """Uniform severe/non-severe weight mutation with rate 1.0 (maze-domain.md §7.5), in place.

    Per call ``severe`` w.p. 0.5. Per gene: step ``U[-power, power]`` and ``u ~ U[0, 1)``; perturb if
    ``u > g``, replace if ``c < u <= g``, else unchanged, with (g, c) = (0.3, 0.1) when severe, (0.5, 0.3) for
    genes with index > 0.8 G in genomes of >= 10 genes, else (0, 0). Then clamp to ±3 and set mutnum = weight.
    """
    n = len(genome)
    if n == 0:
        return
    severe = rng.random() < 0.5
    step = rng.uniform(-power, power, n)
    u = rng.random(n)
    # thresholds g, c: scalars where they are uniform (compares the same as full arrays)
    if severe:
        g, c = 0.3, 0.1
    elif n >= 10:
        tail = np.arange(n) > 0.8 * n
        g = np.where(tail, 0.5, 0.0)
        c = np.where(tail, 0.3, 0.0)
    else:
        g = c = 0.0
    w = genome.weight
    w = np.where(u > g, w + step, np.where(u > c, step, w))
    np.minimum(np.maximum(w, -WEIGHT_CAP, out=w), WEIGHT_CAP, out=w)  # = clip (finite weights), cheaper
    genome.weight = w
    genome.mutnum = w.copy()


def mutate_toggle_enable(genome: Genome, rng: np.random.Generator) -> None:
    """Flip one random gene; disable only if its source keeps another enabled outgoing link (§7.4)."""
    n = len(genome)
    if n == 0:
        return
    i = int(rng.integers(n))
    if genome.enabled[i]:
        others = (genome.src == genome.src[i]) & genome.enabled
        others[i] = False
        if others.any():
            genome.enabled[i] = False
    else:
        genome.enabled[i] = True


def mutate_gene_reenable(genome: Genome) -> None:
    """Enable the first disabled gene in genome order (§7.4)."""
    off = np.flatnonzero(~genome.enabled)
    if off.size:
        genome.enabled[off[0]] = True


def mutate_add_node(genome: Genome, tracker: InnovationTracker, rng: np.random.Generator,
                    tries: int = 20) -> bool:
    """Split a random enabled, non-bias link (up to ``tries`` draws): in-link weight 1.0, out-link 0.3 x old."""
    n = len(genome)
    if n == 0:
        return False
    found = -1
    for _ in range(tries):
        i = int(rng.integers(n))
        if genome.enabled[i] and genome.src[i] != 1:
            found = i
            break
    if found < 0:
        return False
    i = found
    genome.enabled[i] = False
    s, d, old_w, old_innov = int(genome.src[i]), int(genome.dst[i]), float(genome.weight[i]), int(genome.innov[i])
    recur = bool(genome.recurrent[i])
    key = (s, d, old_innov)
    hit = tracker.splits.get(key)
    if hit is not None and hit[0] not in genome.hidden:
        node, i1, i2 = hit
    else:
        node = tracker.next_node
        i1, i2 = tracker.next_innov, tracker.next_innov + 1
        tracker.next_node += 1
        tracker.next_innov += 2
        if hit is None:
            tracker.splits[key] = (node, i1, i2)
    # The original gives both new genes mutation number 0 (Gene(..., 0)).
    genome.insert_genes([i1, i2], [s, node], [node, d], [1.0, 0.3 * old_w], [0.0, 0.0], [True, True],
                        [recur, False])
    genome.hidden = tuple(sorted((*genome.hidden, node)))
    return True


def _incoming_ff(genome: Genome) -> dict[int, list[int]]:
    """Sources of each node's enabled non-recurrent incoming links (the phenotype used by ``is_recur``)."""
    mask = genome.enabled & ~genome.recurrent
    incoming: dict[int, list[int]] = {}
    for a, b in zip(genome.src[mask].tolist(), genome.dst[mask].tolist()):
        incoming.setdefault(b, []).append(a)
    return incoming


def _is_recur(incoming: dict[int, list[int]], potin: int, potout: int) -> bool:
    """True if ``potin == potout`` or ``potout`` is an ancestor of ``potin`` via enabled non-recurrent links."""
    if potin == potout:
        return True
    stack, seen = [potin], {potin}
    while stack:
        node = stack.pop()
        for a in incoming.get(node, ()):
            if a == potout:
                return True
            if a not in seen:
                seen.add(a)
                stack.append(a)
    return False


def mutate_add_link(genome: Genome, tracker: InnovationTracker, rng: np.random.Generator,
                    tries: int = 40, recur_only_prob: float = 0.2, outputs_recurrent: bool = False) -> bool:
    """Add a link (maze-domain.md §7.4 step 2, the original ``mutate_add_link``).

    With probability ``recur_only_prob`` look for a recurrent link (each try a self-loop w.p. 0.5), otherwise a
    feed-forward one. A link is recurrent when it closes a cycle, as in the original, whose rule that links
    touching an output count as recurrent never fires (decision 48); ``outputs_recurrent`` applies that rule. A
    novel link gets weight U[-1, 1] (mutnum = weight); a link matching a remembered innovation reuses its number
    and weight (mutnum 0), as the original does.
    """
    nodes = genome.node_ids()
    n_nodes = len(nodes)
    first_ns = genome.layout.n_sensors
    outputs = set(genome.layout.output_ids) if outputs_recurrent else set()
    do_recur = rng.random() < recur_only_prob
    found = False
    n1 = n2 = 0
    existing = set(zip(genome.src.tolist(), genome.dst.tolist(), genome.recurrent.tolist()))
    incoming = _incoming_ff(genome)
    for _ in range(tries):
        if do_recur and rng.random() > 0.5:
            a = b = int(rng.integers(first_ns, n_nodes))
        else:
            a = int(rng.integers(0, n_nodes))
            b = int(rng.integers(first_ns, n_nodes))
        n1, n2 = nodes[a], nodes[b]
        if (n1, n2, do_recur) in existing:
            continue
        recur = n1 in outputs or n2 in outputs or _is_recur(incoming, n1, n2)
        if recur == do_recur:
            found = True
            break
    if not found:
        return False
    add_found_link(genome, tracker, rng, n1, n2, do_recur)
    return True


def add_found_link(genome: Genome, tracker: InnovationTracker, rng: np.random.Generator, n1: int, n2: int,
                   do_recur: bool) -> None:
    """The end of :func:`mutate_add_link` once its search found the link ``n1 -> n2``: the remembered innovation
    (number and weight, mutnum 0) or a new one with weight U[-1, 1]; a disabled copy already present is re-enabled."""
    key = (n1, n2, do_recur)
    hit = tracker.links.get(key)
    if hit is None:
        w = float(rng.random() * (1.0 if rng.random() > 0.5 else -1.0))
        innov = tracker.next_innov
        tracker.next_innov += 1
        tracker.links[key] = (innov, w)
        mut = w
    else:
        innov, w = hit
        mut = 0.0
    if np.any(genome.innov == innov):
        # Same link innovation already present (e.g. disabled copy): the original would duplicate it; we
        # re-enable instead so that innovation numbers stay unique within a genome.
        genome.enabled[genome.innov == innov] = True
        return
    genome.insert_genes([innov], [n1], [n2], [w], [mut], [True], [do_recur])


def mutate(genome: Genome, tracker: InnovationTracker, rng: np.random.Generator, p: NeatParams) -> None:
    """One mutation event (exclusive order: add-node, else add-link, else the non-structural ones), in place."""
    if rng.random() < p.mutate_add_node_prob:
        mutate_add_node(genome, tracker, rng, p.add_node_tries)
    elif rng.random() < p.mutate_add_link_prob:
        mutate_add_link(genome, tracker, rng, p.newlink_tries, p.recur_only_prob, p.outputs_recurrent)
    else:
        # Trait mutations (random/link/node trait) have no effect and draw nothing here.
        if rng.random() < p.mutate_link_weights_prob:
            mutate_weights(genome, rng, p.weight_mut_power)
        if rng.random() < p.mutate_toggle_enable_prob:
            mutate_toggle_enable(genome, rng)
        if rng.random() < p.mutate_gene_reenable_prob:
            mutate_gene_reenable(genome)


# ---------------------------------------------------------------------------------------- crossover
def crossover(mom: Genome, dad: Genome, rng: np.random.Generator, *, average: bool) -> Genome:
    """Multipoint (``average=False``) or multipoint-average crossover (maze-domain.md §7.4).

    Genes are aligned by innovation number. Matching genes come from a random parent (or have their weight and
    mutation number averaged); a matching gene is disabled w.p. 0.75 when either copy is disabled (a copied
    disabled gene stays disabled). All disjoint and excess genes of both parents are inherited. A gene is dropped
    if it duplicates a link already in the child: same (src, dst, recurrent), or the reversed pair when both are
    non-recurrent.
    """
    # Small genomes (tens of genes): a Python merge over lists beats many tiny NumPy calls.
    m_in, d_in = mom.innov.tolist(), dad.innov.tolist()
    m_rows = list(zip(m_in, mom.src.tolist(), mom.dst.tolist(), mom.weight.tolist(), mom.mutnum.tolist(),
                      mom.enabled.tolist(), mom.recurrent.tolist()))
    d_rows = list(zip(d_in, dad.src.tolist(), dad.dst.tolist(), dad.weight.tolist(), dad.mutnum.tolist(),
                      dad.enabled.tolist(), dad.recurrent.tolist()))
    same = m_in == d_in  # most matings: the same innovations, every gene matches, in order
    n_match = len(m_in) if same else len(set(m_in).intersection(d_in))
    pick_mom = disable_draw = []
    if n_match:
        pick_mom = (rng.random(n_match) < 0.5).tolist()
        disable_draw = (rng.random(n_match) < 0.75).tolist()
    if same:
        if average:
            merged = [(a[0], a[1], a[2], (a[3] + b[3]) / 2.0, (a[4] + b[4]) / 2.0, not (dd and not (a[5] and b[5])),
                       a[6]) for a, b, dd in zip(m_rows, d_rows, disable_draw)]
        else:
            merged = [_pick(a if pm else b, dd and not (a[5] and b[5]))
                      for a, b, pm, dd in zip(m_rows, d_rows, pick_mom, disable_draw)]
    else:
        merged = []
        i = j = k = 0
        nm, nd = len(m_rows), len(d_rows)
        while i < nm or j < nd:
            if j >= nd or (i < nm and m_rows[i][0] < d_rows[j][0]):
                merged.append(m_rows[i])
                i += 1
            elif i >= nm or d_rows[j][0] < m_rows[i][0]:
                merged.append(d_rows[j])
                j += 1
            else:
                a, b = m_rows[i], d_rows[j]
                i += 1
                j += 1
                off = disable_draw[k] and not (a[5] and b[5])
                if average:
                    merged.append((a[0], a[1], a[2], (a[3] + b[3]) / 2.0, (a[4] + b[4]) / 2.0, not off, a[6]))
                else:
                    merged.append(_pick(a if pick_mom[k] else b, off))
                k += 1
    out = []
    seen: set[tuple[int, int, bool]] = set()
    seen_ff: set[tuple[int, int]] = set()
    for gene in merged:
        src, dst, rec = gene[1], gene[2], gene[6]
        key = (src, dst, rec)
        if key in seen or (not rec and (dst, src) in seen_ff):
            continue
        seen.add(key)
        if not rec:
            seen_ff.add((src, dst))
        out.append(gene)
    lay = mom.layout
    fixed = lay.n_sensors
    outs = set(lay.output_ids)
    cols = list(zip(*out)) if out else [[]] * 7
    hidden = {x for x in (*cols[1], *cols[2]) if x > fixed and x not in outs}
    return Genome(cols[0], cols[1], cols[2], cols[3], cols[4], cols[5], cols[6], hidden, lay)


def mate(mom: Genome, dad: Genome, tracker: InnovationTracker, rng: np.random.Generator, p: NeatParams, *,
         average: bool, identical: bool = False) -> Genome:
    """The child of ``mom`` and ``dad`` as rtNEAT makes it after choosing to mate (``Species::reproduce_one``,
    maze-domain.md §7.4): :func:`crossover`, then :func:`mutate` unless the ``mate_only_prob`` draw says mating only,
    except that a child of identical parents (``identical``: one organism, or the same genes and mutation numbers)
    is always mutated. The draw is made either way."""
    child = crossover(mom, dad, rng, average=average)
    # δ = 0 exactly iff same innovations and equal mutation numbers (no need to compute δ)
    same = identical or (mom.innov.shape == dad.innov.shape and bool((mom.innov == dad.innov).all())
                         and bool((mom.mutnum == dad.mutnum).all()))
    if rng.random() > p.mate_only_prob or same:
        mutate(child, tracker, rng, p)
    return child


def mutated_copy(mom: Genome, tracker: InnovationTracker, rng: np.random.Generator, p: NeatParams) -> Genome:
    """A copy of ``mom``, mutated (:func:`mutate`): rtNEAT's mutation-only offspring."""
    child = mom.copy()
    mutate(child, tracker, rng, p)
    return child


def _pick(c: tuple, off: bool) -> tuple:
    """A matching gene row copied from one parent, disabled if ``off``."""
    return (c[0], c[1], c[2], c[3], c[4], c[5] and not off, c[6])


# ------------------------------------------------------------------------------------ compatibility
def compatibility(a: Genome, b: Genome, p: NeatParams | None = None) -> float:
    """δ = c_d·D + c_e·E + c_w·W̄ without size normalisation (maze-domain.md §7.6; Table A.1 c1, c2, c3)."""
    return float(compatibility_many(a, [b], p)[0])


def compatibility_many(a: Genome, others: list[Genome], p: NeatParams | None = None) -> np.ndarray:
    """Compatibility of ``a`` with each genome in ``others``; returns ``(len(others),)`` float64.

    W̄ is the mean |mutnum difference| over matching genes (0 if none match); excess genes are those beyond the
    other genome's largest innovation number.
    """
    p = p or NeatParams()
    m = len(others)
    if m == 0:
        return np.zeros(0)
    lens = np.array([o.innov.shape[0] for o in others], np.int64)
    ends = np.cumsum(lens)
    total = int(ends[-1])
    la = a.innov.shape[0]
    if total == 0 or la == 0 or (lens == 0).any():
        return _compat_slow(a, others, p)
    b_innov = np.concatenate([o.innov for o in others])
    b_mut = np.concatenate([o.mutnum for o in others])
    starts = ends - lens
    posc = np.minimum(np.searchsorted(a.innov, b_innov), la - 1)
    match = a.innov[posc] == b_innov
    diff = np.abs(a.mutnum[posc] - b_mut)
    diff[~match] = 0.0
    a_max = a.innov[-1]
    stacked = np.stack([match.astype(np.float64), diff, (b_innov > a_max).astype(np.float64)])
    sums = np.add.reduceat(stacked, starts, axis=1)
    n_match, sum_diff, b_excess = sums
    b_max = b_innov[ends - 1]
    a_excess = la - np.searchsorted(a.innov, b_max, side="right")
    excess = a_excess + b_excess
    disjoint = la + lens - 2 * n_match - excess
    wbar = np.divide(sum_diff, n_match, out=np.zeros(m), where=n_match > 0)
    return p.disjoint_coeff * disjoint + p.excess_coeff * excess + p.mutdiff_coeff * wbar


def _compat_slow(a: Genome, others: list[Genome], p: NeatParams) -> np.ndarray:
    """Reference implementation (also covers empty genomes)."""
    out = np.zeros(len(others))
    ai = dict(zip(a.innov.tolist(), a.mutnum.tolist()))
    a_max = max(ai) if ai else -1
    for k, o in enumerate(others):
        bi = dict(zip(o.innov.tolist(), o.mutnum.tolist()))
        b_max = max(bi) if bi else -1
        common = ai.keys() & bi.keys()
        excess = sum(1 for g in ai if g > b_max) + sum(1 for g in bi if g > a_max)
        disjoint = len(ai) + len(bi) - 2 * len(common) - excess
        wbar = sum(abs(ai[g] - bi[g]) for g in common) / len(common) if common else 0.0
        out[k] = p.disjoint_coeff * disjoint + p.excess_coeff * excess + p.mutdiff_coeff * wbar
    return out
