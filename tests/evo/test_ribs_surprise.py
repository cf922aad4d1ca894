"""SurpriseRanker (ss_taichi/evo/ribs_surprise.py) and its worked example (examples/ribs_surprise_cmame.py):
the order of a hand-built batch against hand-computed predictions (thesis Alg. 2, Eqs. 3.1-3.2), the random
phase, validation, reset (by hand and by an emitter's restart), determinism per seed, use inside a pyribs
EvolutionStrategyEmitter, and the example end to end at a reduced size."""

from __future__ import annotations

import csv
import functools
import importlib.util
import json

import numpy as np
import pytest
from conftest import REPO
from ribs.archives import GridArchive
from ribs.emitters import EvolutionStrategyEmitter
from ribs.emitters.rankers import RankerBase

from ss_taichi.evo.ribs_surprise import SurpriseRanker

# Two clusters: A at (0, 0) then (0, 2), B at (10, 0) then (12, 0) -> predictions (0, 4) and (14, 0) (h = 2,
# p = 2 c_t - c_{t-1}); every centroid is a mean of two exactly representable values, so every number is exact.
BATCH_1 = np.array([(-1, 0), (1, 0), (9, 0), (11, 0)], np.float64)
BATCH_2 = np.array([(-1, 2), (1, 2), (11, 0), (13, 0)], np.float64)
PREDICTIONS = np.array([(0, 4), (14, 0)], np.float64)
QUERY = np.array([(0, 4), (14, 0), (0, 0), (7, 7), (20, 0), (0, -3)], np.float64)
# distances to (0, 4) and (14, 0): 0|14.56, 14.56|0, 4|14, sqrt(58)|sqrt(98), 20.40|6, 7|14.32
SURPRISE_N1 = np.array([0.0, 0.0, 4.0, np.sqrt(58.0), 6.0, 7.0])  # nearest prediction
SURPRISE_N2 = np.array([np.sqrt(212.0) / 2, np.sqrt(212.0) / 2, 9.0, (np.sqrt(58.0) + np.sqrt(98.0)) / 2,
                        (np.sqrt(416.0) + 6.0) / 2, (7.0 + np.sqrt(205.0)) / 2])  # mean of both
ORDER_N1 = [3, 5, 4, 2, 0, 1]  # descending; the tie (0, 1) by index


def _rank(ranker: SurpriseRanker, measures: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return ranker.rank(None, None, {"measures": measures}, {})


def test_is_a_pyribs_ranker_with_the_thesis_defaults():
    ranker = SurpriseRanker(0)
    assert isinstance(ranker, RankerBase)
    assert (ranker.k, ranker.n, ranker.h) == (15, 4, 2)


def test_orders_a_batch_by_surprise_against_the_linear_prediction_of_two_previous_batches():
    ranker = SurpriseRanker(3, k=2, n=1)
    _rank(ranker, BATCH_1)
    assert ranker.predictions is None and ranker.batches == 1
    _rank(ranker, BATCH_2)
    np.testing.assert_array_equal(ranker.predictions[np.lexsort(ranker.predictions.T[::-1])], PREDICTIONS)
    indices, surprise = _rank(ranker, QUERY)
    np.testing.assert_allclose(surprise, SURPRISE_N1, rtol=1e-12, atol=1e-12)
    assert indices.tolist() == ORDER_N1
    assert ranker.batches == 3


def test_surprise_averages_the_n_nearest_predictions():
    ranker = SurpriseRanker(3, k=2, n=2)
    _rank(ranker, BATCH_1)
    _rank(ranker, BATCH_2)
    indices, surprise = _rank(ranker, QUERY)
    np.testing.assert_allclose(surprise, SURPRISE_N2, rtol=1e-12)
    assert indices.tolist() == np.argsort(-SURPRISE_N2, kind="stable").tolist() == [4, 5, 2, 3, 0, 1]


def test_a_longer_history_extrapolates_the_least_squares_line():
    # h = 3: the centroids move by +2 per batch in y (A) and x (B), so the fitted line predicts the same points
    ranker = SurpriseRanker(3, k=2, n=1, h=3)
    batch_0 = np.array([(-1, -2), (1, -2), (7, 0), (9, 0)], np.float64)  # A at (0, -2), B at (8, 0)
    for batch in (batch_0, BATCH_1, BATCH_2):
        assert ranker.predictions is None
        _rank(ranker, batch)
    np.testing.assert_allclose(ranker.predictions[np.lexsort(ranker.predictions.T[::-1])], PREDICTIONS, atol=1e-12)


def test_before_h_batches_the_scores_are_the_rankers_random_numbers():
    ranker = SurpriseRanker(11, k=2, n=1)
    indices, values = _rank(ranker, BATCH_1)
    expected = np.random.default_rng(11).random(len(BATCH_1))  # Algorithm 2 line 4, the first draw
    np.testing.assert_array_equal(values, expected)
    assert indices.tolist() == np.argsort(-expected).tolist()
    assert np.all((values >= 0) & (values < 1))


@pytest.mark.parametrize(("kwargs", "name"), [({"k": 0}, "k"), ({"k": 2.5}, "k"), ({"k": True}, "k"),
                                              ({"n": 0}, "n"), ({"h": 0}, "h"), ({"h": "2"}, "h"),
                                              ({"kmeans_max_iter": 0}, "kmeans_max_iter")])
def test_validation_names_the_argument(kwargs, name):
    with pytest.raises(ValueError, match=rf"^{name} must be a positive integer"):
        SurpriseRanker(0, **kwargs)


def test_n_may_not_exceed_k():
    with pytest.raises(ValueError, match=r"n must not exceed k .*n=5, k=4"):
        SurpriseRanker(0, k=4, n=5)
    SurpriseRanker(0, k=4, n=4)


def test_measures_must_keep_their_shape():
    ranker = SurpriseRanker(0, k=2, n=1)
    with pytest.raises(ValueError, match=r"must be \(batch_size, measure_dim\)"):
        _rank(ranker, np.zeros(4))
    _rank(ranker, BATCH_1)
    with pytest.raises(ValueError, match="has 3 dimensions, the previous batches had 2"):
        _rank(ranker, np.zeros((4, 3)))


def test_reset_forgets_the_batches_and_keeps_the_generator():
    ranker = SurpriseRanker(3, k=2, n=1)
    _, first = _rank(ranker, BATCH_1)
    _rank(ranker, BATCH_2)
    assert ranker.predictions is not None
    ranker.reset(None, None)
    assert ranker.predictions is None and ranker.batches == 0
    _, again = _rank(ranker, BATCH_1)  # random phase again, with new numbers
    assert again.shape == first.shape and not np.array_equal(again, first)
    _rank(ranker, BATCH_2)
    indices, _ = _rank(ranker, QUERY)  # the model rebuilt from the batches after the reset alone
    assert indices.tolist() == ORDER_N1


def test_the_same_seed_ranks_identically_and_another_seed_differently():
    batches = [np.random.default_rng(b).normal(size=(36, 2)) + [b, -b] for b in range(6)]

    def trace(seed):
        ranker = SurpriseRanker(seed)
        return [_rank(ranker, b) for b in batches]

    a, b, c = trace(5), trace(5), trace(6)
    for (ia, va), (ib, vb) in zip(a, b, strict=True):
        assert ia.tolist() == ib.tolist() and np.array_equal(va, vb)
    assert any(ia.tolist() != ic.tolist() for (ia, _), (ic, _) in zip(a, c, strict=True))


def _emitter(ranker, seed=7, **kwargs) -> EvolutionStrategyEmitter:
    archive = GridArchive(solution_dim=4, dims=(10, 10), ranges=[(-10, 10)] * 2, seed=seed)
    return EvolutionStrategyEmitter(archive, x0=np.zeros(4), sigma0=0.5, ranker=ranker, batch_size=12, seed=seed,
                                    **kwargs)


def _tell(emitter: EvolutionStrategyEmitter) -> np.ndarray:
    solutions = emitter.ask()
    objectives, measures = -np.square(solutions).sum(axis=1), solutions[:, :2] * 3.0
    add_info = emitter.archive.add(solutions, objectives, measures)
    emitter.tell(solutions, objectives, measures, add_info)
    return solutions


def test_an_instance_serves_one_emitter_and_takes_its_seed():
    shared = SurpriseRanker(k=4, n=2)
    emitter = _emitter(shared)
    assert emitter._ranker is shared
    with pytest.raises(ValueError, match="already serves an emitter"):
        _emitter(shared)
    twin = _emitter(SurpriseRanker(k=4, n=2))  # no seed of its own: both take the emitter's (seed 7)
    own_seed = _emitter(SurpriseRanker(99, k=4, n=2))  # the same emitter seed, the ranker keeps its own
    partial = _emitter(functools.partial(SurpriseRanker, k=4, n=2))  # pyribs' callable form, emitter's seed
    runs = [[_tell(e) for _ in range(5)] for e in (emitter, twin, own_seed, partial)]
    for same in (runs[1], runs[3]):
        assert all(np.array_equal(x, y) for x, y in zip(runs[0], same, strict=True))
    assert np.array_equal(runs[0][0], runs[2][0])  # the first batch comes from the CMA-ES alone
    assert not np.array_equal(runs[0][-1], runs[2][-1])  # then the ranker's random phase steers it
    assert shared.batches == 5 and shared.predictions.shape == (4, 2)


def test_the_emitter_resets_the_model_at_each_restart():
    ranker = SurpriseRanker(k=4, n=2)
    emitter = _emitter(ranker, restart_rule=3)  # restart after every third tell
    for tell in range(1, 7):
        _tell(emitter)
        assert ranker.batches == tell % 3
    assert emitter.restarts == 2


# ---- the worked example, reduced: 2 replicates x 20 iterations, 3 emitters, a 20 x 20 archive

def _example():
    spec = importlib.util.spec_from_file_location("ribs_surprise_cmame", REPO / "examples" / "ribs_surprise_cmame.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_sphere_benchmark_by_hand():
    example = _example()
    x = np.array([[2.048] * 4, [-5.12] * 4, [10.24, 0.0, 1.0, -20.48]])
    objectives, measures = example.sphere_linear_projection(x)
    np.testing.assert_allclose(objectives, [100.0, 0.0, 100 * (1 - (8.192**2 + 2.048**2 + 1.048**2 + 22.528**2)
                                                                / (4 * 7.168**2))])
    np.testing.assert_allclose(measures, [[4.096, 4.096], [-10.24, -10.24], [0.5, 1.0 - 0.25]])


def test_the_worked_example_runs_end_to_end_and_surprise_is_not_the_input_order(tmp_path, monkeypatch):
    example = _example()

    class InputOrder(RankerBase):
        """What a broken SurpriseRanker returning the batch as it came would do."""

        def rank(self, emitter, archive, data, add_info):
            return np.arange(len(data["measures"])), np.arange(len(data["measures"]), 0, -1.0)

    monkeypatch.setitem(example.RANKERS, "input_order", lambda args: InputOrder)
    monkeypatch.setitem(example.RANKERS, "imp_again", example.RANKERS["imp"])
    reduced = ["--seeds", "2", "--iterations", "20", "--emitters", "3", "--grid", "20", "--log-every", "5"]
    results = example.main(["--rankers", "surprise,imp,input_order", *reduced, "--out", str(tmp_path)])

    assert {p.name for p in tmp_path.iterdir()} == {"results.json", "runs.csv", "curves.csv", "curves.png"}
    assert json.loads((tmp_path / "results.json").read_text()) == results
    summary = results["summary"]
    for ranker in ("surprise", "imp", "input_order"):
        assert summary[ranker]["runs"] == 2
        assert 0 < summary[ranker]["coverage"]["mean"] <= 1 and summary[ranker]["qd_score"]["mean"] > 0
    for other in ("imp", "input_order"):
        for p in summary[other]["mann_whitney_vs_surprise"].values():
            assert 0 <= p <= 1
    runs = list(csv.DictReader((tmp_path / "runs.csv").open()))
    assert len(runs) == 6 and {int(r["evaluations"]) for r in runs} == {20 * 3 * 36}  # equal evaluations

    curves = list(csv.DictReader((tmp_path / "curves.csv").open()))
    for ranker in ("surprise", "imp"):
        for replicate in ("0", "1"):
            mine = [r for r in curves if r["ranker"] == ranker and r["replicate"] == replicate]
            assert [int(r["iteration"]) for r in mine] == [0, 5, 10, 15, 20]
            coverage = [float(r["coverage"]) for r in mine]
            assert coverage == sorted(coverage) and coverage[-1] > coverage[1] > 0  # the archive fills

    # the same seeds with the batch left in its input order give other archives: surprise reorders the batch
    finals = {(r["ranker"], r["replicate"]): float(r["qd_score"]) for r in runs}
    assert all(finals["surprise", rep] != finals["input_order", rep] for rep in ("0", "1"))
    # and the arms of a replicate share their seeds: two arms with the same ranker give the same finals
    again = example.main(["--rankers", "imp,imp_again", *reduced[:2], "--iterations", "5", *reduced[4:],
                          "--out", str(tmp_path / "twice")])
    finals = [(r["replicate"], r["qd_score"], r["coverage"]) for r in again["runs"]]
    assert finals[0] == finals[1] and finals[2] == finals[3] and finals[0] != finals[2]
