"""`mazes variants` (issue 20, item 2): which walls are outer, what each edit does to a wall, that variants keep
the outer walls and the box, pass the band's geometry checks and follow the seed, and the command's files and
errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import REPO

from ss_taichi.maze.calibration import BANDS, check_geometry
from ss_taichi.maze.instances import Maze, load_maze, point_segment_distance, resolve_maze
from ss_taichi.maze.variants import (
    MIN_WALL,
    PASSAGE,
    VariantParams,
    edit_maze,
    interior_walls,
    make_variants,
)
from ss_taichi.run import main


def _box_maze() -> Maze:
    """A 0..100 square with one interior wall from (50, 0) to (50, 60)."""
    walls = np.array([[0, 0, 100, 0], [100, 0, 100, 100], [100, 100, 0, 100], [0, 100, 0, 0], [50, 0, 50, 60]],
                     np.float32)
    return Maze(walls, (20.0, 20.0), 0.0, (80.0, 20.0), name="box")


def test_outer_walls_are_those_along_one_side_of_the_box():
    # hard: 41,5-3,8 / 3,8-4,49 / 4,49-7,202 / 7,202-195,198 / 195,198-186,8 / 186,8-39,5 are the outer ring
    assert interior_walls(resolve_maze("hard")).tolist() == [2, 7, 8, 9, 10, 11, 12]
    assert interior_walls(_box_maze()).tolist() == [4]


@pytest.mark.parametrize("op", ["shift", "stretch"])
def test_shift_and_stretch_move_one_interior_wall_as_recorded(op):
    base = _box_maze()
    for seed in range(20):
        maze, edits = edit_maze(base, np.random.default_rng(seed), VariantParams(edits=(1, 1), operators=(op,)))
        (edit,) = edits
        assert edit["edit"] == op and edit["wall"] == 4
        np.testing.assert_array_equal(maze.walls[:4], base.walls[:4])  # outer walls untouched
        (ax, ay, bx, by), old = maze.walls[4], base.walls[4]
        if op == "shift":  # moved sideways (along x, the vertical wall's normal), its length kept
            assert ax == bx and abs(ax - 50) == pytest.approx(abs(edit["by"]), abs=0.051) and (ay, by) == (0, 60)
        else:  # one end moved along the wall: the length changes by "by"
            assert ax == bx == 50
            assert abs(by - ay) == pytest.approx(60 + edit["by"], abs=0.051) and abs(by - ay) >= MIN_WALL
            assert (ay == old[1]) != (by == old[3]) or edit["by"] == 0
        assert 0 <= min(ay, by) and max(ay, by) <= 100  # inside the box


def test_a_pocket_is_a_perpendicular_spur_that_leaves_a_passage():
    base = _box_maze()
    for seed in range(30):
        maze, edits = edit_maze(base, np.random.default_rng(seed), VariantParams(edits=(1, 1), operators=("pocket",)))
        (edit,) = edits
        assert maze.n_walls == 6 and edit["edit"] == "pocket"
        (ax, ay, bx, by) = maze.walls[5]
        host = base.walls[edit["wall"]]
        along = (host[2:] - host[:2]) / np.linalg.norm(host[2:] - host[:2])
        spur = np.array([bx - ax, by - ay])
        assert abs(float(spur @ along)) < 0.2  # perpendicular (rounding to 0.1)
        assert 15.0 - 0.1 <= np.linalg.norm(spur) <= 45.0 + 0.1
        # inside the box, and at least PASSAGE free ahead of its tip up to the next wall of the base
        assert 0 <= min(ax, bx, ay, by) and max(ax, bx, ay, by) <= 100
        tip, ahead = np.array([bx, by], np.float64), spur / np.linalg.norm(spur)
        steps = tip + np.arange(0.1, 150.0, 0.05)[:, None] * ahead
        blocked = point_segment_distance(steps, base.walls).min(axis=1) < 0.05
        assert blocked.any() and np.arange(0.1, 150.0, 0.05)[blocked.argmax()] >= PASSAGE - 0.3


def test_open_removes_one_interior_wall_as_recorded_and_is_opt_in():
    assert VariantParams().operators == ("pocket", "shift", "stretch")  # the defaults draw what they drew before
    base = load_maze(REPO / "docs" / "maze_candidates" / "extremely_hard_perfect7_seed34.txt")
    interior = set(interior_walls(base).tolist())
    for seed in range(10):
        maze, edits = edit_maze(base, np.random.default_rng(seed), VariantParams(edits=(1, 1), operators=("open",)))
        (edit,) = edits
        assert edit["edit"] == "open" and edit["wall"] in interior and maze.n_walls == base.n_walls - 1
        assert np.delete(base.walls, edit["wall"], axis=0).tolist() == maze.walls.astype(np.float32).tolist()
        assert edit["removed"] == [round(float(v), 1) for v in base.walls[edit["wall"]]]
    # several edits: each removal names a wall of the maze as it was then, never an outer one
    for seed in range(10):
        maze, edits = edit_maze(base, np.random.default_rng(seed), VariantParams(edits=(3, 3), operators=("open",
                                                                                                          "pocket")))
        walls = base.walls.astype(np.float64)
        for edit in edits:
            if edit["edit"] == "open":
                assert edit["wall"] >= 4 and _rounded(walls[edit["wall"]]) == edit["removed"]  # 0-3: the outer ring
                walls = np.delete(walls, edit["wall"], axis=0)
            else:
                walls = np.concatenate([walls, [edit["from"] + edit["to"]]])
        assert _rounded(walls.ravel()) == _rounded(maze.walls.ravel())


def _rounded(values) -> list[float]:
    return [round(float(v), 1) for v in values]


def test_variants_keep_the_box_pass_the_band_and_follow_the_seed():
    base, band = resolve_maze("very_hard"), BANDS["very_hard"]
    variants, drawn = make_variants(base, 3, seed=5, band=band)
    assert len(variants) == 3 and drawn >= 3
    assert [v.maze.name for v in variants] == ["very_hard_v001", "very_hard_v002", "very_hard_v003"]
    keys = {v.maze.walls.astype(np.float32).tobytes() for v in variants}
    assert len(keys) == 3 and base.walls.tobytes() not in keys
    outer = np.setdiff1d(np.arange(base.n_walls), interior_walls(base))
    for v in variants:
        assert v.geometry["ok"] and check_geometry(v.maze, band)["ok"]
        np.testing.assert_array_equal(v.maze.walls[outer].astype(np.float32), base.walls[outer])
        assert v.maze.bounds() == base.bounds()
        assert v.edits and all(e["edit"] in ("pocket", "shift", "stretch") for e in v.edits)
    again, _ = make_variants(base, 3, seed=5, band=band)
    assert [a.maze.walls.tolist() for a in again] == [v.maze.walls.tolist() for v in variants]
    other, _ = make_variants(base, 3, seed=6, band=band)
    assert [a.maze.walls.tolist() for a in other] != [v.maze.walls.tolist() for v in variants]


def test_the_command_writes_loadable_variants_and_an_index(tmp_path, capsys):
    out = tmp_path / "var"
    assert main(["mazes", "variants", "very_hard", "--as", "very_hard", "--count", "2", "--seed", "5",
                 "--out", str(out)]) == 0
    assert "wrote 2 variants of very_hard" in capsys.readouterr().out
    index = json.loads((out / "variants.json").read_text())
    assert index["target"] == "very_hard" and index["seed"] == 5 and len(index["variants"]) == 2
    expected, _ = make_variants(resolve_maze("very_hard"), 2, seed=5, band=BANDS["very_hard"])
    for row, v in zip(index["variants"], expected):
        loaded = load_maze(out / row["file"])
        np.testing.assert_array_equal(loaded.walls, v.maze.walls.astype(np.float32))
        assert row["astar"] == v.geometry["astar"] and row["edits"] == v.edits
        assert check_geometry(loaded, BANDS["very_hard"])["ok"]
    assert (out / "variants.csv").read_text().startswith("name,file,walls,astar,travel_length,edits")


@pytest.mark.parametrize("argv,flag", [
    (["nosuch", "--as", "very_hard"], "BASE"),
    (["hard", "--as", "medium"], "--as"),
    (["hard", "--as", "very_hard", "--operators", "pocket,zap"], "--operators"),
    (["hard", "--as", "very_hard", "--count", "0"], "--count"),
])
def test_bad_input_is_one_line_and_exit_code_2(tmp_path, capsys, argv, flag):
    assert main(["mazes", "variants", *argv, "--out", str(tmp_path / "v")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {flag}")
    assert not (tmp_path / "v").exists()
