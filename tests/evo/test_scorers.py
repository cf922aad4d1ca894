"""Scorers on hand-computed cases (thesis Eqs. 2.3, 3.1–3.3; maze-domain.md §4–§6)."""

from __future__ import annotations

import numpy as np
import pytest

from ss_taichi.evo.novelty import ArchiveParams, NoveltyArchive, knn_mean, pairwise_distance
from ss_taichi.evo.scorers import (
    SCORERS,
    NoveltyScorer,
    NoveltySurpriseScorer,
    ObjectiveScorer,
    RandomScorer,
    ScoreBatch,
    SurpriseScorer,
    make_scorer,
)
from ss_taichi.evo.surprise import kmeans, linear_prediction, surprise_scores
from ss_taichi.maze.params import SearchParams, objective_fitness


def batch(points, population=None, distance=None):
    points = np.asarray(points, float)
    pop = points if population is None else np.asarray(population, float)
    d = np.zeros(len(points)) if distance is None else np.asarray(distance, float)
    return ScoreBatch(np.arange(len(points)), points, -d, pop)  # the maze's quality: minus the goal distance


def test_objective_floor():
    np.testing.assert_allclose(objective_fitness([0.0, 100.0, 299.95, 500.0]), [300.0, 200.0, 0.1, 0.1])
    out = ObjectiveScorer(SearchParams.OBJECTIVE_OFFSET, SearchParams.OBJECTIVE_FLOOR).score(
        [None], [batch([[0, 0]], distance=[250.0])], [None], rescore=False)
    assert out[0].tolist() == [50.0]


def test_metrics():
    a = np.array([[0.0, 0.0]])
    b = np.array([[3.0, 4.0]])
    assert pairwise_distance(a, b)[0, 0] == 5.0
    assert pairwise_distance(a, b, "mean_abs")[0, 0] == 3.5


def test_knn_mean_self_included_and_few_refs():
    pop = np.array([[0.0, 0.0], [3.0, 4.0], [6.0, 8.0]])
    # query = member 0: distances 0 (itself), 5, 10
    assert knn_mean(pop[:1], pop, 2)[0] == pytest.approx(2.5)
    assert knn_mean(pop[:1], pop, 15)[0] == pytest.approx(5.0)  # fewer than k: mean over all
    assert knn_mean(pop[:1], pop, 2, "mean_abs")[0] == pytest.approx(1.75)
    # the k-d tree path agrees with the dense path
    rng = np.random.default_rng(0)
    q, r = rng.uniform(0, 100, (300, 2)), rng.uniform(0, 100, (400, 2))
    dense = np.sort(pairwise_distance(q, r), axis=1)[:, :15].mean(axis=1)
    np.testing.assert_allclose(knn_mean(q, r, 15), dense)
    dense1 = np.sort(pairwise_distance(q, r, "mean_abs"), axis=1)[:, :15].mean(axis=1)
    np.testing.assert_allclose(knn_mean(q, r, 15, "mean_abs"), dense1)


def test_novelty_scorer_uses_archive_and_population():
    sc = NoveltyScorer(k=2)
    st = sc.new_state(10)
    st.archive._append(np.array([0.0, 10.0]))
    out = sc.score([st], [batch([[0.0, 0.0]], population=[[0.0, 0.0], [0.0, 4.0]])], [None], rescore=False)
    assert out[0][0] == pytest.approx((0.0 + 4.0) / 2)


def test_archive_admission_and_threshold_dynamics():
    arc = NoveltyArchive(ArchiveParams(threshold=6.0))
    pts = np.array([[0.0, 0.0], [5.0, 0.0], [7.0, 0.0], [12.0, 0.0], [20.0, 0.0]])
    # first admitted unconditionally; 5 (d=5) rejected; 7 (d=7>6) admitted; 12 (d=5 to 7) rejected; 20 admitted
    assert arc.admission_pass(pts) == 3
    assert arc.points[:, 0].tolist() == [0.0, 7.0, 20.0]
    assert arc.admission_pass(pts) == 0  # archived members have distance 0, never added twice
    arc.update_threshold()  # 3 added since the last update: no change, timeout reset
    assert arc.threshold == 6.0 and arc.timeout == 0
    for _ in range(9):
        arc.update_threshold()
    assert arc.threshold == 6.0 and arc.timeout == 9
    arc.update_threshold()  # tenth empty generation: x0.95
    assert arc.threshold == pytest.approx(5.7) and arc.timeout == 0
    arc.admission_pass(np.array([[100.0 * i, 50.0] for i in range(1, 6)]))  # 5 > 4 added
    arc.update_threshold()
    assert arc.threshold == pytest.approx(5.7 * 1.2)
    low = NoveltyArchive(ArchiveParams(threshold=0.26, floor=0.25))
    for _ in range(10):
        low.update_threshold()
    assert low.threshold == 0.25  # floored


def test_kmeans_seeded_from_previous_and_empty_cluster_keeps_centroid(rng):
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [10.0, 0.0], [11.0, 0.0]])
    init = np.array([[10.0, 1.0], [0.0, 1.0], [50.0, 50.0]])  # third centroid gets no points
    cent, labels = kmeans(pts, 3, rng, init=init)
    np.testing.assert_allclose(cent, [[10.5, 0.0], [0.5, 0.0], [50.0, 50.0]])
    assert labels.tolist() == [1, 1, 0, 0]  # cluster identities follow the seeds


def test_linear_prediction():
    c0 = np.array([[0.0, 0.0], [10.0, 10.0]])
    c1 = np.array([[1.0, 2.0], [10.0, 7.0]])
    np.testing.assert_allclose(linear_prediction([c0, c1], 2), [[2.0, 4.0], [10.0, 4.0]])
    np.testing.assert_allclose(linear_prediction([c0, c1], 1), c1)
    c2 = 2 * c1 - c0
    np.testing.assert_allclose(linear_prediction([c0, c1, c2], 3), 2 * c2 - c1)  # exact line
    with pytest.raises(ValueError):
        linear_prediction([c0], 2)


def test_surprise_score_eq_3_2():
    preds = np.array([[0.0, 0.0], [0.0, 10.0], [100.0, 0.0]])
    assert surprise_scores(np.array([[0.0, 4.0]]), preds, 1)[0] == pytest.approx(4.0)
    assert surprise_scores(np.array([[0.0, 4.0]]), preds, 2)[0] == pytest.approx(5.0)


def test_surprise_model_random_phase_then_predictions(rng):
    sc = SurpriseScorer(k=2, n=1, h=2)
    st = sc.new_state(4)
    gen0 = np.array([[0.0, 0.0], [0.0, 1.0], [10.0, 0.0], [10.0, 1.0]])
    sc.begin([st], [gen0], [rng])
    s0 = sc.score([st], [batch(gen0)], [rng], rescore=False)[0]
    assert st.predictions is None and np.all((0 <= s0) & (s0 < 1))  # Algorithm 2, lines 2–4
    c0 = st.history[-1].copy()
    gen1 = gen0 + np.array([2.0, 0.0])
    sc.update_model([st], [gen1], [rng], initial=False)
    c1 = st.history[-1]
    # clusters stay connected: the centroid moved by +2 in x, same index
    np.testing.assert_allclose(c1 - c0, [[2.0, 0.0], [2.0, 0.0]])
    np.testing.assert_allclose(st.predictions, 2 * c1 - c0)
    s = sc.score([st], [batch(np.array([[4.0, 0.5]]))], [rng], rescore=False)[0]
    assert s[0] == pytest.approx(np.min(np.linalg.norm(st.predictions - [4.0, 0.5], axis=1)))
    sc.update_model([st], [gen1], [rng], initial=True)  # the initial call after begin() is a no-op
    assert st.generations == 2


@pytest.mark.parametrize("empty", ["centroid", "hold"])
def test_prediction_of_a_cluster_left_empty(rng, empty):
    """Cluster 1 moves +2 in x per generation, then no behaviour joins it: its centroid stays (k-means), and its
    prediction is that centroid ("centroid") or stays where the last trend put it ("hold", thesis §7.1.1) -- until
    a behaviour joins the cluster again; cluster 0 keeps moving and predicting in both cases."""
    sc = SurpriseScorer(k=2, n=1, h=2, empty_predictions=empty)
    st = sc.new_state(4)
    far = np.array([[0.0, 0.0], [0.0, 1.0], [100.0, 0.0], [100.0, 1.0]])
    sc.begin([st], [far], [rng])
    sc.update_model([st], [far + [2.0, 0.0]], [rng], initial=False)
    near, gone = (0, 1) if st.history[-1][0, 0] < 50 else (1, 0)  # the first clustering picks random seeds
    np.testing.assert_allclose(st.predictions[[near, gone]], [[4.0, 0.5], [104.0, 0.5]])
    only_first = np.array([[5.0, 0.0], [5.0, 1.0], [6.0, 0.0], [6.0, 1.0]])  # nobody near cluster `gone`
    sc.update_model([st], [only_first], [rng], initial=False)
    np.testing.assert_allclose(st.history[-1][[near, gone]], [[5.5, 0.5], [102.0, 0.5]])
    want = [104.0, 0.5] if empty == "hold" else [102.0, 0.5]
    np.testing.assert_allclose(st.predictions[[near, gone]], [[9.0, 0.5], want])
    sc.update_model([st], [only_first], [rng], initial=False)  # still empty: still unmoved
    np.testing.assert_allclose(st.predictions[[near, gone]], [[5.5, 0.5], want])
    back = np.array([[5.0, 0.0], [5.0, 1.0], [103.0, 0.0], [103.0, 1.0]])  # the cluster is joined again
    sc.update_model([st], [back], [rng], initial=False)
    np.testing.assert_allclose(st.predictions[[near, gone]], [[4.5, 0.5], [104.0, 0.5]])
    with pytest.raises(ValueError, match="empty_predictions"):
        SurpriseScorer(empty_predictions="drop")


def test_predict_from_previous_is_algorithm_2_lines_6_7(rng):
    """predict_from="previous": generation g's clusters b_g are stored, its predictions come from b_{g-2} and
    b_{g-1}, so generations 0 and 1 are random (g < h); "newest" predicts from b_{g-1} and b_g."""
    gens = [np.array([[0.0, 0.0], [0.0, 1.0], [50.0, 0.0], [50.0, 1.0]]) + [3.0 * g, 0.0] for g in range(4)]
    for g in range(2):  # a later generation's second cluster moves twice as fast
        gens[g + 2][2:] += [3.0 * (g + 1), 0.0]
    models = {}
    for mode in ("newest", "previous"):
        sc = SurpriseScorer(k=2, n=1, h=2, predict_from=mode)
        st = sc.new_state(4)
        sc.begin([st], [gens[0]], [rng])
        seen = [st.predictions]
        for g in range(1, 4):
            sc.update_model([st], [gens[g]], [rng], initial=False)
            seen.append(st.predictions)
        models[mode] = (st, seen)
    st, seen = models["newest"]
    c = st.history  # the last two clusterings (b_2, b_3)
    assert seen[0] is None and seen[1] is not None
    np.testing.assert_allclose(seen[3], 2 * c[-1] - c[-2])
    st, seen = models["previous"]
    assert seen[0] is None and seen[1] is None and seen[2] is not None  # random in generations 0 and 1
    c = st.history  # b_1, b_2, b_3: one more kept
    assert len(c) == 3
    np.testing.assert_allclose(seen[3], 2 * c[-2] - c[-3])  # b_3 is stored, not used
    def by_x(a):  # the two models seeded their first clustering differently: compare cluster sets
        return a[np.argsort(a[:, 0])]

    np.testing.assert_allclose(by_x(seen[3]), by_x(models["newest"][1][2]))  # "newest", one generation earlier
    with pytest.raises(ValueError, match="predict_from"):
        SurpriseScorer(predict_from="future")


def test_surprise_model_checkpoint_from_before_the_empty_history(rng):
    import pickle

    sc = SurpriseScorer(k=2, n=1, h=2)
    st = sc.new_state(4)
    pop = np.array([[0.0, 0.0], [0.0, 1.0], [50.0, 0.0], [50.0, 1.0]])
    sc.begin([st], [pop], [rng])
    old = st.__dict__.copy()
    del old["empty_history"], old["predict_from"], old["empty_predictions"], old["birth_scores"]
    restored = pickle.loads(pickle.dumps(st))
    restored.__dict__.clear()
    restored.__setstate__(old)
    sc.update_model([restored], [pop + 1.0], [rng], initial=False)
    np.testing.assert_allclose(restored.predictions, 2 * restored.history[-1] - restored.history[-2])


@pytest.mark.parametrize("mode", ["predict", "random", "current"])
def test_the_boundary_before_any_birth_leaves_the_surprise_model_alone(rng, mode):
    """initial_update="once": a steady-state boundary with birth count 0 (the population is still the initial one,
    which begin() clustered) changes no model and says so; the next boundary (birth count P) updates as before.
    "twice" clusters the initial population again at birth count 0 (decision 29)."""
    gen0 = np.array([[0.0, 0.0], [0.0, 1.0], [10.0, 0.0], [10.0, 1.0]])
    gen1 = gen0 + [2.0, 0.0]
    bounds = ((0.0, 300.0), (0.0, 150.0))
    for initial_update, generations in (("once", 1), ("twice", 2)):
        sc = SurpriseScorer(k=2, n=1, h=2, mode=mode, bounds=bounds, initial_update=initial_update)
        a, b = sc.new_state(4), sc.new_state(4)
        sc.begin([a, b], [gen0, gen0], [rng, rng])
        before = [m.predictions for m in (a, b)]
        changed = sc.update_model([a, b], [gen0, gen1], [rng, rng], initial=False, birth_counts=[0, 4])
        assert changed == [initial_update == "twice", True]
        assert a.generations == generations and b.generations == 2
        if initial_update == "once":
            assert a.predictions is before[0] and len(a.history) == (0 if mode == "random" else 1)
        assert b.predictions is not before[1] and b.predictions is not None
        assert sc.update_model([a], [gen1], [rng], initial=False, birth_counts=[4]) == [True]
        assert a.generations == generations + 1
        assert sc.update_model([a], [gen1], [rng], initial=True) == [False]  # after begin(): no update
        assert a.generations == generations + 1


def test_generational_drivers_give_no_birth_counts_and_update_every_generation(rng):
    """The soft-robot loop calls update_model(initial=False) after scoring generation 1, without birth counts: that
    is a new generation, and the model takes it whatever initial_update says."""
    gen0 = np.array([[0.0, 0.0], [0.0, 1.0], [10.0, 0.0], [10.0, 1.0]])
    sc = SurpriseScorer(k=2, n=1, h=2, initial_update="once")
    st = sc.new_state(4)
    sc.begin([st], [gen0], [rng])
    sc.update_model([st], [gen0], [rng], initial=True)
    assert sc.update_model([st], [gen0 + [2.0, 0.0]], [rng], initial=False) == [True]
    assert st.generations == 2 and st.predictions is not None
    with pytest.raises(ValueError, match="initial_update"):
        SurpriseScorer(initial_update="thrice")


def test_composites_keep_the_archive_update_before_any_birth(rng):
    """NSS and the multi-objective scorers update their novelty part at birth count 0 (the original's
    end_of_gen_steady at offspring 0) and report a change; a composite without an archive (SS-LC) reports none."""
    from ss_taichi.evo.local_competition import LocalCompetition
    from ss_taichi.evo.scorers import MultiObjectiveScorer

    pop = np.array([[0.0, 0.0], [30.0, 0.0], [60.0, 0.0], [90.0, 0.0], [120.0, 0.0], [150.0, 0.0]])
    quality = -np.arange(6.0)
    alone = NoveltyScorer(k=2, archive=ArchiveParams(threshold=6.0))
    want = alone.new_state(6)
    alone.update_model([want], [pop], [rng], initial=True, qualities=[quality])
    assert alone.update_model([want], [pop], [rng], initial=False, qualities=[quality], birth_counts=[0]) is None
    assert want.archive.threshold == pytest.approx(6.0 * 1.2)  # six admitted > 4: raised, as the C++ does
    nss = NoveltySurpriseScorer(NoveltyScorer(k=2, archive=ArchiveParams(threshold=6.0)), SurpriseScorer(k=2))
    moo = MultiObjectiveScorer(("novelty", "surprise"), novelty=NoveltyScorer(k=2, archive=ArchiveParams(6.0)),
                               surprise=SurpriseScorer(k=2))
    for sc, novelty_of, surprise_of in ((nss, lambda s: s[0], lambda s: s[1]),
                                        (moo, lambda s: s.novelty, lambda s: s.surprise)):
        st = sc.new_state(6)
        sc.begin([st], [pop], [rng], qualities=[quality])
        sc.update_model([st], [pop], [rng], initial=True, qualities=[quality])
        assert sc.update_model([st], [pop], [rng], initial=False, qualities=[quality], birth_counts=[0]) is None
        archive = novelty_of(st).archive
        assert (archive.threshold, archive.timeout, archive.added_since_update) == (
            want.archive.threshold, want.archive.timeout, want.archive.added_since_update)
        np.testing.assert_array_equal(archive.points, want.archive.points)
        assert surprise_of(st).generations == 1
    ss_lc = MultiObjectiveScorer(("surprise", "local_competition"), surprise=SurpriseScorer(k=2),
                                 lc=LocalCompetition(2, use_archive=False))
    st = ss_lc.new_state(6)
    ss_lc.begin([st], [pop], [rng])
    assert ss_lc.update_model([st], [pop], [rng], initial=False, birth_counts=[0]) == [False]
    assert ss_lc.update_model([st], [pop], [rng], initial=False, birth_counts=[6]) == [True]


def test_surprise_scorer_pickled_before_initial_update_clusters_twice(rng):
    """A checkpoint's scorer from before the parameter existed keeps the old behaviour at birth count 0."""
    import pickle

    sc = SurpriseScorer(k=2, n=1, h=2)
    old = sc.__dict__.copy()
    del old["initial_update"]
    restored = pickle.loads(pickle.dumps(sc))
    restored.__dict__.clear()
    restored.__setstate__(old)
    assert restored.initial_update == "twice" and sc.initial_update == "once"
    st = restored.new_state(4)
    pop = np.array([[0.0, 0.0], [0.0, 1.0], [50.0, 0.0], [50.0, 1.0]])
    restored.begin([st], [pop], [rng])
    assert restored.update_model([st], [pop], [rng], initial=False, birth_counts=[0]) == [True]
    assert st.generations == 2


def test_surprise_variants(rng):
    pop = rng.uniform(0, 50, (40, 2))
    ssr = SurpriseScorer(k=7, n=2, mode="random", bounds=((0.0, 300.0), (0.0, 150.0)))
    st = ssr.new_state(40)
    ssr.begin([st], [pop], [rng])
    assert st.predictions.shape == (7, 2)
    assert np.all((st.predictions >= 0) & (st.predictions <= [300.0, 150.0]))
    ssnp = SurpriseScorer(k=5, n=1, mode="current")
    st2 = ssnp.new_state(40)
    ssnp.begin([st2], [pop], [rng])
    np.testing.assert_allclose(st2.predictions, st2.history[-1])  # no prediction phase


def test_novelty_surprise_linear_combination(rng):
    pop = np.array([[0.0, 0.0], [3.0, 4.0], [30.0, 40.0]])
    nov, sur = NoveltyScorer(k=2), SurpriseScorer(k=2, n=1, mode="current")
    nss = NoveltySurpriseScorer(nov, sur, lam=0.25)
    st = nss.new_state(3)
    nss.begin([st], [pop], [rng])
    nss.update_model([st], [pop], [rng], initial=True)
    got = nss.score([st], [batch(pop)], [rng], rescore=True)[0]
    n = nov.score([st[0]], [batch(pop)], [rng], rescore=True)[0]
    s = sur.score([st[1]], [batch(pop)], [rng], rescore=True)[0]
    np.testing.assert_allclose(got, 0.25 * n + 0.75 * s)
    assert not np.allclose(got, n)
    norm = NoveltySurpriseScorer(nov, sur, lam=0.5, normalise="running_max")
    st3 = norm.new_state(3)
    norm.begin([st3], [pop], [rng])
    out = norm.score([st3], [batch(pop)], [rng], rescore=True)[0]
    assert out.max() <= 1.0 + 1e-12


def test_random_scorer_keeps_value_on_rescore(rng):
    sc = RandomScorer()
    st = sc.new_state(5)
    b = ScoreBatch(np.array([3]), np.zeros((1, 2)), np.zeros(1), np.zeros((1, 2)))
    first = sc.score([st], [b], [rng], rescore=False)[0]
    again = sc.score([st], [b], [rng], rescore=True)[0]
    assert first.tolist() == again.tolist()


def test_registry():
    assert set(SCORERS) == {"objective", "random", "novelty", "surprise", "novelty-surprise", "multi-objective"}
    assert isinstance(make_scorer("novelty", k=3), NoveltyScorer)
    with pytest.raises(KeyError):
        make_scorer("nope")


def test_batched_single_queries_match_per_run_path(rng):
    from ss_taichi.evo.novelty import ArchiveParams

    for metric in ("euclidean", "mean_abs"):
        nov = NoveltyScorer(k=4, archive=ArchiveParams(metric=metric))
        sur = SurpriseScorer(k=5, n=2, mode="current", metric=metric)
        nst, sst, batches = [], [], []
        for r in range(3):
            pop = np.full((12, 2), np.inf)
            pop[: 8 + r] = rng.uniform(0, 100, (8 + r, 2))  # free slots are inf
            st = nov.new_state(12)
            st.archive.admission_pass(rng.uniform(0, 100, (r * 3, 2)))
            nst.append(st)
            m = sur.new_state(12)
            m.update(pop[np.isfinite(pop[:, 0])], rng)
            sst.append(m)
            batches.append(ScoreBatch(np.array([r]), pop[r: r + 1], np.zeros(1), pop))
        fast_n = nov.score(nst, batches, [rng] * 3, rescore=False)
        fast_s = sur.score(sst, batches, [rng] * 3, rescore=False)
        for st, m, b, fn, fs in zip(nst, sst, batches, fast_n, fast_s):
            pop = b.population[np.isfinite(b.population[:, 0])]
            refs = np.concatenate([st.archive.points, pop])
            assert fn[0] == pytest.approx(knn_mean(b.behaviour, refs, 4, metric)[0])
            assert fs[0] == pytest.approx(knn_mean(b.behaviour, m.predictions, 2, metric)[0])
