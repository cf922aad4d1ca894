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
# Regenerated again 2026-12-24 when outputs_recurrent=False became the default (decision 48): every row changed; with
# outputs_recurrent=True all 39 earlier digests were reproduced bit for bit (GOLDEN_OUTPUTS_RECURRENT keeps 13).
GOLDEN: dict[tuple[str, str], list[tuple]] = {
    ('small', 'os'): [(360, 69, 18, 'd4baeb583473307933a4'), (360, 248, 20, '269330210cb4c353d3ca'), (360, 54, 16, '9683e707a7d52e933f2f')],
    ('small', 'rs'): [(360, None, 17, '25f15354236896160885'), (360, None, 18, '123b24894388aaf67f79'), (360, None, 19, 'a139a12abdb44cc31b6b')],
    ('small', 'ns'): [(360, None, 16, '3dbe38393afa34746cc9'), (360, None, 16, 'ee2f324be88a22946fe7'), (360, None, 17, 'c62784ef38c33dd4ad68')],
    ('small', 'ss'): [(360, None, 18, '4eba83a2f38001489101'), (360, None, 18, 'a5eaca35f12aa4b2f688'), (360, None, 16, 'ebc79e1defb00d3a512f')],
    ('small', 'ss-r'): [(360, None, 16, 'ae45b95b09fcdcfb56ff'), (360, None, 18, '8743bb65516dac52a67a'), (282, 282, 14, '652651a3716c2c7e1d2f')],
    ('small', 'ss-np'): [(360, None, 18, '8ea331a3612e643831c3'), (360, None, 17, 'c7022223cb17955aecd0'), (360, None, 16, '17f49a988cb988c5e061')],
    ('small', 'nss'): [(360, None, 18, '566244fbeb600310bde3'), (48, 48, 1, '38201cc60a888f293d34'), (156, 156, 9, 'a72636e760b0ba522c4a')],
    ('full', 'os'): [(750, None, 16, '6ca1cedd371491ffcfac'), (750, 716, 17, 'd9d05d100005b31ca112')],
    ('full', 'rs'): [(750, None, 17, 'c4251237e6fcb0edd808'), (750, None, 19, '6271c19464f122ed8aa8')],
    ('full', 'ns'): [(750, None, 15, '377c411cfbf1793e3489'), (750, None, 17, 'b1378e2c470006806803')],
    ('full', 'ss'): [(750, None, 18, '7088249d3d667a65dd49'), (750, None, 16, 'd7b56184a3c9876f3fe7')],
    ('full', 'ss-r'): [(750, None, 16, 'e4d4729e1f91c1099a0e'), (750, None, 18, '14c5fbc23a31e97f9eab')],
    ('full', 'ss-np'): [(750, None, 18, 'a2f03437b1c244e30934'), (750, None, 17, 'bd0e84c5399f46e65cc9')],
    ('full', 'nss'): [(750, None, 14, '360c6fa0d05a13800f69'), (750, None, 19, '5263ba9a2f4b3b647124')],
    ('batch', 'os'): [(240, 218, 10, '6233f323b6522bc152ef'), (240, None, 9, 'a4ae1e7a03bbd4c1ad90')],
    ('batch', 'rs'): [(240, None, 9, '3b08f847c44af2dc0a51'), (240, None, 6, '499e085d80ac7707f9c1')],
    ('batch', 'ns'): [(240, None, 11, 'f89cbd2d5a835b2fe477'), (240, None, 14, '827d52cc558b6f896b65')],
    ('batch', 'ss'): [(240, None, 11, 'd0d05e1f1e9de988f0e2'), (240, None, 9, 'fce909fa024a52b26d43')],
    ('batch', 'ss-r'): [(240, None, 13, '831ee0deae965f5554e1'), (240, None, 10, 'b1637611c5b7b4a7e5ba')],
    ('batch', 'ss-np'): [(240, None, 12, '455685e8f8070b495f20'), (240, None, 9, 'c925211498d62b305308')],
    ('batch', 'nss'): [(240, None, 11, 'baf8b51f32c25981da3b'), (240, None, 9, '5f6f950f6bf410267c2d')],
    # multi-objective algorithms (issue 4)
    ('small', 'ns-ss'): [(360, None, 16, '246ec46663712800e29c'), (360, None, 12, '3316b5a6be54b042d632'), (86, 86, 3, '5d23e6b3edcec79b1492')],
    ('small', 'ns-lc'): [(129, 129, 7, '70caa0af967000e33baf'), (360, None, 15, '04b518036af69ffdbacb'), (360, None, 19, '333349f5c9cae98cf386')],
    ('small', 'ss-lc'): [(233, 233, 7, '5ab78bb4d84fb893add5'), (37, 37, 2, '51d85b27b4c3e0ff3e84'), (360, None, 7, 'b1f9af0c3d1c0ebb04fd')],
    ('small', 'nss-lc'): [(36, 36, 1, '3b2dc8a77fc6bdc2da6d'), (360, None, 13, '26aa14f7d20dba395dea'), (360, None, 13, 'b360751b6567daa9637e')],
    ('small', 'ns-ss-lc'): [(95, 95, 5, '19d9d6f25494084a6b16'), (130, 130, 5, '31c3da9d1055e0700806'), (129, 129, 4, '62af8c073ea91b209151')],
    ('small', 'ssa-lc'): [(129, 129, 6, '68c601ba1e13db6079c2'), (360, None, 10, '24d725a2e592b5a7ff03'), (151, 151, 8, 'bd8007861c08b1704f83')],
    ('full', 'ns-ss'): [(750, None, 17, '833f603d26ac40ec6124'), (750, None, 18, 'ba6c16e8edfdc0f158a2')],
    ('full', 'ns-lc'): [(750, None, 16, 'eb86139d93df6eefbb65'), (750, None, 15, '8439286a2b55ccb5f8e6')],
    ('full', 'ss-lc'): [(750, None, 16, 'f168c786bbf93403b7cd'), (750, None, 19, '798df484c9807e64121d')],
    ('full', 'nss-lc'): [(750, None, 18, '0b8528783f98ed991cc2'), (750, None, 15, '203a156cde25f3de4a8e')],
    ('full', 'ns-ss-lc'): [(750, None, 18, '06ecfb9ab8fcf05760b3'), (750, None, 16, 'cb09552abb1357883377')],
    ('full', 'ssa-lc'): [(750, None, 16, '619f71baa684741cc16b'), (750, None, 17, 'bb7ad6dd14ccf7f136ce')],
    ('batch', 'ns-ss'): [(240, None, 8, 'c42e11d5c426cb63860f'), (240, None, 9, 'be48b9285dfae1cf3248')],
    ('batch', 'ns-lc'): [(240, None, 7, '8c11b774a3985ba235fd'), (240, None, 9, '1832b51c41e8a7ef0cec')],
    ('batch', 'ss-lc'): [(240, None, 9, 'ce5af2a466a64ab3541c'), (240, None, 8, 'e5c461f454aa3cf03f2a')],
    ('batch', 'nss-lc'): [(240, None, 7, '37ea9194700b785d882c'), (240, None, 8, '7b48ba5421d0cf58294f')],
    ('batch', 'ns-ss-lc'): [(240, None, 10, 'a6616f37386176cf3bb5'), (240, None, 9, '070a0dc0da9988610fdc')],
    ('batch', 'ssa-lc'): [(240, None, 9, 'f7d116722459bbd8a4db'), (240, None, 8, 'c1745c14bf9b22361c1a')],
}


#: The 'small' rows of the table before 2026-12-24 (decision 48), which outputs_recurrent=True (the behaviour until
#: then) keeps bit for bit; every row of every algorithm changed with the default.
GOLDEN_OUTPUTS_RECURRENT: dict[tuple[str, str], list[tuple]] = {
    ('small', 'os'): [(360, 86, 17, 'e84b64c52905351ce195'), (360, 98, 17, 'ce5e85733069f6200043'), (360, 88, 17, '56730141f2d8c27aee49')],
    ('small', 'rs'): [(360, None, 14, 'd95f169b21522a61ebc2'), (360, None, 16, 'f6cd1b60b0c8b28a2e20'), (360, None, 18, '050ba9c75f8c22193740')],
    ('small', 'ns'): [(80, 80, 3, 'e41f06d3e9479f4a8c9a'), (52, 52, 1, 'a4bf1cfed5d776d810db'), (360, None, 16, '58f45bd319a24195fd19')],
    ('small', 'ss'): [(35, 35, 1, 'b44cf7911efdc7de05ae'), (360, None, 16, '412a94d3f49a2fbb6b3b'), (360, None, 16, '394adc29be4f04f5fc93')],
    ('small', 'ss-r'): [(360, None, 19, '3e351d26818255270c51'), (360, None, 22, 'af36b9ff8cef3ecc1ddc'), (360, None, 15, '9ccf190f47520bce90cc')],
    ('small', 'ss-np'): [(360, None, 17, '36af2b558379216f7c0f'), (360, None, 17, 'd7c45c9b008129a497b7'), (360, None, 16, '1d8cfbd5995073e5d79c')],
    ('small', 'nss'): [(360, None, 15, '070329248d0a445c83aa'), (344, 344, 18, '23d961cad857a7807364'), (360, None, 16, 'b8a099e05b1044cf1509')],
    ('small', 'ns-ss'): [(360, None, 16, 'fe5a9dd5fd231d2ee6e5'), (221, 221, 8, 'dddf2130f8784c0eb806'), (161, 161, 3, 'dc02f406395a2ba6a7a7')],
    ('small', 'ns-lc'): [(360, None, 14, 'fc7db2c3d9d4637b025d'), (251, 251, 10, '149dda985d717ce887a3'), (360, None, 13, '4a562394d3fa3a85550d')],
    ('small', 'ss-lc'): [(68, 68, 2, 'a3804ddcdb63f3c76cc0'), (204, 204, 8, 'f8cca7e95194f02c058c'), (44, 44, 1, 'd9cac125e0a81977fb3f')],
    ('small', 'nss-lc'): [(36, 36, 1, '3b2dc8a77fc6bdc2da6d'), (174, 174, 7, '53c829934a47481d264b'), (33, 33, 1, '2e6d28a79bd8973779d0')],
    ('small', 'ns-ss-lc'): [(73, 73, 3, 'edee22835e3b168b938d'), (360, None, 15, 'b42c3345fc148227e752'), (360, None, 14, '1ba6a2477906a6389a2d')],
    ('small', 'ssa-lc'): [(68, 68, 3, 'cadd40281547a192d186'), (360, None, 8, '97515fb797732619c294'), (360, None, 7, 'a865b61df5512da3d764')],
}


#: The add-link rule of the tables recorded before 2026-12-24 (decision 48).
OUTPUTS_RECURRENT = {"neat.outputs_recurrent": True}


#: Digests of the table before 2026-12-20, which surprise_initial_update="twice" (the behaviour until then) keeps;
#: recorded with tournament breeding, which the multi-objective rows pin (moea_breeding="tournament", decision 30),
#: and with outputs_recurrent=True (decision 48).
GOLDEN_TWICE: dict[tuple[str, str], list[tuple]] = {
    ('small', 'ss'): [(140, 140, 6, 'bab662c14c4c61ea89ea'), (360, None, 16, '05f63981df491bc6ffca'), (360, None, 17, '0a61a38508648ae65b15')],
    ('small', 'nss'): [(360, None, 16, '326d82c0a1129a35c8d1'), (360, None, 17, '38b647ac7283ff0de37f'), (311, 311, 17, 'a43051e0a0397b1d09e8')],
    ('small', 'ss-lc'): [(360, None, 13, '39306956c28333beb203'), (360, None, 3, '85652b48221d4ed20031'), (360, None, 14, '0f001d97dc14b1534e32')],
    ('batch', 'ns-ss'): [(240, None, 5, '62059e005f852531507b'), (240, None, 12, '201922d640db4268c3ba')],
}


#: Digests of the multi-objective rows before 2026-12-20 (decision 30), which moea_breeding="tournament" (the
#: behaviour until then) keeps, with outputs_recurrent=True (decision 48).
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
    got = digests(case, algo, surprise_initial_update="twice", moea_breeding="tournament", **OUTPUTS_RECURRENT)
    assert got == GOLDEN_TWICE[(case, algo)]


@pytest.mark.parametrize("case,algo", sorted(GOLDEN_TOURNAMENT))
def test_golden_with_tournament_breeding(case, algo):
    assert digests(case, algo, moea_breeding="tournament", **OUTPUTS_RECURRENT) == GOLDEN_TOURNAMENT[(case, algo)]


@pytest.mark.parametrize("case,algo", sorted(GOLDEN_OUTPUTS_RECURRENT))
def test_golden_with_the_outputs_recurrent_rule(case, algo):
    assert digests(case, algo, **OUTPUTS_RECURRENT) == GOLDEN_OUTPUTS_RECURRENT[(case, algo)]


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
