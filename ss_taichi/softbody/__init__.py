"""The soft-robot domain (thesis §4.2): robot files and validity, CPPN body decoding, evaluation on the
simulator, analysis (displacement in body lengths, trajectory behaviour), surface meshes and the CPPN-NEAT search.

Modules: ``robot`` (files, validity), ``cppn`` (CPPNs decoded into voxel robots), ``evaluate`` (one simulator
launch per batch), ``analysis``, ``mesh``, ``search`` (os, ns, ss, nss, ns-ss; see ``docs/soft_evolution.md``) and
``demo``. The Taichi simulator, its packing and its parameters are the kernel layer's:
:class:`ss_taichi.physics.softbody.SoftBodySimulator`, :mod:`ss_taichi.physics.softbody_packing` and
:class:`ss_taichi.physics.softbody_params.SoftBodyParams`.
"""

from __future__ import annotations

from ss_taichi.softbody.analysis import displacement_body_lengths, ground_displacement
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

__all__ = [
    "FORMAT", "body_length", "check_robot", "is_connected", "largest_component", "load_robot", "random_robot",
    "robot_from_dict", "robot_to_dict", "save_robot", "displacement_body_lengths", "ground_displacement",
]
