"""``run maze --algo me|ns-me|ss-me``, ``run soft --algo ...`` and experiment files run MAP-Elites on the real
simulators: seeded, resumable from a stopped run's checkpoint to the same result, the QD metrics in the results;
without pyribs, one line naming the ``qd`` extra and exit code 2."""

from __future__ import annotations

import csv
import json

import numpy as np

from ss_taichi.evo import algorithms
from ss_taichi.experiment.config import load_experiment
from ss_taichi.experiment.store import Store
from ss_taichi.run import main

MAZE = ["maze", "--maze", "medium", "--algo", "ss-me", "--runs", "2", "--population", "20", "--generations", "4",
        "--k-ss", "5", "--steps", "100", "--no-progress", "--seed", "9"]
SOFT = ["soft", "--algo", "ss-me,ns", "--res", "3", "--population", "6", "--k-ss", "3", "--n-ss", "2",
        "--generations", "3", "--no-progress", "--seed", "3"]


def test_maze_map_elites_resumes_to_the_straight_run_and_reports_qd_metrics(taichi_cpu, tmp_path):
    assert main([*MAZE, "--out", str(tmp_path / "straight")]) == 0
    assert main([*MAZE, "--out", str(tmp_path / "stopped"), "--max-rounds", "2"]) == 0
    assert not (tmp_path / "stopped" / "results.json").exists()
    assert main(["maze", "--resume", "--out", str(tmp_path / "stopped"), "--no-progress"]) == 0
    straight = json.loads((tmp_path / "straight" / "results.json").read_text())
    resumed = json.loads((tmp_path / "stopped" / "results.json").read_text())
    assert resumed["runs"] == straight["runs"]
    assert (tmp_path / "stopped" / "positions.npz").read_bytes() == (tmp_path / "straight" /
                                                                     "positions.npz").read_bytes()
    summary = straight["summary"]
    assert 0 < summary["mean_coverage"] <= 1 and summary["mean_qd_score"] > 0 and summary["mean_elites"] >= 1
    for run in straight["runs"]:
        assert run["evaluations"] <= 80 and (run["evaluations_to_solve"] is None) == (not run["solved"])
    with open(tmp_path / "straight" / "runs" / "run_000_generations.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert {"qd_score", "coverage", "elites", "best_distance"} <= set(rows[0])
    assert int(rows[0]["evaluations"]) == 20 and float(rows[-1]["coverage"]) >= float(rows[0]["coverage"])


def test_soft_map_elites_beside_another_algorithm_resumes_to_the_straight_run(taichi_cpu, tmp_path):
    assert main([*SOFT, "--out", str(tmp_path / "straight")]) == 0
    assert main([*SOFT, "--out", str(tmp_path / "stopped"), "--max-generations", "1"]) == 0
    assert main(["soft", "--resume", "--out", str(tmp_path / "stopped"), "--no-progress"]) == 0
    straight = json.loads((tmp_path / "straight" / "results.json").read_text())
    assert json.loads((tmp_path / "stopped" / "results.json").read_text())["runs"] == straight["runs"]
    assert [r["algorithm"] for r in straight["runs"]] == ["ss-me", "ns"]
    with open(tmp_path / "straight" / "runs" / "000-ss-me" / "history.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 3 and {"qd_score", "coverage", "elites"} <= set(rows[0])


EXPERIMENT = """
name = "me"
seed = 5
runs = 2
algorithms = ["me", "ns-me"]
[maze]
mazes = ["medium"]
[params]
population_size = 20
generations = 3
episode_steps = 100
me_bins = 10
"""


def test_an_experiment_file_runs_map_elites_and_stores_its_qd_metrics(taichi_cpu, tmp_path):
    path = tmp_path / "me.toml"
    path.write_text(EXPERIMENT)
    assert main(["experiment", str(path), "--out", str(tmp_path / "exp"), "--no-progress"]) == 0
    exp = load_experiment(path)
    cell = next(c for c in exp.cells if c.algorithm == "ns-me")
    assert cell.params.me_bins == 10
    assert main(["maze", "--maze", "medium", "--algo", "ns-me", "--runs", "2", "--population", "20",
                 "--generations", "3", "--steps", "100", "--set", "me_bins=10", "--no-progress",
                 "--seed", str(cell.seed), "--out", str(tmp_path / "maze")]) == 0
    positions = np.load(tmp_path / "maze" / "positions.npz")
    with Store(tmp_path / "exp") as store:
        rows = store.runs(cell=cell.key)
        assert len(store.runs()) == 4 and len(rows) == 2
        for row in rows:
            metrics = json.loads(row["metrics"]) if isinstance(row["metrics"], str) else row["metrics"]
            assert 0 < metrics["coverage"] <= 1 and metrics["elites"] <= 100
            np.testing.assert_array_equal(store.array(cell.key, row["run_index"], "positions"),
                                          positions[f"run_{row['run_index']:03d}"])
        coverage = [json.loads(r["metrics"])["coverage"] if isinstance(r["metrics"], str) else r["metrics"]["coverage"]
                    for r in rows]
    # the report tables the archives' metrics of the MAP-Elites cells: the ns-me row is the mean of its two runs
    from ss_taichi.report import main as report_main

    assert report_main([str(tmp_path / "exp"), "--out", str(tmp_path / "rep"), "--no-heatmaps"]) == 0
    table = (tmp_path / "rep" / "quality_diversity.md").read_text().splitlines()
    assert table[0].startswith("| maze | algorithm | runs | QD score | coverage")
    ns_me = next(line.split(" | ") for line in table if "| ns-me |" in line)
    assert ns_me[2] == "2" and ns_me[4].startswith(f"{np.mean(coverage) * 100:.1f} ± ")
    assert "### Quality diversity (MAP-Elites)" in (tmp_path / "rep" / "index.md").read_text()


def test_without_pyribs_map_elites_is_one_line_naming_the_extra_and_exit_code_2(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(algorithms, "pyribs_available", lambda: False)
    capsys.readouterr()
    assert main([*MAZE, "--algo", "me", "--out", str(tmp_path / "m")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and "pip install 'ss_taichi[qd]'" in err, err
    assert main([*SOFT, "--algo", "ns-me", "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    assert "pip install 'ss_taichi[qd]'" in err.splitlines()[-1] and "Traceback" not in err, err


def test_maze_map_elites_with_several_workers_is_one_line_and_exit_code_2(tmp_path, capsys):
    """MAP-Elites has no process-parallel driver: --workers 2 is refused, not silently run in one process."""
    assert main([*MAZE, "--workers", "2", "--out", str(tmp_path / "m")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--workers" in err[0] and "one process" in err[0]
    assert not (tmp_path / "m").exists()
