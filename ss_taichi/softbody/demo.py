"""Walking demo for docs/softbody.md: ``python -m ss_taichi.softbody.demo [--robot F] [--out PNG]``.

Simulates one robot file (default ``examples/robots/walker.json``) for the thesis episode (0.4 s,
100 Hz COM samples) with both models and writes a ground-plane / height-over-time plot
(matplotlib, Agg backend) and a JSON summary on stdout.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from pathlib import Path

from ss_taichi import runtime
from ss_taichi.softbody.analysis import displacement_body_lengths
from ss_taichi.softbody.robot import load_robot

__all__ = ["main"]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m ss_taichi.softbody.demo", description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default=str(Path(__file__).resolve().parents[2] / "examples" / "robots" / "walker.json"))
    parser.add_argument("--out", default=None, help="PNG to write (default: no plot)")
    parser.add_argument("--arch", default="cpu")
    args = parser.parse_args(argv)

    robot = load_robot(args.robot)
    with contextlib.redirect_stdout(sys.stderr):
        runtime.init(args.arch)
    from ss_taichi.physics.softbody import SoftBodySimulator  # noqa: PLC0415  (Taichi import cost)

    results = {}
    for model in ("mass-spring", "fem"):
        sim = SoftBodySimulator(model)
        res = sim.simulate([robot])
        results[model] = res
    summary = {
        model: {"dt": float(r.dt[0]), "n_steps": int(r.n_steps[0]),
                "displacement_body_lengths": displacement_body_lengths(r.com_trajectory[0], robot, 1e-3),
                "com_start_mm": [round(1e3 * c, 4) for c in r.com_trajectory[0, 0]],
                "com_end_mm": [round(1e3 * c, 4) for c in r.com_trajectory[0, -1]]}
        for model, r in results.items()
    }
    print(json.dumps(summary, indent=1))
    if args.out:
        import matplotlib  # noqa: PLC0415
        import numpy as np  # noqa: PLC0415

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt  # noqa: PLC0415

        fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
        for model, r in results.items():
            traj = 1e3 * (r.com_trajectory[0] - r.com_trajectory[0, 0])
            axes[0].plot(r.sample_times, np.hypot(traj[:, 0], traj[:, 1]), marker=".", label=model)
            axes[1].plot(r.sample_times, traj[:, 2], label=model)
        axes[0].set_xlabel("t (s)")
        axes[0].set_ylabel("ground-plane COM displacement (mm)")
        axes[0].set_title("COM displacement from start, 100 Hz")
        axes[1].set_xlabel("t (s)")
        axes[1].set_ylabel("COM height change (mm)")
        axes[1].set_title("COM height")
        for ax in axes:
            ax.grid(alpha=0.3)
            ax.legend()
        fig.suptitle(f"{Path(args.robot).name}: 0.4 s, 40 Hz actuation")
        fig.tight_layout()
        fig.savefig(args.out, dpi=90)
    return 0


if __name__ == "__main__":
    sys.exit(main())
