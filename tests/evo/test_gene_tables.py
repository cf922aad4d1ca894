"""The gene tables of the population store (each slot's innovations and mutation numbers in one padded row):
the lookup against a dictionary, and tables that widen as genomes grow, against the genomes themselves."""

from __future__ import annotations

import dataclasses

import numpy as np

from ss_taichi.evo import population
from ss_taichi.evo.lockstep import LockstepRuns, WeightHashEvaluator
from ss_taichi.evo.neat import compatibility_many
from ss_taichi.evo.params import apply_overrides
from ss_taichi.evo.population import GENE_PAD, gene_lookup
from ss_taichi.maze.domain import MazeDomain


def test_gene_lookup_finds_each_innovation_of_each_row_and_nothing_else():
    rng = np.random.default_rng(0)
    n_rows, width = 40, 12
    innov = np.full((n_rows, width), GENE_PAD, np.int64)
    mut = rng.normal(size=(n_rows, width))
    truth = []
    for r in range(n_rows):
        genes = np.sort(rng.choice(60, int(rng.integers(0, width + 1)), replace=False))
        innov[r, : len(genes)] = genes
        truth.append(dict(zip(genes.tolist(), mut[r, : len(genes)].tolist())))
    rows = rng.choice(n_rows, 15, replace=False)
    element_row = rng.integers(0, len(rows), 500)
    element_innov = rng.integers(0, 62, 500)
    present, value = gene_lookup(innov, mut, rows, element_row, element_innov)
    for e in range(500):
        genes = truth[rows[element_row[e]]]
        assert present[e] == (element_innov[e] in genes)
        assert value[e] == genes.get(int(element_innov[e]), 0.0)


def test_the_tables_widen_with_the_longest_genome_and_keep_every_genome(monkeypatch):
    monkeypatch.setattr(population, "GENE_WIDTH", 8)  # the tables start at twice the seed's 13 genes
    params = MazeDomain().default_params("medium", "ns")
    # structural mutations 20x the thesis' rates: genomes outgrow the initial width within a few generations
    params = apply_overrides(params, {"population_size": 30, "generations": 10, "stop_at_solution": False,
                                      "mutate_add_node_prob": 0.1, "mutate_add_link_prob": 0.6})
    driver = LockstepRuns(dataclasses.replace(params, record_positions=False), WeightHashEvaluator(), root_seed=3,
                          n_runs=2)
    store = driver._store
    initial = store.width
    driver.run()
    longest = max(len(g) for r in driver.runs for g in r.genomes if g is not None)
    assert longest > initial and store.width >= longest  # it grew
    for r in driver.runs:
        assert r._gene_innov.base is store.gene_innov or r._gene_innov.base is store.gene_innov.base  # views
        for s in r.order:
            g = r.genomes[s]
            assert r._glen[s] == len(g)
            assert np.array_equal(r._gene_innov[s, : len(g)], g.innov) and (r._gene_innov[s, len(g):] == GENE_PAD).all()
            assert np.array_equal(r._gene_mut[s, : len(g)], g.mutnum)
        slots = np.asarray(r.order[:12], np.int64)
        for a in r.order[:5]:
            want = compatibility_many(r.genomes[a], [r.genomes[s] for s in slots], r.neat)
            assert np.allclose(r._compat_one_many(a, slots), want, rtol=0, atol=1e-12)
