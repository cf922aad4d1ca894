"""Golden results of seeded lock-stepped runs, recorded from the code before the performance work.

Optimisations of :mod:`ss_taichi.evo` must leave every run bit-identical: these digests cover each run's
evaluation count, first solution, champion, per-generation log, every evaluated position, and the final
population (genomes, fitness, species, threshold, archive). Regenerate ONLY for an intended change of results:
``python tests/test_evo_golden.py`` prints the table.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from ss_taichi.evo.algorithms import ALGORITHMS, apply_overrides, defaults_for
from ss_taichi.evo.lockstep import LockstepRuns, WeightHashEvaluator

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
        m.update(repr((g.births, g.evaluations, g.best_distance, g.population_best_distance, g.mean_score,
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


def digests(case: str, algo: str) -> list[tuple]:
    over, ev, seed, n = CASES[case]
    p = apply_overrides(defaults_for("medium", algo), over)
    d = LockstepRuns(p, WeightHashEvaluator(**ev), root_seed=seed, n_runs=n)
    d.run()
    return [run_digest(r) for r in d.runs]


GOLDEN: dict[tuple[str, str], list[tuple]] = {
    ('small', 'os'): [(360, 86, 17, 'e84b64c52905351ce195'), (360, 98, 17, 'ce5e85733069f6200043'), (360, 88, 17, '56730141f2d8c27aee49')],
    ('small', 'rs'): [(360, None, 14, 'd95f169b21522a61ebc2'), (360, None, 16, 'f6cd1b60b0c8b28a2e20'), (360, None, 18, '050ba9c75f8c22193740')],
    ('small', 'ns'): [(80, 80, 3, 'e41f06d3e9479f4a8c9a'), (52, 52, 1, 'a4bf1cfed5d776d810db'), (360, None, 16, '58f45bd319a24195fd19')],
    ('small', 'ss'): [(287, 287, 14, '7966cf974a12ccef57dd'), (360, None, 19, '34e07882b2b99d977e90'), (360, None, 19, 'd48f02ef75929aa8c290')],
    ('small', 'ss-r'): [(360, None, 16, '57fafc654d6f11514451'), (360, None, 16, '80d223716ad6b559bbc2'), (360, None, 20, '22af5801be93cc02796d')],
    ('small', 'ss-np'): [(360, None, 17, '4023b5a7d77d6dc43e31'), (360, None, 17, 'c63bedd08de529fcc6d4'), (360, None, 16, 'dc0748880a5826c9bed1')],
    ('small', 'nss'): [(360, None, 16, 'bf2ba4528a7210a0d3ef'), (89, 89, 4, '52158a673ea93d902994'), (360, None, 17, '12352b5e487a280816b6')],
    ('full', 'os'): [(750, None, 19, 'ecea9b3d866d4d722f1b'), (750, None, 14, '8a77c8d7cd43b55250be')],
    ('full', 'rs'): [(750, None, 17, '682410f2132c383455f6'), (750, None, 18, '13b7113501ef70d89c14')],
    ('full', 'ns'): [(750, None, 15, '2f54152df8d0a1253835'), (750, None, 18, '33a7ffb0cf6d47aa3ac1')],
    ('full', 'ss'): [(750, None, 15, '50d6f530d34d744d3a16'), (750, None, 16, '574d82d7ae68b44f7862')],
    ('full', 'ss-r'): [(750, None, 19, '5f0cbee1b8fe3967621f'), (750, None, 19, '4fd66d806620de8346fe')],
    ('full', 'ss-np'): [(750, None, 16, 'b6cc27b9006ce3d7c3f1'), (750, None, 20, '5676d4a710a5dc5ffcfe')],
    ('full', 'nss'): [(750, None, 15, '8c2156cb6e603019e030'), (750, None, 18, '108d05a1d6733bb8253e')],
    ('batch', 'os'): [(240, 156, 5, '0ab5e9e0c5b1411fcf22'), (240, 206, 6, '299fa8bbe3b18979b072')],
    ('batch', 'rs'): [(240, None, 6, '0ee0a7dd7d73af8f1466'), (240, None, 6, 'e80e8314d278e0b078c9')],
    ('batch', 'ns'): [(240, None, 10, '46f100775619ed0f3081'), (240, None, 9, '9424ddea1f7aacdbd597')],
    ('batch', 'ss'): [(240, None, 10, '4191edf89cf601e3ec76'), (240, None, 8, '536b715d06a15c8d2722')],
    ('batch', 'ss-r'): [(240, None, 6, 'cdf254f88a66449d9ee4'), (240, None, 7, '99cb404ef38259b0af02')],
    ('batch', 'ss-np'): [(240, None, 11, '3f011b840d80b9be82c5'), (240, None, 7, 'c2cc9a9a8c634e260817')],
    ('batch', 'nss'): [(240, None, 10, '860c70eb2ef875e0d75b'), (240, None, 11, '238a31e878dec4e51cf8')],
    # multi-objective algorithms (issue 4): recorded when they were added
    ('small', 'ns-ss'): [(239, 239, 14, '58eda4459863e848200c'), (360, None, 20, '35078eb3a39e5b24ecdc'), (360, None, 15, '19ab0f52e0e56b649ab7')],
    ('small', 'ns-lc'): [(277, 277, 17, 'cf503f5c621dc41da3c3'), (133, 133, 3, '2a75bec4a08210751290'), (360, None, 15, '205d79015b16f3e7dc42')],
    ('small', 'ss-lc'): [(360, None, 13, '66a753d6f46ea308da0d'), (135, 135, 4, '3b03898909b591ef4a3a'), (130, 130, 3, '69ee0d0e5fe7e9ce59cb')],
    ('small', 'nss-lc'): [(360, None, 16, '191d49f394498a497488'), (83, 83, 2, 'df4f63a002b977a21df5'), (360, None, 15, '4cd25a2468a08cbcbfe8')],
    ('small', 'ns-ss-lc'): [(360, None, 18, '9e95f61e3a90366ab840'), (360, None, 17, '4183e17ca8c308242bbd'), (360, None, 19, '3c4e8a905cfb905590fe')],
    ('small', 'ssa-lc'): [(360, None, 15, '24b7d170131f86cc68fb'), (67, 67, 3, 'c8e239f0956c27de4fa2'), (204, 204, 3, '007f0931fc1b93b66344')],
    ('full', 'ns-ss'): [(750, None, 20, 'cd4a23235977b581c4e6'), (750, None, 16, '461b5b66d0eb1b87736e')],
    ('full', 'ns-lc'): [(750, None, 16, '6ad38a2a88e2a1dd7381'), (750, None, 14, '2e76d924fffd13cbb2f6')],
    ('full', 'ss-lc'): [(750, None, 16, 'eb8ad0989352415fe7ed'), (750, None, 15, 'bfae48088fba981009d3')],
    ('full', 'nss-lc'): [(750, None, 15, '2de75022854b2c8ae208'), (750, None, 16, 'f9700d03e81e096da2a7')],
    ('full', 'ns-ss-lc'): [(750, None, 16, 'ed37d76d1944d27b75a2'), (750, None, 16, 'f58561b09ab5adad26a0')],
    ('full', 'ssa-lc'): [(750, None, 16, '496ddc90b38777f195c7'), (750, None, 18, '450c95a7a6111286d932')],
    ('batch', 'ns-ss'): [(240, None, 6, '3d7ddf90a20051312377'), (240, None, 8, '7f6548712156d00e3d9a')],
    ('batch', 'ns-lc'): [(240, None, 5, '530e2536e533bef3eda4'), (240, None, 7, 'a82096a5da9b3652f2c7')],
    ('batch', 'ss-lc'): [(240, None, 4, 'e49a8910c6f1b77c81e4'), (240, None, 12, '364d0b2506edc1fe2f7f')],
    ('batch', 'nss-lc'): [(240, None, 7, 'c980090df6be334c8c23'), (240, None, 9, '2b71ea1ec5881084acf7')],
    ('batch', 'ns-ss-lc'): [(240, None, 10, 'c260fa9986db71303ba5'), (240, None, 7, '61efa8edbcd0b1fe89f1')],
    ('batch', 'ssa-lc'): [(240, None, 6, '851025a319d9b49e874a'), (240, None, 4, 'dfb7489744a9d88640c1')],
}


@pytest.mark.parametrize("case,algo", sorted(GOLDEN))
def test_golden(case, algo):
    assert digests(case, algo) == GOLDEN[(case, algo)]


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
        run._take_slot(run.seed.copy())  # refill (appended last, like a newborn)
        run._join(run.order[-1], run.species[0])


def _lc_reference(q, qd, refs, rd, n):
    """Local competition from the full distance matrix (the code before the candidate-only path)."""
    from ss_taichi.evo.novelty import pairwise_distance
    from ss_taichi.evo.scorers import _lc_counts

    return _lc_counts(pairwise_distance(q, refs), np.asarray(rd)[None, :] < np.asarray(qd)[:, None], n)


def test_local_competition_candidates_match_full_matrix():
    """Square roots only at the candidates: the same counts as the full matrix, with ties, NaNs and distinct
    squared distances whose square roots are equal."""
    from ss_taichi.evo.scorers import local_competition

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
        got = local_competition(qs, qd, rs, rd, n)
        assert got.tobytes() == _lc_reference(qs, qd, rs, rd, n).tobytes()


def test_local_competition_singles_match_per_run():
    """The padded all-runs path for one offspring per run counts what the per-run path counts."""
    from ss_taichi.evo.scorers import LocalCompetition, MultiObjectiveScorer, NoveltyScorer, ScoreBatch

    rng = np.random.default_rng(3)
    for trial in range(200):
        sc = MultiObjectiveScorer(("novelty", "local_competition"), novelty=NoveltyScorer(3),
                                  lc=LocalCompetition(int(rng.integers(1, 8)), bool(trial % 2)))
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
