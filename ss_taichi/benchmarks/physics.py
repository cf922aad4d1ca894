"""``python -m ss_taichi.bench physics``: soft-body simulator throughput.

Reports voxel-steps per second (Σ filled voxels × time steps / wall second of the kernel), the time
step, steps per episode and evaluations (robot episodes) per second. A warm-up run on the same
simulator compiles the kernel first, so compile time is excluded. Robots are random connected
robots (i.i.d. fill, four materials uniformly, largest 6-connected component) of an R×R×R lattice,
or full R³ blocks of the four materials with ``--robots full``.
"""

from __future__ import annotations

import argparse

import numpy as np

from ss_taichi import runtime
from ss_taichi.cli.common import add_arch_flag, print_json, require_positive, seed_value
from ss_taichi.errors import InputError
from ss_taichi.physics.softbody_params import SoftBodyParams
from ss_taichi.softbody.robot import random_robot

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser("physics", help="soft-body simulator throughput", description=__doc__.splitlines()[0])
    parser.add_argument("--model", choices=("mass-spring", "fem"), default="mass-spring",
                        help="simulation model: mass-spring (default: springs on each voxel's corner pairs) or fem "
                        "(one neo-Hookean hexahedral element per voxel); docs/softbody.md")
    parser.add_argument("--res", type=int, default=10, help="lattice resolution R (R×R×R, default 10)")
    parser.add_argument("--batch", type=int, default=30, help="robots per kernel launch (default 30)")
    parser.add_argument("--time", type=float, default=0.4, help="simulated seconds per episode (default 0.4)")
    parser.add_argument("--robots", choices=("random", "full"), default="random", help="random connected robots or full blocks")
    parser.add_argument("--fill", type=float, default=0.6, help="fill probability of random robots (default 0.6)")
    parser.add_argument("--seed", type=seed_value, default=0,
                        help="seed of the random robots and their materials (default 0)")
    parser.add_argument("--fast-math", action="store_true", help="initialise Taichi with fast_math=True")
    parser.add_argument("--json", action="store_true",
                        help="print the result as one JSON object (voxel-steps/s, dt, steps, evaluations/s...)")
    add_arch_flag(parser)
    parser.set_defaults(func=run)
    return parser


def _robots(args) -> list[np.ndarray]:
    rng = np.random.default_rng(args.seed)
    shape = (args.res,) * 3
    if args.robots == "full":
        return [rng.integers(1, 5, size=shape).astype(np.int8) for _ in range(args.batch)]
    return [random_robot(rng, shape, fill=args.fill) for _ in range(args.batch)]


def run(args: argparse.Namespace) -> int:
    require_positive(args, "res", "batch", "time")
    if not 0 < args.fill <= 1:
        raise InputError("--fill", "", f"expected a probability in (0, 1], got {args.fill}")
    info = runtime.init(args.arch, threads=args.threads, fast_math=args.fast_math)  # no-op if already running so
    from ss_taichi.physics.softbody import SoftBodySimulator  # noqa: PLC0415  (Taichi import cost)

    robots = _robots(args)
    params = SoftBodyParams(duration=args.time)
    sim = SoftBodySimulator(args.model, params, max_batch=args.batch)
    sim.simulate(robots[:1], duration=1.0 / params.sample_rate)   # warm-up: compiles the kernel
    result = sim.simulate(robots)
    wall = result.wall_time
    voxels = int(sum(int((r > 0).sum()) for r in robots))
    out = {
        "model": args.model, "arch": info.arch, "res": args.res, "batch": args.batch, "robots": args.robots,
        "fill": args.fill if args.robots == "random" else 1.0, "voxels_total": voxels,
        "simulated_time_s": args.time, "fast_math": bool(args.fast_math), "threads": args.threads,
        "dt_min_s": float(result.dt.min()), "dt_max_s": float(result.dt.max()),
        "steps_per_episode_min": int(result.n_steps.min()), "steps_per_episode_max": int(result.n_steps.max()),
        "wall_s": wall, "voxel_steps": result.voxel_steps,
        "voxel_steps_per_s": result.voxel_steps / wall, "evaluations_per_s": args.batch / wall,
        "compile_excluded": True,
        "finite": bool(np.isfinite(result.com_trajectory).all()),
    }
    if args.json:
        print_json(out)
    else:
        print(f"physics {args.model} on {info.arch}: res {args.res}, batch {args.batch} ({args.robots}, {voxels} voxels), "
              f"{args.time:g} s simulated")
        print(f"  dt {out['dt_min_s']:.3e}-{out['dt_max_s']:.3e} s, {out['steps_per_episode_min']}-{out['steps_per_episode_max']} steps per episode")
        print(f"  {out['voxel_steps_per_s'] / 1e6:.2f} M voxel-steps/s, {out['evaluations_per_s']:.3f} evaluations/s "
              f"(wall {wall:.2f} s, compile time excluded by a warm-up run)")
    return 0
