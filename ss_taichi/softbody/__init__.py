"""The soft-robot domain on the NumPy side: robot files and validity, physical parameters,
batch packing, analysis (displacement in body lengths) and NumPy reference forces.

The Taichi simulator itself is :class:`ss_taichi.physics.softbody.SoftBodySimulator`.
"""

from __future__ import annotations

from ss_taichi.softbody.analysis import displacement_body_lengths, ground_displacement
from ss_taichi.softbody.params import MODELS, MaterialParams, SoftBodyParams, default_materials
from ss_taichi.softbody.robot import (
    FORMAT, body_length, check_robot, is_connected, largest_component, load_robot, random_robot,
    robot_from_dict, robot_to_dict, save_robot,
)

__all__ = [
    "MODELS", "MaterialParams", "SoftBodyParams", "default_materials", "FORMAT", "body_length",
    "check_robot", "is_connected", "largest_component", "load_robot", "random_robot",
    "robot_from_dict", "robot_to_dict", "save_robot", "displacement_body_lengths", "ground_displacement",
]
