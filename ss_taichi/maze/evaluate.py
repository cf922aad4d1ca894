"""Glue between controllers and the maze kernel: networks + mazes in, behaviours and outcomes out."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ss_taichi.maze.instances import Maze, episode_steps_for
from ss_taichi.networks import Network, pack_networks

__all__ = ["N_SENSORS", "N_OUTPUTS", "MazeEvaluator"]

#: Maze controllers: bias + 10 sensor slots in, (angular, speed) accelerations out (maze-domain.md §3).
N_SENSORS, N_OUTPUTS = 11, 2


@dataclass
class MazeEvaluator:
    """Simulates batches of controllers in one or more mazes with one kernel launch per batch.

    Args:
        mazes: the mazes robots can be placed in.
        steps: episode length per maze (default: :func:`episode_steps_for` each maze).
        sensor_layout: ``"lehman2011"`` (the original slot quirk) or ``"fixed"``.
        round_weights: apply the original phenotype weight rounding (maze-domain.md §3.3).
    """

    mazes: Sequence[Maze]
    steps: Sequence[int] | None = None
    sensor_layout: str = "lehman2011"
    round_weights: bool = False

    def __post_init__(self) -> None:
        from ss_taichi.physics.maze_raycaster import SENSOR_LAYOUTS, pack_mazes  # noqa: PLC0415  (Taichi import cost)

        if self.sensor_layout not in SENSOR_LAYOUTS:
            raise ValueError(f"sensor_layout must be one of {', '.join(SENSOR_LAYOUTS)}")
        self.mazes = list(self.mazes)
        if self.steps is None:
            self.steps = [episode_steps_for(m) for m in self.mazes]
        self._packed_mazes = pack_mazes(self.mazes, list(self.steps))

    def evaluate(self, networks: Sequence[Network], maze_index: np.ndarray | int = 0, *,
                 record_trajectory: bool = False):
        """Simulate ``networks`` (B of them); ``maze_index`` is an int or a ``(B,)`` array.

        Returns the kernel's :class:`~ss_taichi.physics.maze_raycaster.Rollout`.
        """
        from ss_taichi.physics.maze_raycaster import simulate  # noqa: PLC0415  (Taichi import cost)

        packed = pack_networks(networks, n_outputs=N_OUTPUTS, round_weights=self.round_weights)
        if np.ndim(maze_index) == 0:
            maze_index = np.full(len(networks), int(maze_index), np.int32)
        return simulate(packed, self._packed_mazes, np.asarray(maze_index, np.int32),
                        sensor_layout=self.sensor_layout, record_trajectory=record_trajectory)
