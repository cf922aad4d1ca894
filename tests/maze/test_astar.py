"""A* shortest paths: hand-made mazes and the thesis' figures for the authored mazes."""

from __future__ import annotations

import numpy as np
import pytest

from ss_taichi.maze.astar import shortest_path
from ss_taichi.maze.instances import Maze, resolve_maze

BOX = [(0, 0, 100, 0), (100, 0, 100, 100), (100, 100, 0, 100), (0, 100, 0, 0)]


def box_maze(extra=(), start=(10, 10), goal=(90, 90)):
    return Maze(np.array(BOX + list(extra), np.float32), start, 0.0, goal)


def test_open_box_is_the_chebyshev_distance():
    assert shortest_path(box_maze()).length == 80
    assert shortest_path(box_maze(goal=(90, 30))).length == 80
    assert shortest_path(box_maze(goal=(40, 90))).length == 80


def test_wall_with_a_gap_forces_a_detour():
    # Wall x = 50 from y = 0 to 80 leaves a gap at the bottom; start top-left, goal top-right.
    maze = box_maze(extra=[(50, 0, 50, 80)], start=(10, 10), goal=(90, 10))
    result = shortest_path(maze)
    # The path must pass below the wall's end (grid points >= 0.75 from it: y >= 81 at x = 50):
    # Chebyshev (10,10) -> (50,81) is 71 moves and (50,81) -> (90,10) another 71.
    assert result.length == 142
    assert result.path[0].tolist() == [10, 10] and result.path[-1].tolist() == [90, 10]
    steps = np.abs(np.diff(result.path, axis=0)).max(axis=1)
    assert (steps == 1).all()


def test_path_never_passes_closer_than_the_clearance():
    maze = box_maze(extra=[(50, 0, 50, 80)], goal=(90, 10))
    from ss_taichi.maze.instances import point_segment_distance

    result = shortest_path(maze)
    assert point_segment_distance(result.path, maze.walls).min() >= 0.75


def test_octile_metric_prices_diagonals_at_sqrt2():
    # open box: max + (sqrt 2 - 1) * min of the coordinate differences
    assert shortest_path(box_maze(), metric="octile").length == pytest.approx(80 * np.sqrt(2))
    assert shortest_path(box_maze(goal=(90, 30)), metric="octile").length == pytest.approx(60 + 20 * np.sqrt(2))
    # the detour below the wall: (10,10) -> (50,81) is 40 diagonal + 31 straight moves, and back the same
    maze = box_maze(extra=[(50, 0, 50, 80)], start=(10, 10), goal=(90, 10))
    result = shortest_path(maze, metric="octile")
    assert result.length == pytest.approx(2 * (40 * np.sqrt(2) + 31))
    moves = np.abs(np.diff(result.path, axis=0))
    # the reported length is the cost of the returned moves: sqrt(2) per diagonal, 1 per straight move
    assert moves.max() == 1
    assert result.length == pytest.approx(np.where(moves.min(axis=1) == 1, np.sqrt(2), 1.0).sum())


@pytest.mark.parametrize("name", ["medium", "hard"])
def test_octile_length_lies_between_chebyshev_and_sqrt2_times_it(name):
    maze = resolve_maze(name)
    chebyshev = shortest_path(maze).length
    octile = shortest_path(maze, metric="octile").length
    assert chebyshev < octile < np.sqrt(2) * chebyshev


def test_unknown_metric_is_rejected():
    with pytest.raises(ValueError, match="metric"):
        shortest_path(box_maze(), metric="manhattan")


def test_closed_wall_is_unreachable():
    result = shortest_path(box_maze(extra=[(50, 0, 50, 100)]))
    assert not result.solvable and result.length == float("inf")


@pytest.mark.parametrize("name, thesis, tolerance", [
    ("medium", 240, 0.05), ("hard", 360, 0.05), ("very_hard", 442, 0.03), ("extremely_hard", 552, 0.03)])
def test_authored_maze_lengths_match_the_thesis(name, thesis, tolerance):
    result = shortest_path(resolve_maze(name))
    assert abs(result.length - thesis) <= tolerance * thesis, result.length


@pytest.mark.parametrize("name", ["medium", "hard", "very_hard", "extremely_hard"])
def test_authored_mazes_are_traversable_by_the_robot(name):
    # with the robot's radius as clearance a path still exists (every corridor and gap fits the body)
    assert shortest_path(resolve_maze(name), clearance=8.5).solvable
