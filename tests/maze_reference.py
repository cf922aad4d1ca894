"""A plain NumPy reference of the maze robot (maze-domain.md §2-§3), the oracle for the Taichi kernel.

Written independently of the kernel, vectorised across robots only: every robot follows the same
sequence of float32 (geometry) and float64 (network) operations as the original benchmark. No
pre-filters, no shortcuts -- every wall is tested every time.
"""

from __future__ import annotations

import math

import numpy as np

from ss_taichi.networks import SIGMOID_SLOPE, PackedNetworks

PI = 3.1415926
F32 = np.float32
RF_ANGLES = np.array([-90.0, -45.0, 0.0, 45.0, 90.0, -180.0], np.float32)
RADAR = np.array([[315, 405], [45, 135], [135, 225], [225, 315]], np.float32)


_libm_cos = np.frompyfunc(math.cos, 1, 1)
_libm_sin = np.frompyfunc(math.sin, 1, 1)


def _cos(x):
    """float64 cosine through the C library, as the kernel's compiled code calls it."""
    return _libm_cos(np.asarray(x, np.float64)).astype(np.float64)


def _sin(x):
    return _libm_sin(np.asarray(x, np.float64)).astype(np.float64)


def _trig(deg_f32):
    rad = deg_f32.astype(np.float64) / 180.0 * PI
    return _cos(rad).astype(F32), _sin(rad).astype(F32)


def _signed_sqrt(x):
    return math.copysign(math.sqrt(abs(x)), x) if x != 0 else 0.0


def _exp(x):
    try:
        return math.exp(x)
    except OverflowError:
        return math.inf


#: Activation code -> scalar function through the C library (the kernel's compiled code calls libm;
#: NumPy's SIMD transcendental functions can differ in the last bit, which recurrent nets amplify).
_SCALAR_ACTIVATIONS = {
    0: lambda x: x,
    1: lambda x: 1.0 / (1.0 + _exp(-SIGMOID_SLOPE * x)),
    2: math.tanh,
    3: math.sin,
    4: math.cos,
    5: lambda x: _exp(-x * x),
    6: lambda x: max(x, 0.0),
    7: abs,
    8: lambda x: x * x,
    9: _signed_sqrt,
    10: lambda x: 1.0 / (1.0 + _exp(-x)),
    11: lambda x: 2.0 / (1.0 + _exp(-x)) - 1.0,
}


def _activate(codes, values):
    return np.array([_SCALAR_ACTIVATIONS[int(c)](float(v)) for c, v in zip(codes, values)], np.float64)


class _Incoming:
    """Per-node incoming links as ``(B, N, D)`` arrays (D = max in-degree), in connection order."""

    def __init__(self, net: PackedNetworks):
        depth = max(1, int(net.in_count.max(initial=0)))
        d = np.arange(depth)[None, None, :]
        self.valid = d < net.in_count[:, :, None]
        idx = np.minimum(net.in_start[:, :, None] + d, net.link_src.shape[1] - 1)
        rows = np.arange(net.batch_size)[:, None, None]
        self.src = np.where(self.valid, net.link_src[rows, idx], 0)
        self.weight = np.where(self.valid, net.link_weight[rows, idx], 0.0)
        self.src_is_sensor = self.valid & (net.node_kind[rows, self.src] == 0)
        self.not_self = self.src != np.arange(net.max_nodes)[None, :, None]
        self.depth = depth


def _network_pass(net: PackedNetworks, inc: _Incoming, act, flag, count, mask):
    """One synchronous pass for the robots in ``mask`` (rtNEAT ``Network::activate`` loop body)."""
    rows = np.arange(net.batch_size)
    out = np.where(count > 0, act, 0.0)  # get_active_out() of every node, from the previous pass
    total = np.zeros_like(act)
    for k in range(inc.depth):  # accumulate in connection order, one link position at a time
        term = inc.weight[:, :, k] * out[rows[:, None], inc.src[:, :, k]]
        total = np.where(inc.valid[:, :, k], total + term, total)
    nonsensor = mask[:, None] & (np.arange(net.max_nodes)[None, :] < net.n_nodes[:, None]) & (net.node_kind != 0)
    for i in range(net.max_nodes):
        # Flags in node order: earlier nodes carry this pass's flag, later ones the previous pass's.
        # A self-link reads the node's own flag after it was reset, so it can never set it.
        live = nonsensor[:, i]
        src_flag = flag[rows[:, None], inc.src[:, i, :]] != 0
        new = (inc.valid[:, i, :] & inc.not_self[:, i, :] & (src_flag | inc.src_is_sensor[:, i, :])).any(axis=1)
        flag[live, i] = new[live].astype(flag.dtype)
    upd = nonsensor & (flag != 0)
    act[upd] = _activate(net.node_activation[upd], total[upd])
    count[upd] += 1


def _activation_call(net, inc, act, flag, count, max_passes=19):
    rows = np.arange(net.batch_size)
    running = np.ones(net.batch_size, bool)
    passes = np.zeros(net.batch_size, int)
    while running.any():
        _network_pass(net, inc, act, flag, count, running)
        passes += running
        off = (count[rows[:, None], net.output_index] == 0).any(axis=1)
        running = running & off & (passes < max_passes)


def _load_sensors(net, act, count, sensors):
    rows, cols = np.nonzero((net.node_kind == 0) & (np.arange(net.max_nodes)[None, :] < net.n_nodes[:, None]))
    act[rows, cols] = sensors[rows, net.sensor_slot[rows, cols]]
    count[rows, cols] += 1


def _collides(walls, nx, ny, radius=F32(8.0)):
    ax, ay, bx, by = (walls[:, c][None, :] for c in range(4))
    px, py = nx[:, None], ny[:, None]
    ex, ey = bx - ax, by - ay
    utop = (px - ax) * ex + (py - ay) * ey
    ubot = ex * ex + ey * ey
    safe = np.where(ubot != 0, ubot, F32(1))
    u = utop / safe
    d1 = np.sqrt((ax - px) * (ax - px) + (ay - py) * (ay - py))
    d2 = np.sqrt((bx - px) * (bx - px) + (by - py) * (by - py))
    qx, qy = ax + u * ex, ay + u * ey
    dq = np.sqrt((qx - px) * (qx - px) + (qy - py) * (qy - py))
    d = np.where((u < 0) | (u > 1), np.minimum(d1, d2), dq)
    d = np.where(ubot == 0, F32(0), d)
    return (d < radius).any(axis=1)


def _ray(walls, cx, cy, dx, dy, max_range=F32(100.0)):
    ax, ay, bx, by = (walls[:, c][None, :] for c in range(4))
    cx_, cy_ = cx[:, None], cy[:, None]
    rdx, rdy = dx[:, None] - cx_, dy[:, None] - cy_
    ex, ey = bx - ax, by - ay
    acy, acx = ay - cy_, ax - cx_
    r_top = acy * rdx - acx * rdy
    s_top = acy * ex - acx * ey
    bot = ex * rdy - ey * rdx
    with np.errstate(divide="ignore", invalid="ignore"):
        r = r_top / bot
        s = s_top / bot
    hit = (bot != 0) & (r > 0) & (r < 1) & (s > 0) & (s < 1)
    with np.errstate(invalid="ignore"):
        ix, iy = ax + r * ex, ay + r * ey
        d = np.sqrt((ix - cx_) * (ix - cx_) + (iy - cy_) * (iy - cy_))
    d = np.where(hit, d, max_range)
    return np.minimum(d.min(axis=1), max_range)


def _update_env(walls, goal, state, reached, layout, sensors):
    x, y, h, speed, ang = state
    live = ~reached
    rad = h.astype(np.float64) / 180.0 * PI
    vx = (_cos(rad) * speed.astype(np.float64)).astype(F32)
    vy = (_sin(rad) * speed.astype(np.float64)).astype(F32)
    h_new = h + ang
    h_new = np.where(h_new > F32(360), h_new - F32(360), h_new)
    h_new = np.where(h_new < F32(0), h_new + F32(360), h_new)
    nx, ny = vx + x, vy + y
    ok = ~_collides(walls, nx, ny)
    x_new = np.where(ok, nx, x)
    y_new = np.where(ok, ny, y)
    ch, sh = _trig(h_new)
    rf_cos, rf_sin = _trig(RF_ANGLES)
    new_sensors = sensors.copy()
    n_rf = 5 if layout == "lehman2011" else 6
    for r in range(n_rf):
        fx = x_new + rf_cos[r] * F32(100)
        fy = y_new + rf_sin[r] * F32(100)
        ox, oy = fx - x_new, fy - y_new
        dx = (ch * ox - sh * oy) + x_new
        dy = (sh * ox + ch * oy) + y_new
        new_sensors[:, 1 + r] = (_ray(walls, x_new, y_new, dx, dy) / F32(100)).astype(np.float64)
    ox, oy = F32(goal[0]) - x_new, F32(goal[1]) - y_new
    tx = (ch * ox + sh * oy) + x_new
    ty = (-sh * ox + ch * oy) + y_new
    rx, ry = tx - x_new, ty - y_new
    with np.errstate(divide="ignore", invalid="ignore"):
        ang_deg = (np.arctan((ry / rx).astype(np.float64)) / PI * 180.0).astype(F32)
    ang_deg = np.where(rx < 0, ang_deg + F32(180), ang_deg)
    ang_deg = np.where(rx == 0, np.where(ry > 0, F32(90), F32(270)), ang_deg)
    first = 6 if layout == "lehman2011" else 7
    for s in range(4):
        lo, hi = RADAR[s]
        a2 = ang_deg + F32(360)
        fire = ((ang_deg >= lo) & (ang_deg < hi)) | ((a2 >= lo) & (a2 < hi))
        new_sensors[:, first + s] = fire.astype(np.float64)
    new_sensors[:, 0] = 1.0
    if layout == "lehman2011":
        new_sensors[:, 10] = 0.0
    sensors[live] = new_sensors[live]
    return (np.where(live, x_new, x), np.where(live, y_new, y), np.where(live, h_new, h), speed, ang)


def reference_rollout(net: PackedNetworks, maze, steps: int, layout: str = "lehman2011"):
    """Simulate all robots of ``net`` in one maze. Returns (trajectory (B, steps+1, 2), reached, reached_step)."""
    batch = net.batch_size
    walls = maze.walls.astype(F32)
    goal = np.asarray(maze.goal, F32)
    x = np.full(batch, maze.start[0], F32)
    y = np.full(batch, maze.start[1], F32)
    h = np.full(batch, maze.heading, F32)
    speed = np.zeros(batch, F32)
    ang = np.zeros(batch, F32)
    act = np.zeros((batch, net.max_nodes))
    flag = np.zeros((batch, net.max_nodes), int)
    count = np.zeros((batch, net.max_nodes), int)
    sensors = np.zeros((batch, 11))
    reached = np.zeros(batch, bool)
    reached_step = np.full(batch, -1)
    traj = np.zeros((batch, steps + 1, 2), F32)
    state = (x, y, h, speed, ang)
    state = _update_env(walls, goal, state, reached, layout, sensors)
    traj[:, 0] = np.stack(state[:2], axis=1)
    inc = _Incoming(net)
    _load_sensors(net, act, count, sensors)
    for _ in range(10):
        _activation_call(net, inc, act, flag, count)
    rows = np.arange(batch)
    for step in range(steps):
        _load_sensors(net, act, count, sensors)
        _activation_call(net, inc, act, flag, count)
        o1 = act[rows, net.output_index[:, 0]]
        o2 = act[rows, net.output_index[:, 1]]
        x, y, h, speed, ang = state
        ang = (ang.astype(np.float64) + (o1 - 0.5)).astype(F32)
        speed = (speed.astype(np.float64) + (o2 - 0.5)).astype(F32)
        speed = np.minimum(np.maximum(speed, F32(-3)), F32(3))
        ang = np.minimum(np.maximum(ang, F32(-3)), F32(3))
        state = _update_env(walls, goal, (x, y, h, speed, ang), reached, layout, sensors)
        dx, dy = state[0] - goal[0], state[1] - goal[1]
        now = ~reached & (np.sqrt(dx * dx + dy * dy) < F32(5))
        reached_step[now] = step + 1
        reached |= now
        traj[:, step + 1] = np.stack(state[:2], axis=1)
    return traj, reached, reached_step
