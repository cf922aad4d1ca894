"""Steady-state runs driven in lockstep with a fake evaluator: determinism, batching, resume, validation."""

from __future__ import annotations

import argparse
import dataclasses
import pickle

import numpy as np
import pytest

from ss_taichi.errors import InputError
from ss_taichi.evo.algorithms import ALGORITHMS
from ss_taichi.evo.lockstep import Evaluation, LockstepRuns, WeightHashEvaluator
from ss_taichi.evo.params import apply_overrides
from ss_taichi.maze.params import defaults_for

SMALL = {"population_size": 30, "generations": 6, "k_ss": 6, "n_ss": 2, "n_ns": 5}


def params(algo="ss", neat=None, **kw):
    over = {**SMALL, **kw, **{f"neat.{k}": v for k, v in (neat or {}).items()}}
    return apply_overrides(defaults_for("medium", algo), over)


def hard_evaluator():
    return WeightHashEvaluator(goal=(299.0, 1.0), radius=0.5)  # essentially never reached


def _f(x):
    return None if np.isnan(x) else x


def summary(res):
    return [(r.evaluations, r.evaluations_to_solve, r.champion.innov.tolist(), r.champion.weight.tolist(),
             [(g.births, -g.best_quality, g.mean_score, g.n_species, _f(g.archive_size)) for g in r.generations],
             r.positions.tobytes()) for r in res]


@pytest.mark.parametrize("algo", ALGORITHMS)
def test_every_algorithm_runs_and_keeps_invariants(algo):
    p = params(algo, stop_at_solution=False)  # the goal is reachable (os reaches it in run 0): run the budget
    d = LockstepRuns(p, hard_evaluator(), root_seed=3, n_runs=2)
    d.run()
    for run in d.runs:
        assert run.evaluations == p.max_evaluations == 180
        assert len(run.order) == p.population_size
        members = sorted(s for sp in run.species for s in sp.members)
        assert members == sorted(run.order)  # every organism in exactly one species
        for sp in run.species:
            assert sp.members and all(run.spid[s] == sp.id for s in sp.members)
            assert run.sp_size[sp.id] == len(sp.members)
        assert run.compat_threshold >= p.neat.compat_floor
        res = run.result()
        assert res.positions.shape == (180, 2)
        assert [g.births for g in res.generations] == [0, 30, 60, 90, 120, 150]


def test_seeded_run_is_deterministic_and_seed_sensitive():
    a = summary(LockstepRuns(params(), hard_evaluator(), root_seed=5, n_runs=2).run())
    b = summary(LockstepRuns(params(), hard_evaluator(), root_seed=5, n_runs=2).run())
    c = summary(LockstepRuns(params(), hard_evaluator(), root_seed=6, n_runs=2).run())
    assert a == b
    assert a != c


@pytest.mark.parametrize("algo,b", [("ns", 1), ("nss", 1), ("ss", 3)])
def test_batched_equals_single(algo, b):
    p = params(algo, offspring_per_step=b)
    together = summary(LockstepRuns(p, hard_evaluator(), root_seed=11, n_runs=3).run())
    alone = [summary(LockstepRuns(p, hard_evaluator(), root_seed=11, run_indices=[i]).run())[0] for i in range(3)]
    assert together == alone
    assert together[0] != together[1]


def test_resume_equals_uninterrupted():
    p = params("nss")
    full = LockstepRuns(p, hard_evaluator(), root_seed=2, n_runs=2)
    full.run()
    part = LockstepRuns(p, hard_evaluator(), root_seed=2, n_runs=2)
    part.run(max_rounds=37)
    blob = pickle.dumps(part.state_dict())
    resumed = LockstepRuns.from_state_dict(pickle.loads(blob), hard_evaluator())
    resumed.run()
    assert summary(resumed.results()) == summary(full.results())


def test_stop_at_solution_and_first_solution_recorded():
    ev = WeightHashEvaluator(goal=(150.0, 75.0), radius=15.0)  # near the box centre: solved early
    ns = LockstepRuns(params("ns"), ev, root_seed=1, n_runs=3).run()
    os_ = LockstepRuns(params("os"), ev, root_seed=1, n_runs=3).run()
    for r in ns:
        assert r.evaluations_to_solve is not None
        assert r.evaluations == max(r.evaluations_to_solve, 30)  # the initial population is evaluated whole
        assert -r.champion_quality < 15.0
    for r in os_:
        assert r.evaluations == 180 and r.evaluations_to_solve is not None  # objective runs do not stop
    keep = LockstepRuns(params("ns", stop_at_solution=False), ev, root_seed=1, n_runs=1).run()
    assert keep[0].evaluations == 180


def test_evaluator_receives_run_index_and_bad_shapes_rejected():
    seen = []

    def evaluator(networks, run_index):
        seen.append(np.asarray(run_index).copy())
        n = len(networks)
        return Evaluation(np.zeros((n, 2)), np.full(n, 100.0), np.zeros(n, bool))

    d = LockstepRuns(params("os"), evaluator, root_seed=0, run_indices=[4, 9])
    d.step()
    d.step()
    assert seen[0].tolist() == [4] * 30 + [9] * 30 and seen[1].tolist() == [4, 9]

    def bad(networks, run_index):
        return Evaluation(np.zeros((len(networks), 3)), np.zeros(len(networks)), np.zeros(len(networks), bool))

    with pytest.raises(ValueError, match="shapes"):
        LockstepRuns(params("os"), bad, root_seed=0, n_runs=1).step()


def test_defaults_follow_thesis_tables():
    p = defaults_for("hard", "ss")
    assert (p.k_ss, p.n_ss, p.history, p.episode_steps, p.generations, p.max_evaluations) == (100, 1, 2, 400, 300,
                                                                                               75000)
    p = defaults_for("extremely_hard", "ns")
    assert (p.n_ns, p.k_ss, p.n_ss, p.episode_steps, p.generations) == (10, 220, 2, 1000, 1000)
    p = defaults_for("hard", "nss")  # chapter 5: Table A.3
    assert (p.k_ss, p.n_ss, p.lam) == (50, 2, 0.6)
    assert defaults_for("very_hard", "nss").lam == 0.3
    assert defaults_for("generated", "ss").episode_steps == 300
    assert defaults_for("medium", "ss").behaviour_bounds == ((0.0, 300.0), (0.0, 150.0))
    assert not defaults_for("medium", "os").stops_at_solution and defaults_for("medium", "ss").stops_at_solution


@pytest.mark.parametrize("override,flag,text", [
    ({"n_ss": 300}, "--n-ss", "must be <= k_ss (200)"),
    ({"lam": 1.5}, "--lam", "[0, 1]"),
    ({"population_size": 0}, "--population", "positive"),  # the flag users type (issue 21)
    ({"metric": "manhattan"}, "--metric", "euclidean"),
    ({"mutate_add_node_prob": 2.0}, "--mutate-add-node-prob", "probability"),
    ({"offspring_per_step": 0}, "--offspring-per-step", "[1, --population"),
    ({"bogus": 1}, "--bogus", "unknown parameter"),
    ({"behaviour_bounds": (1, 2)}, "--behaviour-bounds", "x0 < x1"),
    ({"behaviour_bounds": ((0, 1), (5, 5))}, "--behaviour-bounds", "x0 < x1"),
])
def test_parameter_validation(override, flag, text):
    with pytest.raises(InputError) as err:
        apply_overrides(defaults_for("medium", "ss"), override)
    assert err.value.source == flag and text in err.value.message


def test_overrides_from_namespace_and_neat_prefix():
    ns = argparse.Namespace(k_ss=50, n_ss=None, arch="cpu", **{"neat.compat_threshold": 3.0})
    p = apply_overrides(defaults_for("medium", "ss"), ns)
    assert p.k_ss == 50 and p.n_ss == 1 and p.neat.compat_threshold == 3.0
    with pytest.raises(InputError):
        defaults_for("tiny", "ss")
    with pytest.raises(InputError):
        defaults_for("medium", "xx")


def _naive_respeciate(run):
    """The original's one-by-one ``reassign_species`` pass, computing δ directly (reference for the fast path)."""
    from ss_taichi.evo.neat import compatibility

    for slot in list(run.order):
        target = None
        for sp in run.species:
            if compatibility(run.genomes[slot], run.genomes[sp.members[0]], run.neat) < run.compat_threshold:
                target = sp
                break
        old = run.sp_by_id[int(run.spid[slot])]
        if target is old:
            continue
        if target is None:
            target = run.new_species()
        run.leave(slot, old)
        run.join(slot, target)
        if not old.members:
            run.drop_species(old)


@pytest.mark.parametrize("threshold", [0.3, 1.0, 2.5, 6.0])
def test_fast_respeciation_equals_sequential_pass(threshold):
    import copy

    d = LockstepRuns(params("ns", population_size=60, generations=8), hard_evaluator(), root_seed=9, n_runs=1)
    d.run(max_rounds=300)
    run = d.runs[0]
    run.compat_threshold = threshold
    ref = copy.deepcopy(run)
    run.respeciate()
    _naive_respeciate(ref)
    assert [(sp.id, sp.members) for sp in run.species] == [(sp.id, sp.members) for sp in ref.species]
    assert len(run.species) > 1


def test_cached_compatibility_matches_direct():
    from ss_taichi.evo.neat import compatibility

    d = LockstepRuns(params("ss", population_size=40), hard_evaluator(), root_seed=4, n_runs=1)
    d.run(max_rounds=150)
    run = d.runs[0]
    known = np.argwhere(~np.isnan(run.compat))
    checked = 0
    for a, b in known[:400]:
        if run.genomes[a] is not None and run.genomes[b] is not None:
            assert run.compat[a, b] == pytest.approx(compatibility(run.genomes[a], run.genomes[b], run.neat))
            checked += 1
    assert checked > 50


def test_innovation_memory_reset_and_archive_logged():
    p = params("ns", neat={"mutate_add_node_prob": 0.2, "mutate_add_link_prob": 0.5})
    d = LockstepRuns(p, hard_evaluator(), root_seed=8, n_runs=1)
    d.run()
    run = d.runs[0]
    assert run.tracker.links or run.tracker.splits  # the run-wide memory is kept by default
    sizes = [g.archive_size for g in run.stats]
    assert sizes[0] >= 1 and sizes == sorted(sizes) and sizes[-1] > sizes[0]
    p2 = params("ns", neat={"mutate_add_node_prob": 0.2, "mutate_add_link_prob": 0.5, "innovation_reset_births": 1})
    d2 = LockstepRuns(p2, hard_evaluator(), root_seed=8, n_runs=1)
    d2.run()
    # cleared before every birth: at most one birth's worth of innovations is remembered
    assert len(d2.runs[0].tracker.links) + len(d2.runs[0].tracker.splits) <= 2


def test_minibatch_stops_at_first_solution():
    ev = WeightHashEvaluator(goal=(150.0, 75.0), radius=6.0)
    res = LockstepRuns(params("ss", offspring_per_step=4, generations=20), ev, root_seed=3, n_runs=4).run()
    solved = [r for r in res if r.evaluations_to_solve is not None]
    assert solved
    for r in solved:
        assert r.evaluations == max(r.evaluations_to_solve, 30)
        assert -r.champion_quality < 6.0


class _RecordingEvaluator(WeightHashEvaluator):
    """Keeps every behaviour it returns, per run, in evaluation order."""

    def __init__(self):
        super().__init__(goal=(299.0, 1.0), radius=0.5)
        self.seen: dict[int, list[np.ndarray]] = {}

    def evaluate(self, networks, run_index):
        ev = super().evaluate(networks, run_index)
        for row, r in zip(ev.behaviour, run_index):
            self.seen.setdefault(int(r), []).append(row.copy())
        return ev


def _surprise_model(state):
    if hasattr(state, "surprise"):  # multi-objective
        return state.surprise
    return state[1] if isinstance(state, tuple) else state  # NSS: (novelty, surprise, maxima)


@pytest.mark.parametrize("algo", ["ss", "nss", "ss-lc"])
def test_surprise_clusters_births_clusters_the_generations_offspring(algo):
    """surprise_clusters="births": at every boundary after the first, the model clusters exactly the behaviours
    of the P evaluations since the previous boundary (seeded from the previous centroids), not the population."""
    from ss_taichi.evo.surprise import kmeans

    p = params(algo, surprise_clusters="births", generations=5)
    ev = _RecordingEvaluator()
    driver = LockstepRuns(p, ev, root_seed=3, n_runs=2)
    checked = []

    def check(d):
        for r in d.runs:
            model = _surprise_model(r.scorer_state)
            if r.births % p.population_size == 1 and r.births > 1:
                # the update ran at the start of this round, before its one offspring was evaluated
                e = r.evaluations - 1
                births = np.array(ev.seen[r.run_index][e - p.population_size: e])
                want, _ = kmeans(births, p.k_ss, np.random.default_rng(0), init=model.history[-2])
                np.testing.assert_array_equal(model.history[-1], want)
                pop_centroids, _ = kmeans(r.population_behaviour(), p.k_ss, np.random.default_rng(0),
                                          init=model.history[-2])
                assert not np.array_equal(pop_centroids, want)  # the population would have given others
                checked.append(r.births)

    driver.run(callback=check)
    assert len(checked) == 2 * (p.generations - 2)  # every boundary after the first, both runs
    # the default (population) gives other runs from the same seed
    default = LockstepRuns(params(algo, generations=5), WeightHashEvaluator(goal=(299.0, 1.0), radius=0.5),
                           root_seed=3, n_runs=2)
    births = LockstepRuns(p, WeightHashEvaluator(goal=(299.0, 1.0), radius=0.5), root_seed=3, n_runs=2)
    assert summary(default.run()) != summary(births.run())


@pytest.mark.parametrize("algo, column", [("ss", None), ("ss-lc", 0)])
def test_surprise_rescore_birth_keeps_each_score_from_its_generation(algo, column):
    """surprise_rescore="birth": an individual's surprise is its distance to the predictions current at its birth
    and re-scores (every 12 births, after each model update) return it unchanged; the default re-scores against the
    newest predictions, which changes the scores of the individuals that outlive a model update."""
    from ss_taichi.evo.surprise import surprise_scores

    def surprise_of(r, slots):
        return r.fitness[slots] if column is None else r.objectives[slots, column]

    def observe(mode):
        p = params(algo, surprise_rescore=mode, generations=5)
        at_birth, changed, checked = {}, [], []

        def check(d):
            for r in d.runs:
                alive = np.asarray(r.order)
                newest = int(alive[np.argmax(r.stamp[alive])])
                key = (r.run_index, newest, int(r.stamp[newest]))
                if key not in at_birth:
                    at_birth[key] = float(surprise_of(r, [newest])[0])
                    model = _surprise_model(r.scorer_state)
                    if model.predictions is not None and r.births > 0:
                        want = surprise_scores(r.behaviour[[newest]], model.predictions, p.n_ss)
                        assert at_birth[key] == pytest.approx(float(want[0]), rel=1e-12)
                        checked.append(key)
                for s in alive:
                    k = (r.run_index, int(s), int(r.stamp[s]))
                    if k in at_birth:
                        changed.append(float(surprise_of(r, [s])[0]) != at_birth[k])

        d = LockstepRuns(p, hard_evaluator(), root_seed=5, n_runs=2)
        d.run(callback=check)
        return checked, changed

    checked, changed = observe("birth")
    assert len(checked) > 100 and len(changed) > 1000 and not any(changed)
    _, changed_latest = observe("latest")
    assert sum(changed_latest) > 100  # the default's re-scores move the survivors' scores


@pytest.mark.parametrize("algo", ["ss", "nss", "ss-lc", "ns-ss"])
@pytest.mark.parametrize("initial_update, generations", [("once", 1), ("twice", 2)])
def test_the_initial_population_is_one_generation_of_the_surprise_model(algo, initial_update, generations):
    """After the initial population and the events at births 0 the model holds one clustering ("once", decision
    29), or the initial population clustered twice ("twice", the behaviour until 2026-12-20)."""
    p = params(algo, surprise_initial_update=initial_update)
    d = LockstepRuns(p, hard_evaluator(), root_seed=4, n_runs=2)
    d.step()  # the initial population
    assert all(_surprise_model(r.scorer_state).generations == 1 for r in d.runs)
    d.step()  # births 0: the boundary events, then the first offspring
    for r in d.runs:
        model = _surprise_model(r.scorer_state)
        assert r.births == 1 and model.generations == generations and len(model.history) == generations


def _after_every_step(driver, fn) -> None:
    """Step ``driver`` to the end, calling ``fn(driver)`` after every step (the last one included)."""
    while True:
        active = driver.step()
        fn(driver)
        if not active:
            return


@pytest.mark.parametrize("predict_from, random_births", [("newest", 1), ("previous", 2)])
def test_the_random_phase_lasts_as_long_as_h_requires(predict_from, random_births):
    """h = 2: Algorithm 2 scores randomly while fewer than h clusterings precede the generation. "newest": the
    offspring of births [0, P) are scored with the random draws and predictions exist from the boundary at P on;
    "previous" (one more clustering): from the boundary at 2 P on. "twice" made both one generation shorter."""
    for initial_update, shorter in (("once", 0), ("twice", 1)):
        p = params("ss", history=2, surprise_predict_from=predict_from, surprise_initial_update=initial_update)
        pop = p.population_size
        seen = {}

        def record(d):
            for r in d.runs:  # the offspring of birth n = births - 1 was scored with these predictions
                seen.setdefault(r.run_index, []).append(
                    (r.births - 1, _surprise_model(r.scorer_state).predictions is None))

        _after_every_step(LockstepRuns(p, hard_evaluator(), root_seed=8, n_runs=2), record)
        for rows in seen.values():
            births = [n for n, _ in rows[1:]]
            assert births == list(range(p.max_evaluations - pop))
            first = (random_births - shorter) * pop
            assert [n for n, none in rows[1:] if none] == list(range(first))
            assert rows[0] == (-1, True)  # after the initial population: one clustering, h = 2 need two


@pytest.mark.parametrize("algo, predict_from", [("ss", "newest"), ("ss-np", "previous"), ("ss-r", "previous")])
def test_models_that_need_one_clustering_predict_from_the_start(algo, predict_from):
    """h = 1 ("newest"), SS_np and SS_r have predictions from the initial population on: no random phase."""
    p = params(algo, history=1, surprise_predict_from=predict_from)
    nones = []
    _after_every_step(LockstepRuns(p, hard_evaluator(), root_seed=8, n_runs=2),
                      lambda d: nones.extend(r.scorer_state.predictions is None for r in d.runs))
    assert len(nones) == 2 * (1 + p.max_evaluations - p.population_size) and not any(nones)


def _rescores_at_births_0(algo, **kw):
    """The bulk re-scores that the events at births 0 make: the number of runs of each."""
    d = LockstepRuns(params(algo, **kw), hard_evaluator(), root_seed=4, n_runs=2)
    d.step()
    calls = []
    rescore = d._rescore

    def counted(runs):
        if runs:
            calls.append(len(runs))
        rescore(runs)

    d._rescore = counted
    d.step()
    return calls


@pytest.mark.parametrize("algo", ["ss", "ss-np", "ss-lc"])
def test_no_rescore_after_an_update_that_did_not_happen(algo):
    """Fig. 3.2 re-scores after a model update: with no model updated at births 0 there is none; the periodic
    re-score every compat_period births, which also falls on births 0, stays."""
    assert _rescores_at_births_0(algo, periodic_rescore=False) == []
    assert _rescores_at_births_0(algo, periodic_rescore=False, surprise_initial_update="twice") == [2]
    assert _rescores_at_births_0(algo) == [2]  # the periodic one
    assert _rescores_at_births_0(algo, surprise_initial_update="twice") == [2, 2]


@pytest.mark.parametrize("algo", ["nss", "ns-ss", "ns-lc", "ssa-lc"])
def test_an_archive_update_at_births_0_still_rescores(algo):
    """The novelty archive is updated at births 0 (the original's end_of_gen_steady at offspring 0), so the
    composites with an archive re-score after it as before."""
    assert _rescores_at_births_0(algo, periodic_rescore=False) == [2]
    assert _rescores_at_births_0(algo) == [2, 2]


@pytest.mark.parametrize("algo", ["nss", "ns-ss", "ssa-lc"])
def test_the_composites_novelty_archive_gets_its_births_0_update(algo):
    """The archive of a composite after births 0 is novelty search's: the initial admission pass, the threshold
    update and a second pass, in the C++ order (noveltyexp.cpp: end_of_gen_steady at offspring_count % P == 0)."""
    from ss_taichi.evo.novelty import NoveltyArchive

    def archives(algo):
        d = LockstepRuns(params(algo), hard_evaluator(), root_seed=4, n_runs=2)
        d.step()
        initial = [(r.population_behaviour(), r.population_quality()) for r in d.runs]
        d.step()
        novelty = [r.scorer_state.novelty if hasattr(r.scorer_state, "novelty") else
                   r.scorer_state[0] if isinstance(r.scorer_state, tuple) else r.scorer_state for r in d.runs]
        return initial, [st.archive for st in novelty]

    initial, got = archives(algo)
    _, alone = archives("ns")
    for (pop, quality), archive, ns in zip(initial, got, alone):
        want = NoveltyArchive(params(algo).archive)
        want.admission_pass(pop, quality)
        want.update_threshold()
        want.admission_pass(pop, quality)
        assert want.threshold != params(algo).archive_threshold  # the update did something to compare
        for a in (archive, ns):
            assert (a.threshold, a.timeout, a.added_since_update, a.size) == (
                want.threshold, want.timeout, want.added_since_update, want.size)
            np.testing.assert_array_equal(a.points, want.points)
            np.testing.assert_array_equal(a.values, want.values)


def test_search_params_pickled_before_a_field_existed_get_its_old_behaviour():
    import pickle

    p = params("ss")
    state = dict(p.__dict__)
    del state["surprise_predict_from"], state["species_refresh"], state["surprise_initial_update"]
    del state["moea_breeding"]
    old = pickle.loads(pickle.dumps(p))
    old.__dict__.clear()
    old.__setstate__(state)
    assert old.surprise_predict_from == "newest"  # BEFORE_IT_EXISTED, not the new default
    assert p.surprise_predict_from == "previous" and old.species_refresh is False
    assert old.surprise_initial_update == "twice" and p.surprise_initial_update == "once"
    assert old.moea_breeding == "tournament" and p.moea_breeding == "species"


def test_a_checkpoint_from_before_surprise_initial_update_resumes_at_births_0_as_it_ran():
    """A driver pickled right after its initial population by a version without the parameter (its params and
    scorer lack the field) clusters the initial population twice when it resumes, as that version did."""
    p = params("nss")
    old_code = LockstepRuns(dataclasses.replace(p, surprise_initial_update="twice"), hard_evaluator(),
                            root_seed=6, n_runs=2)
    old_code.run()
    d = LockstepRuns(p, hard_evaluator(), root_seed=6, n_runs=2)
    d.step()
    d.params.__dict__.pop("surprise_initial_update")  # as that version pickled them
    d.scorer.surprise.__dict__.pop("initial_update")
    for r in d.runs:
        r.params.__dict__.pop("surprise_initial_update", None)
    resumed = LockstepRuns.from_state_dict(pickle.loads(pickle.dumps(d.state_dict())), hard_evaluator())
    assert resumed.params.surprise_initial_update == "twice" and resumed.scorer.surprise.initial_update == "twice"
    assert summary(resumed.run()) == summary(old_code.results())


def test_a_record_from_before_a_field_existed_is_completed_with_its_old_behaviour():
    """A run directory's recorded parameters (JSON) without a later field compare equal to parameters at the field's
    value from before (BEFORE_IT_EXISTED, else its default; NEAT fields too), and to nothing else."""
    import json

    from ss_taichi.evo.params import as_recorded_before, completed_record

    p = params("ss")
    record = json.loads(json.dumps(dataclasses.asdict(p)))
    del record["surprise_predict_from"], record["neat"]["innovation_reset_births"]
    old = as_recorded_before(p, record)
    assert old.surprise_predict_from == "newest" and p.surprise_predict_from == "previous"
    assert old.neat.innovation_reset_births == p.neat.innovation_reset_births == 0  # its default was the old way
    as_json = json.loads(json.dumps(dataclasses.asdict(old)))
    assert completed_record(old, record) == as_json != json.loads(json.dumps(dataclasses.asdict(p)))
    assert completed_record(old, {**record, "retired_parameter": 1}) != as_json
    assert as_recorded_before(p, as_json) is p


def test_a_record_at_an_earlier_default_resumes_with_it():
    """A field whose default changed (``EARLIER_DEFAULTS``, here NEAT's ``outputs_recurrent``, decision 48): a record
    holding the earlier default gives parameters with it, nested classes included; one holding the new default,
    or lacking the field, changes nothing."""
    import json

    from ss_taichi.evo.params import as_recorded_before, completed_record

    p = params("ns")
    assert p.neat.outputs_recurrent is False
    record = json.loads(json.dumps(dataclasses.asdict(p)))
    record["neat"]["outputs_recurrent"] = True
    old = as_recorded_before(p, record)
    assert old.neat.outputs_recurrent is True and dataclasses.replace(old.neat, outputs_recurrent=False) == p.neat
    assert completed_record(old, record) == json.loads(json.dumps(dataclasses.asdict(old)))
    record["neat"]["outputs_recurrent"] = False
    assert as_recorded_before(p, record) is p
    del record["neat"]["outputs_recurrent"]
    assert as_recorded_before(p, record) is p


def test_surprise_rescore_is_validated():
    with pytest.raises(InputError, match="surprise-rescore"):
        params("ss", surprise_rescore="never")
    with pytest.raises(InputError, match="empty-cluster-prediction"):
        params("ss", empty_cluster_prediction="drop")
    with pytest.raises(InputError, match="surprise-predict-from"):
        params("ss", surprise_predict_from="future")
    with pytest.raises(InputError, match="surprise-initial-update"):
        params("ss", surprise_initial_update="never")


def test_surprise_clusters_is_validated():
    with pytest.raises(InputError, match="surprise-clusters"):
        params("ss", surprise_clusters="archive")


def test_recent_births_ring_buffer():
    p = params("ss", population_size=4, k_ss=2, n_ss=1)
    run = LockstepRuns(p, hard_evaluator(), root_seed=0, n_runs=1).runs[0]
    pts = np.arange(20, dtype=np.float64).reshape(10, 2)
    slots = [run.spawn_slot() for _ in range(4)]
    run.record_evaluations(slots[:3], pts[:3], np.ones(3), np.zeros(3, bool))
    np.testing.assert_array_equal(run.recent_births(), pts[:3])
    run.record_evaluations(slots, pts[3:7], np.ones(4), np.zeros(4, bool))
    np.testing.assert_array_equal(run.recent_births(), pts[3:7])  # the last P = 4, oldest first
    run.record_evaluations(slots[:2], pts[7:9], np.ones(2), np.zeros(2, bool))
    np.testing.assert_array_equal(run.recent_births(), pts[5:9])


def test_species_refresh_reestimates_averages_after_bulk_rescore():
    """Default: species averages stay stale after a bulk re-score (the original, maze-domain §7.3); with
    species_refresh every average equals its members' mean score right after each re-score."""
    def averages_match(run):
        return all(abs(sp.average - float(np.mean(run.fitness[sp.members]))) < 1e-12 for sp in run.species)

    seen = {}
    for refresh in (False, True):
        # several species from the start, so that the roulette can tell stale averages from fresh ones
        p = params("ss", neat={"compat_threshold": 2.0}, species_refresh=refresh, generations=5)
        driver = LockstepRuns(p, hard_evaluator(), root_seed=4, n_runs=2)
        checks = []
        original = driver._rescore

        def rescore(runs, original=original, checks=checks):
            original(runs)
            checks.extend(averages_match(r) for r in runs)

        driver._rescore = rescore
        seen[refresh] = (checks, summary(driver.run()))
    assert all(seen[True][0]) and len(seen[True][0]) > 10
    assert not all(seen[False][0])  # surprise re-scores leave some averages stale by default
    assert seen[True][1] != seen[False][1]  # and refreshing them changes the runs


def test_state_bytes_counts_the_compatibility_cache_and_gene_tables():
    from ss_taichi.evo.population import state_bytes

    assert state_bytes(250, 1) == 251 * 251 * 8 + 251 * 32 * 16 + 251 * 2048  # 32 genes per row at the start
    assert state_bytes(250, 1, width=64) - state_bytes(250, 1) == 251 * 32 * 16
    assert state_bytes(250, 1) < state_bytes(250, 5) < state_bytes(251, 5)
