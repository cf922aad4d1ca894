"""Physical and numerical parameters of the voxel soft-body simulator (frozen, validated dataclasses).

:class:`SoftBodyParams` (with its :class:`MaterialParams` palette) is what the packer
(:mod:`ss_taichi.physics.softbody_packing`) and the simulator (:mod:`ss_taichi.physics.softbody`) read; it
holds no robot (a robot is a plain ``(nx, ny, nz)`` material grid).

Defaults follow the thesis (Gravina 2019, §4.2.1 and Table A.5: gravity −27.6 m/s², 0.4 s, 40 Hz
actuation, 100 Hz trajectory sampling) and, where the thesis is silent, the VoxCad 2014 /
Methenitis et al. 2015 settings collected in ``shared/reference/softbody-domain.md`` (§1–§2):
1 mm voxels, density 1e6 kg/m³, E = 1e7 Pa (soft, active) and 5e7 Pa (stiff), ν = 0.35,
μs = 1, μd = 0.5, TempAmp 39 / TempBase 25 with CTE ±0.01 → ±14 % linear strain, bond damping 1,
collision damping 0.8, global ("slow") damping 0.001. Every modelling decision the thesis leaves
open is a field here and is described in ``docs/softbody.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

__all__ = ["MaterialParams", "SoftBodyParams", "MODELS", "default_materials"]

#: Simulation models understood by :class:`ss_taichi.physics.softbody.SoftBodySimulator`.
MODELS = ("mass-spring", "fem")


@dataclass(frozen=True)
class MaterialParams:
    """One material of the palette (thesis §4.2.1; reference §2.2 by name, not by id).

    Attributes:
        name: human-readable name.
        youngs_modulus: E in Pa.
        poisson_ratio: ν (used by ``fem``; ``mass-spring`` is a central-force lattice and is
            always ν = 1/4, the Cauchy relation, see docs/softbody.md §3).
        density: ρ in kg/m³.
        amplitude: linear-strain amplitude of the actuation (0 for passive materials).
        frequency: actuation frequency in Hz.
        phase: actuation phase in radians; the rest size of an active voxel is
            ``L · (1 + amplitude · sin(2π·frequency·t + phase))`` (VoxCad TempFact, reference §1.4),
            clamped below at ``min_scale``.
        color: RGB in [0, 1] for plots.
    """

    name: str
    youngs_modulus: float
    poisson_ratio: float = 0.35
    density: float = 1e6
    amplitude: float = 0.0
    frequency: float = 40.0
    phase: float = 0.0
    color: tuple[float, float, float] = (0.5, 0.5, 0.5)


def default_materials() -> tuple[MaterialParams, ...]:
    """The thesis palette, indexed by material id − 1 (id 0 is empty).

    1 passive soft (cyan), 2 passive stiff "bone" (blue), 3 active (green), 4 active in
    counter-phase (red). Green uses CTE −0.01 in VoxCad, red +0.01: with the sine at phase 0 for
    green, red has phase π (thesis §4.2.1: "a counter-phase signal actuates the red voxels").
    """
    return (
        MaterialParams("passive_soft", 1e7, color=(0.0, 1.0, 1.0)),
        MaterialParams("passive_stiff", 5e7, color=(0.0, 0.0, 1.0)),
        MaterialParams("active", 1e7, amplitude=0.14, phase=0.0, color=(0.0, 0.8, 0.0)),
        MaterialParams("active_counter_phase", 1e7, amplitude=0.14, phase=math.pi, color=(1.0, 0.0, 0.0)),
    )


@dataclass(frozen=True)
class SoftBodyParams:
    """All physical and numerical parameters of a soft-body episode.

    Attributes:
        voxel_size: voxel edge L in m (reference §2.4, Methenitis ``Lattice_Dim`` 0.001).
        materials: the four materials, ids 1..4 (see :func:`default_materials`).
        gravity: z-acceleration in m/s² (thesis Table A.5: −27.6).
        duration: simulated time in s (thesis Table A.5: 0.4).
        sample_rate: centre-of-mass sampling rate in Hz (thesis §4.2.3 / reference §5: 100).
        mu_static: static friction coefficient (reference §1.5: 1).
        mu_dynamic: dynamic friction coefficient (reference §1.5: 0.5).
        dt_safety: fraction of the explicit stability limit used as time step (see
            :meth:`ss_taichi.physics.softbody.SoftBodySimulator.time_step`).
        bond_damping: VoxCad ``BondDampingZ``; each node pair of a voxel carries an axial dashpot
            ``c = 0.5 · bond_damping · 2·√(k·m_red)`` (reference §1.6).
        global_damping: VoxCad ``SlowDampingZ``; per node ``−global_damping · 2·√(m·k_ref) · v``
            with ``k_ref = Σ_voxels E·L/8`` (reference §1.6, Methenitis value 0.001).
        collision_damping: VoxCad ``ColDampingZ``; per node ``−ζ·2·√(m·k_contact)·v_z`` while in
            contact (reference §1.5/§1.6: 0.8).
        contact_stiffness: floor penalty factor; a node touching the floor gets
            ``k = contact_stiffness · Σ_voxels E·L/4`` (a flat bottom layer gets E·L per voxel, as in
            VoxCad's ``k = E·L``, reference §1.5).
        body_diagonal_share: mass-spring only: share β ∈ [0, 1] of the shear stiffness carried by
            body diagonals; edge, face and body spring constants are (0.4+0.4β, 0.4−0.4β, 0.3β)·E·L
            per voxel, which makes the lattice isotropic with Young's modulus E (docs §3).
        min_scale: lower clamp of the actuation scale factor (VoxCad clamps TempFact at 0.1).
        drop_height: initial clearance of the lowest voxel face above the floor, in m.
    """

    voxel_size: float = 1e-3
    materials: tuple[MaterialParams, ...] = field(default_factory=default_materials)
    gravity: float = -27.6
    duration: float = 0.4
    sample_rate: float = 100.0
    mu_static: float = 1.0
    mu_dynamic: float = 0.5
    dt_safety: float = 0.5
    bond_damping: float = 1.0
    global_damping: float = 0.001
    collision_damping: float = 0.8
    contact_stiffness: float = 1.0
    body_diagonal_share: float = 0.5
    min_scale: float = 0.1
    drop_height: float = 0.0

    def __post_init__(self) -> None:
        def positive(name: str) -> None:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"SoftBodyParams.{name} must be a finite number > 0, got {value!r}")

        def non_negative(name: str) -> None:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"SoftBodyParams.{name} must be a finite number >= 0, got {value!r}")

        for name in ("voxel_size", "duration", "sample_rate", "contact_stiffness"):
            positive(name)
        for name in ("mu_static", "mu_dynamic", "bond_damping", "global_damping", "collision_damping",
                     "drop_height"):
            non_negative(name)
        if not math.isfinite(self.gravity):
            raise ValueError(f"SoftBodyParams.gravity must be finite, got {self.gravity!r}")
        if not 0 < self.dt_safety <= 1:
            raise ValueError(f"SoftBodyParams.dt_safety must be in (0, 1], got {self.dt_safety!r}")
        if self.mu_dynamic > self.mu_static:
            raise ValueError(f"SoftBodyParams.mu_dynamic ({self.mu_dynamic}) must not exceed mu_static ({self.mu_static})")
        if not 0 <= self.body_diagonal_share <= 1:
            raise ValueError(f"SoftBodyParams.body_diagonal_share must be in [0, 1], got {self.body_diagonal_share!r}")
        if not 0 < self.min_scale < 1:
            raise ValueError(f"SoftBodyParams.min_scale must be in (0, 1), got {self.min_scale!r}")
        if len(self.materials) != 4:
            raise ValueError(f"SoftBodyParams.materials must hold exactly 4 materials (ids 1..4), got {len(self.materials)}")
        for i, mat in enumerate(self.materials, start=1):
            if not isinstance(mat, MaterialParams):
                raise ValueError(f"SoftBodyParams.materials[{i}] must be a MaterialParams")
            for name in ("youngs_modulus", "density", "frequency"):
                value = getattr(mat, name)
                if not (math.isfinite(value) and value > 0):
                    raise ValueError(f"material {i} ({mat.name}): {name} must be > 0, got {value!r}")
            if not -1 < mat.poisson_ratio < 0.5:
                raise ValueError(f"material {i} ({mat.name}): poisson_ratio must be in (-1, 0.5), got {mat.poisson_ratio!r}")
            if not (math.isfinite(mat.amplitude) and 0 <= mat.amplitude < 1):
                raise ValueError(f"material {i} ({mat.name}): amplitude must be in [0, 1), got {mat.amplitude!r}")
            if not math.isfinite(mat.phase):
                raise ValueError(f"material {i} ({mat.name}): phase must be finite, got {mat.phase!r}")

    @property
    def n_samples(self) -> int:
        """Trajectory samples per episode: the initial state plus one per sample interval."""
        return int(math.floor(self.duration * self.sample_rate + 1e-9)) + 1

    def with_(self, **changes) -> SoftBodyParams:
        """A copy with some fields replaced (validated again)."""
        return replace(self, **changes)

    def with_material(self, material_id: int, **changes) -> SoftBodyParams:
        """A copy with fields of material ``material_id`` (1..4) replaced."""
        mats = list(self.materials)
        mats[material_id - 1] = replace(mats[material_id - 1], **changes)
        return replace(self, materials=tuple(mats))

    def to_dict(self) -> dict:
        """A JSON-friendly dict of every field (materials as a list of dicts)."""
        out = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "materials":
                value = [{g.name: getattr(m, g.name) for g in fields(m)} for m in value]
            out[f.name] = value
        return out
