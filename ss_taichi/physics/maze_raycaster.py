"""Batched maze-navigation simulator: the Lehman & Stanley robot, one kernel launch per batch.

One concept in one module (it is longer than most: the kernel, its Taichi helpers and the packing of mazes and
networks into the kernel's arrays belong together and change together).

One launch simulates ``B`` robots -- each with its own network and its own maze -- for whole
episodes. The outermost (parallel) loop runs over robots; each thread plays one robot's episode
step by step, exactly in the order of the original benchmark (``shared/reference/maze-domain.md``):

    flush; one zero-velocity environment update (refreshes the sensors); 10 warm-up activation
    calls; then per step: load sensors -> one activation call -> ``w, v += o - 0.5`` clamped to
    +-3 -> displacement from the old heading -> heading += w, wrapped once -> move unless a wall is
    closer than the radius (strict) to the new point -> refresh sensors -> goal flag when the
    distance to the goal is < 5 (the robot is frozen from the next update on).

Numerics follow the original: robot state and geometry in float32 (trigonometry evaluated in
float64 and stored as float32, pi = 3.1415926), network values in float64. Float literals in
float64 expressions are written ``ti.f64(...)``: a bare literal is a float32 constant in Taichi.

Shortcuts that skip work without changing any result (the NumPy reference in ``tests/`` takes none
of them and the two agree bit for bit): a per-maze culling grid lists, per cell, only the walls a
rangefinder or the body can reach from inside it; wall tests use exact sign/magnitude pre-filters
before dividing; the radar computes its angle only near slice borders; activity flags are no
longer recomputed once a pass leaves them unchanged (they depend only on themselves); sensor
readings are written straight into the sensor nodes' activations.

This module owns no evolution logic; it takes packed networks (``ss_taichi.networks``) and packed
mazes (:class:`PackedMazes`) as NumPy arrays and returns NumPy arrays.
"""

# No "from __future__ import annotations": Taichi reads kernel annotations as objects.

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import taichi as ti

from ss_taichi import runtime
from ss_taichi.networks import PackedNetworks

__all__ = [
    "SENSOR_LAYOUTS",
    "RobotConstants",
    "PackedMazes",
    "pack_mazes",
    "Rollout",
    "simulate",
]

#: Sensor layouts: ``lehman2011`` reproduces the original slot quirk (radar written one slot early,
#: back rangefinder never seen, slot 11 constant 0); ``fixed`` is bias, 6 rangefinders, 4 radars.
SENSOR_LAYOUTS = {"lehman2011": 0, "fixed": 1}
N_SENSOR_SLOTS = 11
N_OUTPUTS = 2
PI = 3.1415926  # the original's pi, used everywhere (maze-domain.md §2.1)
#: Smallest parallel-loop range that Taichi's CPU backend splits over its threads (measured, Taichi 1.7.4).
PARALLEL_RANGE = 2048


@dataclass(frozen=True)
class RobotConstants:
    """Robot model constants (maze-domain.md §2.1). Defaults are the original benchmark's."""

    radius: float = 8.0
    range: float = 100.0
    max_speed: float = 3.0
    max_angular_velocity: float = 3.0
    goal_radius: float = 5.0
    warmup_calls: int = 10
    max_passes: int = 19
    rangefinder_angles: tuple[float, ...] = (-90.0, -45.0, 0.0, 45.0, 90.0, -180.0)
    radar_slices: tuple[tuple[float, float], ...] = ((315.0, 405.0), (45.0, 135.0), (135.0, 225.0), (225.0, 315.0))


@dataclass(frozen=True)
class PackedMazes:
    """``M`` mazes as padded arrays.

    Attributes:
        walls: ``(M, W, 4)`` float32 segments (padding rows are ignored via ``n_walls``).
        n_walls: ``(M,)`` int32.
        start: ``(M, 3)`` float32 ``(x, y, heading_degrees)``.
        goal: ``(M, 2)`` float32.
        steps: ``(M,)`` int32 episode length per maze.
        grid: ``(M, 5)`` float32 culling grid per maze: origin x, origin y, cell size, cells in x,
            cells in y.
        cull: ``(M, G, 4)`` int32 per cell ``(ray_first, ray_count, body_first, body_count)``: the
            slices of ``cull_walls`` holding the walls a rangefinder cast from inside the cell can
            reach and the walls a robot body in the cell can touch; the last cell lists all walls
            and serves positions outside the grid.
        cull_walls: ``(M, 2, K)`` int32 wall indices (rangefinder lists, body lists; ascending
            within a cell).
        culled_for: ``(range, radius)`` the lists were built for.
    """

    walls: np.ndarray
    n_walls: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    steps: np.ndarray
    grid: np.ndarray
    cull: np.ndarray
    cull_walls: np.ndarray
    culled_for: tuple[float, float]

    def kernel_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """``maze_f (M, 10)`` float32 (start x, y, heading, goal x, y, grid[5]) and ``maze_i (M, 2)`` int32
        (steps, walls), the layout the kernel reads."""
        maze_f = np.ascontiguousarray(np.concatenate([self.start, self.goal, self.grid], axis=1), np.float32)
        maze_i = np.ascontiguousarray(np.stack([self.steps, self.n_walls], axis=1), np.int32)
        return maze_f, maze_i

    @property
    def n_mazes(self) -> int:
        return int(self.n_walls.shape[0])


def _segment_distances(points: np.ndarray, walls: np.ndarray) -> np.ndarray:
    """float64 distances ``(n_points, n_walls)`` from points to segments (zero-length: to the point)."""
    p = points[:, None, :]
    a, b = walls[None, :, 0:2].astype(np.float64), walls[None, :, 2:4].astype(np.float64)
    ab = b - a
    denom = (ab * ab).sum(-1)
    t = np.clip(((p - a) * ab).sum(-1) / np.where(denom > 0, denom, 1.0), 0.0, 1.0)
    return np.sqrt(((p - (a + t[..., None] * ab)) ** 2).sum(-1))


def _culling_lists(walls: np.ndarray, cell: float, constants: RobotConstants):
    """Per-cell candidate walls for rays and for body contact (exact: conservative distance bounds)."""
    xy = np.concatenate([walls[:, 0:2], walls[:, 2:4]])
    lo = xy.min(axis=0) - cell
    dims = np.maximum(1, np.ceil((xy.max(axis=0) + cell - lo) / cell)).astype(int)
    ix, iy = np.meshgrid(np.arange(dims[0]), np.arange(dims[1]), indexing="xy")
    centres = np.stack([lo[0] + (ix.ravel() + 0.5) * cell, lo[1] + (iy.ravel() + 0.5) * cell], axis=1)
    dist = _segment_distances(centres, walls)  # (G, W)
    reach = cell * np.sqrt(0.5) + 1.0  # half the cell diagonal plus a unit of slack for float32 rounding
    zero_length = (walls[:, 0] == walls[:, 2]) & (walls[:, 1] == walls[:, 3])
    ray_ok = (dist <= constants.range + reach) & ~zero_length[None, :]  # a zero-length wall is never hit
    hit_ok = (dist < constants.radius + reach) | zero_length[None, :]  # ... but always collides
    everything = np.ones((1, walls.shape[0]), bool)
    return lo, dims, np.vstack([ray_ok, everything]), np.vstack([hit_ok, everything])


def _flatten(masks: list[np.ndarray]):
    n_cells = max(m.shape[0] for m in masks)
    width = max(1, max(int(m.sum()) for m in masks))
    start = np.zeros((len(masks), n_cells), np.int32)
    count = np.zeros((len(masks), n_cells), np.int32)
    flat = np.zeros((len(masks), width), np.int32)
    for i, mask in enumerate(masks):
        counts = mask.sum(axis=1)
        count[i, : len(counts)] = counts
        start[i, : len(counts)] = np.concatenate([[0], np.cumsum(counts)[:-1]])
        cells, wall_index = np.nonzero(mask)  # row-major: ascending wall index within each cell
        flat[i, : len(wall_index)] = wall_index
    return start, count, flat


def pack_mazes(mazes: Sequence, steps: Sequence[int], *, cell: float = 20.0,
               constants: RobotConstants = RobotConstants()) -> PackedMazes:
    """Pack ``ss_taichi.maze.Maze`` objects (anything with ``walls``, ``start``, ``heading``, ``goal``).

    Besides the padded walls, each maze gets a uniform culling grid of ``cell``-unit cells listing,
    per cell, the walls a rangefinder (within range + half a cell diagonal) or the robot's body
    (within radius + half a diagonal) could reach from inside the cell. The kernel tests only those,
    in the original order; walls left out provably cannot be hit, so results are unchanged.
    """
    if len(mazes) == 0 or len(mazes) != len(steps):
        raise ValueError("pack_mazes needs one episode length per maze and at least one maze")
    width = max(m.walls.shape[0] for m in mazes)
    walls = np.zeros((len(mazes), width, 4), np.float32)
    n_walls = np.zeros(len(mazes), np.int32)
    start = np.zeros((len(mazes), 3), np.float32)
    goal = np.zeros((len(mazes), 2), np.float32)
    grid = np.zeros((len(mazes), 5), np.float32)
    ray_masks, hit_masks = [], []
    for i, maze in enumerate(mazes):
        walls[i, : maze.walls.shape[0]] = maze.walls
        n_walls[i] = maze.walls.shape[0]
        start[i] = (maze.start[0], maze.start[1], maze.heading)
        goal[i] = maze.goal
        lo, dims, ray_ok, hit_ok = _culling_lists(np.asarray(maze.walls, np.float32), cell, constants)
        grid[i] = (lo[0], lo[1], cell, dims[0], dims[1])
        ray_masks.append(ray_ok)
        hit_masks.append(hit_ok)
    steps_arr = np.asarray(steps, np.int32)
    if (steps_arr < 0).any():
        raise ValueError("episode lengths must be >= 0")
    # The "everything" row of each maze sits at index nx * ny of that maze; pad shorter mazes' tables.
    n_cells = max(m.shape[0] for m in ray_masks)
    ray_masks = [np.vstack([m[:-1], np.zeros((n_cells - m.shape[0], m.shape[1]), bool), m[-1:]]) for m in ray_masks]
    hit_masks = [np.vstack([m[:-1], np.zeros((n_cells - m.shape[0], m.shape[1]), bool), m[-1:]]) for m in hit_masks]
    ray_start, ray_count, ray_walls = _flatten(ray_masks)
    hit_start, hit_count, hit_walls = _flatten(hit_masks)
    cull = np.ascontiguousarray(np.stack([ray_start, ray_count, hit_start, hit_count], axis=2), np.int32)
    width = max(ray_walls.shape[1], hit_walls.shape[1])
    cull_walls = np.zeros((len(mazes), 2, width), np.int32)
    cull_walls[:, 0, : ray_walls.shape[1]] = ray_walls
    cull_walls[:, 1, : hit_walls.shape[1]] = hit_walls
    return PackedMazes(walls, n_walls, start, goal, steps_arr, grid, cull, cull_walls,
                       (float(constants.range), float(constants.radius)))


@dataclass(frozen=True)
class Rollout:
    """Result of :func:`simulate` for ``B`` robots.

    Attributes:
        position: ``(B, 2)`` float32 final positions (the behaviour characterisation).
        heading: ``(B,)`` float32 final headings in degrees.
        reached_goal: ``(B,)`` bool, whether the goal flag was set during the episode.
        reached_step: ``(B,)`` int32, the step (1-based) at which it was set, or -1.
        distance_to_goal: ``(B,)`` float32 final distance to the goal.
        trajectory: ``(B, T + 1, 2)`` float32 positions after the zero-velocity update and after each
            step (rows past a robot's own episode length repeat its final position), or ``None``.
        steps: ``(B,)`` int32 episode length each robot ran.
        wall_time: seconds spent in the kernel (including transfers).
    """

    position: np.ndarray
    heading: np.ndarray
    reached_goal: np.ndarray
    reached_step: np.ndarray
    distance_to_goal: np.ndarray
    trajectory: np.ndarray | None
    steps: np.ndarray
    wall_time: float


# --------------------------------------------------------------------------- kernel helpers
@ti.func
def _activate(code: ti.i32, x: ti.f64) -> ti.f64:
    """Twin of ``ss_taichi.networks.activate_numpy`` (codes in ``ACTIVATIONS``)."""
    y = x
    if code == 1:
        y = 1.0 / (1.0 + ti.exp(-ti.f64(4.924273) * x))
    elif code == 2:
        y = ti.tanh(x)
    elif code == 3:
        y = ti.sin(x)
    elif code == 4:
        y = ti.cos(x)
    elif code == 5:
        y = ti.exp(-x * x)
    elif code == 6:
        y = ti.max(x, 0.0)
    elif code == 7:
        y = ti.abs(x)
    elif code == 8:
        y = x * x
    elif code == 9:
        s = 0.0
        if x > 0.0:
            s = 1.0
        elif x < 0.0:
            s = -1.0
        y = s * ti.sqrt(ti.abs(x))
    elif code == 10:
        y = 1.0 / (1.0 + ti.exp(-x))
    elif code == 11:
        y = 2.0 / (1.0 + ti.exp(-x)) - 1.0
    return y


@ti.func
def _f32trig(deg: ti.f32):
    """cos and sin of an angle in degrees, evaluated in float64 and stored as float32."""
    rad = ti.cast(deg, ti.f64) / ti.f64(180.0) * ti.f64(PI)
    return ti.cast(ti.cos(rad), ti.f32), ti.cast(ti.sin(rad), ti.f32)


@ti.func
def _radar_slice(rx: ti.f32, ry: ti.f32, consts: ti.template()) -> ti.i32:
    """Index of the radar slice that holds the goal direction (rx, ry) in the robot frame.

    The original computes theta = atan(ry / rx) in degrees (+180 when rx < 0; 90 or 270 when
    rx == 0) and tests each slice [lo, hi) with theta and theta + 360. Away from the slice borders
    (|ry / rx| = 1) the slice follows from the ratio alone; near them the angle is computed exactly
    as the original does, so the result is identical either way.
    """
    angle = ti.cast(0.0, ti.f32)
    if rx == 0.0:
        angle = 270.0
        if ry > 0.0:
            angle = 90.0
    else:
        v = ry / rx
        if ti.abs(v) < 0.99 or ti.abs(v) > 1.01:
            # representative angles strictly inside the slice the exact angle falls in
            if ti.abs(v) < 1.0:
                angle = 0.0
            elif v > 0.0:
                angle = 60.0
            else:
                angle = -60.0
        else:
            angle = ti.cast(ti.atan2(ti.cast(v, ti.f64), ti.f64(1.0)) / ti.f64(PI) * ti.f64(180.0), ti.f32)
        if rx < 0.0:
            angle = angle + 180.0
    found = 0
    for q in ti.static(range(4)):
        lo, hi = consts[2, q], consts[3, q]
        if (angle >= lo and angle < hi) or (angle + 360.0 >= lo and angle + 360.0 < hi):
            found = q
    return found


@ti.func
def _cell_of(maze_f: ti.template(), m: ti.i32, x: ti.f32, y: ti.f32, fallback: ti.i32) -> ti.i32:
    """Culling-grid cell holding (x, y), or ``fallback`` (the all-walls list) outside the grid.

    ``maze_f[m, 5:10]`` holds the grid: origin x, origin y, cell size, cells in x, cells in y.
    """
    fx = (x - maze_f[m, 5]) / maze_f[m, 7]
    fy = (y - maze_f[m, 6]) / maze_f[m, 7]
    cell = fallback
    if fx >= 0.0 and fy >= 0.0 and fx < maze_f[m, 8] and fy < maze_f[m, 9]:  # also false for NaN
        cell = ti.cast(fy, ti.i32) * ti.cast(maze_f[m, 8], ti.i32) + ti.cast(fx, ti.i32)
    return cell


@ti.func
def _collides(walls: ti.template(), m: ti.i32, candidates: ti.template(), first: ti.i32, count: ti.i32,
              px: ti.f32, py: ti.f32, radius: ti.f32) -> ti.i32:
    # candidates[m, 1, q]: the body-contact list of the culling grid
    """1 if any candidate wall of maze ``m`` is at distance < radius from (px, py) (maze-domain.md §2.5)."""
    hit = 0
    margin = radius + 1.0
    for q in range(first, first + count):
        if hit == 0:
            w = candidates[m, 1, q]
            ax, ay, bx, by = walls[m, w, 0], walls[m, w, 1], walls[m, w, 2], walls[m, w, 3]
            # Exact pre-filter: a point this far outside the wall's box is farther than the radius.
            if (px > ti.min(ax, bx) - margin and px < ti.max(ax, bx) + margin
                    and py > ti.min(ay, by) - margin and py < ti.max(ay, by) + margin):
                ex, ey = bx - ax, by - ay
                utop = (px - ax) * ex + (py - ay) * ey
                ubot = ex * ex + ey * ey
                d = ti.cast(0.0, ti.f32)
                if ubot != 0.0:
                    u = utop / ubot
                    if u < 0.0 or u > 1.0:
                        dax, day = ax - px, ay - py
                        dbx, dby = bx - px, by - py
                        d1 = ti.sqrt(dax * dax + day * day)
                        d2 = ti.sqrt(dbx * dbx + dby * dby)
                        d = ti.min(d1, d2)
                    else:
                        qx = ax + u * ex
                        qy = ay + u * ey
                        dx, dy = qx - px, qy - py
                        d = ti.sqrt(dx * dx + dy * dy)
                if d < radius:
                    hit = 1
    return hit


@ti.func
def _cast_rays(walls: ti.template(), m: ti.i32, candidates: ti.template(), first: ti.i32, count: ti.i32,
               cx: ti.f32, cy: ti.f32, rdx: ti.template(), rdy: ti.template(), max_range: ti.f32, n_rays: ti.i32):
    """Rangefinder distances from C = (cx, cy) along the 6 ray vectors ``(rdx[r], rdy[r])``.

    Per wall A->B and ray C->D the original tests ``0 < r < 1`` and ``0 < s < 1`` with
    ``r = rTop / bot`` (along the wall) and ``s = sTop / bot`` (along the ray), and measures the
    distance from C to the hit point A + r (B - A). The loop runs over walls outside and rays inside
    so that each wall is loaded, and its ray-independent terms computed, once per step.
    """
    dist = ti.Vector([max_range] * 6, dt=ti.f32)
    for q in range(first, first + count):
        w = candidates[m, 0, q]  # the rangefinder list of the culling grid
        ax, ay, bx, by = walls[m, w, 0], walls[m, w, 1], walls[m, w, 2], walls[m, w, 3]
        ex, ey = bx - ax, by - ay
        acy, acx = ay - cy, ax - cx
        s_top = acy * ex - acx * ey
        # Exact pre-filter of 0 < r < 1 and 0 < s < 1 (non-zero tops, signs equal to bot's, |top| < |bot|),
        # evaluated for every ray without branching: most walls are hit by no ray, and a per-ray branch
        # mispredicts often (measured 12 % of the whole episode).
        candidate = ti.Vector([0] * 6, dt=ti.i32)
        any_candidate = 0
        for r in ti.static(range(6)):
            r_top = acy * rdx[r] - acx * rdy[r]
            bot = ex * rdy[r] - ey * rdx[r]
            abs_bot = ti.abs(bot)
            bot_positive = bot > 0.0
            candidate[r] = ((ti.abs(r_top) < abs_bot) & (ti.abs(s_top) < abs_bot) & (r_top != 0.0) & (s_top != 0.0)
                            & ((r_top > 0.0) == bot_positive) & ((s_top > 0.0) == bot_positive)
                            & (r < n_rays))  # lehman2011 never reads the back rangefinder
            any_candidate |= candidate[r]
        if any_candidate != 0:
            for r in ti.static(range(6)):
                if candidate[r] != 0:
                    r_top = acy * rdx[r] - acx * rdy[r]
                    bot = ex * rdy[r] - ey * rdx[r]
                    rr = r_top / bot
                    ss = s_top / bot
                    if rr > 0.0 and rr < 1.0 and ss > 0.0 and ss < 1.0:
                        ix = ax + rr * ex
                        iy = ay + rr * ey
                        ddx, ddy = ix - cx, iy - cy
                        d = ti.sqrt(ddx * ddx + ddy * ddy)
                        if d < dist[r]:
                            dist[r] = d
    return dist


@ti.func
def _network_pass(b: ti.i32, n_compute: ti.i32, node_i: ti.template(), link_src: ti.template(),
                  link_weight: ti.template(), state: ti.template(), act_flag: ti.template(),
                  flags_stable: ti.i32) -> ti.i32:
    """One synchronous pass (rtNEAT ``Network::activate`` loop body); returns 1 if flags changed.

    Sums read the previous pass's outputs (``act`` doubles as ``get_active_out()``: a node that was
    never activated holds 0). Activity flags are recomputed in node-list order: earlier nodes
    already carry this pass's flag, later ones the previous pass's; a node's own flag is reset
    before its links are read, so a self-link can never set it. Flags depend only on flags, so once
    a pass leaves them unchanged (``flags_stable``) they are skipped.
    """
    changed = 0
    for c in range(n_compute):
        i = node_i[b, c, 4]
        total = ti.cast(0.0, ti.f64)
        s0 = node_i[b, i, 2]
        if flags_stable == 0:
            old = act_flag[b, i]
            act_flag[b, i] = 0
            flag = 0
            for k in range(s0, s0 + node_i[b, i, 3]):
                j = link_src[b, k]
                flag = flag | act_flag[b, j]
                total += link_weight[b, k] * state[b, j, 0]
            act_flag[b, i] = flag
            if flag != old:
                changed = 1
        else:
            for k in range(s0, s0 + node_i[b, i, 3]):
                total += link_weight[b, k] * state[b, link_src[b, k], 0]
        state[b, i, 1] = total
    for c in range(n_compute):
        i = node_i[b, c, 4]
        if act_flag[b, i] != 0:
            state[b, i, 0] = _activate(node_i[b, i, 1], state[b, i, 1])
    return changed


@ti.kernel
def _simulate_kernel(
    walls: ti.types.ndarray(dtype=ti.f32, ndim=3),
    maze_f: ti.types.ndarray(dtype=ti.f32, ndim=2),
    maze_i: ti.types.ndarray(dtype=ti.i32, ndim=2),
    cull: ti.types.ndarray(dtype=ti.i32, ndim=3),
    cull_walls: ti.types.ndarray(dtype=ti.i32, ndim=3),
    net_i: ti.types.ndarray(dtype=ti.i32, ndim=2),
    node_i: ti.types.ndarray(dtype=ti.i32, ndim=3),
    link_src: ti.types.ndarray(dtype=ti.i32, ndim=2),
    link_weight: ti.types.ndarray(dtype=ti.f64, ndim=2),
    state: ti.types.ndarray(dtype=ti.f64, ndim=3),
    act_flag: ti.types.ndarray(dtype=ti.i32, ndim=2),
    consts: ti.types.ndarray(dtype=ti.f32, ndim=2),
    out: ti.types.ndarray(dtype=ti.f32, ndim=2),
    trajectory: ti.types.ndarray(dtype=ti.f32, ndim=3),
    record: ti.i32,
    layout: ti.i32,
    radius: ti.f32,
    max_range: ti.f32,
    max_speed: ti.f32,
    max_ang: ti.f32,
    goal_radius: ti.f32,
    warmup_calls: ti.i32,
    max_passes: ti.i32,
    spread: ti.i32,
):
    """Simulate every robot's whole episode (see the module docstring for the step order).

    Layout of the wide arguments (few arguments keep the launch cheap):
        walls ``(M, W, 4)``; maze_f ``(M, 10)`` start x, y, heading, goal x, y, culling grid x0, y0, cell,
        nx, ny; maze_i ``(M, 2)`` steps, walls; cull ``(M, G, 4)`` and cull_walls ``(M, 2, K)`` (PackedMazes).
        net_i ``(B, 5)``: nodes, compute nodes, output 0, output 1, maze index.
        node_i ``(B, N, 6)``: kind, activation, first incoming link, incoming count, compute order,
        sensor index (the last two valid for their first n_compute / 11 entries).
        link_src, link_weight ``(B, L)``; state ``(B, N, 2)`` activation and input sum (scratch);
        act_flag ``(B, N)`` (scratch); consts ``(4, 6)`` rangefinder cos, sin, radar bounds.
        out ``(B, 6)``: x, y, heading, distance to goal, reached (0/1), reached step.
        trajectory ``(B, T + 1, 2)`` when ``record`` else ``(1, 1, 2)``.
    """
    # Taichi's CPU thread pool leaves small ranges (under ~2,000 items, measured) on one thread,
    # so small batches spread their robots over a longer range of which every spread-th item works.
    for item in range(net_i.shape[0] * spread):
        if item % spread == 0:
            b = item // spread
            m = net_i[b, 4]
            fallback = cull.shape[1] - 1  # the all-walls row
            n_rays = 6
            if layout == 0:
                n_rays = 5  # lehman2011 overwrites the back rangefinder's slot: no need to cast it
            gx, gy = maze_f[m, 3], maze_f[m, 4]
            x, y, h = maze_f[m, 0], maze_f[m, 1], maze_f[m, 2]
            speed = ti.cast(0.0, ti.f32)
            ang_vel = ti.cast(0.0, ti.f32)
            reached = 0
            reached_step = -1
            nn = net_i[b, 0]
            nc = net_i[b, 1]
            out0 = net_i[b, 2]
            out1 = net_i[b, 3]
            # Flush: activations and counts to 0. Sensors count as active sources for the gating
            # ("in_node->type == SENSOR"), so their flag is set once here.
            flags_stable = 0
            for i in range(nn):
                state[b, i, 0] = 0.0
                state[b, i, 1] = 0.0
                act_flag[b, i] = 0
                if node_i[b, i, 0] == 0:
                    act_flag[b, i] = 1
            # cos/sin of the current heading in float64; reused by the next displacement.
            rad0 = ti.cast(h, ti.f64) / ti.f64(180.0) * ti.f64(PI)
            cos_h = ti.cos(rad0)
            sin_h = ti.sin(rad0)
            t_total = maze_i[m, 0]
            # step == -1 is the zero-velocity update that only refreshes the sensors.
            for step in range(-1, t_total):
                if step >= 0:
                    # ---- load sensors, one activation call (10 warm-up calls before the first step)
                    calls = 1
                    if step == 0:
                        calls = warmup_calls + 1
                    for call in range(calls):
                        # Sensor nodes already hold the readings: the environment update writes them
                        # straight into act, which nothing reads between that update and this call.
                        passes = 0
                        while True:
                            changed = _network_pass(b, nc, node_i, link_src, link_weight, state, act_flag, flags_stable)
                            if changed == 0:
                                flags_stable = 1
                            passes += 1
                            # "every output has been active once": flags never turn off again within an
                            # evaluation (they are monotone over passes), so the current flag says it.
                            if (act_flag[b, out0] != 0 and act_flag[b, out1] != 0) or passes >= max_passes:
                                break
                    # ---- apply outputs as accelerations (maze-domain.md §2.4)
                    ang_vel = ti.cast(ti.cast(ang_vel, ti.f64) + (state[b, out0, 0] - ti.f64(0.5)), ti.f32)
                    speed = ti.cast(ti.cast(speed, ti.f64) + (state[b, out1, 0] - ti.f64(0.5)), ti.f32)
                    speed = ti.min(ti.max(speed, -max_speed), max_speed)
                    ang_vel = ti.min(ti.max(ang_vel, -max_ang), max_ang)
                # ---- environment update (maze-domain.md §2.5); a robot at the goal is frozen
                if reached == 0:
                    vx = ti.cast(cos_h * ti.cast(speed, ti.f64), ti.f32)
                    vy = ti.cast(sin_h * ti.cast(speed, ti.f64), ti.f32)
                    h = h + ang_vel
                    if h > 360.0:
                        h = h - 360.0
                    if h < 0.0:
                        h = h + 360.0
                    nx = vx + x
                    ny = vy + y
                    c = _cell_of(maze_f, m, nx, ny, fallback)
                    if _collides(walls, m, cull_walls, cull[m, c, 2], cull[m, c, 3], nx, ny, radius) == 0:
                        x, y = nx, ny
                    rad = ti.cast(h, ti.f64) / ti.f64(180.0) * ti.f64(PI)
                    cos_h = ti.cos(rad)
                    sin_h = ti.sin(rad)
                    ch = ti.cast(cos_h, ti.f32)
                    sh = ti.cast(sin_h, ti.f32)
                    # rangefinders: unrotated far point, then rotated about the robot by the heading
                    rdx = ti.Vector([0.0] * 6, dt=ti.f32)
                    rdy = ti.Vector([0.0] * 6, dt=ti.f32)
                    for r in ti.static(range(6)):
                        fx = x + consts[0, r] * max_range
                        fy = y + consts[1, r] * max_range
                        ox, oy = fx - x, fy - y
                        dx = (ch * ox - sh * oy) + x
                        dy = (sh * ox + ch * oy) + y
                        rdx[r] = dx - x
                        rdy[r] = dy - y
                    c = _cell_of(maze_f, m, x, y, fallback)
                    readings = _cast_rays(walls, m, cull_walls, cull[m, c, 0], cull[m, c, 1], x, y, rdx, rdy,
                                          max_range, n_rays)
                    for r in ti.static(range(6)):
                        if r < 5 or layout == 1:  # lehman2011: the back rangefinder's slot is overwritten
                            state[b, node_i[b, 1 + r, 5], 0] = ti.cast(readings[r] / max_range, ti.f64)
                    # radar: goal rotated about the robot by -heading, angle in (-90, 270]
                    ox, oy = gx - x, gy - y
                    tx = (ch * ox + sh * oy) + x
                    ty = (-sh * ox + ch * oy) + y
                    rx, ry = tx - x, ty - y
                    first_radar = 7
                    if layout == 0:
                        first_radar = 6
                    slice_ = _radar_slice(rx, ry, consts)
                    for q in ti.static(range(4)):
                        state[b, node_i[b, first_radar + q, 5], 0] = 0.0
                    state[b, node_i[b, first_radar + slice_, 5], 0] = 1.0
                    state[b, node_i[b, 0, 5], 0] = 1.0
                    if layout == 0:
                        state[b, node_i[b, 10, 5], 0] = 0.0
                if step >= 0:
                    ddx, ddy = x - gx, y - gy
                    if reached == 0 and ti.sqrt(ddx * ddx + ddy * ddy) < goal_radius:
                        reached = 1
                        reached_step = step + 1
                if record != 0:
                    trajectory[b, step + 1, 0] = x
                    trajectory[b, step + 1, 1] = y
            if record != 0:
                for t in range(t_total + 1, trajectory.shape[1]):
                    trajectory[b, t, 0] = x
                    trajectory[b, t, 1] = y
            ddx, ddy = x - gx, y - gy
            out[b, 0] = x
            out[b, 1] = y
            out[b, 2] = h
            out[b, 3] = ti.sqrt(ddx * ddx + ddy * ddy)
            out[b, 4] = ti.cast(reached, ti.f32)
            out[b, 5] = ti.cast(reached_step, ti.f32)


def _sensor_constants(constants: RobotConstants) -> np.ndarray:
    """``(4, 6)`` float32: rangefinder cos and sin (rows 0-1), radar slice bounds (rows 2-3, first 4)."""
    # math.cos/sin (the C library, like the compiled kernel) rather than NumPy's own SIMD versions.
    rad = [float(np.float32(a)) / 180.0 * PI for a in constants.rangefinder_angles]
    table = np.zeros((4, 6), np.float32)
    table[0] = [math.cos(r) for r in rad]
    table[1] = [math.sin(r) for r in rad]
    table[2, :4] = [lo for lo, _ in constants.radar_slices]
    table[3, :4] = [hi for _, hi in constants.radar_slices]
    return table


def simulate(
    networks: PackedNetworks,
    mazes: PackedMazes,
    robot_maze: np.ndarray | None = None,
    *,
    sensor_layout: str = "lehman2011",
    record_trajectory: bool = False,
    constants: RobotConstants = RobotConstants(),
) -> Rollout:
    """Simulate ``B`` robots for whole episodes in one kernel launch.

    Args:
        networks: ``B`` packed controllers (11 sensor slots, 2 outputs: angular, speed).
        mazes: ``M`` packed mazes with their episode lengths.
        robot_maze: ``(B,)`` int index of each robot's maze (default: all in maze 0).
        sensor_layout: ``"lehman2011"`` (default, the original slot quirk) or ``"fixed"``.
        record_trajectory: also return every robot's ``(T + 1, 2)`` positions.
        constants: robot model constants.

    Returns:
        A :class:`Rollout`.
    """
    if sensor_layout not in SENSOR_LAYOUTS:
        raise ValueError(f"sensor_layout must be one of {', '.join(SENSOR_LAYOUTS)}, got {sensor_layout!r}")
    if len(constants.rangefinder_angles) != 6 or len(constants.radar_slices) != 4:
        raise ValueError("the robot has 6 rangefinders and 4 radar slices")
    runtime.ensure_initialized()
    batch = networks.batch_size
    if robot_maze is None:
        robot_maze = np.zeros(batch, np.int32)
    robot_maze = np.ascontiguousarray(robot_maze, dtype=np.int32)
    if robot_maze.shape != (batch,):
        raise ValueError(f"robot_maze must have shape ({batch},), got {robot_maze.shape}")
    if batch and (robot_maze.min() < 0 or robot_maze.max() >= mazes.n_mazes):
        raise ValueError("robot_maze indexes a maze that was not packed")
    if batch and (networks.n_sensors != N_SENSOR_SLOTS).any():
        raise ValueError(f"every maze controller needs {N_SENSOR_SLOTS} sensor nodes (bias + 10 inputs)")
    if mazes.culled_for != (float(constants.range), float(constants.radius)):
        raise ValueError("mazes were packed for another rangefinder range or robot radius: "
                         "pack_mazes(..., constants=...) with the same constants")
    width = networks.max_nodes
    # The kernel reads few, wide arrays: every ndarray argument costs tens of microseconds per launch.
    net_i = np.stack([networks.n_nodes, networks.n_compute, networks.output_index[:, 0],
                      networks.output_index[:, 1], robot_maze], axis=1).astype(np.int32)
    node_i = np.zeros((batch, width, 6), np.int32)
    node_i[:, :, 0] = networks.node_kind
    node_i[:, :, 1] = networks.node_activation
    node_i[:, :, 2] = networks.in_start
    node_i[:, :, 3] = networks.in_count
    node_i[:, :, 4] = networks.compute_order
    node_i[:, : networks.sensor_index.shape[1], 5] = networks.sensor_index
    state = np.zeros((batch, width, 2), np.float64)  # activation, weighted input sum
    act_flag = np.zeros((batch, width), np.int32)
    out = np.zeros((batch, 6), np.float32)
    max_steps = int(mazes.steps[robot_maze].max()) if batch else 0
    trajectory = np.zeros((batch, max_steps + 1, 2) if record_trajectory else (1, 1, 2), np.float32)
    maze_f, maze_i = mazes.kernel_arrays()
    began = time.perf_counter()
    if batch:
        _simulate_kernel(
            mazes.walls, maze_f, maze_i, mazes.cull, mazes.cull_walls,
            net_i, node_i, networks.link_src, networks.link_weight, state, act_flag,
            _sensor_constants(constants), out, trajectory,
            int(record_trajectory), SENSOR_LAYOUTS[sensor_layout],
            constants.radius, constants.range, constants.max_speed, constants.max_angular_velocity,
            constants.goal_radius, constants.warmup_calls, constants.max_passes, -(-PARALLEL_RANGE // batch),
        )
        ti.sync()
    wall = time.perf_counter() - began
    return Rollout(
        position=out[:, :2].copy(),
        heading=out[:, 2].copy(),
        reached_goal=out[:, 4] != 0,
        reached_step=out[:, 5].astype(np.int32),
        distance_to_goal=out[:, 3].copy(),
        trajectory=trajectory if record_trajectory else None,
        steps=mazes.steps[robot_maze].astype(np.int32),
        wall_time=wall,
    )
