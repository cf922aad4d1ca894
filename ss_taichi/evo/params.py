"""Parameters of the steady-state search loop, shared by every domain: the class, its validation, and overrides.

A domain subclasses :class:`SteadyStateParams` with its own fields and per-instance thesis defaults (the maze:
:mod:`ss_taichi.maze.params`); :func:`apply_overrides` applies command-line flags or experiment-file values to
any such class, NEAT fields included. Validation errors name the flag the user can type
(:func:`ss_taichi.errors.require`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

from ss_taichi.errors import InputError, flag_of, require
from ss_taichi.evo.algorithms import ALGORITHMS, MAP_ELITES, MULTI_OBJECTIVE, lookup, require_pyribs
from ss_taichi.evo.local_competition import LC_COUNTS, LC_SPACES
from ss_taichi.evo.neat import NeatParams
from ss_taichi.evo.novelty import METRICS, ArchiveParams
from ss_taichi.evo.replacement import BREEDINGS, SURVIVALS, TIE_BREAKS
from ss_taichi.evo.scorers import (
    CLUSTER_SETS,
    EMPTY_PREDICTIONS,
    INITIAL_UPDATES,
    PREDICT_FROM,
    RESCORE_AGAINST,
    SURPRISE_DEVIATIONS,
    SURPRISE_MODELS,
)
from ss_taichi.evo.surprise import HEATMAP_CELL

__all__ = ["SteadyStateParams", "validate_steady_state", "validate_neat", "validate_map_elites",
           "apply_overrides", "as_recorded_before", "completed_record", "NORMALISATIONS",
           "validate_surprise_variants", "validate_surprise_model"]

NORMALISATIONS = ("none", "running_max")


@dataclass(frozen=True)
class SteadyStateParams:
    """The domain-neutral parameters of a steady-state search (frozen; a domain subclasses it with its own fields
    and thesis defaults, e.g. :class:`ss_taichi.maze.params.SearchParams`; change with :func:`apply_overrides`).
    Field comments give the thesis source.

    Budget: ``generations * population_size`` evaluations in total, the initial population included (thesis §5.1.2:
    "300 generations (75,000 evaluations)").

    Class attributes a domain sets (not fields, so not part of stored parameters): ``OBJECTIVE_OFFSET`` and
    ``OBJECTIVE_FLOOR``, objective search's fitness ``max(quality + offset, floor)``
    (:class:`~ss_taichi.evo.scorers.ObjectiveScorer`).
    """

    OBJECTIVE_OFFSET: ClassVar[float] = 0.0
    OBJECTIVE_FLOOR: ClassVar[float] = -math.inf

    algorithm: str = "ss"
    population_size: int = 250          # Table A.1
    generations: int = 300              # Table A.2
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
    #: How many generations of the surprise model the initial population is (docs/algorithms.md decision 29):
    #: "once" = one ("in the first two generations the algorithm performs mere random search", §4.1.2; Algorithm 2
    #: lines 2-4): the boundary at births 0, before any offspring, updates the novelty archive but not the surprise
    #: model; "twice" = that boundary clusters the initial population again (the default until 2026-12-20; stores
    #: and checkpoints written before the field existed used it).
    surprise_initial_update: str = "once"
    n_lc: int = 5                       # local competition n_LC, Tables A.4 / 6.2 (10 for SS-LC)
    #: Neighbours of local competition from population ∪ archive (None = algorithm default: all but SS-LC).
    lc_archive: bool | None = None
    #: What local competition counts among the n_LC nearest (docs/algorithms.md decision 28): "not_better" = n_LC
    #: minus the neighbours closer to the goal (Algorithm 1 as printed: ties, clones included, count for the
    #: individual); "worse" = the neighbours farther from the goal (the text of §2.3.3 / §3.3.1, Lehman & Stanley
    #: 2011b: ties count for nobody).
    lc_count: str = "not_better"
    #: The surprise prediction model m of Eq. 3.1 (thesis §7.1.1, docs/algorithms.md decision 31): "linear" (the
    #: thesis'), "quadratic" (least squares through the last h >= 3) or "ensemble" (persistence, linear and, for
    #: h >= 3, quadratic, weighted by their past accuracy).
    surprise_model: str = "linear"
    #: How surprise measures deviation (thesis §7.1.1, Fig. 7.1; decision 32): "distance" (Eq. 3.2) or "heatmap"
    #: (1 - H_t at the individual's cell of a predicted heatmap over behaviour_bounds).
    surprise_deviation: str = "distance"
    #: Heatmap cell side in behaviour units (surprise_deviation="heatmap"): the heatmap analysis' grid.
    heatmap_cell: float = HEATMAP_CELL
    #: Where local competition takes its n_LC neighbours (thesis §7.1.3; decision 33): "behaviour" (Algorithm 1) or
    #: "prediction" (around the individual's nearest surprise prediction; ss-lc, nss-lc, ns-ss-lc).
    lc_space: str = "behaviour"
    moea: str = "nsga2"                 # steady-state NSGA-II (§3.3); "nsga3" = pymoo NSGA-III survival (§7.1.3)
    moea_tie_break: str = "newborn"     # equally worst: remove the offspring if it is one of them, else the oldest
    nsga3_partitions: int = 12          # Das-Dennis partitions of the NSGA-III reference directions
    #: Who breeds in the multi-objective algorithms (docs/algorithms.md decisions 19 and 30): "species" = rtNEAT's
    #: species roulette and in-species reproduction, on a NEAT fitness from the Pareto rank and crowding distance
    #: (the thesis' steady-state NEAT loop with NSGA-II's ranking: §5.1.1, §6.1.1, Appendix A.1); "tournament" =
    #: two binary tournaments over the whole population, crossed whatever their species (the default until
    #: 2026-12-20; stores and checkpoints written before the field existed used it). Removal is NSGA-II's in both.
    moea_breeding: str = "species"
    #: Re-score the population every ``compat_period`` births, as the original rtNEAT novelty loop does (which the
    #: thesis' software extends, Appendix A); False = only at generation boundaries (the minimum of Fig. 3.2).
    periodic_rescore: bool = True
    #: Re-estimate every species' average fitness after each bulk re-score. False = the original's behaviour
    #: (maze-domain.md §7.3: averages change only when members join or leave, so the roulette can use stale
    #: values); True matters most for surprise search, whose scores all change at each model update.
    species_refresh: bool = False
    #: Behaviour-space box ((x0, x1), (y0, y1)) for SS_r predictions (default: the medium maze, §4.1.1).
    behaviour_bounds: tuple[tuple[float, float], tuple[float, float]] = ((0.0, 300.0), (0.0, 150.0))
    #: None = algorithm default (objective search does not stop, maze-domain.md §7.1; all others stop).
    stop_at_solution: bool | None = None
    #: Offspring proposed per run per lockstep round; 1 = exact steady state (see lockstep.py).
    offspring_per_step: int = 1
    record_positions: bool = True
    #: MAP-Elites (``me``, ``ns-me``, ``ss-me``; thesis §7.1.3, docs/algorithms.md decisions 34-41): cells per axis
    #: of the grid over ``behaviour_bounds`` (20: 10-unit cells on the 200 x 200 mazes, below the robot's 16-unit
    #: diameter; 400 cells, more than a population), offspring per round (None = ``population_size``: a round is a
    #: generation of evaluations) and the size of the novelty / surprise selection tournament.
    me_bins: int = 20
    me_batch: int | None = None
    me_tournament: int = 2
    neat: NeatParams = field(default_factory=NeatParams)

    #: Fields added after results were first stored, with the value that reproduces the behaviour from before
    #: each existed where that differs from its default. Checkpoints and experiment stores written without the
    #: field are read with these values (:meth:`__setstate__`, ``Cell.matches_stored``).
    BEFORE_IT_EXISTED: ClassVar[dict[str, Any]] = {"surprise_predict_from": "newest",
                                                   "surprise_initial_update": "twice",
                                                   "moea_breeding": "tournament"}

    #: Fields only a surprise model reads, and fields only the multi-objective replacement policy reads.
    SURPRISE_FIELDS: ClassVar[tuple[str, ...]] = ("k_ss", "n_ss", "history", "kmeans_max_iter", "surprise_clusters",
                                                  "surprise_rescore", "empty_cluster_prediction",
                                                  "surprise_predict_from", "surprise_initial_update")
    # (surprise_model, surprise_deviation, heatmap_cell and lc_space are not inert anywhere: another value than
    # their default, which is the behaviour from before they existed, is refused where it cannot apply)
    MOEA_FIELDS: ClassVar[tuple[str, ...]] = ("moea", "moea_tie_break", "nsga3_partitions", "moea_breeding")

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update({**self.BEFORE_IT_EXISTED, **state})  # frozen: bypass __setattr__, as pickle does

    def inert_fields(self) -> frozenset[str]:
        """The fields that cannot change this algorithm's runs: the surprise model's without one, the
        multi-objective policy's for a single-score algorithm. An experiment store written before such a field
        existed stays resumable whatever its new default (``Cell.matches_stored``): novelty search's rows do not
        depend on how the Pareto algorithms breed."""
        if self.algorithm in MAP_ELITES:  # no replacement policy; a surprise model in ss-me only
            return frozenset(set(self.MOEA_FIELDS) | (set() if self.algorithm == "ss-me" else set(self.SURPRISE_FIELDS)))
        algorithm = lookup(self.algorithm)
        inert = set() if algorithm.uses_surprise else set(self.SURPRISE_FIELDS)
        return frozenset(inert if algorithm.multi_objective else inert | set(self.MOEA_FIELDS))

    def validate(self) -> SteadyStateParams:
        """Raise :class:`InputError` naming the flag of the first bad value; return ``self`` (a domain's subclass
        extends this with its own fields)."""
        return validate_steady_state(self)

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



def validate_steady_state(p: SteadyStateParams) -> SteadyStateParams:
    """Raise :class:`InputError` (source = the flag) for out-of-range or inconsistent values of the neutral
    fields; return ``p`` (a domain's ``validate`` calls this, then checks its own fields)."""
    need = require

    known = ALGORITHMS + MAP_ELITES
    need(p.algorithm in known, "algorithm", f"expected one of {', '.join(known)}, got {p.algorithm!r}")
    need(isinstance(p.population_size, int) and p.population_size > 0, "population_size",
         f"must be a positive integer, got {p.population_size!r}")
    need(isinstance(p.generations, int) and p.generations >= 1, "generations",
         f"must be an integer >= 1, got {p.generations!r}")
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
                          ("surprise_initial_update", INITIAL_UPDATES), ("lc_count", LC_COUNTS),
                          ("surprise_model", SURPRISE_MODELS), ("surprise_deviation", SURPRISE_DEVIATIONS),
                          ("lc_space", LC_SPACES)):
        value = getattr(p, name)
        need(value in choices, name, f"expected one of {', '.join(choices)}, got {value!r}")
    validate_surprise_variants(p)
    try:
        (x0, x1), (y0, y1) = p.behaviour_bounds
        bounds_ok = all(math.isfinite(v) for v in (x0, x1, y0, y1)) and x0 < x1 and y0 < y1
    except (TypeError, ValueError):
        bounds_ok = False
    need(bounds_ok, "behaviour_bounds",
         f"expected ((x0, x1), (y0, y1)) with x0 < x1 and y0 < y1, got {p.behaviour_bounds!r}")
    need(isinstance(p.offspring_per_step, int) and 1 <= p.offspring_per_step <= p.population_size,
         "offspring_per_step", f"must be an integer in [1, {flag_of('population_size')} ({p.population_size})], "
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
    need(p.moea_breeding in BREEDINGS, "moea_breeding",
         f"expected one of {', '.join(BREEDINGS)}, got {p.moea_breeding!r}")
    validate_map_elites(p)
    validate_neat(p.neat)
    return p


def _integer(v, low: int) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= low


def validate_map_elites(p) -> None:
    """The MAP-Elites fields ``me_batch`` and ``me_tournament`` (every parameter class that has them) and, for a
    MAP-Elites ``algorithm``, that pyribs is installed (:func:`~ss_taichi.evo.algorithms.require_pyribs`);
    ``me_bins`` where the class has it."""
    need = require
    if hasattr(p, "me_bins"):
        need(_integer(p.me_bins, 1), "me_bins", f"must be an integer >= 1, got {p.me_bins!r}")
    need(p.me_batch is None or _integer(p.me_batch, 1), "me_batch",
         f"must be an integer >= 1 or null (= {flag_of('population_size')}), got {p.me_batch!r}")
    need(_integer(p.me_tournament, 1), "me_tournament", f"must be an integer >= 1, got {p.me_tournament!r}")
    if p.algorithm in MAP_ELITES:
        require_pyribs("--algo", p.algorithm)


#: The algorithms with a surprise prediction model (surprise_model applies), with a surprise score whose deviation
#: can be a heatmap (ss-np: the newest map), and with local competition next to a surprise model (lc_space).
PREDICTING = ("ss", "nss", "ns-ss", "ss-lc", "nss-lc", "ns-ss-lc", "ssa-lc")
HEATMAP_ALGORITHMS = ("ss", "ss-np", "nss", "ns-ss", "ss-lc", "nss-lc", "ns-ss-lc")
PREDICTION_LC = ("ss-lc", "nss-lc", "ns-ss-lc")


def validate_surprise_model(p, predicting: tuple[str, ...]) -> None:
    """``p.surprise_model`` (decision 31) against ``p.algorithm`` and ``p.history``; ``predicting``: the algorithms
    of ``p``'s domain that have a prediction model (shared with the soft robots' parameters)."""
    need = require
    if p.surprise_model == "linear":
        return
    need(p.surprise_model in SURPRISE_MODELS, "surprise_model",
         f"expected one of {', '.join(SURPRISE_MODELS)}, got {p.surprise_model!r}")
    need(p.algorithm in predicting, "surprise_model",
         f"{p.surprise_model} needs an algorithm with a prediction model ({', '.join(predicting)}), "
         f"got {p.algorithm!r}")
    need(p.surprise_model != "quadratic" or p.history >= 3, "surprise_model",
         f"quadratic needs {flag_of('history')} >= 3, got {p.history}")
    need(p.surprise_model != "ensemble" or p.history >= 2, "surprise_model",
         f"ensemble needs {flag_of('history')} >= 2, got {p.history}")


def validate_surprise_variants(p) -> None:
    """The surprise variants of issue 22 (decisions 31-33): each is an error where it cannot apply (another value
    than the default names the flag), so that a setting is never silently ignored."""
    need = require
    algo = p.algorithm
    validate_surprise_model(p, PREDICTING)
    if p.surprise_deviation != "distance":
        need(algo in HEATMAP_ALGORITHMS, "surprise_deviation",
             f"heatmap needs one of {', '.join(HEATMAP_ALGORITHMS)}, got {algo!r}")
        need(isinstance(p.heatmap_cell, (int, float)) and not isinstance(p.heatmap_cell, bool)
             and math.isfinite(p.heatmap_cell) and p.heatmap_cell > 0, "heatmap_cell",
             f"must be a positive number, got {p.heatmap_cell!r}")
        need(p.empty_cluster_prediction == "centroid", "empty_cluster_prediction",
             "hold needs surprise_deviation=distance (a heatmap has no clusters)")
    if p.lc_space != "behaviour":
        need(algo in PREDICTION_LC, "lc_space", f"prediction needs one of {', '.join(PREDICTION_LC)}, got {algo!r}")
        need(p.surprise_deviation == "distance", "lc_space",
             "prediction needs surprise_deviation=distance (a heatmap has no prediction points)")


def validate_neat(n: NeatParams) -> NeatParams:
    """Raise :class:`InputError` (source = the flag) for out-of-range NEAT genome parameters; return ``n``."""
    need = require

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

    ``params`` is a frozen parameter dataclass with a ``neat`` field (a domain's :class:`SteadyStateParams`
    subclass, or the soft robots' generational parameters); ``validator`` is the domain's validation
    (default: ``params.validate()`` if the class has one, else :func:`validate_steady_state`).
    ``overrides`` maps field names (``n_ss`` or ``n-ss``; NEAT fields by their own name or as ``neat.<name>``)
    to values; ``None`` values are ignored so that an ``argparse.Namespace`` with unset flags can be passed
    directly. Unknown names raise :class:`InputError`.
    """
    validator = validator or getattr(type(params), "validate", None) or validate_steady_state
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
                raise InputError(flag_of(name), "", "unknown parameter")
            continue  # a Namespace also carries unrelated flags (e.g. --arch)
        target[name] = value
    if neat:
        top["neat"] = dataclasses.replace(params.neat, **neat)
    return validator(dataclasses.replace(params, **top))


def as_recorded_before(params, recorded: Mapping[str, Any]):
    """``params`` as the run that ``recorded`` describes was started: each field of ``BEFORE_IT_EXISTED`` that
    ``recorded`` lacks set to its value from before it existed, and each field of ``EARLIER_DEFAULTS`` that
    ``recorded`` holds at its earlier default set to it (a run started before the default changed), in ``params``
    and in its nested parameter classes (``neat``). ``recorded``: the JSON of parameters of the same class that an
    earlier version wrote (a run directory's ``config.json``). Resuming such a run, its checkpoint's parameters
    read these values (:meth:`__setstate__`, or the pickled field)."""
    cls = type(params)
    changes = {k: v for k, v in getattr(cls, "BEFORE_IT_EXISTED", {}).items() if k not in recorded}
    changes.update({k: v for k, v in getattr(cls, "EARLIER_DEFAULTS", {}).items()
                    if k in recorded and recorded[k] == json.loads(json.dumps(v))})
    for item in dataclasses.fields(params):
        value = getattr(params, item.name)
        if dataclasses.is_dataclass(value) and isinstance(recorded.get(item.name), Mapping):
            nested = as_recorded_before(value, recorded[item.name])
            if nested is not value:
                changes[item.name] = nested
    return dataclasses.replace(params, **changes) if changes else params


def completed_record(params, recorded: Mapping[str, Any]) -> dict:
    """``recorded`` (as in :func:`as_recorded_before`) with the fields added since at the values that reproduce the
    behaviour from before they existed (``BEFORE_IT_EXISTED``, else the default; NEAT fields likewise), to compare
    with the JSON of ``params``. A field that was removed since stays in, so that it compares unequal."""
    params_type = type(params)
    before = json.loads(json.dumps({**dataclasses.asdict(params_type()),
                                    **getattr(params_type, "BEFORE_IT_EXISTED", {})}))
    return _completed(dict(recorded), before)


def _completed(recorded: dict, before: dict) -> dict:
    out = {**before, **recorded}
    for k, v in recorded.items():
        if isinstance(v, dict) and isinstance(before.get(k), dict):
            out[k] = _completed(v, before[k])
    return out
