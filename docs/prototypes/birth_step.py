"""Numba or Taichi for the NEAT birth step? The measurement behind docs/architecture.md, "The birth step".

A birth is a crossover of two parents (genes aligned by innovation, each matching gene from a random parent) and a
weight mutation (a perturbation or replacement of every gene with the maze code's probabilities). This script times

* **Numba**: the engine's compiled operators (ss_taichi.evo.neat_compiled), one call per birth, drawing from the
  run's own NumPy stream (ss_taichi.evo.pcg64) - what a steady-state run does;
* **Taichi**: the same arithmetic in one Taichi kernel over a batch of B births (B = 1: one launch per birth, as a
  steady-state run needs; B = 50: one round of 50 lock-stepped runs), fed uniforms drawn beforehand in NumPy (a
  Taichi kernel cannot draw from a run's NumPy stream), copies in and out included;
* **Numba, batched**: that kernel's arithmetic in one Numba call over the same B births and pre-drawn uniforms.

Run: ``python docs/prototypes/birth_step.py`` (one thread; ~1 minute). Prints microseconds per birth.
``python docs/prototypes/birth_step.py --first-use`` instead times a small run's first births and re-speciations in
a fresh process; with ``--first-use --cold`` after deleting Numba's cache of the engine (the first run after
install).
"""


import dataclasses
import sys
import time
from pathlib import Path

import numba
import numpy as np
import taichi as ti

from ss_taichi.evo import neat_compiled
from ss_taichi.evo.lockstep import LockstepRuns, WeightHashEvaluator
from ss_taichi.evo.neat import Genome, Layout, NeatParams, seed_genome, spawn_genome
from ss_taichi.evo.params import apply_overrides
from ss_taichi.maze.domain import MazeDomain

GENES = 24  # a genome of the first generations (13 genes at the start, a few dozen later)
REPEATS = 4000


def _genome_with(n_genes: int, rng: np.random.Generator) -> Genome:
    base = spawn_genome(seed_genome(Layout()), rng)
    extra = n_genes - len(base)
    innov = np.concatenate([base.innov, np.arange(100, 100 + extra)])
    src = np.concatenate([base.src, rng.integers(1, 12, extra)])
    dst = np.concatenate([base.dst, np.full(extra, 12)])
    w = rng.uniform(-1, 1, n_genes)
    return Genome(innov, src, dst, w, w.copy(), np.ones(n_genes, bool), np.zeros(n_genes, bool), (12,), Layout())


def time_numba(n_genes: int) -> float:
    rng = np.random.default_rng(0)
    mom, dad = _genome_with(n_genes, rng), _genome_with(n_genes, rng)
    params = NeatParams(mutate_add_node_prob=0.0, mutate_add_link_prob=0.0, mutate_link_weights_prob=1.0)
    for _ in range(10):  # compile (or load the cache) outside the timing
        neat_compiled.mutate(neat_compiled.crossover(mom, dad, rng, average=False), None, rng, params)
    began = time.perf_counter()
    for _ in range(REPEATS):
        child = neat_compiled.crossover(mom, dad, rng, average=False)
        neat_compiled.mutate(child, None, rng, params)
    return (time.perf_counter() - began) / REPEATS * 1e6


@ti.kernel
def _births(mom_w: ti.types.ndarray(), dad_w: ti.types.ndarray(), draws: ti.types.ndarray(),
            child_w: ti.types.ndarray(), power: ti.f64):
    # draws[b]: [severe, pick x G, step x G, u x G]
    for b in range(child_w.shape[0]):
        n = child_w.shape[1]
        severe = draws[b, 0] < 0.5
        for i in range(n):
            w = mom_w[b, i] if draws[b, 1 + i] < 0.5 else dad_w[b, i]
            step = -power + 2.0 * power * draws[b, 1 + n + i]
            u = draws[b, 1 + 2 * n + i]
            g, c = 0.0, 0.0
            if severe:
                g, c = 0.3, 0.1
            elif n >= 10 and i > 0.8 * n:
                g, c = 0.5, 0.3
            if u > g:
                w = w + step
            elif u > c:
                w = step
            child_w[b, i] = ti.min(ti.max(w, -3.0), 3.0)


@numba.njit(cache=True)
def _births_numba(mom_w, dad_w, draws, child_w, power):
    """:func:`_births` in Numba: the same arithmetic on the same pre-drawn uniforms."""
    for b in range(child_w.shape[0]):
        n = child_w.shape[1]
        severe = draws[b, 0] < 0.5
        for i in range(n):
            w = mom_w[b, i] if draws[b, 1 + i] < 0.5 else dad_w[b, i]
            step = -power + 2.0 * power * draws[b, 1 + n + i]
            u = draws[b, 1 + 2 * n + i]
            g, c = 0.0, 0.0
            if severe:
                g, c = 0.3, 0.1
            elif n >= 10 and i > 0.8 * n:
                g, c = 0.5, 0.3
            if u > g:
                w = w + step
            elif u > c:
                w = step
            child_w[b, i] = min(max(w, -3.0), 3.0)


def time_batched(kernel, n_genes: int, batch: int) -> float:
    rng = np.random.default_rng(0)
    mom = rng.uniform(-1, 1, (batch, n_genes))
    dad = rng.uniform(-1, 1, (batch, n_genes))
    child = np.zeros((batch, n_genes))
    for _ in range(5):
        kernel(mom, dad, rng.random((batch, 1 + 3 * n_genes)), child, 0.8)
    launches = max(1, REPEATS // batch)
    began = time.perf_counter()
    for _ in range(launches):
        draws = rng.random((batch, 1 + 3 * n_genes))  # each run's uniforms, drawn on the host
        kernel(mom, dad, draws, child, 0.8)
    ti.sync()
    return (time.perf_counter() - began) / (launches * batch) * 1e6


def time_first_use(cold: bool) -> None:
    """Seconds of a small steady-state run's first births and re-speciations in this process (compiling the
    engine, or loading Numba's cache), against the same run once compiled."""
    if cold:
        for path in Path(neat_compiled.__file__).parent.glob("__pycache__/*.nb[ic]"):
            path.unlink()
    params = apply_overrides(MazeDomain().default_params("medium", "ns"), {"population_size": 30, "generations": 3})
    params = dataclasses.replace(params, record_positions=False)
    seconds = []
    for _ in range(2):
        driver = LockstepRuns(params, WeightHashEvaluator(), root_seed=1, run_indices=[0])
        began = time.perf_counter()
        driver.run()
        seconds.append(time.perf_counter() - began)
    print(f"a 90-birth run: first {seconds[0]:.2f} s ({'compiling' if cold else 'from the cache, if any'}), "
          f"then {seconds[1]:.2f} s: the first use costs {seconds[0] - seconds[1]:.2f} s")


def main() -> None:
    if "--first-use" in sys.argv:
        time_first_use("--cold" in sys.argv)
        return
    ti.init(arch=ti.cpu, cpu_max_num_threads=1, default_fp=ti.f64, log_level=ti.WARN)
    print(f"{GENES} genes per genome, one thread; microseconds per birth (crossover + weight mutation)")
    print(f"  Numba, one call per birth:        {time_numba(GENES):7.2f}")
    for batch in (1, 50, 1000):
        print(f"  Taichi, {batch:4d} births per launch:  {time_batched(_births, GENES, batch):7.2f}")
        print(f"  Numba,  {batch:4d} births per call:    {time_batched(_births_numba, GENES, batch):7.2f}")


if __name__ == "__main__":
    main()
