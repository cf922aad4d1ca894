"""Procedural mazes by recursive division (Reynolds 2010; thesis §4.1.4 and §6.1.2).

The 200 x 200 maze is a grid of square cells (``cell`` units, default 25 -- wider than the robot's
16-unit diameter, so every corridor and every gap is comfortably passable). Starting from the
empty box, a chamber is split by a wall along a cell boundary that holds one one-cell gap; each
side becomes a chamber of its own. Chambers narrower than two cells in the cut direction are not
split. Splitting stops after ``subdivisions`` walls or when no chamber can be split.

Decisions the thesis leaves open (docs/maze.md):
    * the next chamber to split is drawn at random with probability proportional to its area,
      which spreads the walls over the maze (plain depth-first recursion would pile them into one
      corner when the count is capped);
    * a chamber is cut across its longer side (a random side when square), at a uniformly drawn
      cell boundary, with the gap at a uniformly drawn cell;
    * start in the centre of the bottom-left cell, goal in the centre of the top-right cell
      (y grows downward, as in the original files), initial heading 0 degrees.

Every wall has a gap and every gap spans a whole cell edge, so all chambers stay connected: the
maze is always solvable. :func:`generate_maze` still checks it with A* at the robot's clearance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ss_taichi.maze.astar import shortest_path
from ss_taichi.maze.instances import ROBOT_RADIUS, Maze

__all__ = ["GeneratorParams", "generate_maze", "generate_mazes"]


@dataclass(frozen=True)
class GeneratorParams:
    """Recursive-division settings.

    Attributes:
        size: maze side length in units (thesis: 200).
        cell: cell side in units; corridors and gaps are at least one cell wide.
    """

    size: float = 200.0
    cell: float = 25.0

    def __post_init__(self) -> None:
        if not 2 * ROBOT_RADIUS < self.cell < math.inf:  # NaN and infinity included
            raise ValueError(f"cell must be a finite number above the robot diameter {2 * ROBOT_RADIUS:g}, got "
                             f"{self.cell:g}")
        if self.size < 2 * self.cell:
            raise ValueError("size must hold at least 2 x 2 cells")

    @property
    def n_cells(self) -> int:
        return int(self.size // self.cell)


def _split(chamber, rng: np.random.Generator):
    """Split chamber ``(x, y, w, h)`` (cells) -> (wall segments in cells, two sub-chambers)."""
    x, y, w, h = chamber
    if w >= 2 and h >= 2:
        vertical = bool(rng.integers(2)) if w == h else w > h
    else:
        vertical = w >= 2
    segments = []
    if vertical:
        at = x + int(rng.integers(1, w))
        gap = y + int(rng.integers(h))
        if gap > y:
            segments.append((at, y, at, gap))
        if gap + 1 < y + h:
            segments.append((at, gap + 1, at, y + h))
        parts = ((x, y, at - x, h), (at, y, x + w - at, h))
    else:
        at = y + int(rng.integers(1, h))
        gap = x + int(rng.integers(w))
        if gap > x:
            segments.append((x, at, gap, at))
        if gap + 1 < x + w:
            segments.append((gap + 1, at, x + w, at))
        parts = ((x, y, w, at - y), (x, at, w, y + h - at))
    return segments, parts


def generate_maze(subdivisions: int, rng: np.random.Generator, params: GeneratorParams = GeneratorParams(),
                  *, name: str = "generated") -> Maze:
    """One maze with at most ``subdivisions`` dividing walls.

    Returns a :class:`Maze` whose ``meta`` holds ``subdivisions`` (walls actually placed) and
    ``astar_length``.
    """
    if subdivisions < 0:
        raise ValueError("subdivisions must be >= 0")
    n = params.n_cells
    chambers = [(0, 0, n, n)]
    segments: list[tuple[int, int, int, int]] = []
    placed = 0
    while placed < subdivisions:
        splittable = [c for c in chambers if c[2] >= 2 or c[3] >= 2]
        if not splittable:
            break
        areas = np.array([c[2] * c[3] for c in splittable], float)
        chamber = splittable[int(rng.choice(len(splittable), p=areas / areas.sum()))]
        new_segments, parts = _split(chamber, rng)
        chambers.remove(chamber)
        chambers.extend(parts)
        segments.extend(new_segments)
        placed += 1
    side = n * params.cell
    boundary = [(0.0, 0.0, side, 0.0), (side, 0.0, side, side), (side, side, 0.0, side), (0.0, side, 0.0, 0.0)]
    inner = [tuple(float(v) * params.cell for v in seg) for seg in segments]
    walls = np.array(boundary + inner, np.float32)
    half = params.cell / 2.0
    maze = Maze(walls, (half, side - half), 0.0, (side - half, half), name=name, source="<generated>")
    path = shortest_path(maze)
    if not path.solvable or not shortest_path(maze, clearance=ROBOT_RADIUS).solvable:
        # Unreachable by construction (every wall has a one-cell gap); guard against regressions.
        raise AssertionError("recursive division produced an unsolvable maze")
    maze.meta.update(subdivisions=placed, requested_subdivisions=int(subdivisions), astar_length=path.length)
    return maze


def generate_mazes(count: int, subdivisions: tuple[int, int], seed: int,
                   params: GeneratorParams = GeneratorParams(), *, prefix: str = "maze") -> list[Maze]:
    """``count`` mazes with subdivision counts drawn uniformly from the inclusive range.

    Maze ``i`` uses its own stream ``SeedSequence(seed).spawn(count)[i]``, so the same seed always
    gives the same mazes, and maze ``i`` does not depend on ``count``.
    """
    lo, hi = subdivisions
    if count < 0 or lo < 0 or hi < lo:
        raise ValueError("count must be >= 0 and subdivisions a range lo <= hi with lo >= 0")
    mazes = []
    for i, child in enumerate(np.random.SeedSequence(seed).spawn(count)):
        rng = np.random.default_rng(child)
        k = int(rng.integers(lo, hi + 1))
        maze = generate_maze(k, rng, params, name=f"{prefix}_{i:03d}")
        maze.meta.update(index=i, seed=int(seed))
        mazes.append(maze)
    return mazes
