"""What simulating soft robots costs on the CPU: the time and the memory of a batch, estimated before a run starts
(``run soft`` prints the one, and refuses a run whose estimate of the other exceeds the available memory).

The model counts voxel-steps: a robot of ``V`` filled voxels simulated for ``S`` time steps is ``V·S`` voxel-steps
(each voxel's springs or element and its nodes are updated once per step), and the simulator's CPU throughput per
core is roughly constant over the lattice resolution. Both estimates take every robot as the full ``R³`` lattice,
so they are upper bounds (an evolved robot fills part of its lattice).
"""

from __future__ import annotations

from ss_taichi.physics.softbody_params import SoftBodyParams

__all__ = ["SECONDS_PER_VOXEL_STEP_CORE", "BYTES_PER_VOXEL", "BASELINE_BYTES", "episode_steps", "estimate_seconds",
           "estimate_bytes", "describe_duration"]

#: CPU seconds of one voxel-step on one core (mass-spring model). Measured with ``python -m ss_taichi.bench physics
#: --robots full --batch 4 --res R --json`` at R = 3, 5, 7 (2.22, 1.69 and 2.44 million voxel-steps/s on 2 cores,
#: mean 2.12 million: 1.06 million per core) on a 2-core Intel Xeon @ 2.00GHz shared with another job (2026-12).
SECONDS_PER_VOXEL_STEP_CORE = 9.4e-7
#: Peak host memory per voxel of a robot in flight: the NumPy layout (float64: nodes, about 15 merged springs and
#: one element per voxel), the float32 arrays the kernels read and the packing's temporaries. Measured with
#: ``tracemalloc`` around ``softbody_packing.pack_batch`` of full lattices: 4264 B per voxel at R = 5, 3833 at
#: R = 10 (fewer nodes and springs per voxel on a larger lattice); rounded up, with the kernels' scratch forces.
BYTES_PER_VOXEL = 4400
#: The process without any robot (Taichi, NumPy): ``bench physics``'s peak resident set was 147-151 MiB at R = 3-7.
BASELINE_BYTES = 150 * 2**20


def episode_steps(model: str, params: SoftBodyParams | None = None) -> int:
    """Time steps of one episode of a robot with every material (the stiffest mix: the shortest time step)."""
    from ss_taichi.physics.softbody_packing import time_step  # noqa: PLC0415  (NumPy import cost)

    return time_step(model, params or SoftBodyParams(), (1, 2, 3, 4))[2]


def estimate_seconds(robot_episodes: int, resolution: int, steps: int, cores: int) -> float:
    """Wall time of ``robot_episodes`` episodes of ``steps`` time steps of ``resolution³``-voxel robots on ``cores``.

    seconds = robot_episodes · resolution³ · steps · :data:`SECONDS_PER_VOXEL_STEP_CORE` / cores (each robot is one
    task of the CPU thread pool, so at most ``robot_episodes`` cores are busy).
    """
    busy = max(1, min(cores, robot_episodes))
    return robot_episodes * resolution**3 * steps * SECONDS_PER_VOXEL_STEP_CORE / busy


def estimate_bytes(resolution: int, robots: int) -> int:
    """Peak host memory of simulating ``robots`` robots of ``resolution³`` voxels in one launch.

    bytes = :data:`BASELINE_BYTES` + robots · resolution³ · :data:`BYTES_PER_VOXEL`.
    """
    return BASELINE_BYTES + robots * resolution**3 * BYTES_PER_VOXEL


def describe_duration(seconds: float) -> str:
    """``seconds`` to two units: ``40 s``, ``12 min``, ``2 h 10 min``, ``3 d 4 h``."""
    minutes = round(seconds / 60)
    if seconds < 60:
        return f"{max(1, round(seconds))} s"
    if minutes < 60:
        return f"{minutes} min"
    hours, minutes = divmod(minutes, 60)
    if hours < 24:
        return f"{hours} h {minutes} min"
    days, hours = divmod(hours, 24)
    return f"{days} d {hours} h"
