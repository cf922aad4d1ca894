"""The compiled birth operators against the reference ones (ss_taichi.evo.neat), bit for bit, draw for draw."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from ss_taichi.evo import neat, neat_compiled
from ss_taichi.evo.engines import get_engine
from ss_taichi.evo.neat import InnovationTracker, Layout, NeatParams, seed_genome, spawn_genome

#: Structural mutations far more often than in the thesis, so that a few hundred births grow varied genomes.
GROWING = NeatParams(mutate_add_node_prob=0.15, mutate_add_link_prob=0.5, mutate_toggle_enable_prob=0.3,
                     mutate_gene_reenable_prob=0.2)


def _grown_population(layout: Layout, params: NeatParams, seed: int, size: int = 24, births: int = 300):
    """``size`` genomes after ``births`` reference births (mutation and crossover), and their tracker."""
    rng = np.random.default_rng(seed)
    base = seed_genome(layout)
    tracker = InnovationTracker.for_seed(base)
    pop = [spawn_genome(base, rng) for _ in range(size)]
    for _ in range(births):
        i, j = rng.integers(size, size=2)
        child = neat.crossover(pop[i], pop[j], rng, average=bool(rng.random() < 0.4)) if rng.random() < 0.5 \
            else pop[i].copy()
        neat.mutate(child, tracker, rng, params)
        pop[int(rng.integers(size))] = child
    return pop, tracker


def _same_stream(a: np.random.Generator, b: np.random.Generator) -> bool:
    return bool(a.random() == b.random())


LAYOUTS = [(Layout(), GROWING), (Layout(), dataclasses.replace(GROWING, outputs_recurrent=True)),
           (Layout(n_inputs=4, n_outputs=4), dataclasses.replace(GROWING, outputs_recurrent=False))]
LAYOUT_IDS = ["maze", "maze-outputs-recurrent", "cppn"]


@pytest.mark.parametrize("layout, params", LAYOUTS, ids=LAYOUT_IDS)
def test_crossover_matches_reference(layout, params):
    pop, _ = _grown_population(layout, params, seed=3)
    sizes = {len(g) for g in pop}
    assert len(sizes) > 3, "the population should hold genomes of several sizes"
    checked = differing = 0
    for t in range(400):
        pick = np.random.default_rng(t)
        mom, dad = pop[int(pick.integers(len(pop)))], pop[int(pick.integers(len(pop)))]
        average = bool(t % 2)
        ref_rng, new_rng = np.random.default_rng([t, 1]), np.random.default_rng([t, 1])
        want = neat.crossover(mom, dad, ref_rng, average=average)
        got = neat_compiled.crossover(mom, dad, new_rng, average=average)
        assert got == want, f"case {t}"
        assert got.hidden == want.hidden and got.weight.dtype == want.weight.dtype
        assert _same_stream(ref_rng, new_rng), f"case {t}: a different number of draws"
        checked += 1
        differing += not np.array_equal(mom.innov, dad.innov)
    assert differing > 100, "most pairs should have different genes (the merge path)"


@pytest.mark.parametrize("hidden", [Layout().first_free_node, 2**31 + 5], ids=["small ids", "ids past 2**31"])
def test_crossover_drops_duplicate_and_reversed_links_as_the_reference_does(hidden):
    """Parents holding the same links under other innovation numbers: an exact duplicate, the reverse of a
    feed-forward link, a repeated self-loop are dropped, the reverse of a recurrent link is kept -- by the compiled
    link set as by the reference's scan (and, for node ids its keys cannot hold, by the compiled scan)."""
    lay = Layout()
    out = lay.output_ids[0]
    mom, dad = seed_genome(lay), seed_genome(lay)
    for g in (mom, dad):
        g.hidden = tuple(sorted((*g.hidden, hidden)))
    mom.insert_genes([900, 901, 902], [2, hidden, hidden], [hidden, out, hidden], [0.5, -0.4, 0.2], [0.5, -0.4, 0.2],
                     [True, True, True], [False, False, True])
    dad.insert_genes([905, 906, 907, 908], [hidden, 2, hidden, out], [2, hidden, hidden, hidden],
                     [0.1, 0.9, -0.3, 0.7], [0.1, 0.9, -0.3, 0.7], [True, False, True, True],
                     [False, False, True, True])
    for t in range(40):
        average = bool(t % 2)
        ref_rng, new_rng = np.random.default_rng([t, 2]), np.random.default_rng([t, 2])
        want = neat.crossover(mom, dad, ref_rng, average=average)
        got = neat_compiled.crossover(mom, dad, new_rng, average=average)
        assert got == want and got.hidden == want.hidden, f"case {t}"
        assert _same_stream(ref_rng, new_rng)
        assert 905 not in want.innov and 906 not in want.innov and 907 not in want.innov and 908 in want.innov


@pytest.mark.parametrize("layout, params", LAYOUTS, ids=LAYOUT_IDS)
def test_mutate_matches_reference(layout, params):
    pop, tracker = _grown_population(layout, params, seed=5)
    kinds = set()
    for t in range(600):
        parent = pop[t % len(pop)]
        ref_child, new_child = parent.copy(), parent.copy()
        ref_tracker, new_tracker = copy.deepcopy(tracker), copy.deepcopy(tracker)
        ref_rng, new_rng = np.random.default_rng([t, 2]), np.random.default_rng([t, 2])
        neat.mutate(ref_child, ref_tracker, ref_rng, params)
        neat_compiled.mutate(new_child, new_tracker, new_rng, params)
        assert new_child == ref_child, f"case {t}"
        assert new_child.hidden == ref_child.hidden
        assert (new_tracker.next_innov, new_tracker.next_node, new_tracker.links, new_tracker.splits) == \
            (ref_tracker.next_innov, ref_tracker.next_node, ref_tracker.links, ref_tracker.splits), f"case {t}"
        assert _same_stream(ref_rng, new_rng), f"case {t}: a different number of draws"
        assert parent == pop[t % len(pop)]
        if len(new_child) > len(parent):
            kinds.add("structural")
        elif not np.array_equal(new_child.weight, parent.weight):
            kinds.add("weights")
        elif not np.array_equal(new_child.enabled, parent.enabled):
            kinds.add("enable")
    assert kinds == {"structural", "weights", "enable"}


@pytest.mark.parametrize("layout, params", LAYOUTS, ids=LAYOUT_IDS)
def test_whole_offspring_match_reference(layout, params):
    """mate (crossover, the mate-only draw, mutation) and mutated_copy in one compiled call each: the same child,
    tracker and draws as the reference; identical parents are always mutated."""
    params = dataclasses.replace(params, mate_only_prob=0.4)  # often mating only, so both sides of the draw run
    pop, tracker = _grown_population(layout, params, seed=6)
    seen = {"mated only": 0, "mutated": 0, "structural": 0}
    for t in range(500):
        pick = np.random.default_rng([t, 3])
        mom = pop[int(pick.integers(len(pop)))]
        dad = mom if t % 7 == 0 else pop[int(pick.integers(len(pop)))]
        parents = (mom.copy(), dad.copy())
        ref_tracker, new_tracker = copy.deepcopy(tracker), copy.deepcopy(tracker)
        ref_rng, new_rng = np.random.default_rng([t, 4]), np.random.default_rng([t, 4])
        if t % 3 == 0:
            want = neat.mutated_copy(mom, ref_tracker, ref_rng, params)
            got = neat_compiled.mutated_copy(mom, new_tracker, new_rng, params)
        else:
            average, identical = bool(t % 2), t % 7 == 0
            want = neat.mate(mom, dad, ref_tracker, ref_rng, params, average=average, identical=identical)
            got = neat_compiled.mate(mom, dad, new_tracker, new_rng, params, average=average, identical=identical)
            plain = neat.crossover(mom, dad, np.random.default_rng([t, 4]), average=average)
            seen["mated only" if want == plain else "mutated"] += 1
        assert got == want and got.hidden == want.hidden, f"case {t}"
        assert (new_tracker.next_innov, new_tracker.next_node, new_tracker.links, new_tracker.splits) == \
            (ref_tracker.next_innov, ref_tracker.next_node, ref_tracker.links, ref_tracker.splits), f"case {t}"
        assert _same_stream(ref_rng, new_rng), f"case {t}: a different number of draws"
        assert (mom, dad) == parents  # the parents are left alone
        seen["structural"] += ref_tracker.next_innov != tracker.next_innov
    assert min(seen.values()) > 10, seen


def test_mutate_leaves_the_parent_alone():
    pop, tracker = _grown_population(Layout(), GROWING, seed=7, births=50)
    parent = pop[0]
    before = parent.copy()
    for t in range(50):
        child = parent.copy()
        neat_compiled.mutate(child, tracker, np.random.default_rng(t), GROWING)
    assert parent == before


def test_engines_are_named():
    assert get_engine("reference").crossover is neat.crossover
    assert get_engine("compiled").mutate is neat_compiled.mutate
    with pytest.raises(ValueError, match="compiled, reference"):
        get_engine("fast")
