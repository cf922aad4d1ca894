"""Fitness glue: displacement of the centre of mass (thesis §4.2.2, Fig. 4.11a)."""

from __future__ import annotations

import numpy as np

from ss_taichi.softbody.robot import body_length

__all__ = ["ground_displacement", "displacement_body_lengths", "trajectory_behaviour", "rotate_to_x_axis",
           "trajectory_metrics"]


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


def rotate_to_x_axis(points: np.ndarray) -> np.ndarray:
    """Rotate ground-plane trajectories about the origin so that the mean of their points lies on the +x axis.

    Args:
        points: ``(S, 2)`` or ``(B, S, 2)`` points (start at the origin).
    Returns:
        the rotated points, same shape (a trajectory whose mean is the origin is left as it is).
        This is the rotation invariance of thesis §4.2.2 ("all points are rotated so that the average over all
        path points fall on the x-axis").
    """
    pts = np.asarray(points, dtype=np.float64)
    mean = pts.mean(axis=-2)                                       # (..., 2)
    angle = np.arctan2(mean[..., 1], mean[..., 0])
    c, s = np.cos(-angle)[..., None], np.sin(-angle)[..., None]
    x, y = pts[..., 0], pts[..., 1]
    return np.stack([c * x - s * y, s * x + c * y], axis=-1)


def trajectory_behaviour(com_trajectory: np.ndarray, lengths) -> np.ndarray:
    """Soft-robot behaviour of thesis §4.2.2 / Fig. 4.11b: the rotation-invariant ground-plane COM trajectory.

    Args:
        com_trajectory: ``(B, S, 3)`` centre-of-mass samples (100 Hz, sample 0 = start) in m.
        lengths: ``(B,)`` body lengths in m (the fitness normaliser).
    Returns:
        ``(B, 2S)`` float64 flattened ``(x_0, y_0, x_1, y_1, ...)`` trajectories in body lengths, relative to the
        start point (all trajectories start at the same point) and rotated by :func:`rotate_to_x_axis`; the
        distance between two of them is Eq. 4.1 (metric ``trajectory`` of :mod:`ss_taichi.evo.novelty`).
    """
    traj = np.asarray(com_trajectory, dtype=np.float64)
    lengths = np.asarray(lengths, dtype=np.float64).reshape(-1, 1, 1)
    xy = (traj[..., :2] - traj[..., :1, :2]) / lengths
    return rotate_to_x_axis(xy).reshape(traj.shape[0], -1)


def trajectory_metrics(points: np.ndarray, interval: float) -> dict[str, float]:
    """Behavioural metrics of one ground-plane trajectory (thesis Table 4.5).

    Args:
        points: ``(S, 2)`` samples of the path, ``interval`` seconds apart (a robot's behaviour, body lengths).
        interval: seconds between consecutive samples.
    Returns:
        ``length`` (sum of the distances between consecutive samples: the trail's length), ``deviation`` (mean
        distance of the samples from the straight segment from the first to the last sample, the "shortest
        path" of Fig. 4.11a), ``max_velocity`` (largest distance between consecutive samples over ``interval``)
        and ``mean_velocity`` (``length`` over the whole duration); lengths in the points' unit, velocities in
        that unit per second.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
        raise ValueError(f"points must have shape (S >= 2, 2), got {pts.shape}")
    if not interval > 0:
        raise ValueError(f"interval must be > 0, got {interval!r}")
    steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    a, b = pts[0], pts[-1]
    ab = b - a
    denom = float(ab @ ab)
    t = np.clip((pts - a) @ ab / denom, 0.0, 1.0) if denom > 0 else np.zeros(len(pts))
    deviation = np.linalg.norm(pts - (a + t[:, None] * ab), axis=1)
    length = float(steps.sum())
    return {"length": length, "deviation": float(deviation.mean()),
            "max_velocity": float(steps.max() / interval), "mean_velocity": length / (interval * (len(pts) - 1))}
