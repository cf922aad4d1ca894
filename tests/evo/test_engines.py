"""Whole runs with the compiled engine make the reference engine's decisions: the same genomes, species and scores.

Every maze algorithm runs a few generations of a small population on a cheap stand-in evaluator with both engines
from the same seeds; the soft robots' generational CPPN-NEAT loop reproduces a few generations with both; the
NSGA-II fitness of species breeding is compared on random fronts.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ss_taichi.evo.algorithms import ALGORITHMS
from ss_taichi.evo.generational import GenerationalNEAT, GenerationalParams, soft_neat_params
from ss_taichi.evo.lockstep import LockstepRuns, WeightHashEvaluator
from ss_taichi.evo.neat import seed_genome
from ss_taichi.evo.params import apply_overrides
from ss_taichi.maze.domain import MazeDomain
from ss_taichi.softbody.cppn import cppn_seed_genome


def _run_state(run) -> tuple:
    """Everything a run decided: its genomes in population order, their species and scores, its counters."""
    genomes = [run.genomes[s] for s in run.order]
    return (genomes, run.spid[run.order].tolist(), run.fitness[run.order].tolist(), run.births,
            run.evaluations, run.solved_at, run.compat_threshold, run.tracker.next_innov, run.tracker.next_node,
            [sp.id for sp in run.species])


def _lockstep(algorithm: str, engine: str) -> LockstepRuns:
    domain = MazeDomain()
    params = domain.default_params("medium", algorithm)
    # structural mutations 20x the thesis' rates, so that genomes grow in a few generations
    params = apply_overrides(params, {"population_size": 40, "generations": 4, "stop_at_solution": False,
                                      "mutate_add_node_prob": 0.1, "mutate_add_link_prob": 0.3})
    params = dataclasses.replace(params, record_positions=False)
    driver = LockstepRuns(params, WeightHashEvaluator(goal=(299.0, 1.0), radius=0.5), root_seed=5,
                          run_indices=[0, 3], engine=engine)
    driver.run()
    return driver


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_every_maze_algorithm_decides_the_same_with_either_engine(algorithm):
    compiled, reference = _lockstep(algorithm, "compiled"), _lockstep(algorithm, "reference")
    assert [r.engine for r in compiled.runs] == ["compiled", "compiled"]
    assert [r.engine for r in reference.runs] == ["reference", "reference"]
    for a, b in zip(compiled.runs, reference.runs):
        assert a.births > 100
        assert _run_state(a) == _run_state(b)
    grown = max(len(g) for r in compiled.runs for g in r.genomes if g is not None)
    assert grown > len(seed_genome()), "structural mutations should have grown some genome"


def _generational(engine: str) -> GenerationalNEAT:
    loop = GenerationalNEAT(soft_neat_params(), GenerationalParams(population_size=30), cppn_seed_genome(),
                            np.random.default_rng(9))
    loop.engine = engine
    for _ in range(6):
        # a fixed score per genome (a hash of its weights), so that both loops see the same scores
        scores = np.array([abs(float(np.sin(g.weight.sum() * 7.0))) for g in loop.population])
        loop.reproduce(scores)
    return loop


def test_the_generational_cppn_loop_decides_the_same_with_either_engine():
    compiled, reference = _generational("compiled"), _generational("reference")
    assert compiled.population == reference.population
    assert compiled.threshold == reference.threshold
    assert compiled.tracker.next_innov == reference.tracker.next_innov > cppn_seed_genome().innov.max() + 1
    assert compiled.rng.random() == reference.rng.random()


def test_the_command_line_offers_the_engines_there_are():
    from ss_taichi.cli.common import ENGINE_CHOICES
    from ss_taichi.evo.engines import ENGINE_NAMES

    assert set(ENGINE_CHOICES) == set(ENGINE_NAMES)


def test_the_compiled_removal_picks_the_reference_victim():
    from ss_taichi.evo import population, population_compiled

    rng = np.random.default_rng(8)
    kinds = set()
    for t in range(3000):
        cap = int(rng.integers(2, 40))
        alive = rng.random(cap) < 0.8
        alive[int(rng.integers(cap))] = True
        fitness = rng.choice([0.0, 0.5, 1.0, 2.0, np.inf, -np.inf, np.nan], cap,
                             p=[0.2, 0.25, 0.25, 0.2, 0.04, 0.03, 0.03]) if t % 2 else rng.random(cap)
        spid = rng.integers(0, 6, cap)
        sp_size = rng.choice([0.0, 1.0, 2.0, 3.0], 6, p=[0.05, 0.45, 0.3, 0.2])
        stamp = rng.permutation(cap)
        args = (fitness, sp_size, spid, alive, stamp)
        with np.errstate(divide="ignore", invalid="ignore"):
            want = population.worst_slot(*args)
            key = fitness[want] / sp_size[spid[want]]
        assert population_compiled.worst_slot(*args) == want, f"case {t}"
        kinds.add("nan" if key != key else "inf" if key == np.inf else "finite")
    assert kinds == {"nan", "inf", "finite"}


def test_the_compiled_nsga2_fitness_is_the_reference_bit_for_bit():
    from ss_taichi.evo import nsga2, nsga2_compiled

    rng = np.random.default_rng(30)
    for trial in range(400):
        n, m = int(rng.integers(1, 120)), int(rng.integers(1, 5))
        F = rng.integers(0, int(rng.choice([2, 3, 50])), (n, m)).astype(float)
        if trial % 2:
            F += rng.random((n, m)) * rng.choice([1e-9, 1.0, 300.0])
        if trial % 5 == 0:
            F[:, int(rng.integers(m))] = 7.0  # an objective with zero range
        if trial % 7 == 0:
            F[rng.random((n, m)) < 0.05] = np.inf
        rank = np.unique(rng.integers(0, 6, n), return_inverse=True)[1]  # any partition into fronts
        crowding = nsga2.crowding_by_front(F, rank)
        assert nsga2_compiled.crowding_by_front(F, rank).tobytes() == crowding.tobytes()
        assert (nsga2_compiled.crowded_fitness(rank, crowding).tobytes()
                == nsga2.crowded_fitness(rank, crowding).tobytes())
        assert nsga2_compiled.crowded_fitness(rank).tobytes() == nsga2.crowded_fitness(rank).tobytes()
        front = F[rank == rank[0]]  # one front, as the removal takes it: against pymoo's crowding itself
        with np.errstate(invalid="ignore", divide="ignore"):  # pymoo divides inf by inf here (a NaN gap counts 0)
            expect = nsga2.crowding_distances(front)
        assert nsga2_compiled.crowding_distances(front).tobytes() == expect.tobytes()
    assert nsga2_compiled.crowding_by_front(np.zeros((0, 2)), np.zeros(0, np.int64)).shape == (0,)
    assert nsga2_compiled.crowding_distances(np.zeros((0, 2))).shape == nsga2.crowding_distances(np.zeros((0, 2))).shape


def test_the_compiled_species_averages_are_the_reference_bit_for_bit():
    from ss_taichi.evo import speciation_compiled
    from ss_taichi.evo.speciation import Speciation

    for run in _lockstep("ns-lc", "compiled").runs:
        rng = np.random.default_rng(run.run_index)
        for trial in range(6):
            if trial == 3:  # one species of everyone: NumPy's pairwise blocks of 8 and more
                run.species[0].members = rng.permutation(run.order).tolist()
            run.fitness[run.order] = rng.random(len(run.order)) * (1.0, 1e-3, 1e6)[trial % 3]
            Speciation.refresh_species_averages(run)
            want = [sp.average for sp in run.species]
            for sp in run.species:
                sp.average = -1.0
            speciation_compiled.refresh_species_averages(run)
            assert [sp.average for sp in run.species] == want
        assert len(run.species) > 1


def test_the_compiled_parent_choice_is_the_references_draw_for_draw():
    """Rankings (ties kept in list order), the pool of one, mutation only, in-species mates and the other-species
    branch, from the same streams: the same choices, and the streams left in the same state."""
    from ss_taichi.evo import speciation, speciation_compiled  # noqa: PLC0415
    from ss_taichi.evo.params import NeatParams  # noqa: PLC0415

    rng = np.random.default_rng(4)
    kinds = set()
    for case in range(400):
        n = int(rng.integers(1, 30))
        members = rng.permutation(60)[:n].tolist()
        fitness = np.round(rng.normal(size=60), 1)  # many ties
        p = dataclasses.replace(NeatParams(), interspecies_mate_rate=[0.001, 0.5][case % 2],
                                mutate_only_prob=[0.25, 0.0, 1.0][case % 3])
        a, b = np.random.default_rng(case), np.random.default_rng(case)
        want = speciation.pick_parents(members, fitness, a, p)
        got = speciation_compiled.pick_parents(members, fitness, b, p)
        assert np.array_equal(want[0], got[0]) and want[1:] == got[1:], f"case {case}"
        assert a.random() == b.random()
        kinds.add(want[1])
        assert list(want[0]) == sorted(members, key=lambda s: -fitness[s])  # stable: ties keep list order
    assert kinds == {speciation.MUTATE_ONLY, speciation.MATE, speciation.MATE_OTHER_SPECIES}
