"""Pack a batch of voxel robots into flat node / spring / element arrays, and the element-stiffness maths (NumPy only).

Layout (reference §8.5: "the whole population is simulated in one particle system"): every robot
``b`` owns a contiguous slice of each flat array, given by ``robot_i[b]``. Node ``n`` is a voxel
corner shared by all filled voxels that touch it; nodes of one robot are ordered by lattice
index (x fastest, then y, then z). Springs are the merged node pairs of the 28 corner pairs of
each voxel (12 edges, 12 face diagonals, 4 body diagonals); elements are the voxels (x fastest,
then y, then z). Springs are sorted by (first node, second node). One kernel thread owns one
robot's slices, so the kernels need no atomics and are bit-deterministic on every thread count.

The packer takes plain ``(nx, ny, nz)`` material grids (ids 0..4, :func:`material_grid` checks the shape and the
ids); whether a grid is a valid robot (one 6-connected body) is the soft-robot domain's check
(:func:`ss_taichi.softbody.robot.check_robot`). The per-voxel stiffness maths (spring constants, trilinear-hex
Gauss gradients, stable neo-Hookean Lamé parameters, the ``(24, 24)`` element stiffness matrices and their largest
eigenvalue, which bounds the time step) lives here too; the NumPy test oracle (``tests/softbody_reference.py``)
uses the same functions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ss_taichi.physics.softbody_params import SoftBodyParams

__all__ = ["PackedBatch", "RobotLayout", "pack_batch", "layout_robot", "material_grid", "CORNERS", "PAIRS",
           "PAIR_KIND", "gauss_gradients", "lame_stable_neo_hookean", "spring_constants",
           "voxel_spring_stiffness", "hex_stiffness", "element_eigen_bound", "time_step"]

#: Corner a of a voxel has offset (a & 1, a >> 1 & 1, a >> 2 & 1).
CORNERS = np.array([[a & 1, (a >> 1) & 1, (a >> 2) & 1] for a in range(8)], dtype=np.int64)
#: The 28 corner pairs (a < b) of one voxel.
PAIRS = np.array([(a, b) for a in range(8) for b in range(a + 1, 8)], dtype=np.int64)
#: 1 edge, 2 face diagonal, 3 body diagonal.
PAIR_KIND = np.array([bin(a ^ b).count("1") for a, b in PAIRS], dtype=np.int64)

# robot_i columns
RI_N0, RI_N1, RI_S0, RI_S1, RI_E0, RI_E1, RI_STEPS, RI_SPS = range(8)
# node_f columns
NF_M, NF_INVM, NF_KC, NF_CC, NF_CG = range(5)
# spr_f columns: K, c, l0, w1..w4, padding
SF_K, SF_C, SF_L0, SF_W = 0, 1, 2, 3
# elem_f columns: mu, lambda, alpha, material id
EF_MU, EF_LAM, EF_ALPHA, EF_MAT = range(4)


def spring_constants(params: SoftBodyParams) -> np.ndarray:
    """Per-voxel spring constants (edge, face, body) in units of E·L, before sharing.

    With β = ``body_diagonal_share`` the constants are (0.4+0.4β, 0.4−0.4β, 0.3β); a voxel owns
    1/4 of each edge spring, 1/2 of each face-diagonal spring and all of its body diagonals, which
    gives the isotropic stiffness tensor C11 = 1.2E, C12 = C44 = 0.4E, i.e. Young's modulus E and
    ν = 1/4 (docs/softbody.md §3).
    """
    beta = params.body_diagonal_share
    return np.array([0.4 + 0.4 * beta, 0.4 - 0.4 * beta, 0.3 * beta])


def _pair_share(params: SoftBodyParams) -> np.ndarray:
    """(28,) stiffness of each voxel pair in units of E·L (constant × ownership share)."""
    const = spring_constants(params)
    share = np.array([0.0, 0.25, 0.5, 1.0])
    return const[PAIR_KIND - 1] * share[PAIR_KIND]


@lru_cache(maxsize=4)
def gauss_gradients() -> np.ndarray:
    """``(8, 8, 3)`` ∂N_a/∂ξ at the 2×2×2 Gauss points q of the unit cube (trilinear hex)."""
    g = 0.5 - 0.5 / math.sqrt(3.0)
    pts = np.array([[g if c == 0 else 1 - g for c in corner] for corner in CORNERS])
    out = np.zeros((8, 8, 3))
    for q in range(8):
        xi = pts[q]
        for a in range(8):
            c = CORNERS[a]
            f = [xi[k] if c[k] else 1 - xi[k] for k in range(3)]
            d = [1.0 if c[k] else -1.0 for k in range(3)]
            out[q, a] = [d[0] * f[1] * f[2], f[0] * d[1] * f[2], f[0] * f[1] * d[2]]
    return out


def lame_stable_neo_hookean(youngs: float, poisson: float) -> tuple[float, float, float]:
    """(μ, λ, α) of the stable neo-Hookean energy (Smith, de Goes & Kim 2018) whose linearisation
    is isotropic linear elasticity with (E, ν):

        Ψ = μ/2 (I_C − 3) + λ/2 (J − α)² − μ/2 log(I_C + 1),
        μ = 4/3 μ_L, λ = λ_L + 5/6 μ_L, α = 1 + 3μ/(4λ).
    """
    mu_l = youngs / (2 * (1 + poisson))
    lam_l = youngs * poisson / ((1 + poisson) * (1 - 2 * poisson))
    mu = 4.0 / 3.0 * mu_l
    lam = lam_l + 5.0 / 6.0 * mu_l
    return mu, lam, 1.0 + 0.75 * mu / lam


def voxel_spring_stiffness(beta: float) -> np.ndarray:
    """``(24, 24)`` stiffness matrix of one voxel's 28 springs for E = 1, L = 1 (own shares).

    Args:
        beta: ``body_diagonal_share`` β (see :func:`spring_constants`).

    Returns:
        ``(24, 24)`` float64, rows and columns ``3·corner + axis`` (corners as in :data:`CORNERS`).
    """
    params = SoftBodyParams(body_diagonal_share=beta)
    const = spring_constants(params)
    share = np.array([0.0, 0.25, 0.5, 1.0])
    K = np.zeros((24, 24))
    for (a, b), kind in zip(PAIRS, PAIR_KIND):
        k = const[kind - 1] * share[kind]
        d = (CORNERS[b] - CORNERS[a]).astype(float)
        n = d / np.linalg.norm(d)
        blk = k * np.outer(n, n)
        for p, q, sgn in ((a, a, 1), (b, b, 1), (a, b, -1), (b, a, -1)):
            K[3 * p:3 * p + 3, 3 * q:3 * q + 3] += sgn * blk
    return K


def hex_stiffness(youngs: float, poisson: float) -> np.ndarray:
    """``(24, 24)`` linearised stiffness of one hexahedral voxel (L = 1, 2×2×2 Gauss points).

    Args:
        youngs: Young's modulus E (Pa, or 1 for the unitless bound).
        poisson: Poisson's ratio ν.

    Returns:
        ``(24, 24)`` float64, rows and columns ``3·corner + axis`` (corners as in :data:`CORNERS`).
    """
    mu_l = youngs / (2 * (1 + poisson))
    lam_l = youngs * poisson / ((1 + poisson) * (1 - 2 * poisson))
    eye = np.eye(3)
    C = (lam_l * np.einsum("ij,kl->ijkl", eye, eye)
         + mu_l * (np.einsum("ik,jl->ijkl", eye, eye) + np.einsum("il,jk->ijkl", eye, eye)))
    G = gauss_gradients()
    K = 0.125 * np.einsum("qak,ikjl,qbl->aibj", G, C, G).reshape(24, 24)
    return K


@lru_cache(maxsize=64)
def _element_eigen_bound_cached(model: str, beta: float, poisson: float) -> float:
    if model == "mass-spring":
        k = voxel_spring_stiffness(beta)
    else:
        k = hex_stiffness(1.0, poisson)
    return float(np.linalg.eigvalsh(k).max())


def element_eigen_bound(model: str, params: SoftBodyParams, material_id: int) -> float:
    """λ_max of one voxel's stiffness matrix for E = 1, L = 1 (unitless).

    By the element eigenvalue theorem, ω_max² of the assembled lattice is at most
    ``max_e λ_max(K_e) / m_corner`` with the lumped corner mass ρL³/8.
    """
    mat = params.materials[material_id - 1]
    return _element_eigen_bound_cached(model, float(params.body_diagonal_share), float(mat.poisson_ratio))


def time_step(model: str, params: SoftBodyParams, material_ids) -> tuple[float, int, int]:
    """Time step from the stability limit of the stiffest material present.

    ω_max² ≤ max_m 8·λ̂_m·E_m/(ρ_m L²) + 2·contact_stiffness·max E/(min ρ·L²) (element bound plus the
    floor penalty); the damped symplectic-Euler limit is dt* = 2/ω·(√(1+ζ²) − ζ) with the bond
    damping ratio ζ = bond_damping/2; dt = dt_safety·dt*, then shortened so that an integer number
    of steps fits one sample interval (samples fall exactly on the 1/sample_rate marks).

    Returns:
        (dt in s, steps per sample, steps per episode).
    """
    ids = sorted({int(m) for m in material_ids if int(m) > 0})
    L = params.voxel_size
    omega2 = 0.0
    e_max, rho_min = 0.0, math.inf
    for m in ids:
        mat = params.materials[m - 1]
        omega2 = max(omega2, 8.0 * element_eigen_bound(model, params, m) * mat.youngs_modulus / (mat.density * L * L))
        e_max = max(e_max, mat.youngs_modulus)
        rho_min = min(rho_min, mat.density)
    omega2 += 2.0 * params.contact_stiffness * e_max / (rho_min * L * L)
    omega = math.sqrt(omega2)
    zeta = 0.5 * params.bond_damping
    dt_star = 2.0 / omega * (math.sqrt(1.0 + zeta * zeta) - zeta)
    dt_raw = params.dt_safety * dt_star
    interval = 1.0 / params.sample_rate
    sps = max(1, math.ceil(interval / dt_raw - 1e-9))
    dt = interval / sps
    n_steps = max(1, math.ceil(params.duration / dt - 1e-6))
    return dt, sps, n_steps


@dataclass(frozen=True)
class RobotLayout:
    """Per-robot arrays before batching (local indices).

    Attributes:
        lattice: ``(N, 3)`` int lattice coordinates of the nodes.
        rest: ``(N, 3)`` rest positions in m (lowest node at z = drop_height).
        node_f: ``(N, 5)`` mass, 1/mass, contact stiffness, contact damping, global damping.
        voxels: ``(V, 3)`` lattice coordinates of the filled voxels (x fastest, then y, then z).
        materials: ``(V,)`` material id of each voxel.
        elem_nodes: ``(V, 8)`` node index of each corner.
        springs: ``(M, 2)`` node pair (i < j) of each merged spring.
        spring_f: ``(M, 8)`` stiffness K (N/m), dashpot c (N·s/m), rest length (m), stiffness share
            of materials 1..4, padding.
        elem_f: ``(V, 4)`` μ, λ, α of the stable neo-Hookean energy, material id.
    """

    lattice: np.ndarray
    rest: np.ndarray
    node_f: np.ndarray
    voxels: np.ndarray
    materials: np.ndarray
    elem_nodes: np.ndarray
    springs: np.ndarray
    spring_f: np.ndarray
    elem_f: np.ndarray

    @property
    def mass(self) -> np.ndarray:
        return self.node_f[:, NF_M]


def material_grid(materials) -> np.ndarray:
    """Check the shape and the ids of a material grid; return it as a C-contiguous int8 array.

    Only what the packer needs (plain NumPy): a 3-D lattice, integer ids 0..4 (integral floats are accepted), at
    least one filled voxel. Connectivity is not checked here (a robot's validity is the domain's
    :func:`ss_taichi.softbody.robot.check_robot`).

    Args:
        materials: ``(nx, ny, nz)`` material ids indexed ``[x, y, z]`` (0 empty, 1..4 materials).

    Returns:
        ``(nx, ny, nz)`` int8.

    Raises:
        ValueError: wrong dimensionality, a non-integer or out-of-range id, or no filled voxel.
    """
    arr = np.asarray(materials)
    if arr.ndim != 3 or min(arr.shape) < 1:
        raise ValueError("expected a 3-D material lattice [nx, ny, nz] with every size >= 1, "
                         f"got shape {list(arr.shape)}")
    if arr.dtype.kind not in "iub":
        if not (arr.dtype.kind == "f" and np.all(np.isfinite(arr)) and np.all(arr == np.round(arr))):
            raise ValueError(f"expected integer material ids 0-4, got dtype {arr.dtype}")
        arr = arr.astype(np.int64)
    bad = (arr < 0) | (arr > 4)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"unknown material {int(arr[idx])} at voxel (x, y, z) = {idx}; expected 0 (empty) or 1-4")
    if not (arr > 0).any():
        raise ValueError("empty robot: no voxel is filled (ids 1-4)")
    return np.ascontiguousarray(arr, dtype=np.int8)


def layout_robot(materials: np.ndarray, params: SoftBodyParams) -> RobotLayout:
    """Build nodes, springs and elements of one robot (vectorised NumPy)."""
    mats = np.asarray(materials)
    nx, ny, nz = mats.shape
    lin = np.flatnonzero(mats.transpose(2, 1, 0).ravel())
    vox = np.stack([lin % nx, (lin // nx) % ny, lin // (nx * ny)], axis=1).astype(np.int64)
    vmat = mats[vox[:, 0], vox[:, 1], vox[:, 2]].astype(np.int64)
    corners = vox[:, None, :] + CORNERS[None, :, :]                     # (V, 8, 3)
    keys = (corners[..., 2] * (ny + 1) + corners[..., 1]) * (nx + 1) + corners[..., 0]
    node_keys, inverse = np.unique(keys.ravel(), return_inverse=True)
    elem_nodes = inverse.reshape(-1, 8)
    n_nodes = node_keys.size
    lattice = np.stack([node_keys % (nx + 1), (node_keys // (nx + 1)) % (ny + 1),
                        node_keys // ((nx + 1) * (ny + 1))], axis=1)
    L = params.voxel_size
    rest = lattice.astype(np.float64) * L
    rest[:, 2] += params.drop_height - rest[:, 2].min()

    table_e = np.array([0.0] + [m.youngs_modulus for m in params.materials])
    table_rho = np.array([0.0] + [m.density for m in params.materials])
    e_v = table_e[vmat]
    m_v = table_rho[vmat] * L ** 3
    mass = np.zeros(n_nodes)
    k_ref = np.zeros(n_nodes)
    np.add.at(mass, elem_nodes.ravel(), np.repeat(m_v / 8.0, 8))
    np.add.at(k_ref, elem_nodes.ravel(), np.repeat(e_v * L / 8.0, 8))
    k_contact = 2.0 * params.contact_stiffness * k_ref
    node_f = np.stack([mass, 1.0 / mass, k_contact,
                       params.collision_damping * 2.0 * np.sqrt(mass * k_contact),
                       params.global_damping * 2.0 * np.sqrt(mass * k_ref)], axis=1)

    # Springs: 28 pairs per voxel, merged by node pair.
    share = _pair_share(params)                                           # (28,)
    ni = elem_nodes[:, PAIRS[:, 0]]
    nj = elem_nodes[:, PAIRS[:, 1]]
    lo, hi = np.minimum(ni, nj).ravel(), np.maximum(ni, nj).ravel()
    k_vp = (e_v[:, None] * L * share[None, :]).ravel()                    # (V*28,)
    mat_vp = np.repeat(vmat, 28)
    pair_keys, s_inv = np.unique(lo * n_nodes + hi, return_inverse=True)
    n_springs = pair_keys.size
    k_mat = np.zeros((n_springs, 4))
    np.add.at(k_mat, (s_inv, mat_vp - 1), k_vp)
    k_tot = k_mat.sum(axis=1)
    springs = np.stack([pair_keys // n_nodes, pair_keys % n_nodes], axis=1)
    kind = np.zeros(n_springs, dtype=np.int64)
    kind[s_inv] = np.tile(PAIR_KIND, vox.shape[0])
    l0 = L * np.sqrt(kind.astype(np.float64))
    mi, mj = mass[springs[:, 0]], mass[springs[:, 1]]
    c = 0.5 * params.bond_damping * 2.0 * np.sqrt(k_tot * mi * mj / (mi + mj))
    # 8 columns (the last is padding) so that rows are 32-byte aligned
    spring_f = np.concatenate([k_tot[:, None], c[:, None], l0[:, None], k_mat / k_tot[:, None],
                               np.zeros((n_springs, 1))], axis=1)

    elem_f = np.zeros((vox.shape[0], 4))
    for m in range(1, 5):
        sel = vmat == m
        if sel.any():
            mat = params.materials[m - 1]
            elem_f[sel, :3] = lame_stable_neo_hookean(mat.youngs_modulus, mat.poisson_ratio)
            elem_f[sel, 3] = m
    return RobotLayout(lattice=lattice, rest=rest, node_f=node_f, voxels=vox, materials=vmat,
                       elem_nodes=elem_nodes, springs=springs, spring_f=spring_f, elem_f=elem_f)


@dataclass
class PackedBatch:
    """Flat arrays of a batch, global indices (int32 / float32, ready for the kernels).

    Attributes:
        layouts: the per-robot :class:`RobotLayout` objects.
        robot_i: ``(B, 8)`` node, spring and element ranges, steps, steps per sample.
        dt: ``(B,)`` time step of each robot in s.
        node_f, x, v, f_ext: ``(N, 5)``, ``(N, 3)``, ``(N, 3)``, ``(N, 3)``.
        spr_i, spr_f: ``(M, 2)``, ``(M, 8)``.
        spr_start: ``(N+1,)`` first spring of each node (springs are sorted by first node).
        elem_n, elem_f: ``(E, 8)``, ``(E, 4)``.
    """

    layouts: list
    robot_i: np.ndarray
    dt: np.ndarray
    node_f: np.ndarray
    x: np.ndarray
    v: np.ndarray
    f_ext: np.ndarray
    spr_i: np.ndarray
    spr_f: np.ndarray
    spr_start: np.ndarray
    elem_n: np.ndarray
    elem_f: np.ndarray

    @property
    def n_nodes(self) -> int:
        return self.x.shape[0]


def pack_batch(robots, params: SoftBodyParams, model: str, *, initial_velocity=None,
               node_forces=None, positions=None) -> PackedBatch:
    """Pack checked material arrays into one :class:`PackedBatch`.

    Args:
        robots: sequence of ``(nx, ny, nz)`` int material arrays (already validated).
        params: physical parameters.
        model: ``mass-spring`` or ``fem`` (only the time step depends on it).
        initial_velocity: optional ``(B, 3)`` rigid initial velocity of each robot (m/s).
        node_forces: optional list of ``(N_b, 3)`` constant external node forces (N) or None.
        positions: optional list of ``(N_b, 3)`` initial node positions (m) or None.
    """
    layouts = [r if isinstance(r, RobotLayout) else layout_robot(r, params) for r in robots]
    nb = len(layouts)
    robot_i = np.zeros((nb, 8), dtype=np.int64)
    dts = np.zeros(nb)
    n_off = s_off = e_off = 0
    parts = {k: [] for k in ("node_f", "x", "v", "f", "spr_i", "spr_f", "elem_n", "elem_f")}
    for b, lay in enumerate(layouts):
        n, m, e = lay.rest.shape[0], lay.springs.shape[0], lay.elem_nodes.shape[0]
        dt, sps, steps = time_step(model, params, lay.materials)
        robot_i[b] = [n_off, n_off + n, s_off, s_off + m, e_off, e_off + e, steps, sps]
        dts[b] = dt
        parts["node_f"].append(lay.node_f)
        x0 = lay.rest if positions is None or positions[b] is None else np.asarray(positions[b], dtype=np.float64)
        parts["x"].append(x0)
        vel = np.zeros((n, 3))
        if initial_velocity is not None:
            vel[:] = np.asarray(initial_velocity, dtype=np.float64)[b]
        parts["v"].append(vel)
        fe = np.zeros((n, 3))
        if node_forces is not None and node_forces[b] is not None:
            fe[:] = node_forces[b]
        parts["f"].append(fe)
        parts["spr_i"].append(lay.springs + n_off)
        parts["spr_f"].append(lay.spring_f)
        parts["elem_n"].append(lay.elem_nodes + n_off)
        parts["elem_f"].append(lay.elem_f)
        n_off, s_off, e_off = n_off + n, s_off + m, e_off + e
    cat = {k: np.concatenate(v) for k, v in parts.items()}
    spr_start = np.searchsorted(cat["spr_i"][:, 0], np.arange(n_off + 1), side="left")
    f32, i32 = np.float32, np.int32
    return PackedBatch(
        layouts=layouts, robot_i=robot_i.astype(i32), dt=dts,
        node_f=cat["node_f"].astype(f32), x=cat["x"].astype(f32), v=cat["v"].astype(f32),
        f_ext=cat["f"].astype(f32),
        spr_i=cat["spr_i"].astype(i32), spr_f=cat["spr_f"].astype(f32), spr_start=spr_start.astype(i32),
        elem_n=cat["elem_n"].astype(i32), elem_f=cat["elem_f"].astype(f32),
    )
