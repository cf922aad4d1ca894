"""Maze files: the original Lehman & Stanley token format, validation, and the authored-maze registry.

Token format (whitespace separated; line breaks carry no meaning; ``#`` starts a comment in our
own files -- the original files have none)::

    N            number of wall segments (integer)
    sx sy        robot start position
    h            initial heading in degrees (0 = +x; y grows downward in drawings)
    gx gy        goal position
    ax ay bx by  N times: one wall segment

Coordinates are maze units. See ``docs/maze.md`` and ``shared/reference/maze-domain.md`` §1.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ss_taichi.errors import InputError

__all__ = [
    "ROBOT_RADIUS",
    "AUTHORED_MAZES",
    "EPISODE_STEPS",
    "GENERATED_EPISODE_STEPS",
    "MAZE_DIR",
    "MAX_COORDINATE",
    "MAX_EPISODE_STEPS",
    "Maze",
    "parse_maze",
    "load_maze",
    "resolve_maze",
    "episode_steps_for",
    "point_segment_distance",
]

#: Robot body radius (maze-domain.md §2.1); also the clearance a start/goal needs from every wall.
ROBOT_RADIUS = 8.0
#: The authored mazes shipped in ``mazes/`` (thesis Fig. 4.1).
AUTHORED_MAZES = ("medium", "hard", "very_hard", "extremely_hard")
#: Episode length per authored maze (thesis §4.1.1 and §5.1: 400 for medium and hard as in Lehman &
#: Stanley, 500 very hard, 1000 extremely hard). Table A.2 prints 300 for medium/hard; the text, the
#: original code and the issue say 400 -- see docs/maze.md.
EPISODE_STEPS = {"medium": 400, "hard": 400, "very_hard": 500, "extremely_hard": 1000}
#: Episode length for generated mazes (Table A.2, "Generated Mazes").
GENERATED_EPISODE_STEPS = 300
#: Folder holding the authored maze files (the repository's ``mazes/``).
MAZE_DIR = Path(__file__).resolve().parents[2] / "mazes"

#: Largest coordinate or heading magnitude a maze file may hold: the kernel computes in float32, where squared
#: distances of larger values lose all precision (the authored mazes span about 300 units).
MAX_COORDINATE = 1e6
#: Longest episode: the raycaster kernel counts steps in int32 (``physics.maze_raycaster.pack_mazes``).
MAX_EPISODE_STEPS = 2**31 - 1

_NUMBER = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")


@dataclass(frozen=True)
class Maze:
    """A maze: wall segments, robot start pose and goal.

    Attributes:
        walls: ``(n_walls, 4)`` float32 array of segments ``(ax, ay, bx, by)``.
        start: robot start position ``(x, y)``.
        heading: initial heading in degrees.
        goal: goal position ``(x, y)``.
        name: a label (file stem for files, registry name for authored mazes).
        source: where the maze came from (a path or ``"<generated>"``).
    """

    walls: np.ndarray
    start: tuple[float, float]
    heading: float
    goal: tuple[float, float]
    name: str = "maze"
    source: str = "<memory>"
    meta: dict = field(default_factory=dict, compare=False)

    @property
    def n_walls(self) -> int:
        return int(self.walls.shape[0])

    def bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of all wall endpoints (the maze boundary box)."""
        xs = np.concatenate([self.walls[:, 0], self.walls[:, 2]])
        ys = np.concatenate([self.walls[:, 1], self.walls[:, 3]])
        return float(xs.min()), float(ys.min()), float(xs.max()), float(ys.max())

    def clearance(self, point: tuple[float, float]) -> float:
        """Smallest distance from ``point`` to any wall."""
        return float(point_segment_distance(np.asarray(point, np.float64)[None, :], self.walls).min())

    def to_text(self, comment: str | None = None) -> str:
        """Serialise in the token format (with an optional leading ``#`` comment block)."""
        lines = []
        if comment:
            lines += [f"# {line}" if line else "#" for line in comment.splitlines()]
        lines.append(str(self.n_walls))
        lines.append(f"{_fmt(self.start[0])} {_fmt(self.start[1])}")
        lines.append(_fmt(self.heading))
        lines.append(f"{_fmt(self.goal[0])} {_fmt(self.goal[1])}")
        for ax, ay, bx, by in self.walls.tolist():
            lines.append(" ".join(_fmt(v) for v in (ax, ay, bx, by)))
        return "\n".join(lines) + "\n"

    def save(self, path: str | Path, comment: str | None = None) -> None:
        Path(path).write_text(self.to_text(comment))


def _fmt(value: float) -> str:
    return f"{value:g}" if float(value) == round(float(value), 4) else repr(float(value))


def point_segment_distance(points: np.ndarray, walls: np.ndarray) -> np.ndarray:
    """Distances ``(n_points, n_walls)`` from ``points`` ``(n, 2)`` to segments ``walls`` ``(m, 4)``.

    Float64 geometry for validation and path planning (the kernel has its own float32 version that
    follows the original code's arithmetic). Zero-length walls report distance to their point.
    """
    p = np.asarray(points, np.float64)[:, None, :]
    w = np.asarray(walls, np.float64)[None, :, :]
    a, b = w[..., 0:2], w[..., 2:4]
    ab = b - a
    denom = (ab * ab).sum(-1)
    t = np.where(denom > 0, ((p - a) * ab).sum(-1) / np.where(denom > 0, denom, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.sqrt(((p - closest) ** 2).sum(-1))


def _tokenize(text: str) -> list[tuple[str, int]]:
    tokens = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        line = line.split("#", 1)[0]
        tokens.extend((tok, lineno) for tok in line.split())
    return tokens


def parse_maze(text: str, *, source: str = "<string>", name: str = "maze") -> Maze:
    """Parse and validate maze text; raises :class:`InputError` naming ``source`` and the line.

    Checks, before anything is allocated: the wall count is a non-negative integer and matches the number of
    wall lines; every token is a number within :data:`MAX_COORDINATE` (no NaN, infinity or 1e308); start and
    goal lie inside the walls' bounding box and at least :data:`ROBOT_RADIUS` from every wall (the collision rule
    is strict ``< radius``).
    """
    tokens = _tokenize(text)
    if not tokens:
        raise InputError(source, "line 1", "empty maze file: expected the wall count N")
    last_line = tokens[-1][1]

    def number(index: int, what: str) -> float:
        if index >= len(tokens):
            raise InputError(source, f"line {last_line}", f"file ends early: expected {what}")
        tok, lineno = tokens[index]
        if not _NUMBER.match(tok):
            raise InputError(source, f"line {lineno}", f"expected a number for {what}, got {tok!r}")
        value = float(tok)
        if not abs(value) <= MAX_COORDINATE:
            raise InputError(source, f"line {lineno}", f"{what} is {tok}: expected a finite number within "
                             f"±{MAX_COORDINATE:g}")
        return value

    count_tok, count_line = tokens[0]
    if not re.fullmatch(r"\+?\d+", count_tok):
        raise InputError(source, f"line {count_line}", f"expected the wall count N (a non-negative integer), got {count_tok!r}")
    n_walls = int(count_tok)
    held = max(len(tokens) - 6, 0) // 4
    if n_walls > held:  # before the walls are allocated: a count of 10^12 is refused, not attempted
        raise InputError(source, f"line {last_line}", f"file ends early: the wall count N (line {count_line}) says "
                         f"{n_walls} walls but the file holds {held} lines of 'ax ay bx by'")
    sx, sy = number(1, "start x"), number(2, "start y")
    heading = number(3, "initial heading")
    gx, gy = number(4, "goal x"), number(5, "goal y")
    walls = np.zeros((n_walls, 4), np.float32)
    for w in range(n_walls):
        for c, label in enumerate(("ax", "ay", "bx", "by")):
            walls[w, c] = number(6 + 4 * w + c, f"wall {w + 1} of {n_walls} ({label})")
    expected = 6 + 4 * n_walls
    if len(tokens) > expected:
        tok, lineno = tokens[expected]
        extra = len(tokens) - expected
        raise InputError(source, f"line {lineno}",
                         f"wall count says {n_walls} walls but {extra} more number(s) follow "
                         f"(expected {n_walls} lines of 'ax ay bx by')")
    if n_walls == 0:
        raise InputError(source, f"line {count_line}", "a maze needs at least one wall")
    maze = Maze(walls, (sx, sy), heading, (gx, gy), name=name, source=source)
    line_of = {"start": tokens[1][1], "goal": tokens[4][1]}
    xmin, ymin, xmax, ymax = maze.bounds()
    for label, point in (("start", maze.start), ("goal", maze.goal)):
        if not all(math.isfinite(v) for v in point):
            raise InputError(source, f"line {line_of[label]}", f"{label} position must be finite")
        if not (xmin < point[0] < xmax and ymin < point[1] < ymax):
            raise InputError(source, f"line {line_of[label]}",
                             f"{label} ({point[0]:g}, {point[1]:g}) lies outside the maze boundary "
                             f"x {xmin:g}..{xmax:g}, y {ymin:g}..{ymax:g}")
        clearance = maze.clearance(point)
        if clearance < ROBOT_RADIUS:
            raise InputError(source, f"line {line_of[label]}",
                             f"{label} ({point[0]:g}, {point[1]:g}) is {clearance:.2f} units from a wall; "
                             f"expected at least the robot radius {ROBOT_RADIUS:g}")
    if not math.isfinite(heading):
        raise InputError(source, f"line {tokens[3][1]}", "initial heading must be finite")
    return maze


def load_maze(path: str | Path, *, name: str | None = None) -> Maze:
    """Read and validate a maze file."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise InputError(path, "", "no such maze file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(path, "", f"cannot read maze file ({error})") from None
    return parse_maze(text, source=str(path), name=name or path.stem)


def resolve_maze(name_or_file: str | Path, flag: str = "--maze") -> Maze:
    """Load an authored maze by name (``medium``, ``hard``, ``very_hard``, ``extremely_hard``;
    dashes accepted) or a maze file by path (an unknown name is an :class:`InputError` naming ``flag``, the
    command-line flag or argument it came from; a bad file names the file)."""
    text = str(name_or_file)
    key = text.replace("-", "_")
    if key in AUTHORED_MAZES and not Path(text).is_file():
        return load_maze(MAZE_DIR / f"{key}.txt", name=key)
    path = Path(text)
    if path.is_file() or path.suffix or "/" in text:
        return load_maze(path)
    raise InputError(flag, "", f"unknown maze {text!r}: expected one of {', '.join(AUTHORED_MAZES)} or a maze "
                     "file path")


def episode_steps_for(maze: Maze) -> int:
    """Episode length for ``maze``: :data:`EPISODE_STEPS` for authored mazes, else 300 (generated)."""
    return EPISODE_STEPS.get(maze.name, GENERATED_EPISODE_STEPS)
