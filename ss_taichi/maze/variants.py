"""Variants of a hand-designed maze: the small edits a designer tries, drawn at random and kept when the geometry
checks of a calibration band pass (issue 20, item 2; docs/maze.md, "Variants of a design").

Four edits, each on the walls inside the maze (the outer walls, those on the walls' bounding box, are never moved,
so the outer size stays the design's):

* ``pocket``: a dead end -- a new wall from a point of an existing wall (outer walls included), perpendicular to
  it, into the free space on one side, ``pocket`` units long, and cut back so that at least :data:`PASSAGE` units
  remain free in front of it (it narrows a passage, never closes one);
* ``shift``: a wall moved sideways by ``shift`` units (a passage made narrower on one side, wider on the other);
* ``stretch``: one end of a wall moved along the wall by ``stretch`` units, out (longer) or in (shorter, never
  below :data:`MIN_WALL`);
* ``open``: a wall removed (two passages joined: a dead end becomes a loop, or a short cut appears, which the A*
  band then rejects). Opt-in (not in :data:`DEFAULT_OPERATORS`), so that the defaults draw what they drew before it.

New coordinates are rounded to 0.1 units. A variant is kept when :func:`~ss_taichi.maze.calibration.check_geometry`
accepts it for the band (A* length, the robot's reachability, the outer box) and it differs from the base and
from the variants kept before it. Everything is drawn from one ``numpy.random.Generator`` seeded by the root seed,
so the same command writes the same files.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ss_taichi.maze.calibration import Band, check_geometry
from ss_taichi.maze.instances import Maze

__all__ = ["OPERATORS", "DEFAULT_OPERATORS", "VariantParams", "Variant", "interior_walls", "edit_maze",
           "make_variants", "PASSAGE", "MIN_WALL", "OUTER_MARGIN"]

#: The edits :func:`edit_maze` can draw from.
OPERATORS = ("pocket", "shift", "stretch", "open")
#: The edits drawn unless others are named (``open`` came later and is asked for by name).
DEFAULT_OPERATORS = ("pocket", "shift", "stretch")
#: Free space (maze units) a pocket leaves in front of it: twice the robot's diameter (the robot has radius 8).
PASSAGE = 32.0
#: A shortened wall keeps at least this length.
MIN_WALL = 5.0
#: A wall whose two ends lie within this many units of the same side of the bounding box is an outer wall.
OUTER_MARGIN = 12.0


@dataclass(frozen=True)
class VariantParams:
    """How variants are drawn.

    Attributes:
        edits: inclusive range of edits per variant.
        operators: the edits to draw from (uniformly), a subset of :data:`OPERATORS`.
        pocket, shift, stretch: inclusive ranges (maze units) of a pocket's length, a sideways move and a change
            of a wall's length.
        tries_per_variant: drawn candidates per wanted variant before :func:`make_variants` gives up.
    """

    edits: tuple[int, int] = (1, 3)
    operators: tuple[str, ...] = DEFAULT_OPERATORS
    pocket: tuple[float, float] = (15.0, 45.0)
    shift: tuple[float, float] = (4.0, 12.0)
    stretch: tuple[float, float] = (5.0, 25.0)
    tries_per_variant: int = 40

    def __post_init__(self) -> None:
        unknown = [o for o in self.operators if o not in OPERATORS]
        if unknown or not self.operators:
            raise ValueError(f"operators must be a non-empty subset of {', '.join(OPERATORS)}, got "
                             f"{', '.join(self.operators) or 'none'}")
        low, high = self.edits
        if not 1 <= low <= high:
            raise ValueError(f"edits must be a range 1 <= low <= high, got {low}-{high}")
        for name in ("pocket", "shift", "stretch"):
            a, b = getattr(self, name)
            if not 0 < a <= b:
                raise ValueError(f"{name} must be a range 0 < low <= high, got {a}-{b}")
        if self.tries_per_variant < 1:
            raise ValueError(f"tries_per_variant must be positive, got {self.tries_per_variant}")


@dataclass
class Variant:
    """A kept variant: the maze, its edits (``{"edit", "wall", ...}`` dicts, in order) and its geometry checks."""

    maze: Maze
    edits: list[dict]
    geometry: dict = field(default_factory=dict)


def interior_walls(maze: Maze, margin: float = OUTER_MARGIN) -> np.ndarray:
    """Indices of the walls inside the maze (``(k,)`` int64, in file order): all but the outer ones, whose two ends
    both lie within ``margin`` units of the same side of the walls' bounding box (the authored mazes' outer walls
    are not axis-aligned: the hard maze's run from (41, 5) to (3, 8), (4, 49), (7, 202), ...)."""
    x0, y0, x1, y1 = maze.bounds()
    w = maze.walls.astype(np.float64)
    outer = np.zeros(len(w), bool)
    for coord, edge in ((0, x0), (0, x1), (1, y0), (1, y1)):
        outer |= (np.abs(w[:, coord] - edge) <= margin) & (np.abs(w[:, coord + 2] - edge) <= margin)
    return np.flatnonzero(~outer)


def _ray_free_length(walls: np.ndarray, origin: np.ndarray, direction: np.ndarray, skip: int) -> float:
    """Distance from ``origin`` along the unit ``direction`` to the first wall other than ``skip`` (inf if none)."""
    a, b = walls[:, 0:2], walls[:, 2:4]
    seg = b - a
    denom = direction[0] * seg[:, 1] - direction[1] * seg[:, 0]
    rel = a - origin
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (rel[:, 0] * seg[:, 1] - rel[:, 1] * seg[:, 0]) / denom  # along the ray
        u = (rel[:, 0] * direction[1] - rel[:, 1] * direction[0]) / denom  # along the wall
    hit = (np.abs(denom) > 1e-12) & (t > 1e-9) & (u >= 0.0) & (u <= 1.0)
    hit[skip] = False
    return float(t[hit].min()) if hit.any() else float("inf")


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(bounds[0], bounds[1]))


def _round(values) -> list[float]:
    return [round(float(v), 1) for v in values]


def _pocket(walls: np.ndarray, box: tuple, rng: np.random.Generator, p: VariantParams) -> tuple[np.ndarray, dict] | None:
    i = int(rng.integers(len(walls)))
    a, b = walls[i, 0:2], walls[i, 2:4]
    length = float(np.hypot(*(b - a)))
    if length < 2 * MIN_WALL:
        return None
    along = (b - a) / length
    side = 1.0 if rng.random() < 0.5 else -1.0
    normal = side * np.array([-along[1], along[0]])
    origin = a + float(rng.uniform(0.15, 0.85)) * (b - a)
    want = _uniform(rng, p.pocket)
    free = _ray_free_length(walls, origin, normal, i)
    reach = min(want, free - PASSAGE)
    if not np.isfinite(free) or reach < p.pocket[0]:  # pointing out of the maze, or no room
        return None
    end = origin + reach * normal
    new = np.array([_round([*origin, *end])])
    if not _inside(new[0], box):
        return None
    return np.concatenate([walls, new]), {"edit": "pocket", "wall": i, "from": _round(origin), "to": _round(end)}


def _inside(wall: np.ndarray, box: tuple[float, float, float, float]) -> bool:
    x0, y0, x1, y1 = box
    return bool(x0 <= min(wall[0], wall[2]) and max(wall[0], wall[2]) <= x1 and y0 <= min(wall[1], wall[3])
                and max(wall[1], wall[3]) <= y1)


def _shift(walls: np.ndarray, interior: np.ndarray, box: tuple, rng: np.random.Generator,
           p: VariantParams) -> tuple[np.ndarray, dict] | None:
    if not len(interior):
        return None
    i = int(interior[rng.integers(len(interior))])
    a, b = walls[i, 0:2], walls[i, 2:4]
    length = float(np.hypot(*(b - a)))
    if length == 0:
        return None
    along = (b - a) / length
    by = (1.0 if rng.random() < 0.5 else -1.0) * _uniform(rng, p.shift)
    move = by * np.array([-along[1], along[0]])
    out = walls.copy()
    out[i] = _round([*(a + move), *(b + move)])
    return (out, {"edit": "shift", "wall": i, "by": round(by, 1)}) if _inside(out[i], box) else None


def _stretch(walls: np.ndarray, interior: np.ndarray, box: tuple, rng: np.random.Generator,
             p: VariantParams) -> tuple[np.ndarray, dict] | None:
    if not len(interior):
        return None
    i = int(interior[rng.integers(len(interior))])
    a, b = walls[i, 0:2].copy(), walls[i, 2:4].copy()
    length = float(np.hypot(*(b - a)))
    if length == 0:
        return None
    by = (1.0 if rng.random() < 0.5 else -1.0) * _uniform(rng, p.stretch)
    if length + by < MIN_WALL:
        return None
    end = int(rng.integers(2))  # 0: move a away from b, 1: move b away from a
    along = (b - a) / length
    if end:
        b = b + by * along
    else:
        a = a - by * along
    out = walls.copy()
    out[i] = _round([*a, *b])
    return (out, {"edit": "stretch", "wall": i, "end": end, "by": round(by, 1)}) if _inside(out[i], box) else None


def _open(walls: np.ndarray, interior: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, dict] | None:
    if not len(interior):
        return None
    i = int(interior[rng.integers(len(interior))])
    return np.delete(walls, i, axis=0), {"edit": "open", "wall": i, "removed": _round(walls[i])}


def edit_maze(maze: Maze, rng: np.random.Generator, params: VariantParams = VariantParams()) -> tuple[Maze, list[dict]]:
    """One random variant of ``maze``: ``params.edits`` edits drawn from ``params.operators`` (an edit that does not
    fit, e.g. a pocket with no room, is drawn again, at most 20 times per edit). Returns the maze (its outer walls
    unchanged and every wall inside its bounding box; walls as float64, rounded to 0.1, so that the file shows them
    as drawn) and the edits made, in order."""
    walls = maze.walls.astype(np.float64)
    interior = interior_walls(maze)
    box = maze.bounds()
    wanted = int(rng.integers(params.edits[0], params.edits[1] + 1))
    edits: list[dict] = []
    for _ in range(wanted):
        for _attempt in range(20):
            op = params.operators[int(rng.integers(len(params.operators)))]
            if op == "pocket":
                got = _pocket(walls, box, rng, params)
            elif op == "shift":
                got = _shift(walls, interior, box, rng, params)
            elif op == "stretch":
                got = _stretch(walls, interior, box, rng, params)
            else:
                got = _open(walls, interior, rng)
                if got is not None:  # the walls after the removed one move up a row
                    gone = got[1]["wall"]
                    interior = np.array([j - (j > gone) for j in interior.tolist() if j != gone], np.int64)
            if got is not None:
                walls, edit = got
                edits.append(edit)
                break
    return replace(maze, walls=walls, meta={}), edits


def make_variants(base: Maze, count: int, seed: int, band: Band,
                  params: VariantParams = VariantParams()) -> tuple[list[Variant], int]:
    """Up to ``count`` variants of ``base`` that pass ``band``'s geometry checks, named ``<base>_v001`` ... in the
    order found; drawn from ``numpy.random.default_rng(seed)``, at most ``count * params.tries_per_variant``
    candidates. Returns ``(variants, candidates drawn)``."""
    rng = np.random.default_rng(seed)
    kept: list[Variant] = []
    seen = {np.ascontiguousarray(base.walls, np.float32).tobytes()}
    drawn = 0
    while len(kept) < count and drawn < count * params.tries_per_variant:
        drawn += 1
        maze, edits = edit_maze(base, rng, params)
        key = np.ascontiguousarray(maze.walls, np.float32).tobytes()
        if not edits or key in seen:
            continue
        seen.add(key)
        geometry = check_geometry(maze, band)
        if geometry["ok"]:
            name = f"{base.name}_v{len(kept) + 1:03d}"
            kept.append(Variant(replace(maze, name=name, source="<variant>"), edits, geometry))
    return kept, drawn
