"""The compiled novelty scores (evo/novelty_compiled.py; a grid since the fourth pass) against the reference (one
SciPy k-d tree per run), on maze-like behaviours: 50 runs x 250 end points bunched at a few traps, against population and archive, k = 15.

    python docs/prototypes/knn_sweep.py [--runs 50] [--repeats 5]

Prints the milliseconds per re-scoring of all runs for both and checks that they agree bit for bit
(BENCHMARKS.md, "Issue 18, third pass").
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ss_taichi.evo import novelty, novelty_compiled


def maze_like(rng: np.random.Generator, n: int) -> np.ndarray:
    traps = rng.uniform(0.0, 300.0, (8, 2))
    points = traps[rng.integers(0, 8, n)]
    spread = rng.random(n) < 0.7
    points[spread] += rng.normal(0.0, 3.0, (int(spread.sum()), 2))
    return points


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=50)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    queries = [maze_like(rng, 250) for _ in range(args.runs)]
    refs = [np.concatenate([rng.uniform(0, 300, (int(rng.integers(0, 120)), 2)), q]) for q in queries]
    got = novelty_compiled.knn_means_many(queries, refs, 15)  # compiles (or loads the cache) first
    want = novelty.knn_means_many(queries, refs, 15)
    assert all(np.array_equal(a, b) for a, b in zip(got, want)), "the compiled scores differ from the reference"
    for _ in range(args.repeats):
        t = time.perf_counter()
        novelty.knn_means_many(queries, refs, 15)
        reference = time.perf_counter() - t
        t = time.perf_counter()
        novelty_compiled.knn_means_many(queries, refs, 15)
        compiled = time.perf_counter() - t
        print(f"reference {reference * 1e3:.1f} ms, compiled {compiled * 1e3:.1f} ms, ratio {reference / compiled:.1f}")


if __name__ == "__main__":
    main()
