"""The steady-state removal's choice compiled with Numba: bit for bit :func:`ss_taichi.evo.population.worst_slot`."""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["worst_slot"]


@numba.njit(cache=True, nogil=True, error_model="numpy")  # NumPy's division: x / 0 is inf or nan, no exception
def _worst_slot(fitness, sp_size, spid, alive, stamp):
    best = -1
    low = np.inf
    first_nan = -1
    for s in range(fitness.shape[0]):
        if not alive[s]:
            continue
        key = fitness[s] / sp_size[spid[s]]
        if key != key:
            if first_nan < 0 or stamp[s] < stamp[first_nan]:
                first_nan = s
        elif best < 0 or key < low or (key == low and stamp[s] < stamp[best]):
            best, low = s, key
    return first_nan if first_nan >= 0 else best


def worst_slot(fitness: np.ndarray, sp_size: np.ndarray, spid: np.ndarray, alive: np.ndarray,
               stamp: np.ndarray) -> int:
    """:func:`ss_taichi.evo.population.worst_slot`, compiled: one pass over the slots (the lowest key, ties to the
    smallest stamp; any NaN key wins, the first in population order, as NumPy's ``min`` and ``argmin`` make it)."""
    return int(_worst_slot(fitness, sp_size, spid, alive, stamp))
