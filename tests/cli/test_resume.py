"""``run maze --resume --out DIR`` and ``run soft --resume --out DIR`` alone continue a run with its recorded flags;
a contradicting flag, another domain's directory, a corrupt checkpoint or record is one line (exit 2) that loses
nothing; the run's time adds up over the processes that advanced it."""

from __future__ import annotations

import json
import shutil

import pytest

from ss_taichi.run import main

MAZE = ["maze", "--maze", "medium", "--runs", "2", "--population", "40", "--generations", "4", "--k-ss", "10",
        "--steps", "120", "--no-progress", "--seed", "9"]
SOFT = ["soft", "--res", "3", "--population", "6", "--k-ss", "3", "--n-ss", "2", "--generations", "3",
        "--no-progress", "--seed", "3"]


def snapshot(directory):
    """Every file's bytes (the lock file aside): what a refused command must leave as it was."""
    return {str(p.relative_to(directory)): p.read_bytes() for p in directory.rglob("*")
            if p.is_file() and p.name != ".lock"}


def one_error_line(capsys) -> str:
    """The one line on stderr (besides ``run soft``'s announced run time, printed before the run starts)."""
    err = "".join(line for line in capsys.readouterr().err.splitlines(keepends=True)
                  if not line.startswith("estimated run time: "))
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err.strip()


@pytest.fixture(scope="module")
def stopped_runs(tmp_path_factory):
    """A maze run stopped after 20 rounds, a soft run stopped after 1 generation, and the maze run finished
    without a stop (the reference)."""
    root = tmp_path_factory.mktemp("runs")
    assert main([*MAZE, "--out", str(root / "maze"), "--max-rounds", "20"]) == 0
    assert main([*SOFT, "--out", str(root / "soft"), "--max-generations", "1"]) == 0
    assert main([*MAZE, "--out", str(root / "maze-straight")]) == 0
    return root


def copy_of(stopped_runs, tmp_path, name):
    return shutil.copytree(stopped_runs / name, tmp_path / name)


def test_maze_resume_alone_takes_the_recorded_flags(taichi_cpu, stopped_runs, tmp_path):
    out = copy_of(stopped_runs, tmp_path, "maze")
    assert main(["maze", "--resume", "--out", str(out), "--no-progress"]) == 0
    resumed = json.loads((out / "results.json").read_text())
    straight = json.loads((stopped_runs / "maze-straight" / "results.json").read_text())
    assert resumed["runs"] == straight["runs"]
    assert (out / "positions.npz").read_bytes() == (stopped_runs / "maze-straight" / "positions.npz").read_bytes()


def test_soft_resume_alone_takes_the_recorded_flags(taichi_cpu, stopped_runs, tmp_path):
    out = copy_of(stopped_runs, tmp_path, "soft")
    assert main(["soft", "--resume", "--out", str(out), "--no-progress"]) == 0
    results = json.loads((out / "results.json").read_text())
    assert results["complete"] and results["runs"][0]["generations"] == 3
    assert main([*SOFT, "--out", str(tmp_path / "straight")]) == 0
    assert results["runs"] == json.loads((tmp_path / "straight" / "results.json").read_text())["runs"]


@pytest.mark.parametrize("extra, flag, recorded", [
    (["--seed", "4"], "--seed", "--seed 9"),
    (["--algo", "ns"], "--algo", "--algo ss"),
    (["--runs", "3"], "--runs", "--runs 2"),
    (["--maze", "hard"], "--maze", "--maze medium"),
    (["--generations", "5"], "--generations", "--generations 4"),
    (["--steps", "100"], "--steps", "--steps 120"),
    (["--set", "k_ss=3"], "--set k_ss", "--set k_ss=10"),
])
def test_a_maze_flag_that_contradicts_the_record_is_refused(taichi_cpu, stopped_runs, tmp_path, capsys, extra,
                                                            flag, recorded):
    out = copy_of(stopped_runs, tmp_path, "maze")
    before = snapshot(out)
    capsys.readouterr()
    assert main(["maze", "--resume", "--out", str(out), *extra]) == 2
    err = one_error_line(capsys)
    assert err.startswith(f"error: {flag}:") and f"recorded with {recorded};" in err
    assert snapshot(out) == before


def test_a_flag_with_the_recorded_value_is_accepted(taichi_cpu, stopped_runs, tmp_path):
    out = copy_of(stopped_runs, tmp_path, "maze")
    assert main(["maze", "--resume", "--out", str(out), "--seed", "9", "--generations", "4", "--n-ns", "15",
                 "--set", "k_ss=10", "--no-progress", "--max-rounds", "1"]) == 0


def test_a_run_recorded_before_a_parameter_existed_resumes_with_its_old_behaviour(taichi_cpu, stopped_runs, tmp_path,
                                                                                   capsys):
    """A config.json written before a parameter existed (here surprise_predict_from): ``--resume`` alone continues
    (its checkpoint's parameters read the value from before, SearchParams.BEFORE_IT_EXISTED); asking for the new
    behaviour is refused."""
    out = copy_of(stopped_runs, tmp_path, "maze")
    config = json.loads((out / "config.json").read_text())
    del config["params"]["surprise_predict_from"]
    (out / "config.json").write_text(json.dumps(config, indent=1) + "\n")
    before = snapshot(out)
    capsys.readouterr()
    assert main(["maze", "--resume", "--out", str(out), "--set", "surprise_predict_from=previous"]) == 2
    assert "started with other parameters" in one_error_line(capsys)
    assert snapshot(out) == before
    assert main(["maze", "--resume", "--out", str(out), "--set", "surprise_predict_from=newest", "--no-progress",
                 "--max-rounds", "1"]) == 0
    assert main(["maze", "--resume", "--out", str(out), "--no-progress"]) == 0


def test_a_soft_flag_that_contradicts_the_record_is_refused(taichi_cpu, stopped_runs, tmp_path, capsys):
    out = copy_of(stopped_runs, tmp_path, "soft")
    before = snapshot(out)
    capsys.readouterr()
    assert main(["soft", "--resume", "--out", str(out), "--res", "4"]) == 2
    assert one_error_line(capsys).startswith("error: --res:")
    assert main(["soft", "--resume", "--out", str(out), "--algo", "ns"]) == 2
    assert "recorded with --algo ns-ss;" in one_error_line(capsys)
    assert snapshot(out) == before


@pytest.mark.parametrize("command, name, owner", [("maze", "soft", "soft"), ("soft", "maze", "maze")])
def test_another_domains_directory_is_refused_before_unpickling(taichi_cpu, stopped_runs, tmp_path, capsys, command,
                                                               name, owner):
    out = copy_of(stopped_runs, tmp_path, name)
    (out / "checkpoint.pkl").write_bytes(b"not a pickle")  # never read: the record says whose run it is
    capsys.readouterr()
    assert main([command, "--resume", "--out", str(out)]) == 2
    err = one_error_line(capsys)
    assert f"holds a `run {owner}` run" in err and f"ss_taichi.run {owner} --resume --out {out}" in err


@pytest.mark.parametrize("command, name", [("maze", "maze"), ("soft", "soft")])
def test_a_truncated_checkpoint_is_one_line_naming_it(taichi_cpu, stopped_runs, tmp_path, capsys, command, name):
    out = copy_of(stopped_runs, tmp_path, name)
    checkpoint = out / "checkpoint.pkl"
    checkpoint.write_bytes(checkpoint.read_bytes()[:200])
    before = snapshot(out)
    capsys.readouterr()
    assert main([command, "--resume", "--out", str(out)]) == 2
    err = one_error_line(capsys)
    assert err.startswith(f"error: {checkpoint}:") and "left unchanged" in err
    assert snapshot(out) == before


@pytest.mark.parametrize("text", ['{"command": ', "[1, 2]", '{"seed": 1}'])
def test_a_malformed_record_is_one_line_naming_it(taichi_cpu, stopped_runs, tmp_path, capsys, text):
    out = copy_of(stopped_runs, tmp_path, "maze")
    (out / "config.json").write_text(text)
    before = snapshot(out)
    capsys.readouterr()
    assert main(["maze", "--resume", "--out", str(out)]) == 2
    assert one_error_line(capsys).startswith(f"error: {out / 'config.json'}:")
    assert snapshot(out) == before


def test_a_record_without_flags_resumes_with_the_whole_command(taichi_cpu, stopped_runs, tmp_path, capsys):
    """Run directories written before flags were recorded: the original command with --resume, as before."""
    out = copy_of(stopped_runs, tmp_path, "maze")
    config = json.loads((out / "config.json").read_text())
    del config["flags"]
    (out / "config.json").write_text(json.dumps(config))
    capsys.readouterr()
    assert main(["maze", "--resume", "--out", str(out)]) == 2
    assert "other parameters" in one_error_line(capsys)
    assert main([*MAZE, "--resume", "--out", str(out), "--max-rounds", "1"]) == 0


def test_timings_add_up_over_resumed_processes(taichi_cpu, stopped_runs, tmp_path):
    """The earlier processes' time (config.json's ``elapsed``) counts in results.json; resuming a finished run
    does not reset it."""
    out = copy_of(stopped_runs, tmp_path, "maze")
    config = json.loads((out / "config.json").read_text())
    assert config["elapsed"]["seconds"] > 0 and config["elapsed"]["evaluations"] > 0
    config["elapsed"] = {"seconds": 1000.0, "evaluations": config["elapsed"]["evaluations"]}
    (out / "config.json").write_text(json.dumps(config))
    assert main(["maze", "--resume", "--out", str(out), "--no-progress"]) == 0
    summary = json.loads((out / "results.json").read_text())["summary"]
    assert 1000 < summary["seconds"] < 1100
    assert summary["evaluations_per_second"] == pytest.approx(summary["evaluations"] / summary["seconds"])
    assert main(["maze", "--resume", "--out", str(out), "--no-progress"]) == 0  # already finished
    again = json.loads((out / "results.json").read_text())["summary"]
    assert again["seconds"] >= summary["seconds"] and again["runs"] == summary["runs"]

