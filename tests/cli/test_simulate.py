"""Robot files, their validation, the ``simulate`` command and the ``physics`` benchmark."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO

from ss_taichi.errors import InputError
from ss_taichi.physics.softbody_params import SoftBodyParams
from ss_taichi.softbody import analysis
from ss_taichi.softbody.robot import (
    FORMAT,
    body_length,
    check_robot,
    is_connected,
    largest_component,
    load_robot,
    random_robot,
    robot_from_dict,
    robot_to_dict,
    save_robot,
)

WALKER = REPO / "examples" / "robots" / "walker.json"


def _write(tmp_path: Path, doc, name="robot.json") -> Path:
    path = tmp_path / name
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc), encoding="utf-8")
    return path


def test_file_layout_is_x_fastest_then_y_then_z(tmp_path):
    doc = {"format": FORMAT, "shape": [3, 2, 2], "materials": [1, 2, 3, 4, 1, 2, 0, 0, 0, 0, 0, 1]}
    arr = robot_from_dict(doc)
    assert arr.shape == (3, 2, 2)
    assert arr[0, 0, 0] == 1 and arr[1, 0, 0] == 2 and arr[2, 0, 0] == 3   # x fastest
    assert arr[0, 1, 0] == 4                                                # then y
    assert arr[2, 1, 1] == 1 and arr[0, 0, 1] == 0                           # then z
    assert robot_to_dict(arr) == doc
    path = tmp_path / "r.json"
    save_robot(path, arr)
    np.testing.assert_array_equal(load_robot(path), arr)


def test_walker_example_uses_all_four_materials():
    arr = load_robot(WALKER)
    assert set(np.unique(arr)) == {0, 1, 2, 3, 4}


@pytest.mark.parametrize(
    ("doc", "field", "words"),
    [
        ({"format": "other/1", "shape": [1, 1, 1], "materials": [1]}, "format", "ss_taichi.robot/1"),
        ({"format": FORMAT, "shape": [2, 2], "materials": [1, 1, 1, 1]}, "shape", "three integers"),
        ({"format": FORMAT, "shape": [2, 1, 1], "materials": [1, 1, 1]}, "materials", "expected 2 values"),
        ({"format": FORMAT, "shape": [2, 1, 1], "materials": [1, 5]}, "materials", "unknown material 5"),
        ({"format": FORMAT, "shape": [2, 1, 1], "materials": [1, 1.5]}, "materials", "unknown material 1.5"),
        ({"format": FORMAT, "shape": [2, 1, 1], "materials": [0, 0]}, "materials", "empty robot"),
        ({"format": FORMAT, "shape": [3, 1, 1], "materials": [1, 0, 1]}, "materials", "not 6-connected"),
        ({"format": FORMAT, "shape": [2, 2, 1], "materials": [1, 0, 0, 1]}, "materials", "not 6-connected"),
    ],
)
def test_bad_robot_files_name_file_and_field(tmp_path, doc, field, words):
    path = _write(tmp_path, doc)
    with pytest.raises(InputError) as info:
        load_robot(path)
    assert info.value.where == field
    assert str(path) in str(info.value) and words in str(info.value)
    assert "\n" not in str(info.value)


def test_invalid_json_and_missing_file(tmp_path):
    with pytest.raises(InputError, match="invalid JSON"):
        load_robot(_write(tmp_path, "{\"format\": "))
    with pytest.raises(InputError, match="cannot read"):
        load_robot(tmp_path / "missing.json")


def test_connectivity_helpers(rng):
    diag = np.zeros((2, 2, 2), dtype=np.int8)
    diag[0, 0, 0] = diag[1, 1, 1] = 1             # corner-touching only: not 6-connected
    assert not is_connected(diag)
    kept = largest_component(np.array([[[1]], [[0]], [[2]], [[2]]], dtype=np.int8))
    assert kept.ravel().tolist() == [0, 0, 2, 2]
    for _ in range(20):
        r = random_robot(rng, (5, 5, 5), fill=0.3)
        assert is_connected(r) and check_robot(r).dtype == np.int8


def test_body_length_and_displacement():
    robot = np.zeros((5, 3, 2), dtype=np.int8)
    robot[1:4, 0, 0] = 1                           # 3 voxels long in x
    assert body_length(robot, 1e-3) == pytest.approx(3e-3)
    traj = np.array([[0.0, 0.0, 1.0], [1e-3, 0.0, 5.0], [3e-3, 4e-3, 2.0]])
    assert analysis.ground_displacement(traj) == pytest.approx(5e-3)   # z ignored
    assert analysis.displacement_body_lengths(traj, robot, 1e-3) == pytest.approx(5.0 / 3.0)


def test_params_validation():
    with pytest.raises(ValueError, match="dt_safety"):
        SoftBodyParams(dt_safety=1.5)
    with pytest.raises(ValueError, match="mu_dynamic"):
        SoftBodyParams(mu_static=0.4, mu_dynamic=0.5)
    with pytest.raises(ValueError, match="poisson_ratio"):
        SoftBodyParams().with_material(1, poisson_ratio=0.5)
    p = SoftBodyParams()
    assert p.n_samples == 41 and p.gravity == -27.6 and p.materials[1].youngs_modulus == 5e7
    assert p.materials[3].phase - p.materials[2].phase == pytest.approx(np.pi)
    assert json.dumps(p.to_dict())


# ------------------------------------------------------------------------------------------------
# command line
def _main(monkeypatch, argv):
    from ss_taichi import run

    monkeypatch.setattr(run, "COMMANDS", {"simulate": "ss_taichi.cli.simulate"})
    return run.main(argv)


@pytest.mark.parametrize("model", ["mass-spring", "fem"])
def test_simulate_json(taichi_cpu, monkeypatch, capsys, model):
    rc = _main(monkeypatch, ["simulate", "--robot", str(WALKER), "--model", model, "--time", "0.05", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["n_steps"] * out["dt"] == pytest.approx(0.05, rel=1e-5)
    assert len(out["com_trajectory"]) == 6 and out["body_length_m"] == pytest.approx(5e-3)
    traj = np.array(out["com_trajectory"])
    assert out["displacement_body_lengths"] == pytest.approx(
        np.linalg.norm(traj[-1, :2] - traj[0, :2]) / 5e-3, rel=1e-6)


def test_simulate_summary(taichi_cpu, monkeypatch, capsys):
    assert _main(monkeypatch, ["simulate", "--robot", str(WALKER), "--time", "0.02"]) == 0
    text = capsys.readouterr().out
    assert "body lengths" in text and "steps of dt" in text


def test_simulate_bad_file_exits_2_with_one_line(tmp_path, monkeypatch, capsys):
    path = _write(tmp_path, {"format": FORMAT, "shape": [2, 1, 1], "materials": [1, 7]})
    assert _main(monkeypatch, ["simulate", "--robot", str(path), "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {path}: materials: unknown material 7")


def test_simulate_subprocess_stdout_is_pure_json(tmp_path):
    code = ("import sys, ss_taichi.run as r; r.COMMANDS = {'simulate': 'ss_taichi.cli.simulate'}; "
            "sys.exit(r.main(sys.argv[1:]))")
    proc = subprocess.run([sys.executable, "-c", code, "simulate", "--robot", str(WALKER), "--time", "0.01", "--json"],
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["n_voxels"] == int((load_robot(WALKER) > 0).sum())
    bad = _write(tmp_path, {"format": FORMAT, "shape": [3, 1, 1], "materials": [1, 0, 1]})
    proc = subprocess.run([sys.executable, "-c", code, "simulate", "--robot", str(bad)],
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr


def test_physics_benchmark_json(taichi_cpu, monkeypatch, capsys):
    from ss_taichi import bench

    monkeypatch.setattr(bench, "BENCHMARKS", {"physics": "ss_taichi.benchmarks.physics"})
    rc = bench.main(["physics", "--res", "3", "--batch", "2", "--time", "0.02", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["voxel_steps_per_s"] > 0 and out["compile_excluded"] and out["finite"]
    assert out["voxel_steps"] == pytest.approx(out["voxel_steps_per_s"] * out["wall_s"])
    assert bench.main(["physics", "--res", "0", "--json"]) == 2


def test_commands_reuse_the_running_runtime(taichi_cpu, monkeypatch, capsys):
    """The CLI entry points must not reset a runtime started the same way (it would drop every
    field other modules of the process hold)."""
    from ss_taichi import runtime

    before = runtime.current()
    assert _main(monkeypatch, ["simulate", "--robot", str(WALKER), "--time", "0.01", "--json"]) == 0
    assert runtime.current() is before
    capsys.readouterr()
