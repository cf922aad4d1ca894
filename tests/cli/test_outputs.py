"""Every output the program writes has one error path: an ``--out`` of the wrong kind is one line before any work
(exit 2); a file that cannot be written mid-run is one line (exit 1) and the previous checkpoint stays intact."""

from __future__ import annotations

import pytest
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
    from conftest import REPO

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
