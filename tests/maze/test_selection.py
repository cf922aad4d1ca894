"""`mazes select` and the success tournament with a fake evaluator: verdicts, resuming without repeating finished
mazes, seeds independent of chunking, and the Table 6.3 arithmetic."""

from __future__ import annotations

import json
import os
import signal

import numpy as np
import pytest

from ss_taichi.evo.lockstep import Evaluation, WeightHashEvaluator
from ss_taichi.maze.selection import SelectionParams, algorithm_seed, run_on_mazes, select_mazes, tournament_table

OS_SOLVES = {1, 4}      # objective search solves these mazes
LC_SOLVES = {0, 1, 3}   # NS-LC solves these (in its even-numbered runs)


class FakeEvaluator:
    """Positions from :class:`WeightHashEvaluator`; ``reached`` from the maze and the run (see the sets above)."""

    def __init__(self, algorithm, ids, runs, calls):
        self.algorithm, self.ids, self.runs, self.calls = algorithm, list(ids), runs, calls
        self.base = WeightHashEvaluator(goal=(299.0, 1.0), radius=0.5)

    def evaluate(self, networks, run_index):
        ev = self.base.evaluate(networks, run_index)
        maze = np.asarray(run_index) // self.runs
        run = np.asarray(run_index) % self.runs
        for m in set(maze.tolist()):
            self.calls[(self.algorithm, m)] = self.calls.get((self.algorithm, m), 0) + 1
        if self.algorithm == "os":
            reached = np.isin(maze, list(OS_SOLVES))
        else:
            reached = np.isin(maze, list(LC_SOLVES)) & (run % 2 == 0)
        return Evaluation(ev.behaviour, ev.quality, reached)


SEL = SelectionParams(candidates=6, keep=10, runs=3, generations=2, population_size=12, batch_mazes=2,
                      subdivisions=(5, 6))


def factory(calls):
    return lambda algorithm, mazes, ids, runs, steps: FakeEvaluator(algorithm, ids, runs, calls)


def test_selection_verdicts_tables_and_resume(tmp_path):
    calls: dict = {}
    out = tmp_path / "sel"
    state = select_mazes(SEL, 5, out, max_chunks=1, evaluator_factory=factory(calls), log=lambda s: None)
    assert sorted(int(k) for k, v in state["mazes"].items() if "verdict" in v) == [0, 1]
    first = dict(calls)
    # resumed: the finished mazes 0 and 1 are not simulated again
    state = select_mazes(SEL, 5, out, evaluator_factory=factory(calls), log=lambda s: None)
    for key, n in first.items():
        assert calls[key] == n
    verdicts = {int(k): v["verdict"] for k, v in state["mazes"].items()}
    assert [k for k, v in sorted(verdicts.items()) if v == "kept"] == [0, 3]
    assert verdicts[1].startswith("rejected: objective") and verdicts[4].startswith("rejected: objective")
    assert verdicts[2].startswith("rejected: NS-LC") and verdicts[5].startswith("rejected: NS-LC")
    assert state["mazes"]["0"]["nslc_successes"] == 2  # runs 0 and 2 of 3
    assert ("ns-lc", 1) not in calls  # screened out by objective search first
    rows = (out / "selected.csv").read_text().splitlines()
    assert rows[0].startswith("name,file,subdivisions,astar_length,nslc_successes")
    assert [r.split(",")[0] for r in rows[1:]] == ["maze_000", "maze_003"]
    assert (out / "maze_000.txt").exists() and not (out / "maze_001.txt").exists()
    assert "Subdivisions" in (out / "summary.md").read_text()
    assert json.loads((out / "selection.json").read_text())["config"]["runs"] == 3


def test_stop_at_keep_and_objective_screen_stops_all_runs(tmp_path):
    calls: dict = {}
    sel = SelectionParams(**{**SEL.__dict__, "keep": 1})
    state = select_mazes(sel, 5, tmp_path / "s", evaluator_factory=factory(calls), log=lambda s: None)
    assert sum(v.get("verdict") == "kept" for v in state["mazes"].values()) == 1
    assert "2" not in state["mazes"]  # stopped after the chunk that reached --keep


def test_shards_give_the_verdicts_of_an_unsharded_selection(tmp_path):
    calls: dict = {}
    whole = select_mazes(SEL, 5, tmp_path / "whole", evaluator_factory=factory(calls), log=lambda s: None)
    shards = {}
    for first, last in ((0, 2), (3, 5)):
        sel = SelectionParams(**{**SEL.__dict__, "indices": (first, last)})
        state = select_mazes(sel, 5, tmp_path / f"shard{first}", evaluator_factory=factory(calls), log=lambda s: None)
        assert sorted(int(k) for k in state["mazes"]) == list(range(first, last + 1))
        assert state["config"]["indices"] == [first, last]
        shards.update(state["mazes"])
    assert shards == whole["mazes"]
    assert "indices" not in whole["config"]
    with pytest.raises(ValueError, match="outside the candidates"):
        select_mazes(SelectionParams(**{**SEL.__dict__, "indices": (4, 6)}), 5, tmp_path / "bad",
                     evaluator_factory=factory(calls), log=lambda s: None)


def test_runs_do_not_depend_on_chunking():
    p = SEL.search_params("ns-lc")
    calls: dict = {}
    together = run_on_mazes(p, [None, None], [3, 4], 2, 9, evaluator=FakeEvaluator("x", [3, 4], 2, calls))
    alone = run_on_mazes(p, [None], [4], 2, 9, evaluator=FakeEvaluator("x", [4], 2, calls))
    assert together[4] == alone[4]
    assert algorithm_seed(1, "os") != algorithm_seed(1, "ns-lc") and algorithm_seed(1, "os") == algorithm_seed(1, "os")


def test_progress_counters_follow_every_step():
    """``on_step`` sees the driver's counters before the first step and after each: evaluations grow to the runs'
    total, the budget left shrinks to 0, and the objective screen's stopped runs leave the active count."""
    p = SEL.search_params("os")
    seen: list[dict] = []
    res = run_on_mazes(p, [None, None], [0, 1], 3, 9, stop_maze_on_success=True, on_step=seen.append,
                       evaluator=FakeEvaluator("os", [0, 1], 3, {}))
    assert seen[0]["evaluations"] == 0 and seen[0]["active"] == 6 and seen[0]["runs"] == 6
    assert seen[0]["left"] == 6 * p.max_evaluations
    evaluations = [c["evaluations"] for c in seen]
    assert evaluations == sorted(evaluations) and len(set(evaluations[:-1])) == len(seen) - 1  # one call per step
    assert seen[-1]["evaluations"] == sum(r["evaluations"] for r in res.values())
    assert seen[-1]["active"] == 0 and seen[-1]["left"] == 0
    assert seen[-1]["solved"] == res[1]["successes"] == 3  # maze 1 is solved by objective search, maze 0 never
    # maze 1's runs stopped at their first solutions, so they used less than their budget
    assert seen[-1]["evaluations"] < 6 * p.max_evaluations


def test_phase_progress_gives_each_phase_its_own_bar(capsys):
    from ss_taichi.cli.common import PhaseProgress

    bars = PhaseProgress(disable=False)
    bars("os:[0]", {"evaluations": 0, "left": 100, "solved": 0, "active": 2, "runs": 2})
    first = bars.bar
    bars("os:[0]", {"evaluations": 40, "left": 30, "solved": 1, "active": 1, "runs": 2})
    assert bars.bar is first and (first.n, first.total) == (40, 70)
    assert "runs 1/2 solved 1/2" in str(first)
    bars.log("os: done")
    printed = capsys.readouterr()
    assert bars.bar is None and printed.out == "os: done\n" and "os:[0]" in printed.err
    bars("ns-lc:[0]", {"evaluations": 5, "left": 95, "solved": 0, "active": 2, "runs": 2})
    assert bars.bar is not first and bars.bar.desc.startswith("ns-lc:[0]") and bars.bar.total == 100
    bars.close()
    assert "ns-lc:[0]" in capsys.readouterr().err and bars.bar is None


def test_tournament_table():
    table = tournament_table({"ns": [0, 1, 2, 0], "ns-lc": [1, 1, 3, 0]})
    lines = table.splitlines()
    assert lines[2] == "| NS | — | 0.0% | 0.0% |"
    assert lines[3] == "| NS-LC | 50.0% | — | 50.0% |"
    assert lines[4] == "| Average | 50.0% | 0.0% | — |"


# ----------------------------------------------------------------------------- command line (real kernel)

def test_cli_qd_run_and_select_resume(taichi_cpu, tmp_path, capsys):
    from ss_taichi.run import main

    out = tmp_path / "nslc"
    assert main(["maze", "--maze", "medium", "--algo", "ns-ss-lc", "--moea", "nsga3", "--runs", "2", "--population",
                 "30", "--generations", "2", "--k-ss", "5", "--steps", "60", "--n-lc", "4", "--seed", "3",
                 "--no-progress", "--out", str(out)]) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["params"]["moea"] == "nsga3" and config["params"]["n_lc"] == 4
    assert json.loads((out / "results.json").read_text())["summary"]["runs"] == 2
    sel = ["mazes", "select", "--candidates", "2", "--keep", "2", "--seed", "1", "--runs", "1", "--generations",
           "1", "--population", "12", "--steps", "40", "--batch-mazes", "1", "--out", str(tmp_path / "sel")]
    assert main(sel + ["--max-chunks", "1"]) == 0
    first = json.loads((tmp_path / "sel" / "selection.json").read_text())
    assert len([v for v in first["mazes"].values() if "verdict" in v]) == 1
    assert main(sel) == 0
    state = json.loads((tmp_path / "sel" / "selection.json").read_text())
    assert len([v for v in state["mazes"].values() if "verdict" in v]) == 2
    assert state["mazes"]["0"] == first["mazes"]["0"]  # finished maze untouched by the resumed call
    assert main(sel[:-2] + ["--out", str(tmp_path / "sel"), "--runs", "2"]) == 2  # other parameters: refused
    assert "other parameters" in capsys.readouterr().err
    assert main(sel + ["--indices", "1-2"]) == 2  # a shard beyond the candidates: one line naming the flag
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--indices" in err[0] and "0-1" in err[0]


def _three_maze_files(folder):
    """Three small generated mazes saved as files in ``folder``."""
    from ss_taichi.maze.generator import generate_mazes

    files = []
    for m in generate_mazes(3, (5, 6), 1):
        m.save(folder / f"{m.name}.txt")
        files.append(folder / f"{m.name}.txt")
    return files


def test_tournament_runs_each_algorithm_once_and_resumes(tmp_path):
    from ss_taichi.maze.selection import tournament

    files = _three_maze_files(tmp_path)
    calls: dict = {}

    def fac(algorithm, mazes, ids, runs, steps):
        return FakeEvaluator("os" if algorithm == "ns" else "ns-lc", ids, runs, calls)

    over = {"population_size": 12, "generations": 2}
    out = tmp_path / "t"
    phases: list[str] = []
    state = tournament(["ns", "ns-lc"], files, 2, 3, out, overrides=over, evaluator_factory=fac, log=lambda s: None,
                       on_step=lambda phase, counters: phases.append(phase))
    assert phases[0] == "ns" and phases[-1] == "ns-lc" and phases == sorted(phases, key=["ns", "ns-lc"].index)
    # fake: "ns" plays the objective pattern (solves mazes 1), "ns-lc" solves mazes 0 and 1 in even runs
    assert [state["results"]["ns"][f"maze_00{i}"]["successes"] for i in range(3)] == [0, 2, 0]
    assert [state["results"]["ns-lc"][f"maze_00{i}"]["successes"] for i in range(3)] == [1, 1, 0]
    assert (out / "successes.csv").read_text().splitlines()[1] == "maze_000,0,1"
    table = (out / "tournament.md").read_text()
    assert "| NS | — | 33.3% | 33.3% |" in table and "| NS-LC | 33.3% | — | 33.3% |" in table
    before = dict(calls)
    tournament(["ns", "ns-lc"], files, 2, 3, out, overrides=over, evaluator_factory=fac, log=lambda s: None)
    assert calls == before  # finished algorithms are not run again
    with pytest.raises(ValueError, match="other parameters"):
        tournament(["ns", "ns-lc"], files, 3, 3, out, overrides=over, evaluator_factory=fac, log=lambda s: None)


def test_tournament_split_over_calls_equals_one_call(tmp_path):
    """Two calls with disjoint algorithms into one folder (two processes or machines), then a call naming all of
    them, give the table of a single call and run nothing twice."""
    from ss_taichi.maze.selection import tournament

    files = _three_maze_files(tmp_path)
    patterns = {"ns": "os", "ns-lc": "ns-lc", "ss-lc": "x"}

    def factory(calls):
        return lambda algorithm, mazes, ids, runs, steps: FakeEvaluator(patterns[algorithm], ids, runs, calls)

    over = {"population_size": 12, "generations": 2}
    algos = ["ns", "ns-lc", "ss-lc"]
    whole_calls: dict = {}
    whole = tournament(algos, files, 2, 3, tmp_path / "one", overrides=over, evaluator_factory=factory(whole_calls),
                       log=lambda s: None)
    split_calls: dict = {}
    out = tmp_path / "split"
    tournament(["ns", "ns-lc"], files, 2, 3, out, overrides=over, evaluator_factory=factory(split_calls),
               log=lambda s: None)
    tournament(["ss-lc", "ns"], files, 2, 3, out, overrides=over, evaluator_factory=factory(split_calls),
               log=lambda s: None)
    before = dict(split_calls)
    merged = tournament(algos, files, 2, 3, out, overrides=over, evaluator_factory=factory(split_calls),
                        log=lambda s: None)
    assert split_calls == before  # the last call only read results
    assert merged["results"] == whole["results"]
    assert (out / "tournament.md").read_text() == (tmp_path / "one" / "tournament.md").read_text()
    assert (out / "successes.csv").read_text() == (tmp_path / "one" / "successes.csv").read_text()
    assert not list(out.glob("checkpoint*"))


def test_phase_checkpoint_resumes_exactly(tmp_path):
    p = SEL.search_params("ns-lc")
    calls: dict = {}
    whole = run_on_mazes(p, [None, None], [0, 3], 3, 8, evaluator=FakeEvaluator("x", [0, 3], 3, calls))

    class Interrupting(FakeEvaluator):
        def evaluate(self, networks, run_index):
            self.n = getattr(self, "n", 0) + 1
            if self.n == 6:
                os.kill(os.getpid(), signal.SIGTERM)  # as a scheduler's kill: handled after this step
            return super().evaluate(networks, run_index)

    ck = tmp_path / "ck.pkl"
    try:
        run_on_mazes(p, [None, None], [0, 3], 3, 8, evaluator=Interrupting("x", [0, 3], 3, calls), checkpoint=ck,
                     tag="t")
    except KeyboardInterrupt:
        pass
    assert ck.exists()
    calls_whole = {k: v for k, v in calls.items()}
    again: dict = {}
    resumed = run_on_mazes(p, [None, None], [0, 3], 3, 8, evaluator=FakeEvaluator("x", [0, 3], 3, again),
                           checkpoint=ck, tag="t")
    assert resumed == whole
    assert again[("x", 3)] == calls_whole[("x", 3)] - 6 - 6  # continued after the 6 launches already done
