"""The maze domain (:class:`~ss_taichi.domains.Domain`): parameters, mazes, the kernel evaluator, lock-stepped
drivers and their checkpoints, and experiment-store rows.

``run maze``, the experiment runner, maze selection and ``bench search`` all get their driver here.
"""

from __future__ import annotations

import dataclasses
import hashlib
from functools import lru_cache
from typing import Any

import numpy as np

from ss_taichi import pickles
from ss_taichi.evo.algorithms import ALGORITHMS, MAP_ELITES
from ss_taichi.evo.lockstep import LockstepRuns
from ss_taichi.evo.map_elites import MapElitesRuns
from ss_taichi.evo.parallel import ParallelLockstepRuns
from ss_taichi.maze.generator import GeneratorParams, generate_mazes
from ss_taichi.maze.instances import resolve_maze
from ss_taichi.maze.params import MAZES, SearchParams, defaults_for, validate
from ss_taichi.maze.search import KernelEvaluator, distance_of_quality, generation_rows, summarise, write_results

__all__ = ["MazeDomain"]


@lru_cache(maxsize=8)
def _generated(seed: int, count: int, lo: int, hi: int, cell: float, prefix: str):
    """A generated maze set (cached: an experiment's cells of one set share it)."""
    return generate_mazes(count, (lo, hi), seed, GeneratorParams(cell=cell), prefix=prefix)


class MazeDomain:
    """The maze-navigation domain (thesis chapters 4–6; maze-domain.md)."""

    name = "maze"
    params_type = SearchParams
    #: The report section of this domain's experiment runs (``module:function``, resolved by the report).
    report_section = "ss_taichi.report.maze:maze_section"

    #: The fields an experiment's grid sets (not overridable by its parameter tables).
    grid_fields = ("algorithm", "maze")
    #: The algorithms it runs, and the parameter tables an experiment may choose (``chapter``) with their help.
    algorithms = ALGORITHMS + MAP_ELITES
    chapters = ((4, 5, 6), "4 (Table A.2), 5 (Table A.3) or 6 (Tables A.4/6.2)")

    def default_params(self, instance, algorithm: str, *, chapter: int | None = None) -> SearchParams:
        """Thesis parameters for ``algorithm`` on ``instance``: an authored maze's name, or any other name (the
        generated mazes' row of the tables), or a :class:`~ss_taichi.maze.instances.Maze` (a maze that is not an
        authored one also sets the behaviour bounds to its own box, thesis §4.1.1)."""
        name = getattr(instance, "name", instance)
        params = defaults_for(name if name in MAZES else "generated", algorithm, chapter=chapter)
        if hasattr(instance, "bounds") and name not in MAZES:
            xmin, ymin, xmax, ymax = instance.bounds()
            params = dataclasses.replace(params, behaviour_bounds=((xmin, xmax), (ymin, ymax)))
        return params

    def validate(self, params: SearchParams) -> SearchParams:
        return validate(params)

    def resolve(self, source: str, name: str | None = None):
        """The :class:`~ss_taichi.maze.instances.Maze` of an authored name, a maze file, or an experiment's
        ``generated:seed=S:count=N:subdivisions=A-B:cell=C:index=I`` source (``name`` = the maze's name, whose
        prefix the generated set uses)."""
        if source.startswith("generated:"):
            f = dict(part.split("=", 1) for part in source.split(":")[1:])
            lo, hi = (int(x) for x in f["subdivisions"].split("-"))
            prefix = (name or "generated_0").rsplit("_", 1)[0]
            return _generated(int(f["seed"]), int(f["count"]), lo, hi, float(f["cell"]), prefix)[int(f["index"])]
        return resolve_maze(source)

    def instance_digest(self, source: str, name: str | None = None) -> str:
        """SHA-256 of what the maze *is* (its walls, start pose and goal, as float32 bytes)."""
        maze = self.resolve(source, name)
        pose = np.array([*maze.start, maze.heading, *maze.goal], np.float32)
        return hashlib.sha256(np.ascontiguousarray(maze.walls, np.float32).tobytes() + pose.tobytes()).hexdigest()

    def evaluator(self, instances: list, params: SearchParams, options: dict, *, instance_of_run=None):
        """One kernel launch per round for the offspring of every run; run ``r`` plays
        ``instances[instance_of_run[r]]`` (default: all play ``instances[0]``). ``options``: ``sensor_layout``,
        ``round_weights``."""

        return KernelEvaluator(list(instances), [params.episode_steps] * len(instances),
                               maze_of_run=instance_of_run,
                               sensor_layout=options.get("sensor_layout", "lehman2011"),
                               round_weights=options.get("round_weights", False))

    def new_driver(self, params: SearchParams, evaluator: Any, *, root_seed: int, run_indices: list[int],
                   workers: int = 1):
        """:class:`~ss_taichi.evo.lockstep.LockstepRuns`, or the process-parallel driver with ``workers > 1``
        (identical results); :class:`~ss_taichi.evo.map_elites.MapElitesRuns` for the MAP-Elites algorithms (in
        process: ``workers`` is not used)."""

        if params.algorithm in MAP_ELITES:
            return MapElitesRuns(params, evaluator, root_seed=root_seed, run_indices=run_indices)
        if workers > 1:
            return ParallelLockstepRuns(params, evaluator, root_seed=root_seed, run_indices=run_indices,
                                        workers=workers)
        return LockstepRuns(params, evaluator, root_seed=root_seed, run_indices=run_indices)

    def resume_driver(self, state: bytes | dict, evaluator: Any):
        """The driver of a checkpoint (:meth:`driver_state` bytes, or its unpickled state dict); the checkpoint
        says which driver wrote it."""

        state = pickles.loads(state) if isinstance(state, bytes | bytearray) else state
        loader = (MapElitesRuns if "map_elites" in state else ParallelLockstepRuns if "parallel" in state
                  else LockstepRuns)
        return loader.from_state_dict(state, evaluator)

    def driver_state(self, driver) -> bytes:
        return pickles.dumps(driver.state_dict())

    def write_results(self, out, driver, evaluator: Any, *, seconds: float, timed_evaluations: int) -> dict:
        """``results.json``, ``runs.csv``, the champions, generation logs and ``positions.npz`` of ``run maze``;
        returns the summary (thesis §4.1.3 statistics, plus the wall time ``seconds`` of the run, over every
        process that advanced it, and the rate of the ``timed_evaluations`` done in that time)."""

        results = driver.results()
        summary = summarise(results, driver.params.max_evaluations)
        summary.update(seconds=seconds, evaluations=driver.evaluations,
                       evaluations_per_second=timed_evaluations / max(seconds, 1e-9))
        if isinstance(driver, MapElitesRuns):  # the final grids' pyribs QD metrics, averaged over the runs
            summary.update(driver.qd_summary())
        write_results(out, results, summary)
        return summary

    def run_indices(self, driver) -> list[int]:
        return [r.run_index for r in driver.runs]

    def advance(self, driver, evaluator: Any) -> bool:
        """One lockstep round (one kernel launch); ``False`` once no run is active."""
        return driver.step()

    def finished_runs(self, driver) -> list[tuple[int, Any]]:
        return [(r.run_index, r) for r in driver.runs if not r.active]

    def store_record(self, cell, run, evaluator) -> dict:
        """Store row of a finished run: ``best`` and ``metrics.champion_distance`` = the champion's final distance
        to the goal (MAP-Elites also ``metrics.elites``, ``coverage``, ``qd_score``, ``objective_max``,
        ``objective_mean`` of the final grid); ``arrays``: every evaluation's final position, the generation log, the champion network."""

        result = run.result()
        champion_distance = float(distance_of_quality(result.champion_quality))
        metrics = {"champion_distance": champion_distance}
        if hasattr(run, "qd_stats"):  # MAP-Elites: the final grid's pyribs metrics
            metrics.update(run.qd_stats())
        return dict(
            cell=cell.key, run_index=int(result.run_index), evaluations=int(result.evaluations),
            solved=result.evaluations_to_solve is not None, evaluations_to_solve=result.evaluations_to_solve,
            best=champion_distance, connections=float(result.connections),
            hidden_nodes=float(result.hidden_nodes),
            metrics=metrics,
            arrays={"positions": result.positions.astype(np.float32),
                    "generations": generation_rows(result.generations),
                    "champion": result.champion.to_network().to_dict()})
