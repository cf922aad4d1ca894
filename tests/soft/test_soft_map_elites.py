"""MAP-Elites for soft robots (ss_taichi/softbody/map_elites.py): the grid is the thesis' feature map, runs share
the search's one evaluator call per generation with the other algorithms, and resume from a pickle exactly (a
material-counting stand-in simulates; no Taichi)."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from soft_fakes import FakeEvaluator

from ss_taichi.errors import InputError
from ss_taichi.evo import algorithms
from ss_taichi.softbody.map_elites import SoftMapElitesRun, descriptors, soft_run
from ss_taichi.softbody.search import SoftRun, SoftSearch, SoftSearchParams, feature_bins, feature_map, validate_soft


def params(algo, **kw):
    base = dict(algorithm=algo, resolution=3, population_size=12, generations=6, k_ss=4, n_ss=2, feature_every=1)
    base.update(kw)
    return SoftSearchParams(**base)


def search(algos, seed=7, **kw):
    return SoftSearch([params(a, **kw) for a in algos], root_seed=seed, run_factory=soft_run, engine="reference")


def fingerprint(s):
    return [(r.history, r.best_fitness, [g.weight.tolist() for g in r.ask()]) for r in s.runs]


def test_the_grid_is_the_feature_map_and_every_run_shares_one_evaluator_call():
    ev = FakeEvaluator()
    s = search(["me", "ns-me", "ss-me", "ns"])
    while not s.done:
        s.step(ev)
    assert len(ev.calls) == 6                                            # one batched call per generation
    assert all(r.generation == 6 and r.evaluations == 72 for r in s.runs)
    for run in s.runs[:3]:
        assert isinstance(run, SoftMapElitesRun)
        grid = np.full((27, 27), np.nan)
        data = run.map_elites.archive.data(["index", "objective"])
        grid.ravel()[data["index"]] = data["objective"]
        # every evaluation is sampled (feature_every = 1), so the best per feature-map bin is the grid's elite
        np.testing.assert_array_equal(grid, feature_map(run.features, 27))
        assert run.history[-1]["elites"] == len(data["index"]) == run.explored_bins()
        assert run.history[-1]["qd_score"] == pytest.approx(np.nansum(grid))


def test_a_robots_descriptor_is_the_centre_of_its_feature_map_bin():
    robots = [np.array([[[0, 1, 2]]], np.int8).reshape(1, 1, 3), np.full((3, 3, 3), 2, np.int8)]
    np.testing.assert_array_equal(descriptors(robots, 27), [[9.5, 18.5], [26.5, 26.5]])
    np.testing.assert_array_equal(feature_bins(np.array([2 / 3, 1.0]), np.array([1 / 3, 1.0])), [[9, 18], [26, 26]])


@pytest.mark.parametrize("algo", ["me", "ss-me"])
def test_seeded_soft_runs_are_reproducible_and_resume_from_a_pickle(algo):
    ev = FakeEvaluator()
    straight = search([algo, algo])
    while not straight.done:
        straight.step(ev)
    stopped = search([algo, algo])
    stopped.step(ev)
    stopped.step(ev)
    resumed = pickle.loads(pickle.dumps(stopped))
    while not resumed.done:
        resumed.step(ev)
    assert fingerprint(resumed) == fingerprint(straight)
    other = search([algo, algo], seed=8)
    while not other.done:
        other.step(ev)
    assert fingerprint(other) != fingerprint(straight)


def test_a_smaller_batch_spends_the_same_budget_in_more_rounds():
    ev = FakeEvaluator()
    s = search(["ns-me"], me_batch=5)
    while not s.done:
        s.step(ev)
    assert s.runs[0].evaluations == 72 and s.runs[0].generation == 1 + 12   # 12 + 12 x 5


def test_map_elites_parameters_and_runs_are_checked(monkeypatch):
    assert validate_soft(params("ss-me")).algorithm == "ss-me"
    with pytest.raises(InputError, match="--me-tournament"):
        validate_soft(params("me", me_tournament=0))
    with pytest.raises(ValueError, match="SoftMapElitesRun"):
        SoftRun(params("me"), np.random.SeedSequence(1))
    monkeypatch.setattr(algorithms, "pyribs_available", lambda: False)
    with pytest.raises(InputError, match=r"pip install 'ss_taichi\[qd\]'"):
        validate_soft(params("ns-me"))
