"""The batched Taichi raycaster against the NumPy reference and hand-computed cases."""

from __future__ import annotations

import zlib

import numpy as np
import pytest
from conftest import FULL
from maze_reference import F32, reference_rollout

from ss_taichi.maze.evaluate import MazeEvaluator
from ss_taichi.maze.instances import AUTHORED_MAZES, Maze, episode_steps_for, resolve_maze
from ss_taichi.networks import Connection, Network, Node, pack_networks, random_network
from ss_taichi.physics.maze_raycaster import pack_mazes, simulate

N_RANDOM = 200 if FULL else 40


def random_batch(seed: int, count: int) -> list[Network]:
    rng = np.random.default_rng(seed)
    return [random_network(rng, unreachable_output=(i % 8 == 0)) for i in range(count)]


def controller(speed_weight: float, turn_weight: float = 0.0, hidden: bool = False) -> Network:
    """Bias-driven controller: o2 = sigmoid(speed_weight), o1 = sigmoid(turn_weight)."""
    nodes = [Node(0, "bias", "identity")] + [Node(i, "input", "identity") for i in range(1, 11)]
    nodes += [Node(20, "output"), Node(21, "output")]
    conns = [Connection(0, 20, turn_weight), Connection(0, 21, speed_weight)]
    return Network(tuple(nodes), tuple(conns))


CORRIDOR = np.array([(0, 0, 300, 0), (300, 0, 300, 40), (300, 40, 0, 40), (0, 40, 0, 0)], np.float32)


@pytest.mark.parametrize("layout", ["lehman2011", "fixed"])
@pytest.mark.parametrize("name", AUTHORED_MAZES)
def test_kernel_matches_numpy_reference_on_random_networks(taichi_cpu, name, layout):
    maze = resolve_maze(name)
    steps = episode_steps_for(maze)
    nets = random_batch(zlib.crc32(f"{name}/{layout}".encode()), N_RANDOM)  # str hash() differs per process
    packed = pack_networks(nets)
    rollout = simulate(packed, pack_mazes([maze], [steps]), sensor_layout=layout, record_trajectory=True)
    ref_traj, ref_reached, ref_step = reference_rollout(packed, maze, steps, layout)
    deviation = np.abs(rollout.trajectory - ref_traj).max(axis=2)  # (B, T + 1)
    # The kernel follows the reference operation for operation: trajectories agree to float32
    # rounding. Any difference must start at the rounding level, never as a jump.
    for b in np.nonzero(deviation.max(axis=1) > 0)[0]:
        first = int(np.argmax(deviation[b] > 0))
        assert deviation[b, first] < 1e-4, (b, first, deviation[b, first])
    assert (deviation.max(axis=1) < 1e-3).mean() >= 0.95
    assert (rollout.reached_goal == ref_reached).mean() >= 0.95
    moved = np.abs(ref_traj[:, -1] - ref_traj[:, 0]).max(axis=1) > 5
    assert moved.mean() > 0.5  # the random controllers really drive around


def test_unreachable_output_and_self_loops_are_exercised(taichi_cpu):
    nets = random_batch(5, 16)
    packed = pack_networks(nets)
    assert any(c.src == c.dst for n in nets for c in n.connections)
    assert any(packed.in_count[b, packed.output_index[b, 1]] == 0 for b in range(packed.batch_size))


def test_goal_reached_at_the_hand_computed_step_and_frozen_after(taichi_cpu):
    maze = Maze(CORRIDOR, (20.0, 20.0), 0.0, (100.0, 20.0), name="corridor")
    net = controller(speed_weight=2.0)  # o2 = sigmoid(2 * 4.924273): accelerate ~0.5 per step
    rollout = MazeEvaluator([maze], [100]).evaluate([net], record_trajectory=True)
    # Hand model (maze-domain.md §2.4-2.5): v += o2 - 0.5 (clamped to 3) before each move, no turning.
    o2 = 1.0 / (1.0 + np.exp(-4.924273 * 2.0))
    v, x, expected = 0.0, 20.0, None
    for step in range(1, 101):
        v = min(v + (o2 - 0.5), 3.0)
        x += v
        if abs(x - 100.0) < 5.0:
            expected = step
            break
    assert rollout.reached_goal[0] and rollout.reached_step[0] == expected
    traj = rollout.trajectory[0]
    assert np.allclose(traj[expected:], traj[expected])  # frozen once the flag is set
    assert abs(traj[expected, 0] - x) < 1e-3 and abs(traj[expected, 1] - 20.0) < 1e-4
    assert rollout.distance_to_goal[0] < 5.0


def test_robot_stops_before_the_wall_and_keeps_its_velocity(taichi_cpu):
    maze = Maze(CORRIDOR, (20.0, 20.0), 0.0, (280.0, 20.0), name="corridor")
    block = np.vstack([CORRIDOR, np.array([[150, 0, 150, 40]], np.float32)])
    maze = Maze(block, (20.0, 20.0), 0.0, (280.0, 20.0), name="blocked")
    rollout = MazeEvaluator([maze], [200]).evaluate([controller(3.0)], record_trajectory=True)
    xs = rollout.trajectory[0, :, 0]
    assert xs.max() < 150 - 8.0 and xs.max() > 150 - 8.0 - 3.0  # last accepted move within one speed step
    assert not rollout.reached_goal[0]


def test_turning_follows_the_angular_acceleration(taichi_cpu):
    box = np.array([(0, 0, 400, 0), (400, 0, 400, 400), (400, 400, 0, 400), (0, 400, 0, 0)], np.float32)
    maze = Maze(box, (200.0, 200.0), 0.0, (390.0, 390.0), name="box")
    # speed weight 0 -> o2 = 0.5 exactly: the robot never moves; turn weight 2 -> +~0.5 deg/step
    rollout = MazeEvaluator([maze], [20]).evaluate([controller(0.0, 2.0)], record_trajectory=True)
    o1 = 1.0 / (1.0 + np.exp(-4.924273 * 2.0))
    heading = 0.0
    w = 0.0
    for _ in range(20):
        w = min(w + (o1 - 0.5), 3.0)
        heading += w
    assert rollout.heading[0] == pytest.approx(heading % 360, abs=1e-3)
    assert np.allclose(rollout.trajectory[0], [200.0, 200.0])


def test_results_do_not_depend_on_the_batch_or_the_maze_mix(taichi_cpu):
    nets = random_batch(9, 24)
    medium, hard = resolve_maze("medium"), resolve_maze("hard")
    evaluator = MazeEvaluator([medium, hard])
    mixed = evaluator.evaluate(nets, np.arange(24) % 2)
    alone_medium = MazeEvaluator([medium]).evaluate(nets[0::2])
    alone_hard = MazeEvaluator([hard]).evaluate(nets[1::2])
    np.testing.assert_array_equal(mixed.position[0::2], alone_medium.position)
    np.testing.assert_array_equal(mixed.position[1::2], alone_hard.position)
    again = evaluator.evaluate(nets, np.arange(24) % 2)
    np.testing.assert_array_equal(again.position, mixed.position)
    np.testing.assert_array_equal(again.heading, mixed.heading)


def test_reference_sensors_in_a_box_match_hand_values():
    """Oracle for the reference itself: rangefinders and radar at a known pose."""
    from maze_reference import _update_env

    box = np.array([(0, 0, 200, 0), (200, 0, 200, 100), (200, 100, 0, 100), (0, 100, 0, 0)], np.float32)
    state = tuple(np.array([v], F32) for v in (50.0, 50.0, 0.0, 0.0, 0.0))
    sensors = np.zeros((1, 11))
    _update_env(box, np.array([150.0, 50.0], F32), state, np.zeros(1, bool), "fixed", sensors)
    # angles -90, -45, 0, 45, 90, -180 relative to heading 0 (y down): up 50, diag 50*sqrt2, ahead
    # 150 -> capped at range 100, diag, down 50, behind 50.
    expected = np.array([50, 50 * np.sqrt(2), 100, 50 * np.sqrt(2), 50, 50]) / 100.0
    np.testing.assert_allclose(sensors[0, 1:7], expected, rtol=1e-5)
    assert sensors[0, 7:11].tolist() == [1.0, 0.0, 0.0, 0.0]  # goal straight ahead: front slice
    sensors_l = np.zeros((1, 11))
    _update_env(box, np.array([50.0, 10.0], F32), state, np.zeros(1, bool), "lehman2011", sensors_l)
    # goal above the robot: theta = atan(-40/0+) -> rx == 0 -> 270 deg -> slice 4, in slot 9 (shifted)
    assert sensors_l[0, 6:11].tolist() == [0.0, 0.0, 0.0, 1.0, 0.0]
    np.testing.assert_allclose(sensors_l[0, 1:6], expected[:5], rtol=1e-5)


def test_simulate_rejects_bad_arguments(taichi_cpu):
    packed = pack_networks([controller(1.0)])
    mazes = pack_mazes([resolve_maze("medium")], [10])
    with pytest.raises(ValueError, match="sensor_layout"):
        simulate(packed, mazes, sensor_layout="shifted")
    with pytest.raises(ValueError, match="robot_maze"):
        simulate(packed, mazes, np.array([3]))
