"""Soft-robot evaluation for evolution: one simulator launch for a whole batch (thesis §4.2.2, Fig. 4.11).

Fitness is the ground-plane displacement of the centre of mass from the first to the last sample divided by the
body length; the behaviour is the rotation-invariant COM trajectory at the simulator's sample rate (100 Hz, 41
samples over 0.4 s) in body lengths (:func:`ss_taichi.softbody.analysis.trajectory_behaviour`). A diverged
simulation (non-finite state or exploding bounding box) gets fitness 0 and a still trajectory; the count is kept
in :attr:`RobotEvaluator.diverged` (reference §4 pitfall 5: log divergences, never hide them).
"""

from __future__ import annotations

import numpy as np

from ss_taichi.physics.softbody_params import SoftBodyParams
from ss_taichi.softbody.analysis import ground_displacement, trajectory_behaviour
from ss_taichi.softbody.robot import body_length, check_robot

__all__ = ["RobotEvaluator", "body_lengths"]


def body_lengths(robots, voxel_size: float, mode: str = "lattice") -> np.ndarray:
    """``(n,)`` body lengths in m: the lattice side ``max(shape) × L`` (``lattice``, thesis §4.2.3 "normalised to
    the dimension of the 3D lattice") or the filled voxels' largest bounding-box side (``bbox``)."""
    if mode == "lattice":
        return np.array([max(np.asarray(r).shape) * voxel_size for r in robots], dtype=np.float64)
    if mode == "bbox":
        return np.array([body_length(r, voxel_size) for r in robots], dtype=np.float64)
    raise ValueError(f"body length mode must be lattice or bbox, got {mode!r}")


class RobotEvaluator:
    """``evaluator(robots) -> (fitness (n,), behaviour (n, 2S))`` on the Taichi simulator.

    Each robot (an ``(nx, ny, nz)`` material grid) is validated by :func:`ss_taichi.softbody.robot.check_robot`
    before the batch goes to the simulator.

    Args:
        model: ``mass-spring`` or ``fem``.
        params: physical parameters (thesis defaults).
        body_length: ``lattice`` or ``bbox`` (see :func:`body_lengths`).
        max_batch: robots per kernel launch (default: the whole batch in one launch).
    """

    def __init__(self, model: str = "mass-spring", params: SoftBodyParams | None = None, *,
                 body_length: str = "lattice", max_batch: int = 1 << 20) -> None:
        from ss_taichi.physics.softbody import SoftBodySimulator  # noqa: PLC0415  (Taichi import cost)

        self.params = params if params is not None else SoftBodyParams()
        self.sim = SoftBodySimulator(model, self.params, max_batch=max_batch)
        self.body_length = body_length
        self.diverged = 0
        self.launches = 0
        self.simulated = 0
        self.voxel_steps = 0
        self.wall_time = 0.0

    @property
    def n_samples(self) -> int:
        return self.params.n_samples

    def __call__(self, robots) -> tuple[np.ndarray, np.ndarray]:
        robots = list(robots)
        if not robots:
            return np.zeros(0), np.zeros((0, 2 * self.n_samples))
        result = self.sim.simulate([check_robot(r) for r in robots])
        self.launches += 1
        self.simulated += len(robots)
        self.voxel_steps += result.voxel_steps
        self.wall_time += result.wall_time
        lengths = body_lengths(robots, self.params.voxel_size, self.body_length)
        com = result.com_trajectory
        bad = result.diverged
        com = np.where(bad[:, None, None], com[:, :1, :] * 0 + np.nan_to_num(com[:, :1, :]), com)
        fitness = ground_displacement(com) / lengths
        behaviour = trajectory_behaviour(com, lengths)
        fitness[bad] = 0.0
        behaviour[bad] = 0.0
        self.diverged += int(bad.sum())
        return fitness, behaviour
