"""Every output the program writes has one error path: an ``--out`` of the wrong kind is one line before any work
(exit 2); a file that cannot be written mid-run is one line (exit 1) and the previous checkpoint stays intact;
``--json`` keeps stdout to one JSON summary."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import REPO
from test_resume import MAZE, SOFT, one_error_line

from ss_taichi import export
from ss_taichi.run import main

WALKER = "examples/robots/walker.json"


@pytest.mark.parametrize("argv", [MAZE, SOFT, ["experiment", "experiments/ch4_authored.toml"]],
                         ids=["maze", "soft", "experiment"])
def test_an_out_that_is_a_file_is_one_line(taichi_cpu, tmp_path, capsys, argv):
    target = tmp_path / "taken"
    target.write_text("keep me")
    assert main([*argv, "--out", str(target)]) == 2
    err = one_error_line(capsys)
    assert err.startswith("error: --out:") and str(target) in err
    assert target.read_text() == "keep me"


@pytest.mark.parametrize("flag", ["--out", "--gif"])
def test_an_export_target_that_is_a_folder_or_in_a_missing_folder_is_one_line(tmp_path, capsys, flag):
    robot = str(REPO / WALKER)
    name = "robot.glb" if flag == "--out" else "walk.gif"
    assert export.main([robot, flag, str(tmp_path)]) == 2
    assert f"{tmp_path} is a directory" in one_error_line(capsys)
    assert export.main([robot, flag, str(tmp_path / "missing" / name)]) == 2
    assert f"the folder {tmp_path / 'missing'} does not exist" in one_error_line(capsys)


@pytest.mark.parametrize("argv, stop", [(MAZE, "--max-rounds"), (SOFT, "--max-generations")], ids=["maze", "soft"])
def test_a_checkpoint_that_cannot_be_written_mid_run_keeps_the_previous_one(taichi_cpu, tmp_path, capsys, argv,
                                                                              stop):
    """The run directory stops accepting the checkpoint (simulated: its ``.tmp`` sibling is a folder, as root
    ignores permissions): one line naming the checkpoint, exit 1, the last checkpoint as it was."""
    out = tmp_path / "run"
    assert main([*argv, "--out", str(out), stop, "1"]) == 0
    checkpoint = out / "checkpoint.pkl"
    before = checkpoint.read_bytes()
    (out / "checkpoint.pkl.tmp").mkdir()
    capsys.readouterr()
    assert main([argv[0], "--resume", "--out", str(out), "--no-progress"]) == 1
    err = one_error_line(capsys)
    assert err.startswith(f"error: {checkpoint}: cannot be written") and "previous version was kept" in err
    assert checkpoint.read_bytes() == before


@pytest.mark.parametrize("argv", [MAZE, SOFT], ids=["maze", "soft"])
def test_json_prints_only_a_summary_on_stdout(tmp_path, argv):
    """A fresh process (Taichi's banner and the progress bar included): stdout is one JSON object."""
    argv = [a for a in argv if a != "--no-progress"]
    proc = subprocess.run([sys.executable, "-m", "ss_taichi.run", *argv, "--out", str(tmp_path / "run"), "--json"],
                          capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["command"] == argv[0] and summary["complete"] and summary["out"] == str(tmp_path / "run")
    if argv[0] == "maze":
        row = summary["algorithms"]["ss"]
        assert row["runs"] == 2 and 0 <= row["solved"] <= 2 and row["max_evaluations"] == 160
        assert row["mean_evaluations_unsolved_at_budget"] <= 160 and "ci95_evaluations_to_solve" in row
    else:
        row = summary["algorithms"]["ns-ss"]
        assert row["runs"] == 1 and row["generations"] == 3 and row["ci95_best_fitness"] is None
        assert row["mean_best_fitness"] > 0
    assert "Traceback" not in proc.stderr
