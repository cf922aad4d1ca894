"""Maze drawings with matplotlib (Agg backend: works without a display)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ss_taichi.maze.instances import ROBOT_RADIUS, Maze

__all__ = ["draw_maze", "save_maze_png"]


def draw_maze(ax, maze: Maze, *, path: np.ndarray | None = None, trajectories: Sequence[np.ndarray] = (),
              title: str | None = None) -> None:
    """Draw walls, start (filled circle), goal (empty circle) and optional path/trajectories on ``ax``.

    Screen convention as in the thesis' figures: y grows downward.
    """
    from matplotlib.patches import Circle  # noqa: PLC0415

    for ax_, ay, bx, by in maze.walls.tolist():
        ax.plot([ax_, bx], [ay, by], color="black", lw=2, solid_capstyle="round")
    for traj in trajectories:
        ax.plot(traj[:, 0], traj[:, 1], lw=0.8, alpha=0.7)
    if path is not None and len(path):
        ax.plot(path[:, 0], path[:, 1], color="tab:red", lw=1.2, ls="--", label="A* path")
    ax.add_patch(Circle(maze.start, ROBOT_RADIUS, color="tab:blue", zorder=3))
    ax.add_patch(Circle(maze.goal, 5.0, fill=False, color="black", lw=1.5, zorder=3))
    xmin, ymin, xmax, ymax = maze.bounds()
    ax.set_xlim(xmin - 5, xmax + 5)
    ax.set_ylim(ymax + 5, ymin - 5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (maze units)")
    ax.set_ylabel("y (maze units)")
    if title:
        ax.set_title(title)


def save_maze_png(maze: Maze, out: str | Path, *, path: np.ndarray | None = None,
                  trajectories: Sequence[np.ndarray] = (), title: str | None = None, dpi: int = 110) -> None:
    """Write a PNG of ``maze`` to ``out``."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    xmin, ymin, xmax, ymax = maze.bounds()
    aspect = (ymax - ymin + 10) / (xmax - xmin + 10)
    fig, ax = plt.subplots(figsize=(5.0, max(2.5, 5.0 * aspect)))
    draw_maze(ax, maze, path=path, trajectories=trajectories, title=title)
    fig.tight_layout()
    fig.savefig(out, dpi=dpi)
    plt.close(fig)


def save_positions_png(maze: Maze, positions: np.ndarray, out: str | Path, *, title: str | None = None,
                       cell: float = 4.0, dpi: int = 110) -> None:
    """Write a PNG of ``maze`` over a log-scaled 2-D histogram of final positions ``(n, 2)`` (``cell``-unit bins):
    where a search's evaluations ended, e.g. the pockets that held it (``mazes calibrate``)."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415
    from matplotlib.colors import LogNorm  # noqa: PLC0415

    xmin, ymin, xmax, ymax = maze.bounds()
    aspect = (ymax - ymin + 10) / (xmax - xmin + 10)
    fig, ax = plt.subplots(figsize=(5.6, max(2.5, 5.0 * aspect)))
    points = np.asarray(positions, np.float64).reshape(-1, 2)
    if len(points):
        xs = np.arange(xmin, xmax + cell, cell)
        ys = np.arange(ymin, ymax + cell, cell)
        counts, _, _ = np.histogram2d(points[:, 0], points[:, 1], bins=(xs, ys))
        if counts.max() > 0:
            mesh = ax.pcolormesh(xs, ys, np.ma.masked_equal(counts.T, 0), cmap="viridis",
                                 norm=LogNorm(vmin=1, vmax=counts.max()))
            fig.colorbar(mesh, ax=ax, label="evaluations ending here")
    draw_maze(ax, maze)
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
