"""The compiled re-speciation's parts: NumPy's pairwise summation, and loading the compiled code from Numba's cache."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
from conftest import REPO

from ss_taichi.evo import speciation, speciation_compiled
from ss_taichi.evo.numpy_sums import pairwise_sum


def test_pairwise_sum_is_numpys_reduction_bit_for_bit():
    rng = np.random.default_rng(4)
    lengths = [*range(0, 40), 127, 128, 129, 255, 256, 257, 300, 511, 1000, 1031, 2049, 5000]
    for t, n in enumerate(lengths * 20):
        values = rng.standard_normal(n) * 10.0 ** rng.integers(-6, 7, n)
        if t % 3 == 0:
            values[rng.random(n) < 0.6] = 0.0
        start = int(rng.integers(0, 5))
        padded = np.concatenate([rng.standard_normal(start), values, rng.standard_normal(3)])
        assert pairwise_sum(padded, start, n) == np.add.reduce(values), f"n = {n}"
        assert pairwise_sum(padded, start, n) == np.add.reduce(np.stack([values, values]), axis=1)[1]


def test_compiled_species_average_is_the_references_bit_for_bit():
    rng = np.random.default_rng(11)
    fitness = rng.standard_normal(300) * 10.0 ** rng.integers(-6, 7, 300)
    for n in [*range(1, 40), 127, 128, 129, 251, 300] * 5:
        members = [int(i) for i in rng.permutation(300)[:n]]
        want = speciation.species_average(fitness, members)
        assert want == float(np.add.reduce(fitness[members])) / n
        assert speciation_compiled.species_average(fitness, members) == want, f"n = {n}"


def _reference_delta(a, b, innov, mut, glen, disjoint, mutdiff):
    """δ(a, b) as the reference computes it: NumPy, the differences at ``a``'s gene positions, NumPy's sum."""
    ia, ib = innov[a, : glen[a]], innov[b, : glen[b]]
    at = np.minimum(np.searchsorted(ib, ia), max(len(ib) - 1, 0))
    match = (ib[at] == ia) if len(ib) else np.zeros(len(ia), bool)
    diff = np.zeros(len(ia))
    diff[match] = np.abs(mut[b, at[match]] - mut[a, : glen[a]][match])
    n_match = int(match.sum())
    return disjoint * (len(ia) + len(ib) - 2 * n_match) + mutdiff * (np.add.reduce(diff) / max(n_match, 1))


def test_table_driven_compatibility_is_the_references_bit_for_bit():
    """δ(a, b) from ``a``'s genes entered in an innovation table equals the reference's, for genomes sharing many,
    few or no innovations, empty ones, and ``b`` genes beyond the table."""
    from ss_taichi.evo.population import GENE_PAD

    rng = np.random.default_rng(8)
    slots, width = 60, 90
    innov = np.full((slots, width), GENE_PAD, np.int64)
    mut = np.zeros((slots, width))
    glen = np.zeros(slots, np.int64)
    for c in range(slots):
        n = 0 if c % 17 == 0 else int(rng.integers(1, width))
        pool = np.arange(1, 40 + 3 * c)  # later slots reach innovations earlier ones lack
        n = min(n, len(pool))
        innov[c, :n] = np.sort(rng.choice(pool, n, replace=False))
        mut[c, :n] = rng.standard_normal(n) * 10.0 ** rng.integers(-4, 4, n)
        glen[c] = n
    scratch = np.empty(width + 1)
    rows = np.arange(slots, dtype=np.int64)
    table = speciation_compiled._innovation_table(innov, glen, rows[: slots // 2])  # too small for later slots' genes
    checked = 0
    for a in range(slots // 2):
        speciation_compiled._enter(table, innov[a], glen[a], True)
        for b in range(slots):
            for disjoint, mutdiff in ((1.0, 0.4), (2.0, 3.0)):
                want = _reference_delta(a, b, innov, mut, glen, disjoint, mutdiff)
                got = speciation_compiled._compat_from(table, mut[a], glen[a], innov[b], mut[b], glen[b], disjoint,
                                                       mutdiff, scratch)
                assert got == want, (a, b)
                checked += 1
        speciation_compiled._enter(table, innov[a], glen[a], False)
        assert (table == -1).all()  # left empty for the next genome
    assert checked == 2 * (slots // 2) * slots


_RUN = """
import dataclasses
from ss_taichi.evo.lockstep import LockstepRuns, WeightHashEvaluator
from ss_taichi.evo.params import apply_overrides
from ss_taichi.maze.domain import MazeDomain
params = apply_overrides(MazeDomain().default_params("medium", "ns"), {"population_size": 30, "generations": 3})
driver = LockstepRuns(dataclasses.replace(params, record_positions=False), WeightHashEvaluator(), root_seed=1,
                      run_indices=[0])
driver.run()
run = driver.runs[0]
print(run.births, len(run.species), run.compat_threshold, sum(len(run.genomes[s]) for s in run.order))
"""


def test_a_fresh_process_runs_the_compiled_engine_from_numbas_cache():
    # the first process may compile and write the cache, the second loads it (a recursive function once crashed
    # there); both must finish with the same run
    outs = [subprocess.run([sys.executable, "-c", _RUN], capture_output=True, text=True, cwd=REPO, timeout=600)
            for _ in range(2)]
    for proc in outs:
        assert proc.returncode == 0, proc.stderr[-2000:]
    assert outs[0].stdout == outs[1].stdout and outs[0].stdout.split()[0] == "60"


def _driver_with_newborns(engine_name: str, blob: bytes):
    """The pickled driver with one mutated newborn per run taken into a slot (not yet placed)."""
    from ss_taichi import pickles
    from ss_taichi.evo.engines import ENGINES

    driver = pickles.loads(blob)
    slots = []
    for r in driver.runs:
        child = r.genomes[r.order[int(r.rng.integers(len(r.order)))]].copy()
        ENGINES["reference"].mutate(child, r.tracker, r.rng, r.neat)
        slots.append(r.take_slot(child, invalidate=False))
    driver._store.invalidate(driver.runs, slots)
    return driver, slots


def test_compiled_newborn_placement_is_the_references_with_the_same_cache():
    from ss_taichi import pickles
    from ss_taichi.evo.lockstep import LockstepRuns, WeightHashEvaluator
    from ss_taichi.evo.params import apply_overrides
    from ss_taichi.evo.speciation import first_match_many
    from ss_taichi.evo.speciation_compiled import first_match_many as compiled_first_match_many
    from ss_taichi.maze.domain import MazeDomain

    params = apply_overrides(MazeDomain().default_params("medium", "ns"),
                             {"population_size": 40, "generations": 3, "neat.mutate_add_node_prob": 0.2,
                              "neat.mutate_add_link_prob": 0.5})
    driver = LockstepRuns(params, WeightHashEvaluator(), root_seed=3, n_runs=6)
    driver.run(max_rounds=70)
    blob = pickles.dumps(driver)
    placed = {}
    for name, fn in (("reference", first_match_many), ("compiled", compiled_first_match_many)):
        d, slots = _driver_with_newborns(name, blob)
        found = fn(d.runs, slots)
        placed[name] = ([None if sp is None else sp.id for sp in found], d._store.compat.copy())
    ids, compat = placed["reference"]
    assert placed["compiled"][0] == ids
    assert any(i is not None for i in ids) and len(set(map(str, ids))) > 1  # a test with real choices
    np.testing.assert_array_equal(placed["compiled"][1], compat)  # NaN where unknown, equal bits elsewhere
