"""Validation of the voxel soft-body simulator against analytic values (issue 5), both models.

Each test compares with a closed-form value (free fall, μd·g deceleration, E and ν of a bar,
commanded actuation strain) or with the NumPy reference in ``tests/softbody_reference.py``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import softbody_reference as ref
from conftest import FULL

from ss_taichi.physics.softbody_packing import element_eigen_bound, layout_robot, time_step
from ss_taichi.physics.softbody_params import SoftBodyParams
from ss_taichi.softbody.robot import random_robot

MODELS = ("mass-spring", "fem")
L = 1e-3


def _sim(model, **changes):
    from ss_taichi.physics.softbody import SoftBodySimulator

    return SoftBodySimulator(model, SoftBodyParams(**changes))


def _block(shape, material=1):
    return np.full(shape, material, dtype=np.int8)


# ------------------------------------------------------------------------------------------------
# kernels against the NumPy reference
@pytest.mark.parametrize("model", MODELS)
def test_internal_forces_match_numpy_reference(taichi_cpu, model, rng):
    robot = np.array(random_robot(rng, (3, 3, 2), fill=0.9))
    robot[robot > 0] = rng.integers(1, 5, size=int((robot > 0).sum()))
    sim = _sim(model)
    lay = sim.layout(robot)
    x = lay.rest + rng.normal(0.0, 0.05 * L, lay.rest.shape)
    v = rng.normal(0.0, 0.02, lay.rest.shape)
    t = 0.0031   # actuation scales far from 1
    got = sim.internal_forces([robot], [x], [v], t=t)[0]
    want = ref.internal_forces(lay, model, x, v, ref.actuation_scales(sim.params, t), L)
    scale = np.abs(want).max()
    assert scale > 1e-3
    np.testing.assert_allclose(got, want, atol=2e-5 * scale)


@pytest.mark.parametrize("model", MODELS)
def test_rest_shape_has_zero_force_and_rigid_motion_is_free(taichi_cpu, model):
    robot = _block((2, 2, 2), 2)
    robot[0, 0, 0] = 1
    sim = _sim(model)
    lay = sim.layout(robot)
    c = math.cos(0.7)
    s = math.sin(0.7)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    x = lay.rest @ rot.T + 0.01
    f = sim.internal_forces([robot], [x])[0]
    stiff = sim.internal_forces([robot], [lay.rest * 1.01])[0]
    assert np.abs(f).max() < 1e-4 * np.abs(stiff).max()


def test_stable_neo_hookean_linearises_to_e_and_nu():
    mu, lam, alpha = ref.lame_stable_neo_hookean(1e7, 0.35)
    eps = 1e-6
    F = np.eye(3)
    F[0, 0] += eps
    P = ref.stable_neo_hookean_pk1(F, mu, lam, alpha)
    lam_l = 1e7 * 0.35 / (1.35 * 0.3)
    mu_l = 1e7 / 2.7
    assert P[0, 0] / eps == pytest.approx(lam_l + 2 * mu_l, rel=1e-4)
    assert P[1, 1] / eps == pytest.approx(lam_l, rel=1e-4)


# ------------------------------------------------------------------------------------------------
# time step
@pytest.mark.parametrize("model", MODELS)
def test_time_step_is_below_the_assembled_stability_limit(model):
    params = SoftBodyParams()
    robot = _block((3, 2, 2), 2)
    robot[0] = 1
    lay = layout_robot(robot, params)
    n = lay.rest.shape[0]
    # assembled stiffness by central differences of the NumPy reference forces
    scales = np.ones(4)
    K = np.zeros((3 * n, 3 * n))
    h = 1e-9
    zero_v = np.zeros_like(lay.rest)
    for k in range(3 * n):
        dx = np.zeros(3 * n)
        dx[k] = h
        fp = ref.internal_forces(lay, model, lay.rest + dx.reshape(n, 3), zero_v, scales, L)
        fm = ref.internal_forces(lay, model, lay.rest - dx.reshape(n, 3), zero_v, scales, L)
        K[:, k] = -(fp - fm).ravel() / (2 * h)
    minv = np.repeat(1.0 / lay.mass, 3)
    omega = math.sqrt(np.linalg.eigvals(minv[:, None] * K).real.max())
    dt, sps, steps = time_step(model, params, lay.materials)
    zeta = 0.5 * params.bond_damping
    assert omega * dt < 2 * (math.sqrt(1 + zeta ** 2) - zeta)
    # stiffest material sets dt: a soft-only robot steps √5 times longer (up to sample rounding)
    dt_soft, _, _ = time_step(model, params, [1])
    assert dt_soft / dt == pytest.approx(math.sqrt(5.0), rel=0.02)
    assert sps * dt == pytest.approx(1.0 / params.sample_rate)
    assert steps * dt == pytest.approx(params.duration, rel=1e-6)
    assert element_eigen_bound(model, params, 1) > 0


# ------------------------------------------------------------------------------------------------
# free fall
@pytest.mark.parametrize("model", MODELS)
def test_free_fall_before_contact(taichi_cpu, model):
    h0 = 0.02
    g = -27.6
    sim = _sim(model, drop_height=h0, global_damping=0.0, duration=0.03, sample_rate=1000.0)
    robot = _block((2, 2, 2), 3)   # actuated: internal forces cancel in the COM
    res = sim.simulate([robot])
    t = res.sample_times
    z = res.com_trajectory[0, :, 2]
    z_exact = z[0] + 0.5 * g * t ** 2
    dt = res.dt[0]
    # symplectic Euler is first order: |error| <= |g|·dt·t (plus float32 rounding)
    assert np.all(np.abs(z - z_exact) <= abs(g) * dt * t + 2e-7)
    assert z[-1] - z[0] == pytest.approx(0.5 * g * 0.03 ** 2, rel=0.01)
    assert np.abs(res.com_trajectory[0, :, :2] - res.com_trajectory[0, 0, :2]).max() < 1e-8


@pytest.mark.parametrize("model", MODELS)
def test_free_fall_with_global_damping_follows_the_damped_solution(taichi_cpu, model):
    params = SoftBodyParams(drop_height=0.02, duration=0.03, sample_rate=1000.0, global_damping=0.01)
    g = params.gravity
    c = params.global_damping * 2 * math.sqrt(1e7 / 1e6) / L   # c/m of a homogeneous robot
    from ss_taichi.physics.softbody import SoftBodySimulator

    res = SoftBodySimulator(model, params).simulate([_block((2, 2, 2), 1)])
    t = res.sample_times
    z = res.com_trajectory[0, :, 2]
    z_exact = z[0] + g / c * (t - (1 - np.exp(-c * t)) / c)
    assert np.abs(z - z_exact).max() < 0.01 * abs(z_exact[-1] - z[0])
    assert abs(z[-1] - z[0]) < 0.9 * abs(0.5 * g * t[-1] ** 2)   # damping is really there


# ------------------------------------------------------------------------------------------------
# resting body: no drift, no energy gain
def _energy(lay, model, params, x, v):
    m = lay.mass
    kinetic = 0.5 * float(np.sum(m[:, None] * v ** 2))
    gravity = -params.gravity * float(np.sum(m * x[:, 2]))
    pen = np.maximum(-x[:, 2], 0.0)
    contact = 0.5 * float(np.sum(lay.node_f[:, 2] * pen ** 2))
    scales = np.ones(4)
    elastic = ref.spring_energy(lay, x, scales) if model == "mass-spring" else ref.fem_energy(lay, x, scales, L)
    return kinetic + gravity + contact + elastic, kinetic


@pytest.mark.parametrize("model", MODELS)
def test_passive_body_at_rest_stays_put(taichi_cpu, model):
    robot = _block((3, 3, 2), 1)
    robot[1, 1, 1] = 2
    sim = _sim(model)
    res = sim.simulate([robot])
    lay = res.layouts[0]
    params = sim.params
    traj = res.com_trajectory[0]
    # no horizontal drift
    assert np.abs(traj[:, :2] - traj[0, :2]).max() < 1e-4 * L
    # never rises above the start, settles by the penetration + self-weight sag only
    assert traj[:, 2].max() <= traj[0, 2] + 1e-9
    assert traj[0, 2] - traj[-1, 2] < 0.05 * L
    # energy never grows: E(end) <= E(start), and the motion has died out
    e0, _ = _energy(lay, model, params, lay.rest, np.zeros_like(lay.rest))
    e1, kinetic = _energy(lay, model, params, res.final_positions[0].astype(np.float64),
                          res.final_velocities[0].astype(np.float64))
    assert e1 < e0
    assert kinetic < 1e-3 * (e0 - e1)
    # the floor carries the weight: Σ contact force = m·g
    pen = np.maximum(-res.final_positions[0][:, 2], 0.0)
    assert np.sum(lay.node_f[:, 2] * pen) == pytest.approx(-params.gravity * lay.mass.sum(), rel=0.01)


# ------------------------------------------------------------------------------------------------
# sliding block: deceleration mu_d * g
@pytest.mark.parametrize("model", MODELS)
def test_sliding_block_decelerates_at_mu_d_g(taichi_cpu, model):
    v0 = 0.4
    # global ("slow") damping acts on absolute velocity like air drag; switch it off to isolate friction
    sim = _sim(model, duration=0.04, sample_rate=2000.0, global_damping=0.0)
    robot = _block((3, 3, 1), 2)
    res = sim.simulate([robot], initial_velocity=[[v0, 0.0, 0.0]])
    t = res.sample_times
    x = res.com_trajectory[0, :, 0]
    a_expected = sim.params.mu_dynamic * abs(sim.params.gravity)
    t_stop = v0 / a_expected
    sel = (t > 0.004) & (t < t_stop - 0.004)
    coef = np.polyfit(t[sel], x[sel], 2)
    assert -2 * coef[0] == pytest.approx(a_expected, rel=0.05)
    # and it stops where kinematics says, then static friction holds it
    assert x[-1] - x[0] == pytest.approx(v0 ** 2 / (2 * a_expected), rel=0.05)
    assert abs(x[-1] - x[-5]) < 1e-3 * L
    assert np.abs(res.com_trajectory[0, :, 1] - res.com_trajectory[0, 0, 1]).max() < 1e-3 * L


def test_static_friction_holds_below_mu_s_and_yields_above(taichi_cpu):
    sim = _sim("mass-spring", duration=0.05, sample_rate=1000.0)
    robot = _block((2, 2, 1), 1)
    lay = sim.layout(robot)
    weight = -sim.params.gravity * lay.mass.sum()
    bottom = lay.lattice[:, 2] == 0
    k_c = lay.node_f[:, 2]
    # start settled: let it come to rest on the floor first, then restart from that state at
    # zero velocity (all floor nodes stuck)
    x0 = sim.simulate([robot]).final_positions[0]
    forces = []
    for frac in (0.8, 1.3):
        f = np.zeros_like(lay.rest)
        f[bottom, 0] = frac * sim.params.mu_static * weight * k_c[bottom] / k_c[bottom].sum()
        forces.append(f)
    res = sim.simulate([robot, robot], node_forces=forces, positions=[x0, x0])
    moved = res.com_trajectory[:, -1, 0] - res.com_trajectory[:, 0, 0]
    # held: only the elastic shear of the block and the first contact transient (< 0.05 L), then stuck
    assert abs(moved[0]) < 0.05 * L
    assert abs(res.com_trajectory[0, -1, 0] - res.com_trajectory[0, -20, 0]) < 1e-4 * L
    # pushed beyond mu_s N: slides, accelerating at (F - mu_d N)/m
    a = (1.3 * sim.params.mu_static - sim.params.mu_dynamic) * abs(sim.params.gravity)
    assert moved[1] == pytest.approx(0.5 * a * 0.05 ** 2, rel=0.15)


# ------------------------------------------------------------------------------------------------
# uniaxial stretch of a bar: Young's modulus (and Poisson's ratio for FEM)
@pytest.mark.parametrize("model", MODELS)
def test_uniaxial_bar_gives_youngs_modulus(taichi_cpu, model):
    nx, ny, nz = 8, 2, 2
    sim = _sim(model, gravity=0.0, drop_height=0.01, global_damping=0.05, duration=0.06)
    robot = _block((nx, ny, nz), 1)
    lay = sim.layout(robot)
    mat = sim.params.materials[0]
    strain = 0.005
    stress = mat.youngs_modulus * strain
    lat = lay.lattice
    # uniform traction on both end faces: nodal area weights of the face
    w = np.where((lat[:, 1] == 0) | (lat[:, 1] == ny), 0.5, 1.0) * np.where((lat[:, 2] == 0) | (lat[:, 2] == nz), 0.5, 1.0)
    f = np.zeros_like(lay.rest)
    f[lat[:, 0] == nx, 0] = stress * L * L * w[lat[:, 0] == nx]
    f[lat[:, 0] == 0, 0] = -stress * L * L * w[lat[:, 0] == 0]
    assert f[:, 0].max() * (ny + 1) ** 2 > 0 and abs(f[:, 0].sum()) < 1e-12
    res = sim.simulate([robot], node_forces=[f])
    x = res.final_positions[0].astype(np.float64)
    a, b = 2, nx - 2
    gauge = x[lat[:, 0] == b, 0].mean() - x[lat[:, 0] == a, 0].mean()
    eps = gauge / ((b - a) * L) - 1
    mid = (lat[:, 0] == nx // 2)
    width = x[mid & (lat[:, 1] == ny), 1].mean() - x[mid & (lat[:, 1] == 0), 1].mean()
    eps_t = width / (ny * L) - 1
    assert stress / eps == pytest.approx(mat.youngs_modulus, rel=0.10)
    nu = -eps_t / eps
    if model == "fem":
        assert nu == pytest.approx(mat.poisson_ratio, abs=0.05)
    else:
        assert nu == pytest.approx(0.25, abs=0.05)   # central-force lattice: Cauchy relation


# ------------------------------------------------------------------------------------------------
# a free active voxel reaches the commanded strain
@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("material", [3, 4])
def test_free_active_voxel_reaches_commanded_strain(taichi_cpu, model, material):
    freq = 40.0
    quarter = 1.0 / (4 * freq)
    sim = _sim(model, gravity=0.0, drop_height=0.01, sample_rate=1.0 / quarter)
    robot = _block((1, 1, 1), material)
    mat = sim.params.materials[material - 1]
    sign = math.cos(mat.phase)   # +1 in phase, -1 counter-phase
    res = sim.simulate([robot, robot], duration=quarter)
    res3 = sim.simulate([robot], duration=3 * quarter)
    lay = res.layouts[0]
    pairs = [(a, a ^ (1 << k)) for a in range(8) for k in range(3) if not a & (1 << k)]

    def strain(x):
        return np.mean([np.linalg.norm(x[lay.elem_nodes[0, b]] - x[lay.elem_nodes[0, a]]) for a, b in pairs]) / L - 1

    assert strain(res.final_positions[0]) == pytest.approx(sign * mat.amplitude, abs=0.01)
    assert strain(res3.final_positions[0]) == pytest.approx(-sign * mat.amplitude, abs=0.01)
    # the voxel stays where it is (actuation is internal)
    np.testing.assert_allclose(res3.com_trajectory[0, -1], res3.com_trajectory[0, 0], atol=1e-3 * L)


# ------------------------------------------------------------------------------------------------
# determinism
@pytest.mark.parametrize("model", MODELS)
def test_identical_input_gives_identical_trajectories(taichi_cpu, model, rng):
    robots = [random_robot(rng, (4, 4, 4)) for _ in range(3)]
    sim = _sim(model, duration=0.05)
    a = sim.simulate(robots)
    b = sim.simulate(robots)
    c = sim.simulate([robots[2], robots[0]])   # other batch composition and order
    np.testing.assert_array_equal(a.com_trajectory, b.com_trajectory)
    for pa, pb in zip(a.final_positions, b.final_positions):
        np.testing.assert_array_equal(pa, pb)
    np.testing.assert_array_equal(c.com_trajectory[0], a.com_trajectory[2])
    np.testing.assert_array_equal(c.com_trajectory[1], a.com_trajectory[0])
    assert not np.array_equal(a.com_trajectory[0], a.com_trajectory[1])


def test_batches_longer_than_max_batch_are_split(taichi_cpu, rng):
    from ss_taichi.physics.softbody import SoftBodySimulator

    robots = [random_robot(rng, (3, 3, 3)) for _ in range(5)]
    params = SoftBodyParams(duration=0.02)
    whole = SoftBodySimulator("mass-spring", params).simulate(robots)
    split = SoftBodySimulator("mass-spring", params, max_batch=2).simulate(robots)
    np.testing.assert_array_equal(whole.com_trajectory, split.com_trajectory)
    assert split.com_trajectory.shape == (5, 3, 3)


# ------------------------------------------------------------------------------------------------
# random robots: no NaN, no blow-up over the whole episode
_COUNTS = {  # reduced form by default; SS_TAICHI_FULL=1 runs 1,000 per resolution and model
    "mass-spring": {3: 10, 4: 10, 5: 10, 6: 10, 7: 6, 8: 4, 9: 3, 10: 3},
    "fem": {3: 4, 4: 3, 5: 3, 6: 2, 7: 2, 8: 1, 9: 1, 10: 1},
}


@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
def test_random_robots_stay_finite_and_bounded(taichi_cpu, model):
    from ss_taichi.physics.softbody import SoftBodySimulator

    sim = SoftBodySimulator(model, max_batch=100)
    rng = np.random.default_rng(2024)
    for res in range(3, 11):
        count = 1000 if FULL else _COUNTS[model][res]
        robots = [random_robot(rng, (res,) * 3, fill=rng.uniform(0.15, 1.0),
                               weights=tuple(rng.dirichlet(np.ones(4)))) for _ in range(count)]
        out = sim.simulate(robots)
        assert np.isfinite(out.com_trajectory).all(), f"NaN at resolution {res}"
        assert out.com_trajectory.shape == (count, 41, 3)
        for k, (x, v, lay) in enumerate(zip(out.final_positions, out.final_velocities, out.layouts)):
            assert np.isfinite(x).all() and np.isfinite(v).all(), f"NaN at resolution {res}, robot {k}"
            size0 = np.ptp(lay.rest, axis=0).max()
            # blow-up guards: bounded size, no tunnelling through the floor, bounded speed,
            # bounded COM travel (the fastest thesis robots cover a few body lengths)
            assert np.ptp(x, axis=0).max() < 2.0 * size0 + 2 * L, f"blow-up at resolution {res}, robot {k}"
            assert x[:, 2].min() > -0.5 * L
            assert np.abs(v).max() < 2.0
        travel = np.linalg.norm(out.com_trajectory[:, -1] - out.com_trajectory[:, 0], axis=1)
        assert travel.max() < 20 * res * L
        assert not out.diverged.any()


def test_divergence_is_flagged(taichi_cpu):
    robot = _block((2, 2, 2), 1)
    sim = _sim("mass-spring", duration=1e-4, sample_rate=1e4)   # a few steps: no time to recover
    rest = sim.layout(robot).rest
    torn = rest.copy()
    torn[0, 0] += 1.0          # one node a metre away: a blown-up state
    nan = rest.copy()
    nan[3, 2] = np.nan
    res = sim.simulate([robot, robot, robot], positions=[None, torn, nan])
    assert res.diverged.tolist() == [False, True, True]


def test_gpu_code_path_on_the_cpu_backend(taichi_cpu, monkeypatch, rng):
    """The GPU path (explicit ti.ndarray upload / download, stride 1) run on the CPU backend gives
    the same bits as the zero-copy CPU path."""
    import dataclasses

    from ss_taichi import runtime
    from ss_taichi.physics.softbody import SoftBodySimulator

    robots = [random_robot(rng, (3, 4, 3)) for _ in range(3)]
    params = SoftBodyParams(duration=0.03)
    for model in MODELS:
        cpu = SoftBodySimulator(model, params).simulate(robots)
        fake = dataclasses.replace(runtime.current(), arch="cuda")
        with monkeypatch.context() as patch:
            patch.setattr(runtime, "current", lambda: fake)
            assert SoftBodySimulator._stride() == 1
            gpu = SoftBodySimulator(model, params).simulate(robots)
            forces = SoftBodySimulator(model, params).internal_forces(robots[:1], [gpu.layouts[0].rest * 1.01])
        np.testing.assert_array_equal(gpu.com_trajectory, cpu.com_trajectory)
        for a, b in zip(gpu.final_positions, cpu.final_positions):
            np.testing.assert_array_equal(a, b)
        assert np.abs(forces[0]).max() > 0
