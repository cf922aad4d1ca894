"""Recursive-division generator: solvable, bounded, clear start/goal, seeded."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

from ss_taichi.maze.astar import shortest_path
from ss_taichi.maze.generator import GeneratorParams, generate_maze, generate_mazes
from ss_taichi.maze.instances import ROBOT_RADIUS, load_maze, parse_maze


@pytest.mark.parametrize("seed", range(6))
def test_generated_mazes_have_the_required_properties(seed):
    for maze in generate_mazes(10, (2, 12), seed):
        walls = maze.walls
        assert walls.min() >= 0 and walls.max() <= 200
        assert maze.start[0] < 50 and maze.start[1] > 150  # bottom-left (y grows downward)
        assert maze.goal[0] > 150 and maze.goal[1] < 50  # top-right
        assert maze.clearance(maze.start) >= ROBOT_RADIUS and maze.clearance(maze.goal) >= ROBOT_RADIUS
        assert shortest_path(maze, clearance=ROBOT_RADIUS + 0.5).solvable
        assert 2 <= maze.meta["subdivisions"] <= 12
        assert maze.meta["astar_length"] == shortest_path(maze).length
        parse_maze(maze.to_text(), source="roundtrip")  # passes file validation too


def test_subdivisions_are_capped_and_counted():
    rng = np.random.default_rng(0)
    assert generate_maze(0, rng).n_walls == 4
    maze = generate_maze(5, np.random.default_rng(1))
    assert maze.meta["subdivisions"] == 5
    # an 8 x 8 grid cannot take more than 63 walls; asking for more stops when nothing can be split
    many = generate_maze(500, np.random.default_rng(2))
    assert many.meta["subdivisions"] == 63


def test_more_subdivisions_make_longer_paths_on_average():
    few = np.mean([m.meta["astar_length"] for m in generate_mazes(20, (1, 1), 3)])
    many = np.mean([m.meta["astar_length"] for m in generate_mazes(20, (20, 20), 3)])
    assert many > few + 50


def test_same_seed_same_mazes_and_different_seeds_differ():
    a = generate_mazes(5, (2, 6), 7)
    b = generate_mazes(5, (2, 6), 7)
    c = generate_mazes(5, (2, 6), 8)
    assert all(np.array_equal(x.walls, y.walls) for x, y in zip(a, b))
    assert not all(np.array_equal(x.walls, y.walls) for x, y in zip(a, c))
    # maze i does not depend on how many are generated
    assert np.array_equal(generate_mazes(2, (2, 6), 7)[1].walls, a[1].walls)


def test_cell_must_fit_the_robot():
    with pytest.raises(ValueError, match="robot diameter"):
        GeneratorParams(cell=15)


def test_cli_generate_writes_mazes_and_index(tmp_path):
    out = tmp_path / "gen"
    cmd = [sys.executable, "-m", "ss_taichi.run", "mazes", "generate", "--count", "4", "--subdivisions", "2-6",
           "--seed", "11", "--out", str(out)]
    subprocess.run(cmd, check=True, cwd=REPO, capture_output=True)
    index = json.loads((out / "index.json").read_text())
    assert len(index["mazes"]) == 4 and (out / "index.csv").exists()
    for row in index["mazes"]:
        maze = load_maze(out / row["file"])
        assert 2 <= row["subdivisions"] <= 6
        assert shortest_path(maze).length == row["astar_length"]
    first = (out / "maze_000.txt").read_text()
    subprocess.run(cmd[:-1] + [str(tmp_path / "again")], check=True, cwd=REPO, capture_output=True)
    assert (tmp_path / "again" / "maze_000.txt").read_text() == first
