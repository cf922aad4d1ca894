"""CPPN decoding (thesis Fig. 4.10): hand-set networks give known lattices; largest-component pruning."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ss_taichi.evo.neat import Genome
from ss_taichi.softbody.cppn import (
    CPPN_LAYOUT,
    ActivationTable,
    activate,
    cppn_seed_genome,
    decode,
    genome_from_dict,
    genome_to_dict,
    lattice_inputs,
)

BIAS, X, Y, Z, D = 1, 2, 3, 4, 5
PRESENCE, SOFT, STIFF, ACTIVE, COUNTER = CPPN_LAYOUT.output_ids


def _genome(links, hidden=()):
    """A genome from ``[(src, dst, weight), ...]`` (innovations 1..n, all enabled)."""
    n = len(links)
    src, dst, w = zip(*links)
    return Genome(np.arange(1, n + 1), src, dst, w, w, np.ones(n, bool), np.zeros(n, bool), hidden, CPPN_LAYOUT)


def test_lattice_inputs_are_scaled_to_minus_one_one_with_x_fastest():
    inp = lattice_inputs(3, bias_value=0.3)
    assert inp.shape == (27, 5)
    assert np.allclose(inp[:, 0], 0.3)
    assert np.allclose(inp[:3, 1], [-1, 0, 1]) and np.allclose(inp[:3, 2], -1)   # x fastest
    assert np.allclose(inp[3, 1:4], [-1, 0, -1])                                  # then y
    assert np.allclose(inp[9, 1:4], [-1, -1, 0])                                  # then z
    assert np.isclose(inp[0, 4], np.sqrt(3)) and np.isclose(inp[13, 4], 0.0)      # d from the centre voxel
    assert np.allclose(lattice_inputs(1)[0, 1:], 0.0)


def test_hand_set_cppn_gives_known_lattice():
    # presence = s(5x) > 0 iff x > 0; stiff wins where y > 0, soft where y < 0, and a tie (y = 0) picks the first
    # material output, soft.
    g = _genome([(X, PRESENCE, 5.0), (Y, STIFF, 5.0), (Y, SOFT, -5.0)])
    lat = decode(g, {}, 3)
    expected = np.zeros((3, 3, 3), np.int8)
    expected[2, 0, :] = 1
    expected[2, 1, :] = 1
    expected[2, 2, :] = 2
    assert lat.dtype == np.int8 and np.array_equal(lat, expected)


def test_active_materials_and_output_activation():
    # z decides between the two active materials; presence everywhere (bias).
    g = _genome([(BIAS, PRESENCE, 2.0), (Z, ACTIVE, -3.0), (Z, COUNTER, 3.0), (BIAS, SOFT, -9.0), (BIAS, STIFF, -9.0)])
    lat = decode(g, {}, 3)
    assert (lat[:, :, 0] == 3).all() and (lat[:, :, 2] == 4).all()
    out = activate(g, {}, lattice_inputs(3))
    assert np.allclose(out[:, 0], 2 / (1 + np.exp(-2.0)) - 1)  # signed sigmoid outputs


def test_hidden_node_and_largest_component_pruning():
    # hidden h = x² (square); presence = s(2h - 1.5 - 0.6x + 0.6y): the x = -1 slab is full (16 voxels), the x = +1
    # slab is filled only for y > 1/6 (8 voxels), the middle slabs are empty -> two components, the smaller pruned.
    h = 12
    g = _genome([(X, h, 1.0), (h, PRESENCE, 2.0), (BIAS, PRESENCE, -1.5), (X, PRESENCE, -0.6), (Y, PRESENCE, 0.6)],
                hidden=(h,))
    acts = {h: "square"}
    raw = activate(g, acts, lattice_inputs(4))[:, 0].reshape(4, 4, 4).transpose(2, 1, 0) > 0
    assert raw[0].sum() == 16 and raw[3].sum() == 8 and raw[1:3].sum() == 0
    lat = decode(g, acts, 4)
    assert (lat[0] == 1).all() and (lat[1:] == 0).all()


def test_cppn_without_voxels_decodes_to_zeros():
    g = _genome([(BIAS, PRESENCE, -5.0)])
    lat = decode(g, {}, 5)
    assert lat.shape == (5, 5, 5) and not lat.any()


def test_seed_genome_and_activation_table(rng):
    seed = cppn_seed_genome()
    assert len(seed) == 25 and set(seed.dst.tolist()) == set(CPPN_LAYOUT.output_ids) and seed.hidden == ()
    table = ActivationTable()
    g = _genome([(X, 12, 1.0), (12, PRESENCE, 1.0), (X, 13, 1.0), (13, PRESENCE, 1.0)], hidden=(12, 13))
    table.assign(g, rng)
    first = dict(table.names)
    table.assign(g, rng)  # known ids keep their activation
    assert table.names == first and set(first) == {12, 13}


def test_genome_json_round_trip():
    h = 12
    g = _genome([(X, h, 1.5), (h, PRESENCE, -2.0), (Y, STIFF, 0.25)], hidden=(h,))
    doc = json.loads(json.dumps(genome_to_dict(g, {h: "gaussian"})))
    g2, acts = genome_from_dict(doc)
    assert acts == {h: "gaussian"}
    assert np.array_equal(g2.weight, g.weight) and np.array_equal(g2.src, g.src) and g2.hidden == g.hidden
    assert np.array_equal(decode(g2, acts, 4), decode(g, {h: "gaussian"}, 4))


def test_make_feed_forward_disables_the_newer_link_of_each_cycle():
    from ss_taichi.softbody.cppn import make_feed_forward

    h1, h2 = 12, 13
    # A -> B (innovation 2) and B -> A (innovation 4), as crossover of two parents can give; a self-loop on h2.
    g = _genome([(X, h1, 1.0), (h1, h2, 2.0), (h2, PRESENCE, 1.0), (h2, h1, -3.0), (h2, h2, 0.5)], hidden=(h1, h2))
    assert make_feed_forward(g) == 2
    assert g.enabled.tolist() == [True, True, True, False, False]
    out = activate(g, {h1: "linear", h2: "linear"}, lattice_inputs(3))  # no cycle left: decodes
    assert np.all(np.isfinite(out))
    again = g.copy()
    assert make_feed_forward(again) == 0 and again.enabled.tolist() == g.enabled.tolist()  # idempotent
    # a cycle through a disabled link is no cycle
    g2 = _genome([(X, h1, 1.0), (h1, h2, 2.0), (h2, h1, 1.0)], hidden=(h1, h2))
    g2.enabled[1] = False
    assert make_feed_forward(g2) == 0


@pytest.mark.parametrize("algorithm", ["ns", "ns-ss"])
def test_search_makes_every_asked_genome_feed_forward(algorithm):
    """A cyclic CPPN (crossover of parents with opposite links; a re-enabled link) used to crash decoding at
    generation 50 of a res-5 run; the search now disables the closing links before decoding."""
    from ss_taichi.softbody.search import SoftRun, SoftSearchParams

    run = SoftRun(SoftSearchParams(algorithm=algorithm, resolution=3, population_size=6, generations=3, k_ss=2,
                                   n_ss=1), np.random.SeedSequence(1))
    pool = run.offspring if run.neat is None else run.neat.population
    victim = pool[0]
    h = 12
    victim.hidden = (h,)
    victim.insert_genes([1000, 1001, 1002], [X, h, PRESENCE], [h, PRESENCE, h], [1.0, 1.0, 1.0], [1.0, 1.0, 1.0],
                        [True, True, True], [False, False, False])   # X -> h -> presence -> h: a cycle
    run.activations.assign(victim, np.random.default_rng(0))
    with pytest.raises(ValueError, match="cycle"):
        decode(victim, run.activations.names, 3, 1.0, lattice_inputs(3))
    genomes = run.ask()
    assert not victim.enabled[victim.innov == 1002].any()               # the newest link of the cycle
    lattices = run.decode(genomes)                                       # no ValueError
    assert len(lattices) == 6 and all(lat.shape == (3, 3, 3) for lat in lattices)
