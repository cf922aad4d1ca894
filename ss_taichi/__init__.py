"""ss_taichi: surprise search and its divergent / quality-diversity family on Taichi kernels.

Reference implementation of *surprise search* (Gravina, Liapis & Yannakakis) with novelty search,
objective search and the quality-diversity variants, on two domains: the Lehman & Stanley maze
navigation benchmark (batched Taichi raycaster) and voxel soft-robot locomotion.

Layers:
    ``ss_taichi.physics``  Taichi kernels and the fields they own; knows nothing of evolution.
    ``ss_taichi.evo``      NumPy-side evolution (genomes, scorers, selection); imports without Taichi.
    ``ss_taichi.maze``     the maze domain on the NumPy side: files, A*, generator, evaluation glue.
    ``ss_taichi.runtime``  the only module that calls ``ti.init``.
    ``ss_taichi.run``      the command line (``python -m ss_taichi.run``).
"""

from __future__ import annotations

import os as _os

# Taichi prints a version banner to stdout on import, which would corrupt ``--json`` output.
# Setting the variable is the documented switch and does no other work.
_os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")

__version__ = "0.1.0"
__all__ = ["__version__"]
