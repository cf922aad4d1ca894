"""``python -m ss_taichi.run maze``: results, determinism, checkpoint/resume, and parameter errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ss_taichi.run import main

TINY = ["maze", "--maze", "medium", "--runs", "3", "--population", "40", "--generations", "4", "--k-ss", "10",
        "--steps", "120", "--no-progress"]


def run_cli(tmp_path, name, *extra):
    out = tmp_path / name
    code = main(TINY + ["--out", str(out), *extra])
    return code, out


def load(out):
    results = json.loads((out / "results.json").read_text())
    positions = np.load(out / "positions.npz")
    return results, {k: positions[k] for k in positions.files}


@pytest.mark.parametrize("algo", ["ss", "ns", "os"])
def test_tiny_run_writes_results_and_records_the_seed(taichi_cpu, tmp_path, algo):
    code, out = run_cli(tmp_path, algo, "--algo", algo, "--seed", "5")
    assert code == 0
    config = json.loads((out / "config.json").read_text())
    assert config["seed"] == 5 and config["params"]["algorithm"] == algo
    assert config["params"]["population_size"] == 40 and config["params"]["episode_steps"] == 120
    results, positions = load(out)
    summary, runs = results["summary"], results["runs"]
    assert summary["runs"] == 3 and len(runs) == 3 and summary["max_evaluations"] == 160
    for row in runs:
        assert row["evaluations"] <= 160
        assert positions[f"run_{row['run']:03d}"].shape == (row["evaluations"], 2)
        assert (out / "runs" / f"run_{row['run']:03d}_champion.json").exists()
    assert summary["successes"] == sum(r["solved"] for r in runs)


def test_same_seed_same_results_and_resume_equals_uninterrupted(taichi_cpu, tmp_path):
    assert run_cli(tmp_path, "a", "--seed", "9")[0] == 0
    assert run_cli(tmp_path, "b", "--seed", "9")[0] == 0
    code, out_c = run_cli(tmp_path, "c", "--seed", "9", "--max-rounds", "25")
    assert code == 0 and (out_c / "checkpoint.pkl").exists() and not (out_c / "results.json").exists()
    assert main(TINY + ["--out", str(out_c), "--resume"]) == 0
    (ra, pa), (rb, pb), (rc, pc) = load(tmp_path / "a"), load(tmp_path / "b"), load(out_c)
    assert ra["runs"] == rb["runs"] == rc["runs"]
    for key in pa:
        np.testing.assert_array_equal(pa[key], pb[key])
        np.testing.assert_array_equal(pa[key], pc[key])
    assert run_cli(tmp_path, "d", "--seed", "10")[0] == 0
    _, pd = load(tmp_path / "d")
    assert not all(np.array_equal(pa[k], pd[k]) for k in pa)


@pytest.mark.parametrize("extra, flag", [
    (["--n-ss", "50"], "--n-ss"),
    (["--lam", "1.5"], "--lam"),
    (["--set", "no_such_parameter=3"], "--set no_such_parameter:"),  # the flag typed, not one that does not exist
    (["--runs", "0"], "--runs"),
])
def test_bad_parameters_are_one_line_errors(taichi_cpu, tmp_path, capsys, extra, flag):
    code, _ = run_cli(tmp_path, "bad", *extra)
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {flag}"), err


def test_refuses_to_overwrite_a_run(taichi_cpu, tmp_path, capsys):
    assert run_cli(tmp_path, "x", "--seed", "1", "--max-rounds", "2")[0] == 0
    capsys.readouterr()
    assert run_cli(tmp_path, "x", "--seed", "1")[0] == 2
    assert "--resume" in capsys.readouterr().err


def test_worker_processes_give_identical_results_and_resume(taichi_cpu, tmp_path):
    assert run_cli(tmp_path, "serial", "--seed", "4")[0] == 0
    assert run_cli(tmp_path, "parallel", "--seed", "4", "--workers", "2", "--max-rounds", "20")[0] == 0
    assert main(TINY + ["--out", str(tmp_path / "parallel"), "--resume"]) == 0
    (rs, ps), (rp, pp) = load(tmp_path / "serial"), load(tmp_path / "parallel")
    assert rs["runs"] == rp["runs"]
    for key in ps:
        np.testing.assert_array_equal(ps[key], pp[key])


def test_a_directory_being_written_is_refused_to_a_second_writer(taichi_cpu, tmp_path, capsys):
    """Two writers on one ``--out`` (a new run, or a ``--resume`` of a run still going): the second gets one line
    naming the holder's pid and exit 2, and the first's files are untouched; once the holder is gone (here killed
    with SIGKILL) the directory is free again."""
    import os
    import signal

    from test_files import hold_in_subprocess

    assert run_cli(tmp_path, "run", "--seed", "1", "--max-rounds", "2")[0] == 0
    before = {p.name: p.read_bytes() for p in (tmp_path / "run").iterdir() if p.is_file() and p.name != ".lock"}
    capsys.readouterr()
    holder = hold_in_subprocess(tmp_path / "run")
    try:
        assert run_cli(tmp_path, "run", "--seed", "1", "--resume")[0] == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"pid {holder.pid}" in err and "Traceback" not in err
        (tmp_path / "fresh").mkdir()
        other = hold_in_subprocess(tmp_path / "fresh")
        try:
            assert run_cli(tmp_path, "fresh", "--seed", "2")[0] == 2
            assert f"pid {other.pid}" in capsys.readouterr().err
            assert not (tmp_path / "fresh" / "config.json").exists()
        finally:
            other.kill()
            other.wait()
    finally:
        os.kill(holder.pid, signal.SIGKILL)
        holder.wait()
    assert {p.name: p.read_bytes() for p in (tmp_path / "run").iterdir() if p.is_file() and p.name != ".lock"} == before
    assert run_cli(tmp_path, "run", "--seed", "1", "--resume")[0] == 0  # no stale lock after kill -9
    assert (tmp_path / "run" / "results.json").exists()
