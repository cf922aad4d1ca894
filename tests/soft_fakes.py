"""A deterministic stand-in for the soft-body simulator, shared by the soft search tests."""

from __future__ import annotations

import numpy as np

S = 41


class FakeEvaluator:
    """Deterministic stand-in for the simulator: a trajectory and fitness that depend on the materials.

    ``S`` trajectory samples; ``calls`` records the batch size of every call."""

    def __init__(self):
        self.calls = []

    def __call__(self, robots):
        self.calls.append(len(robots))
        fit = np.zeros(len(robots))
        beh = np.zeros((len(robots), 2 * S))
        t = np.linspace(0, 1, S)
        for i, r in enumerate(robots):
            counts = np.bincount(r.ravel(), minlength=5)[1:] / r.size
            speed = 3 * counts[2] + 2 * counts[3] - counts[0] + 0.5 * counts[1]
            curve = counts[1] - counts[3]
            fit[i] = abs(speed) * 10
            beh[i, 0::2] = speed * 10 * t
            beh[i, 1::2] = curve * 10 * np.sin(3 * t)
        return fit, beh
