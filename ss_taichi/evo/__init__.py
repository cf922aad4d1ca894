"""Domain-neutral, NumPy-side evolution: genomes, scorers, selection. Imports and tests without Taichi, and imports
nothing of the domains, the kernels, the experiment layer or the CLI (tests/test_architecture.py).

Modules (import them directly; this package imports nothing at import time):

* ``neat``: genomes, innovations, mutation, crossover, compatibility (maze-domain.md §7.4–§8).
* ``novelty``: behaviour distances, k-NN means, the novelty archive (thesis Eq. 2.3; maze-domain.md §6).
* ``surprise``: seeded k-means, prediction model, surprise score (thesis Alg. 2, Eqs. 3.1–3.2).
* ``scorers``: the scorers (objective, random, novelty, surprise, novelty-surprise, multi-objective with local
  competition); an evaluation gives a behaviour, a maximised quality and a solved flag.
* ``algorithms``: the registry of algorithms ``os|rs|ns|ss|ss-r|ss-np|nss`` and the multi-objective family as
  (scorer, replacement policy) compositions.
* ``params``: ``SteadyStateParams`` (the neutral parameters a domain subclasses), validation, overrides.
* ``population``, ``speciation``, ``steady_state``: one steady-state NEAT run (population store, speciation, loop);
  ``replacement``: who breeds and who is removed; ``nsga2``: NSGA-II ranks, crowding, survival, tournaments.
* ``lockstep``: many runs with one batched evaluator call per round; ``parallel``: the same with the runs in worker
  processes.
* ``generational``: generational NEAT (the soft robots' loop, :mod:`ss_taichi.softbody.search`).
* ``ribs_surprise``: ``SurpriseRanker``, surprise as a pyribs ranker for CMA-ME (imports pyribs, the ``qd`` extra;
  docs/ribs.md).

See ``docs/algorithms.md`` and ``docs/architecture.md``.
"""
