"""Batched multi-material voxel soft-body simulator on Taichi (issue 5; thesis §4.2.1).

Two models on the same corner nodes (docs/softbody.md):

* ``mass-spring``: the 28 corner pairs of each voxel carry springs (12 edges, 12 face diagonals,
  4 body diagonals); a voxel owns 1/4, 1/2 and all of them, with constants chosen so that the
  lattice is isotropic with the voxel's Young's modulus. Actuation scales the rest lengths.
* ``fem``: one trilinear hexahedron per voxel, stable neo-Hookean energy (Smith, de Goes & Kim
  2018) mapped to (E, ν), 2×2×2 Gauss points; actuation scales the element's rest shape.

Both: gravity, floor z = 0 with penalty contact, Coulomb friction with static and dynamic
coefficients (VoxCad rule, reference §1.5), axial dashpots on the voxel node pairs (bond damping),
global and collision damping (reference §1.6), sinusoidal actuation per material (§1.4), and
symplectic Euler (VoxCad ``Integrator 0``, §1.3) with the time step of the stiffest material.

Parallel design (why there is no per-step Python loop): one Taichi thread owns one robot and runs
its whole episode inside a single kernel launch, as voxcraft-sim runs one CUDA thread per
simulation (reference §8.1). A step needs a barrier between the force passes and the integration
pass; Taichi has no portable grid-wide barrier inside a kernel, so the only way to keep the time
loop inside the kernel is to keep each robot's steps in one thread. The batch index is the
outermost (parallel) loop; within a robot the springs / elements / nodes are visited serially in a
fixed order (mass-spring: one fused node-order sweep, see docs/softbody.md §5) and forces are summed into a per-node accumulator with plain loads and stores (no
atomics: a robot's nodes belong to one thread), so results are bit-identical for any thread count
and any batch composition.
The price is that a GPU is only filled by large batches (populations of many runs).

Inputs are plain arrays: ``(nx, ny, nz)`` material grids (ids 0..4), packed by
:mod:`ss_taichi.physics.softbody_packing`, and :class:`~ss_taichi.physics.softbody_params.SoftBodyParams`. This
layer knows nothing of robot files or evolution; checking that a grid is one valid (6-connected) robot is the
soft-robot domain's job (:func:`ss_taichi.softbody.robot.check_robot`), done before the grids reach the simulator.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import taichi as ti

from ss_taichi import runtime
from ss_taichi.physics.softbody_kernels import Kernels
from ss_taichi.physics.softbody_packing import RobotLayout, layout_robot, material_grid, pack_batch, time_step
from ss_taichi.physics.softbody_params import MODELS, SoftBodyParams

__all__ = ["SoftBodySimulator", "SoftBodyResult"]


@dataclass(frozen=True)
class SoftBodyResult:
    """What one batched episode returns (one device → host transfer per array).

    Attributes:
        com_trajectory: ``(B, S, 3)`` centre of mass (mass-weighted mean of the nodes) in m at
            ``t_k = k / sample_rate``, ``k = 0..S−1`` (sample 0 is the initial state; 0.4 s at
            100 Hz gives S = 41). Samples fall exactly on the marks because dt divides the interval.
        final_positions: list of ``(N_b, 3)`` node positions at the end (m).
        final_velocities: list of ``(N_b, 3)`` node velocities at the end (m/s).
        dt: ``(B,)`` time step of each robot (s).
        n_steps: ``(B,)`` steps of each robot's episode.
        sample_times: ``(S,)`` times of the samples (s).
        wall_time: wall-clock seconds of the kernel launches (packing excluded).
        layouts: the per-robot node / spring / element layouts (node order of the positions).
    """

    com_trajectory: np.ndarray
    final_positions: list
    final_velocities: list
    dt: np.ndarray
    n_steps: np.ndarray
    sample_times: np.ndarray
    wall_time: float
    layouts: list

    @property
    def diverged(self) -> np.ndarray:
        """``(B,)`` bool: a non-finite value, or a robot whose bounding box grew beyond 10× its
        rest size (reference §4 pitfall 5: log divergences separately, never hide them)."""
        out = ~np.isfinite(self.com_trajectory).all(axis=(1, 2))
        for b, (x, v, lay) in enumerate(zip(self.final_positions, self.final_velocities, self.layouts)):
            if not (np.isfinite(x).all() and np.isfinite(v).all()):
                out[b] = True
            elif np.ptp(x, axis=0).max() > 10.0 * np.ptp(lay.rest, axis=0).max():
                out[b] = True
        return out

    @property
    def voxel_steps(self) -> int:
        """Σ_b voxels_b × steps_b (the benchmark's work unit)."""
        return int(sum(lay.materials.size * int(n) for lay, n in zip(self.layouts, self.n_steps)))


class SoftBodySimulator:
    """Simulate batches of voxel robots, one kernel launch per batch of up to ``max_batch``.

    Args:
        model: ``mass-spring`` or ``fem``.
        params: physical parameters (thesis defaults).
        max_batch: robots per kernel launch; longer lists are simulated in consecutive launches.

    Example::

        sim = SoftBodySimulator(model="mass-spring")
        result = sim.simulate([robot_a, robot_b])   # (nx, ny, nz) int arrays, ids 0..4
        result.com_trajectory.shape                 # (2, 41, 3)
    """

    def __init__(self, model: str = "mass-spring", params: SoftBodyParams | None = None, *, max_batch: int = 1024) -> None:
        if model not in MODELS:
            raise ValueError(f"model must be one of {', '.join(MODELS)}, got {model!r}")
        if int(max_batch) < 1:
            raise ValueError(f"max_batch must be >= 1, got {max_batch!r}")
        self.model = model
        self.params = params if params is not None else SoftBodyParams()
        self.max_batch = int(max_batch)
        self._kernels = None
        self._scratch: dict[str, np.ndarray] = {}

    # ----------------------------------------------------------------------------------------
    def _k(self) -> Kernels:
        runtime.ensure_initialized()
        if self._kernels is None:
            self._kernels = Kernels()
        return self._kernels

    def _buffer(self, name: str, shape: tuple[int, ...]) -> np.ndarray:
        """Grow-only scratch arrays, reused between calls (the kernels never recompile for sizes)."""
        buf = self._scratch.get(name)
        if buf is None or buf.shape[0] < shape[0]:
            buf = np.zeros((max(shape[0], 1),) + shape[1:], dtype=np.float32)
            self._scratch[name] = buf
        return buf

    @staticmethod
    def _stride() -> int:
        """Iterations per robot of the outer loop: the CPU block size (so that each robot becomes
        its own task of Taichi's CPU thread pool), 1 on GPUs (one thread per robot)."""
        info = runtime.current()
        if info is not None and info.is_gpu:
            return 1
        from taichi.lang import impl  # noqa: PLC0415

        return max(1, int(getattr(impl.current_cfg(), "default_cpu_block_dim", 32) or 32))

    @staticmethod
    def _to_device(arrays: list) -> list:
        """On the CPU the kernels read the NumPy arrays in place (zero copy); on GPUs every array
        is uploaded once into a ``ti.ndarray`` (CUDA and Vulkan alike)."""
        info = runtime.current()
        if info is None or not info.is_gpu:
            return arrays
        out = []
        for arr in arrays:
            dtype = ti.i32 if arr.dtype == np.int32 else ti.f32
            nd = ti.ndarray(dtype=dtype, shape=arr.shape)
            nd.from_numpy(np.ascontiguousarray(arr))
            out.append(nd)
        return out

    @staticmethod
    def _from_device(dev: list, arrays: list, outputs: tuple[int, ...]) -> None:
        for k in outputs:
            if dev[k] is not arrays[k]:
                arrays[k][...] = dev[k].to_numpy()

    def _act(self, params: SoftBodyParams) -> np.ndarray:
        return np.array([[m.amplitude, m.frequency, m.phase] for m in params.materials], dtype=np.float32)

    def layout(self, materials) -> RobotLayout:
        """Nodes, springs and elements of one robot (node order used by every per-node array).

        Args:
            materials: ``(nx, ny, nz)`` material grid (ids 0..4; see
                :func:`~ss_taichi.physics.softbody_packing.material_grid`).
        """
        return layout_robot(material_grid(materials), self.params)

    def time_step(self, materials) -> tuple[float, int, int]:
        """(dt, steps per sample, steps per episode) for one robot (see ``softbody_packing.time_step``)."""
        return time_step(self.model, self.params, np.asarray(materials).ravel())

    # ----------------------------------------------------------------------------------------
    def simulate(self, robots, *, duration: float | None = None, initial_velocity=None,
                 node_forces=None, positions=None) -> SoftBodyResult:
        """Run one episode for every robot.

        Args:
            robots: sequence of ``(nx, ny, nz)`` int material grids (ids 0..4; the domain checks that each is
                one 6-connected robot, :func:`ss_taichi.softbody.robot.check_robot`) or :class:`RobotLayout` objects.
            duration: simulated time in s (default ``params.duration``).
            initial_velocity: optional ``(B, 3)`` rigid initial velocity per robot (m/s).
            node_forces: optional list (length B) of ``(N_b, 3)`` constant external node forces
                (N) in :meth:`layout` node order, or None entries.
            positions: optional list of ``(N_b, 3)`` initial node positions (m), or None entries.

        Returns:
            :class:`SoftBodyResult`.
        """
        params = self.params if duration is None else self.params.with_(duration=float(duration))
        robots = [r if isinstance(r, RobotLayout) else material_grid(r) for r in robots]
        if not robots:
            raise ValueError("simulate() needs at least one robot")
        parts = []
        for start in range(0, len(robots), self.max_batch):
            sl = slice(start, start + self.max_batch)
            parts.append(self._simulate_chunk(
                robots[sl], params,
                None if initial_velocity is None else np.asarray(initial_velocity, dtype=np.float64)[sl],
                None if node_forces is None else list(node_forces)[sl],
                None if positions is None else list(positions)[sl]))
        if len(parts) == 1:
            return parts[0]
        return SoftBodyResult(
            com_trajectory=np.concatenate([p.com_trajectory for p in parts]),
            final_positions=sum((p.final_positions for p in parts), []),
            final_velocities=sum((p.final_velocities for p in parts), []),
            dt=np.concatenate([p.dt for p in parts]), n_steps=np.concatenate([p.n_steps for p in parts]),
            sample_times=parts[0].sample_times, wall_time=sum(p.wall_time for p in parts),
            layouts=sum((p.layouts for p in parts), []))

    def _simulate_chunk(self, robots, params, initial_velocity, node_forces, positions) -> SoftBodyResult:
        kernels = self._k()
        packed = pack_batch(robots, params, self.model, initial_velocity=initial_velocity,
                            node_forces=node_forces, positions=positions)
        nb = len(robots)
        n_samples = params.n_samples
        com = np.zeros((nb, n_samples, 3), dtype=np.float32)
        fa = self._buffer("fa", (packed.n_nodes, 3))
        dt32 = packed.dt.astype(np.float32).reshape(-1, 1)
        t0 = time.perf_counter()
        arrays = [packed.robot_i, dt32, self._act(params), packed.node_f, packed.x, packed.v, packed.f_ext, fa,
                  packed.spr_i, packed.spr_f, packed.spr_start, packed.elem_n, packed.elem_f, com]
        dev = self._to_device(arrays)
        kernels.episode(nb, self._stride(), n_samples, self.model == "fem", params.voxel_size, params.gravity,
                        params.mu_static, params.mu_dynamic, params.min_scale, *dev)
        ti.sync()
        wall = time.perf_counter() - t0
        # results back to the host: one transfer per output array (no-ops on the CPU)
        self._from_device(dev, arrays, (4, 5, 13))
        # dt is used in float32 inside the kernel; report that value.
        dt_used = dt32[:, 0].astype(np.float64)
        splits = packed.robot_i[:, 1]
        xs = np.split(packed.x, splits[:-1])
        vs = np.split(packed.v, splits[:-1])
        return SoftBodyResult(
            com_trajectory=com.astype(np.float64), final_positions=xs, final_velocities=vs,
            dt=dt_used, n_steps=packed.robot_i[:, 6].astype(np.int64),
            sample_times=np.arange(n_samples) / params.sample_rate, wall_time=wall,
            layouts=packed.layouts)

    def internal_forces(self, robots, positions, velocities=None, t: float = 0.0) -> list:
        """Internal forces (elastic + bond dashpots, no gravity / floor) for given node states.

        Args:
            robots: sequence of material arrays or layouts.
            positions: list of ``(N_b, 3)`` node positions (m).
            velocities: optional list of ``(N_b, 3)`` node velocities (m/s).
            t: time for the actuation scales (s).

        Returns:
            list of ``(N_b, 3)`` float64 force arrays (N).
        """
        kernels = self._k()
        robots = [r if isinstance(r, RobotLayout) else material_grid(r) for r in robots]
        packed = pack_batch(robots, self.params, self.model, positions=positions)
        if velocities is not None:
            packed.v[:] = np.concatenate([np.asarray(v, dtype=np.float32) for v in velocities])
        out = np.zeros((packed.n_nodes, 3), dtype=np.float32)
        arrays = [packed.robot_i, self._act(self.params), packed.x, packed.v, out,
                  packed.spr_i, packed.spr_f, packed.elem_n, packed.elem_f]
        dev = self._to_device(arrays)
        kernels.forces(len(robots), self.model == "fem", self.params.voxel_size, float(t), self.params.min_scale, *dev)
        ti.sync()
        self._from_device(dev, arrays, (4,))
        return [a.astype(np.float64) for a in np.split(out, packed.robot_i[:-1, 1])]
