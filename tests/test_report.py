"""``python -m ss_taichi.report``: the analyses (entropy, robustness, tournament, Tukey HSD) and the written report."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ss_taichi.experiment import analysis as A
from ss_taichi.report import main as report_main
from ss_taichi.run import main


def test_entropy_follows_table_4_1():
    assert A.position_entropy(np.ones((10, 20))) == pytest.approx(1.0)
    one = np.zeros((10, 20))
    one[3, 4] = 50
    assert A.position_entropy(one) == 0.0
    two = np.zeros(8)
    two[:2] = 5
    assert A.position_entropy(two) == pytest.approx(math.log(2) / math.log(8))
    grid = A.visit_grid(np.array([[0.5, 0.5], [9.9, 4.9], [9.9, 4.9], [-3.0, 100.0]]), (0, 0, 10, 5), 5.0)
    assert grid.shape == (1, 2) and grid.tolist() == [[2, 2]]


def _row(solved_at, budget=100):
    return {"evaluations_to_solve": solved_at, "max_evaluations": budget, "solved": solved_at is not None,
            "connections": 10.0, "hidden_nodes": 1.0}


def test_robustness_efficiency_and_tournament():
    rows = [_row(10), _row(50), _row(None), _row(50)]
    assert A.robustness_curve(rows, [0, 10, 49, 50, 100]).tolist() == [0, 1, 1, 3, 3]
    e = A.efficiency(rows)
    assert e["successes"] == 3 and e["mean_evaluations_unsolved_at_budget"] == pytest.approx(52.5)
    assert e["mean_evaluations_to_solve"] == pytest.approx(110 / 3)
    t = A.tournament({"m1": {"a": 5, "b": 3, "c": 3}, "m2": {"a": 1, "b": 2, "c": 0}}, ["a", "b", "c"])
    assert t[0, 1] == 50 and t[1, 0] == 50 and t[0, 2] == 100 and t[2, 0] == 0 and t[1, 2] == 50
    assert t[0, 3] == pytest.approx(75) and t[3, 0] == pytest.approx(25) and math.isnan(t[0, 0])


def test_tukey_separates_clearly_different_groups():
    rng = np.random.default_rng(0)
    out = A.tukey({"x": rng.normal(0, 1, 30), "y": rng.normal(0.1, 1, 30), "z": rng.normal(5, 1, 30)})
    p = {(r["a"], r["b"]): r["p"] for r in out}
    assert p["x", "z"] < 1e-6 and p["y", "z"] < 1e-6 and p["x", "y"] > 0.05


def test_difference_tests_hand_computed():
    # Fisher: 2 of 2 solved against 0 of 2; the hypergeometric tables as extreme are a = 2 and a = 0, 1/6 each
    d = A.difference_tests([_row(10), _row(20)], [_row(None), _row(None)])
    assert d["fisher_p"] == pytest.approx(1 / 3)
    # Mann-Whitney: 1, 2, 3 all below 4, 5, 6: U = 0, the one arrangement of 20 in each tail
    d = A.difference_tests([_row(1), _row(2), _row(3)], [_row(6), _row(4), _row(5)])
    assert d["mann_whitney_p"] == pytest.approx(2 / 20) and d["fisher_p"] == 1.0
    # unsolved runs rank at the budget: 3 solved runs against 3 unsolved ones are the same U = 0 arrangement
    assert A.difference_tests([_row(1), _row(2), _row(3)], [_row(None, 7), _row(None, 8), _row(None, 9)])[
        "mann_whitney_p"] == pytest.approx(2 / 20)
    same = A.difference_tests([_row(None), _row(None)], [_row(None)])
    assert same == {"fisher_p": 1.0, "mann_whitney_p": 1.0}
    assert all(math.isnan(v) for v in A.difference_tests([], [_row(5)]).values())


def test_tests_against_a_quoted_result_hand_computed():
    from scipy import stats

    rows = [_row(10), _row(20), _row(None), _row(None)]   # budget-counted: 10, 20, 100, 100
    # Fisher: 2 of 4 against 0 of 4; tables as extreme: a = 2 and a = 0, 15/70 each
    p = A.tests_against_quoted(rows, successes=(0, 4))
    assert p["fisher_p"] == pytest.approx(30 / 70) and math.isnan(p["welch_p"])
    # Welch against runs 40, 50, 60 known only as "50 ± t(0.975, 2) * 10 / sqrt(3)" over 3 runs
    ci = stats.t.ppf(0.975, 2) * 10 / math.sqrt(3)
    p = A.tests_against_quoted(rows, mean_ci=(50.0, ci), runs=3)
    welch = stats.ttest_ind([10, 20, 100, 100], [40, 50, 60], equal_var=False).pvalue
    assert p["welch_p"] == pytest.approx(welch, rel=1e-9) and math.isnan(p["fisher_p"])
    assert all(math.isnan(v) for v in A.tests_against_quoted([], successes=(1, 2)).values())


def test_compare_tests_a_thesis_cell_against_the_thesis(tmp_path, capsys):
    from ss_taichi.experiment.store import RunRecord, Store

    class Cell:
        key, domain, instance, algorithm, variant, seed, source, max_evaluations = (
            "maze/extremely_hard/ss/default", "maze", "extremely_hard", "ss", "default", 1, "", 250_000)

        def params_json(self):
            return "{}"

    with Store(tmp_path) as store:
        store.register_cells([Cell()], "ch4-authored")
        for i, solved_at in enumerate([100_000, 150_000, None, None]):
            store.write_run(RunRecord(Cell.key, i, 250_000, solved_at is not None, solved_at, 1.0, 2.0, 0.0))
    assert report_main(["compare", f"{tmp_path}:{Cell.key}"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].endswith("| the thesis (its runs), and against it (Fisher, Welch) |")
    rows = [_row(100_000, 250_000), _row(150_000, 250_000), _row(None, 250_000), _row(None, 250_000)]
    p = A.tests_against_quoted(rows, successes=(67, 100), mean_ci=(154.8e3, 17.0e3), runs=100)
    assert lines[2].endswith(f"| 67/100, 154.8k ± 17.0k: Fisher p = {p['fisher_p']:.2g}, "
                             f"Welch p = {p['welch_p']:.2g} |")


def test_report_of_a_tiny_experiment(taichi_cpu, tmp_path):
    exp = tmp_path / "e.toml"
    exp.write_text('name = "r"\nseed = 3\nruns = 3\nalgorithms = ["ns", "os"]\n[maze]\nmazes = ["medium"]\n'
                   "[params]\npopulation_size = 30\ngenerations = 3\nepisode_steps = 100\n")
    assert main(["experiment", str(exp), "--out", str(tmp_path / "d"), "--no-progress"]) == 0
    assert report_main([str(tmp_path / "d"), "--out", str(tmp_path / "rep")]) == 0
    rep = tmp_path / "rep"
    index = (rep / "index.md").read_text()
    for name in ("efficiency.png", "robustness.png", "heatmap_medium.png", "complexity.png", "tournament.md",
                 "tukey.md", "entropy.csv", "runs.csv"):
        assert (rep / name).stat().st_size > 0, name
        assert name in index, name
    assert len((rep / "runs.csv").read_text().strip().splitlines()) == 7
    assert "Percentage of the 1 maze with runs of every algorithm" in index
    assert report_main([str(tmp_path / "nothing"), "--out", str(rep)]) == 2
    assert "thesis" not in (rep / "efficiency.md").read_text()  # "r" is not a thesis experiment
    assert "p (Fisher, successes)" in (rep / "tukey.md").read_text()


def test_compare_cells_of_stores(taichi_cpu, tmp_path, capsys):
    exp = tmp_path / "e.toml"
    exp.write_text('name = "r"\nseed = 3\nruns = 3\nalgorithms = ["ns", "os"]\n[maze]\nmazes = ["medium"]\n'
                   "[params]\npopulation_size = 20\ngenerations = 2\nepisode_steps = 50\n")
    d = tmp_path / "d"
    assert main(["experiment", str(exp), "--out", str(d), "--no-progress"]) == 0
    capsys.readouterr()
    ns, os_ = f"{d}:maze/medium/ns/default", f"{d}:maze/medium/os/default"
    assert report_main(["compare", ns, os_, ns]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 5 and lines[0].endswith("against the first (Fisher, Mann-Whitney) |")  # "r": no thesis
    assert lines[2].endswith("| — |") and "/3 |" in lines[2]
    # a cell against itself: same successes, same ranks
    assert lines[4].endswith("| Fisher p = 1, MW p = 1 |")
    assert report_main(["compare", ns, "--runs", "2"]) == 0
    assert "/2 |" in capsys.readouterr().out
    for bad, says in (([f"{d}:maze/medium/ss/default"], "no cell 'maze/medium/ss/default' in this store"),
                      ([f"{tmp_path}:maze/medium/ns/default"], "no results.sqlite here"),
                      (["maze-medium-ns"], "expected DIR:CELL"),
                      ([ns, "--runs", "0"], "expected a positive number of runs")):
        assert report_main(["compare", *bad]) == 2
        err = capsys.readouterr().err
        assert says in err and len(err.strip().splitlines()) == 1


def test_efficiency_table_quotes_the_thesis_for_its_experiments(taichi_cpu, tmp_path):
    import shutil
    import sqlite3

    from ss_taichi.experiment.thesis import thesis_efficiency

    assert thesis_efficiency("ch4-authored", "hard", "ss") == ("Fig. 4.5", 23.6e3, 3.2e3)
    assert thesis_efficiency("ch4-authored", "hard", "rs") is None  # figure only
    assert thesis_efficiency("ch6-qd-authored", "medium", "nss-lc") == ("Fig. 6.7", 10.7e3, 2.3e3)
    exp = tmp_path / "e.toml"
    exp.write_text('name = "ch4-authored"\nseed = 3\nruns = 2\nalgorithms = ["ns", "rs"]\n[maze]\n'
                   'mazes = ["medium"]\n[params]\npopulation_size = 20\ngenerations = 2\nepisode_steps = 50\n')
    assert main(["experiment", str(exp), "--out", str(tmp_path / "d"), "--no-progress"]) == 0
    assert report_main([str(tmp_path / "d"), "--out", str(tmp_path / "rep"), "--no-heatmaps"]) == 0
    table = (tmp_path / "rep" / "efficiency.md").read_text().splitlines()
    assert "| thesis (Fig. 4.5) |" in table[0]
    # the headline is the thesis' measure, beside the thesis' figure; solved-only after them (issue 19 item 5)
    header = [h.strip() for h in table[0].strip("|").split("|")]
    at = header.index("thesis (Fig. 4.5)")
    assert header[at - 1] == "evaluations, unsolved at budget"
    assert header[at + 1] == "evaluations to solve (solved runs only)"
    ns = next(line for line in table if line.startswith("| medium | NS |"))
    rs = next(line for line in table if line.startswith("| medium | RS |"))
    assert "| 19.8k ± 3.1k |" in ns and "| – |" in rs
    rows = (tmp_path / "rep" / "efficiency.csv").read_text().splitlines()
    assert rows[0].endswith(",thesis_mean,thesis_ci95") and any(r.endswith(",19800.0,3100.0") for r in rows)
    # the same runs under another experiment name: no thesis column
    shutil.copytree(tmp_path / "d", tmp_path / "d2")
    with sqlite3.connect(tmp_path / "d2" / "results.sqlite") as con:
        con.execute("UPDATE cells SET experiment = 'mine'")
    assert report_main([str(tmp_path / "d2"), "--out", str(tmp_path / "rep2"), "--no-heatmaps"]) == 0
    assert "thesis" not in (tmp_path / "rep2" / "efficiency.md").read_text()


def test_trajectory_metrics_hand_computed():
    from ss_taichi.softbody.analysis import trajectory_metrics

    m = trajectory_metrics(np.array([[0.0, 0.0], [3.0, 4.0], [6.0, 0.0]]), 0.5)
    # two steps of 5: trail 10; distances 0, 4, 0 from the segment (0,0)-(6,0); 5 per 0.5 s; 10 over 1 s
    assert m == pytest.approx({"length": 10.0, "deviation": 4.0 / 3.0, "max_velocity": 10.0, "mean_velocity": 10.0})
    m = trajectory_metrics(np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]]), 1.0)
    assert m == pytest.approx({"length": 3.0, "deviation": 0.0, "max_velocity": 2.0, "mean_velocity": 1.5})
    # a robot that ends where it started: deviation is the distance from that point
    m = trajectory_metrics(np.array([[0.0, 0.0], [0.0, 2.0], [0.0, 0.0]]), 1.0)
    assert m["deviation"] == pytest.approx(2.0 / 3.0) and m["length"] == pytest.approx(4.0)
    with pytest.raises(ValueError, match="shape"):
        trajectory_metrics(np.zeros((1, 2)), 1.0)
    with pytest.raises(ValueError, match="interval"):
        trajectory_metrics(np.zeros((3, 2)), 0.0)


def test_report_of_a_tiny_soft_experiment(taichi_cpu, tmp_path):
    import csv

    from ss_taichi.experiment.store import Store
    from ss_taichi.statistics import mean_with_ci

    exp = tmp_path / "s.toml"
    exp.write_text('name = "s"\ndomain = "soft"\nseed = 3\nruns = 2\nalgorithms = ["os", "ns"]\n[soft]\n'
                   "resolutions = [2, 3]\n[params]\npopulation_size = 4\ngenerations = 2\nk_ss = 2\nn_ss = 1\n")
    assert main(["experiment", str(exp), "--out", str(tmp_path / "d"), "--no-progress", "--threads", "1"]) == 0
    assert report_main([str(tmp_path / "d"), "--out", str(tmp_path / "rep")]) == 0
    rep = tmp_path / "rep"
    index = (rep / "index.md").read_text()
    for name in ("soft_fitness.md", "soft_fitness.csv", "soft_generations.png", "soft_resolutions.png", "runs.csv"):
        assert (rep / name).stat().st_size > 0, name
        assert name in index, name
    # the maze sections are left out
    assert "Maze navigation" not in index and not (rep / "efficiency.md").exists()
    assert not list(rep.glob("heatmap_*"))
    with open(rep / "soft_fitness.csv") as handle:
        table = list(csv.DictReader(handle))
    assert [(r["resolution"], r["algorithm"]) for r in table] == [("2x2x2", "os"), ("2x2x2", "ns"), ("3x3x3", "os"),
                                                                  ("3x3x3", "ns")]
    with Store(tmp_path / "d") as store:
        for r in table:
            best = [x["best"] for x in store.runs(cell=f"soft/{r['resolution']}/{r['algorithm']}/default")]
            mean, ci = mean_with_ci(best)
            assert float(r["mean_best_fitness"]) == pytest.approx(mean) and int(r["runs"]) == 2
            assert float(r["ci95_best_fitness"]) == pytest.approx(ci)
    assert "± " in (rep / "soft_fitness.md").read_text()
    # robustness over thresholds (Fig. 4.14), structures (Fig. 4.15-4.16), champions' behaviour (Table 4.5)
    for name in ("soft_robustness.png", "soft_robustness.md", "soft_explored_bins.png", "soft_feature_maps.png",
                 "soft_behaviour.md"):
        assert (rep / name).stat().st_size > 0, name
        assert name in index, name
    from ss_taichi.softbody.analysis import trajectory_metrics

    with open(rep / "soft_robustness.csv") as handle:
        robust = list(csv.DictReader(handle))
    with open(rep / "soft_behaviour.csv") as handle:
        behaviour = list(csv.DictReader(handle))
    with Store(tmp_path / "d") as store:
        for r, b in zip(robust, behaviour):
            runs = store.runs(cell=f"soft/{r['resolution']}/{r['algorithm']}/default")
            assert [int(r[f"ge_{t}"]) for t in (5, 10, 15)] == [sum(x["best"] >= t for x in runs) for t in (5, 10, 15)]
            traj = [store.array(x["cell"], x["run_index"], "champion_trajectory") for x in runs]
            assert all(t is not None and t.shape[1] == 2 for t in traj)
            lengths = [trajectory_metrics(t, x["metrics"]["sample_interval"])["length"] for t, x in zip(traj, runs)]
            assert (b["resolution"], b["algorithm"]) == (r["resolution"], r["algorithm"])
            assert float(b["length"]) == pytest.approx(mean_with_ci(lengths)[0])
            assert runs[0]["metrics"]["sample_interval"] == pytest.approx(0.01)  # 100 Hz
    # a store written before the champions' trails were kept: the table says so instead of failing
    import shutil
    import sqlite3

    shutil.copytree(tmp_path / "d", tmp_path / "old")
    with sqlite3.connect(tmp_path / "old" / "results.sqlite") as con:
        con.execute("DELETE FROM arrays WHERE name = 'champion_trajectory'")
    assert report_main([str(tmp_path / "old"), "--out", str(tmp_path / "rep_old")]) == 0
    old_index = (tmp_path / "rep_old" / "index.md").read_text()
    assert "did not record their champion's trajectory" in old_index
    assert not (tmp_path / "rep_old" / "soft_behaviour.md").exists()
