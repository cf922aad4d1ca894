"""Maze files: the originals, the designed mazes, and one-line errors for malformed input."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO, SHARED

from ss_taichi.errors import InputError
from ss_taichi.maze.instances import (
    AUTHORED_MAZES,
    EPISODE_STEPS,
    episode_steps_for,
    load_maze,
    parse_maze,
    resolve_maze,
)

GOOD = """2
10 10
0
40 10
0 0 50 0
0 20 50 20
"""


@pytest.mark.parametrize("name", ["medium", "hard"])
def test_originals_are_byte_identical_to_the_shared_data(name):
    original = SHARED / "data" / "mazes" / f"{name}.txt"
    if not original.exists():
        pytest.skip("shared/ data not present beside the checkout")
    assert (REPO / "mazes" / f"{name}.txt").read_bytes() == original.read_bytes()


def test_original_mazes_parse_with_the_documented_geometry():
    medium, hard = resolve_maze("medium"), resolve_maze("hard")
    assert medium.n_walls == 11 and hard.n_walls == 13
    assert medium.start == (30.0, 22.0) and medium.goal == (270.0, 100.0)
    assert hard.start == (36.0, 184.0) and hard.goal == (31.0, 20.0)
    assert hard.walls[2].tolist() == [4.0, 49.0, 57.0, 53.0]  # starts on the left boundary vertex


def test_every_authored_maze_loads_and_has_its_episode_length():
    for name in AUTHORED_MAZES:
        maze = resolve_maze(name)
        assert maze.name == name
        assert episode_steps_for(maze) == EPISODE_STEPS[name]
    assert resolve_maze("very-hard").name == "very_hard"
    assert [EPISODE_STEPS[n] for n in AUTHORED_MAZES] == [400, 400, 500, 1000]


def test_designed_mazes_are_200_by_200():
    for name in ("very_hard", "extremely_hard"):
        xmin, ymin, xmax, ymax = resolve_maze(name).bounds()
        assert xmax - xmin == pytest.approx(190, abs=10) and ymax - ymin == pytest.approx(190, abs=10)


def test_retired_very_hard_design_is_kept_beside_the_calibrated_one():
    """Issue 20: the shipped very_hard is the calibrated vh_trapA; the design before it stays as very_hard_v1."""
    shipped, retired = resolve_maze("very_hard"), load_maze(REPO / "mazes" / "very_hard_v1.txt")
    candidate = load_maze(REPO / "docs" / "maze_candidates" / "vh_trapA.txt")
    np.testing.assert_array_equal(shipped.walls, candidate.walls)
    assert (shipped.start, shipped.goal) == (retired.start, retired.goal) == ((36.0, 184.0), (31.0, 20.0))
    assert retired.n_walls == 15 and shipped.n_walls == 18
    assert shipped.bounds() == retired.bounds()


def test_retired_extremely_hard_design_is_kept_beside_the_calibrated_one():
    """Issue 20: the shipped extremely_hard is the calibrated eh_gap7_left; the first design stays as
    extremely_hard_v1."""
    shipped, retired = resolve_maze("extremely_hard"), load_maze(REPO / "mazes" / "extremely_hard_v1.txt")
    candidate = load_maze(REPO / "docs" / "maze_candidates" / "eh_gap7_left.txt")
    np.testing.assert_array_equal(shipped.walls, candidate.walls)
    assert (shipped.start, shipped.goal) == (candidate.start, candidate.goal) == ((18.6, 181.4), (18.6, 18.6))
    assert (retired.start, retired.goal) == ((25.0, 175.0), (25.0, 28.0))
    assert retired.n_walls == 11 and shipped.n_walls == 27
    assert shipped.bounds() == retired.bounds() == (5.0, 5.0, 195.0, 195.0)


def test_comments_and_round_trip():
    maze = parse_maze("# a comment\n" + GOOD.replace("40 10", "40 10  # goal"), source="x.txt")
    assert maze.n_walls == 2 and maze.goal == (40.0, 10.0)
    again = parse_maze(maze.to_text(comment="hello"), source="y.txt")
    np.testing.assert_array_equal(again.walls, maze.walls)
    assert (again.start, again.heading, again.goal) == (maze.start, maze.heading, maze.goal)


@pytest.mark.parametrize(
    "text, line, fragment",
    [
        (GOOD.replace("2\n", "3\n", 1), 6, "file ends early"),
        (GOOD.replace("2\n", "1\n", 1), 6, "wall count says 1 walls but 4 more"),
        (GOOD.replace("2\n", "two\n", 1), 1, "wall count"),
        (GOOD.replace("0 20 50 20", "0 20 fifty 20"), 6, "expected a number"),
        (GOOD.replace("40 10\n", "80 10\n"), 4, "outside the maze boundary"),
        (GOOD.replace("10 10\n", "10 14\n"), 2, "from a wall"),
        ("", 1, "empty maze file"),
    ],
)
def test_malformed_files_name_the_file_and_line(text, line, fragment):
    with pytest.raises(InputError) as info:
        parse_maze(text, source="bad.txt")
    message = str(info.value)
    assert message.startswith(f"bad.txt: line {line}: "), message
    assert fragment in message


def test_missing_file_and_unknown_name():
    with pytest.raises(InputError, match="no such maze file"):
        load_maze("/nonexistent/maze.txt")
    with pytest.raises(InputError, match="unknown maze"):
        resolve_maze("labyrinth")


def test_cli_reports_a_bad_maze_file_in_one_line_with_exit_code_2(tmp_path):
    bad = tmp_path / "bad.txt"
    bad.write_text(GOOD.replace("0 20 50 20", "0 20 x 20"))
    proc = subprocess.run([sys.executable, "-m", "ss_taichi.run", "mazes", "path", str(bad)],
                          capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(bad) in lines[0] and "line 6" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


HUGE = {  # a maze file that would allocate terabytes or poison the float32 geometry
    "count": (GOOD.replace("2\n", "999999999999\n", 1), "wall count N (line 1) says 999999999999 walls"),
    "1e308": (GOOD.replace("0 20 50 20", "0 20 1e308 20"), "wall 2 of 2 (bx) is 1e308"),
    "nan": (GOOD.replace("10 10\n", "nan 10\n", 1), "expected a number for start x, got 'nan'"),
    "inf": (GOOD.replace("40 10\n", "40 -inf\n"), "expected a number for goal y, got '-inf'"),
    "heading": (GOOD.replace("\n0\n", "\n1e30\n", 1), "initial heading is 1e30"),
}


@pytest.mark.parametrize("name", HUGE)
def test_counts_and_coordinates_are_checked_before_any_allocation(name):
    text, fragment = HUGE[name]
    with pytest.raises(InputError) as info:
        parse_maze(text, source="bad.txt")
    assert str(info.value).startswith("bad.txt: line ") and fragment in str(info.value), str(info.value)


@pytest.mark.parametrize("name", ["count", "1e308"])
@pytest.mark.parametrize("command", ["mazes path", "replay", "run maze"])
def test_every_command_reading_a_maze_file_refuses_it_in_one_line(tmp_path, capsys, name, command):
    """mazes path, replay and run maze share the one check: one line naming the file and the field, exit 2, and
    no parameter flag (``--behaviour-bounds``) the user never passed."""
    from ss_taichi.networks import random_network
    from ss_taichi.run import main

    bad = tmp_path / "bad.txt"
    bad.write_text(HUGE[name][0])
    net = tmp_path / "net.json"
    random_network(np.random.default_rng(1)).save(net)
    argv = {"mazes path": ["mazes", "path", str(bad)],
            "replay": ["replay", "--maze", str(bad), "--network", str(net)],
            "run maze": ["maze", "--maze", str(bad), "--runs", "1", "--out", str(tmp_path / "run")]}[command]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"error: {bad}: line ") and HUGE[name][1] in err, err
    assert "Traceback" not in err and "--behaviour-bounds" not in err
    assert not (tmp_path / "run").exists()
