"""NEAT invariants on hand-built genomes (maze-domain.md §7.4–§7.6, §8)."""

from __future__ import annotations

import numpy as np
import pytest

from ss_taichi.evo.neat import (
    WEIGHT_CAP,
    Genome,
    GenomeBatch,
    InnovationTracker,
    Layout,
    NeatParams,
    SpecBatch,
    _compat_slow,
    compatibility,
    compatibility_many,
    crossover,
    mutate,
    mutate_add_link,
    mutate_add_node,
    mutate_gene_reenable,
    mutate_toggle_enable,
    mutate_weights,
    seed_genome,
    spawn_genome,
)
from ss_taichi.networks import pack_networks

LAY = Layout()


def make(innov, mut, src=None, dst=None, enabled=None, hidden=(12,)):
    n = len(innov)
    src = src if src is not None else [1 + (i % 11) for i in range(n)]
    dst = dst if dst is not None else [12] * n
    return Genome(innov, src, dst, mut, mut, enabled if enabled is not None else [True] * n, [False] * n,
                  hidden, LAY)


def test_seed_genome_matches_reference():
    g = seed_genome()
    assert g.innov.tolist() == list(range(1, 14))
    assert g.src.tolist() == list(range(1, 12)) + [12, 12]
    assert g.dst.tolist() == [12] * 11 + [13, 14]
    assert np.all(g.weight == 0) and g.enabled.all() and not g.recurrent.any()
    net = g.to_network()
    assert [n.id for n in net.nodes] == list(range(1, 15))
    assert [n.kind for n in net.nodes] == ["bias"] + ["input"] * 10 + ["hidden", "output", "output"]
    packed = pack_networks([net])
    assert packed.n_nodes[0] == 14 and packed.output_index[0].tolist() == [12, 13]


def test_spawn_randomises_weights_in_unit_range(rng):
    g = spawn_genome(seed_genome(), rng)
    assert np.all(np.abs(g.weight) <= 1.0) and np.unique(g.weight).size == 13
    assert np.array_equal(g.mutnum, g.weight)
    assert np.all(seed_genome().weight == 0)  # the seed itself is untouched


def test_compatibility_hand_computed():
    a = make([1, 2, 3, 5], [0.0, 0.0, 0.0, 0.0])
    b = make([1, 2, 4, 6, 7], [1.0, 0.5, 0.0, 0.0, 0.0])
    # matching 1, 2 (W = (1 + 0.5)/2); disjoint: 3, 5 (a), 4 (b); excess: 6, 7 (b beyond a's max 5)
    assert compatibility(a, b) == pytest.approx(3 * 1.0 + 2 * 1.0 + 3.0 * 0.75)
    p = NeatParams(disjoint_coeff=2.0, excess_coeff=10.0, mutdiff_coeff=1.0)
    assert compatibility(a, b, p) == pytest.approx(3 * 2.0 + 2 * 10.0 + 0.75)
    assert compatibility(a, a) == 0.0
    assert compatibility(b, a) == pytest.approx(compatibility(a, b))


def test_compatibility_many_matches_reference(rng):
    gens = []
    for _ in range(30):
        innov = np.sort(rng.choice(np.arange(1, 60), size=rng.integers(1, 25), replace=False))
        gens.append(make(innov, rng.normal(size=len(innov))))
    p = NeatParams(disjoint_coeff=1.5, excess_coeff=0.5)
    for a in gens[:5]:
        np.testing.assert_allclose(compatibility_many(a, gens, p), _compat_slow(a, gens, p))


def test_weight_mutation_caps_and_sets_mutnum(rng):
    g = spawn_genome(seed_genome(), rng)
    for _ in range(200):
        mutate_weights(g, rng, power=2.5)
        assert np.all(np.abs(g.weight) <= WEIGHT_CAP)
        assert np.array_equal(g.mutnum, g.weight)
    assert np.abs(g.weight).max() == WEIGHT_CAP  # the cap was actually hit


def test_weight_mutation_zero_power_only_replaces_with_zero(rng):
    g = spawn_genome(seed_genome(), rng)
    before = g.weight.copy()
    mutate_weights(g, rng, power=0.0)
    changed = g.weight != before
    assert np.all(g.weight[changed] == 0.0)  # perturb adds 0; "cold" replacement sets the step (0)


def test_add_node_innovations_shared_within_run(rng):
    tracker = InnovationTracker.for_seed(seed_genome())
    assert (tracker.next_innov, tracker.next_node) == (14, 15)
    a = spawn_genome(seed_genome(), rng)
    b = a.copy()
    # Force the same split: only gene innov 12 (12 -> 13) is eligible.
    for g in (a, b):
        g.enabled[:] = False
        g.enabled[11] = True
        assert mutate_add_node(g, tracker, rng, tries=500)
    assert a.hidden == b.hidden == (12, 15)
    assert a.innov.tolist() == b.innov.tolist() == list(range(1, 16))
    k = a.innov.tolist().index(14)
    assert (a.src[k], a.dst[k], a.weight[k]) == (12, 15, 1.0)
    assert (a.src[k + 1], a.dst[k + 1]) == (15, 13)
    assert a.weight[k + 1] == pytest.approx(0.3 * a.weight[11])
    assert not a.enabled[11]
    assert tracker.next_innov == 16 and tracker.next_node == 16


def test_add_node_never_splits_bias_links(rng):
    tracker = InnovationTracker.for_seed(seed_genome())
    g = spawn_genome(seed_genome(), rng)
    g.enabled[1:] = False  # only the bias link 1 -> 12 is enabled
    assert not mutate_add_node(g, tracker, rng)
    assert len(g) == 13


def test_add_link_reuses_innovation_and_weight(rng):
    tracker = InnovationTracker.for_seed(seed_genome())
    a = spawn_genome(seed_genome(), rng)
    b = a.copy()
    ok = 0
    for _ in range(50):
        if mutate_add_link(a, tracker, rng, tries=40, recur_only_prob=1.0):
            ok += 1
            break
    assert ok
    new = sorted(set(a.innov.tolist()) - set(range(1, 14)))
    assert new == [14]
    key = next(iter(tracker.links))
    src, dst, recur = key
    assert recur  # recur_only_prob = 1 forces the recurrent search
    k = a.innov.tolist().index(14)
    assert (a.src[k], a.dst[k], bool(a.recurrent[k])) == (src, dst, True)
    # The same structural mutation in another genome of the same run: same number, same weight, mutnum 0.
    tracker.links[key] = (14, tracker.links[key][1])
    b2 = b.copy()
    b2.insert_genes([tracker.links[key][0]], [src], [dst], [tracker.links[key][1]], [0.0], [True], [True])
    assert b2.innov.tolist() == a.innov.tolist()


def test_add_link_feed_forward_never_targets_outputs_under_the_outputs_rule(rng):
    tracker = InnovationTracker.for_seed(seed_genome())
    g = spawn_genome(seed_genome(), rng)
    for _ in range(30):
        mutate_add_node(g, tracker, rng)
    for _ in range(100):
        mutate_add_link(g, tracker, rng, tries=40, recur_only_prob=0.0, outputs_recurrent=True)
    added = [i for i in range(len(g)) if g.innov[i] in {v[0] for v in tracker.links.values()}]
    assert added, "no feed-forward link was added"
    assert not np.isin(g.dst[added], [13, 14]).any()  # links touching outputs count as recurrent
    assert not g.recurrent[added].any()


def test_add_link_from_the_seed_wires_sensors_to_outputs_as_the_original_does(rng):
    """The original's rule that links touching an output are recurrent never fires (decision 48): from the seed
    genome (every sensor wired to the hidden node) the feed-forward search adds sensor-to-output links, not
    recurrent; under the rule it finds no candidate at all."""
    seed = seed_genome()
    for outputs_recurrent, expect_links in ((False, True), (True, False)):
        tracker = InnovationTracker.for_seed(seed)
        g = spawn_genome(seed, rng)
        for _ in range(20):
            mutate_add_link(g, tracker, rng, tries=40, recur_only_prob=0.0, outputs_recurrent=outputs_recurrent)
        added = np.arange(len(seed), len(g))
        assert (len(added) > 0) == expect_links
        if expect_links:
            assert np.isin(g.dst[added], [13, 14]).all() and not g.recurrent[added].any()


def test_toggle_keeps_sole_outgoing_link(rng):
    g = make([1, 2], [0.5, 0.5], src=[1, 12], dst=[12, 13])
    for _ in range(50):
        mutate_toggle_enable(g, rng)
        assert g.enabled.all()  # each source has a single outgoing link: never disabled
    g.enabled[1] = False
    mutate_gene_reenable(g)
    assert g.enabled.all()


def test_crossover_alignment_and_inheritance(rng):
    mom = make([1, 2, 3, 5], [0.1, 0.2, 0.3, 0.5], src=[1, 2, 3, 5], dst=[12] * 4)
    dad = make([1, 2, 4, 6], [1.1, 1.2, 1.4, 1.6], src=[1, 2, 4, 6], dst=[12] * 4)
    dad.enabled[1] = False
    disabled_2 = 0
    for _ in range(400):
        child = crossover(mom, dad, rng, average=False)
        assert child.innov.tolist() == [1, 2, 3, 4, 5, 6]  # all disjoint and excess genes inherited
        assert child.weight[0] in (0.1, 1.1) and child.weight[2] == 0.3 and child.weight[3] == 1.4
        disabled_2 += not child.enabled[1]
    # P(disabled) = 0.5 (dad's disabled copy chosen) + 0.5 * 0.75
    assert 0.8 < disabled_2 / 400 < 0.95
    avg = crossover(mom, dad, rng, average=True)
    assert avg.weight[0] == pytest.approx(0.6) and avg.mutnum[1] == pytest.approx(0.7)


def test_crossover_drops_duplicate_links(rng):
    mom = make([1, 20], [0.1, 0.2], src=[1, 2], dst=[12, 12])
    dad = make([1, 21], [0.1, 0.3], src=[1, 12], dst=[12, 2])  # 21 is the reverse of 20 (both non-recurrent)
    child = crossover(mom, dad, rng, average=False)
    assert child.innov.tolist() == [1, 20]


def test_mutate_keeps_invariants(rng):
    p = NeatParams(mutate_add_node_prob=0.2, mutate_add_link_prob=0.5)
    tracker = InnovationTracker.for_seed(seed_genome())
    g = spawn_genome(seed_genome(), rng)
    for _ in range(300):
        mutate(g, tracker, rng, p)
        assert np.all(np.diff(g.innov) > 0)
        assert np.all(np.abs(g.weight) <= WEIGHT_CAP)
    ids = set(g.node_ids())
    assert set(g.src.tolist()) <= ids and set(g.dst.tolist()) <= ids
    assert not (set(g.dst.tolist()) & set(range(1, 12)))  # sensors never receive links
    net = g.to_network()
    assert [n.id for n in net.nodes] == sorted(ids)
    pack_networks([net])


def test_spec_batch_packs_like_its_networks(rng):
    p = NeatParams(mutate_add_node_prob=0.3, mutate_add_link_prob=0.5, mutate_toggle_enable_prob=0.3)
    tracker = InnovationTracker.for_seed(seed_genome())
    genomes = []
    for _ in range(25):
        g = spawn_genome(seed_genome(), rng)
        for _ in range(int(rng.integers(0, 30))):
            mutate(g, tracker, rng, p)
        genomes.append(g)
    slow = pack_networks([g.to_network() for g in genomes])
    for batch in (SpecBatch(Layout(), [g.spec() for g in genomes]), GenomeBatch(Layout(), genomes)):
        assert len(batch) == 25 and batch[3] == genomes[3].to_network() and len(batch[2:5]) == 3
        fast = pack_networks(batch)
        for name in fast.__dataclass_fields__:
            assert np.array_equal(getattr(fast, name), getattr(slow, name)), (type(batch).__name__, name)
    flat_s, flat_g = SpecBatch(Layout(), [g.spec() for g in genomes]).to_flat(), GenomeBatch(Layout(), genomes).to_flat()
    for name in flat_s.__dataclass_fields__:
        a, b = getattr(flat_s, name), getattr(flat_g, name)
        assert a.dtype == b.dtype and np.array_equal(a, b), name
