"""Search algorithms by name: one registry of (scorer, replacement policy) compositions.

Each algorithm is a composition of scorers (:mod:`ss_taichi.evo.scorers`) run by the same steady-state NEAT loop
(:mod:`ss_taichi.evo.steady_state`); :data:`REGISTRY` maps its name to how its scorer and its replacement policy
(:mod:`ss_taichi.evo.replacement`) are built from the run's parameters (:class:`~ss_taichi.evo.params.SteadyStateParams`
or a domain's subclass of it). Nothing here knows a domain: objective search maximises the domain's quality through
``OBJECTIVE_OFFSET`` / ``OBJECTIVE_FLOOR`` of the parameter class.

=========  ========================================================  =====================
name       scorer                                                    thesis
=========  ========================================================  =====================
``os``     objective ``max(quality + offset, floor)`` (maze: 300 - d) §4.1.2, maze-domain §4
``rs``     random U[0, 1) per individual                             §4.1.2
``ns``     novelty (archive ∪ population, n_NS nearest)              Eq. 2.3, §4.1.2
``ss``     surprise, linear prediction from h generations            Alg. 2, Eqs. 3.1–3.2
``ss-r``   surprise with uniform random prediction points            §4.1.2 (SS_r)
``ss-np``  surprise against the latest generation's centroids       §4.1.2 (SS_np)
``nss``    λ·novelty + (1 − λ)·surprise                              Eq. 3.3, §5.1.1
=========  ========================================================  =====================

Multi-objective algorithms: a :class:`~ss_taichi.evo.scorers.MultiObjectiveScorer` (one objective vector per
individual) ranked by steady-state NSGA-II (:class:`~ss_taichi.evo.replacement.ParetoReplacement`; ``moea="nsga3"`` for
pymoo's NSGA-III survival; parents by rtNEAT's species roulette on the crowded-comparison fitness, or
``moea_breeding="tournament"`` by binary tournaments):

============  ==================================================  =====================
name          objectives                                          thesis
============  ==================================================  =====================
``ns-ss``     novelty, surprise                                   §3.2, §5.1.1
``ns-lc``     novelty, local competition (population ∪ archive)   Alg. 1, §6.1.1
``ss-lc``     surprise, local competition (population only)       §3.3.1
``nss-lc``    λ·novelty + (1 − λ)·surprise, local competition     §3.3.2, Eq. 3.4
``ns-ss-lc``  novelty, surprise, local competition                §3.3.3
``ssa-lc``    surprise vs predictions ∪ archive, LC (∪ archive)   §6.1.3
============  ==================================================  =====================
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ss_taichi.errors import InputError
from ss_taichi.evo.local_competition import LocalCompetition
from ss_taichi.evo.replacement import ParetoReplacement, ReplacementPolicy, SpeciesReplacement
from ss_taichi.evo.scorers import (
    MultiObjectiveScorer,
    NoveltyScorer,
    NoveltySurpriseScorer,
    ObjectiveScorer,
    RandomScorer,
    Scorer,
    SurpriseScorer,
)

if TYPE_CHECKING:  # pragma: no cover
    from ss_taichi.evo.params import SteadyStateParams

__all__ = ["Algorithm", "REGISTRY", "ALGORITHMS", "MULTI_OBJECTIVE", "MAP_ELITES", "PYRIBS_HINT", "build_scorer",
           "build_policy", "pyribs_available", "require_pyribs"]


def _novelty(p: SteadyStateParams) -> NoveltyScorer:
    return NoveltyScorer(k=p.n_ns, archive=p.archive)


def _surprise(p: SteadyStateParams, mode: str = "predict") -> SurpriseScorer:
    return SurpriseScorer(k=p.k_ss, n=p.n_ss, h=p.history, mode=mode, metric=p.metric, bounds=p.behaviour_bounds,
                          max_iter=p.kmeans_max_iter, cluster_on=p.surprise_clusters,
                          rescore_against=p.surprise_rescore, empty_predictions=p.empty_cluster_prediction,
                          predict_from=p.surprise_predict_from, initial_update=p.surprise_initial_update,
                          model=p.surprise_model, deviation=p.surprise_deviation, cell=p.heatmap_cell)


def _objective(p: SteadyStateParams) -> ObjectiveScorer:
    return ObjectiveScorer(offset=type(p).OBJECTIVE_OFFSET, floor=type(p).OBJECTIVE_FLOOR)


def _novelty_surprise(p: SteadyStateParams) -> NoveltySurpriseScorer:
    return NoveltySurpriseScorer(_novelty(p), _surprise(p), lam=p.lam, normalise=p.nss_normalise)


def _multi_objective(objectives: tuple[str, ...], lc_archive_default: bool
                     ) -> Callable[[SteadyStateParams], MultiObjectiveScorer]:
    """Builder of a :class:`MultiObjectiveScorer` on ``objectives``; local competition draws its neighbours from
    population ∪ archive unless ``lc_archive`` (or, when unset, ``lc_archive_default``) says population only."""

    def build(p: SteadyStateParams) -> MultiObjectiveScorer:
        use_archive = lc_archive_default if p.lc_archive is None else bool(p.lc_archive)
        has_lc = "local_competition" in objectives
        needs_novelty = bool({"novelty", "novelty_surprise", "surprise_archive"} & set(objectives)) or (
            has_lc and use_archive)
        needs_surprise = bool({"surprise", "novelty_surprise", "surprise_archive"} & set(objectives))
        return MultiObjectiveScorer(objectives, novelty=_novelty(p) if needs_novelty else None,
                                    surprise=_surprise(p) if needs_surprise else None,
                                    lc=LocalCompetition(p.n_lc, use_archive, p.metric, p.lc_count, p.lc_space)
                                    if has_lc else None,
                                    lam=p.lam, normalise=p.nss_normalise)

    return build


def _species_policy(p: SteadyStateParams) -> ReplacementPolicy:
    return SpeciesReplacement()


def _pareto_policy(p: SteadyStateParams) -> ReplacementPolicy:
    return ParetoReplacement(p.moea, p.moea_tie_break, p.nsga3_partitions, p.moea_breeding)


@dataclass(frozen=True)
class Algorithm:
    """One registered algorithm: how its scorer and its replacement policy are built from the parameters.

    Attributes:
        name: the name users type (``--algo``).
        scorer: ``params -> Scorer``.
        policy: ``params -> ReplacementPolicy`` (rtNEAT species replacement, or steady-state NSGA-II/III).
        objectives: the objective names of a multi-objective algorithm (empty for single-score ones).
        thesis: where the thesis defines it.
    """

    name: str
    scorer: Callable[[SteadyStateParams], Scorer]
    policy: Callable[[SteadyStateParams], ReplacementPolicy] = _species_policy
    objectives: tuple[str, ...] = ()
    thesis: str = ""

    #: Whether a single-score algorithm has a surprise model (multi-objective ones: read off ``objectives``).
    single_score_surprise: bool = False

    @property
    def multi_objective(self) -> bool:
        return bool(self.objectives)

    @property
    def uses_surprise(self) -> bool:
        """Whether its scorer holds a surprise model (so the ``surprise_*`` parameters can change its runs)."""
        return self.single_score_surprise or bool({"surprise", "novelty_surprise", "surprise_archive"}
                                                  & set(self.objectives))


def _pareto(name: str, objectives: tuple[str, ...], thesis: str, lc_archive_default: bool = True) -> Algorithm:
    return Algorithm(name, _multi_objective(objectives, lc_archive_default), _pareto_policy, objectives, thesis)


#: Algorithm name -> its composition (the module tables).
REGISTRY: dict[str, Algorithm] = {a.name: a for a in (
    Algorithm("os", _objective, thesis="§4.1.2"),
    Algorithm("rs", lambda p: RandomScorer(), thesis="§4.1.2"),
    Algorithm("ns", _novelty, thesis="Eq. 2.3, §4.1.2"),
    Algorithm("ss", _surprise, thesis="Alg. 2, Eqs. 3.1-3.2", single_score_surprise=True),
    Algorithm("ss-r", lambda p: _surprise(p, "random"), thesis="§4.1.2 (SS_r)", single_score_surprise=True),
    Algorithm("ss-np", lambda p: _surprise(p, "current"), thesis="§4.1.2 (SS_np)", single_score_surprise=True),
    Algorithm("nss", _novelty_surprise, thesis="Eq. 3.3, §5.1.1", single_score_surprise=True),
    _pareto("ns-ss", ("novelty", "surprise"), "§3.2, §5.1.1"),
    _pareto("ns-lc", ("novelty", "local_competition"), "Alg. 1, §6.1.1"),
    _pareto("ss-lc", ("surprise", "local_competition"), "§3.3.1", lc_archive_default=False),
    _pareto("nss-lc", ("novelty_surprise", "local_competition"), "§3.3.2, Eq. 3.4"),
    _pareto("ns-ss-lc", ("novelty", "surprise", "local_competition"), "§3.3.3"),
    _pareto("ssa-lc", ("surprise_archive", "local_competition"), "§6.1.3"),
)}
ALGORITHMS = tuple(REGISTRY)
#: Multi-objective algorithm -> its objectives (:data:`ss_taichi.evo.scorers.OBJECTIVES`).
MULTI_OBJECTIVE = {a.name: a.objectives for a in REGISTRY.values() if a.multi_objective}


def lookup(name: str) -> Algorithm:
    """The registered algorithm ``name`` (:class:`InputError` naming ``--algorithm`` if there is none)."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise InputError("--algorithm", "", f"expected one of {', '.join(ALGORITHMS)}, got {name!r}") from None


def build_scorer(p: SteadyStateParams) -> Scorer:
    """The scorer composition of ``p.algorithm`` (see the module table); ``p`` is validated first."""
    return lookup(type(p).validate(p).algorithm).scorer(p)


def build_policy(p: SteadyStateParams) -> ReplacementPolicy:
    """Who breeds and who is removed: rtNEAT species replacement for single scores, steady-state NSGA-II (or
    NSGA-III with ``moea="nsga3"``) for the multi-objective algorithms, breeding as ``moea_breeding`` says."""
    return lookup(p.algorithm).policy(p)


#: The MAP-Elites algorithms (:mod:`ss_taichi.evo.map_elites`: a grid of elites, not a scorer composition of the
#: steady-state loop, so not in :data:`REGISTRY`; thesis §7.1.3). They need pyribs (the package's ``qd`` extra).
MAP_ELITES = ("me", "ns-me", "ss-me")
PYRIBS_HINT = "pip install 'ss_taichi[qd]'"


def pyribs_available() -> bool:
    """Whether pyribs can be imported (looked up, not imported: the import costs seconds)."""
    try:
        return importlib.util.find_spec("ribs") is not None
    except (ImportError, ValueError):  # a broken or stubbed-out installation
        return False


def require_pyribs(source: str = "--algo", algorithm: str = "me") -> None:
    """Raise :class:`InputError` naming ``source`` and :data:`PYRIBS_HINT` unless pyribs is installed."""
    if not pyribs_available():
        raise InputError(source, "", f"{algorithm} (MAP-Elites) needs pyribs, which is not installed: {PYRIBS_HINT}")
