"""``python -m ss_taichi.export ROBOT.json``: surface meshes and walk-cycle renders of a voxel robot.

Examples::

    python -m ss_taichi.export robot.json --format glb --out robot.glb
    python -m ss_taichi.export robot.json --format stl --split-materials --out robot.stl   # robot_<material>.stl
    python -m ss_taichi.export robot.json --format ply --deformed-at 0.2 --out robot.ply
    python -m ss_taichi.export robot.json --gif walk.gif

Mesh: the outer surface only (faces between a filled and an empty voxel, vertices merged; :mod:`.softbody.mesh`),
in m. GLB holds one node per material with that material's colour (baseColorFactor); PLY has per-face colours;
OBJ carries vertex colours (each vertex blends the colours of the faces around it); STL carries none.
``--split-materials`` writes one closed shell per material: one file each, ``<out>_<material>.<ext>``, for STL, OBJ
and PLY; for GLB the one file ``<out>`` with one node per material.
``--deformed-at T`` simulates the robot for T seconds (thesis parameters) and exports the deformed shape.
``--gif`` renders the walk cycle (frames at evenly spaced times of the episode) with matplotlib's Agg backend; no
display is needed. The camera follows the body at the scale of its own size (``--view follow``, default) or frames
the whole trajectory (``--view fixed``).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from ss_taichi.cli.common import OneLineErrorParser, add_arch_flag, dispatch, start_runtime
from ss_taichi.errors import InputError
from ss_taichi.files import check_output_file
from ss_taichi.physics.softbody_params import SoftBodyParams

__all__ = ["main", "export_mesh", "deformed_positions", "render_gif", "gif_axes", "GIF_VIEWS", "FORMATS"]

FORMATS = ("glb", "stl", "obj", "ply")


def build_parser() -> argparse.ArgumentParser:
    p = OneLineErrorParser(prog="python -m ss_taichi.export", description=__doc__.splitlines()[0])
    p.add_argument("robot", type=Path, help="robot file (ss_taichi.robot/1 JSON)")
    p.add_argument("--format", choices=FORMATS, default=None, help="mesh format (default: from --out's suffix)")
    p.add_argument("--out", type=Path, default=None, help="mesh file to write")
    p.add_argument("--deformed-at", dest="deformed_at", type=float, default=None, metavar="T",
                   help="export the shape simulated up to T seconds")
    p.add_argument("--split-materials", action="store_true",
                   help="one closed shell per material: FILE_<material>.<ext> each for stl, obj, ply; one GLB with "
                   "a node per material")
    p.add_argument("--gif", type=Path, default=None, help="render the walk cycle to this GIF")
    p.add_argument("--frames", type=int, default=20, help="GIF frames (default 20)")
    p.add_argument("--view", choices=GIF_VIEWS, default="follow",
                   help="GIF camera: follow the body at its own scale (default) or fixed on the whole trajectory")
    p.add_argument("--duration", type=float, default=None, help="simulated seconds shown in the GIF (default 0.4)")
    p.add_argument("--model", choices=("mass-spring", "fem"), default="mass-spring")
    add_arch_flag(p)
    return p


def deformed_positions(materials, times, model: str = "mass-spring", params=None) -> tuple[list, object]:
    """Node positions after simulating ``materials`` for each time in ``times`` (s; 0 = rest shape).

    Returns ``(positions, layout)``: a list of ``(N, 3)`` arrays in the layout's node order and the
    :class:`~ss_taichi.physics.softbody_packing.RobotLayout` (``layout.lattice`` maps nodes to lattice corners).
    """
    from ss_taichi.physics.softbody import SoftBodySimulator  # noqa: PLC0415  (Taichi, NumPy import cost)
    from ss_taichi.softbody.robot import check_robot  # noqa: PLC0415  (NumPy import cost)

    materials = check_robot(materials)
    sim = SoftBodySimulator(model, params)
    layout = sim.layout(materials)
    out = []
    for t in times:
        if t <= 0:
            out.append(layout.rest.copy())
        else:
            out.append(sim.simulate([materials], duration=float(t)).final_positions[0].astype(float))
    return out, layout


def export_mesh(materials, out: Path, fmt: str, *, positions=None, lattice=None, split_materials: bool = False,
                voxel_size: float = 1e-3) -> list[Path]:
    """Write the robot's surface mesh; returns the files written."""
    import trimesh  # noqa: PLC0415

    from ss_taichi.softbody.mesh import robot_mesh  # noqa: PLC0415  (NumPy import cost)
    from ss_taichi.softbody.robot import MATERIAL_NAMES  # noqa: PLC0415  (NumPy import cost)

    mesh = robot_mesh(materials, voxel_size=voxel_size, positions=positions, lattice=lattice,
                      split_materials=split_materials)
    written = []
    colors = mesh.visual.face_colors
    if split_materials and fmt != "glb":
        keys = [tuple(c) for c in colors.tolist()]
        from ss_taichi.softbody.mesh import material_rgba  # noqa: PLC0415  (NumPy import cost)

        for mid in range(1, 5):
            rgba = tuple(material_rgba([mid])[0].tolist())
            mask = [k == rgba for k in keys]
            if not any(mask):
                continue
            part = mesh.submesh([[i for i, m in enumerate(mask) if m]], append=True)
            path = out.with_name(f"{out.stem}_{MATERIAL_NAMES[mid]}{out.suffix}")
            part.export(path, file_type=fmt)
            written.append(path)
        return written
    if fmt == "glb":
        scene = trimesh.Scene()
        for rgba in sorted({tuple(c) for c in colors.tolist()}):
            idx = [i for i, c in enumerate(colors.tolist()) if tuple(c) == rgba]
            part = mesh.submesh([idx], append=True)
            material = trimesh.visual.material.PBRMaterial(baseColorFactor=list(rgba), metallicFactor=0.0,
                                                           roughnessFactor=1.0)
            part.visual = trimesh.visual.TextureVisuals(material=material)
            scene.add_geometry(part, geom_name=f"material_{'_'.join(map(str, rgba[:3]))}")
        scene.export(out, file_type="glb")
    else:
        mesh.export(out, file_type=fmt)
    written.append(out)
    return written


#: GIF camera: ``follow`` keeps the body centred at the scale of its own size and draws its ground track;
#: ``fixed`` frames the whole trajectory (a robot that travels far is drawn small).
GIF_VIEWS = ("follow", "fixed")


def gif_axes(positions, view: str = "follow"):
    """Axis limits of each GIF frame: ``(frames, 3, 2)`` (x, y, z) × (low, high), millimetres.

    ``positions``: per frame, ``(n, 3)`` node positions in metres. ``follow``: a cube of the largest body extent seen
    in any frame (plus 0.5 mm), centred on that frame's body in x and y, floor at z = 0; ``fixed``: one cube that
    holds every frame."""
    import numpy as np  # noqa: PLC0415

    if view not in GIF_VIEWS:
        raise ValueError(f"view must be one of {', '.join(GIF_VIEWS)}, got {view!r}")
    mm = [np.asarray(p, np.float64) * 1e3 for p in positions]
    lo = np.array([p.min(axis=0) for p in mm])
    hi = np.array([p.max(axis=0) for p in mm])
    if view == "fixed":
        lo[:], hi[:] = lo.min(axis=0), hi.max(axis=0)
    half = float((hi - lo).max()) / 2 + 0.5
    mid = (lo + hi) / 2
    limits = np.empty((len(mm), 3, 2))
    limits[:, :2, 0] = mid[:, :2] - half
    limits[:, :2, 1] = mid[:, :2] + half
    limits[:, 2] = (0.0, 2 * half)
    return limits


def render_gif(materials, out: Path, *, frames: int = 20, duration: float = 0.4, model: str = "mass-spring",
               fps: int = 10, view: str = "follow") -> Path:
    """Render the walk cycle: ``frames`` views at times ``k·duration/(frames-1)``, the camera as ``view``
    (:data:`GIF_VIEWS`, :func:`gif_axes`) says; the ground track of the body's centre so far is drawn in red."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import numpy as np  # noqa: PLC0415
    from matplotlib import animation  # noqa: PLC0415
    from matplotlib import pyplot as plt  # noqa: PLC0415
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: PLC0415

    from ss_taichi.softbody.mesh import material_rgba, surface_quads  # noqa: PLC0415  (NumPy import cost)

    times = np.linspace(0.0, duration, frames)
    positions, layout = deformed_positions(materials, times, model)
    corners, quads, fmat = surface_quads(materials)
    nx, ny, nz = np.asarray(materials).shape
    lat = layout.lattice
    lookup = np.full((nx + 1) * (ny + 1) * (nz + 1), -1, np.int64)
    lookup[(lat[:, 2] * (ny + 1) + lat[:, 1]) * (nx + 1) + lat[:, 0]] = np.arange(len(lat))
    node_of = lookup[(corners[:, 2] * (ny + 1) + corners[:, 1]) * (nx + 1) + corners[:, 0]]
    colors = material_rgba(fmat) / 255.0
    limits = gif_axes(positions, view)
    track = np.array([p.mean(axis=0) for p in positions]) * 1e3  # mm
    fig = plt.figure(figsize=(4, 4), dpi=80)
    ax = fig.add_subplot(projection="3d")

    def draw(k):
        ax.clear()
        pts = positions[k][node_of] * 1e3
        ax.add_collection3d(Poly3DCollection(pts[quads], facecolors=colors, edgecolors="k", linewidths=0.3))
        trail = track[: k + 1, :2].copy()
        outside = ((trail < limits[k, :2, 0]) | (trail > limits[k, :2, 1])).any(axis=1)
        trail[outside] = np.nan  # 3-D axes do not clip lines: leave out the part of the track out of view
        ax.plot(trail[:, 0], trail[:, 1], np.zeros(k + 1), color="tab:red", linewidth=1.0)
        ax.set_xlim(*limits[k, 0])
        ax.set_ylim(*limits[k, 1])
        ax.set_zlim(*limits[k, 2])
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        shift = float(np.hypot(*(track[k, :2] - track[0, :2])))
        ax.set_title(f"t = {times[k]:.3f} s, moved {shift:.1f} mm")
        return []

    anim = animation.FuncAnimation(fig, draw, frames=frames, blit=False)
    anim.save(str(out), writer=animation.PillowWriter(fps=fps))
    plt.close(fig)
    return out


def _run(args: argparse.Namespace) -> int:
    from ss_taichi.softbody.robot import load_robot  # noqa: PLC0415  (NumPy import cost)

    if args.out is None and args.gif is None:
        raise InputError("--out", "", "give --out FILE for a mesh and/or --gif FILE for a render")
    for flag, path in (("--out", args.out), ("--gif", args.gif)):
        if path is not None:
            check_output_file(path, flag)
    fmt = args.format
    if args.out is not None and fmt is None:
        fmt = args.out.suffix.lower().lstrip(".")
        if fmt not in FORMATS:
            raise InputError("--format", "", f"cannot infer the format from {args.out.name!r}; expected one of "
                             f"{', '.join(FORMATS)}")
    if args.deformed_at is not None and not args.deformed_at >= 0:
        raise InputError("--deformed-at", "", f"expected a time >= 0 in seconds, got {args.deformed_at}")
    if args.frames < 2:
        raise InputError("--frames", "", f"expected an integer >= 2, got {args.frames}")
    duration = SoftBodyParams().duration if args.duration is None else args.duration
    if not duration > 0:
        raise InputError("--duration", "", f"expected a positive number of seconds, got {duration}")
    materials = load_robot(args.robot)
    needs_sim = args.gif is not None or (args.deformed_at or 0) > 0
    if needs_sim:
        start_runtime(args)
    if args.out is not None:
        positions = lattice = None
        if args.deformed_at is not None:
            (pos,), layout = deformed_positions(materials, [args.deformed_at], args.model)
            positions, lattice = pos, layout.lattice
        for path in export_mesh(materials, args.out, fmt, positions=positions, lattice=lattice,
                                split_materials=args.split_materials):
            print(f"wrote {path}")
    if args.gif is not None:
        render_gif(materials, args.gif, frames=args.frames, duration=duration, model=args.model, view=args.view)
        print(f"wrote {args.gif}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the export command line; returns the exit status (2 for bad input)."""

    parser = build_parser()
    parser.set_defaults(func=_run)
    return dispatch(parser, argv)


if __name__ == "__main__":
    sys.exit(main())
