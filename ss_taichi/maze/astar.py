"""Shortest start-to-goal paths by A* on a unit grid -- the thesis' maze "complexity" measure.

Convention (chosen because it reproduces the thesis' 240 units for medium and 360 for hard; the
thesis does not say how it measured, see docs/maze.md):

* grid points at integer coordinates inside the walls' bounding box;
* a point is free when its distance to every wall is at least ``clearance`` (default 0.75 --
  any clearance >= sqrt(2)/2 keeps every move between two free points from crossing a wall, and
  0.75 is the smallest such value that closes the sub-unit slits at the hard maze's wall joints);
* 8-connected moves, every move (diagonal too) costing 1 unit -- the Chebyshev metric, so the
  Chebyshev distance to the goal is an exact-admissible, consistent heuristic;
* start and goal are rounded to the nearest grid point; the robot radius is ignored.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from ss_taichi.maze.mazes import Maze, point_segment_distance

__all__ = ["PathResult", "free_grid", "shortest_path", "DEFAULT_CLEARANCE"]

DEFAULT_CLEARANCE = 0.75
_MOVES = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1))


@dataclass(frozen=True)
class PathResult:
    """A* result: ``length`` in maze units (``inf`` if unreachable) and the ``(n, 2)`` path points."""

    length: float
    path: np.ndarray

    @property
    def solvable(self) -> bool:
        return bool(np.isfinite(self.length))


def free_grid(maze: Maze, clearance: float = DEFAULT_CLEARANCE) -> tuple[np.ndarray, int, int]:
    """Boolean ``(ny, nx)`` grid of free points and the grid origin ``(x0, y0)``."""
    xmin, ymin, xmax, ymax = maze.bounds()
    x0, y0 = int(np.floor(xmin)), int(np.floor(ymin))
    xs = np.arange(x0, int(np.ceil(xmax)) + 1)
    ys = np.arange(y0, int(np.ceil(ymax)) + 1)
    gx, gy = np.meshgrid(xs, ys)
    points = np.stack([gx.ravel(), gy.ravel()], axis=1).astype(np.float64)
    free = np.ones(len(points), bool)
    for chunk in range(0, len(points), 20000):
        d = point_segment_distance(points[chunk:chunk + 20000], maze.walls).min(axis=1)
        free[chunk:chunk + 20000] = d >= clearance
    return free.reshape(gy.shape), x0, y0


def shortest_path(maze: Maze, clearance: float = DEFAULT_CLEARANCE) -> PathResult:
    """A* from ``maze.start`` to ``maze.goal`` under the convention in the module docstring."""
    free, x0, y0 = free_grid(maze, clearance)
    ny, nx = free.shape
    start = (int(round(maze.start[0])) - x0, int(round(maze.start[1])) - y0)
    goal = (int(round(maze.goal[0])) - x0, int(round(maze.goal[1])) - y0)
    for point in (start, goal):
        if not (0 <= point[0] < nx and 0 <= point[1] < ny) or not free[point[1], point[0]]:
            return PathResult(float("inf"), np.zeros((0, 2)))
    gx, gy = goal
    best = np.full(free.shape, np.iinfo(np.int32).max, np.int32)
    parent = np.full(free.shape, -1, np.int64)
    best[start[1], start[0]] = 0
    heap = [(max(abs(start[0] - gx), abs(start[1] - gy)), 0, start[0], start[1])]
    while heap:
        _, cost, x, y = heapq.heappop(heap)
        if cost > best[y, x]:
            continue
        if (x, y) == goal:
            break
        for dx, dy in _MOVES:
            u, v = x + dx, y + dy
            if 0 <= u < nx and 0 <= v < ny and free[v, u] and cost + 1 < best[v, u]:
                best[v, u] = cost + 1
                parent[v, u] = y * nx + x
                heapq.heappush(heap, (cost + 1 + max(abs(u - gx), abs(v - gy)), cost + 1, u, v))
    if best[gy, gx] == np.iinfo(np.int32).max:
        return PathResult(float("inf"), np.zeros((0, 2)))
    path = [(gx, gy)]
    node = parent[gy, gx]
    while node >= 0:
        y, x = divmod(int(node), nx)
        path.append((x, y))
        node = parent[y, x]
    path_arr = np.array(path[::-1], np.float64) + (x0, y0)
    return PathResult(float(best[gy, gx]), path_arr)
