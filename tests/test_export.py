"""Mesh export (outer surface, welded vertices, material colours) and the walk-cycle GIF."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

from ss_taichi.softbody.mesh import material_rgba, robot_mesh, surface_quads
from ss_taichi.softbody.robot import save_robot

trimesh = pytest.importorskip("trimesh")


def test_solid_robot_mesh_is_watertight_with_expected_faces():
    robot = np.full((2, 3, 2), 2, np.int8)
    mesh = robot_mesh(robot, voxel_size=1e-3)
    quads = 2 * (2 * 3 + 3 * 2 + 2 * 2)                      # the box's outer faces only, no internal faces
    assert len(mesh.faces) == 2 * quads
    assert len(mesh.vertices) == 3 * 4 * 3 - 2              # all lattice corners except the 2 interior ones
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume == pytest.approx(12e-9)               # positive volume: normals point outward
    assert (mesh.visual.face_colors == material_rgba([2])[0]).all()


def test_l_shape_face_count_and_colours():
    robot = np.zeros((2, 2, 1), np.int8)
    robot[0, 0, 0], robot[1, 0, 0], robot[0, 1, 0] = 1, 3, 4
    corners, quads, fmat = surface_quads(robot)
    assert len(quads) == 3 * 6 - 2 * 2                       # 3 voxels, 2 shared faces
    assert np.bincount(fmat, minlength=5).tolist() == [0, 4, 0, 5, 5]
    mesh = robot_mesh(robot)
    assert mesh.is_watertight
    colours = {tuple(c) for c in mesh.visual.face_colors.tolist()}
    assert colours == {tuple(material_rgba([m])[0].tolist()) for m in (1, 3, 4)}
    # split materials: every material is its own closed shell (shared faces kept, welded per material)
    _, squads, sfmat = surface_quads(robot, split_materials=True)
    assert len(squads) == 18
    split = robot_mesh(robot, split_materials=True)
    for body in split.split(only_watertight=False):
        assert body.is_watertight


def _robot_file(tmp_path, robot):
    path = tmp_path / "robot.json"
    save_robot(path, robot)
    return path


def _export(*args):
    return subprocess.run([sys.executable, "-m", "ss_taichi.export", *map(str, args)], cwd=REPO,
                          capture_output=True, text=True)


def test_export_formats_round_trip(tmp_path):
    robot = np.ones((2, 2, 2), np.int8)
    robot[1, :, :] = 3
    path = _robot_file(tmp_path, robot)
    for fmt in ("glb", "stl", "obj", "ply"):
        proc = _export(path, "--format", fmt, "--out", tmp_path / f"r.{fmt}")
        assert proc.returncode == 0, proc.stderr
    ply = trimesh.load(tmp_path / "r.ply", process=False)
    assert len(ply.faces) == 48
    assert {tuple(c) for c in ply.visual.face_colors.tolist()} == {tuple(material_rgba([m])[0]) for m in (1, 3)}
    scene = trimesh.load(tmp_path / "r.glb")
    colours = sorted(tuple(g.visual.material.baseColorFactor.tolist()) for g in scene.geometry.values())
    assert colours == sorted(tuple(material_rgba([m])[0].tolist()) for m in (1, 3))
    assert sum(len(g.faces) for g in scene.geometry.values()) == 48
    stl = trimesh.load(tmp_path / "r.stl")
    assert stl.is_watertight and len(stl.faces) == 48
    proc = _export(path, "--format", "stl", "--split-materials", "--out", tmp_path / "s.stl")
    assert proc.returncode == 0, proc.stderr
    for name in ("passive_soft", "active"):
        shell = trimesh.load(tmp_path / f"s_{name}.stl")
        assert shell.is_watertight and len(shell.faces) == 2 * 2 * (2 * 2 + 1 * 2 + 1 * 2)  # a 1x2x2 slab


def test_export_bad_input_is_one_error_line(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "ss_taichi.robot/1", "shape": [1, 1, 2], "materials": [1, 7]}))
    for args in ([bad, "--out", tmp_path / "x.glb"], [tmp_path / "missing.json", "--out", tmp_path / "x.glb"],
                 [_robot_file(tmp_path, np.ones((1, 1, 1), np.int8)), "--out", tmp_path / "x.abc"],
                 [_robot_file(tmp_path, np.ones((1, 1, 1), np.int8))]):
        proc = _export(*args)
        assert proc.returncode == 2
        assert len(proc.stderr.strip().splitlines()) == 1 and proc.stderr.startswith("error:")


def test_deformed_export_and_gif(tmp_path, taichi_cpu):
    from PIL import Image

    from ss_taichi.export import deformed_positions, render_gif

    robot = np.full((2, 1, 1), 3, np.int8)
    (rest, moved), layout = deformed_positions(robot, [0.0, 0.05])
    assert np.allclose(robot_mesh(robot, positions=rest, lattice=layout.lattice).vertices,
                       robot_mesh(robot).vertices)
    deformed = robot_mesh(robot, positions=moved, lattice=layout.lattice)
    assert len(deformed.faces) == 20 and not np.allclose(deformed.vertices, robot_mesh(robot).vertices)
    out = render_gif(robot, tmp_path / "walk.gif", frames=3, duration=0.05)
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames == 3
    fixed = render_gif(robot, tmp_path / "fixed.gif", frames=3, duration=0.05, view="fixed")
    with Image.open(fixed) as im:
        assert im.n_frames == 3


def test_gif_axes_follow_the_body_at_its_own_scale():
    from ss_taichi.export import gif_axes

    body = np.array([[0.0, 0.0, 0.0], [0.002, 0.001, 0.003]])  # 2 x 1 x 3 mm, in metres
    frames = [body, body + [0.1, 0.0, 0.0]]  # then 100 mm along x
    follow = gif_axes(frames)
    # cube of the body's largest extent (3 mm) plus 0.5 mm: half-width 2 mm, centred on each frame's body
    np.testing.assert_allclose(follow[0], [[-1.0, 3.0], [-1.5, 2.5], [0.0, 4.0]])
    np.testing.assert_allclose(follow[1], [[99.0, 103.0], [-1.5, 2.5], [0.0, 4.0]])
    fixed = gif_axes(frames, "fixed")  # one cube for the whole trajectory: 102 mm wide
    np.testing.assert_allclose(fixed[0], fixed[1])
    np.testing.assert_allclose(fixed[0], [[-0.5, 102.5], [-51.0, 52.0], [0.0, 103.0]])
    with pytest.raises(ValueError, match="view"):
        gif_axes(frames, "orbit")
