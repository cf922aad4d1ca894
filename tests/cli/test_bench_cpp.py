"""``bench cpp``'s runs of the original C++ to an evaluation budget, against a stand-in executable.

The stand-in prints what the C++ prints (an offspring-count line every 50 generations, "ARCHIVE SIZE" lines, the
solver line) from a script per run, so the budget's stopping rule is tested without g++ or the real search."""

from __future__ import annotations

import json
import sys
import textwrap

import pytest

from ss_taichi.benchmarks.cpp import _outcome_line, time_runs

STAND_IN = textwrap.dedent("""\
    #!{python}
    import json, pathlib, sys, time
    run = int(pathlib.Path(sys.argv[2]).name[3:])  # the out_dir argument: .../run<i>/
    for line in json.loads(pathlib.Path(__file__).with_name("script.json").read_text())[run]:
        if line == "hang":
            time.sleep(60)
        print(line, flush=True)
        if line.startswith("Maze solved"):
            sys.exit(0)  # the C++ ends its run at the first solver
    while True:  # a run past its script keeps searching, as an unsolved C++ run does for 2,000 generations
        time.sleep(0.01)
        print("ARCHIVE SIZE:3", flush=True)
""")


@pytest.fixture
def stand_in(tmp_path):
    def make(scripts: list[list[str]]):
        exe = tmp_path / "rtneat"
        exe.write_text(STAND_IN.format(python=sys.executable))
        exe.chmod(0o755)
        (tmp_path / "script.json").write_text(json.dumps(scripts))
        return exe
    return make


def test_a_budget_stops_unsolved_runs_and_counts_late_solvers_as_unsolved(stand_in):
    exe = stand_in([
        ["0", "ARCHIVE SIZE:1", "12500", "Maze solved by indiv# 14000"],   # solved inside the budget
        ["0", "12500", "25000"],                                            # 250 + 25000 >= 20000: stopped
        ["0", "12500", "Maze solved by indiv# 20100"],                      # a solver past the budget
        ["0", "Maze solved by indiv# 20000"],                               # exactly at the budget: solved
    ])
    out = time_runs(exe, "medium_maze.txt", 4, timeout=30, budget=20000)
    assert out["evaluations_to_solve"] == [14000, None, None, 20000]
    assert (out["runs"], out["stopped"], out["timed_out"], out["evaluations"]) == (2, 2, 0, 34000)
    line = _outcome_line(out)
    assert line.startswith("2/4 solved within 20,000 evaluations; unsolved runs counted at the budget 18,500 ± ")
    assert "solved runs only 17,000 ± " in line


def test_the_budget_rule_waits_for_the_count_that_covers_it(stand_in):
    """250 + 12500 < 20000 goes on; the solver printed after that line is inside the budget."""
    exe = stand_in([["0", "12500", "ARCHIVE SIZE:2", "Maze solved by indiv# 19999"]])
    assert time_runs(exe, "hard_maze.txt", 1, timeout=30, budget=20000)["evaluations_to_solve"] == [19999]


def test_without_a_budget_a_run_goes_on_to_its_solver(stand_in):
    exe = stand_in([["0", "12500", "25000", "37500", "Maze solved by indiv# 40000"]])
    out = time_runs(exe, "medium_maze.txt", 1, timeout=30)
    assert out["evaluations_to_solve"] == [40000] and out["budget"] is None


def test_a_timed_out_run_is_left_out_of_the_outcome(stand_in):
    exe = stand_in([["0", "hang"], ["0", "Maze solved by indiv# 5000"]])
    out = time_runs(exe, "medium_maze.txt", 2, timeout=2, budget=75000)
    assert out["evaluations_to_solve"] == [5000]
    assert (out["timed_out"], out["stopped"]) == (1, 1)
    assert _outcome_line(out).endswith("(1 timed out, left out)")


def test_a_genome_is_written_in_the_originals_genome_file_format():
    """The seed genome as the original's mazestartgenes lists it: bias 1, inputs 2-11 (sensors), hidden 12,
    outputs 13-14; a gene line per link (trait, source, target, weight, recurrent, innovation, mutation number,
    enabled)."""
    import numpy as np

    from ss_taichi.benchmarks.cpp import neat_genome_text
    from ss_taichi.evo.neat import Layout, seed_genome

    g = seed_genome(Layout())
    g.weight = np.linspace(-1.0, 1.0, len(g))
    g.recurrent[-1] = True
    g.enabled[0] = False
    lines = neat_genome_text(g, Layout(), 7).splitlines()
    assert lines[:2] == ["genomestart 7", "trait 1 0.1 0 0 0 0 0 0 0"] and lines[-1] == "genomeend 7"
    nodes = [line.split() for line in lines if line.startswith("node")]
    assert nodes == ([["node", "1", "0", "1", "3"]] + [["node", str(i), "0", "1", "1"] for i in range(2, 12)]
                     + [["node", "12", "0", "0", "0"], ["node", "13", "0", "0", "2"], ["node", "14", "0", "0", "2"]])
    genes = [line.split()[1:] for line in lines if line.startswith("gene")]
    assert len(genes) == len(g) == 13
    for j, (trait, src, dst, weight, recurrent, innov, mutnum, enabled) in enumerate(genes):
        assert (int(trait), int(src), int(dst), int(innov)) == (1, g.src[j], g.dst[j], g.innov[j])
        assert float(weight) == g.weight[j] and float(mutnum) == g.mutnum[j]
        assert (int(recurrent), int(enabled)) == (int(g.recurrent[j]), int(g.enabled[j]))
    assert genes[0][7] == "0" and genes[-1][4] == "1"


def test_the_simulator_check_compares_positions_and_goal_flags():
    from ss_taichi.benchmarks.cpp import compare_positions

    cpp = ["1 10 20 0", "2 30.0005 40 1", "3 50 60 0", ""]
    out = compare_positions(cpp, [[10, 20], [30, 40], [50.03, 60]], [False, True, True])
    assert out["genomes"] == 3 and out["within_0.001"] == 2 and out["within_0.04"] == 3
    assert out["max_distance"] == pytest.approx(0.03) and out["goal_flags_differing"] == 1
    with pytest.raises(RuntimeError, match="answered 2 genomes of 3"):
        compare_positions(cpp[:2], [[10, 20], [30, 40], [50, 60]], [False, True, False])
