"""The Domain protocol: what a problem domain supplies to the commands, the experiment runner, maze selection and
the benchmarks, so that none of them builds a driver by hand.

A domain plays TensorNEAT's "problem" (``shared/reference/style.md``): it knows its parameter class and thesis
defaults, how to resolve an instance (a maze name or file; a lattice resolution), how to evaluate a batch of
offspring, how to create a search driver (or resume one from a checkpoint), and how to turn finished runs into
summaries, result files and experiment-store rows. The search itself (:mod:`ss_taichi.evo`) never names a domain.

Implementations: :class:`ss_taichi.maze.domain.MazeDomain` (``"maze"``) and
:class:`ss_taichi.softbody.domain.SoftDomain` (``"soft"``); :func:`get_domain` looks one up by name.
docs/architecture.md says how to add a third.
"""

from __future__ import annotations

from typing import Any, Protocol

__all__ = ["Domain", "DOMAINS", "get_domain"]


class Domain(Protocol):
    """What every domain provides (duck-typed; see the two implementations)."""

    #: The name used in experiment files (``domain = "maze"``) and store rows.
    name: str
    #: The parameter fields an experiment's grid sets (its parameter tables may not override them).
    grid_fields: tuple[str, ...]
    #: The algorithm names it runs; the thesis chapters whose parameter tables it has, with a line saying so.
    algorithms: tuple[str, ...]
    chapters: tuple[tuple[int, ...], str]
    #: Its section of ``python -m ss_taichi.report`` as ``"module:function"`` (the report sits above the domains
    #: and resolves it): ``function(store, cells, rows, out, **options) -> list of Markdown sections``.
    report_section: str

    def default_params(self, instance: str, algorithm: str, *, chapter: int | None = None) -> Any:
        """The thesis parameters of ``algorithm`` on ``instance`` (validated, frozen)."""

    def validate(self, params: Any) -> Any:
        """Raise :class:`~ss_taichi.errors.InputError` naming the flag of the first bad value; return ``params``."""

    def resolve(self, source: str, name: str | None = None) -> Any:
        """The instance a source names (a maze file or authored name, a resolution, ...)."""

    def instance_digest(self, source: str, name: str | None = None) -> str | None:
        """A digest of what the instance *is* (an experiment store refuses results whose instance changed), or
        ``None`` where the instance is fully described by the parameters."""

    def evaluator(self, instances: list, params: Any, options: dict, *, instance_of_run=None) -> Any:
        """The evaluator the drivers call once per round (one batched simulator launch)."""

    def new_driver(self, params: Any, evaluator: Any, *, root_seed: int, run_indices: list[int],
                   workers: int = 1) -> Any:
        """A driver of the runs ``run_indices`` (``step()``, ``results()``, ``state()``, ``evaluations``)."""

    def resume_driver(self, state: bytes, evaluator: Any) -> Any:
        """The driver a :meth:`driver_state` checkpoint holds, with ``evaluator`` attached again."""

    def driver_state(self, driver: Any) -> bytes:
        """The checkpoint of ``driver`` (a pickle; resumed by :meth:`resume_driver`)."""

    def write_results(self, out, driver: Any, evaluator: Any, *, seconds: float, **extra) -> dict:
        """The run directory's result files (``results.json`` and the domain's own); returns the summary."""

    def run_indices(self, driver: Any) -> list[int]:
        """The run indices ``driver`` holds."""

    def advance(self, driver: Any, evaluator: Any) -> bool:
        """One round of every active run (one batched simulator launch); ``False`` when nothing was left to do."""

    def finished_runs(self, driver: Any) -> list[tuple[int, Any]]:
        """``(run index, run)`` of every run of ``driver`` that has finished."""

    def store_record(self, cell: Any, run: Any, evaluator: Any) -> dict:
        """The fields of one finished run's experiment-store row (:class:`~ss_taichi.experiment.store.RunRecord`
        less what the runner adds: seed, timing, host); a domain imports nothing of the experiment layer."""


def _maze() -> Domain:
    from ss_taichi.maze.domain import MazeDomain  # noqa: PLC0415  (NumPy, Numba, SciPy import cost)

    return MazeDomain()


def _soft() -> Domain:
    from ss_taichi.softbody.domain import SoftDomain  # noqa: PLC0415  (NumPy, Numba, SciPy import cost)

    return SoftDomain()


#: Domain name -> factory of its implementation.
DOMAINS = {"maze": _maze, "soft": _soft}


def get_domain(name: str) -> Domain:
    """The implementation of domain ``name`` (``KeyError`` naming the known ones if there is none)."""
    try:
        return DOMAINS[name]()
    except KeyError:
        raise KeyError(f"unknown domain {name!r}; expected one of {', '.join(DOMAINS)}") from None
