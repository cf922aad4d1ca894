"""Plain NumPy references of the soft-body forces and energies: the test oracle of the Taichi kernels.

Same formulas as the kernels in :mod:`ss_taichi.physics.softbody_kernels`, written for clarity in float64; the
tests compare the kernels against these on small deformed configurations. The element-stiffness maths the packer
also needs (spring constants, Gauss gradients, Lamé parameters, the ``(24, 24)`` element stiffness matrices) is
imported from :mod:`ss_taichi.physics.softbody_packing` (re-exported here, so that the tests reach every formula
through this module). Test code only: the package never imports it.
"""

from __future__ import annotations

import math

import numpy as np

from ss_taichi.physics.softbody_packing import (
    EF_ALPHA,
    EF_LAM,
    EF_MAT,
    EF_MU,
    SF_C,
    SF_K,
    SF_L0,
    SF_W,
    RobotLayout,
    gauss_gradients,
    hex_stiffness,
    lame_stable_neo_hookean,
    voxel_spring_stiffness,
)
from ss_taichi.physics.softbody_params import SoftBodyParams

__all__ = ["actuation_scales", "spring_forces", "fem_forces", "internal_forces", "spring_energy",
           "fem_energy", "voxel_spring_stiffness", "hex_stiffness", "stable_neo_hookean_pk1",
           "lame_stable_neo_hookean"]


def actuation_scales(params: SoftBodyParams, t: float) -> np.ndarray:
    """``(4,)`` rest-size scale of materials 1..4 at time t (VoxCad TempFact, reference §1.4)."""
    return np.array([max(1.0 + m.amplitude * math.sin(2 * math.pi * m.frequency * t + m.phase), params.min_scale)
                     for m in params.materials])


def spring_forces(lay: RobotLayout, x: np.ndarray, v: np.ndarray, scales: np.ndarray, elastic: bool = True) -> np.ndarray:
    """``(N, 3)`` spring (and dashpot) forces; ``elastic=False`` keeps the dashpots only (FEM)."""
    i, j = lay.springs[:, 0], lay.springs[:, 1]
    d = x[j] - x[i]
    length = np.linalg.norm(d, axis=1)
    n = d / length[:, None]
    rest = lay.spring_f[:, SF_L0] * (lay.spring_f[:, SF_W:SF_W + 4] @ scales)
    mag = lay.spring_f[:, SF_C] * np.einsum("ij,ij->i", v[j] - v[i], n)
    if elastic:
        mag = mag + lay.spring_f[:, SF_K] * (length - rest)
    f = mag[:, None] * n
    out = np.zeros_like(x)
    np.add.at(out, i, f)
    np.add.at(out, j, -f)
    return out


def stable_neo_hookean_pk1(F: np.ndarray, mu: float, lam: float, alpha: float) -> np.ndarray:
    """First Piola–Kirchhoff stress of the stable neo-Hookean energy (Smith et al. 2018)."""
    ic = float(np.sum(F * F))
    J = float(np.linalg.det(F))
    cof = np.stack([np.cross(F[:, 1], F[:, 2]), np.cross(F[:, 2], F[:, 0]), np.cross(F[:, 0], F[:, 1])], axis=1)
    return mu * (1.0 - 1.0 / (ic + 1.0)) * F + lam * (J - alpha) * cof


def fem_forces(lay: RobotLayout, x: np.ndarray, scales: np.ndarray, voxel_size: float) -> np.ndarray:
    """``(N, 3)`` elastic forces of the hexahedral stable neo-Hookean elements (2×2×2 Gauss)."""
    G = gauss_gradients()
    out = np.zeros_like(x)
    for e in range(lay.elem_nodes.shape[0]):
        nodes = lay.elem_nodes[e]
        mu, lam, alpha = lay.elem_f[e, EF_MU], lay.elem_f[e, EF_LAM], lay.elem_f[e, EF_ALPHA]
        s = scales[int(lay.elem_f[e, EF_MAT]) - 1]
        h = voxel_size * s
        xe = x[nodes]
        for q in range(8):
            F = xe.T @ G[q] / h
            P = stable_neo_hookean_pk1(F, mu, lam, alpha)
            out[nodes] -= 0.125 * h * h * (G[q] @ P.T)
    return out


def internal_forces(lay: RobotLayout, model: str, x, v, scales, voxel_size: float) -> np.ndarray:
    """Total internal force (elastic + dashpots) of one robot, ``(N, 3)``."""
    f = spring_forces(lay, x, v, scales, elastic=(model == "mass-spring"))
    if model == "fem":
        f = f + fem_forces(lay, x, scales, voxel_size)
    return f


def spring_energy(lay: RobotLayout, x: np.ndarray, scales: np.ndarray) -> float:
    """Elastic energy Σ ½K(l − l_rest)² of the springs, in J."""
    d = x[lay.springs[:, 1]] - x[lay.springs[:, 0]]
    length = np.linalg.norm(d, axis=1)
    rest = lay.spring_f[:, SF_L0] * (lay.spring_f[:, SF_W:SF_W + 4] @ scales)
    return float(0.5 * np.sum(lay.spring_f[:, SF_K] * (length - rest) ** 2))


def fem_energy(lay: RobotLayout, x: np.ndarray, scales: np.ndarray, voxel_size: float) -> float:
    """Elastic energy of the elements (zero at the rest shape), in J."""
    G = gauss_gradients()
    total = 0.0
    for e in range(lay.elem_nodes.shape[0]):
        mu, lam, alpha = lay.elem_f[e, EF_MU], lay.elem_f[e, EF_LAM], lay.elem_f[e, EF_ALPHA]
        h = voxel_size * scales[int(lay.elem_f[e, EF_MAT]) - 1]
        xe = x[lay.elem_nodes[e]]
        psi0 = 0.5 * lam * (1 - alpha) ** 2 - 0.5 * mu * math.log(4.0)
        for q in range(8):
            F = xe.T @ G[q] / h
            ic = float(np.sum(F * F))
            psi = 0.5 * mu * (ic - 3) + 0.5 * lam * (np.linalg.det(F) - alpha) ** 2 - 0.5 * mu * math.log(ic + 1)
            total += 0.125 * h ** 3 * (psi - psi0)
    return total
