"""Taichi kernels of the voxel soft-body simulator (see :mod:`ss_taichi.physics.softbody`).

This module deliberately does *not* use ``from __future__ import annotations``: Taichi 1.7 reads
kernel argument annotations as objects and rejects postponed (string) annotations. Defining the
kernels compiles nothing; they compile on first launch after ``ss_taichi.runtime.init``.

Array shapes (all ndarrays; the simulator passes NumPy arrays, zero-copy on the CPU):
    robot_i (B, 8) int32: node range, spring range, element range, steps, steps per sample.
    robot_dt (B, 1) f32; act (4, 3) f32: amplitude, frequency (Hz), phase (rad) of materials 1..4.
    node_f (N, 5): mass, 1/mass, contact stiffness, contact damping, global damping.
    x, v, f_ext, fa (N, 3): positions, velocities, external forces, force accumulator (scratch).
    spr_i (M, 2); spr_f (M, 8): K, c, rest length, stiffness shares of materials 1..4, padding.
    spr_start (N+1,): springs whose first node is n are spr_start[n] .. spr_start[n+1]-1.
    elem_n (E, 8); elem_f (E, 4): mu, lambda, alpha, material.
    com (B, S, 3) output.
"""

import math

import taichi as ti

__all__ = ["Kernels"]

_ND_F2 = ti.types.ndarray(dtype=ti.f32, ndim=2)
_ND_I2 = ti.types.ndarray(dtype=ti.i32, ndim=2)
_ND_I1 = ti.types.ndarray(dtype=ti.i32, ndim=1)
_ND_F3 = ti.types.ndarray(dtype=ti.f32, ndim=3)
_TWO_PI = 2.0 * math.pi


@ti.func
def _scales(t, act: ti.template(), min_scale):
    """Rest-size scale of materials 1..4 at time t."""
    s = ti.Vector([1.0, 1.0, 1.0, 1.0], dt=ti.f32)
    for m in ti.static(range(4)):
        s[m] = ti.max(1.0 + act[m, 0] * ti.sin(_TWO_PI * act[m, 1] * t + act[m, 2]), min_scale)
    return s


@ti.func
def _vec(a: ti.template(), i):
    return ti.Vector([a[i, 0], a[i, 1], a[i, 2]], dt=ti.f32)


@ti.func
def _add3(fa: ti.template(), i, f):
    """fa[i] += f as a plain load + store: each robot's nodes belong to one thread, so no atomic is
    needed (an augmented assignment would compile to an atomic add)."""
    fa[i, 0] = fa[i, 0] + f[0]
    fa[i, 1] = fa[i, 1] + f[1]
    fa[i, 2] = fa[i, 2] + f[2]


@ti.func
def _spring_force(k, j, xi, vi, s, elastic: ti.template(), x: ti.template(), v: ti.template(),
                  spr_f: ti.template()):
    """Force on the first node (state xi, vi) of spring k whose second node is j."""
    d = _vec(x, j) - xi
    length = ti.sqrt(d.dot(d))
    n = d * (1.0 / ti.max(length, 1e-12))
    mag = spr_f[k, 1] * (_vec(v, j) - vi).dot(n)
    if ti.static(elastic):
        rest = spr_f[k, 2] * (spr_f[k, 3] * s[0] + spr_f[k, 4] * s[1] + spr_f[k, 5] * s[2] + spr_f[k, 6] * s[3])
        mag += spr_f[k, 0] * (length - rest)
    return mag * n


@ti.func
def _spring_pass(s0, s1, s, elastic: ti.template(), x: ti.template(), v: ti.template(),
                 spr_i: ti.template(), spr_f: ti.template(), fa: ti.template()):
    """Accumulate spring + dashpot forces of springs s0..s1 into fa (serial, fixed order).

    Springs are sorted by their first node i, so the state of i is loaded and the force on i is
    summed in registers once per node; only the second node's accumulator is updated per spring.
    """
    cur = -1
    acc = ti.Vector([0.0, 0.0, 0.0], dt=ti.f32)
    xi = ti.Vector([0.0, 0.0, 0.0], dt=ti.f32)
    vi = ti.Vector([0.0, 0.0, 0.0], dt=ti.f32)
    for k in range(s0, s1):
        i = spr_i[k, 0]
        j = spr_i[k, 1]
        if i != cur:
            if cur >= 0:
                _add3(fa, cur, acc)
            cur = i
            acc = ti.Vector([0.0, 0.0, 0.0], dt=ti.f32)
            xi = _vec(x, i)
            vi = _vec(v, i)
        f = _spring_force(k, j, xi, vi, s, elastic, x, v, spr_f)
        acc += f
        _add3(fa, j, -f)
    if cur >= 0:
        _add3(fa, cur, acc)


@ti.func
def _integrate(i, f_int, dt, gravity, mu_s, mu_d, node_f: ti.template(), x: ti.template(),
               v: ti.template(), f_ext: ti.template()):
    """Symplectic Euler for node i with internal force f_int, plus gravity, external force,
    global damping, floor penalty contact and Coulomb friction (VoxCad rule, reference §1.5).
    Returns the new position."""
    m = node_f[i, 0]
    inv_m = node_f[i, 1]
    vi = _vec(v, i)
    xi = _vec(x, i)
    f = f_int + _vec(f_ext, i) - node_f[i, 4] * vi
    f[2] += m * gravity
    if xi[2] < 0.0:
        normal = ti.max(node_f[i, 2] * (-xi[2]) - node_f[i, 3] * vi[2], 0.0)
        f[2] += normal
        vz = vi[2] + dt * inv_m * f[2]
        vx = vi[0]
        vy = vi[1]
        fx = f[0]
        fy = f[1]
        ft = ti.sqrt(fx * fx + fy * fy)
        if vx == 0.0 and vy == 0.0:
            # stuck (VoxCad static friction): stays while |F_t| <= mu_s N
            if ft > mu_s * normal:
                k = 1.0 - mu_d * normal / ft
                vx = dt * inv_m * fx * k
                vy = dt * inv_m * fy * k
        else:
            vx += dt * inv_m * fx
            vy += dt * inv_m * fy
            speed = ti.sqrt(vx * vx + vy * vy)
            dv = dt * inv_m * mu_d * normal
            if speed <= dv:
                # friction stops the node within the step: lock it
                vx = 0.0
                vy = 0.0
            else:
                k = 1.0 - dv / speed
                vx *= k
                vy *= k
        vi = ti.Vector([vx, vy, vz], dt=ti.f32)
    else:
        vi += dt * inv_m * f
    xi += dt * vi
    for c in ti.static(range(3)):
        v[i, c] = vi[c]
        x[i, c] = xi[c]
    return xi


def _edge_table():
    """For each axis k the 4 voxel edges along k: (a0, a1, o1, b1, o2, b2) with corner a0 → a1 and
    the bits b1, b2 of the edge on the two other axes o1, o2 (corner a has offset (a&1, a>>1&1, a>>2&1))."""
    table = []
    for k in range(3):
        o1, o2 = [o for o in range(3) if o != k]
        edges = []
        for b2 in range(2):
            for b1 in range(2):
                a0 = (b1 << o1) | (b2 << o2)
                edges.append((a0, a0 | (1 << k), o1, b1, o2, b2))
        table.append(edges)
    return table


_EDGES = _edge_table()
_GAUSS_LO = 0.5 - 0.5 / math.sqrt(3.0)


@ti.func
def _elem_pass(e0, e1, s, L, x: ti.template(), elem_n: ti.template(), elem_f: ti.template(),
               fa: ti.template()):
    """Accumulate the elastic corner forces of elements e0..e1 into fa (stable neo-Hookean,
    2×2×2 Gauss points; serial, fixed order).

    Trilinear-hex algebra in edge form: column k of ∂x/∂ξ at a Gauss point is the weighted sum of
    the 4 edge vectors along axis k, with weights (1−g or g)·(1−g or g) of the other two axes;
    the corner forces are the same weights applied to the columns of P and scattered back to the
    two ends of each edge. This equals Σ_a x_a ⊗ ∇N_a and −⅛h²·P·∇N_a (``fem_forces`` of the NumPy
    oracle, tests/softbody_reference.py).
    """
    for e in range(e0, e1):
        mu = elem_f[e, 0]
        lam = elem_f[e, 1]
        alpha = elem_f[e, 2]
        mat = ti.cast(elem_f[e, 3], ti.i32)
        sc = 1.0
        for m in ti.static(range(4)):
            if mat == m + 1:
                sc = s[m]
        h = L * sc
        xe = ti.Matrix.zero(ti.f32, 8, 3)
        for a in ti.static(range(8)):
            node = elem_n[e, a]
            for c in ti.static(range(3)):
                xe[a, c] = x[node, c]
        edge = ti.Matrix.zero(ti.f32, 12, 3)      # edge vectors, row 4k + i
        for k in ti.static(range(3)):
            for i in ti.static(range(4)):
                for c in ti.static(range(3)):
                    edge[4 * k + i, c] = xe[_EDGES[k][i][1], c] - xe[_EDGES[k][i][0], c]
        gacc = ti.Matrix.zero(ti.f32, 12, 3)      # Σ_q weight · P[:, k] per edge
        inv_h = 1.0 / h
        for q in range(8):
            qb = ti.Vector([q & 1, (q >> 1) & 1, (q >> 2) & 1])
            wts = ti.Matrix.zero(ti.f32, 3, 4)
            for k in ti.static(range(3)):
                for i in ti.static(range(4)):
                    o1 = ti.static(_EDGES[k][i][2])
                    b1 = ti.static(_EDGES[k][i][3])
                    o2 = ti.static(_EDGES[k][i][4])
                    b2 = ti.static(_EDGES[k][i][5])
                    w1 = ti.select(qb[o1] == b1, 1.0 - _GAUSS_LO, _GAUSS_LO)
                    w2 = ti.select(qb[o2] == b2, 1.0 - _GAUSS_LO, _GAUSS_LO)
                    wts[k, i] = w1 * w2
            F = ti.Matrix.zero(ti.f32, 3, 3)
            for k in ti.static(range(3)):
                for i in ti.static(range(4)):
                    for r in ti.static(range(3)):
                        F[r, k] += wts[k, i] * edge[4 * k + i, r]
            F = F * inv_h
            f0 = ti.Vector([F[0, 0], F[1, 0], F[2, 0]])
            f1 = ti.Vector([F[0, 1], F[1, 1], F[2, 1]])
            f2 = ti.Vector([F[0, 2], F[1, 2], F[2, 2]])
            c0 = f1.cross(f2)
            c1 = f2.cross(f0)
            c2 = f0.cross(f1)
            J = f0.dot(c0)
            ic = f0.dot(f0) + f1.dot(f1) + f2.dot(f2)
            k1 = mu * (1.0 - 1.0 / (ic + 1.0))
            k2 = lam * (J - alpha)
            for i in ti.static(range(4)):
                for r in ti.static(range(3)):
                    gacc[i, r] += wts[0, i] * (k1 * F[r, 0] + k2 * c0[r])
                    gacc[4 + i, r] += wts[1, i] * (k1 * F[r, 1] + k2 * c1[r])
                    gacc[8 + i, r] += wts[2, i] * (k1 * F[r, 2] + k2 * c2[r])
        fe = ti.Matrix.zero(ti.f32, 8, 3)
        w = 0.125 * h * h
        for k in ti.static(range(3)):
            for i in ti.static(range(4)):
                for r in ti.static(range(3)):
                    fe[_EDGES[k][i][1], r] -= w * gacc[4 * k + i, r]
                    fe[_EDGES[k][i][0], r] += w * gacc[4 * k + i, r]
        for a in ti.static(range(8)):
            _add3(fa, elem_n[e, a], ti.Vector([fe[a, 0], fe[a, 1], fe[a, 2]], dt=ti.f32))


@ti.data_oriented
class Kernels:
    """The two kernels; compiled once per model (ndarray arguments never trigger recompiles)."""

    @ti.kernel
    def episode(self, nb: ti.i32, stride: ti.i32, n_samples: ti.i32, use_fem: ti.template(), L: ti.f32,
                gravity: ti.f32, mu_s: ti.f32, mu_d: ti.f32, min_scale: ti.f32,
                robot_i: _ND_I2, robot_dt: _ND_F2, act: _ND_F2,
                node_f: _ND_F2, x: _ND_F2, v: _ND_F2, f_ext: _ND_F2, fa: _ND_F2,
                spr_i: _ND_I2, spr_f: _ND_F2, spr_start: _ND_I1, elem_n: _ND_I2, elem_f: _ND_F2,
                com: _ND_F3):
        # Outermost (parallel) loop over robots; ``stride`` spaces the robots by the CPU block size
        # so that each robot is its own task (on GPUs stride = 1: one thread per robot).
        for idx in range(nb * stride):
            if idx % stride == 0:
                b = idx // stride
                n0 = robot_i[b, 0]
                n1 = robot_i[b, 1]
                s0 = robot_i[b, 2]
                s1 = robot_i[b, 3]
                e0 = robot_i[b, 4]
                e1 = robot_i[b, 5]
                n_steps = robot_i[b, 6]
                sps = robot_i[b, 7]
                dt = robot_dt[b, 0]
                acc = ti.Vector([0.0, 0.0, 0.0], dt=ti.f32)
                mtot = 0.0
                for i in range(n0, n1):
                    acc += node_f[i, 0] * _vec(x, i)
                    mtot += node_f[i, 0]
                    for c in ti.static(range(3)):
                        fa[i, c] = 0.0
                for c in ti.static(range(3)):
                    com[b, 0, c] = acc[c] / mtot
                sample = 1
                for step in range(n_steps):
                    t = ti.cast(step, ti.f32) * dt
                    s = _scales(t, act, min_scale)
                    record = (step + 1) % sps == 0 and sample < n_samples
                    acc = ti.Vector([0.0, 0.0, 0.0], dt=ti.f32)
                    if ti.static(use_fem):
                        # dashpots, then elements, then integrate every node
                        _spring_pass(s0, s1, s, False, x, v, spr_i, spr_f, fa)
                        _elem_pass(e0, e1, s, L, x, elem_n, elem_f, fa)
                        for i in range(n0, n1):
                            f_int = _vec(fa, i)
                            for c in ti.static(range(3)):
                                fa[i, c] = 0.0
                            xi = _integrate(i, f_int, dt, gravity, mu_s, mu_d, node_f, x, v, f_ext)
                            if record:
                                acc += node_f[i, 0] * xi
                    else:
                        # One fused sweep in node order. Springs (i, j) have i < j and are sorted by
                        # i: when node i comes up, every spring (k, i) with k < i has already added
                        # its force to fa[i], and node i's own springs still see the start-of-step
                        # state of all j > i. Integrating i right away is exactly symplectic Euler.
                        for i in range(n0, n1):
                            xi0 = _vec(x, i)
                            vi0 = _vec(v, i)
                            f_int = _vec(fa, i)
                            for k in range(spr_start[i], spr_start[i + 1]):
                                j = spr_i[k, 1]
                                f = _spring_force(k, j, xi0, vi0, s, True, x, v, spr_f)
                                f_int += f
                                _add3(fa, j, -f)
                            for c in ti.static(range(3)):
                                fa[i, c] = 0.0
                            xi = _integrate(i, f_int, dt, gravity, mu_s, mu_d, node_f, x, v, f_ext)
                            if record:
                                acc += node_f[i, 0] * xi
                    if record:
                        for c in ti.static(range(3)):
                            com[b, sample, c] = acc[c] / mtot
                        sample += 1

    @ti.kernel
    def forces(self, nb: ti.i32, use_fem: ti.template(), L: ti.f32, t: ti.f32, min_scale: ti.f32,
               robot_i: _ND_I2, act: _ND_F2, x: _ND_F2, v: _ND_F2, fa: _ND_F2,
               spr_i: _ND_I2, spr_f: _ND_F2, elem_n: _ND_I2, elem_f: _ND_F2):
        for b in range(nb):
            s = _scales(t, act, min_scale)
            _spring_pass(robot_i[b, 2], robot_i[b, 3], s, not use_fem, x, v, spr_i, spr_f, fa)
            if ti.static(use_fem):
                _elem_pass(robot_i[b, 4], robot_i[b, 5], s, L, x, elem_n, elem_f, fa)
