"""The soft-robot domain (:class:`~ss_taichi.domains.Domain`): the CPPN-NEAT search of many runs, the simulator
evaluator, checkpoints and experiment-store rows (thesis chapters 4-5, §4.2, §5.2; docs/soft_evolution.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ss_taichi import pickles
from ss_taichi.evo.algorithms import MAP_ELITES
from ss_taichi.softbody.evaluate import RobotEvaluator
from ss_taichi.softbody.map_elites import soft_run
from ss_taichi.softbody.results import write_results
from ss_taichi.softbody.search import SOFT_ALGORITHMS, SoftSearch, SoftSearchParams, validate_soft

__all__ = ["SoftDomain"]


class SoftDomain:
    """Voxel soft-robot locomotion; an instance is a lattice resolution ``n`` (``n x n x n`` voxels)."""

    name = "soft"
    params_type = SoftSearchParams
    #: The report section of this domain's experiment runs (``module:function``, resolved by the report).
    report_section = "ss_taichi.report.soft:soft_section"
    #: The fields an experiment's grid sets (not overridable by its parameter tables).
    grid_fields = ("algorithm", "resolution")
    #: The algorithms it runs, and the parameter tables an experiment may choose (``chapter``) with their help.
    algorithms = SOFT_ALGORITHMS + MAP_ELITES
    chapters = ((4, 5), "4 or 5 (both use Table A.5 for soft robots)")

    def default_params(self, instance: str, algorithm: str, *, chapter: int | None = None) -> SoftSearchParams:
        """Table A.5 parameters for ``algorithm`` at resolution ``instance`` (``10``, ``"10"`` or ``"10x10x10"``;
        ``chapter`` is not used: the soft robots have one table)."""
        return SoftSearchParams(algorithm=algorithm, resolution=self.resolve(instance))

    def validate(self, params: SoftSearchParams) -> SoftSearchParams:
        return validate_soft(params)

    def resolve(self, source, name: str | None = None) -> int:
        """The lattice resolution ``n`` of ``n``, ``"n"``, ``"nxnxn"`` or an experiment's ``"resolution:n"``."""
        return int(str(source).removeprefix("resolution:").split("x")[0])

    def instance_digest(self, source, name: str | None = None) -> None:
        """``None``: a soft cell's instance, the resolution, is a parameter and already compared."""
        return None

    def evaluator(self, instances: list, params: SoftSearchParams, options: dict, *, instance_of_run=None):
        """The simulator (``options["model"]``: mass-spring or fem); one launch per generation of all runs."""

        return RobotEvaluator(options.get("model", "mass-spring"), body_length=params.body_length)

    def new_driver(self, params: SoftSearchParams | list[SoftSearchParams], evaluator: Any, *, root_seed: int,
                   run_indices: list[int], workers: int = 1) -> SoftSearch:
        """One :class:`~ss_taichi.softbody.search.SoftSearch` of the runs ``run_indices`` (one simulator launch
        per generation of all of them); ``params`` may give each run its own (``run soft --algo ns,ss``).
        ``workers`` is not used: the simulator already spreads a generation over the cores. The MAP-Elites
        algorithms' runs are :class:`~ss_taichi.softbody.map_elites.SoftMapElitesRun` (a batch per generation)."""
        per_run = list(params) if isinstance(params, list | tuple) else [params] * len(run_indices)
        return SoftSearch(per_run, root_seed, run_indices=list(run_indices), run_factory=soft_run)

    def resume_driver(self, state: bytes, evaluator: Any) -> SoftSearch:
        return pickles.loads(state)

    def driver_state(self, driver: SoftSearch) -> bytes:
        return pickles.dumps(driver)

    def write_results(self, out, driver: SoftSearch, evaluator: Any, *, seconds: float) -> dict:
        """``results.json``, ``runs.csv`` and the per-run folders of ``run soft``; returns the summary."""
        return write_results(out, driver, evaluator, seconds)

    def run_indices(self, driver: SoftSearch) -> list[int]:
        return [r.index for r in driver.runs]

    def advance(self, driver: SoftSearch, evaluator: Any) -> bool:
        """One generation of every run (one simulator launch); ``False`` when the search was already done."""
        if driver.done:
            return False
        driver.step(evaluator)
        return True

    def finished_runs(self, driver: SoftSearch) -> list[tuple[int, Any]]:
        return [(r.index, r) for r in driver.runs if r.done]

    def store_record(self, cell, run, evaluator) -> dict:
        """The store row of a finished run.

        Stored per run: ``best`` = best fitness (body lengths), ``solved`` = False (soft robots have no
        goal), ``connections`` / ``hidden_nodes`` of the champion's CPPN; ``metrics``: ``best_fitness``,
        ``best_generation``, ``explored_bins`` (feature-map bins, thesis §4.2.3), ``explored_fraction``, ``bins``,
        ``generations``, ``sample_interval`` (MAP-Elites also ``elites``, ``coverage``, ``qd_score``, ``objective_max``,
        ``objective_mean`` of the final grid); ``arrays``: ``best_fitness`` and ``mean_fitness`` (float64 ``(G,)``, per
        generation), ``history`` (``run soft``'s ``history.csv`` rows), ``features`` (its ``features.json``),
        ``champion`` (the fittest robot, ``ss_taichi.robot/1``), ``champion_cppn`` (its genome, ``ss_taichi.cppn/1``)
        and ``champion_trajectory`` (float64 ``(S, 2)``: its behaviour in body lengths, ``sample_interval`` seconds
        apart; thesis Table 4.5) — the three absent when no robot had a voxel — and with ``[soft] record_behaviours``
        ``behaviours`` (float32 ``(G, P, 2S)``: every generation's trajectories, ``run soft``'s ``behaviours.npz``).
        """
        out = run.outputs()
        summary = run.summary()
        history = out["history"]
        arrays = {"best_fitness": np.array([h["best_fitness"] for h in history], np.float64),
                  "mean_fitness": np.array([h["mean_fitness"] for h in history], np.float64),
                  "history": history, "features": out["features"]}
        cppn = out["champion_cppn"]
        if out["champion"] is not None:
            arrays.update(champion=out["champion"], champion_cppn=cppn)
        if out["champion_trajectory"] is not None:
            arrays["champion_trajectory"] = np.asarray(out["champion_trajectory"], np.float64)
        if cell.options.get("record_behaviours"):
            arrays["behaviours"] = np.stack(run.behaviours).astype(np.float32)
        metrics = {k: summary[k] for k in ("best_fitness", "best_generation", "explored_bins", "explored_fraction",
                                           "generations")}
        metrics["bins"] = run.params.feature_bins ** 2
        if hasattr(run, "qd_stats"):  # MAP-Elites: the final grid's pyribs metrics
            metrics.update(run.qd_stats())
        metrics["sample_interval"] = 1.0 / evaluator.params.sample_rate  # of champion_trajectory, seconds
        return dict(
            cell=cell.key, run_index=int(run.index), evaluations=int(run.evaluations), solved=False,
            evaluations_to_solve=None, best=float(run.best_fitness),
            connections=None if cppn is None else float(sum(g["enabled"] for g in cppn["genes"])),
            hidden_nodes=None if cppn is None else float(len(cppn["hidden"])),
            metrics=metrics, arrays=arrays)
