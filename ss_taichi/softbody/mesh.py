"""Surface meshes of voxel robots (NumPy + trimesh; reference §9: Voxelyze's welded exposed-quad mesh and
VoxCad's per-material closed shells).

* :func:`surface_quads`: the outer surface, one quad per face between a filled voxel and an empty voxel (or the
  lattice boundary), vertices welded on the ``(nx+1, ny+1, nz+1)`` corner lattice, quads wound counter-clockwise
  seen from outside (outward normals). With ``split_materials`` a face is also kept between two different
  materials, so that every material is a closed shell (VoxCad's STL export, suited to multi-material printing).
* :func:`robot_mesh`: a ``trimesh.Trimesh`` (two triangles per quad, face colours from the material palette) in m,
  optionally with deformed corner positions (``positions`` from the simulator, one per lattice corner).
"""

from __future__ import annotations

import numpy as np

from ss_taichi.physics.softbody_params import SoftBodyParams

__all__ = ["FACE_CORNERS", "surface_quads", "robot_mesh", "material_rgba"]

#: For each face direction (-x, +x, -y, +y, -z, +z): the 4 corner offsets, counter-clockwise from outside.
FACE_CORNERS = np.array([
    [(0, 0, 0), (0, 0, 1), (0, 1, 1), (0, 1, 0)],
    [(1, 0, 0), (1, 1, 0), (1, 1, 1), (1, 0, 1)],
    [(0, 0, 0), (1, 0, 0), (1, 0, 1), (0, 0, 1)],
    [(0, 1, 0), (0, 1, 1), (1, 1, 1), (1, 1, 0)],
    [(0, 0, 0), (0, 1, 0), (1, 1, 0), (1, 0, 0)],
    [(0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)],
], dtype=np.int64)
_DIRS = np.array([(-1, 0, 0), (1, 0, 0), (0, -1, 0), (0, 1, 0), (0, 0, -1), (0, 0, 1)], dtype=np.int64)


def material_rgba(material_ids, params=None) -> np.ndarray:
    """``(n, 4)`` uint8 RGBA of material ids 1..4 (palette of
    :func:`ss_taichi.physics.softbody_params.default_materials`)."""
    params = params or SoftBodyParams()
    table = np.array([(0.5, 0.5, 0.5)] + [m.color for m in params.materials])
    rgb = np.round(table[np.asarray(material_ids, np.int64)] * 255).astype(np.uint8)
    return np.column_stack([rgb, np.full(len(rgb), 255, np.uint8)])


def surface_quads(materials: np.ndarray, *, split_materials: bool = False) -> tuple[np.ndarray, np.ndarray,
                                                                                  np.ndarray]:
    """The exposed faces of a voxel robot.

    Args:
        materials: ``(nx, ny, nz)`` material ids (0 = empty).
        split_materials: also keep faces between two different materials.
    Returns:
        ``corners (C, 3)`` int64 lattice coordinates of the welded vertices (only those used),
        ``quads (F, 4)`` int64 vertex indices (outward, counter-clockwise) and ``face_material (F,)`` int64.
        Faces are ordered by voxel (x fastest, then y, then z), then by direction (-x, +x, -y, +y, -z, +z).
    """
    mats = np.asarray(materials, np.int64)
    nx, ny, nz = mats.shape
    padded = np.zeros((nx + 2, ny + 2, nz + 2), np.int64)
    padded[1:-1, 1:-1, 1:-1] = mats
    lin = np.flatnonzero(mats.transpose(2, 1, 0).ravel())
    vox = np.stack([lin % nx, (lin // nx) % ny, lin // (nx * ny)], axis=1)
    vmat = mats[vox[:, 0], vox[:, 1], vox[:, 2]]
    nb = vox[:, None, :] + _DIRS[None, :, :] + 1                           # (V, 6, 3) in padded coordinates
    neighbour = padded[nb[..., 0], nb[..., 1], nb[..., 2]]                 # (V, 6)
    exposed = (neighbour == 0) | (split_materials & (neighbour != vmat[:, None]))
    v_idx, d_idx = np.nonzero(exposed)
    corner_xyz = vox[v_idx][:, None, :] + FACE_CORNERS[d_idx]              # (F, 4, 3)
    keys = (corner_xyz[..., 2] * (ny + 1) + corner_xyz[..., 1]) * (nx + 1) + corner_xyz[..., 0]
    if split_materials:  # weld only within a material so that each material is its own closed shell
        keys = keys + (vmat[v_idx][:, None] * (nx + 1) * (ny + 1) * (nz + 1))
    uniq, inverse = np.unique(keys.ravel(), return_inverse=True)
    base = uniq % ((nx + 1) * (ny + 1) * (nz + 1))
    corners = np.stack([base % (nx + 1), (base // (nx + 1)) % (ny + 1), base // ((nx + 1) * (ny + 1))], axis=1)
    return corners, inverse.reshape(-1, 4), vmat[v_idx]


def robot_mesh(materials: np.ndarray, *, voxel_size: float = 1e-3, positions: np.ndarray | None = None,
               lattice: np.ndarray | None = None, split_materials: bool = False, params=None):
    """A coloured ``trimesh.Trimesh`` of the robot's outer surface (units: m).

    Args:
        materials: ``(nx, ny, nz)`` material ids.
        voxel_size: voxel edge in m (rest shape: corner ``(i, j, k)`` at ``(i, j, k) · voxel_size``).
        positions: optional ``(N, 3)`` deformed node positions (m), with ``lattice`` the ``(N, 3)`` lattice
            coordinates of those nodes (``RobotLayout.lattice`` order of the simulator).
        split_materials: see :func:`surface_quads`.
    Returns:
        ``trimesh.Trimesh`` with ``2F`` triangles, merged vertices and ``visual.face_colors`` by material.
    """
    import trimesh  # noqa: PLC0415  (optional dependency)

    corners, quads, fmat = surface_quads(materials, split_materials=split_materials)
    if positions is None:
        vertices = corners.astype(np.float64) * voxel_size
    else:
        nx, ny, nz = np.asarray(materials).shape
        lat = np.asarray(lattice, np.int64)
        lookup = np.full((nx + 1) * (ny + 1) * (nz + 1), -1, np.int64)
        lookup[(lat[:, 2] * (ny + 1) + lat[:, 1]) * (nx + 1) + lat[:, 0]] = np.arange(len(lat))
        idx = lookup[(corners[:, 2] * (ny + 1) + corners[:, 1]) * (nx + 1) + corners[:, 0]]
        if (idx < 0).any():
            raise ValueError("positions do not cover every surface corner of the robot")
        vertices = np.asarray(positions, np.float64)[idx]
    faces = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]], axis=1).reshape(-1, 3)
    colors = np.repeat(material_rgba(fmat, params), 2, axis=0)
    return trimesh.Trimesh(vertices=vertices, faces=faces, face_colors=colors, process=False)
