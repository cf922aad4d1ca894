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
    ('small', 'ns-ss'): [(360, None, 16, '4fe51672dca0d250cf96'), (71, 71, 3, '6cd22dbfc729456c3d58'), (360, None, 18, 'ea998dc9a4c37f732b84')],
    ('small', 'ns-lc'): [(360, None, 13, '5bc5e440369586f6d463'), (360, None, 12, 'f7b918bcc8753a0cbcf3'), (130, 130, 4, 'fde73ea6a4126fff0907')],
    ('small', 'ss-lc'): [(360, None, 7, 'e44bf7d4c62d355103a4'), (206, 206, 4, '860133f45bc3e43e6730'), (51, 51, 1, 'bb103e70323380c27e20')],
    ('small', 'nss-lc'): [(360, None, 14, '5bd3c746555a7265e4c8'), (360, None, 13, '7846b7eaecf661b5ae48'), (360, None, 14, '4e5ca53373bd21028661')],
    ('small', 'ns-ss-lc'): [(123, 123, 2, '8b87667eb9ecfd79bb2a'), (79, 79, 5, 'ba843a4f4a1c2a4ed451'), (31, 31, 1, 'fbcbf7a667b6fb63c916')],
    ('small', 'ssa-lc'): [(360, None, 12, '418a549d3acb00eacda1'), (360, None, 12, '5a9b6f79e5eb8a4cd2c7'), (360, None, 12, '002e52605116dc6827ac')],
    ('full', 'ns-ss'): [(750, None, 15, 'd4680c8a68f6a9d1f7d7'), (750, None, 12, '93c5b3ee8b18e7419f22')],
    ('full', 'ns-lc'): [(750, None, 14, '09d2b4492f1aba563a83'), (750, None, 14, '2f01922894c3cad638ca')],
    ('full', 'ss-lc'): [(750, None, 16, 'b1ccdfe4310902c31fee'), (750, None, 16, 'b77a22b1c18c2ac2af44')],
    ('full', 'nss-lc'): [(750, None, 16, 'edd5777cef3de6195061'), (750, None, 18, 'b98c2b97c50d8842cd1f')],
    ('full', 'ns-ss-lc'): [(750, None, 15, '673431f616ce12194806'), (750, None, 17, '95553a9354cf7ddc3dc1')],
    ('full', 'ssa-lc'): [(750, None, 16, 'fe18d23fca939d0e562e'), (750, None, 18, 'de0cc42480677314d110')],
    ('batch', 'ns-ss'): [(240, None, 8, 'a27b0a86f7de17134414'), (240, None, 7, 'aa77d1475797eee0cfa0')],
    ('batch', 'ns-lc'): [(240, None, 5, 'c6ca02d967d84674e71d'), (240, None, 5, '96c878a49ad428d0157e')],
    ('batch', 'ss-lc'): [(240, None, 5, 'e3b4bccecaecb0dc5bc6'), (240, None, 6, '7472ef8c0f3c0c617e64')],
    ('batch', 'nss-lc'): [(240, None, 6, 'd7d98ed220b67a3bcc11'), (240, None, 4, '572a235265637e8cc29d')],
    ('batch', 'ns-ss-lc'): [(240, None, 8, '71d29a44f5a53f938d18'), (240, None, 12, '4eceaf935923f46667fb')],
    ('batch', 'ssa-lc'): [(240, None, 7, '66739ca6d694e388a556'), (240, None, 9, '703278dc69a6541f6d68')],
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
