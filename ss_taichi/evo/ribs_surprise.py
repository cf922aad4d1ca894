"""Surprise search for pyribs: a ranker that orders an emitter's solutions by the surprise of their measures.

Thesis ch. 3, Algorithm 2 and Eqs. 3.1–3.2 (Gravina, Liapis & Yannakakis), applied to one pyribs emitter's
batches instead of one population's generations: the measures of each batch an emitter tells are clustered into
``k`` centroids (k-means seeded by the previous batch's centroids, :func:`ss_taichi.evo.surprise.kmeans`); the
linear model extrapolates the last ``h`` batches' centroids into ``k`` predictions ``p`` (Eq. 3.1,
:func:`~ss_taichi.evo.surprise.linear_prediction`); a solution's surprise is the mean distance of its measures to
its ``n`` nearest predictions (Eq. 3.2, :func:`~ss_taichi.evo.surprise.surprise_scores`), and the batch is ranked
by descending surprise. The CMA-ES behind an ``EvolutionStrategyEmitter`` then moves towards the unexpected.

Importing this module imports pyribs (``ribs``, the ``qd`` extra); nothing in the package imports it eagerly. See
docs/ribs.md for use and the worked example.
"""

from __future__ import annotations

import numbers

import numpy as np
from ribs.emitters.rankers import RankerBase

from ss_taichi.evo.surprise import SurpriseModel, surprise_scores

__all__ = ["SurpriseRanker"]


def _positive_int(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


class SurpriseRanker(RankerBase):
    """Ranks solutions by the surprise of their measures against predictions from the emitter's previous batches.

    Per batch (one :meth:`rank` call, i.e. one ``emitter.tell``), thesis Algorithm 2:

    * while fewer than ``h`` batches have been clustered since the last :meth:`reset`, the surprise scores are
      uniform random numbers from this ranker's generator (Algorithm 2 lines 2–4, "mere random search due to a
      lack of prediction points", §4.1.2);
    * otherwise ``s(i) = (1/n) sum_{j<n} d(b_i, p_{i,j})`` (Eq. 3.2): the mean Euclidean distance of solution
      ``i``'s measures ``b_i`` to its ``n`` nearest of the ``k`` predictions ``p = m(h, k)`` (Eq. 3.1), which
      the previous ``h`` batches' centroids gave;
    * then the batch's measures are clustered and stored (Algorithm 2 line 1), so that the next batch is scored
      against predictions that include this one. The model updates inside :meth:`rank`; no hook is needed,
      because the emitter calls :meth:`rank` exactly once per batch it tells.

    :meth:`reset` (called by the emitter at construction and at every CMA-ES restart) forgets the centroids: after
    a restart the search distribution jumps to another elite, so the old trend predicts nothing about it.

    The defaults ``k = 15, n = 4, h = 2`` are the thesis' soft-robot setting (§4.2.2: a population of 30, the
    nearest it has to pyribs' batch of 36; k about half the batch, so a cluster holds two or three solutions and
    its centroid still moves smoothly from batch to batch); ``h = 2`` is the one-step linear regression of every
    experiment in the thesis.

    Use it as ``EvolutionStrategyEmitter(archive, x0=..., sigma0=..., ranker=SurpriseRanker(k=15))``: pyribs
    builds rankers by calling ``ranker(seed)``, and calling an instance binds it to that emitter (an instance
    built without a seed takes the emitter's ranker seed; one built with a seed keeps its own). One instance
    serves one emitter; ``ranker=SurpriseRanker`` or ``ranker=functools.partial(SurpriseRanker, k=...)`` builds
    a fresh one per emitter.

    Args:
        seed: seed of this ranker's ``numpy.random.Generator`` (the random phase and the k-means start); ``None``
            takes the emitter's when the instance is handed to an emitter, else fresh entropy.
        k: number of clusters (predictions) per batch, thesis ``k_SS``.
        n: number of nearest predictions a surprise score averages, thesis ``n_SS`` (``n <= k``).
        h: number of previous batches the linear model extrapolates, thesis ``h`` (1 = persistence: the previous
            batch's centroids are the predictions; 2 = one-step linear regression; more = least-squares line).
        kmeans_max_iter: Lloyd iterations per clustering (stops earlier when the assignment repeats).

    Raises:
        ValueError: an argument is not a positive integer, or ``n > k``.
    """

    def __init__(self, seed: int | np.random.SeedSequence | None = None, *, k: int = 15, n: int = 4, h: int = 2,
                 kmeans_max_iter: int = 100) -> None:
        self._k = _positive_int(k, "k")
        self._n = _positive_int(n, "n")
        self._h = _positive_int(h, "h")
        self._kmeans_max_iter = _positive_int(kmeans_max_iter, "kmeans_max_iter")
        if self._n > self._k:
            raise ValueError(f"n must not exceed k (thesis n_SS <= k_SS), got n={n}, k={k}")
        super().__init__(seed)
        self._own_seed = seed is not None
        self._bound = False
        self._model = self._fresh_model()

    def _fresh_model(self) -> SurpriseModel:
        return SurpriseModel(k=self._k, h=self._h, max_iter=self._kmeans_max_iter)

    def __call__(self, seed: int | np.random.SeedSequence | None = None) -> SurpriseRanker:
        """Binds this instance to the emitter that builds its ranker with ``ranker(seed)`` (pyribs'
        ``_get_ranker``); returns ``self``. Without a seed of its own, the instance adopts ``seed``."""
        if self._bound:
            raise ValueError("this SurpriseRanker already serves an emitter; give each emitter its own instance "
                             "(ranker=SurpriseRanker or ranker=functools.partial(SurpriseRanker, k=..., n=..., h=...))")
        self._bound = True
        if not self._own_seed:
            self._rng = np.random.default_rng(seed)
        return self

    @property
    def k(self) -> int:
        """Clusters per batch (thesis ``k_SS``)."""
        return self._k

    @property
    def n(self) -> int:
        """Nearest predictions per surprise score (thesis ``n_SS``)."""
        return self._n

    @property
    def h(self) -> int:
        """Batches the prediction extrapolates (thesis ``h``)."""
        return self._h

    @property
    def batches(self) -> int:
        """Batches clustered since the last :meth:`reset`."""
        return self._model.generations

    @property
    def predictions(self) -> np.ndarray | None:
        """``(k, measure_dim)`` predictions the next batch is scored against, or ``None`` while fewer than ``h``
        batches have been clustered since the last reset (the random phase)."""
        return None if self._model.predictions is None else self._model.predictions.copy()

    def rank(self, emitter, archive, data, add_info) -> tuple[np.ndarray, np.ndarray]:
        """Orders the batch by descending surprise of ``data["measures"]``, then clusters it into the model.

        Args:
            emitter: the emitter this ranker belongs to (unused).
            archive: the emitter's archive (unused: surprise looks at the emitter's own past batches only).
            data: the batch; ``data["measures"]`` is ``(batch_size, measure_dim)``.
            add_info: what the archive's ``add`` returned (unused).
        Returns:
            ``(indices (batch_size,), surprise (batch_size,))``: the indices by descending surprise (ties by
            index), and each solution's surprise score (a uniform random number in the random phase).
        Raises:
            ValueError: the measures are not 2-D, or their dimension differs from the previous batches'.
        """
        measures = np.asarray(data["measures"], np.float64)
        if measures.ndim != 2:
            raise ValueError(f"data['measures'] must be (batch_size, measure_dim), got shape {measures.shape}")
        history = self._model.history
        if history and history[-1].shape[1] != measures.shape[1]:
            raise ValueError(f"data['measures'] has {measures.shape[1]} dimensions, the previous batches had "
                             f"{history[-1].shape[1]}")
        if self._model.predictions is None:
            surprise = self._rng.random(len(measures))  # Algorithm 2 line 4
        else:
            surprise = surprise_scores(measures, self._model.predictions, self._n)  # Eq. 3.2
        self._model.update(measures, self._rng)  # Algorithm 2 line 1, and Eq. 3.1 for the next batch
        return np.argsort(-surprise, kind="stable"), surprise

    def reset(self, emitter, archive) -> None:
        """Forgets the clustered batches (the emitter calls this at construction and after every restart); the
        generator is kept, so the random phase after a restart draws new numbers."""
        self._model = self._fresh_model()
