"""Fitness glue: displacement of the centre of mass (thesis §4.2.2, Fig. 4.11a)."""

from __future__ import annotations

import numpy as np

from ss_taichi.softbody.robot import body_length

__all__ = ["ground_displacement", "displacement_body_lengths"]


def ground_displacement(com_trajectory: np.ndarray) -> np.ndarray:
    """Ground-plane (x, y) distance of the COM from the first to the last sample, in m.

    Args:
        com_trajectory: ``(S, 3)`` or ``(B, S, 3)``.

    Returns:
        scalar or ``(B,)``. The z component is ignored (thesis §4.2.2 footnote 1).
    """
    traj = np.asarray(com_trajectory, dtype=np.float64)
    d = traj[..., -1, :2] - traj[..., 0, :2]
    return np.linalg.norm(d, axis=-1)


def displacement_body_lengths(com_trajectory: np.ndarray, materials, voxel_size: float) -> float:
    """Ground-plane COM displacement (start → end) divided by the body length, i.e. the largest
    bounding-box dimension of the robot's filled voxels × voxel size (reference §4 pitfall 1)."""
    return float(ground_displacement(com_trajectory)) / body_length(materials, voxel_size)
