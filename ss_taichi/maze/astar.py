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

``metric="octile"`` prices a diagonal move at sqrt(2) instead: the grid's approximation of the Euclidean
length a robot must travel. With ``clearance`` at the robot radius (8) it is the *travel length* we use to
judge whether an episode leaves a robot enough steps (docs/maze.md, "Travel length, for designing mazes"); it is not the
thesis' complexity measure.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from ss_taichi.maze.instances import Maze, point_segment_distance

__all__ = ["PathResult", "free_grid", "shortest_path", "DEFAULT_CLEARANCE", "METRICS"]

DEFAULT_CLEARANCE = 0.75
METRICS = ("chebyshev", "octile")
_MOVES = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1))
_SQRT2 = float(np.sqrt(2.0))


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


def shortest_path(maze: Maze, clearance: float = DEFAULT_CLEARANCE, metric: str = "chebyshev") -> PathResult:
    """A* from ``maze.start`` to ``maze.goal`` under the convention in the module docstring.

    ``metric``: ``"chebyshev"`` (every move costs 1; the thesis' measure) or ``"octile"`` (diagonals cost
    sqrt(2)). Each heuristic is the exact distance on the open grid, so both are admissible and consistent.
    """
    if metric not in METRICS:
        raise ValueError(f"metric must be one of {METRICS}, got {metric!r}")
    diagonal = 1.0 if metric == "chebyshev" else _SQRT2
    free, x0, y0 = free_grid(maze, clearance)
    ny, nx = free.shape
    start = (int(round(maze.start[0])) - x0, int(round(maze.start[1])) - y0)
    goal = (int(round(maze.goal[0])) - x0, int(round(maze.goal[1])) - y0)
    for point in (start, goal):
        if not (0 <= point[0] < nx and 0 <= point[1] < ny) or not free[point[1], point[0]]:
            return PathResult(float("inf"), np.zeros((0, 2)))
    gx, gy = goal

    def heuristic(x: int, y: int) -> float:
        dx, dy = abs(x - gx), abs(y - gy)
        return max(dx, dy) + (diagonal - 1.0) * min(dx, dy)

    best = np.full(free.shape, np.inf)
    parent = np.full(free.shape, -1, np.int64)
    best[start[1], start[0]] = 0.0
    heap = [(heuristic(*start), 0.0, start[0], start[1])]
    while heap:
        _, cost, x, y = heapq.heappop(heap)
        if cost > best[y, x]:
            continue
        if (x, y) == goal:
            break
        for dx, dy in _MOVES:
            u, v = x + dx, y + dy
            step = diagonal if dx and dy else 1.0
            if 0 <= u < nx and 0 <= v < ny and free[v, u] and cost + step < best[v, u]:
                best[v, u] = cost + step
                parent[v, u] = y * nx + x
                heapq.heappush(heap, (cost + step + heuristic(u, v), cost + step, u, v))
    if not np.isfinite(best[gy, gx]):
        return PathResult(float("inf"), np.zeros((0, 2)))
    path = [(gx, gy)]
    node = parent[gy, gx]
    while node >= 0:
        y, x = divmod(int(node), nx)
        path.append((x, y))
        node = parent[y, x]
    path_arr = np.array(path[::-1], np.float64) + (x0, y0)
    return PathResult(float(best[gy, gx]), path_arr)
