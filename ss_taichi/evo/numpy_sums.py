"""NumPy's float64 summation, bit for bit, for compiled (Numba) code that must reproduce NumPy results exactly.

``np.add.reduce`` (and so ``sum`` and ``mean``) of float64 over a contiguous axis uses pairwise summation: below 8
values a plain loop from 0.0; up to 128 values 8 interleaved accumulators combined as ``((r0 + r1) + (r2 + r3)) +
((r4 + r5) + (r6 + r7))``, then the remainder; above, the two halves (the first rounded down to a multiple of 8)
summed recursively and added. Checked against NumPy in tests/evo/test_speciation_compiled.py.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["pairwise_sum"]

_jit = numba.njit(cache=True, nogil=True)


@_jit
def _block_sum(values, start, n):
    """NumPy's pairwise summation of at most 128 values: sequential below 8, else 8 accumulators."""
    if n < 8:
        total = 0.0
        for i in range(n):
            total += values[start + i]
        return total
    r0, r1, r2, r3 = values[start], values[start + 1], values[start + 2], values[start + 3]
    r4, r5, r6, r7 = values[start + 4], values[start + 5], values[start + 6], values[start + 7]
    i = 8
    while i < n - (n % 8):
        r0 += values[start + i]
        r1 += values[start + i + 1]
        r2 += values[start + i + 2]
        r3 += values[start + i + 3]
        r4 += values[start + i + 4]
        r5 += values[start + i + 5]
        r6 += values[start + i + 6]
        r7 += values[start + i + 7]
        i += 8
    total = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        total += values[start + i]
        i += 1
    return total


@_jit
def pairwise_sum(values, start, n):
    """NumPy's pairwise summation of ``values[start:start + n]`` (``np.add.reduce`` of float64 over a contiguous
    axis: blocks of up to 128 values, halves above, ``sum(left) + sum(right)``), bit for bit.

    Above 128 values the halving runs on an explicit stack (Numba's on-disk cache mishandles recursive functions).
    """
    if n <= 128:
        return _block_sum(values, start, n)
    depth = 64
    frame_start = np.empty(depth, np.int64)
    frame_n = np.empty(depth, np.int64)
    frame_phase = np.zeros(depth, np.int64)  # 0: left half to do, 1: right half to do, 2: both done
    frame_left = np.empty(depth)
    frame_right = np.empty(depth)
    frame_start[0], frame_n[0] = start, n
    top = 1
    value = 0.0
    while top:
        f = top - 1
        m = frame_n[f]
        half = m // 2
        half -= half % 8
        if m <= 128 or frame_phase[f] == 2:
            value = _block_sum(values, frame_start[f], m) if m <= 128 else frame_left[f] + frame_right[f]
            top -= 1
            if top:  # hand the value to the parent frame
                if frame_phase[top - 1] == 1:
                    frame_left[top - 1] = value
                else:
                    frame_right[top - 1] = value
            continue
        frame_phase[f] += 1
        frame_start[top] = frame_start[f] if frame_phase[f] == 1 else frame_start[f] + half
        frame_n[top] = half if frame_phase[f] == 1 else m - half
        frame_phase[top] = 0
        top += 1
    return value
