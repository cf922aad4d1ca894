"""``python -m ss_taichi.run replay``: run one controller file through a maze."""

from __future__ import annotations

import argparse

from ss_taichi.cli.common import add_arch_flag, print_json, start_runtime
from ss_taichi.errors import InputError

__all__ = ["add_parser"]


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser("replay", help="simulate a network file in a maze")
    parser.add_argument("--maze", required=True, help="authored maze name or maze file")
    parser.add_argument("--network", required=True, help="network file (format ss_taichi.network/1)")
    parser.add_argument("--steps", type=int, default=None,
                        help="episode length (default: 400 medium/hard, 500 very_hard, 1000 extremely_hard, 300 other)")
    parser.add_argument("--sensor-layout", choices=("lehman2011", "fixed"), default="lehman2011",
                        help="sensor slots: the original's quirk (default) or the intended order")
    parser.add_argument("--round-weights", action="store_true",
                        help="round weights to 1/1000 as the original's genome->network step does")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    add_arch_flag(parser)
    parser.set_defaults(func=_replay)


def _replay(args: argparse.Namespace) -> int:
    from ss_taichi.maze.evaluate import N_OUTPUTS, N_SENSORS, MazeEvaluator  # noqa: PLC0415  (NumPy import cost)
    from ss_taichi.maze.instances import MAX_EPISODE_STEPS, episode_steps_for, resolve_maze  # noqa: PLC0415  (NumPy import cost)
    from ss_taichi.networks import Network  # noqa: PLC0415  (NumPy import cost)

    maze = resolve_maze(args.maze)
    network = Network.load(args.network)
    network.check_interface(N_SENSORS, N_OUTPUTS, source=args.network)
    steps = episode_steps_for(maze) if args.steps is None else args.steps
    if not 0 <= steps <= MAX_EPISODE_STEPS:
        raise InputError("--steps", "", f"expected an integer in [0, {MAX_EPISODE_STEPS}] (the kernel's int32 step "
                         f"counter), got {steps}")
    start_runtime(args)
    evaluator = MazeEvaluator([maze], [steps], sensor_layout=args.sensor_layout, round_weights=args.round_weights)
    rollout = evaluator.evaluate([network], 0, record_trajectory=True)
    result = {
        "maze": maze.name,
        "x": float(rollout.position[0, 0]),
        "y": float(rollout.position[0, 1]),
        "heading": float(rollout.heading[0]),
        "reached_goal": bool(rollout.reached_goal[0]),
        "reached_step": int(rollout.reached_step[0]) if rollout.reached_goal[0] else None,
        "distance_to_goal": float(rollout.distance_to_goal[0]),
        "steps": int(steps),
        "sensor_layout": args.sensor_layout,
        "trajectory": rollout.trajectory[0].tolist(),
    }
    if args.json:
        print_json(result)
    else:
        state = "reached the goal at step %d" % result["reached_step"] if result["reached_goal"] else "did not reach the goal"
        print(f"{maze.name}: final position ({result['x']:.2f}, {result['y']:.2f}), heading {result['heading']:.1f} deg, "
              f"{state}; distance to goal {result['distance_to_goal']:.2f}")
    return 0
