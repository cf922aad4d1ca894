"""Golden results of seeded lock-stepped runs, recorded from the code before the performance work.

Optimisations of :mod:`ss_taichi.evo` must leave every run bit-identical: these digests cover each run's
evaluation count, first solution, champion, per-generation log, every evaluated position, and the final
population (genomes, fitness, species, threshold, archive). Regenerate ONLY for an intended change of results:
``python tests/evo/test_lockstep_golden.py`` prints the table.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from ss_taichi.evo.algorithms import ALGORITHMS, MULTI_OBJECTIVE
from ss_taichi.evo.lockstep import LockstepRuns, WeightHashEvaluator
from ss_taichi.evo.params import apply_overrides
from ss_taichi.maze.params import defaults_for

#: (name, overrides, evaluator arguments, root seed, runs)
CASES = {
    # small populations, reachable goal: runs stop at their first solution
    "small": ({"population_size": 30, "generations": 12, "k_ss": 6, "n_ss": 2, "n_ns": 5,
               "neat.mutate_add_node_prob": 0.05, "neat.mutate_add_link_prob": 0.3},
              {"goal": (150.0, 75.0), "radius": 6.0}, 7, 3),
    # the real population size (k-d tree novelty, padded batched scoring), unreachable goal
    "full": ({"generations": 3}, {"goal": (299.0, 1.0), "radius": 0.5}, 1, 2),
    # minibatches of offspring
    "batch": ({"population_size": 40, "generations": 6, "k_ss": 8, "n_ss": 2, "n_ns": 5,
               "offspring_per_step": 3}, {"goal": (299.0, 1.0), "radius": 0.5}, 5, 2),
}


def _h(*arrays) -> str:
    m = hashlib.sha256()
    for a in arrays:
        m.update(np.ascontiguousarray(a).tobytes())
    return m.hexdigest()[:16]


def run_digest(run) -> tuple:
    """Readable headline numbers plus one hash over everything else of one :class:`SteadyStateRun`."""
    res = run.result()
    m = hashlib.sha256()
    m.update(_h(res.positions).encode())
    c = res.champion
    m.update(_h(c.innov, c.src, c.dst, c.weight, c.mutnum, c.enabled, c.recurrent, np.array(c.hidden)).encode())
    for g in res.generations:
        m.update(repr((g.births, g.evaluations, -g.best_quality, -g.population_best_quality, g.mean_score,
                       g.n_species, g.compat_threshold, g.archive_size, g.mean_connections,
                       g.mean_hidden)).encode())
    for s in run.order:
        g = run.genomes[s]
        m.update(_h(g.innov, g.src, g.dst, g.weight, g.mutnum, g.enabled, g.recurrent, np.array(g.hidden)).encode())
        m.update(repr((s, float(run.fitness[s]), int(run.spid[s]))).encode())
    m.update(repr([(sp.id, sp.members, sp.average) for sp in run.species]).encode())
    m.update(repr((run.compat_threshold, run.tracker.next_innov, run.tracker.next_node)).encode())
    m.update(repr(run.scorer.stats(run.scorer_state)).encode())
    m.update(repr(run.rng.bit_generator.state).encode())
    return (res.evaluations, res.evaluations_to_solve, len(run.species), m.hexdigest()[:20])


def digests(case: str, algo: str, **extra) -> list[tuple]:
    over, ev, seed, n = CASES[case]
    p = apply_overrides(defaults_for("medium", algo), {**over, **extra})
    d = LockstepRuns(p, WeightHashEvaluator(**ev), root_seed=seed, n_runs=n)
    d.run()
    return [run_digest(r) for r in d.runs]


# Rows of the surprise-based algorithms regenerated 2026-12-15 when the default of surprise_predict_from became
# "previous" (decision 27); with surprise_predict_from="newest" every earlier digest was reproduced bit for bit.
# Regenerated again 2026-12-20 when surprise_initial_update="once" became the default (decision 29): every row of
# ss, ss-r, ss-np, nss, ns-ss, ss-lc, nss-lc, ns-ss-lc and ssa-lc changed, os, rs, ns and ns-lc did not; with
# surprise_initial_update="twice" all 39 earlier digests were reproduced bit for bit (GOLDEN_TWICE keeps a few).
# Regenerated again 2026-12-20 when moea_breeding="species" became the default (decision 30): every row of the six
# multi-objective algorithms changed, the 21 rows of os, rs, ns, ss, ss-r, ss-np and nss did not; with
# moea_breeding="tournament" all 18 earlier multi-objective digests were reproduced bit for bit (GOLDEN_TOURNAMENT).
GOLDEN: dict[tuple[str, str], list[tuple]] = {
    ('small', 'os'): [(360, 86, 17, 'e84b64c52905351ce195'), (360, 98, 17, 'ce5e85733069f6200043'), (360, 88, 17, '56730141f2d8c27aee49')],
    ('small', 'rs'): [(360, None, 14, 'd95f169b21522a61ebc2'), (360, None, 16, 'f6cd1b60b0c8b28a2e20'), (360, None, 18, '050ba9c75f8c22193740')],
    ('small', 'ns'): [(80, 80, 3, 'e41f06d3e9479f4a8c9a'), (52, 52, 1, 'a4bf1cfed5d776d810db'), (360, None, 16, '58f45bd319a24195fd19')],
    ('small', 'ss'): [(35, 35, 1, 'b44cf7911efdc7de05ae'), (360, None, 16, '412a94d3f49a2fbb6b3b'), (360, None, 16, '394adc29be4f04f5fc93')],
    ('small', 'ss-r'): [(360, None, 19, '3e351d26818255270c51'), (360, None, 22, 'af36b9ff8cef3ecc1ddc'), (360, None, 15, '9ccf190f47520bce90cc')],
    ('small', 'ss-np'): [(360, None, 17, '36af2b558379216f7c0f'), (360, None, 17, 'd7c45c9b008129a497b7'), (360, None, 16, '1d8cfbd5995073e5d79c')],
    ('small', 'nss'): [(360, None, 15, '070329248d0a445c83aa'), (344, 344, 18, '23d961cad857a7807364'), (360, None, 16, 'b8a099e05b1044cf1509')],
    ('full', 'os'): [(750, None, 19, 'ecea9b3d866d4d722f1b'), (750, None, 14, '8a77c8d7cd43b55250be')],
    ('full', 'rs'): [(750, None, 17, '682410f2132c383455f6'), (750, None, 18, '13b7113501ef70d89c14')],
    ('full', 'ns'): [(750, None, 15, '2f54152df8d0a1253835'), (750, None, 18, '33a7ffb0cf6d47aa3ac1')],
    ('full', 'ss'): [(750, None, 15, '9e96ab43cef17bae0756'), (750, None, 17, '9c59247d79f705d29027')],
    ('full', 'ss-r'): [(750, None, 16, '49059a586d1ef12b725f'), (750, None, 16, '2e6beae461b3560a924c')],
    ('full', 'ss-np'): [(750, None, 16, '516402ad63fecde53812'), (750, None, 20, '2019295a1be47eed068c')],
    ('full', 'nss'): [(750, None, 20, '7d970dbb49ffd572a1e8'), (750, None, 15, '9c060a992f82226af993')],
    ('batch', 'os'): [(240, 156, 5, '0ab5e9e0c5b1411fcf22'), (240, 206, 6, '299fa8bbe3b18979b072')],
    ('batch', 'rs'): [(240, None, 6, '0ee0a7dd7d73af8f1466'), (240, None, 6, 'e80e8314d278e0b078c9')],
    ('batch', 'ns'): [(240, None, 10, '46f100775619ed0f3081'), (240, None, 9, '9424ddea1f7aacdbd597')],
    ('batch', 'ss'): [(240, None, 7, '664c353cc7d0f5f4fab0'), (240, None, 8, '2d8874d5afabb797d37b')],
    ('batch', 'ss-r'): [(240, None, 10, 'f2c3fd7266d630083413'), (240, None, 11, '3420de9ad6c05aa5f3d2')],
    ('batch', 'ss-np'): [(240, None, 11, 'f9cf44af30fc9591203a'), (240, None, 7, '2a818b044ddaf6814599')],
    ('batch', 'nss'): [(151, 151, 4, '0a66cba63df14fc81478'), (240, None, 11, '1292d3aad1d9caa71e1b')],
    # multi-objective algorithms (issue 4), regenerated 2026-12-20 for moea_breeding="species" (decision 30)
    ('small', 'ns-ss'): [(360, None, 16, 'fe5a9dd5fd231d2ee6e5'), (221, 221, 8, 'dddf2130f8784c0eb806'), (161, 161, 3, 'dc02f406395a2ba6a7a7')],
    ('small', 'ns-lc'): [(360, None, 14, 'fc7db2c3d9d4637b025d'), (251, 251, 10, '149dda985d717ce887a3'), (360, None, 13, '4a562394d3fa3a85550d')],
    ('small', 'ss-lc'): [(68, 68, 2, 'a3804ddcdb63f3c76cc0'), (204, 204, 8, 'f8cca7e95194f02c058c'), (44, 44, 1, 'd9cac125e0a81977fb3f')],
    ('small', 'nss-lc'): [(36, 36, 1, '3b2dc8a77fc6bdc2da6d'), (174, 174, 7, '53c829934a47481d264b'), (33, 33, 1, '2e6d28a79bd8973779d0')],
    ('small', 'ns-ss-lc'): [(73, 73, 3, 'edee22835e3b168b938d'), (360, None, 15, 'b42c3345fc148227e752'), (360, None, 14, '1ba6a2477906a6389a2d')],
    ('small', 'ssa-lc'): [(68, 68, 3, 'cadd40281547a192d186'), (360, None, 8, '97515fb797732619c294'), (360, None, 7, 'a865b61df5512da3d764')],
    ('full', 'ns-ss'): [(750, None, 18, '2fdba694986ab00cf372'), (750, None, 17, '06bb974bbc99facc4aeb')],
    ('full', 'ns-lc'): [(750, None, 16, 'fe31639ce0c474a07660'), (750, None, 17, '4b1d8097b3041c02a6c8')],
    ('full', 'ss-lc'): [(750, None, 15, '2dd742427d58647a6c2b'), (750, None, 17, '524a437726e42be89ac7')],
    ('full', 'nss-lc'): [(750, None, 10, 'b129b3a394f68e33e3c8'), (750, None, 16, '42b9290b8bcee7dd0fe7')],
    ('full', 'ns-ss-lc'): [(750, None, 15, '22691231bb8d0879b406'), (750, None, 17, '5efc1c7f1e1fceda6661')],
    ('full', 'ssa-lc'): [(750, None, 19, 'f88179a7319c2d6be69a'), (750, None, 16, 'e65225372e44666ef2af')],
    ('batch', 'ns-ss'): [(240, None, 9, '02b04ab85f0d0f2865be'), (240, None, 8, 'b5da992d0a28ffb53a49')],
    ('batch', 'ns-lc'): [(240, None, 11, 'f075ba1973b322863069'), (240, None, 6, 'f3fc1be97f4dd82004bf')],
    ('batch', 'ss-lc'): [(240, None, 5, '1f6c26dc5b97dd09cbb9'), (240, None, 5, 'ce1eaf86ed81d496e9cf')],
    ('batch', 'nss-lc'): [(240, None, 10, 'a0837177d850646be698'), (240, None, 8, 'c6df8f3feaa86ccf5909')],
    ('batch', 'ns-ss-lc'): [(228, 228, 8, '3e5ab44b1f965f9f32d2'), (240, None, 5, '10fe1c9f2b140ac3761b')],
    ('batch', 'ssa-lc'): [(240, None, 5, 'd4329d430420646f1523'), (240, None, 7, 'dc01b7719894492f3802')],
}


#: Digests of the table before 2026-12-20, which surprise_initial_update="twice" (the behaviour until then) keeps;
#: recorded with tournament breeding, which the multi-objective rows pin (moea_breeding="tournament", decision 30).
GOLDEN_TWICE: dict[tuple[str, str], list[tuple]] = {
    ('small', 'ss'): [(140, 140, 6, 'bab662c14c4c61ea89ea'), (360, None, 16, '05f63981df491bc6ffca'), (360, None, 17, '0a61a38508648ae65b15')],
    ('small', 'nss'): [(360, None, 16, '326d82c0a1129a35c8d1'), (360, None, 17, '38b647ac7283ff0de37f'), (311, 311, 17, 'a43051e0a0397b1d09e8')],
    ('small', 'ss-lc'): [(360, None, 13, '39306956c28333beb203'), (360, None, 3, '85652b48221d4ed20031'), (360, None, 14, '0f001d97dc14b1534e32')],
    ('batch', 'ns-ss'): [(240, None, 5, '62059e005f852531507b'), (240, None, 12, '201922d640db4268c3ba')],
}


#: Digests of the multi-objective rows before 2026-12-20 (decision 30), which moea_breeding="tournament" (the
#: behaviour until then) keeps.
GOLDEN_TOURNAMENT: dict[tuple[str, str], list[tuple]] = {
    ('small', 'ns-ss'): [(102, 102, 7, '16049d707770a39021cf'), (360, None, 16, 'd28a115222cb8fe064f5'), (196, 196, 9, '836d427d19d251c06f4c')],
    ('small', 'ns-lc'): [(277, 277, 17, 'cf503f5c621dc41da3c3'), (133, 133, 3, '2a75bec4a08210751290'), (360, None, 15, '205d79015b16f3e7dc42')],
    ('small', 'ss-lc'): [(360, None, 13, 'bfbc3ee474fceccddd31'), (70, 70, 1, '5427b34ad76c909048bb'), (55, 55, 1, '51258da4a8e62404258b')],
    ('small', 'nss-lc'): [(360, None, 14, 'ca4c9d63e72d3383814e'), (360, None, 15, 'a3a376386be07a61cb8d'), (360, None, 14, '342abda5d3e2f5ab28ae')],
    ('small', 'ns-ss-lc'): [(89, 89, 3, '012268fc0190cd40c514'), (318, 318, 17, 'd59fe636c933974c5a88'), (360, None, 19, '820c08a96cc7edcdd596')],
    ('small', 'ssa-lc'): [(109, 109, 1, '8fd57bac63286c0be076'), (360, None, 4, 'd2d2048d05376e5f9fce'), (80, 80, 4, '8aaffb1cff5552dfcc3c')],
    ('full', 'ns-ss'): [(750, None, 15, '3f05d4dd1f072a9f7908'), (750, None, 12, '6b20921b267c45a7ade1')],
    ('full', 'ns-lc'): [(750, None, 16, '6ad38a2a88e2a1dd7381'), (750, None, 14, '2e76d924fffd13cbb2f6')],
    ('full', 'ss-lc'): [(750, None, 11, 'f3ceacc86a470799c1e6'), (750, None, 15, '08ea0800e258430a477b')],
    ('full', 'nss-lc'): [(750, None, 16, '089c2bdbeb5ca556c7d1'), (750, None, 19, '61d7dfcf7b5b32886267')],
    ('full', 'ns-ss-lc'): [(750, None, 17, 'a286ed24f2ecd9781bbd'), (750, None, 19, 'bb27c80fbdfe984e1410')],
    ('full', 'ssa-lc'): [(750, None, 16, 'c39dbae779c4896ef8ba'), (750, None, 17, '5c167f0e59d1c2366a19')],
    ('batch', 'ns-ss'): [(240, None, 6, 'e00e15bd552ff6e15c18'), (240, None, 9, 'c4dc753eb0231b517284')],
    ('batch', 'ns-lc'): [(240, None, 5, '530e2536e533bef3eda4'), (240, None, 7, 'a82096a5da9b3652f2c7')],
    ('batch', 'ss-lc'): [(240, None, 7, '3b3db60bb79c8edea1a0'), (240, None, 10, '193bd95abedb3467b6e7')],
    ('batch', 'nss-lc'): [(240, None, 10, '8d8670da699252ffb892'), (240, None, 9, 'b64d81681a1d67d223f2')],
    ('batch', 'ns-ss-lc'): [(240, None, 10, '05682abfde899670ba4e'), (240, None, 10, 'd738bf8141bfd1910254')],
    ('batch', 'ssa-lc'): [(240, None, 5, 'c654c1e6d2aa114cf1aa'), (240, None, 3, 'db755f42054f91e4a6ad')],
}


@pytest.mark.parametrize("case,algo", sorted(GOLDEN))
def test_golden(case, algo):
    assert digests(case, algo) == GOLDEN[(case, algo)]


@pytest.mark.parametrize("case,algo", sorted(GOLDEN_TWICE))
def test_golden_with_the_initial_population_clustered_twice(case, algo):
    got = digests(case, algo, surprise_initial_update="twice", moea_breeding="tournament")
    assert got == GOLDEN_TWICE[(case, algo)]


@pytest.mark.parametrize("case,algo", sorted(GOLDEN_TOURNAMENT))
def test_golden_with_tournament_breeding(case, algo):
    assert digests(case, algo, moea_breeding="tournament") == GOLDEN_TOURNAMENT[(case, algo)]


#: Values other than the defaults for every field ``inert_fields`` lists, valid for the small case.
INERT_VALUES = {"k_ss": 4, "n_ss": 1, "history": 3, "kmeans_max_iter": 7, "surprise_clusters": "births",
                "surprise_rescore": "birth", "empty_cluster_prediction": "hold", "surprise_predict_from": "newest",
                "surprise_initial_update": "twice", "moea": "nsga3", "moea_tie_break": "oldest",
                "nsga3_partitions": 5, "moea_breeding": "tournament"}


@pytest.mark.parametrize("algo", ["ns", "ss", "ns-lc"])
def test_inert_fields_leave_the_runs_bit_identical(algo):
    """What ``inert_fields`` claims (an experiment store resumes across a change of such a field's default):
    setting every field it lists for an algorithm to another value reproduces the golden digests."""
    inert = apply_overrides(defaults_for("medium", algo), CASES["small"][0]).inert_fields()
    assert set(inert) <= set(INERT_VALUES) and inert
    refused = {"moea"} if algo not in MULTI_OBJECTIVE else set()  # NSGA-III is refused for one score
    assert digests("small", algo, **{k: INERT_VALUES[k] for k in inert - refused}) == GOLDEN[("small", algo)]


def test_golden_table_complete():
    assert set(GOLDEN) == {(c, a) for c in CASES for a in ALGORITHMS}


if __name__ == "__main__":
    for case in CASES:
        for algo in ALGORITHMS:
            print(f"    {(case, algo)!r}: {digests(case, algo)!r},")


# ------------------------------------------------------------------ exactness of the faster building blocks
def test_squared_distances_bitwise_equal_to_einsum():
    from ss_taichi.evo.novelty import squared_distances

    rng = np.random.default_rng(0)
    for d in (1, 2, 3):
        for scale in (1e-3, 1.0, 300.0):
            a = rng.uniform(-1, 1, (57, d)) * scale
            b = rng.uniform(-1, 1, (41, d)) * scale
            diff = a[:, None, :] - b[None, :, :]
            ref = np.einsum("nmd,nmd->nm", diff, diff)
            assert squared_distances(a, b).tobytes() == ref.tobytes()


def test_remove_worst_matches_population_order_argmin():
    """The slot-wide victim search (stamps break ties) picks what argmin over ``order`` picks."""
    p = apply_overrides(defaults_for("medium", "os"), CASES["small"][0])
    d = LockstepRuns(p, WeightHashEvaluator(goal=(299.0, 1.0), radius=0.5), root_seed=2, n_runs=1)
    d.run(max_rounds=40)
    run = d.runs[0]
    rng = np.random.default_rng(1)
    for _ in range(30):
        run.fitness[run.order] = rng.integers(0, 3, len(run.order)).astype(float)  # many ties
        order = np.asarray(run.order)
        expect = int(order[np.argmin(run.fitness[order] / run.sp_size[run.spid[order]])])
        run.remove_worst()
        assert expect not in run.order and run.genomes[expect] is None
        run.take_slot(run.seed.copy())  # refill (appended last, like a newborn)
        run.join(run.order[-1], run.species[0])


def _lc_reference(q, qd, refs, rd, n, count="not_better"):
    """Local competition from the full distance matrix (the code before the candidate-only path)."""
    from ss_taichi.evo.local_competition import lc_counts
    from ss_taichi.evo.novelty import pairwise_distance

    rd, qd = np.asarray(rd)[None, :], np.asarray(qd)[:, None]
    flags = (rd < qd) if count == "not_better" else (rd > qd) & np.isfinite(rd)
    return lc_counts(pairwise_distance(q, refs), flags, n, count)


@pytest.mark.parametrize("count", ["not_better", "worse"])
def test_local_competition_candidates_match_full_matrix(count):
    """Square roots only at the candidates: the same counts as the full matrix, with ties, NaNs and distinct
    squared distances whose square roots are equal."""
    from ss_taichi.evo.local_competition import local_competition

    rng = np.random.default_rng(5)
    for trial in range(600):
        q, m, n = int(rng.integers(1, 12)), int(rng.integers(1, 30)), int(rng.integers(1, 10))
        if trial % 3 == 0:  # many exact ties
            qs, rs = rng.integers(0, 4, (q, 2)).astype(float), rng.integers(0, 4, (m, 2)).astype(float)
        elif trial % 3 == 1:
            qs, rs = rng.uniform(0, 300, (q, 2)), rng.uniform(0, 300, (m, 2))
            if rng.random() < 0.3:
                rs[rng.integers(0, m)] = np.nan
        else:  # squared distances 1 + k 2^-52 (k = 0..5): distinct, but pairs share a square root
            qs = np.zeros((q, 2))
            rs = np.stack([np.ones(m), np.sqrt(rng.integers(0, 6, m)) * 2.0**-26], axis=1)
        qd, rd = rng.integers(0, 4, q).astype(float), rng.integers(0, 4, m).astype(float)
        rd[rng.random(m) < 0.1] = np.nan
        got = local_competition(qs, -qd, rs, -rd, n, count=count)  # qualities: minus the goal distances
        assert got.tobytes() == _lc_reference(qs, qd, rs, rd, n, count).tobytes()


@pytest.mark.parametrize("count", ["not_better", "worse"])
def test_local_competition_singles_match_per_run(count):
    """The padded all-runs path for one offspring per run counts what the per-run path counts."""
    from ss_taichi.evo.local_competition import LocalCompetition
    from ss_taichi.evo.scorers import MultiObjectiveScorer, NoveltyScorer, ScoreBatch

    rng = np.random.default_rng(3)
    for trial in range(200):
        sc = MultiObjectiveScorer(("novelty", "local_competition"), novelty=NoveltyScorer(3),
                                  lc=LocalCompetition(int(rng.integers(1, 8)), bool(trial % 2), count=count))
        states = [sc.new_state(20) for _ in range(int(rng.integers(2, 6)))]
        batches = []
        for st in states:
            c = int(rng.integers(1, 20))
            pop = rng.integers(0, 4, (c, 2)).astype(float)
            pop[rng.random(c) < 0.3] = np.inf  # free slots
            for _ in range(int(rng.integers(0, 6))):
                st.novelty.archive._append(rng.integers(0, 4, 2).astype(float),
                                           float(rng.integers(0, 4)) if rng.random() < 0.8 else np.nan)
            batches.append(ScoreBatch(np.array([0]), rng.integers(0, 4, (1, 2)).astype(float),
                                      np.array([float(rng.integers(0, 4))]), pop,
                                      rng.integers(0, 4, c).astype(float)))
        assert sc._local_competition_singles(states, batches) is not None
        got = sc._local_competition(states, batches)
        for j, g in enumerate(got):
            assert g.tobytes() == sc._local_competition(states[j: j + 1], batches[j: j + 1])[0].tobytes()
