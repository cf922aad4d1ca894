"""``run experiment --backend ray`` against a real Ray head on 127.0.0.1: same results as the local backend."""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

ray = pytest.importorskip("ray", reason="ray is not installed (pip install -e '.[ray]')")

from ss_taichi.experiment.store import Store, result_snapshot, snapshots_equal  # noqa: E402
from ss_taichi.run import main  # noqa: E402

TINY = """
name = "tiny-ray"
seed = 11
runs = 3
algorithms = ["ss", "os"]
[maze]
mazes = ["hard"]
[params]
population_size = 30
generations = 4
episode_steps = 100
k_ss = 8
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for_port(port: int, proc: subprocess.Popen, timeout: float = 90.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise RuntimeError(f"ray start exited with status {proc.returncode}")
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.5)
    raise TimeoutError(f"no Ray head on 127.0.0.1:{port} after {timeout:.0f} s")


@pytest.fixture
def ray_head(monkeypatch):
    """A Ray head (2 CPUs, 100 MB object store) in its own process group, stopped by that group's id.

    Ray >= 2.61 requires token authentication on every cluster (older versions ignore these variables): the head
    and this test's driver share a fresh token through ``RAY_AUTH_MODE``/``RAY_AUTH_TOKEN``."""
    monkeypatch.setenv("RAY_AUTH_MODE", "token")
    monkeypatch.setenv("RAY_AUTH_TOKEN", secrets.token_hex(16))
    ray_bin = Path(sys.executable).with_name("ray")
    if not ray_bin.exists():
        pytest.skip(f"no ray executable next to {sys.executable}")
    port = _free_port()
    temp = tempfile.mkdtemp(prefix="ssray", dir="/tmp")  # short: Ray's socket paths must stay < 108 characters
    cmd = [str(ray_bin), "start", "--head", f"--port={port}", "--node-ip-address=127.0.0.1", "--num-cpus=2",
           "--object-store-memory=100000000", "--include-dashboard=false", "--disable-usage-stats",
           f"--dashboard-agent-listen-port={_free_port()}",
           f"--temp-dir={temp}", "--block"]
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0")
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                            env=env)
    try:
        _wait_for_port(port, proc)
        yield f"127.0.0.1:{port}"
    finally:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=3)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            pass
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # the head's own children (gcs, raylet, workers) share the group
        except ProcessLookupError:
            pass
        shutil.rmtree(temp, ignore_errors=True)


def test_ray_backend_equals_local_backend(taichi_cpu, tmp_path, ray_head):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    base = ["experiment", str(path), "--no-progress"]
    assert main(base + ["--out", str(tmp_path / "local")]) == 0
    assert main(base + ["--out", str(tmp_path / "ray"), "--backend", "ray", "--address", ray_head,
                        "--batch-runs", "2"]) == 0
    with Store(tmp_path / "local") as a, Store(tmp_path / "ray") as b:
        sa, sb = result_snapshot(a), result_snapshot(b)
        assert {r["backend"] for r in b.runs()} == {"ray"}
    assert len(sa) == 6 and snapshots_equal(sa, sb)
