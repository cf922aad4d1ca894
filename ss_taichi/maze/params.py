"""The maze domain's search parameters: the parameter class, the authored-maze families and their thesis tables.

:class:`SearchParams` extends the domain-neutral :class:`~ss_taichi.evo.params.SteadyStateParams` with the maze and
the episode length, and sets objective search's fitness to the benchmark's ``max(300 - d, 0.1)`` (maze-domain.md
§4; the evaluation's quality is minus the final distance to the goal ``d``). :func:`defaults_for` gives the thesis'
parameters per maze and chapter: Tables A.2 (chapter 4), A.3 (chapter 5) and A.4 / 6.2 (chapter 6, the default for
the multi-objective algorithms); see ``docs/algorithms.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ss_taichi.errors import InputError, require
from ss_taichi.evo.algorithms import ALGORITHMS, MAP_ELITES, MULTI_OBJECTIVE
from ss_taichi.evo.params import SteadyStateParams, validate_steady_state
from ss_taichi.maze.instances import MAX_EPISODE_STEPS

__all__ = ["SearchParams", "MAZES", "defaults_for", "validate", "objective_fitness"]

MAZES = ("medium", "hard", "very_hard", "extremely_hard", "generated")
#: Most robots of one kernel launch (the raycaster indexes its batch in int32).
MAX_BATCH = 2**31 - 1


@dataclass(frozen=True)
class SearchParams(SteadyStateParams):
    """All parameters of one maze experiment (frozen; build with :func:`defaults_for`, change with
    :func:`~ss_taichi.evo.params.apply_overrides`). The maze fields follow the neutral ones."""

    #: Objective search: ``max(quality + 300, 0.1) = max(300 - d, 0.1)`` (maze-domain.md §4).
    OBJECTIVE_OFFSET: ClassVar[float] = 300.0
    OBJECTIVE_FLOOR: ClassVar[float] = 0.1

    maze: str = "medium"
    episode_steps: int = 400            # §4.1.1 (issue overrides Table A.2's 300 for medium/hard)

    def validate(self) -> SearchParams:
        return validate(self)


def objective_fitness(distance, max_fitness: float = SearchParams.OBJECTIVE_OFFSET,
                      floor: float = SearchParams.OBJECTIVE_FLOOR):
    """Objective fitness ``max(300 - d_T, 0.1)`` from final distances to the goal ``(n,)`` (maze-domain.md §4)."""
    return np.maximum(max_fitness - np.asarray(distance, np.float64), floor)


def validate(p: SearchParams) -> SearchParams:
    """Raise :class:`InputError` (source = the flag) for out-of-range or inconsistent values; return ``p``."""
    require(isinstance(p.episode_steps, int) and 0 < p.episode_steps <= MAX_EPISODE_STEPS, "episode_steps",
            f"must be a positive integer <= {MAX_EPISODE_STEPS} (the kernel's int32 step counter), got "
            f"{p.episode_steps!r}")
    require(not isinstance(p.population_size, int) or p.population_size <= MAX_BATCH, "population_size",
            f"must be <= {MAX_BATCH} (the kernel's int32 robot index), got {p.population_size!r}")
    return validate_steady_state(p)


# Table A.2 (chapter 4) with the episode steps; n_SS from §4.1.3.
_CH4 = {
    "medium": dict(episode_steps=400, generations=300, n_ns=15, k_ss=200, n_ss=1),
    "hard": dict(episode_steps=400, generations=300, n_ns=15, k_ss=100, n_ss=1),
    "very_hard": dict(episode_steps=500, generations=1000, n_ns=15, k_ss=200, n_ss=2),
    "extremely_hard": dict(episode_steps=1000, generations=1000, n_ns=10, k_ss=220, n_ss=2),
    "generated": dict(episode_steps=300, generations=600, n_ns=15, k_ss=200, n_ss=2),
}
# Table A.3 (chapter 5): n_SS = 2 everywhere (§5.1.2).
_CH5 = {
    "medium": dict(k_ss=100, lam=0.6),
    "hard": dict(k_ss=50, lam=0.6),
    "very_hard": dict(k_ss=200, lam=0.3),
    "extremely_hard": dict(k_ss=220, lam=0.6),
    "generated": dict(k_ss=200, lam=0.6),
}
# Tables A.4 and 6.2 (chapter 6); steps 400 on medium/hard as in §6.2.2's text (Table A.4 prints 300).
_CH6 = {
    "medium": dict(episode_steps=400, generations=300),
    "hard": dict(episode_steps=400, generations=300),
    "very_hard": dict(episode_steps=500, generations=1000),
    "extremely_hard": dict(episode_steps=1000, generations=1000),
    "generated": dict(episode_steps=300, generations=600),
}
_CH6_COMMON = dict(n_ns=15, k_ss=200, n_ss=2, history=2, lam=0.7)
# Maze sizes, thesis §4.1.1 / Fig. 4.1 (generated mazes: 200 x 200, Fig. 4.7).
_BOUNDS = {"medium": ((0.0, 300.0), (0.0, 150.0))}
_DEFAULT_BOUNDS = ((0.0, 200.0), (0.0, 200.0))


def defaults_for(maze: str = "medium", algorithm: str = "ss", *, chapter: int | None = None) -> SearchParams:
    """Thesis defaults for ``algorithm`` on ``maze``.

    ``chapter`` 4 uses Table A.2 (+ §4.1.3 n_SS); 5 uses Table A.3 (k_SS, λ, n_SS = 2); 6 uses Tables A.4 and
    6.2 (n_NS = 15, k_SS = 200, n_SS = 2, h = 2, λ = 0.7, n_LC = 5, 10 for SS-LC). Default: 6 for the
    multi-objective algorithms, 5 for ``nss``, 4 otherwise.
    """
    if maze not in MAZES:
        raise InputError("--maze", "", f"expected one of {', '.join(MAZES)}, got {maze!r}")
    if algorithm not in ALGORITHMS + MAP_ELITES:  # MAP-Elites: the chapter 4 table's n_NS, k_SS, n_SS, h
        raise InputError("--algorithm", "", f"expected one of {', '.join(ALGORITHMS + MAP_ELITES)}, got {algorithm!r}")
    if chapter is None:
        chapter = 6 if algorithm in MULTI_OBJECTIVE else 5 if algorithm == "nss" else 4
    if chapter not in (4, 5, 6):
        raise InputError("--chapter", "", f"expected 4, 5 or 6, got {chapter!r}")
    values: dict[str, Any] = dict(_CH4[maze])
    values["lam"] = _CH5[maze]["lam"]
    if chapter == 5:
        values.update(_CH5[maze], n_ss=2)
    if chapter == 6:
        values.update(_CH6[maze], **_CH6_COMMON, n_lc=10 if algorithm == "ss-lc" else 5)
    params = SearchParams(algorithm=algorithm, maze=maze, behaviour_bounds=_BOUNDS.get(maze, _DEFAULT_BOUNDS),
                          **values)
    return params.validate()


