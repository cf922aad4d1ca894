"""Robot files and robot validity (NumPy only; no Taichi).

A robot is an ``(nx, ny, nz)`` int8 array of material ids indexed ``[x, y, z]``: 0 empty,
1 passive soft (cyan), 2 passive stiff (blue), 3 active (green), 4 active in counter-phase (red)
(thesis §4.2.1). On disk (``ss_taichi.robot/1``)::

    {"format": "ss_taichi.robot/1", "shape": [nx, ny, nz], "materials": [...]}

with ``materials`` a flat list of ``nx·ny·nz`` integers, x fastest, then y, then z (the VXA layer
order of reference §2.4).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ss_taichi.errors import InputError

__all__ = [
    "FORMAT", "EMPTY", "SOFT", "STIFF", "ACTIVE", "ACTIVE_COUNTER", "MATERIAL_NAMES",
    "load_robot", "save_robot", "robot_from_dict", "robot_to_dict", "check_robot",
    "is_connected", "largest_component", "body_length", "random_robot",
]

FORMAT = "ss_taichi.robot/1"
EMPTY, SOFT, STIFF, ACTIVE, ACTIVE_COUNTER = 0, 1, 2, 3, 4
MATERIAL_NAMES = {0: "empty", 1: "passive_soft", 2: "passive_stiff", 3: "active", 4: "active_counter_phase"}

_STRUCTURE6 = None


def _structure6() -> np.ndarray:
    global _STRUCTURE6
    if _STRUCTURE6 is None:
        from scipy import ndimage  # noqa: PLC0415

        _STRUCTURE6 = ndimage.generate_binary_structure(3, 1)
    return _STRUCTURE6


def is_connected(materials: np.ndarray) -> bool:
    """True when the filled voxels form one 6-connected (face-sharing) component."""
    from scipy import ndimage  # noqa: PLC0415

    _, count = ndimage.label(np.asarray(materials) > 0, structure=_structure6())
    return count == 1


def largest_component(materials: np.ndarray) -> np.ndarray:
    """A copy of ``materials`` keeping only the largest 6-connected component (evosoro rule, ref §3)."""
    from scipy import ndimage  # noqa: PLC0415

    mats = np.asarray(materials, dtype=np.int8)
    labels, count = ndimage.label(mats > 0, structure=_structure6())
    if count <= 1:
        return mats.copy()
    sizes = np.bincount(labels.ravel())[1:]
    keep = 1 + int(np.argmax(sizes))
    return np.where(labels == keep, mats, 0).astype(np.int8)


def check_robot(materials: np.ndarray, source: object = "<robot>") -> np.ndarray:
    """Validate a material array and return it as a C-contiguous ``(nx, ny, nz)`` int8 array.

    Raises:
        InputError: wrong dimensionality, a material id outside 0..4, no filled voxel, or filled
            voxels that are not one 6-connected component.
    """
    arr = np.asarray(materials)
    if arr.ndim != 3 or min(arr.shape) < 1:
        raise InputError(source, "shape", f"expected a 3-D lattice [nx, ny, nz] with every size >= 1, got shape {list(arr.shape)}")
    if arr.dtype.kind not in "iub":
        if arr.dtype.kind == "f" and np.all(np.isfinite(arr)) and np.all(arr == np.round(arr)):
            arr = arr.astype(np.int64)
        else:
            raise InputError(source, "materials", f"expected integer material ids 0-4, got dtype {arr.dtype}")
    bad = (arr < 0) | (arr > 4)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise InputError(source, "materials", f"unknown material {int(arr[idx])} at voxel (x, y, z) = {idx}; expected 0 (empty) or 1-4")
    if not (arr > 0).any():
        raise InputError(source, "materials", "empty robot: no voxel is filled (ids 1-4)")
    if not is_connected(arr):
        raise InputError(source, "materials", "robot is not 6-connected: filled voxels must form one face-connected component")
    return np.ascontiguousarray(arr, dtype=np.int8)


def robot_from_dict(doc: object, source: object = "<robot>") -> np.ndarray:
    """Parse an ``ss_taichi.robot/1`` document (already JSON-decoded) into a checked array."""
    if not isinstance(doc, dict):
        raise InputError(source, "", f"expected a JSON object with format/shape/materials, got {type(doc).__name__}")
    if doc.get("format") != FORMAT:
        raise InputError(source, "format", f"expected {FORMAT!r}, got {doc.get('format')!r}")
    shape = doc.get("shape")
    if (not isinstance(shape, list) or len(shape) != 3
            or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 1 for s in shape)):
        raise InputError(source, "shape", f"expected [nx, ny, nz] with three integers >= 1, got {shape!r}")
    mats = doc.get("materials")
    if not isinstance(mats, list):
        raise InputError(source, "materials", f"expected a flat list of integers, got {type(mats).__name__}")
    n = shape[0] * shape[1] * shape[2]
    if len(mats) != n:
        raise InputError(source, "materials", f"expected {n} values for shape {shape} (nx*ny*nz), got {len(mats)}")
    for i, value in enumerate(mats):
        if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value <= 4:
            x, y, z = i % shape[0], (i // shape[0]) % shape[1], i // (shape[0] * shape[1])
            raise InputError(source, "materials", f"unknown material {value!r} at index {i} (x, y, z) = ({x}, {y}, {z}); expected 0 (empty) or 1-4")
    # x fastest, then y, then z  ->  C-order array [z, y, x], transposed to [x, y, z].
    arr = np.asarray(mats, dtype=np.int8).reshape(shape[2], shape[1], shape[0]).transpose(2, 1, 0)
    return check_robot(arr, source)


def load_robot(path: str | Path) -> np.ndarray:
    """Read and validate a robot file; returns ``(nx, ny, nz)`` int8.

    Raises:
        InputError: unreadable file, invalid JSON, or any check of :func:`robot_from_dict`.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise InputError(path, "", f"cannot read file: {error.strerror or error}") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as error:
        raise InputError(path, f"line {error.lineno}", f"invalid JSON: {error.msg}") from None
    return robot_from_dict(doc, path)


def robot_to_dict(materials: np.ndarray) -> dict:
    """The ``ss_taichi.robot/1`` document of a material array (x fastest, then y, then z)."""
    arr = np.asarray(materials, dtype=np.int8)
    return {"format": FORMAT, "shape": [int(s) for s in arr.shape],
            "materials": [int(v) for v in arr.transpose(2, 1, 0).ravel()]}


def save_robot(path: str | Path, materials: np.ndarray) -> None:
    """Write a robot file (the array is validated first)."""
    arr = check_robot(materials, path)
    Path(path).write_text(json.dumps(robot_to_dict(arr)) + "\n", encoding="utf-8")


def body_length(materials: np.ndarray, voxel_size: float) -> float:
    """Largest bounding-box dimension of the filled voxels × voxel size, in m.

    This is the normaliser of the displacement "in body lengths" (thesis Fig. 4.11a; Cheney's
    optional "largest bounding dimension" normaliser, reference §4 pitfall 1).
    """
    filled = np.argwhere(np.asarray(materials) > 0)
    extent = filled.max(axis=0) - filled.min(axis=0) + 1
    return float(extent.max()) * float(voxel_size)


def random_robot(rng: np.random.Generator, shape: tuple[int, int, int], fill: float = 0.6,
                 weights: tuple[float, float, float, float] = (0.25, 0.25, 0.25, 0.25)) -> np.ndarray:
    """A random connected robot: i.i.d. voxels filled with probability ``fill``, materials drawn
    with ``weights``, then the largest 6-connected component (retried until non-empty)."""
    w = np.asarray(weights, dtype=float)
    w = w / w.sum()
    while True:
        filled = rng.random(shape) < fill
        mats = rng.choice(np.arange(1, 5, dtype=np.int8), size=shape, p=w)
        robot = largest_component(np.where(filled, mats, 0).astype(np.int8))
        if (robot > 0).any():
            return robot
