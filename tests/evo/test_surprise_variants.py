"""The surprise variants of the thesis' future work (§7.1.1, §7.1.3; docs/algorithms.md decisions 31-33) on
hand-computed cases: the quadratic and ensemble prediction models, the heatmap deviation and local competition in
prediction space; their parameters and errors; and short seeded runs of each through the lock-stepped driver."""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import pickle

import numpy as np
import pytest

from ss_taichi.errors import InputError
from ss_taichi.evo.algorithms import build_scorer
from ss_taichi.evo.local_competition import LocalCompetition, local_competition, prediction_centres
from ss_taichi.evo.lockstep import LockstepRuns, WeightHashEvaluator
from ss_taichi.evo.params import apply_overrides
from ss_taichi.evo.scorers import MultiObjectiveScorer, ScoreBatch, SurpriseScorer
from ss_taichi.evo.surprise import (
    HEATMAP_CELL,
    SurpriseModel,
    ensemble_members,
    ensemble_weights,
    heatmap,
    linear_prediction,
    quadratic_prediction,
)
from ss_taichi.maze.params import defaults_for


def batch(points, quality=None, population=None, population_quality=None):
    points = np.asarray(points, float)
    q = np.zeros(len(points)) if quality is None else np.asarray(quality, float)
    pop = points if population is None else np.asarray(population, float)
    pq = q if population_quality is None else np.asarray(population_quality, float)
    return ScoreBatch(np.arange(len(points)), points, q, pop, pq)


# ---------------------------------------------------------------------------------------- prediction models
def test_quadratic_prediction_through_three_points_is_the_exact_interpolation():
    c0, c1, c2 = np.array([[0.0, 5.0], [2.0, -1.0]]), np.array([[1.0, 7.0], [2.0, 4.0]]), np.array(
        [[4.0, 6.0], [2.0, 3.0]])
    np.testing.assert_array_equal(quadratic_prediction([c0, c1, c2], 3), 3 * c2 - 3 * c1 + c0)
    # more than three points: the least-squares parabola; an exact parabola is continued exactly
    t = np.arange(6.0)
    parabola = [np.array([[2.0 - 3.0 * s + 0.5 * s * s, 7.0]]) for s in t]
    np.testing.assert_allclose(quadratic_prediction(parabola, 6), [[2.0 - 18.0 + 18.0, 7.0]], atol=1e-12)
    # noisy points: the same value as NumPy's least-squares fit
    y = np.array([0.3, 1.9, 2.2, 5.1, 9.8])
    coeffs = np.polyfit(np.arange(5.0), y, 2)
    assert quadratic_prediction([np.array([[v]]) for v in y], 5)[0, 0] == pytest.approx(np.polyval(coeffs, 5.0))
    with pytest.raises(ValueError, match="h >= 3"):
        quadratic_prediction([c0, c1], 2)


def test_ensemble_members_follow_what_h_allows():
    assert ensemble_members(2) == ("persistence", "linear")
    assert ensemble_members(3) == ensemble_members(5) == ("persistence", "linear", "quadratic")
    with pytest.raises(ValueError):
        ensemble_members(1)


def _ensemble_model(**kw) -> SurpriseModel:
    return SurpriseModel(k=2, h=2, model="ensemble", predict_from=kw.pop("predict_from", "newest"), **kw)


#: Cluster A moves along x (0, 1, 3, 6), cluster B stays at (100, 0): two behaviours a generation, two clusters.
MOVES = [np.array([[x, 0.0], [100.0, 0.0]]) for x in (0.0, 1.0, 3.0, 6.0)]


def test_ensemble_weights_follow_each_models_smoothed_error_by_hand():
    m = _ensemble_model()
    rng = np.random.default_rng(0)
    m.update(MOVES[0], rng)
    assert m.predictions is None  # fewer than h = 2 generations: the random phase
    m.update(MOVES[1], rng)
    # first predictions: persistence = c_2, linear = 2 c_2 - c_1; no error known yet, equal weights
    a = int(np.argmin(m.history[-1][:, 0]))  # cluster A's index (k-means' first seeding is random)
    np.testing.assert_array_equal(m.predictions[:, a], [[1.0, 0.0], [2.0, 0.0]])
    np.testing.assert_array_equal(m.weights, [0.5, 0.5])
    assert m.errors is None
    m.update(MOVES[2], rng)
    # errors against c_3 = (3, 0): persistence |1 - 3| = 2, linear |2 - 3| = 1, cluster B 0: means 1.0 and 0.5
    np.testing.assert_allclose(m.errors, [1.0, 0.5])
    np.testing.assert_allclose(m.weights, [1 / 3, 2 / 3], rtol=1e-10)
    m.update(MOVES[3], rng)
    # new errors against c_4 = (6, 0): persistence 3 / 2 = 1.5, linear |5 - 6| / 2 = 0.5; smoothed with beta = 0.5:
    # E = 0.5 [1.0, 0.5] + 0.5 [1.5, 0.5] = [1.25, 0.5]; w ∝ [0.8, 2] = [2/7, 5/7]
    np.testing.assert_allclose(m.errors, [1.25, 0.5])
    np.testing.assert_allclose(m.weights, [2 / 7, 5 / 7], rtol=1e-10)
    np.testing.assert_array_equal(m.predictions[:, a], [[6.0, 0.0], [9.0, 0.0]])
    # surprise = the weighted sum of the deviations: (7, 0) is 1 from persistence's 6 and 2 from linear's 9
    assert m.scores(np.array([[7.0, 0.0]]), 1)[0] == pytest.approx(2 / 7 * 1 + 5 / 7 * 2, rel=1e-10)
    # predict_from="previous" predicts one generation later from the same clusterings: the same weights one later
    p = _ensemble_model(predict_from="previous")
    for gen in [*MOVES, MOVES[3]]:
        p.update(gen, rng)
    np.testing.assert_allclose(p.weights, [2 / 7, 5 / 7], rtol=1e-10)


def test_ensemble_weights_are_inverse_errors_and_a_perfect_model_takes_all():
    np.testing.assert_allclose(ensemble_weights([1.0, 3.0]), [0.75, 0.25])
    w = ensemble_weights([0.0, 2.0])
    assert w[0] == pytest.approx(1.0) and w[1] < 1e-11


def test_an_ensemble_with_h_3_adds_the_quadratic_and_ignores_empty_clusters_in_its_errors():
    m = SurpriseModel(k=2, h=3, model="ensemble", predict_from="newest")
    rng = np.random.default_rng(1)
    gens = [np.array([[x, 0.0], [100.0, 0.0]]) for x in (0.0, 1.0, 3.0, 6.0)]
    for g in gens[:3]:
        m.update(g, rng)
    a = int(np.argmin(m.history[-1][:, 0]))
    c0, c1, c2 = (h[a] for h in m.history)
    np.testing.assert_allclose(m.predictions[:, a], [c2, linear_prediction([c0, c1, c2], 3),
                                                     3 * c2 - 3 * c1 + c0])
    # the next generation leaves cluster B empty: only cluster A's error counts
    before = m.predictions[:, a, 0].copy()
    m.update(np.array([[6.0, 0.0], [6.5, 0.0]]), rng)
    assert m.empty_history[-1][1 - a]
    actual = m.history[-1][a, 0]
    np.testing.assert_allclose(m.errors, np.abs(before - actual))


# ------------------------------------------------------------------------------------------ heatmap surprise
BOX = ((0.0, 3.0), (0.0, 3.0))  # 3 x 3 cells of side 1


def test_heatmap_of_a_generation_is_counts_over_the_largest_count():
    pts = np.array([[0.5, 0.5], [0.2, 0.9], [1.5, 1.5], [2.5, 0.5]])
    np.testing.assert_array_equal(heatmap(pts, BOX, 1.0), [[1.0, 0.0, 0.5], [0.0, 0.5, 0.0], [0.0, 0.0, 0.0]])
    # the binning of the heatmap analysis (Table 4.1's grid), on the medium maze's box
    from ss_taichi.experiment.analysis import visit_grid

    rng = np.random.default_rng(3)
    pts = rng.uniform([-5.0, -5.0], [305.0, 155.0], (400, 2))
    counts = visit_grid(pts, (0.0, 0.0, 300.0, 150.0), HEATMAP_CELL)
    np.testing.assert_array_equal(heatmap(pts, ((0.0, 300.0), (0.0, 150.0)), HEATMAP_CELL),
                                  counts / counts.max())


def test_the_heatmap_cell_is_the_heatmap_analysis_cell():
    from ss_taichi.report import write_report
    from ss_taichi.report.maze import maze_section

    assert inspect.signature(write_report).parameters["cell"].default == HEATMAP_CELL
    assert inspect.signature(maze_section).parameters["cell"].default == HEATMAP_CELL


def test_heatmap_surprise_by_hand_on_a_3x3_grid():
    sc = SurpriseScorer(k=1, n=1, h=2, bounds=BOX, deviation="heatmap", cell=1.0, predict_from="newest")
    st = sc.new_state(8)
    # generation t-2: H = [[1, 0, .5], [0, .5, 0], [0, 0, 0]] (row = y)
    g2 = np.array([[0.5, 0.5], [0.5, 0.4], [1.5, 1.5], [2.5, 0.5]])
    # generation t-1: counts (0,0) 1, (1,1) 4, (0,2) 2, (2,0) 1 -> H = [[.25, 0, .5], [0, 1, 0], [.25, 0, 0]]
    g1 = np.array([[0.5, 0.5], *[[1.5, 1.5]] * 4, [2.5, 0.5], [2.2, 0.1], [0.5, 2.5]])
    rng = np.random.default_rng(0)
    sc.begin([st], [g2], [rng])
    queries = np.array([[0.5, 0.5], [2.5, 0.5], [1.5, 1.5], [0.5, 2.5], [2.9, 2.9], [10.0, -5.0]])
    s0 = sc.score([st], [batch(queries)], [rng], rescore=False)[0]
    assert st.predictions is None and np.all((0 <= s0) & (s0 < 1)) and len(set(s0)) == len(s0)  # random phase
    sc.update_model([st], [g1], [rng], initial=False)
    # H_t = clip(2 H_{t-1} - H_{t-2}, 0, 1) = [[0, 0, .5], [0, 1, 0], [.5, 0, 0]]
    np.testing.assert_allclose(st.predictions, [[0.0, 0.0, 0.5], [0.0, 1.0, 0.0], [0.5, 0.0, 0.0]])
    s = sc.score([st], [batch(queries)], [rng], rescore=False)[0]
    # 1 - H_t at each cell; (10, -5) lies outside the box and falls in the nearest edge cell, (x 2, y 0)
    np.testing.assert_allclose(s, [1.0, 0.5, 0.0, 0.5, 1.0, 0.5])
    # the batched path (several runs, one query each) gives the same scores per run
    st2 = pickle.loads(pickle.dumps(st))
    got = sc.score([st, st2], [batch(queries[[1]]), batch(queries[[2]])], [rng, rng], rescore=False)
    assert [g.tolist() for g in got] == [[0.5], [0.0]]


def test_heatmap_with_ss_np_scores_against_the_newest_map_and_ensemble_weights_maps():
    sc = SurpriseScorer(k=1, n=1, h=2, mode="current", bounds=BOX, deviation="heatmap", cell=1.0)
    st = sc.new_state(4)
    sc.begin([st], [np.array([[0.5, 0.5], [0.5, 0.5], [1.5, 0.5]])], [np.random.default_rng(0)])
    np.testing.assert_allclose(st.predictions[0], [1.0, 0.5, 0.0])
    ens = SurpriseModel(k=1, h=2, model="ensemble", deviation="heatmap", bounds=BOX, cell=1.0)
    rng = np.random.default_rng(0)
    ens.update(np.array([[0.5, 0.5]]), rng)           # H = 1 at (0, 0)
    ens.update(np.array([[0.5, 0.5], [1.5, 0.5], [1.5, 0.5]]), rng)  # H: (0,0) .5, (0,1) 1
    # persistence: the newest map; linear: clip(2 H1 - H0) -> (0,0) 0, (0,1) 1
    np.testing.assert_allclose(ens.predictions[:, 0, :2], [[0.5, 1.0], [0.0, 1.0]])
    ens.update(np.array([[1.5, 0.5]]), rng)           # actual: (0,1) 1, rest 0
    # mean absolute errors over the 9 cells: persistence .5 / 9, linear 0 -> linear takes (almost) all the weight
    np.testing.assert_allclose(ens.errors, [0.5 / 9, 0.0], atol=1e-15)
    assert ens.weights[1] > 1 - 1e-9


# ------------------------------------------------------------------------------ local competition, prediction space
def _lc_scorer(space: str, count: str = "not_better") -> tuple[MultiObjectiveScorer, object]:
    sc = MultiObjectiveScorer(("surprise", "local_competition"), surprise=SurpriseScorer(k=2, n=1, h=2),
                              lc=LocalCompetition(n=2, use_archive=False, count=count, space=space))
    st = sc.new_state(8)
    return sc, st


#: Behaviours and qualities (maximised) of a population of five; predictions at (0, 0) and (20, 0).
LC_POP = np.array([[1.0, 0.0], [2.0, 0.0], [6.0, 0.0], [7.0, 0.0], [8.0, 0.0]])
LC_QUALITY = np.array([-1.0, -2.0, -3.0, -10.0, -10.0])


def test_prediction_space_local_competition_by_hand():
    assert prediction_centres(np.array([[6.0, 0.0], [15.0, 0.0], [10.0, 0.0]]),
                              np.array([[0.0, 0.0], [20.0, 0.0]])).tolist() == [[0, 0], [20, 0], [0, 0]]  # tie: first
    q = batch(LC_POP[[2]], LC_QUALITY[[2]], LC_POP, LC_QUALITY)
    for count, behavioural, predictive in (("not_better", 2.0, 0.0), ("worse", 1.0, 0.0)):
        sc, st = _lc_scorer("prediction", count)
        st.surprise.predictions = np.array([[0.0, 0.0], [20.0, 0.0]])
        # (6, 0): its 2 nearest are itself and (7, 0), which it beats; its nearest prediction (0, 0) has (1, 0) and
        # (2, 0) nearest, both better than it
        got = sc.score([st], [q], [np.random.default_rng(0)], rescore=False)[0][:, 1]
        assert got.tolist() == [predictive]
        assert local_competition(LC_POP[[2]], LC_QUALITY[[2]], LC_POP, LC_QUALITY, 2, count=count).tolist() == [
            behavioural]
        # the batched path (several runs, one query each) agrees, run by run
        st2 = pickle.loads(pickle.dumps(st))
        st2.surprise.predictions = np.array([[7.5, 0.0], [30.0, 0.0]])  # nearest (7.5, 0): (7, 0), (8, 0)
        q2 = batch(LC_POP[[2]], LC_QUALITY[[2]], LC_POP, LC_QUALITY)
        both = sc.score([st, st2], [q, q2], [np.random.default_rng(0)] * 2, rescore=False)
        assert [b[0, 1] for b in both] == [predictive, 2.0 if count == "not_better" else 1.0 * 2]
        # the random phase (no predictions): the behavioural neighbourhood
        st.surprise.predictions = None
        got = sc.score([st], [q], [np.random.default_rng(0)], rescore=False)[0][:, 1]
        assert got.tolist() == [behavioural]


def test_prediction_space_local_competition_pools_an_ensembles_points():
    sc = MultiObjectiveScorer(("surprise", "local_competition"),
                              surprise=SurpriseScorer(k=2, n=1, h=2, model="ensemble"),
                              lc=LocalCompetition(n=2, use_archive=False, space="prediction"))
    st = sc.new_state(8)
    st.surprise.predictions = np.array([[[30.0, 0.0], [20.0, 0.0]], [[0.0, 0.0], [40.0, 0.0]]])  # (M, k, d)
    st.surprise.weights = np.array([0.5, 0.5])
    q = batch(LC_POP[[2]], LC_QUALITY[[2]], LC_POP, LC_QUALITY)
    assert sc.score([st], [q], [np.random.default_rng(0)], rescore=False)[0][0, 1] == 0.0  # around (0, 0)


# ------------------------------------------------------------------------------------- parameters and errors
@pytest.mark.parametrize(("algo", "over", "flag"), [
    ("ss", {"surprise_model": "quadratic"}, "--surprise-model"),            # h = 2
    ("ss", {"surprise_model": "ensemble", "history": 1}, "--surprise-model"),
    ("ns", {"surprise_model": "ensemble"}, "--surprise-model"),
    ("ss-np", {"surprise_model": "quadratic", "history": 3}, "--surprise-model"),
    ("ss", {"surprise_model": "cubic"}, "--surprise-model"),
    ("ss-r", {"surprise_deviation": "heatmap"}, "--surprise-deviation"),
    ("ssa-lc", {"surprise_deviation": "heatmap"}, "--surprise-deviation"),
    ("ss", {"surprise_deviation": "heatmap", "heatmap_cell": 0}, "--heatmap-cell"),
    ("ss", {"surprise_deviation": "heatmap", "empty_cluster_prediction": "hold"}, "--empty-cluster-prediction"),
    ("ns-lc", {"lc_space": "prediction"}, "--lc-space"),
    ("ss", {"lc_space": "prediction"}, "--lc-space"),
    ("ss-lc", {"lc_space": "prediction", "surprise_deviation": "heatmap"}, "--lc-space"),
    ("ss-lc", {"lc_space": "predictions"}, "--lc-space"),
])
def test_variants_are_validated_naming_the_flag(algo, over, flag):
    with pytest.raises(InputError) as error:
        apply_overrides(defaults_for("medium", algo), over)
    assert error.value.source == flag


def test_the_parameters_reach_the_scorers():
    p = apply_overrides(defaults_for("hard", "nss-lc"), {"surprise_model": "quadratic", "history": 3,
                                                         "lc_space": "prediction"})
    sc = build_scorer(p)
    assert (sc.surprise.model, sc.surprise.h, sc.lc.space) == ("quadratic", 3, "prediction")
    sc = build_scorer(apply_overrides(defaults_for("hard", "ss"), {"surprise_deviation": "heatmap"}))
    assert (sc.deviation, sc.cell, sc.bounds) == ("heatmap", HEATMAP_CELL, ((0.0, 200.0), (0.0, 200.0)))
    default = build_scorer(defaults_for("medium", "ss-lc"))
    assert (default.surprise.model, default.surprise.deviation, default.lc.space) == ("linear", "distance",
                                                                                       "behaviour")


def test_the_soft_domain_takes_the_prediction_model():
    from ss_taichi.softbody.search import SoftRun, SoftSearchParams, validate_soft

    p = apply_overrides(SoftSearchParams(algorithm="ns-ss"), {"surprise_model": "ensemble"}, validate_soft)
    run = SoftRun(p, np.random.SeedSequence(1))
    assert run.surprise.model == "ensemble"
    run = SoftRun(dataclasses.replace(p, algorithm="nss"), np.random.SeedSequence(1))
    assert run.scorer.surprise.model == "ensemble"
    for algo, over in (("ss", {"surprise_model": "quadratic"}), ("os", {"surprise_model": "ensemble"})):
        with pytest.raises(InputError, match="surprise-model"):
            apply_overrides(SoftSearchParams(algorithm=algo), over, validate_soft)


def test_pickles_from_before_the_variants_read_the_thesis_defaults():
    sc = SurpriseScorer(k=3, n=1, h=2)
    st = sc.new_state(4)
    old_sc, old_st = dict(sc.__dict__), dict(st.__dict__)
    for name in ("model", "deviation", "cell"):
        old_sc.pop(name)
    for name in ("model", "deviation", "cell", "metric", "weights", "errors"):
        old_st.pop(name)
    sc2, st2 = SurpriseScorer.__new__(SurpriseScorer), SurpriseModel.__new__(SurpriseModel)
    sc2.__setstate__(old_sc)
    st2.__setstate__(old_st)
    assert (sc2.model, sc2.deviation, sc2.cell, sc2.plain) == ("linear", "distance", HEATMAP_CELL, True)
    assert (st2.model, st2.deviation, st2.metric, st2.weights, st2.errors) == ("linear", "distance", "euclidean",
                                                                               None, None)
    lc = LocalCompetition(5, False)
    old = LocalCompetition.__new__(LocalCompetition)
    old.__dict__.update({k: v for k, v in lc.__dict__.items() if k != "space"})
    assert old.space == "behaviour"


def test_birth_scores_of_an_ensemble_are_kept_for_life():
    sc = SurpriseScorer(k=2, n=1, h=2, model="ensemble", rescore_against="birth", predict_from="newest")
    st = sc.new_state(3)
    rng = np.random.default_rng(0)
    sc.begin([st], [MOVES[0]], [rng])
    sc.update_model([st], [MOVES[1]], [rng], initial=False)
    born = sc.score([st], [batch([[7.0, 0.0], [50.0, 0.0]])], [rng], rescore=False)[0]
    sc.update_model([st], [MOVES[2]], [rng], initial=False)
    again = sc.score([st], [batch([[7.0, 0.0], [50.0, 0.0]])], [rng], rescore=True)[0]
    assert again.tolist() == born.tolist()
    assert born[0] == pytest.approx(0.5 * 6 + 0.5 * 5)  # equal weights: 7 is 6 from 1 (persistence), 5 from 2


# ------------------------------------------------------------------------------------ short seeded runs
VARIANTS = {
    "quadratic": ("ss", {"surprise_model": "quadratic", "history": 3}),
    "ensemble": ("ss", {"surprise_model": "ensemble"}),
    "heatmap": ("ss", {"surprise_deviation": "heatmap"}),
    "ensemble-heatmap": ("nss", {"surprise_model": "ensemble", "surprise_deviation": "heatmap"}),
    "lc-prediction": ("ss-lc", {"lc_space": "prediction"}),
    "lc-prediction-ensemble": ("ns-ss-lc", {"lc_space": "prediction", "surprise_model": "ensemble"}),
}
#: The default each variant is compared with: the same algorithm with the quadratic's h where it needs one.
SMALL = {"population_size": 30, "generations": 6, "k_ss": 6, "n_ss": 2, "n_ns": 5, "stop_at_solution": False}


def _digest(driver) -> list[str]:
    out = []
    for r in driver.runs:
        res = r.result()
        m = hashlib.sha256(np.ascontiguousarray(res.positions).tobytes())
        m.update(repr([float(r.fitness[s]) for s in r.order]).encode())
        out.append(m.hexdigest()[:16])
    return out


def _drive(algo: str, over: dict, run_indices=(0, 1), engine: str = "compiled", rounds: int | None = None):
    p = dataclasses.replace(apply_overrides(defaults_for("medium", algo), {**SMALL, **over}), record_positions=True)
    d = LockstepRuns(p, WeightHashEvaluator(goal=(299.0, 1.0), radius=0.5), root_seed=11,
                     run_indices=list(run_indices), engine=engine)
    d.run(max_rounds=rounds)
    return d


@pytest.mark.parametrize("name", VARIANTS)
def test_each_variant_runs_deterministically_and_differs_from_the_default(name):
    algo, over = VARIANTS[name]
    a, b = _drive(algo, over), _drive(algo, over)
    assert all(r.evaluations == 180 for r in a.runs)
    assert _digest(a) == _digest(b)
    default = _drive(algo, {k: v for k, v in over.items() if k == "history"})
    assert all(x != y for x, y in zip(_digest(a), _digest(default)))
    # a run's result does not depend on which runs share its batches (the batched scoring paths)
    assert _digest(_drive(algo, over, run_indices=(1,))) == _digest(a)[1:]


@pytest.mark.parametrize("name", ["ensemble-heatmap", "lc-prediction-ensemble"])
def test_variants_decide_the_same_with_either_engine_and_resume_from_a_checkpoint(name):
    algo, over = VARIANTS[name]
    compiled = _drive(algo, over)
    assert _digest(_drive(algo, over, engine="reference")) == _digest(compiled)
    part = _drive(algo, over, rounds=70)
    resumed = LockstepRuns.from_state_dict(pickle.loads(pickle.dumps(part.state_dict())),
                                           WeightHashEvaluator(goal=(299.0, 1.0), radius=0.5))
    resumed.run()
    assert _digest(resumed) == _digest(compiled)


# ------------------------------------------------------------------------------------------- the command line
def test_the_parsers_choices_are_the_variants_of_evo():
    from ss_taichi.cli.common import LC_SPACE_CHOICES, SURPRISE_DEVIATION_CHOICES, SURPRISE_MODEL_CHOICES
    from ss_taichi.evo.local_competition import LC_SPACES
    from ss_taichi.evo.surprise import SURPRISE_DEVIATIONS, SURPRISE_MODELS

    assert (SURPRISE_MODEL_CHOICES, SURPRISE_DEVIATION_CHOICES, LC_SPACE_CHOICES) == (
        SURPRISE_MODELS, SURPRISE_DEVIATIONS, LC_SPACES)


CLI_TINY = ["maze", "--maze", "medium", "--runs", "1", "--population", "30", "--generations", "4", "--k-ss", "6",
            "--steps", "100", "--no-progress", "--seed", "4"]


def _cli_positions(tmp_path, name, *extra):
    import json

    from ss_taichi.run import main

    out = tmp_path / name
    assert main([*CLI_TINY, "--out", str(out), *extra]) == 0
    config = json.loads((out / "config.json").read_text())
    with np.load(out / "positions.npz") as positions:
        return config, positions["run_000"]


def test_run_maze_takes_the_variant_flags(taichi_cpu, tmp_path):
    flags = ["--algo", "ss-lc", "--surprise-model", "ensemble", "--lc-space", "prediction"]
    config, a = _cli_positions(tmp_path, "a", *flags)
    assert (config["params"]["surprise_model"], config["params"]["lc_space"]) == ("ensemble", "prediction")
    assert config["flags"]["surprise_model"] == "ensemble" and config["flags"]["lc_space"] == "prediction"
    _, b = _cli_positions(tmp_path, "b", *flags)
    _, default = _cli_positions(tmp_path, "c", "--algo", "ss-lc")
    np.testing.assert_array_equal(a, b)
    assert a.shape == default.shape == (120, 2) and not np.array_equal(a, default)
    config, heat = _cli_positions(tmp_path, "d", "--algo", "ss", "--surprise-deviation", "heatmap",
                                  "--set", "heatmap_cell=10")
    assert (config["params"]["surprise_deviation"], config["params"]["heatmap_cell"]) == ("heatmap", 10)
    assert heat.shape == (120, 2)


@pytest.mark.parametrize(("argv", "named"), [
    (["--algo", "ss", "--surprise-model", "quadratic"], "--surprise-model"),
    (["--algo", "ns-lc", "--lc-space", "prediction"], "--lc-space"),
    (["--algo", "ss-r", "--surprise-deviation", "heatmap"], "--surprise-deviation"),
    (["--algo", "ss", "--surprise-deviation", "heatmap", "--set", "heatmap_cell=-1"], "--set heatmap_cell"),
])
def test_run_maze_refuses_a_variant_where_it_cannot_apply_in_one_line(tmp_path, capsys, argv, named):
    from ss_taichi.run import main

    assert main([*CLI_TINY, "--out", str(tmp_path / "x"), *argv]) == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and named in lines[0], lines


def test_run_soft_applies_the_prediction_model_to_the_listed_algorithms_that_predict():
    import argparse

    from ss_taichi.cli.evolve_soft import _params

    args = argparse.Namespace(resolution=3, population_size=None, generations=None, n_ns=None, k_ss=None, n_ss=None,
                              history=None, lam=None, archive_threshold=None, surprise_model="ensemble", overrides=[])
    assert [_params(args, a).surprise_model for a in ("os", "ns", "ss", "nss", "ns-ss")] == [
        "linear", "linear", "ensemble", "ensemble", "ensemble"]
    args.surprise_model = "quadratic"
    with pytest.raises(InputError, match="--surprise-model: quadratic needs --history >= 3"):
        _params(args, "ss")
    args.history = 3
    assert _params(args, "ns-ss").surprise_model == "quadratic"


def _soft_evaluate(robots):
    """A stand-in for the soft-robot simulator: 9-sample trajectories that depend on the materials."""
    fit, beh = np.zeros(len(robots)), np.zeros((len(robots), 18))
    t = np.linspace(0, 1, 9)
    for i, r in enumerate(robots):
        counts = np.bincount(r.ravel(), minlength=5)[1:] / r.size
        speed = 3 * counts[2] + 2 * counts[3] - counts[0] + 0.5 * counts[1]
        fit[i] = abs(speed) * 10
        beh[i, 0::2] = speed * 10 * t
        beh[i, 1::2] = (counts[1] - counts[3]) * 10 * np.sin(3 * t)
    return fit, beh


def test_soft_runs_with_the_ensemble_and_quadratic_models_are_seeded_and_differ_from_linear():
    from ss_taichi.softbody.search import SoftSearch, SoftSearchParams

    def fingerprints(model: str, history: int) -> list:
        ps = [SoftSearchParams(algorithm=a, resolution=3, population_size=12, generations=6, k_ss=4, n_ss=2,
                               history=history, surprise_model=model) for a in ("ss", "ns-ss")]
        search = SoftSearch(ps, root_seed=7)
        while not search.done:
            search.step(_soft_evaluate)
        return [[g.weight.tolist() for g in r.ask()] for r in search.runs]

    for model, h in (("ensemble", 2), ("quadratic", 3)):
        got = fingerprints(model, h)
        assert got == fingerprints(model, h)
        assert all(a != b for a, b in zip(got, fingerprints("linear", h)))


def test_experiment_files_set_the_variants_per_algorithm_and_as_variants():
    from ss_taichi.experiment.config import parse_experiment

    text = """
name = "variants"
domain = "maze"
seed = 1
runs = 2
algorithms = ["ss", "ss-lc", "ns"]
[maze]
mazes = ["medium"]
[algorithm_params.ss]
surprise_deviation = "heatmap"
heatmap_cell = 10.0
[algorithm_params.ss-lc]
lc_space = "prediction"
[[variant]]
name = "linear"
[[variant]]
name = "ensemble"
params = { surprise_model = "ensemble" }
"""
    with pytest.raises(InputError, match="surprise_model"):  # ns has no prediction model
        parse_experiment(text)
    cells = parse_experiment(text.replace('"ss-lc", "ns"', '"ss-lc"')).cells
    got = {(c.algorithm, c.variant): (c.params.surprise_model, c.params.surprise_deviation, c.params.heatmap_cell,
                                      c.params.lc_space) for c in cells}
    assert got == {("ss", "linear"): ("linear", "heatmap", 10.0, "behaviour"),
                   ("ss", "ensemble"): ("ensemble", "heatmap", 10.0, "behaviour"),
                   ("ss-lc", "linear"): ("linear", "distance", HEATMAP_CELL, "prediction"),
                   ("ss-lc", "ensemble"): ("ensemble", "distance", HEATMAP_CELL, "prediction")}
    # a store written before the fields existed matches the cell that keeps the thesis defaults, and only that one
    import json

    plain = text[: text.index("[algorithm_params.ss]")] + text[text.index("[[variant]]"):]
    plain = plain.replace('"ss-lc", "ns"', '"ss-lc"')
    matches = {}
    for cell in parse_experiment(plain).cells:
        stored = json.loads(cell.params_json())
        for name in ("surprise_model", "surprise_deviation", "heatmap_cell", "lc_space"):
            del stored["params"][name]
        matches[cell.algorithm, cell.variant] = cell.matches_stored(json.dumps(stored, sort_keys=True))
    assert matches == {("ss", "linear"): True, ("ss", "ensemble"): False, ("ss-lc", "linear"): True,
                       ("ss-lc", "ensemble"): False}
