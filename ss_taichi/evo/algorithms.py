"""Search algorithms by name, their parameters, per-maze defaults and command-line overrides.

Each algorithm is a composition of scorers (:mod:`ss_taichi.evo.scorers`) run by the same steady-state NEAT loop
(:mod:`ss_taichi.evo.rtneat`):

=========  ========================================================  =====================
name       scorer                                                    thesis
=========  ========================================================  =====================
``os``     objective ``max(300 - d, 0.1)``                           §4.1.2, maze-domain §4
``rs``     random U[0, 1) per individual                             §4.1.2
``ns``     novelty (archive ∪ population, n_NS nearest)              Eq. 2.3, §4.1.2
``ss``     surprise, linear prediction from h generations            Alg. 2, Eqs. 3.1–3.2
``ss-r``   surprise with uniform random prediction points            §4.1.2 (SS_r)
``ss-np``  surprise against the latest generation's centroids       §4.1.2 (SS_np)
``nss``    λ·novelty + (1 − λ)·surprise                              Eq. 3.3, §5.1.1
=========  ========================================================  =====================

Multi-objective algorithms: a :class:`~ss_taichi.evo.scorers.MultiObjectiveScorer` (one objective vector per
individual) ranked by steady-state NSGA-II (:class:`~ss_taichi.evo.moo.ParetoReplacement`; ``moea="nsga3"`` for
pymoo's NSGA-III survival):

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

Per-maze defaults come from thesis Tables A.2 (chapter 4), A.3 (chapter 5) and A.4 / 6.2 (chapter 6, the default
for the multi-objective algorithms); see ``docs/algorithms.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

from ss_taichi.errors import InputError
from ss_taichi.evo.neat import NeatParams
from ss_taichi.evo.moo import SURVIVALS, TIE_BREAKS, ParetoReplacement, ReplacementPolicy, SpeciesReplacement
from ss_taichi.evo.novelty import METRICS, ArchiveParams
from ss_taichi.evo.scorers import (
    CLUSTER_SETS,
    EMPTY_PREDICTIONS,
    LC_COUNTS,
    PREDICT_FROM,
    RESCORE_AGAINST,
    LocalCompetition,
    MultiObjectiveScorer,
    NoveltyScorer,
    NoveltySurpriseScorer,
    ObjectiveScorer,
    RandomScorer,
    Scorer,
    SurpriseScorer,
)

__all__ = [
    "ALGORITHMS",
    "MAZES",
    "SearchParams",
    "defaults_for",
    "apply_overrides",
    "build_scorer",
    "build_policy",
    "validate",
    "validate_neat",
    "MULTI_OBJECTIVE",
]

#: Multi-objective algorithm -> its objectives (:data:`ss_taichi.evo.scorers.OBJECTIVES`).
MULTI_OBJECTIVE = {
    "ns-ss": ("novelty", "surprise"),
    "ns-lc": ("novelty", "local_competition"),
    "ss-lc": ("surprise", "local_competition"),
    "nss-lc": ("novelty_surprise", "local_competition"),
    "ns-ss-lc": ("novelty", "surprise", "local_competition"),
    "ssa-lc": ("surprise_archive", "local_competition"),
}
ALGORITHMS = ("os", "rs", "ns", "ss", "ss-r", "ss-np", "nss", *MULTI_OBJECTIVE)
MAZES = ("medium", "hard", "very_hard", "extremely_hard", "generated")
NORMALISATIONS = ("none", "running_max")


@dataclass(frozen=True)
class SearchParams:
    """All parameters of one experiment (frozen; build with :func:`defaults_for`, change with
    :func:`apply_overrides`). Field comments give the thesis source.

    Budget: ``generations * population_size`` evaluations in total, the initial population included (thesis §5.1.2:
    "300 generations (75,000 evaluations)").
    """

    algorithm: str = "ss"
    maze: str = "medium"
    population_size: int = 250          # Table A.1
    generations: int = 300              # Table A.2
    episode_steps: int = 400            # §4.1.1 (issue overrides Table A.2's 300 for medium/hard)
    n_ns: int = 15                      # Table A.2 n_NS
    k_ss: int = 200                     # Table A.2 / A.3 k_SS
    n_ss: int = 1                       # §4.1.3 (1 medium/hard, 2 harder mazes); 2 in chapter 5
    history: int = 2                    # h, §4.1.2 text (Table A.2 lists 1 for medium/hard; see docs)
    lam: float = 0.6                    # λ, Table A.3
    nss_normalise: str = "none"         # Eq. 3.3 is unnormalised
    metric: str = "euclidean"           # §4.1.2; "mean_abs" = original code (maze-domain.md §5)
    archive_threshold: float = 6.0      # Table A.1
    archive_floor: float = 0.25         # maze-domain.md §6.1
    archive_lower_after: int = 10
    archive_lower_factor: float = 0.95
    archive_raise_above: int = 4
    archive_raise_factor: float = 1.2
    kmeans_max_iter: int = 100
    #: What the surprise model clusters at each generation boundary of the steady-state loop (thesis silent,
    #: docs/algorithms.md decision 23): "population" = the P individuals alive at the boundary; "births" = the P
    #: offspring evaluated since the previous boundary (the generation's births, dead or alive).
    surprise_clusters: str = "population"
    #: What a re-score compares an individual's surprise with (thesis silent for the steady-state loop,
    #: docs/algorithms.md decision 25): "latest" = the current predictions (Fig. 3.2's re-evaluation of the whole
    #: population); "birth" = the predictions of its own generation (its score at birth, kept for life).
    surprise_rescore: str = "latest"
    #: The prediction of a cluster that no behaviour of the generation joined (thesis §7.1.1, docs/algorithms.md
    #: decision 26): "centroid" = extrapolated from its kept centroid (= that centroid); "hold" = its previous
    #: prediction, unmoved until the cluster is joined again.
    empty_cluster_prediction: str = "centroid"
    #: Which generations' clusters predict the surprise model's behaviours (docs/algorithms.md decision 27):
    #: "previous" = the two before the boundary population's own (Algorithm 2 lines 1, 6-7: the generation's
    #: clusters are stored for later, not used to predict it); "newest" = it and the one before (the default
    #: until 2026-12-15; stores and checkpoints written before the field existed used it).
    surprise_predict_from: str = "previous"
    n_lc: int = 5                       # local competition n_LC, Tables A.4 / 6.2 (10 for SS-LC)
    #: Neighbours of local competition from population ∪ archive (None = algorithm default: all but SS-LC).
    lc_archive: bool | None = None
    #: What local competition counts among the n_LC nearest (docs/algorithms.md decision 28): "not_better" = n_LC
    #: minus the neighbours closer to the goal (Algorithm 1 as printed: ties, clones included, count for the
    #: individual); "worse" = the neighbours farther from the goal (the text of §2.3.3 / §3.3.1, Lehman & Stanley
    #: 2011b: ties count for nobody).
    lc_count: str = "not_better"
    moea: str = "nsga2"                 # steady-state NSGA-II (§3.3); "nsga3" = pymoo NSGA-III survival (§7.1.3)
    moea_tie_break: str = "newborn"     # equally worst: remove the offspring if it is one of them, else the oldest
    nsga3_partitions: int = 12          # Das-Dennis partitions of the NSGA-III reference directions
    #: Re-score the population every ``compat_period`` births, as the original rtNEAT novelty loop does (which the
    #: thesis' software extends, Appendix A); False = only at generation boundaries (the minimum of Fig. 3.2).
    periodic_rescore: bool = True
    #: Re-estimate every species' average fitness after each bulk re-score. False = the original's behaviour
    #: (maze-domain.md §7.3: averages change only when members join or leave, so the roulette can use stale
    #: values); True matters most for surprise search, whose scores all change at each model update.
    species_refresh: bool = False
    #: Behaviour-space box ((x0, x1), (y0, y1)) for SS_r predictions (thesis maze sizes, §4.1.1).
    behaviour_bounds: tuple[tuple[float, float], tuple[float, float]] = ((0.0, 300.0), (0.0, 150.0))
    #: None = algorithm default (objective search does not stop, maze-domain.md §7.1; all others stop).
    stop_at_solution: bool | None = None
    #: Offspring proposed per run per lockstep round; 1 = exact steady state (see lockstep.py).
    offspring_per_step: int = 1
    record_positions: bool = True
    neat: NeatParams = field(default_factory=NeatParams)

    #: Fields added after results were first stored, with the value that reproduces the behaviour from before
    #: each existed where that differs from its default. Checkpoints and experiment stores written without the
    #: field are read with these values (:meth:`__setstate__`, ``Cell.matches_stored``).
    BEFORE_IT_EXISTED: ClassVar[dict[str, Any]] = {"surprise_predict_from": "newest"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update({**self.BEFORE_IT_EXISTED, **state})  # frozen: bypass __setattr__, as pickle does

    @property
    def max_evaluations(self) -> int:
        return self.generations * self.population_size

    @property
    def stops_at_solution(self) -> bool:
        return (self.algorithm != "os") if self.stop_at_solution is None else bool(self.stop_at_solution)

    @property
    def archive(self) -> ArchiveParams:
        return ArchiveParams(self.archive_threshold, self.archive_floor, self.archive_lower_after,
                             self.archive_lower_factor, self.archive_raise_above, self.archive_raise_factor,
                             self.metric)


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
    if algorithm not in ALGORITHMS:
        raise InputError("--algorithm", "", f"expected one of {', '.join(ALGORITHMS)}, got {algorithm!r}")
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
    validate(params)
    return params


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def validate(p: SearchParams) -> SearchParams:
    """Raise :class:`InputError` (source = the flag) for out-of-range or inconsistent values; return ``p``."""

    def need(cond: bool, name: str, message: str) -> None:
        if not cond:
            raise InputError(_flag(name), "", message)

    need(p.algorithm in ALGORITHMS, "algorithm", f"expected one of {', '.join(ALGORITHMS)}, got {p.algorithm!r}")
    need(isinstance(p.population_size, int) and p.population_size > 0, "population_size",
         f"must be a positive integer, got {p.population_size!r}")
    need(isinstance(p.generations, int) and p.generations >= 1, "generations",
         f"must be an integer >= 1, got {p.generations!r}")
    need(isinstance(p.episode_steps, int) and p.episode_steps > 0, "episode_steps",
         f"must be a positive integer, got {p.episode_steps!r}")
    need(isinstance(p.n_ns, int) and p.n_ns >= 1, "n_ns", f"must be an integer >= 1, got {p.n_ns!r}")
    need(isinstance(p.k_ss, int) and p.k_ss >= 1, "k_ss", f"must be an integer >= 1, got {p.k_ss!r}")
    need(isinstance(p.n_ss, int) and p.n_ss >= 1, "n_ss", f"must be an integer >= 1, got {p.n_ss!r}")
    need(p.n_ss <= p.k_ss, "n_ss", f"must be <= k_ss ({p.k_ss})")
    need(isinstance(p.history, int) and p.history >= 1, "history", f"must be an integer >= 1, got {p.history!r}")
    need(0.0 <= p.lam <= 1.0, "lam", f"must be in [0, 1], got {p.lam!r}")
    need(p.nss_normalise in NORMALISATIONS, "nss_normalise",
         f"expected one of {', '.join(NORMALISATIONS)}, got {p.nss_normalise!r}")
    need(p.metric in METRICS, "metric", f"expected one of {', '.join(METRICS)}, got {p.metric!r}")
    need(p.archive_threshold > 0, "archive_threshold", f"must be > 0, got {p.archive_threshold!r}")
    need(0 < p.archive_floor <= p.archive_threshold, "archive_floor",
         f"must be in (0, archive_threshold ({p.archive_threshold})], got {p.archive_floor!r}")
    need(isinstance(p.archive_lower_after, int) and p.archive_lower_after >= 1, "archive_lower_after",
         f"must be an integer >= 1, got {p.archive_lower_after!r}")
    need(0 < p.archive_lower_factor <= 1, "archive_lower_factor", f"must be in (0, 1], got {p.archive_lower_factor!r}")
    need(p.archive_raise_factor >= 1, "archive_raise_factor", f"must be >= 1, got {p.archive_raise_factor!r}")
    need(isinstance(p.archive_raise_above, int) and p.archive_raise_above >= 0, "archive_raise_above",
         f"must be an integer >= 0, got {p.archive_raise_above!r}")
    need(isinstance(p.kmeans_max_iter, int) and p.kmeans_max_iter >= 1, "kmeans_max_iter",
         f"must be an integer >= 1, got {p.kmeans_max_iter!r}")
    for name, choices in (("surprise_clusters", CLUSTER_SETS), ("surprise_rescore", RESCORE_AGAINST),
                          ("empty_cluster_prediction", EMPTY_PREDICTIONS), ("surprise_predict_from", PREDICT_FROM),
                          ("lc_count", LC_COUNTS)):
        value = getattr(p, name)
        need(value in choices, name, f"expected one of {', '.join(choices)}, got {value!r}")
    try:
        (x0, x1), (y0, y1) = p.behaviour_bounds
        bounds_ok = all(math.isfinite(v) for v in (x0, x1, y0, y1)) and x0 < x1 and y0 < y1
    except (TypeError, ValueError):
        bounds_ok = False
    need(bounds_ok, "behaviour_bounds",
         f"expected ((x0, x1), (y0, y1)) with x0 < x1 and y0 < y1, got {p.behaviour_bounds!r}")
    need(isinstance(p.offspring_per_step, int) and 1 <= p.offspring_per_step <= p.population_size,
         "offspring_per_step", f"must be an integer in [1, population_size ({p.population_size})], "
         f"got {p.offspring_per_step!r}")
    need(isinstance(p.n_lc, int) and p.n_lc >= 1, "n_lc", f"must be an integer >= 1, got {p.n_lc!r}")
    need(p.periodic_rescore in (True, False), "periodic_rescore",
         f"must be true or false, got {p.periodic_rescore!r}")
    need(p.species_refresh in (True, False), "species_refresh",
         f"must be true or false, got {p.species_refresh!r}")
    need(p.lc_archive in (None, True, False), "lc_archive", f"must be true, false or null, got {p.lc_archive!r}")
    need(p.moea in SURVIVALS, "moea", f"expected one of {', '.join(SURVIVALS)}, got {p.moea!r}")
    need(p.moea == "nsga2" or p.algorithm in MULTI_OBJECTIVE, "moea",
         f"{p.moea} needs a multi-objective algorithm ({', '.join(MULTI_OBJECTIVE)}), got {p.algorithm!r}")
    need(p.moea_tie_break in TIE_BREAKS, "moea_tie_break",
         f"expected one of {', '.join(TIE_BREAKS)}, got {p.moea_tie_break!r}")
    need(isinstance(p.nsga3_partitions, int) and p.nsga3_partitions >= 1, "nsga3_partitions",
         f"must be an integer >= 1, got {p.nsga3_partitions!r}")
    validate_neat(p.neat)
    return p


def validate_neat(n: NeatParams) -> NeatParams:
    """Raise :class:`InputError` (source = the flag) for out-of-range NEAT genome parameters; return ``n``."""

    def need(cond: bool, name: str, message: str) -> None:
        if not cond:
            raise InputError(_flag(name), "", message)

    for name in ("survival_thresh", "mutate_only_prob", "mutate_link_weights_prob", "mutate_toggle_enable_prob",
                 "mutate_gene_reenable_prob", "mutate_add_node_prob", "mutate_add_link_prob",
                 "interspecies_mate_rate", "mate_multipoint_prob", "mate_multipoint_avg_prob", "mate_only_prob",
                 "recur_only_prob"):
        v = getattr(n, name)
        need(0.0 <= v <= 1.0, name, f"must be a probability in [0, 1], got {v!r}")
    need(n.compat_threshold > 0, "compat_threshold", f"must be > 0, got {n.compat_threshold!r}")
    need(n.compat_floor > 0, "compat_floor", f"must be > 0, got {n.compat_floor!r}")
    need(n.compat_step >= 0, "compat_step", f"must be >= 0, got {n.compat_step!r}")
    need(isinstance(n.compat_period, int) and n.compat_period >= 1, "compat_period",
         f"must be an integer >= 1, got {n.compat_period!r}")
    need(isinstance(n.species_target, int) and n.species_target >= 1, "species_target",
         f"must be an integer >= 1, got {n.species_target!r}")
    need(n.weight_mut_power >= 0, "weight_mut_power", f"must be >= 0, got {n.weight_mut_power!r}")
    need(isinstance(n.newlink_tries, int) and n.newlink_tries >= 1, "newlink_tries",
         f"must be an integer >= 1, got {n.newlink_tries!r}")
    need(isinstance(n.innovation_reset_births, int) and n.innovation_reset_births >= 0, "innovation_reset_births",
         f"must be an integer >= 0, got {n.innovation_reset_births!r}")
    return n


def apply_overrides(params, overrides: Mapping[str, Any] | argparse.Namespace | None, validator=None):
    """Return ``params`` with ``overrides`` applied and validated.

    ``params`` is a frozen parameter dataclass with a ``neat`` field (:class:`SearchParams`, or the soft-robot
    :class:`ss_taichi.evo.soft.SoftSearchParams`); ``validator`` defaults to :func:`validate`.
    ``overrides`` maps field names (``n_ss`` or ``n-ss``; NEAT fields by their own name or as ``neat.<name>``)
    to values; ``None`` values are ignored so that an ``argparse.Namespace`` with unset flags can be passed
    directly. Unknown names raise :class:`InputError`.
    """
    validator = validator or validate
    if overrides is None:
        return validator(params)
    top_fields = {f.name for f in dataclasses.fields(params)} - {"neat"}
    neat_fields = {f.name for f in dataclasses.fields(params.neat)}
    items = vars(overrides).items() if isinstance(overrides, argparse.Namespace) else overrides.items()
    top: dict[str, Any] = {}
    neat: dict[str, Any] = {}
    strict = not isinstance(overrides, argparse.Namespace)
    for raw, value in items:
        if value is None:
            continue
        name = raw.replace("-", "_")
        if name.startswith("neat."):
            name = name[5:]
            target = neat if name in neat_fields else None
        elif name in top_fields:
            target = top
        elif name in neat_fields:
            target = neat
        else:
            target = None
        if target is None:
            if strict:
                raise InputError(_flag(name), "", "unknown parameter")
            continue  # a Namespace also carries unrelated flags (e.g. --arch)
        target[name] = value
    if neat:
        top["neat"] = dataclasses.replace(params.neat, **neat)
    return validator(dataclasses.replace(params, **top))


def build_scorer(p: SearchParams) -> Scorer:
    """The scorer composition of ``p.algorithm`` (see the module table)."""
    validate(p)

    def surprise(mode: str) -> SurpriseScorer:
        return SurpriseScorer(k=p.k_ss, n=p.n_ss, h=p.history, mode=mode, metric=p.metric,
                              bounds=p.behaviour_bounds, max_iter=p.kmeans_max_iter,
                              cluster_on=p.surprise_clusters, rescore_against=p.surprise_rescore,
                              empty_predictions=p.empty_cluster_prediction, predict_from=p.surprise_predict_from)

    if p.algorithm == "os":
        return ObjectiveScorer()
    if p.algorithm == "rs":
        return RandomScorer()
    if p.algorithm == "ns":
        return NoveltyScorer(k=p.n_ns, archive=p.archive)
    if p.algorithm == "ss":
        return surprise("predict")
    if p.algorithm == "ss-r":
        return surprise("random")
    if p.algorithm == "ss-np":
        return surprise("current")
    if p.algorithm == "nss":
        return NoveltySurpriseScorer(NoveltyScorer(k=p.n_ns, archive=p.archive), surprise("predict"),
                                     lam=p.lam, normalise=p.nss_normalise)
    if p.algorithm in MULTI_OBJECTIVE:
        objectives = MULTI_OBJECTIVE[p.algorithm]
        use_archive = (p.algorithm != "ss-lc") if p.lc_archive is None else bool(p.lc_archive)
        needs_novelty = bool({"novelty", "novelty_surprise", "surprise_archive"} & set(objectives)) or (
            "local_competition" in objectives and use_archive)
        needs_surprise = bool({"surprise", "novelty_surprise", "surprise_archive"} & set(objectives))
        lc = LocalCompetition(p.n_lc, use_archive, p.metric, p.lc_count) if "local_competition" in objectives else None
        return MultiObjectiveScorer(objectives,
                                    novelty=NoveltyScorer(k=p.n_ns, archive=p.archive) if needs_novelty else None,
                                    surprise=surprise("predict") if needs_surprise else None, lc=lc, lam=p.lam,
                                    normalise=p.nss_normalise)
    raise InputError("--algorithm", "", f"expected one of {', '.join(ALGORITHMS)}, got {p.algorithm!r}")


def build_policy(p: SearchParams) -> ReplacementPolicy:
    """Who breeds and who is removed: rtNEAT species replacement for single scores, steady-state NSGA-II (or
    NSGA-III with ``moea="nsga3"``) for the multi-objective algorithms."""
    if p.algorithm in MULTI_OBJECTIVE:
        return ParetoReplacement(p.moea, p.moea_tie_break, p.nsga3_partitions)
    return SpeciesReplacement()
