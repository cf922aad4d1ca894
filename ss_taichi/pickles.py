"""Reading pickled run state (checkpoints, experiment-store batches) across moves of the package's classes.

Every checkpoint is a pickle, and a pickle names each object's class by module and name. When a class moves, the
tables below say where it went, so that a run or experiment started by an earlier version resumes unchanged;
every load of such state goes through :func:`loads`. Attribute changes of a moved class are handled by the class's
own ``__setstate__``.
"""

from __future__ import annotations

import io
import pickle

__all__ = ["loads", "dumps", "MOVED_MODULES", "MOVED_CLASSES"]

#: Whole modules that moved: old dotted name -> new dotted name (every class in them kept its name).
MOVED_MODULES: dict[str, str] = {
    "ss_taichi.evo.moo": "ss_taichi.evo.replacement",
    "ss_taichi.maze.mazes": "ss_taichi.maze.instances",  # the replacement policies (the NSGA-II helpers: evo.nsga2)
    # soft robots: the search and CPPN decoding moved from evo/ to the domain, parameters and packing to physics/
    "ss_taichi.evo.soft": "ss_taichi.softbody.search",
    "ss_taichi.evo.cppn": "ss_taichi.softbody.cppn",
    "ss_taichi.softbody.params": "ss_taichi.physics.softbody_params",
    "ss_taichi.softbody.packing": "ss_taichi.physics.softbody_packing",
}
#: Single classes that moved or were renamed: (old module, old name) -> (new module, new name).
MOVED_CLASSES: dict[tuple[str, str], tuple[str, str]] = {
    ("ss_taichi.evo.algorithms", "SearchParams"): ("ss_taichi.maze.params", "SearchParams"),
    # rtneat.py became the population store, speciation and the steady-state loop
    ("ss_taichi.evo.rtneat", "SteadyStateRun"): ("ss_taichi.evo.steady_state", "SteadyStateRun"),
    ("ss_taichi.evo.rtneat", "Child"): ("ss_taichi.evo.steady_state", "Child"),
    ("ss_taichi.evo.rtneat", "GenerationStats"): ("ss_taichi.evo.steady_state", "GenerationStats"),
    ("ss_taichi.evo.rtneat", "RunResult"): ("ss_taichi.evo.steady_state", "RunResult"),
    ("ss_taichi.evo.rtneat", "Species"): ("ss_taichi.evo.speciation", "Species"),
    ("ss_taichi.evo.rtneat", "DenseStore"): ("ss_taichi.evo.population", "DenseStore"),
    ("ss_taichi.evo.scorers", "LocalCompetition"): ("ss_taichi.evo.local_competition", "LocalCompetition"),
    # the generational loop's species record is the one Species
    ("ss_taichi.evo.generational", "Species"): ("ss_taichi.evo.speciation", "Species"),
}


class _Unpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str):
        module, name = MOVED_CLASSES.get((module, name), (MOVED_MODULES.get(module, module), name))
        return super().find_class(module, name)


def loads(data: bytes):
    """``pickle.loads`` that follows :data:`MOVED_MODULES` and :data:`MOVED_CLASSES`."""
    return _Unpickler(io.BytesIO(data)).load()


def dumps(obj) -> bytes:
    """``pickle.dumps`` with the highest protocol (the form every checkpoint of the package is written in)."""
    return pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
