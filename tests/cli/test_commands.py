"""Command-line smoke tests: replay, mazes path, the maze benchmark, and the GPU fallback."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

from ss_taichi.networks import random_network
from ss_taichi.run import main


def run(*args, check=True):
    proc = subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, cwd=REPO)
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def test_replay_json_prints_the_documented_keys(tmp_path):
    net = tmp_path / "net.json"
    random_network(np.random.default_rng(3)).save(net)
    proc = run("ss_taichi.run", "replay", "--maze", "hard", "--network", str(net), "--steps", "50", "--json")
    result = json.loads(proc.stdout)
    assert {"x", "y", "heading", "reached_goal", "steps", "trajectory"} <= set(result)
    assert result["steps"] == 50 and len(result["trajectory"]) == 51
    assert result["trajectory"][0] == [36.0, 184.0]
    assert [result["x"], result["y"]] == result["trajectory"][-1]


def test_replay_rejects_a_bad_network_in_one_line(tmp_path):
    net = tmp_path / "net.json"
    data = random_network(np.random.default_rng(3)).to_dict()
    data["nodes"] = data["nodes"][1:]  # drop the bias
    net.write_text(json.dumps(data))
    proc = run("ss_taichi.run", "replay", "--maze", "medium", "--network", str(net), check=False)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and str(net) in proc.stderr


def test_mazes_path_json():
    proc = run("ss_taichi.run", "mazes", "path", "medium", "--json")
    result = json.loads(proc.stdout)
    assert result["length"] == 240 and len(result["path"]) == 241
    assert run("ss_taichi.run", "mazes", "path", "hard").stdout.strip() == "360"


def test_bench_maze_json():
    proc = run("ss_taichi.bench", "maze", "--batch", "64", "--repeats", "1", "--json")
    result = json.loads(proc.stdout)
    assert result["batch"] == 64 and result["maze"] == "medium" and result["steps"] == 400
    assert result["evaluations_per_second"] > 0 and result["arch"] in ("x64", "arm64")


def test_gpu_request_falls_back_to_cpu_with_one_warning(tmp_path):
    net = tmp_path / "net.json"
    random_network(np.random.default_rng(4)).save(net)
    proc = run("ss_taichi.run", "replay", "--maze", "medium", "--network", str(net), "--steps", "5", "--json",
               "--arch", "gpu")
    json.loads(proc.stdout)  # stdout stays clean JSON
    if "no CUDA or Vulkan device" in proc.stderr:  # a CPU-only machine: exactly one line, nothing else
        assert proc.stderr.strip().splitlines() == [
            "warning: --arch gpu: no CUDA or Vulkan device found, running on the CPU"]


def test_usage_errors_are_one_line_with_exit_code_2():
    proc = run("ss_taichi.run", "mazes", "generate", "--subdivisions", "6-2", "--seed", "1", "--out", "x",
               check=False)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "--subdivisions" in proc.stderr
    proc = run("ss_taichi.bench", "maze", "--batch", "0", check=False)
    assert proc.returncode == 2 and proc.stderr.strip() == "error: --batch: expected a positive integer, got 0"


def test_bench_search_json():
    proc = run("ss_taichi.bench", "search", "--runs", "3", "--generations", "1", "--json")
    result = json.loads(proc.stdout)
    assert result["runs"] == 3 and result["evaluations"] == 3 * 250
    assert result["evaluations_per_second"] > 0 and result["simulation_seconds"] > 0


def test_bench_search_kernel_times_count_one_parents_choice_and_one_removal_per_birth():
    proc = run("ss_taichi.bench", "search", "--algo", "ns", "--runs", "2", "--generations", "2", "--fake-evaluator",
               "--kernel-times", "--json")
    result = json.loads(proc.stdout)
    assert result["births"] == 2 * 250  # the second generation's births, one per evaluation
    calls, seconds = result["kernel_calls"], result["kernel_seconds"]
    assert calls["_pick_parents_kernel"] == calls["_worst_slot"] == result["births"]
    assert calls["_mate_kernel"] + calls["_mutated_copy_kernel"] == result["births"]  # one offspring call a birth
    assert calls["_respeciate_kernel"] > 0
    assert 0 < sum(seconds.values()) < result["bookkeeping_seconds"]
    text = run("ss_taichi.bench", "search", "--algo", "ns", "--runs", "2", "--generations", "2", "--fake-evaluator",
               "--kernel-times").stdout
    assert "compiled kernels:" in text and "_pick_parents_kernel" in text
    proc = run("ss_taichi.bench", "search", "--kernel-times", "--workers", "2", check=False)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "--kernel-times" in proc.stderr


def test_bench_search_grown_grows_its_checkpoint_once_and_times_the_generations_after_it(tmp_path):
    ckpt = tmp_path / "grown.ckpt"
    argv = ["ss_taichi.bench", "search", "--algo", "os", "--runs", "2", "--generations", "1", "--fake-evaluator",
            "--grown", str(ckpt), "--grow-generations", "2", "--json"]
    first = json.loads(run(*argv).stdout)
    data = ckpt.read_bytes()
    again = json.loads(run(*argv).stdout)
    assert ckpt.read_bytes() == data  # reused, not grown again
    for result in (first, again):
        assert result["evaluations"] == 2 * 250 and result["rounds"] == 250  # only the timed generation counts
        assert result["grown_from"]["generation"] == 2 and result["grown_from"]["mean_connections"] > 0
    proc = run(*[a if a != "os" else "ns" for a in argv], check=False)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "'algorithm': 'os'" in proc.stderr


@pytest.mark.parametrize("argv,flag", [
    (["maze", "--seed", "-1"], "--seed"),
    (["maze", "--threads", "0"], "--threads"),
    (["maze", "--threads", "-1"], "--threads"),
    (["soft", "--seed", "-5"], "--seed"),
    (["mazes", "generate", "--count", "2", "--seed", "-1", "--out", "x"], "--seed"),
])
def test_negative_seeds_and_thread_counts_below_one_are_one_line_errors(argv, flag, capsys):
    """Before any work starts (no Taichi abort, no NumPy traceback): one usage line naming the flag, exit 2."""
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and err.count("\n") == 1 and flag in err and "Traceback" not in err


def test_parameter_errors_name_the_flag_users_type(tmp_path, capsys):
    assert main(["maze", "--population", "0", "--runs", "1", "--no-progress", "--out", str(tmp_path / "m")]) == 2
    err = capsys.readouterr().err
    assert "--population:" in err and "--population-size" not in err


def test_bench_help_describes_every_flag(capsys):
    """``bench maze --help`` has a description; ``bench physics --help`` explains --model, --seed and --json."""
    from ss_taichi.bench import main as bench

    with pytest.raises(SystemExit):
        bench(["maze", "--help"])
    assert "Maze raycaster throughput" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        bench(["physics", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for explained in ("--model {mass-spring,fem} simulation model", "--seed SEED seed of the random robots",
                      "--json print the result as one JSON object"):
        assert explained in text
