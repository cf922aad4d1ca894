"""The compiled novelty k-nearest-neighbour means against the reference (SciPy's k-d tree, the dense path and the
padded one-query-per-run path), and the reference's sums against a sort, whatever NumPy's partition order."""

from __future__ import annotations

import numpy as np
import pytest

from ss_taichi.evo import novelty_compiled
from ss_taichi.evo.novelty import KD_TREE_ABOVE, knn_mean, knn_means_many


def _maze_like(rng: np.random.Generator, n: int) -> np.ndarray:
    """End points bunched at a few traps (many exact duplicates), the rest spread, like a maze population."""
    traps = rng.uniform(0.0, 300.0, (int(rng.integers(1, 8)), 2))
    points = traps[rng.integers(0, len(traps), n)]
    spread = rng.random(n) < rng.uniform(0.1, 0.9)
    points[spread] += rng.normal(0.0, rng.uniform(0.5, 40.0), (int(spread.sum()), 2))
    return points


def _cases(seed: int, n_runs: int):
    rng = np.random.default_rng(seed)
    queries, refs = [], []
    for j in range(n_runs):
        pop = _maze_like(rng, int(rng.integers(1, 260)))
        archive = _maze_like(rng, int(rng.integers(0, 150))) if j % 4 else np.zeros((0, 2))
        if j % 5 == 0:
            pop = np.round(pop)  # exact ties in x and in distance
        queries.append(pop)
        refs.append(np.concatenate([archive, pop]))
    return queries, refs


@pytest.mark.parametrize("k", [1, 3, 15])
def test_compiled_knn_means_are_the_references_bit_for_bit(k):
    queries, refs = _cases(seed=k, n_runs=60)
    assert any(len(q) * len(r) > KD_TREE_ABOVE for q, r in zip(queries, refs))  # the k-d tree's cases
    assert any(len(q) * len(r) <= KD_TREE_ABOVE for q, r in zip(queries, refs))  # and the dense path's
    got = novelty_compiled.knn_means_many(queries, refs, k)
    want = knn_means_many(queries, refs, k)
    for j, (a, b) in enumerate(zip(got, want)):
        assert a.shape == b.shape and a.dtype == np.float64
        assert np.array_equal(a, b), f"run {j}: max difference {np.abs(a - b).max()}"
    # one newborn per run: the reference's padded batch, its own knn_mean per run and the compiled call agree
    rng = np.random.default_rng(k)
    singles = [q[rng.integers(0, len(q)):][:1] for q in queries]
    batched = knn_means_many(singles, refs, k)
    for j, (a, b, c) in enumerate(zip(batched, novelty_compiled.knn_means_many(singles, refs, k),
                                      (knn_mean(q, r, k) for q, r in zip(singles, refs)))):
        assert a.shape == (1,) and np.array_equal(a, b) and np.array_equal(a, c), f"run {j}"


def test_the_reference_sums_the_k_nearest_in_increasing_order():
    """The mean of the k nearest is the pairwise sum of their sorted distances, on any CPU (np.partition leaves
    them in an order that depends on its SIMD code, and the last bit of a sum on that order)."""
    rng = np.random.default_rng(5)
    for _ in range(50):
        q, r = _maze_like(rng, 3), _maze_like(rng, 200)
        d = np.sqrt(((q[:, None, :] - r[None, :, :]) ** 2).sum(axis=2))
        want = np.add.reduce(np.sort(d, axis=1)[:, :15], axis=1) / 15
        assert np.array_equal(knn_mean(q, r, 15), want)
        assert np.array_equal(np.concatenate(knn_means_many(list(q[:, None, :]), [r, r, r], 15)), want)


def test_the_grid_finds_the_k_nearest_when_references_are_fewer_or_far_apart():
    rng = np.random.default_rng(9)
    queries = rng.uniform(0, 1, (300, 2))
    refs = [np.concatenate([queries, [[1e6, -1e6]]]), queries[:5]]  # an outlier; fewer references than k
    got = novelty_compiled.knn_means_many([queries, queries[:5]], refs, 15)
    assert np.array_equal(got[0], knn_mean(queries, refs[0], 15))
    assert np.array_equal(got[1], knn_mean(queries[:5], refs[1], 15))
    # the hand case: a query among references at distances 0, 3, 4 and 5 (k = 3 -> mean of 0, 3, 4)
    line = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 4.0], [-3.0, -4.0]])
    many = np.tile(line, (6000, 1))  # q * m above the k-d tree threshold
    out = novelty_compiled.knn_means_many([line[:1].repeat(5, 0)], [many], 3)[0]
    assert np.array_equal(out, np.zeros(5))  # 6000 copies of the query itself
    spread = np.concatenate([line, rng.uniform(100, 200, (6000, 2))])
    out = novelty_compiled.knn_means_many([np.zeros((5, 2))], [spread], 3)[0]
    assert np.allclose(out, 7.0 / 3.0)


def test_other_metrics_and_dimensions_take_the_reference():
    rng = np.random.default_rng(2)
    q, r = rng.normal(size=(200, 2)), rng.normal(size=(300, 2))
    assert np.array_equal(novelty_compiled.knn_means_many([q], [r], 15, "mean_abs")[0], knn_mean(q, r, 15, "mean_abs"))
    q3, r3 = rng.normal(size=(200, 3)), rng.normal(size=(300, 3))
    assert np.array_equal(novelty_compiled.knn_means_many([q3], [r3], 15)[0], knn_mean(q3, r3, 15))
    assert novelty_compiled.knn_means_many([np.zeros((0, 2))], [r], 15)[0].shape == (0,)


def test_a_few_queries_scan_and_many_use_the_grid_to_the_same_means():
    rng = np.random.default_rng(11)
    refs = _maze_like(rng, 400)
    many = refs[:novelty_compiled.BRUTE_FORCE_QUERIES + 1]
    gridded = novelty_compiled.knn_means_many([many], [refs], 15)[0]
    scanned = np.concatenate(novelty_compiled.knn_means_many([q[None] for q in many], [refs] * len(many), 15))
    assert np.array_equal(gridded, scanned) and np.array_equal(gridded, knn_mean(many, refs, 15))


@pytest.mark.parametrize("shape", ["vertical wall", "horizontal wall", "one point", "queries outside", "thin strip"])
def test_the_grid_is_exact_on_degenerate_layouts(shape):
    """End points pressed against one wall (one coordinate shared), all at one point, a strip one cell wide, and
    queries outside the references' box: the grid's cells and ring bounds must still find the k nearest."""
    rng = np.random.default_rng(len(shape))
    n = 400
    refs = rng.uniform(0.0, 200.0, (n, 2))
    queries = refs[:250].copy()
    if shape == "vertical wall":
        refs[:, 0] = 37.25
    elif shape == "horizontal wall":
        refs[:, 1] = 3.5
    elif shape == "one point":
        refs[:] = (10.0, 20.0)
    elif shape == "thin strip":
        refs[:, 1] = 50.0 + 1e-9 * rng.random(n)
    else:
        queries = rng.uniform(-500.0, 700.0, (250, 2))
    if shape != "queries outside":
        queries = np.concatenate([refs[:200], rng.uniform(-50.0, 250.0, (50, 2))])
    for k in (1, 15, n):
        got = novelty_compiled.knn_means_many([queries], [refs], k)[0]
        assert np.array_equal(got, knn_mean(queries, refs, k)), f"k = {k}"
