"""``python -m ss_taichi.bench maze``: raycaster throughput in whole-episode evaluations per second.

The headline figure times the kernel launch (``Rollout.wall_time``: launch, episode, transfers);
the end-to-end figure adds packing the ``Network`` objects into arrays on the host.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from ss_taichi.cli.common import add_arch_flag, print_json, require_positive, seed_value, start_runtime
from ss_taichi.maze.evaluate import MazeEvaluator
from ss_taichi.maze.instances import episode_steps_for, resolve_maze
from ss_taichi.networks import Connection, Network, Node

__all__ = ["add_parser", "neat_sized_networks"]


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "maze", help="maze raycaster: evaluations (whole episodes) per second",
        description="Maze raycaster throughput: whole-episode evaluations per second of random networks of the size "
        "NEAT evolves. The headline figure times the kernel launch (launch, episode, transfers); the end-to-end "
        "figure adds packing the networks into arrays on the host.")
    parser.add_argument("--maze", default="medium", help="maze name or file (default medium)")
    parser.add_argument("--batch", type=int, default=4000, help="robots per kernel launch (default 4000)")
    parser.add_argument("--steps", type=int, default=None, help="episode length (default: the maze's, 400 for medium)")
    parser.add_argument("--repeats", type=int, default=5, help="timed launches after one warm-up (default 5)")
    parser.add_argument("--sensor-layout", choices=("lehman2011", "fixed"), default="lehman2011")
    parser.add_argument("--seed", type=seed_value, default=0, help="seed of the random networks")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    add_arch_flag(parser)
    parser.set_defaults(func=_run)


def neat_sized_networks(count: int, rng: np.random.Generator, max_mutations: int = 12):
    """Random controllers shaped like the networks NEAT evolves on the maze.

    Each starts from the seed topology (bias + 10 inputs -> 1 hidden -> 2 outputs, 13 links, weights
    U[-1, 1]; maze-domain.md §8) and receives 0..``max_mutations`` structural mutations: a link split
    by a new hidden node (in weight 1, out weight the old one) or a new link between random nodes
    (recurrent and self-loops included, weight U[-1, 1]). All nodes use the steepened sigmoid.
    """

    networks = []
    for _ in range(count):
        nodes = [Node(1, "bias", "identity")] + [Node(i, "input", "identity") for i in range(2, 12)]
        nodes += [Node(12, "hidden"), Node(13, "output"), Node(14, "output")]
        links = [[i, 12, float(rng.uniform(-1, 1))] for i in range(1, 12)]
        links += [[12, 13, float(rng.uniform(-1, 1))], [12, 14, float(rng.uniform(-1, 1))]]
        next_id = 15
        for _ in range(int(rng.integers(0, max_mutations + 1))):
            if rng.random() < 0.3:
                link = links[int(rng.integers(len(links)))]
                src, dst, weight = link
                links.remove(link)
                nodes.append(Node(next_id, "hidden"))
                links += [[src, next_id, 1.0], [next_id, dst, weight]]
                next_id += 1
            else:
                src = int(rng.choice([n.id for n in nodes]))
                dst = int(rng.choice([n.id for n in nodes if not n.is_sensor]))
                links.append([src, dst, float(rng.uniform(-1, 1))])
        networks.append(Network(tuple(nodes), tuple(Connection(a, b, w) for a, b, w in links)))
    return networks


def _run(args: argparse.Namespace) -> int:

    require_positive(args, "batch", "repeats")
    maze = resolve_maze(args.maze)
    steps = episode_steps_for(maze) if args.steps is None else args.steps
    info = start_runtime(args)
    networks = neat_sized_networks(args.batch, np.random.default_rng(args.seed))
    evaluator = MazeEvaluator([maze], [steps], sensor_layout=args.sensor_layout)
    evaluator.evaluate(networks)  # compile and warm up; not timed
    kernel_times, total_times = [], []
    for _ in range(args.repeats):
        began = time.perf_counter()
        rollout = evaluator.evaluate(networks)
        total_times.append(time.perf_counter() - began)  # network packing + kernel + transfers
        kernel_times.append(rollout.wall_time)  # the launch alone (inputs already packed)
    best, median = min(kernel_times), float(np.median(kernel_times))
    total = float(np.median(total_times))
    result = {
        "benchmark": "maze",
        "maze": maze.name,
        "arch": info.arch,
        "requested_arch": info.requested,
        "batch": args.batch,
        "steps": steps,
        "sensor_layout": args.sensor_layout,
        "repeats": args.repeats,
        "evaluations_per_second": args.batch / median,
        "best_evaluations_per_second": args.batch / best,
        "robot_steps_per_second": args.batch * steps / median,
        "median_seconds_per_launch": median,
        "end_to_end_evaluations_per_second": args.batch / total,
        "cpu_count": os.cpu_count(),
        "machine": platform.processor() or platform.machine(),
    }
    if args.json:
        print_json(result)
    else:
        print(f"maze={maze.name} arch={info.arch} batch={args.batch} steps={steps}: "
              f"{result['evaluations_per_second']:,.0f} evaluations/s (median of {args.repeats}; "
              f"best {result['best_evaluations_per_second']:,.0f}/s), "
              f"{result['robot_steps_per_second'] / 1e6:.2f} M robot-steps/s; "
              f"{result['end_to_end_evaluations_per_second']:,.0f}/s including network packing")
    return 0
