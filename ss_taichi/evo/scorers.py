"""Scorers: the pluggable reward of each search method, behind a name registry.

Every algorithm in :mod:`ss_taichi.evo.algorithms` is the same steady-state NEAT loop with a different scorer.
A scorer works on *batches of runs*: each call takes one list entry per run so that the driver can score the
offspring of many lock-stepped runs together. Per-run state (an archive, a surprise model) is created by
:meth:`Scorer.new_state` and lives inside the run, so it is pickled with it.

Call protocol used by :class:`ss_taichi.evo.steady_state.SteadyStateRun` (maze-domain.md §7.2–§7.3, thesis Fig. 3.2):

1. ``begin`` once on the evaluated initial population (surprise: initial model update, generation 0).
2. ``score`` on the initial population, then ``update_model(initial=True)`` (novelty: first admission pass).
3. At each birth ``n`` with ``n % P == 0``: ``update_model(initial=False, birth_counts=[n, ...])``; if
   ``rescore_after_update`` the runs whose model changed are re-scored at once (thesis Fig. 3.2 re-evaluates after
   each model update). At ``n = 0`` the population is still the initial one: novelty updates its threshold and
   archive (the original's ``end_of_gen_steady`` at offspring 0), while the surprise model, which ``begin`` already
   built from it, is left alone (``initial_update="once"``; docs/algorithms.md decision 29).
4. Every ``compat_period`` births the population is re-scored (``score(..., rescore=True)``).
5. Each offspring is scored once at birth (``rescore=False``), with itself in the population.

Scores are maximised.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ss_taichi.evo.local_competition import (
    LocalCompetition,
    lc_counts,
    lc_flags,
    local_competition,
    prediction_centres,
)
from ss_taichi.evo.novelty import (
    ArchiveParams,
    NoveltyArchive,
    knn_mean,
    knn_means_many,
)
from ss_taichi.evo.surprise import (
    HEATMAP_CELL,
    SURPRISE_DEVIATIONS,
    SURPRISE_MODELS,
    SurpriseModel,
    ensemble_members,
    surprise_scores,
)

__all__ = [
    "ScoreBatch",
    "Scorer",
    "ObjectiveScorer",
    "RandomScorer",
    "NoveltyScorer",
    "SurpriseScorer",
    "NoveltySurpriseScorer",
    "MultiObjectiveScorer",
    "OBJECTIVES",
    "CLUSTER_SETS",
    "RESCORE_AGAINST",
    "EMPTY_PREDICTIONS",
    "PREDICT_FROM",
    "INITIAL_UPDATES",
    "SURPRISE_MODELS",
    "SURPRISE_DEVIATIONS",
    "SCORERS",
    "make_scorer",
]


@dataclass
class ScoreBatch:
    """Inputs of one run for :meth:`Scorer.score`.

    Attributes:
        slots: ``(q,)`` population slots of the individuals being scored.
        behaviour: ``(q, 2)`` their behaviours (e.g. the maze's final positions).
        quality: ``(q,)`` their qualities (maximised; the domain's measure of success, e.g. minus the maze's
            final distance to the goal).
        population: ``(C, 2)`` behaviours of the current population (queries included); rows of free slots
            hold ``inf`` and must be ignored (they never rank among the nearest).
        population_quality: ``(C,)`` qualities of the same slots (local competition), or ``None`` when the
            driver does not provide them.
    """

    slots: np.ndarray
    behaviour: np.ndarray
    quality: np.ndarray
    population: np.ndarray
    population_quality: np.ndarray | None = None


def live_rows(population: np.ndarray, *columns: np.ndarray):
    """The rows of ``(C, d)`` ``population`` that are not free slots (a finite first coordinate), and with
    ``columns`` the same rows of each ``(C,)`` column as well (a tuple). In the steady state every slot is taken
    when a newborn is scored, and returning the arrays themselves then saves a boolean index (3x the mask's cost)."""
    live = np.isfinite(population[:, 0])
    if live.all():
        return (population, *columns) if columns else population
    return (population[live], *(c[live] for c in columns)) if columns else population[live]


class Scorer(ABC):
    """Base class: batch scoring over runs; ``states`` and ``rngs`` are aligned with ``batches``."""

    name: ClassVar[str] = ""
    #: Re-score the population right after each generation's model update.
    rescore_after_update: ClassVar[bool] = False

    def new_state(self, capacity: int) -> Any:
        """Per-run state (``capacity`` = maximum population slots)."""
        return None

    #: Number of objectives: 1 = a ``(q,)`` score per individual; ``m > 1`` = ``(q, m)`` objective vectors
    #: (:class:`MultiObjectiveScorer`, ranked by a Pareto replacement policy, :mod:`ss_taichi.evo.replacement`).
    n_objectives: int = 1

    def begin(self, states: list, populations: list[np.ndarray], rngs: list[np.random.Generator], *,
              qualities: list[np.ndarray] | None = None) -> None:
        """Called once on the evaluated initial population, before its first scoring.

        ``qualities`` (optional, aligned with ``populations``): ``(P,)`` qualities.
        """

    def update_model(self, states: list, populations: list[np.ndarray], rngs: list[np.random.Generator],
                     *, initial: bool, qualities: list[np.ndarray] | None = None,
                     births: list[np.ndarray] | None = None,
                     birth_counts: list[int] | None = None) -> list[bool] | None:
        """Generation boundary (every ``P`` births; ``initial`` = right after the initial scoring).

        ``qualities`` (optional, aligned with ``populations``): ``(P,)`` qualities (stored with
        archived behaviours for local competition). ``births`` (optional, steady-state drivers): ``(<= P, 2)``
        behaviours of the individuals evaluated since the previous boundary, oldest first; a generational driver
        omits it (its population *is* the generation). ``birth_counts`` (optional, steady-state drivers): each
        run's number of births before this boundary (0 = its population is still the initial one).

        Returns, per run, whether its model changed (the driver re-scores only those runs when
        :attr:`rescore_after_update`), or ``None``: every run's did.
        """
        return None

    @abstractmethod
    def score(self, states: list, batches: list[ScoreBatch], rngs: list[np.random.Generator], *,
              rescore: bool) -> list[np.ndarray]:
        """Return one ``(q,)`` float64 score array per run."""

    def stats(self, state: Any) -> dict[str, float]:
        """Scalar per-run statistics for the per-generation log (e.g. archive size)."""
        return {}

    #: the novelty k-nearest-neighbour means of a batch of runs: :func:`~ss_taichi.evo.novelty.knn_means_many`, or
    #: an engine's twin (:meth:`use_engine`; the same scores, bit for bit)
    knn_means_many = staticmethod(knn_means_many)

    def use_engine(self, engine) -> None:
        """Compute the scores' batched hot loops with ``engine`` (an :class:`~ss_taichi.evo.engines.Engine`) from
        now on, and so do the scorers this one is made of."""
        self.knn_means_many = engine.knn_means_many
        for part in vars(self).values():
            if isinstance(part, Scorer):
                part.use_engine(engine)


class ObjectiveScorer(Scorer):
    """Objective search (OS, thesis §4.1.2): fitness ``max(quality + offset, floor)``.

    The domain chooses ``offset`` and ``floor`` (:mod:`ss_taichi.domains`): the maze's quality is minus the final
    distance to the goal ``d``, and ``offset = 300, floor = 0.1`` give the benchmark's ``max(300 - d, 0.1)``
    (maze-domain.md §4); the defaults leave the quality as it is.
    """

    name = "objective"

    def __init__(self, offset: float = 0.0, floor: float = -np.inf) -> None:
        self.offset = offset
        self.floor = floor

    def __setstate__(self, state: dict) -> None:
        if "max_fitness" in state:  # pickled when the scorer took goal distances: max(max_fitness - d, floor)
            state["offset"] = state.pop("max_fitness")
        self.__dict__.update(state)

    def score(self, states, batches, rngs, *, rescore):
        return [np.maximum(np.asarray(b.quality, np.float64) + self.offset, self.floor) for b in batches]


class RandomScorer(Scorer):
    """Random search (RS): a U[0, 1) score drawn once per individual at birth and kept (thesis §4.1.2)."""

    name = "random"

    def new_state(self, capacity):
        return np.zeros(capacity)

    def score(self, states, batches, rngs, *, rescore):
        out = []
        for values, b, rng in zip(states, batches, rngs):
            if not rescore:
                values[b.slots] = rng.random(len(b.slots))
            out.append(values[b.slots].copy())
        return out


@dataclass
class _NoveltyState:
    archive: NoveltyArchive


class NoveltyScorer(Scorer):
    """Novelty search (NS), Eq. 2.3: mean distance to the ``k`` nearest of archive ∪ population (self included)."""

    name = "novelty"

    def __init__(self, k: int = 15, archive: ArchiveParams | None = None) -> None:
        self.k = k
        self.archive_params = archive or ArchiveParams()

    def new_state(self, capacity):
        return _NoveltyState(NoveltyArchive(self.archive_params))

    def update_model(self, states, populations, rngs, *, initial, qualities=None, births=None, birth_counts=None):
        # every boundary, births 0 included: the original calls end_of_gen_steady at offspring_count % P == 0
        for j, (st, pop) in enumerate(zip(states, populations)):
            if not initial:
                st.archive.update_threshold()
            st.archive.admission_pass(pop, None if qualities is None else qualities[j])
        return None

    def score(self, states, batches, rngs, *, rescore):
        refs = []
        for st, b in zip(states, batches):
            pop = live_rows(b.population)
            refs.append(np.concatenate([st.archive.points, pop]) if st.archive.size else pop)
        return self.knn_means_many([b.behaviour for b in batches], refs, self.k, self.archive_params.metric)

    def stats(self, state):
        return {"archive_size": float(state.archive.size), "archive_threshold": state.archive.threshold}


#: What :class:`SurpriseScorer` clusters at a steady-state generation boundary (docs/algorithms.md decision 23).
CLUSTER_SETS = ("population", "births")
#: What a re-score of an individual's surprise compares it with (docs/algorithms.md decision 25): the current
#: predictions, or the predictions of the generation it was born in (its score at birth, kept for life).
RESCORE_AGAINST = ("latest", "birth")
#: Where the prediction of a cluster left empty by a generation goes (docs/algorithms.md decision 26).
EMPTY_PREDICTIONS = ("centroid", "hold")
#: Which clusterings the surprise prediction extrapolates (docs/algorithms.md decision 27).
PREDICT_FROM = ("newest", "previous")
#: How many generations of the surprise model the initial population is (docs/algorithms.md decision 29): "once" =
#: one (the steady-state boundary at births 0, before any offspring, leaves the model as ``begin`` built it);
#: "twice" = the boundary at births 0 clusters the initial population again (the behaviour until 2026-12-20).
INITIAL_UPDATES = ("once", "twice")


class SurpriseScorer(Scorer):
    """Surprise search (Algorithm 2, Eqs. 3.1–3.2) and its baselines SS_r (``mode="random"``) and SS_np
    (``mode="current"``, thesis §4.1.2).

    Scores are U[0, 1) random while the model has fewer than ``h`` generations (Algorithm 2 lines 2–4).

    ``rescore_against="latest"`` (default): every (re)scoring uses the current predictions, so after a model update
    the whole population is compared with the predictions made for the next generation (thesis Fig. 3.2).
    ``"birth"``: an individual is compared only with the predictions of the generation it was born in -- its score
    at birth (random in the random phase) is kept for life and re-scoring returns it (decision 25).

    ``initial_update="once"`` (default): the initial population is one generation of the model -- ``begin`` clusters
    it, and a steady-state boundary that comes before any birth (``birth_counts`` 0) leaves the model unchanged, so
    the random phase lasts as long as ``h`` (and ``predict_from``) require (thesis §4.1.2, Algorithm 2 lines 2-4).
    ``"twice"``: that boundary clusters the initial population a second time (decision 29).

    ``model`` (:data:`SURPRISE_MODELS`, decision 31): the prediction model m of Eq. 3.1 -- ``"linear"`` (default),
    ``"quadratic"`` (``h >= 3``) or ``"ensemble"`` (``h >= 2``). ``deviation`` (:data:`SURPRISE_DEVIATIONS`, decision
    32): ``"distance"`` (Eq. 3.2, default) or ``"heatmap"`` (``1 - H_t`` on a predicted heatmap of ``cell``-sided
    cells over ``bounds``; 2-D behaviours; ``mode`` "predict" or "current").
    """

    name = "surprise"
    rescore_after_update = True

    def __init__(self, k: int = 200, n: int = 1, h: int = 2, mode: str = "predict", metric: str = "euclidean",
                 bounds=None, max_iter: int = 100, cluster_on: str = "population",
                 rescore_against: str = "latest", empty_predictions: str = "centroid",
                 predict_from: str = "newest", initial_update: str = "once", model: str = "linear",
                 deviation: str = "distance", cell: float = HEATMAP_CELL) -> None:
        for name, value, choices in (("cluster_on", cluster_on, CLUSTER_SETS), ("model", model, SURPRISE_MODELS),
                                     ("deviation", deviation, SURPRISE_DEVIATIONS),
                                     ("rescore_against", rescore_against, RESCORE_AGAINST),
                                     ("empty_predictions", empty_predictions, EMPTY_PREDICTIONS),
                                     ("predict_from", predict_from, PREDICT_FROM),
                                     ("initial_update", initial_update, INITIAL_UPDATES)):
            if value not in choices:
                raise ValueError(f"{name} must be one of {choices}, got {value!r}")
        self.k, self.n, self.h, self.mode, self.metric = k, n, h, mode, metric
        self.bounds = bounds
        self.max_iter = max_iter
        self.cluster_on = cluster_on
        self.rescore_against = rescore_against
        self.empty_predictions = empty_predictions
        self.predict_from = predict_from
        self.initial_update = initial_update
        if model == "quadratic" and h < 3:
            raise ValueError(f"a quadratic prediction needs h >= 3, got {h}")
        if model == "ensemble":
            ensemble_members(h)  # h >= 2
        if model != "linear" and mode != "predict":
            raise ValueError(f"mode {mode!r} has no prediction model, so model must be linear, got {model!r}")
        if deviation == "heatmap" and (mode == "random" or bounds is None or not cell > 0):
            raise ValueError("a heatmap deviation needs mode predict or current, bounds and a positive cell")
        self.model = model
        self.deviation = deviation
        self.cell = cell

    @property
    def plain(self) -> bool:
        """The thesis' scoring: one ``(k, d)`` prediction set per run, by distance (the batched fast paths)."""
        return self.model != "ensemble" and self.deviation == "distance"

    def new_state(self, capacity):
        model = SurpriseModel(self.k, self.h, self.mode, self.bounds, self.max_iter, self.empty_predictions,
                              self.predict_from, model=self.model, deviation=self.deviation, cell=self.cell,
                              metric=self.metric)
        if self.rescore_against == "birth":
            model.birth_scores = np.full(capacity, np.nan)
        return model

    def begin(self, states, populations, rngs, *, qualities=None):
        for model, pop, rng in zip(states, populations, rngs):
            model.update(pop, rng)

    def update_model(self, states, populations, rngs, *, initial, qualities=None, births=None, birth_counts=None):
        if initial:
            return [False] * len(states)  # the initial update happened in begin(), before the first scoring
        # The generation to cluster: the population at the boundary, or (cluster_on="births", steady-state
        # drivers) the offspring born since the previous boundary.
        generation = births if (self.cluster_on == "births" and births is not None) else populations
        counts = [None] * len(states) if birth_counts is None else birth_counts
        changed = []
        for model, pop, rng, born in zip(states, generation, rngs, counts):
            if self.initial_update == "once" and born == 0 and model.generations > 0:
                changed.append(False)  # still the initial population, which begin() clustered (decision 29)
                continue
            model.update(pop, rng)
            changed.append(True)
        return changed

    def score(self, states, batches, rngs, *, rescore):
        if self.rescore_against == "birth" and rescore:
            return [model.birth_scores[b.slots].copy() for model, b in zip(states, batches)]
        if (self.plain and len(batches) > 1 and all(len(b.slots) == 1 for b in batches)
                and all(m.predictions is not None for m in states)):
            out = self._score_singles(states, batches)
        else:
            out = []
            for model, b, rng in zip(states, batches, rngs):
                if model.predictions is None:
                    out.append(rng.random(len(b.slots)))
                elif self.plain:
                    out.append(surprise_scores(b.behaviour, model.predictions, self.n, self.metric))
                else:
                    out.append(model.scores(b.behaviour, self.n, self.metric))
        if self.rescore_against == "birth":
            for model, b, values in zip(states, batches, out):
                model.birth_scores[b.slots] = values
        return out

    def _stacked_predictions(self, states) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(R, k, d)`` predictions of ``states`` and their x and y planes ``(R, k)`` (contiguous); cached while the
        runs and their prediction arrays stay the same (models replace, never modify, their ``predictions``)."""
        current = [m.predictions for m in states]
        cached = getattr(self, "_stack_cache", None)
        if (cached is None or len(cached[0]) != len(current)
                or any(a is not b for a, b in zip(cached[0], current))):
            preds = np.stack(current)  # same k for every run
            planes = tuple(np.ascontiguousarray(preds[:, :, c]) for c in range(min(2, preds.shape[2])))
            cached = self._stack_cache = (current, preds, *planes)
        return cached[1:]

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state.pop("_stack_cache", None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        # checkpoints from before these parameters existed: the behaviour they had then
        for name, before in (("cluster_on", "population"), ("rescore_against", "latest"),
                             ("empty_predictions", "centroid"), ("predict_from", "newest"),
                             ("initial_update", "twice"), ("model", "linear"), ("deviation", "distance"),
                             ("cell", HEATMAP_CELL)):
            self.__dict__.setdefault(name, before)

    def _score_singles(self, states, batches):
        """One query per run: all runs' predictions as one padded ``(R, k, d)`` array, one partition."""
        preds, *planes = self._stacked_predictions(states)
        q = np.concatenate([b.behaviour for b in batches])
        if self.metric == "euclidean" and preds.shape[2] == 2:
            # dx*dx + dy*dy: the same operations as ((preds - q)**2).sum(axis=2) without the (R, k, 2) temporaries
            d = planes[0] - q[:, 0:1]
            d *= d
            dy = planes[1] - q[:, 1:2]
            dy *= dy
            d += dy
            np.sqrt(d, out=d)
        else:
            diff = preds - q[:, None, :]
            d = np.sqrt((diff * diff).sum(axis=2)) if self.metric == "euclidean" else np.abs(diff).mean(axis=2)
        n = min(self.n, d.shape[1])
        if n < d.shape[1]:
            d = np.partition(d, n - 1, axis=1)[:, :n]
        return list(np.sort(d, axis=1).mean(axis=1)[:, None])  # increasing: knn_mean's order, on any CPU

    def stats(self, state):
        return {"surprise_generations": float(state.generations)}


def _any_changed(n_runs: int, parts: list[list[bool] | None]) -> list[bool] | None:
    """Per run, whether any part's model changed (the parts' :meth:`Scorer.update_model` answers, ``None`` = every
    run's did): a composite re-scores a run after an update of any of its parts."""
    if any(part is None for part in parts):
        return None
    return [any(part[j] for part in parts) for j in range(n_runs)]


class NoveltySurpriseScorer(Scorer):
    """Novelty-surprise search (NSS), Eq. 3.3: ``lambda * n(i) + (1 - lambda) * s(i)``.

    ``normalise="none"`` adds the raw scores as Eq. 3.3 is written; ``"running_max"`` divides each component by
    the largest value of that component seen so far in the run (documented alternative; see docs/algorithms.md).
    """

    name = "novelty-surprise"
    rescore_after_update = True

    def __init__(self, novelty: NoveltyScorer, surprise: SurpriseScorer, lam: float = 0.6,
                 normalise: str = "none") -> None:
        self.novelty = novelty
        self.surprise = surprise
        self.lam = lam
        self.normalise = normalise

    def new_state(self, capacity):
        # third entry: running maxima [novelty, surprise] for normalise="running_max"
        return (self.novelty.new_state(capacity), self.surprise.new_state(capacity), np.full(2, 1e-12))

    def begin(self, states, populations, rngs, *, qualities=None):
        self.surprise.begin([s[1] for s in states], populations, rngs)

    def update_model(self, states, populations, rngs, *, initial, qualities=None, births=None, birth_counts=None):
        novelty = self.novelty.update_model([s[0] for s in states], populations, rngs, initial=initial,
                                            qualities=qualities, birth_counts=birth_counts)
        surprise = self.surprise.update_model([s[1] for s in states], populations, rngs, initial=initial,
                                              births=births, birth_counts=birth_counts)
        return _any_changed(len(states), [novelty, surprise])

    def score(self, states, batches, rngs, *, rescore):
        n = self.novelty.score([s[0] for s in states], batches, rngs, rescore=rescore)
        s = self.surprise.score([s[1] for s in states], batches, rngs, rescore=rescore)
        if self.normalise == "running_max":
            for st, a, b in zip(states, n, s):
                st[2][0] = max(st[2][0], float(a.max()) if a.size else 0.0)
                st[2][1] = max(st[2][1], float(b.max()) if b.size else 0.0)
            n = [a / st[2][0] for st, a in zip(states, n)]
            s = [b / st[2][1] for st, b in zip(states, s)]
        return [self.lam * a + (1.0 - self.lam) * b for a, b in zip(n, s)]

    def stats(self, state):
        return {**self.novelty.stats(state[0]), **self.surprise.stats(state[1])}


#: Objective names understood by :class:`MultiObjectiveScorer`.
OBJECTIVES = ("novelty", "surprise", "novelty_surprise", "surprise_archive", "local_competition")


@dataclass
class _MultiState:
    novelty: Any = None
    surprise: Any = None
    maxima: np.ndarray | None = None  # running maxima [novelty, surprise] for normalise="running_max"


class MultiObjectiveScorer(Scorer):
    """A vector of scores per individual: the objectives of a multi-objective (QD) algorithm, ``(q, m)`` per run.

    Each objective is computed from shared components, so a novelty archive or a surprise model exists once per
    run however many objectives use it:

    * ``"novelty"`` -- Eq. 2.3 (:class:`NoveltyScorer`; its archive is *the* archive of the run);
    * ``"surprise"`` -- Eq. 3.2 (:class:`SurpriseScorer`, U[0, 1) while the model has < h generations);
    * ``"novelty_surprise"`` -- ``lam * novelty + (1 - lam) * surprise`` (Eq. 3.4, NSS-LC);
    * ``"surprise_archive"`` -- SSA-LC (§6.1.3): mean distance to the ``n_SS`` nearest of predictions ∪ novelty
      archive (U[0, 1) while the model is not ready);
    * ``"local_competition"`` -- :func:`local_competition` over population (∪ archive if ``lc.use_archive``).

    The archive is kept (admission by the dynamic threshold, thesis §6.1.3 "identical to NS-LC") whenever
    ``novelty`` is given, even if no objective is the novelty score itself (SSA-LC). All objectives are maximised.
    The population is re-scored after every model update (thesis Fig. 3.2: "we then re-evaluate the entire
    population and recompute the non-domination fronts").
    """

    name = "multi-objective"
    rescore_after_update = True

    def __init__(self, objectives: tuple[str, ...], *, novelty: NoveltyScorer | None = None,
                 surprise: SurpriseScorer | None = None, lc: LocalCompetition | None = None, lam: float = 0.7,
                 normalise: str = "none") -> None:
        unknown = [o for o in objectives if o not in OBJECTIVES]
        if unknown or len(objectives) < 2:
            raise ValueError(f"objectives must be >= 2 of {OBJECTIVES}, got {objectives!r}")
        needs_novelty = {"novelty", "novelty_surprise", "surprise_archive"} & set(objectives)
        needs_surprise = {"surprise", "novelty_surprise", "surprise_archive"} & set(objectives)
        if needs_novelty and novelty is None:
            raise ValueError(f"objectives {sorted(needs_novelty)} need a novelty scorer")
        if needs_surprise and surprise is None:
            raise ValueError(f"objectives {sorted(needs_surprise)} need a surprise scorer")
        if "local_competition" in objectives and lc is None:
            raise ValueError("local_competition needs lc settings")
        if lc is not None and lc.use_archive and novelty is None:
            raise ValueError("local competition against the archive needs a novelty scorer (the archive keeper)")
        if lc is not None and lc.space == "prediction" and (surprise is None or surprise.deviation != "distance"):
            raise ValueError("local competition in prediction space needs a surprise scorer with prediction points "
                             "(deviation distance)")
        if "surprise_archive" in objectives and surprise.deviation != "distance":
            raise ValueError("the surprise-archive objective needs deviation distance")
        self.objectives = tuple(objectives)
        self.novelty = novelty
        self.surprise = surprise
        self.lc = lc
        self.lam = lam
        self.normalise = normalise

    @property
    def n_objectives(self) -> int:  # type: ignore[override]
        return len(self.objectives)

    def new_state(self, capacity):
        return _MultiState(self.novelty.new_state(capacity) if self.novelty else None,
                           self.surprise.new_state(capacity) if self.surprise else None, np.full(2, 1e-12))

    def begin(self, states, populations, rngs, *, qualities=None):
        if self.surprise is not None:
            self.surprise.begin([s.surprise for s in states], populations, rngs)

    def update_model(self, states, populations, rngs, *, initial, qualities=None, births=None, birth_counts=None):
        parts = []
        if self.novelty is not None:
            parts.append(self.novelty.update_model([s.novelty for s in states], populations, rngs, initial=initial,
                                                   qualities=qualities, birth_counts=birth_counts))
        if self.surprise is not None:
            parts.append(self.surprise.update_model([s.surprise for s in states], populations, rngs,
                                                    initial=initial, births=births, birth_counts=birth_counts))
        return _any_changed(len(states), parts) if parts else None

    def _surprise_archive(self, states, batches, rngs) -> list[np.ndarray]:
        out = []
        for st, b, rng in zip(states, batches, rngs):
            model = st.surprise
            if model.predictions is None:
                out.append(rng.random(len(b.slots)))
                continue
            arch = st.novelty.archive
            if not self.surprise.plain:  # the ensemble: each model's predictions ∪ the archive, weighted
                out.append(model.scores(b.behaviour, self.surprise.n, self.surprise.metric,
                                        arch.points if arch.size else None))
                continue
            refs = np.concatenate([model.predictions, arch.points]) if arch.size else model.predictions
            out.append(knn_mean(b.behaviour, refs, self.surprise.n, self.surprise.metric))
        return out

    def _local_competition(self, states, batches) -> list[np.ndarray]:
        if self.lc.space == "prediction":
            batches = self._prediction_centred(states, batches)
        if (len(batches) > 1 and self.lc.metric == "euclidean" and all(len(b.slots) == 1 for b in batches)
                and all(b.population.shape[1] == 2 for b in batches)):
            got = self._local_competition_singles(states, batches)
            if got is not None:
                return got
        out = []
        for st, b in zip(states, batches):
            if b.population_quality is None:
                raise ValueError("local competition needs ScoreBatch.population_quality")
            refs, ref_d = live_rows(b.population, b.population_quality)
            if self.lc.use_archive and st.novelty.archive.size:
                arch = st.novelty.archive
                refs = np.concatenate([refs, arch.points])
                ref_d = np.concatenate([ref_d, arch.values])
            out.append(local_competition(b.behaviour, b.quality, refs, ref_d, self.lc.n, self.lc.metric,
                                         self.lc.count))
        return out

    def _prediction_centred(self, states, batches) -> list[ScoreBatch]:
        """``lc_space="prediction"`` (decision 33): each query moved to its nearest prediction point, so that its
        n_LC neighbours are the references nearest that point; a run still in its random phase (no predictions)
        keeps the behavioural neighbourhood."""
        out = []
        for st, b in zip(states, batches):
            model = st.surprise
            if model.predictions is None:
                out.append(b)
                continue
            centres = prediction_centres(b.behaviour, model.prediction_points(), self.lc.metric)
            out.append(ScoreBatch(b.slots, centres, b.quality, b.population, b.population_quality))
        return out

    def _local_competition_singles(self, states, batches) -> list[np.ndarray] | None:
        """One query per run, all runs at once: each run's references (population slots in slot order, then the
        archive) as one row of a padded ``(R, W)`` matrix. Free slots and padding have behaviour distance ``inf``
        and quality ``-inf`` and are never "better", so every row counts what :func:`local_competition` counts for its run; the
        distances are the same elementwise operations (bit for bit). ``None`` (use the per-run path) when a real
        reference's behaviour distance is not finite."""
        use_archive = self.lc.use_archive
        r = len(batches)
        widths = [len(b.population) + (st.novelty.archive.size if use_archive else 0)
                  for st, b in zip(states, batches)]
        width = max(widths)
        rx = np.full((r, width), np.inf)
        ry = np.full((r, width), np.inf)
        rd = np.full((r, width), -np.inf)
        for j, (st, b) in enumerate(zip(states, batches)):
            if b.population_quality is None:
                raise ValueError("local competition needs ScoreBatch.population_quality")
            c = len(b.population)
            rx[j, :c] = b.population[:, 0]
            ry[j, :c] = b.population[:, 1]
            rd[j, :c] = np.where(np.isfinite(b.population[:, 0]), b.population_quality, -np.inf)
            if c < widths[j]:
                arch = st.novelty.archive
                rx[j, c: widths[j]] = arch.points[:, 0]
                ry[j, c: widths[j]] = arch.points[:, 1]
                rd[j, c: widths[j]] = arch.values
        q = np.concatenate([b.behaviour for b in batches])
        qd = np.concatenate([b.quality for b in batches]).astype(np.float64)
        d = q[:, 0:1] - rx  # = squared_distances(queries, refs) per row, then sqrt
        d *= d
        dy = q[:, 1:2] - ry
        dy *= dy
        d += dy
        np.sqrt(d, out=d)
        if np.isnan(d).any() or not np.isfinite(d[np.isfinite(rx)]).all():
            return None  # NaN, or a real reference at distance inf, would not sort as it does alone
        return list(lc_counts(d, lc_flags(qd[:, None], rd, self.lc.count), self.lc.n, self.lc.count)[:, None])

    def score(self, states, batches, rngs, *, rescore):
        objs = set(self.objectives)
        parts: dict[str, list[np.ndarray]] = {}
        # Random scores (surprise model not ready) are drawn in this fixed order: surprise, surprise_archive.
        if objs & {"novelty", "novelty_surprise"}:
            parts["novelty"] = self.novelty.score([s.novelty for s in states], batches, rngs, rescore=rescore)
        if objs & {"surprise", "novelty_surprise"}:
            parts["surprise"] = self.surprise.score([s.surprise for s in states], batches, rngs, rescore=rescore)
        if "novelty_surprise" in objs:
            n, s_ = parts["novelty"], parts["surprise"]
            if self.normalise == "running_max":
                for st, a, b in zip(states, n, s_):
                    st.maxima[0] = max(st.maxima[0], float(a.max()) if a.size else 0.0)
                    st.maxima[1] = max(st.maxima[1], float(b.max()) if b.size else 0.0)
                n = [a / st.maxima[0] for st, a in zip(states, n)]
                s_ = [b / st.maxima[1] for st, b in zip(states, s_)]
            parts["novelty_surprise"] = [self.lam * a + (1.0 - self.lam) * b for a, b in zip(n, s_)]
        if "surprise_archive" in objs:
            parts["surprise_archive"] = self._surprise_archive(states, batches, rngs)
        if "local_competition" in objs:
            parts["local_competition"] = self._local_competition(states, batches)
        return [np.column_stack([np.asarray(parts[o][j], np.float64) for o in self.objectives])
                for j in range(len(batches))]

    def stats(self, state):
        out = {}
        if self.novelty is not None:
            out.update(self.novelty.stats(state.novelty))
        if self.surprise is not None:
            out.update(self.surprise.stats(state.surprise))
        return out


#: Scorer name -> class. Algorithms compose these (``ss_taichi.evo.algorithms.ALGORITHMS``).
SCORERS: dict[str, type[Scorer]] = {
    "objective": ObjectiveScorer,
    "random": RandomScorer,
    "novelty": NoveltyScorer,
    "surprise": SurpriseScorer,
    "novelty-surprise": NoveltySurpriseScorer,
    "multi-objective": MultiObjectiveScorer,
}


def make_scorer(name: str, **kwargs) -> Scorer:
    """Build a registered scorer by name."""
    try:
        cls = SCORERS[name]
    except KeyError:
        raise KeyError(f"unknown scorer {name!r}; expected one of {', '.join(SCORERS)}") from None
    return cls(**kwargs)
