"""GPU path: the same kernels on CUDA/Vulkan agree with the CPU. Skipped where no device exists."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

pytestmark = pytest.mark.gpu

SCRIPT = """
import json, sys
import numpy as np
from ss_taichi import runtime
info = runtime.init(sys.argv[1])
if sys.argv[1] == "gpu" and not info.is_gpu:
    print(json.dumps({"arch": info.arch})); sys.exit(0)
from ss_taichi.maze.evaluate import MazeEvaluator
from ss_taichi.maze.instances import resolve_maze
from ss_taichi.networks import random_network
rng = np.random.default_rng(0)
nets = [random_network(rng, max_hidden=4, max_links=30) for _ in range(256)]
r = MazeEvaluator([resolve_maze("hard")]).evaluate(nets, record_trajectory=True)
print(json.dumps({"arch": info.arch, "position": r.position.tolist(), "reached": r.reached_goal.tolist()}))
"""


def _run(arch: str) -> dict:
    proc = subprocess.run([sys.executable, "-c", SCRIPT, arch], capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_gpu_maze_kernel_agrees_with_cpu():
    gpu = _run("gpu")
    if "position" not in gpu:
        pytest.skip(f"no CUDA or Vulkan device (fell back to {gpu['arch']})")
    cpu = _run("cpu")
    gpu_pos, cpu_pos = np.array(gpu["position"]), np.array(cpu["position"])
    # GPU libm differs from glibc in the last bit; chaotic trajectories may amplify that, so compare
    # statistically: almost every robot ends within a unit of its CPU twin.
    assert (np.abs(gpu_pos - cpu_pos).max(axis=1) < 1.0).mean() >= 0.9
