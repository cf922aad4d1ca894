"""MAP-Elites (ss_taichi/evo/map_elites.py): the grid against hand-computed cases, each selection policy's choice,
the surprise selection against a hand-computed prediction, and seeded, resumable, batch-independent runs (no
Taichi: the weight-hash stand-in evaluates)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ss_taichi import pickles
from ss_taichi.errors import InputError
from ss_taichi.evo import algorithms, map_elites
from ss_taichi.evo.lockstep import WeightHashEvaluator
from ss_taichi.evo.map_elites import (
    MapElitesRun,
    MapElitesRuns,
    MapElitesSettings,
    NoveltySelection,
    SurpriseSelection,
    tournament,
)
from ss_taichi.evo.neat import Layout, NeatParams, seed_genome
from ss_taichi.evo.params import apply_overrides
from ss_taichi.maze.params import defaults_for


def settings(algorithm="me", **kw) -> MapElitesSettings:
    base = dict(algorithm=algorithm, bins=(2,), ranges=((0.0, 2.0),), population_size=3, batch=2,
                max_evaluations=100, tournament=2, n_ns=2, k_ss=2, n_ss=1, history=2, metric="euclidean",
                kmeans_max_iter=100, empty_predictions="centroid", objective_offset=0.0, objective_floor=-math.inf,
                stop_at_solution=True, record_behaviour=True, neat=NeatParams())
    base.update(kw)
    return MapElitesSettings(**base)


def new_run(s: MapElitesSettings, seed: int = 0) -> MapElitesRun:
    return MapElitesRun(s, 0, np.random.default_rng(seed), seed_genome(Layout()), engine="reference")


def tell(run, descriptor, quality, solved=None, behaviour=None):
    n = len(quality)
    d = np.asarray(descriptor, np.float64).reshape(n, -1)
    run.tell(d if behaviour is None else behaviour, d, np.asarray(quality, np.float64),
             np.zeros(n, bool) if solved is None else np.asarray(solved))


# ------------------------------------------------------------------------------------------------- the grid
def test_two_cell_grid_inserts_replaces_only_if_better_and_reports_qd_score_and_coverage():
    run = new_run(settings())
    first = run.ask()                                    # the random initial population, 3 genomes
    assert len(first) == 3
    tell(run, [[0.5], [1.5], [0.7]], [1.0, 2.0, 3.0])    # cell 0: 1.0 then 3.0 (id 2 wins), cell 1: 2.0 (id 1)
    assert sorted(run.elites) == [1, 2]
    assert run.elites[2].genome is first[2] and run.elites[1].genome is first[1]
    q = run.qd_stats()
    assert (q["elites"], q["coverage"], q["qd_score"], q["objective_max"]) == (2, 1.0, 5.0, 3.0)
    assert run.stats[-1].added == 2 and run.stats[-1].evaluations == 3

    second = run.ask()                                   # bred from the elites
    assert len(second) == 2
    tell(run, [[0.2], [1.9]], [3.0, 2.5])                # a tie does not replace; 2.5 > 2.0 does
    assert sorted(run.elites) == [2, 4] and run.elites[4].genome is second[1]
    q = run.qd_stats()
    assert (q["elites"], q["coverage"], q["qd_score"]) == (2, 1.0, 5.5)
    assert run.stats[-1].added == 1
    assert list(run.elite_ids()) == [2, 4]               # cell order


def test_one_empty_cell_of_two_is_half_coverage_and_the_objective_is_floored():
    run = new_run(settings(objective_offset=300.0, objective_floor=0.1))
    run.ask()
    tell(run, [[0.1], [0.3], [0.9]], [-100.0, -400.0, -250.0])   # objectives max(300 - d, 0.1): 200, 0.1, 50
    q = run.qd_stats()
    assert (q["elites"], q["coverage"], q["qd_score"]) == (1, 0.5, 200.0)
    assert run.champion_quality == -100.0


def test_evaluations_to_solve_is_the_first_solver_in_evaluation_order_and_the_run_stops():
    run = new_run(settings())
    run.ask()
    tell(run, [[0.5], [1.5], [0.7]], [1.0, 2.0, 3.0])
    kids = run.ask()
    tell(run, [[0.2], [1.9]], [0.5, 0.4], solved=[False, True])
    assert run.solved_at == 5 and run.champion is kids[1] and not run.active
    assert run.ask() == []


def test_invalid_offspring_never_enter_the_grid():
    run = new_run(settings())
    run.ask()
    run.tell(np.zeros((3, 1)), np.array([[0.5], [1.5], [0.7]]), np.array([1.0, 9.0, 3.0]), np.zeros(3, bool),
             valid=np.array([True, False, True]))
    assert sorted(run.elites) == [2] and run.qd_stats()["qd_score"] == 3.0


# ------------------------------------------------------------------------------------------ the selections
def test_tournament_never_picks_the_worst_and_a_full_tournament_always_the_best():
    rng = np.random.default_rng(1)
    scores = np.array([0.1, 5.0, 3.0])
    picks = tournament(3, scores, 3000, 2, rng)
    assert 0 not in picks                                # a broken tournament (with replacement) would pick it
    assert 0.62 < np.mean(picks == 1) < 0.71             # the best is in 2 of the 3 pairs
    assert set(tournament(3, scores, 200, 3, rng)) == {1}
    uniform = tournament(3, None, 3000, 2, rng)
    assert all(0.3 < np.mean(uniform == i) < 0.37 for i in range(3))


def test_novelty_selection_scores_each_elite_by_its_nearest_elites_itself_included():
    s = settings("ns-me", n_ns=2)
    b = np.array([[0.0, 0.0], [1.0, 0.0], [10.0, 0.0]])
    np.testing.assert_allclose(NoveltySelection(s).scores(None, b, np.random.default_rng(0)), [0.5, 0.5, 4.5])


def breeding_parents(monkeypatch, run) -> list[tuple[int, int]]:
    """The (mom, dad) genome ids of the next batch."""
    seen = []
    genome_id = {id(e.genome): gid for gid, e in run.elites.items()}

    def spy(mom, dad, same, tracker, rng, p, engine):
        seen.append((genome_id[id(mom)], genome_id[id(dad)]))
        return mom.copy()

    monkeypatch.setattr(map_elites, "breed", spy)
    run.ask()
    return seen


def grid3(algorithm, **kw) -> MapElitesRun:
    """A run whose grid holds elites 0, 1, 2 at behaviours x = 0.1, 0.3, 2.9 (cells 0, 1, 9 of 10 over [0, 3])."""
    run = new_run(settings(algorithm, bins=(10,), ranges=((0.0, 3.0),), tournament=3, batch=40, **kw))
    run.ask()
    tell(run, [[0.1], [0.3], [2.9]], [1.0, 1.0, 1.0])
    return run


def test_novelty_selection_breeds_from_the_isolated_elite_uniform_from_all(monkeypatch):
    parents = breeding_parents(monkeypatch, grid3("ns-me"))
    assert parents and all(m == d == 2 for m, d in parents)       # 2 is the most novel; a full tournament
    parents = breeding_parents(monkeypatch, grid3("me"))
    assert {m for m, _ in parents} == {0, 1, 2}                   # uniform: everyone breeds


def test_surprise_selection_against_a_hand_computed_prediction():
    s = settings("ss-me", k_ss=2, n_ss=1, history=2)
    policy = SurpriseSelection(s)
    model = policy.new_state()
    rng = np.random.default_rng(3)
    elites = np.array([[2.0, 3.0], [10.0, 6.0], [6.0, 4.0]])
    policy.observe(model, np.array([[0.0, 0.0], [10.0, 0.0]]), rng)
    random_phase = policy.scores(model, elites, rng)             # one batch: Algorithm 2's random scores
    assert model.predictions is None and np.all((0 <= random_phase) & (random_phase < 1))
    policy.observe(model, np.array([[1.0, 1.0], [10.0, 3.0]]), rng)
    # clusters continue (seeded from the previous centroids): p = 2 c_t - c_{t-1} = (2, 2) and (10, 6)
    np.testing.assert_allclose(sorted(model.predictions.tolist()), [[2.0, 2.0], [10.0, 6.0]])
    np.testing.assert_allclose(policy.scores(model, elites, rng), [1.0, 0.0, math.sqrt(20.0)])
    two = SurpriseSelection(settings("ss-me", k_ss=2, n_ss=2)).scores(model, elites, rng)
    np.testing.assert_allclose(two, [(1.0 + math.sqrt(73.0)) / 2, math.sqrt(80.0) / 2, math.sqrt(20.0)])


def test_surprise_selection_breeds_from_the_most_surprising_elite(monkeypatch):
    run = new_run(settings("ss-me", bins=(10, 10), ranges=((0.0, 12.0), (0.0, 12.0)), k_ss=2, n_ss=1,
                           tournament=4, batch=2, population_size=2))
    run.ask()
    tell(run, [[0.0, 0.0], [10.0, 0.0]], [1.0, 1.0])             # batch 1 (elites 0, 1), clustered
    run.ask()
    tell(run, [[2.0, 3.0], [10.0, 6.0]], [1.0, 1.0])             # ... and batch 2 (elites 2, 3): p = (4, 6), (10, 12)
    # surprise: elite 0 at (0, 0) -> 7.21, 1 at (10, 0) -> 8.49, 2 at (2, 3) -> 3.61, 3 at (10, 6) -> 6.0
    np.testing.assert_allclose(sorted(run.selection_state.predictions.tolist()), [[4.0, 6.0], [10.0, 12.0]])
    parents = breeding_parents(monkeypatch, run)
    assert parents and all(m == d == 1 for m, d in parents)


# ----------------------------------------------------------------------------------- runs of the maze params
def maze_params(algorithm, **kw):
    base = {"population_size": 30, "generations": 5, "k_ss": 10, "n_ss": 2}
    base.update(kw)
    return apply_overrides(defaults_for("medium", algorithm), base)


def fingerprint(driver) -> list:
    return [(r.run_index, r.evaluations, r.evaluations_to_solve, r.champion_quality,
             [dataclasses.astuple(g) for g in r.generations], r.positions.tobytes()) for r in driver.results()]


@pytest.mark.parametrize("algorithm", ["me", "ns-me", "ss-me"])
def test_seeded_runs_are_reproducible_resumable_and_independent_of_their_batch(algorithm):
    p = maze_params(algorithm)
    ev = WeightHashEvaluator()
    straight = MapElitesRuns(p, ev, root_seed=4, n_runs=2, engine="reference")
    straight.run()
    assert all(r.evaluations == p.max_evaluations or r.evaluations_to_solve for r in straight.results())
    assert straight.results()[0].generations[-1].coverage > straight.results()[0].generations[0].coverage

    stopped = MapElitesRuns(p, ev, root_seed=4, n_runs=2, engine="reference")
    stopped.run(max_rounds=2)
    resumed = MapElitesRuns.from_state_dict(pickles.loads(pickles.dumps(stopped.state_dict())), ev)
    resumed.run()
    assert fingerprint(resumed) == fingerprint(straight)

    alone = MapElitesRuns(p, ev, root_seed=4, run_indices=[1], engine="reference")
    alone.run()
    assert fingerprint(alone) == fingerprint(straight)[1:]
    other = MapElitesRuns(p, ev, root_seed=5, n_runs=2, engine="reference")
    other.run()
    assert fingerprint(other) != fingerprint(straight)


def test_one_evaluator_call_per_round_for_every_run_and_the_budget_counts_the_initial_population():
    p = maze_params("ss-me", stop_at_solution=False, me_batch=20)
    ev = WeightHashEvaluator()
    d = MapElitesRuns(p, ev, root_seed=1, n_runs=3, engine="reference")
    d.run()
    # 150 evaluations: the initial 30, then batches of 20 (the last one 20 too: 30 + 6 x 20 = 150)
    assert ev.calls == 7 and d.rounds == 7
    assert all(r.evaluations == 150 and len(r.positions) == 150 for r in d.results())
    assert d.progress() == {"evaluations": 450, "left": 0, "solved": sum(r.solved_at is not None for r in d.runs),
                            "active": 0, "runs": 3}


def test_compiled_and_reference_engines_make_the_same_runs():
    p = maze_params("ns-me", generations=3)
    a = MapElitesRuns(p, WeightHashEvaluator(), root_seed=2, n_runs=1, engine="reference")
    b = MapElitesRuns(p, WeightHashEvaluator(), root_seed=2, n_runs=1, engine="compiled")
    a.run()
    b.run()
    assert fingerprint(a) == fingerprint(b)


def test_parameters_are_checked_and_a_missing_pyribs_is_one_line_naming_the_extra(monkeypatch):
    with pytest.raises(InputError, match="--me-tournament: must be an integer >= 1"):
        maze_params("me", me_tournament=0)
    with pytest.raises(InputError, match="--me-bins"):
        maze_params("me", me_bins=0)
    with pytest.raises(InputError, match="--me-batch"):
        maze_params("me", me_batch=0)
    monkeypatch.setattr(algorithms, "pyribs_available", lambda: False)
    with pytest.raises(InputError) as e:
        maze_params("ss-me")
    assert str(e.value) == ("--algo: ss-me (MAP-Elites) needs pyribs, which is not installed: "
                            "pip install 'ss_taichi[qd]'")
    maze_params("ss")                                              # the other algorithms do not need it
