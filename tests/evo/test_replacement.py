"""Multi-objective / quality-diversity search: Pareto ranks and crowding (pymoo) against brute force, local
competition on hand-built neighbourhoods, the steady-state NSGA-II replacement, its two breedings (rtNEAT's species
roulette on the crowded-comparison fitness, binary tournaments), and seeded QD runs."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from ss_taichi.evo.algorithms import MULTI_OBJECTIVE, build_policy, build_scorer
from ss_taichi.evo.local_competition import LocalCompetition, local_competition
from ss_taichi.evo.lockstep import LockstepRuns, WeightHashEvaluator
from ss_taichi.evo.nsga2 import (
    binary_tournament,
    crowded_fitness,
    crowding_by_front,
    crowding_distances,
    pareto_ranks,
    rank_and_crowding,
)
from ss_taichi.evo.params import apply_overrides
from ss_taichi.evo.replacement import ParetoReplacement, SpeciesReplacement
from ss_taichi.evo.scorers import MultiObjectiveScorer, NoveltyScorer, ScoreBatch
from ss_taichi.evo.steady_state import SteadyStateRun
from ss_taichi.maze.params import defaults_for

# ----------------------------------------------------------------------------- brute-force references


def lc_of_distances(queries, query_distance, refs, ref_distance, n, **kwargs):
    """:func:`local_competition` of maze robots given by their final goal distances (quality = minus distance)."""
    return local_competition(queries, -np.asarray(query_distance, float), refs, -np.asarray(ref_distance, float), n,
                             **kwargs)


def dominates(a: np.ndarray, b: np.ndarray) -> bool:
    """``a`` Pareto-dominates ``b`` (maximisation)."""
    return bool(np.all(a >= b) and np.any(a > b))


def brute_ranks(F: np.ndarray) -> np.ndarray:
    """Peel fronts: rank r = the rows dominated by no row left after removing fronts < r."""
    n = len(F)
    rank = np.full(n, -1)
    left = set(range(n))
    r = 0
    while left:
        front = [i for i in left if not any(dominates(F[j], F[i]) for j in left if j != i)]
        for i in front:
            rank[i] = r
        left -= set(front)
        r += 1
    return rank


def brute_crowding(F: np.ndarray) -> np.ndarray:
    """Deb et al.'s crowding distance with pymoo's conventions (maximised objectives): per objective, sort
    stably; the first and last get inf; others the normalised gap between neighbours; a zero-range objective
    contributes 0; the sum is divided by m; fronts of <= 2 points are all inf."""
    n, m = F.shape
    if n <= 2:
        return np.full(n, np.inf)
    cd = np.zeros(n)
    G = -F  # pymoo sorts the minimised values
    for k in range(m):
        order = sorted(range(n), key=lambda i: (G[i, k], i))
        span = G[order[-1], k] - G[order[0], k]
        for pos, i in enumerate(order):
            if span == 0:
                continue
            if pos == 0 or pos == n - 1:
                cd[i] = np.inf
                continue
            cd[i] += (G[order[pos + 1], k] - G[order[pos - 1], k]) / span
    return cd / m


def random_front_cases():
    rng = np.random.default_rng(2026)
    for trial in range(40):
        n = int(rng.integers(1, 40))
        m = int(rng.choice([2, 3]))
        hi = int(rng.choice([2, 4, 10]))  # small integer ranges give many ties and duplicate rows
        F = rng.integers(0, hi, (n, m)).astype(float)
        if trial % 3 == 0:
            F[:, 0] += rng.random(n)  # one continuous objective (novelty) next to an integer one (LC)
        if trial % 5 == 0 and n > 1:
            F[-1] = F[0]  # exact duplicate rows
        yield F


@pytest.mark.parametrize("F", list(random_front_cases()))
def test_ranks_and_crowding_match_brute_force(F):
    rank = pareto_ranks(F)
    np.testing.assert_array_equal(rank, brute_ranks(F))
    from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

    fronts, pymoo_rank = NonDominatedSorting().do(-F, return_rank=True)
    np.testing.assert_array_equal(rank, pymoo_rank)  # the direct moocore call = pymoo's sorting
    assert [set(f.tolist()) for f in fronts] == [set(np.flatnonzero(rank == r).tolist()) for r in range(len(fronts))]
    for r in np.unique(rank):
        idx = np.flatnonzero(rank == r)
        np.testing.assert_allclose(crowding_distances(F[idx]), brute_crowding(F[idx]))
    r2, c2 = rank_and_crowding(F)
    np.testing.assert_array_equal(r2, rank)
    assert c2.shape == (len(F),)


def test_crowding_oracle_and_small_fronts():
    # pymoo's own oracle, written as maximised objectives
    np.testing.assert_allclose(crowding_distances(-np.array([[0, 0], [0.5, 50], [1, 100.0]])), [np.inf, 1, np.inf])
    assert np.all(np.isinf(crowding_distances(np.array([[1.0, 2.0]]))))
    assert np.all(np.isinf(crowding_distances(np.array([[1.0, 2.0], [1.0, 2.0]]))))
    assert pareto_ranks(np.zeros((0, 2))).shape == (0,)


def test_ranks_maximise():
    F = np.array([[1.0, 1.0], [2.0, 2.0], [0.0, 3.0], [0.0, 0.0]])
    assert pareto_ranks(F).tolist() == [1, 0, 0, 2]


def test_binary_tournament():
    rng = np.random.default_rng(0)
    rank = np.array([0, 1, 0, 0])
    crowd = {0: 1.0, 2: 5.0, 3: 5.0}
    assert binary_tournament(0, 1, rank, crowd.get, rng) == 0
    assert binary_tournament(1, 0, rank, crowd.get, rng) == 0
    assert binary_tournament(0, 2, rank, crowd.get, rng) == 2
    wins = {binary_tournament(2, 3, rank, crowd.get, rng) for _ in range(50)}
    assert wins == {2, 3}  # equal rank and crowding: coin flip
    assert {binary_tournament(0, 2, rank, None, rng) for _ in range(50)} == {0, 2}


# ----------------------------------------------------------------------------------- local competition


def test_local_competition_hand_built():
    # a line of robots at x = 0, 1, 2, 10, 11; distance to the goal given explicitly
    pop = np.array([[0.0, 0], [1, 0], [2, 0], [10, 0], [11, 0]])
    dist = np.array([50.0, 40.0, 60.0, 5.0, 5.0])
    # n = 3, neighbours of robot 0: itself, 1, 2 -> outperformed by 1 (40 < 50): lc = 2
    # robot 1: itself, 0, 2 -> best of its niche: 3; robot 2: itself, 1, 0 -> worst: 1
    # robot 3: itself, 4 (tie counts as outperformed), 2 -> 3; robot 4: itself, 3, 2 -> 3
    lc = lc_of_distances(pop, dist, pop, dist, 3)
    assert lc.tolist() == [2.0, 3.0, 1.0, 3.0, 3.0]
    # ties in behaviour distance at the neighbourhood border: the earlier reference is taken (stable)
    refs = np.array([[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0]])
    assert lc_of_distances(refs[:1], [50.0], refs, [50.0, 10.0, 90.0], 2).tolist() == [1.0]
    assert lc_of_distances(refs[:1], [50.0], refs[[0, 2, 1]], [50.0, 90.0, 10.0], 2).tolist() == [2.0]
    # far better robots outside the neighbourhood do not count: robot 2 vs n = 2 -> itself, robot 1 (40 < 60)
    assert lc_of_distances(pop[2:3], dist[2:3], pop, dist, 2).tolist() == [1.0]
    # fewer references than n: all of them, relative to n
    assert lc_of_distances(pop[:1], dist[:1], pop[:2], dist[:2], 5).tolist() == [4.0]
    assert lc_of_distances(pop[:1], dist[:1], pop[:0], dist[:0], 5).tolist() == [5.0]


def test_local_competition_counting_worse_neighbours():
    # the line of robots above; "worse" counts the neighbours farther from the goal (ties and itself count for
    # nobody): robot 0 (itself, 1, 2) beats 2 -> 1; robot 1 beats 0 and 2 -> 2; robot 2 beats nobody -> 0;
    # robots 3 and 4 (itself, the other at the same distance, 2) beat robot 2 only -> 1
    pop = np.array([[0.0, 0], [1, 0], [2, 0], [10, 0], [11, 0]])
    dist = np.array([50.0, 40.0, 60.0, 5.0, 5.0])
    worse = lc_of_distances(pop, dist, pop, dist, 3, count="worse")
    assert worse.tolist() == [1.0, 2.0, 0.0, 1.0, 1.0]
    # = Algorithm 1's score minus the ties among the neighbours (itself included)
    assert (lc_of_distances(pop, dist, pop, dist, 3) - worse).tolist() == [1.0, 1.0, 1.0, 2.0, 2.0]
    # clones: five copies of one behaviour score the maximum in Algorithm 1 and nothing when counting worse
    clones = np.vstack([np.zeros((5, 2)), [[3.0, 0.0]]])
    cd = np.array([7.0] * 5 + [9.0])
    assert lc_of_distances(clones[:5], cd[:5], clones, cd, 4).tolist() == [4.0] * 5
    assert lc_of_distances(clones[:5], cd[:5], clones, cd, 4, count="worse").tolist() == [0.0] * 5
    assert lc_of_distances(clones[:5], cd[:5], clones, cd, 6, count="worse").tolist() == [1.0] * 5
    # no references: nobody beaten
    assert lc_of_distances(pop[:1], dist[:1], pop[:0], dist[:0], 5, count="worse").tolist() == [0.0]
    with pytest.raises(ValueError, match="count"):
        lc_of_distances(pop, dist, pop, dist, 3, count="better")


def test_local_competition_scorer_uses_archive_unless_population_only():
    nov = NoveltyScorer(k=2)
    pop = np.array([[0.0, 0.0], [50.0, 0.0], [np.inf, np.inf]])  # third slot free
    dist = np.array([30.0, 30.0, 0.0])  # the free slot's stale distance must be ignored
    with_archive = MultiObjectiveScorer(("novelty", "local_competition"), novelty=nov, lc=LocalCompetition(3, True))
    st = with_archive.new_state(3)
    # archive: two points next to robot 0, one better (10) and one worse (90)
    st.novelty.archive.admission_pass(np.array([[1.0, 0.0], [0.0, 100.0]]), np.array([10.0, 90.0]))
    assert st.novelty.archive.values.tolist() == [10.0, 90.0]
    b = ScoreBatch(np.array([0]), pop[:1], -dist[:1], pop, -dist)  # qualities: minus the goal distances
    out = with_archive.score([st], [b], [np.random.default_rng(0)], rescore=False)[0]
    assert out.shape == (1, 2)
    # neighbours of robot 0 (n = 3): itself, archive (1, 0) [better], robot 1 at 50 (tie) -> lc = 2
    assert out[0, 1] == 2.0
    pop_only = MultiObjectiveScorer(("novelty", "local_competition"), novelty=nov, lc=LocalCompetition(3, False))
    st2 = pop_only.new_state(3)
    st2.novelty.archive.admission_pass(np.array([[1.0, 0.0]]), np.array([10.0]))
    out2 = pop_only.score([st2], [b], [np.random.default_rng(0)], rescore=False)[0]
    assert out2[0, 1] == 3.0  # itself and robot 1 (tie); the archive is ignored


def test_archive_values_follow_admission():
    sc = NoveltyScorer(k=2)
    st = sc.new_state(4)
    sc.update_model([st], [np.array([[0.0, 0.0], [100.0, 0.0], [100.5, 0.0]])], [None], initial=True,
                    qualities=[np.array([7.0, 8.0, 9.0])])
    assert st.archive.points.tolist() == [[0.0, 0.0], [100.0, 0.0]]
    assert st.archive.values.tolist() == [7.0, 8.0]


# ------------------------------------------------------------------------- algorithms and replacement


def test_algorithm_table_and_defaults():
    for algo, objectives in MULTI_OBJECTIVE.items():
        p = defaults_for("medium", algo)
        sc = build_scorer(p)
        assert isinstance(sc, MultiObjectiveScorer) and sc.objectives == objectives
        assert sc.n_objectives == len(objectives)
        assert isinstance(build_policy(p), ParetoReplacement)
        # Tables A.4 / 6.2
        assert (p.n_ns, p.k_ss, p.n_ss, p.history, p.lam) == (15, 200, 2, 2, 0.7)
        assert p.n_lc == (10 if algo == "ss-lc" else 5)
        assert (p.generations, p.episode_steps) == (300, 400)
    assert defaults_for("generated", "ns-lc").generations == 600
    assert isinstance(build_policy(defaults_for("medium", "ns")), SpeciesReplacement)
    assert build_scorer(defaults_for("medium", "ss-lc")).novelty is None  # SS-LC keeps no archive
    ssa = build_scorer(defaults_for("medium", "ssa-lc"))
    assert ssa.novelty is not None and ssa.lc.use_archive  # SSA-LC keeps the archive without a novelty objective
    with pytest.raises(Exception, match="moea"):
        apply_overrides(defaults_for("medium", "ns"), {"moea": "nsga3"})


def _run(algo="ns-lc", pop=20, seed=3, **kw):
    p = apply_overrides(defaults_for("medium", algo), {"population_size": pop, "k_ss": 5, **kw})
    run = SteadyStateRun(p, build_scorer(p), 0, np.random.SeedSequence(seed))
    run.initial_genomes()
    return run


@pytest.mark.parametrize("trial", range(20))
def test_insertion_never_removes_non_dominated_while_dominated_remain(trial):
    rng = np.random.default_rng(trial)
    run = _run(pop=12 + trial % 5, seed=trial)
    order = list(run.order)
    m = run.objectives.shape[1]
    F = rng.integers(0, 3 + trial % 4, (len(order), m)).astype(float)
    run.set_scores(order, F)
    # one offspring joins, then the policy removes one individual
    kid = run.propose(1)[0]
    slot = run.place(kid)
    run.set_scores([slot], rng.integers(0, 4, (1, m)).astype(float))
    before = list(run.order)
    Fb = run.objectives[before]
    ranks = pareto_ranks(Fb)
    victim = run.policy.worst(run, newborn=slot)
    vrank = ranks[before.index(victim)]
    assert vrank == ranks.max()
    if ranks.max() > 0:
        assert vrank > 0  # a dominated individual remained, so a non-dominated one must not go
    run.insert(slot)
    assert victim not in run.order and len(run.order) == len(before) - 1
    # ranks of the survivors are unchanged by the removal (cached ranks stay valid)
    after = list(run.order)
    np.testing.assert_array_equal(pareto_ranks(run.objectives[after]),
                                  ranks[[before.index(s) for s in after]])
    np.testing.assert_array_equal(run.policy_state.rank[after], ranks[[before.index(s) for s in after]])


def test_worst_is_smallest_crowding_and_offspring_rejected_when_worst():
    run = _run(pop=6)
    order = list(run.order)
    # front 0: three points; front 1: (1, 1) [extreme -> inf], (2, 0.5), (0.5, 2) ... build explicitly
    F = np.array([[5.0, 0.0], [0.0, 5.0], [3.0, 3.0], [1.0, 1.0], [2.0, 0.5], [0.5, 2.0]])
    run.set_scores(order, F)
    kid = run.place(run.propose(1)[0])
    run.set_scores([kid], np.array([[0.0, 0.0]]))  # dominated by everything: the worst
    assert run.policy.worst(run, newborn=kid) == kid
    run.insert(kid)
    assert kid not in run.order and run.order == order


def test_nsga3_survival_runs_and_removes_last_front():
    run = _run("ns-ss-lc", pop=15, moea="nsga3")
    rng = np.random.default_rng(1)
    run.set_scores(list(run.order), rng.random((len(run.order), 3)))
    kid = run.place(run.propose(1)[0])
    run.set_scores([kid], np.array([[-1.0, -1.0, -1.0]]))
    assert run.policy.worst(run, newborn=kid) == kid


def _digest(driver):
    return [(r.evaluations, r.solved_at, float(r.objectives[r.order].sum()), r.rng.bit_generator.state["state"])
            for r in driver.runs]


@pytest.mark.parametrize("algo,extra", [("ns-lc", {}), ("ss-lc", {}), ("nss-lc", {}), ("ns-ss-lc", {}),
                                        ("ns-ss", {}), ("ssa-lc", {}), ("ns-ss-lc", {"moea": "nsga3"})])
def test_qd_runs_are_deterministic_and_seed_sensitive(algo, extra):
    p = apply_overrides(defaults_for("medium", algo),
                        {"population_size": 20, "generations": 5, "k_ss": 5, "n_ns": 5, **extra})
    ev = dict(goal=(299.0, 1.0), radius=0.5)
    a = LockstepRuns(p, WeightHashEvaluator(**ev), root_seed=11, n_runs=2)
    a.run()
    b = LockstepRuns(p, WeightHashEvaluator(**ev), root_seed=11, n_runs=2)
    b.run()
    c = LockstepRuns(p, WeightHashEvaluator(**ev), root_seed=12, n_runs=2)
    c.run()
    assert _digest(a) == _digest(b)
    assert _digest(a) != _digest(c)
    for r in a.runs:
        assert len(r.order) == 20 and r.evaluations == 100
        assert np.all(np.isfinite(r.objectives[r.order]))


def test_qd_resume_equals_uninterrupted():
    p = apply_overrides(defaults_for("medium", "nss-lc"), {"population_size": 20, "generations": 4, "k_ss": 5})
    ev = dict(goal=(299.0, 1.0), radius=0.5)
    full = LockstepRuns(p, WeightHashEvaluator(**ev), root_seed=5, n_runs=2)
    full.run()
    part = LockstepRuns(p, WeightHashEvaluator(**ev), root_seed=5, n_runs=2)
    part.run(max_rounds=23)
    resumed = LockstepRuns.from_state_dict(part.state_dict(), WeightHashEvaluator(**ev))
    resumed.run()
    assert _digest(full) == _digest(resumed)


def test_lc_counts_are_integers_in_range_during_a_run():
    p = apply_overrides(defaults_for("medium", "ns-lc"), {"population_size": 20, "generations": 3, "n_lc": 4})
    d = LockstepRuns(p, WeightHashEvaluator(goal=(299.0, 1.0), radius=0.5), root_seed=1, n_runs=1)
    d.run()
    lc = d.runs[0].objectives[d.runs[0].order, 1]
    assert set(np.unique(lc)) <= {1.0, 2.0, 3.0, 4.0}  # itself always counts (Algorithm 1)
    assert d.runs[0].scorer.stats(d.runs[0].scorer_state)["archive_size"] > 0


def test_lc_count_parameter_reaches_the_scorer_and_is_validated():
    from ss_taichi.errors import InputError

    assert build_scorer(defaults_for("medium", "ss-lc")).lc.count == "not_better"  # Algorithm 1 by default
    p = apply_overrides(defaults_for("medium", "ss-lc"), {"lc_count": "worse"})
    assert build_scorer(p).lc.count == "worse"
    with pytest.raises(InputError, match="lc-count"):
        apply_overrides(defaults_for("medium", "ns-lc"), {"lc_count": "ties"})
    # in a run, counting worse neighbours gives scores in [0, n_LC - 1] (the individual never beats itself)
    p = apply_overrides(defaults_for("medium", "ns-lc"),
                        {"population_size": 20, "generations": 3, "n_lc": 4, "lc_count": "worse"})
    d = LockstepRuns(p, WeightHashEvaluator(goal=(299.0, 1.0), radius=0.5), root_seed=1, n_runs=1)
    d.run()
    lc = d.runs[0].objectives[d.runs[0].order, 1]
    assert set(np.unique(lc)) <= {0.0, 1.0, 2.0, 3.0} and 0.0 in lc and lc.max() > 0


def test_all_pairs_of_small_fronts_exhaustive():
    # every 2-objective population of 3 points on a {0, 1}^2 grid (duplicates included)
    pts = [np.array(p, float) for p in itertools.product([0, 1], repeat=2)]
    for combo in itertools.product(range(4), repeat=3):
        F = np.array([pts[i] for i in combo])
        np.testing.assert_array_equal(pareto_ranks(F), brute_ranks(F))


@pytest.mark.parametrize("count", ["not_better", "worse"])
def test_local_competition_matches_sorted_reference(count):
    rng = np.random.default_rng(4)
    for _ in range(20):
        m = int(rng.integers(1, 60))
        refs = rng.integers(0, 6, (m, 2)).astype(float)  # many equal distances
        rd = rng.integers(0, 5, m).astype(float)
        q = rng.integers(0, 6, (7, 2)).astype(float)
        qd = rng.integers(0, 5, 7).astype(float)
        n = int(rng.integers(1, 12))
        d = np.sqrt(((q[:, None] - refs[None]) ** 2).sum(axis=2))
        near = np.argsort(d, axis=1, kind="stable")[:, :n]
        if count == "not_better":
            expect = n - (rd[near] < qd[:, None]).sum(axis=1)
        else:
            expect = (rd[near] > qd[:, None]).sum(axis=1)
        np.testing.assert_array_equal(lc_of_distances(q, qd, refs, rd, n, count=count), expect)


def test_parallel_driver_equals_serial_for_qd():
    from ss_taichi.evo.parallel import ParallelLockstepRuns

    p = apply_overrides(defaults_for("medium", "nss-lc"), {"population_size": 20, "generations": 3, "k_ss": 5})
    ev = WeightHashEvaluator(goal=(299.0, 1.0), radius=0.5)

    def key(res):
        return [(r.run_index, r.evaluations, r.champion.weight.tolist(), r.positions.tobytes()) for r in res]

    serial = key(LockstepRuns(p, ev, root_seed=4, n_runs=3).run())
    with ParallelLockstepRuns(p, ev, root_seed=4, n_runs=3, workers=2) as par:
        assert key(par.run()) == serial


# ------------------------------------------------------------- species breeding (moea_breeding, decision 30)


def test_crowded_fitness_hand_computed():
    # Maximised objectives, rows shuffled so that the fronts interleave:
    #   front 0: A (4, 0), B (3, 2), C (1, 3), D (0, 4); front 1: E (2, 1), M (1.5, 1.5), G (1, 2); front 2: H (0, 0)
    # (B dominates E, M and G; every member of front 1 dominates H).
    # Crowding, front 0 (range 4 in both objectives): A and D are extremes (inf); B: (4 - 1)/4 + (3 - 0)/4 = 1.5,
    # halved (m = 2) 0.75; C: (3 - 0)/4 + (4 - 2)/4 = 1.25 -> 0.625. Front 1 (range 1): E, G extremes (inf);
    # M: (2 - 1)/1 + (2 - 1)/1 = 2 -> 1.0. Front 2: a single point, inf.
    # Fitness with R = 3 fronts: (R - rank) + #(smaller crowding in the front) / front size:
    #   A, D: 3 + 2/4; B: 3 + 1/4; C: 3 + 0; E, G: 2 + 1/3 (M is below them); M: 2 + 0; H: 1 + 0.
    rows = {"E": (2, 1), "A": (4, 0), "H": (0, 0), "C": (1, 3), "M": (1.5, 1.5), "B": (3, 2), "G": (1, 2),
            "D": (0, 4)}
    F = np.array(list(rows.values()), float)
    rank = pareto_ranks(F)
    assert rank.tolist() == [1, 0, 2, 0, 1, 0, 1, 0]
    crowding = crowding_by_front(F, rank)
    np.testing.assert_array_equal(crowding, [np.inf, np.inf, np.inf, 0.625, 1.0, 0.75, np.inf, np.inf])
    expect = {"E": 2 + 1 / 3, "A": 3.5, "H": 1.0, "C": 3.0, "M": 2.0, "B": 3.25, "G": 2 + 1 / 3, "D": 3.5}
    np.testing.assert_array_equal(crowded_fitness(rank, crowding), list(expect.values()))
    # NSGA-III selection has no crowding: the front alone
    np.testing.assert_array_equal(crowded_fitness(rank), [2.0, 3.0, 1.0, 3.0, 2.0, 3.0, 2.0, 3.0])
    assert crowded_fitness(np.zeros(0, np.int64), np.zeros(0)).shape == (0,)


def _crowded_comparison(a, b, rank, crowding):
    """NSGA-II's crowded comparison: +1 if ``a`` wins, -1 if ``b`` wins, 0 if neither (a coin flip)."""
    if rank[a] != rank[b]:
        return 1 if rank[a] < rank[b] else -1
    return int(np.sign(crowding[a] - crowding[b])) if crowding[a] != crowding[b] else 0


@pytest.mark.parametrize("F", list(random_front_cases()))
def test_crowded_fitness_orders_as_the_crowded_comparison(F):
    rank = pareto_ranks(F)
    crowding = crowding_by_front(F, rank)
    expect = np.zeros(len(F))
    for r in np.unique(rank):  # bit for bit pymoo's crowding, front by front
        idx = np.flatnonzero(rank == r)
        expect[idx] = crowding_distances(F[idx])
    assert crowding.tobytes() == expect.tobytes()
    fitness = crowded_fitness(rank, crowding)
    assert np.all(fitness >= 1.0) and np.all(fitness < rank.max() + 2)
    for a, b in itertools.product(range(len(F)), repeat=2):
        assert int(np.sign(fitness[a] - fitness[b])) == _crowded_comparison(a, b, rank, crowding)
    front_only = crowded_fitness(rank)
    for a, b in itertools.product(range(len(F)), repeat=2):
        assert (front_only[a] > front_only[b]) == (rank[a] < rank[b])


def test_crowding_by_front_equals_pymoo_with_ties_extremes_and_flat_objectives():
    rng = np.random.default_rng(19)
    for trial in range(300):
        n, m = int(rng.integers(1, 80)), int(rng.integers(1, 5))
        F = rng.integers(0, int(rng.choice([2, 3, 50])), (n, m)).astype(float)
        if trial % 2:
            F += rng.random((n, m)) * rng.choice([1e-9, 1.0, 300.0])
        if trial % 5 == 0:
            F[:, int(rng.integers(m))] = 7.0  # an objective with zero range
        rank = np.unique(rng.integers(0, 5, n), return_inverse=True)[1]  # any partition into fronts
        got = crowding_by_front(F, rank)
        for r in np.unique(rank):
            idx = np.flatnonzero(rank == r)
            assert got[idx].tobytes() == crowding_distances(F[idx]).tobytes()


def _scalar_from_scratch(run, survival="nsga2"):
    """The crowded-comparison fitness of ``run``'s population in population order, computed from scratch."""
    order = list(run.order)
    rank, crowding = rank_and_crowding(run.objectives[order])
    return crowded_fitness(rank, crowding if survival == "nsga2" else None)


def test_species_breeding_is_the_default_and_tournament_is_settable():
    from ss_taichi.errors import InputError

    for algo in MULTI_OBJECTIVE:
        p = defaults_for("medium", algo)
        assert p.moea_breeding == "species" and build_policy(p).breeding == "species"
        assert build_policy(apply_overrides(p, {"moea_breeding": "tournament"})).breeding == "tournament"
    with pytest.raises(InputError, match="moea-breeding"):
        apply_overrides(defaults_for("medium", "ns-lc"), {"moea_breeding": "roulette"})
    with pytest.raises(ValueError, match="breeding"):
        ParetoReplacement(breeding="roulette")


@pytest.mark.parametrize("survival", ["nsga2", "nsga3"])
def test_species_breeding_takes_parents_from_the_species_roulette_on_the_scalar(survival):
    """Parents come from ``choose_species`` / ``reproduce_one`` (never the tournaments), and at the roulette every
    fitness is the crowded-comparison scalar of the current population and every species average its members'
    mean; the offspring is the one SpeciesReplacement.breed makes from the same state."""
    import pickle

    run = _run("ns-ss-lc", pop=24, seed=5, moea=survival, compat_threshold=1.0)
    rng = np.random.default_rng(7)
    run.set_scores(list(run.order), rng.integers(0, 4, (len(run.order), 3)).astype(float))  # ties, many fronts
    run.finish_initial()
    assert len(run.species) > 3  # a roulette with a choice
    run.set_scores(list(run.order), rng.integers(0, 4, (len(run.order), 3)).astype(float))  # a re-score
    assert not np.array_equal(run.fitness[run.order], _scalar_from_scratch(run, survival))  # stale until bred
    twin = pickle.loads(pickle.dumps(run))
    calls = []
    choose, reproduce = run.choose_species, run.reproduce_one

    def spy_choose():
        order = list(run.order)
        np.testing.assert_array_equal(run.fitness[order], _scalar_from_scratch(run, survival))
        for sp in run.species:
            assert sp.average == pytest.approx(float(np.mean(run.fitness[sp.members])), rel=1e-15)
        sp = choose()
        calls.append(("choose", sp.id))
        return sp

    def spy_reproduce(sp):
        calls.append(("reproduce", sp.id))
        return reproduce(sp)

    def no_tournament(*args):
        raise AssertionError("species breeding must not run tournaments")

    run.choose_species, run.reproduce_one, run.breed = spy_choose, spy_reproduce, no_tournament
    run.policy.parents = no_tournament
    child = run.propose(1)[0].genome
    assert [c[0] for c in calls] == ["choose", "reproduce"] and calls[0][1] == calls[1][1]
    # the same offspring and random stream as rtNEAT's breeding from the refreshed state
    twin.policy.refresh_fitness(twin)
    want = SpeciesReplacement().breed(twin)
    assert child.innov.tolist() == want.innov.tolist() and child.weight.tobytes() == want.weight.tobytes()
    assert run.rng.bit_generator.state == twin.rng.bit_generator.state


@pytest.mark.parametrize("breeding", ["species", "tournament"])
def test_removal_is_the_nsga2_worst_under_both_breedings(breeding):
    rng = np.random.default_rng(3)
    for trial in range(15):
        run = _run(pop=14, seed=trial, moea_breeding=breeding, moea_tie_break=("newborn", "oldest")[trial % 2])
        run.set_scores(list(run.order), rng.integers(0, 3, (len(run.order), 2)).astype(float))
        run.finish_initial()
        kid = run.place(run.propose(1)[0])
        run.set_scores([kid], rng.integers(0, 3, (1, 2)).astype(float))
        order = np.asarray(run.order)
        rank, crowding = rank_and_crowding(run.objectives[order])
        last = rank == rank.max()
        ties = order[last & (crowding == crowding[last].min())]
        if run.policy.tie_break == "newborn" and kid in ties:
            expect = kid
        else:
            expect = int(ties[np.argmin(run.stamp[ties])])
        run.policy.refresh_fitness(run)  # the scalar of the P + 1 (a no-op for tournaments) ...
        run.insert(kid)
        assert expect not in run.order and len(run.order) == len(order) - 1
        if breeding == "species":  # ... is stale once one of them is removed
            run.policy.refresh_fitness(run)
            np.testing.assert_array_equal(run.fitness[run.order], _scalar_from_scratch(run))


def test_species_averages_follow_the_scalar_through_a_run():
    """Over whole runs (periodic and model-update re-scores, newborns, removals, re-speciation): at every roulette
    and every log row the fitness is the scalar of the current population, and every species average (the
    roulette's input) is the mean of its members' scalars; runs are deterministic."""
    p = apply_overrides(defaults_for("medium", "nss-lc"), {"population_size": 20, "generations": 6, "k_ss": 5,
                                                         "n_ns": 5})
    ev = dict(goal=(299.0, 1.0), radius=0.5)
    d = LockstepRuns(p, WeightHashEvaluator(**ev), root_seed=3, n_runs=2)
    d.initialise()
    checks = {"roulette": 0, "log": 0}

    def checked(run, original, what):
        def call(*args):
            np.testing.assert_array_equal(run.fitness[run.order], _scalar_from_scratch(run))
            for sp in run.species:
                assert sp.average == pytest.approx(float(np.mean(run.fitness[sp.members])), rel=1e-15)
            checks[what] += 1
            return original(*args)
        return call

    for r in d.runs:
        r.choose_species = checked(r, r.choose_species, "roulette")
        log = r.log_generation

        def log_and_check(r=r, log=log):
            log()
            np.testing.assert_array_equal(r.fitness[r.order], _scalar_from_scratch(r))  # mean_score: the scalar's
            checks["log"] += 1

        r.log_generation = log_and_check
    d.run()
    assert checks["roulette"] == sum(r.births for r in d.runs) > 0 and checks["log"] >= len(d.runs)
    again = LockstepRuns(p, WeightHashEvaluator(**ev), root_seed=3, n_runs=2)
    again.run()
    assert _digest(again) == _digest(d)
    assert all(r.stats[-1].mean_score >= 1.0 for r in again.runs)  # the scalar, not a score


def test_a_policy_pickled_before_species_breeding_breeds_by_tournament():
    """A driver checkpointed by a version without moea_breeding (its parameters, policies and policy states lack
    the fields) resumes with tournaments, to the results of that version's uninterrupted run."""
    import dataclasses
    import pickle

    p = apply_overrides(defaults_for("medium", "ns-lc"), {"population_size": 20, "generations": 4, "k_ss": 5})
    ev = dict(goal=(299.0, 1.0), radius=0.5)
    old_code = LockstepRuns(dataclasses.replace(p, moea_breeding="tournament"), WeightHashEvaluator(**ev),
                            root_seed=5, n_runs=2)
    old_code.run()
    d = LockstepRuns(dataclasses.replace(p, moea_breeding="tournament"), WeightHashEvaluator(**ev), root_seed=5,
                     n_runs=2)
    d.run(max_rounds=17)
    d.params.__dict__.pop("moea_breeding")  # as that version pickled them
    for r in d.runs:
        r.params.__dict__.pop("moea_breeding", None)
        r.policy.__dict__.pop("breeding")
        r.policy_state.__dict__.pop("fitness_valid")
    resumed = LockstepRuns.from_state_dict(pickle.loads(pickle.dumps(d.state_dict())), WeightHashEvaluator(**ev))
    assert resumed.params.moea_breeding == "tournament"
    assert all(r.policy.breeding == "tournament" for r in resumed.runs)
    resumed.run()
    assert _digest(resumed) == _digest(old_code)
    assert [r.fitness[r.order].tolist() for r in resumed.runs] == [r.fitness[r.order].tolist() for r in old_code.runs]
