"""NumPy-side evolution: genomes, scorers, selection. Imports and tests without Taichi.

Modules (import them directly; this package imports nothing at import time):

* ``neat``: genomes, innovations, mutation, crossover, compatibility (maze-domain.md §7.4–§8).
* ``novelty``: behaviour distances, k-NN means, the novelty archive (thesis Eq. 2.3; maze-domain.md §6).
* ``surprise``: seeded k-means, prediction model, surprise score (thesis Alg. 2, Eqs. 3.1–3.2).
* ``scorers``: the scorer registry (objective, random, novelty, surprise, novelty-surprise).
* ``algorithms``: ``os|rs|ns|ss|ss-r|ss-np|nss``, ``SearchParams``, per-maze defaults, overrides.
* ``rtneat``: one steady-state NEAT run; ``lockstep``: many runs with one batched evaluator call per round;
  ``parallel``: the same with the runs in worker processes.
* ``cppn``, ``generational``, ``nsga2``, ``soft``: CPPN-NEAT soft-robot evolution (generational NEAT, NSGA-II for
  ns-ss; see ``docs/soft_evolution.md``).

See ``docs/algorithms.md``.
"""
