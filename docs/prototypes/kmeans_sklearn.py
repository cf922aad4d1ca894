"""The surprise model's k-means: ours (ss_taichi.evo.surprise.kmeans) or scikit-learn's KMeans? The measurement
behind docs/architecture.md, "The surprise model's k-means".

Each generation boundary of a surprise-search run clusters the P = 250 behaviours of the generation into k_SS
clusters (200 on medium, 100 on hard, Table A.2), seeded with the previous generation's centroids. This script
feeds both implementations the same generations, one after another, each seeded with *our* previous centroids
(scikit-learn: ``KMeans(init=previous, n_init=1, max_iter=100, algorithm="lloyd")``), and prints per update the
milliseconds each takes, how many clusters each leaves empty, and in how many updates they agree.

Behaviours: ``--store DIR`` takes the final positions of one stored run (``--cell``, ``--run``) of an experiment
store; without it, a seeded stand-in (positions bunched along a few random walls of a 200 x 200 box, as a maze
search's are).

Run: ``python docs/prototypes/kmeans_sklearn.py [--store runs/issue19_steps --cell maze/hard/ns/episode_steps=400]``
(one thread; a few seconds).
"""

from __future__ import annotations

import argparse
import io
import os
import sqlite3
import time
import warnings
import zlib

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one thread for both (scikit-learn's Lloyd is OpenMP-parallel)

import numpy as np  # noqa: E402
from sklearn.cluster import KMeans  # noqa: E402

from ss_taichi.evo.surprise import kmeans  # noqa: E402


def stored_positions(store: str, cell: str, run: int) -> np.ndarray:
    with sqlite3.connect(os.path.join(store, "results.sqlite")) as con:
        fmt, data = con.execute("SELECT format, data FROM arrays WHERE cell = ? AND name = 'positions' AND "
                                "run_index = ?", (cell, run)).fetchone()
    raw = zlib.decompress(data) if "zlib" in fmt else data
    return np.asarray(np.load(io.BytesIO(raw)), np.float64).reshape(-1, 2)


def stand_in_positions(n: int, rng: np.random.Generator) -> np.ndarray:
    walls = rng.uniform(0, 200, (12, 2, 2))
    which = rng.integers(0, len(walls), n)
    t = rng.uniform(0, 1, (n, 1))
    return walls[which, 0] + t * (walls[which, 1] - walls[which, 0]) + rng.normal(0, 2.0, (n, 2))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--store", help="experiment directory holding results.sqlite (default: a seeded stand-in)")
    ap.add_argument("--cell", default="maze/hard/ns/episode_steps=400")
    ap.add_argument("--run", type=int, default=0)
    ap.add_argument("--population", type=int, default=250)
    ap.add_argument("--generations", type=int, default=20)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    p = args.population
    pos = (stored_positions(args.store, args.cell, args.run) if args.store
           else stand_in_positions(p * args.generations, rng))
    gens = [pos[i:i + p] for i in range(0, min(len(pos), args.generations * p), p) if len(pos[i:i + p]) == p]
    for k in (200, 100):
        ours_s = sk_s = 0.0
        empty_ours = empty_sk = agree = 0
        previous = None
        for g in gens:
            start = time.perf_counter()
            centroids, labels = kmeans(g, k, rng, init=previous, max_iter=100)
            ours_s += time.perf_counter() - start
            init = previous if previous is not None else g[rng.choice(len(g), k, replace=False)]
            start = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # scikit-learn warns about the explicit init with n_init=1
                fitted = KMeans(n_clusters=k, init=init, n_init=1, max_iter=100, algorithm="lloyd").fit(g)
            sk_s += time.perf_counter() - start
            empty_ours += int((np.bincount(labels, minlength=k) == 0).sum())
            empty_sk += int((np.bincount(fitted.labels_, minlength=k) == 0).sum())
            agree += int(np.allclose(np.sort(centroids, axis=0), np.sort(fitted.cluster_centers_, axis=0)))
            previous = centroids
        n = len(gens)
        print(f"k = {k}: {n} generations of {p}; ours {ours_s / n * 1e3:.2f} ms per update, scikit-learn "
              f"{sk_s / n * 1e3:.2f} ms; empty clusters per update: ours {empty_ours / n:.1f}, scikit-learn "
              f"{empty_sk / n:.1f}; the same centroids in {agree} of {n} updates")


if __name__ == "__main__":
    main()
