"""``python -m ss_taichi.run simulate``: simulate one robot file and report its trajectory.

Prints the centre-of-mass trajectory (100 Hz by default), the ground-plane displacement in body
lengths (largest bounding-box dimension of the filled voxels × voxel size; thesis Fig. 4.11a),
the number of steps, dt and the wall time. Bad robot files exit with status 2 and one line.
"""

from __future__ import annotations

import argparse
import math
import time

from ss_taichi.cli.common import add_arch_flag, print_json, start_runtime
from ss_taichi.errors import InputError
from ss_taichi.physics.softbody_params import SoftBodyParams

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser("simulate", help="simulate a voxel soft robot (ss_taichi.robot/1 file)",
                                   description=__doc__.splitlines()[0])
    parser.add_argument("--robot", required=True, help="robot file (JSON, format ss_taichi.robot/1)")
    parser.add_argument("--model", choices=("mass-spring", "fem"), default="mass-spring", help="physics model (default mass-spring)")
    parser.add_argument("--time", type=float, default=None, help="simulated seconds (default 0.4, thesis Table A.5)")
    parser.add_argument("--sample-rate", type=float, default=None, help="COM samples per second (default 100)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a summary")
    add_arch_flag(parser)
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    from ss_taichi.softbody.analysis import displacement_body_lengths, ground_displacement  # noqa: PLC0415  (NumPy import cost)
    from ss_taichi.softbody.robot import body_length, load_robot  # noqa: PLC0415  (NumPy import cost)

    robot = load_robot(args.robot)
    changes = {}
    if args.time is not None:
        if not (math.isfinite(args.time) and args.time > 0):
            raise InputError("--time", "", f"expected a number of seconds > 0, got {args.time}")
        changes["duration"] = float(args.time)
    if args.sample_rate is not None:
        if not (math.isfinite(args.sample_rate) and args.sample_rate > 0):
            raise InputError("--sample-rate", "", f"expected a rate in Hz > 0, got {args.sample_rate}")
        changes["sample_rate"] = float(args.sample_rate)
    params = SoftBodyParams(**changes)
    info = start_runtime(args)
    from ss_taichi.physics.softbody import SoftBodySimulator  # noqa: PLC0415  (Taichi, NumPy import cost)

    sim = SoftBodySimulator(args.model, params, max_batch=1)
    t0 = time.perf_counter()
    result = sim.simulate([robot])
    wall = time.perf_counter() - t0
    traj = result.com_trajectory[0]
    disp = float(ground_displacement(traj))
    blen = body_length(robot, params.voxel_size)
    out = {
        "robot": str(args.robot), "model": args.model, "arch": info.arch, "shape": list(robot.shape),
        "n_voxels": int((robot > 0).sum()), "time": params.duration, "sample_rate": params.sample_rate,
        "dt": float(result.dt[0]), "n_steps": int(result.n_steps[0]),
        "displacement_m": disp, "body_length_m": blen,
        "body_length_definition": "largest bounding-box dimension of the filled voxels x voxel size",
        "displacement_body_lengths": displacement_body_lengths(traj, robot, params.voxel_size),
        "wall_time_s": wall, "kernel_time_s": result.wall_time,
        "sample_times": [float(t) for t in result.sample_times],
        "com_trajectory": [[float(c) for c in p] for p in traj],
    }
    if args.json:
        print_json(out)
    else:
        print(f"{args.robot}: {out['n_voxels']} voxels, shape {out['shape']}, model {args.model} on {info.arch}")
        print(f"  {out['n_steps']} steps of dt = {out['dt']:.3e} s over {params.duration:g} s; wall {wall:.2f} s (includes compile)")
        print(f"  COM start ({traj[0][0]:.5f}, {traj[0][1]:.5f}, {traj[0][2]:.5f}) m -> end ({traj[-1][0]:.5f}, {traj[-1][1]:.5f}, {traj[-1][2]:.5f}) m")
        print(f"  ground-plane displacement {disp * 1e3:.3f} mm = {out['displacement_body_lengths']:.3f} body lengths "
              f"(body length {blen * 1e3:.1f} mm)")
    return 0
