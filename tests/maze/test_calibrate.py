"""`mazes calibrate` (issue 20): the bands and their judging rules on hand-made runs, the geometry checks that
reject a design before it runs, the parameters a candidate gets, resuming a killed calibration, the maze digest
and malformed input."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import pytest

from ss_taichi import runtime
from ss_taichi.experiment import runner
from ss_taichi.experiment.calibration import _experiment_text, calibrate, calibration_params
from ss_taichi.experiment.config import parse_experiment
from ss_taichi.experiment.store import Store, result_snapshot, snapshots_equal
from ss_taichi.maze.calibration import (
    BANDS,
    CONSISTENT,
    FAIL,
    INCONSISTENT,
    PASS,
    band_distance,
    check_geometry,
    clopper_pearson,
    judge,
    overall,
)
from ss_taichi.maze.instances import resolve_maze
from ss_taichi.run import main

REPO = Path(__file__).resolve().parents[2]
CANDIDATE = REPO / "docs" / "maze_candidates" / "extremely_hard_perfect7_seed34.txt"
BUDGET = 250_000
EH, VH = BANDS["extremely_hard"], BANDS["very_hard"]
#: A calibration small enough for a test: 20 x 4 evaluations of 30 steps per run.
TINY = {"population_size": 20, "generations": 4, "episode_steps": 30}


def runs(solved: list[int], unsolved: int) -> list[int | None]:
    return [*solved, *([None] * unsolved)]


# ------------------------------------------------------------------------------------------ the bands, exact (20 runs)
def test_extremely_hard_novelty_band_edges_on_twenty_runs():
    # 6 solved at 50k, 14 at the budget: mean (300k + 3.5M) / 20 = 190k -> both criteria in the band
    j = judge("ns", runs([50_000] * 6, 14), BUDGET, EH)
    assert (j["successes"], j["mean"], j["rule"]) == (6, 190_000.0, "exact")
    assert (j["successes_verdict"], j["mean_verdict"], j["verdict"]) == (PASS, PASS, PASS)
    assert j["solved_mean"] == 50_000.0 and j["solved_ci"] == 0.0
    # 5 solved: one short of the band
    assert judge("ns", runs([50_000] * 5, 15), BUDGET, EH)["successes_verdict"] == FAIL
    # 15 solved: one above it
    assert judge("ns", runs([50_000] * 15, 5), BUDGET, EH)["successes_verdict"] == FAIL
    # the mean's lower edge: 10 at 60k, 10 at the budget = 155,000 exactly (inclusive); 2 evaluations less fails
    assert judge("ns", runs([60_000] * 10, 10), BUDGET, EH)["mean"] == 155_000.0
    assert judge("ns", runs([60_000] * 10, 10), BUDGET, EH)["verdict"] == PASS
    low = judge("ns", runs([60_000] * 8 + [59_999] * 2, 10), BUDGET, EH)
    assert low["mean"] == 154_999.9 and (low["successes_verdict"], low["mean_verdict"]) == (PASS, FAIL)
    assert low["verdict"] == FAIL
    # 14 solved fast: successes in the band, mean below it (too easy)
    easy = judge("ns", runs([100_000] * 14, 6), BUDGET, EH)
    assert easy["mean"] == 145_000.0 and (easy["successes_verdict"], easy["mean_verdict"]) == (PASS, FAIL)


def test_very_hard_novelty_band_edges_on_twenty_runs():
    # 13 solved at 50k + 7 at the budget: (650k + 1.75M) / 20 = 120k
    assert judge("ns", runs([50_000] * 13, 7), BUDGET, VH)["verdict"] == PASS
    assert judge("ns", runs([50_000] * 12, 8), BUDGET, VH)["successes_verdict"] == FAIL
    # 19 solved at 134,210 + 1 at the budget: mean exactly 140,000 (upper edge, inclusive)
    top = judge("ns", runs([134_210] * 19, 1), BUDGET, VH)
    assert top["mean"] == pytest.approx(139_999.5) and top["verdict"] == PASS
    over = judge("ns", runs([134_220] * 19, 1), BUDGET, VH)
    assert over["mean"] == pytest.approx(140_009.0) and over["mean_verdict"] == FAIL
    assert judge("ns", runs([100_000] * 20, 0), BUDGET, VH)["successes_verdict"] == FAIL


def test_baselines_must_solve_nothing_and_other_algorithms_are_not_judged():
    assert judge("os", runs([], 20), BUDGET, EH)["verdict"] == PASS
    assert judge("rs", runs([240_000], 19), BUDGET, VH)["verdict"] == FAIL
    assert judge("os", runs([], 5), BUDGET, EH)["verdict"] == CONSISTENT
    assert judge("os", runs([200_000], 4), BUDGET, EH)["verdict"] == INCONSISTENT
    ss = judge("ss", runs([10_000] * 20, 0), BUDGET, EH)          # surprise search: the outcome, never a criterion
    assert ss["verdict"] is None and ss["successes_verdict"] is None and ss["successes"] == 20


# ------------------------------------------------------------------------------------------ the screening rule
def test_band_distance_ranks_designs_by_their_point_estimates():
    # extremely hard: rate band 6/20-14/20 (centre 0.5, half-width 0.2), means 155k-200k (centre 177.5k, 22.5k)
    assert band_distance(10, 20, 177_500.0, EH) == 0.0
    assert band_distance(14, 20, 177_500.0, EH) == pytest.approx(1.0)  # the rate band's edge
    assert band_distance(10, 20, 155_000.0, EH) == pytest.approx(1.0)  # the mean band's edge
    assert band_distance(4, 5, 144_100.0, EH) == pytest.approx(1.5)  # the rate is the farther: 0.3 / 0.2
    assert band_distance(20, 20, 50_000.0, EH) == pytest.approx(127_500 / 22_500)  # the mean is the farther
    j = judge("ns", runs([50_000] * 6, 14), BUDGET, EH)
    assert j["band_distance"] == band_distance(6, 20, 190_000.0, EH) == pytest.approx(1.0)
    assert judge("os", runs([], 20), BUDGET, EH)["band_distance"] is None
    assert judge("ss", runs([50_000], 19), BUDGET, EH)["band_distance"] is None


def test_clopper_pearson_against_the_closed_forms():
    # 0 of n: upper = 1 - (alpha/2)^(1/n); n of n: lower = (alpha/2)^(1/n)
    assert clopper_pearson(0, 5) == (0.0, pytest.approx(1 - 0.025 ** 0.2))
    assert clopper_pearson(5, 5) == (pytest.approx(0.025 ** 0.2), 1.0)
    lo, hi = clopper_pearson(3, 10)
    assert lo == pytest.approx(0.0667, abs=1e-4) and hi == pytest.approx(0.6525, abs=1e-4)


def test_screen_rejects_a_too_easy_or_too_hard_design_but_cannot_accept():
    # all five solved at 10k: the success rate could be in 6-14/20 (CI 0.48-1), the mean (10k ± 0) cannot
    easy = judge("ns", runs([10_000] * 5, 0), BUDGET, EH)
    assert easy["rule"] == "screen"
    assert (easy["successes_verdict"], easy["mean_verdict"], easy["verdict"]) == (CONSISTENT, INCONSISTENT,
                                                                                   INCONSISTENT)
    # none solved: 250k ± 0, above 200k
    hard = judge("ns", runs([], 5), BUDGET, EH)
    assert (hard["successes_verdict"], hard["mean_verdict"]) == (CONSISTENT, INCONSISTENT)
    # 0 of 5 is not consistent with 13-19 of 20 (CI upper 0.52 < 0.65)
    assert judge("ns", runs([], 5), BUDGET, VH)["successes_verdict"] == INCONSISTENT
    # two of five, the rest at the budget: mean (57.6k + 160.5k + 750k) / 5 = 193.6k, wide interval -> consistent
    mid = judge("ns", runs([57_600, 160_500], 3), BUDGET, EH)
    assert mid["mean"] == pytest.approx(193_620.0) and mid["verdict"] == CONSISTENT
    # a single run: its value must be in the band
    assert judge("ns", runs([180_000], 0), BUDGET, EH)["mean_verdict"] == CONSISTENT
    assert judge("ns", runs([20_000], 0), BUDGET, EH)["mean_verdict"] == INCONSISTENT


def test_overall_verdict():
    ok = {"ok": True}
    exact = [judge("ns", runs([50_000] * 6, 14), BUDGET, EH), judge("os", runs([], 20), BUDGET, EH),
             judge("rs", runs([], 20), BUDGET, EH)]
    assert overall(ok, exact, EH) == PASS
    assert overall({"ok": False}, exact, EH) == FAIL
    assert overall(ok, exact[:1], EH) == CONSISTENT                      # OS and RS not run yet: not a PASS
    assert overall(ok, [*exact[:2], judge("rs", runs([1], 19), BUDGET, EH)], EH) == FAIL
    assert overall(ok, [judge("ns", runs([50_000] * 2, 3), BUDGET, EH)], EH) == CONSISTENT
    assert overall(ok, [judge("ns", runs([], 5), BUDGET, EH)], EH) == INCONSISTENT


# ------------------------------------------------------------------------------------------ geometry and parameters
def test_geometry_checks():
    assert EH.astar_range == (pytest.approx(535.44), pytest.approx(568.56))
    g = check_geometry(resolve_maze(str(CANDIDATE)), EH)
    assert (g["astar"], g["astar_verdict"], g["box_verdict"], g["reachable_by_robot"], g["ok"]) == (
        554.0, PASS, PASS, True, True)
    hard = check_geometry(resolve_maze("hard"), EH)            # 360: outside 552 ± 3 %
    assert hard["astar"] == 360.0 and hard["astar_verdict"] == FAIL and not hard["ok"]
    assert check_geometry(resolve_maze("very_hard"), VH)["ok"]  # 436, within 442 ± 3 %
    medium = check_geometry(resolve_maze("medium"), VH)          # 300 x 150: not the hard maze's outer size
    assert medium["box_verdict"] == FAIL


def test_candidates_get_the_target_mazes_chapter_4_parameters():
    p = calibration_params("extremely_hard", "ns")
    assert (p.episode_steps, p.generations, p.population_size, p.max_evaluations, p.n_ns, p.k_ss) == (
        1000, 1000, 250, 250_000, 10, 220)
    assert p.behaviour_bounds == ((0.0, 200.0), (0.0, 200.0)) and p.stop_at_solution is True
    assert calibration_params("very_hard", "os").episode_steps == 500
    # the experiment file a calibration writes gives every cell exactly these parameters (maze: a label)
    for overrides in ({}, TINY):
        text = _experiment_text([CANDIDATE], "very_hard", ["ns", "os", "rs"], 20, 3, overrides)
        exp = parse_experiment(text, source="calibration.toml")
        assert [c.key for c in exp.cells] == [f"maze/{CANDIDATE.stem}/{a}/as_very_hard" for a in ("ns", "os", "rs")]
        for c in exp.cells:
            want = dataclasses.replace(calibration_params("very_hard", c.algorithm, overrides), maze="generated")
            assert c.params == want and c.runs == 20


# ------------------------------------------------------------------------------------------ running and resuming
@pytest.fixture
def no_taichi(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("Taichi was started for a calibration that should not run anything")

    monkeypatch.setattr(runtime, "init", refuse)


def test_a_design_outside_the_astar_band_is_not_run(tmp_path, no_taichi, capsys):
    status = main(["mazes", "calibrate", str(REPO / "mazes" / "hard.txt"), "--as", "extremely_hard", "--out",
                   str(tmp_path / "cal"), "--no-progress"])
    assert status == 0
    assert "hard: not run: A* length 360 outside 552 ± 3 %" in capsys.readouterr().out
    report = json.loads((tmp_path / "cal" / "calibration.json").read_text())
    (entry,) = report["candidates"]
    assert entry["verdict"] == FAIL and entry["results"][0]["status"] == "not run"
    assert not (tmp_path / "cal" / "results.sqlite").exists()
    assert "Not run: A* length 360 outside" in (tmp_path / "cal" / "calibration.md").read_text()


def _results(report: dict) -> list:
    return [(c["name"], c["verdict"], [{k: r[k] for k in ("algorithm", "successes", "done", "mean", "verdict")}
                                       for r in c["results"]]) for c in report["candidates"]]


def test_a_killed_calibration_resumes_to_the_uninterrupted_result(tmp_path, taichi_cpu, monkeypatch):
    args = dict(stage="screen", runs=2, algorithms=["ns", "os"], seed=11, overrides=TINY, progress=False,
                pictures=False, keep_going=True, log=lambda line: None)
    fresh = calibrate([CANDIDATE], "extremely_hard", tmp_path / "fresh", **args)
    assert all(r["done"] == 2 for r in fresh["candidates"][0]["results"])

    original = runner.run_batch
    calls = []

    def stop_after_one_round(batch, on_record, on_progress=None, **kw):
        def progress(evaluations):
            calls.append(evaluations)
            runner.request_stop()          # as SIGTERM does: checkpoint after this round, then stop
            if on_progress is not None:
                on_progress(evaluations)
        return original(batch, on_record, progress, **kw)

    monkeypatch.setattr(runner, "run_batch", stop_after_one_round)
    with pytest.raises(KeyboardInterrupt):
        calibrate([CANDIDATE], "extremely_hard", tmp_path / "killed", **args)
    assert len(calls) == 1
    with Store(tmp_path / "killed") as store:
        key = f"maze/{CANDIDATE.stem}/ns/as_extremely_hard"
        assert store.checkpoints(key) and len(store.done(key)) < 2      # stopped mid-batch, checkpointed
    partial = json.loads((tmp_path / "killed" / "calibration.json").read_text())
    assert partial["candidates"][0]["verdict"] == "incomplete"          # the tables of what had finished
    calibrate([CANDIDATE], "extremely_hard", tmp_path / "killed", **args, run=False)   # --tables-only: no run
    assert json.loads((tmp_path / "killed" / "calibration.json").read_text()) == partial and len(calls) == 1
    monkeypatch.setattr(runner, "run_batch", original)
    resumed = calibrate([CANDIDATE], "extremely_hard", tmp_path / "killed", **args)
    assert _results(resumed) == _results(fresh)
    with Store(tmp_path / "fresh") as a, Store(tmp_path / "killed") as b:
        assert snapshots_equal(result_snapshot(a), result_snapshot(b))

    # the confirmation reuses the screen's runs (same seeds) and adds the rest
    with Store(tmp_path / "fresh") as store:
        before = {r["run_index"]: r["stored"] for r in store.runs(cell=key)}
    confirm = calibrate([CANDIDATE], "extremely_hard", tmp_path / "fresh",
                        **{**args, "stage": "confirm", "runs": 3, "algorithms": ["ns", "os", "rs"]})
    with Store(tmp_path / "fresh") as store:
        after = {r["run_index"]: r["stored"] for r in store.runs(cell=key)}
    assert {i: after[i] for i in before} == before and sorted(after) == [0, 1, 2]
    assert [r["done"] for r in confirm["candidates"][0]["results"]] == [3, 3, 3]
    md = (tmp_path / "fresh" / "calibration.md").read_text()
    assert "screening rule" in md and "| RS | " in md and math.isfinite(confirm["candidates"][0]["results"][0]["mean"])
    ns = confirm["candidates"][0]["results"][0]
    assert ns["band_distance"] == band_distance(ns["successes"], 3, ns["mean"], EH)
    assert f"| {CANDIDATE.stem} | {ns['successes']}/3 | " in md.split("## Nearest the band")[1]


def test_a_candidate_out_of_a_band_is_not_run_with_the_later_algorithms(tmp_path, taichi_cpu):
    """NS runs first; its cell fails the band (a tiny budget: the mean is far below it), so OS is not run for the
    candidate, and its verdict is settled; with keep_going OS runs as well."""
    said = []
    args = dict(stage="screen", runs=2, algorithms=["ns", "os"], seed=11, overrides=TINY, progress=False,
                pictures=False)
    report = calibrate([CANDIDATE], "extremely_hard", tmp_path / "cal", **args, log=said.append)
    ns, os_ = report["candidates"][0]["results"]
    assert ns["status"] == "done" and ns["verdict"] == INCONSISTENT
    assert os_["done"] == 0 and report["candidates"][0]["verdict"] == INCONSISTENT
    assert said == [f"{CANDIDATE.stem}: NS inconsistent (0/2 solved), so OS not run for it (--keep-going runs them)"]
    with Store(tmp_path / "cal") as store:
        assert store.runs(cell=f"maze/{CANDIDATE.stem}/os/as_extremely_hard") == []
    again = calibrate([CANDIDATE], "extremely_hard", tmp_path / "cal", **args, keep_going=True, log=said.append)
    assert [r["done"] for r in again["candidates"][0]["results"]] == [2, 2]
    assert again["candidates"][0]["results"][0] == ns   # NS's runs were reused, not rerun


def test_an_edited_candidate_is_refused_by_the_store(tmp_path, taichi_cpu, capsys):
    design = tmp_path / "design.txt"
    design.write_text(CANDIDATE.read_text())
    argv = ["mazes", "calibrate", str(design), "--as", "extremely_hard", "--out", str(tmp_path / "cal"), "--runs",
            "1", "--no-progress", *[f"--set={k}={v}" for k, v in TINY.items()]]
    assert main(argv) == 0
    assert (tmp_path / "cal" / "design.png").exists()
    assert (tmp_path / "cal" / "design_extremely_hard_ns_positions.png").exists()
    capsys.readouterr()
    table = (tmp_path / "cal" / "calibration.md").read_text()
    design.write_text(CANDIDATE.read_text().replace("18.6 181.4", "18.6 181.0", 1))   # move the start
    assert main(argv) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "another version of its maze" in err[0]
    assert (tmp_path / "cal" / "calibration.md").read_text() == table   # no table of old runs under the new file
    assert main([*argv, "--tables-only"]) == 2
    assert "another version of its maze" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------ malformed input
BAD = [
    ("missing-file", ["{tmp}/absent.txt", "--as", "extremely_hard"], "absent.txt"),
    ("malformed-maze", ["{tmp}/bad.txt", "--as", "extremely_hard"], "bad.txt"),
    ("unknown-as", ["{cand}", "--as", "ultra_hard"], "--as"),
    ("unknown-stage", ["{cand}", "--as", "very_hard", "--stage", "final"], "--stage"),
    ("unknown-algorithm", ["{cand}", "--as", "very_hard", "--algorithms", "ns,zz"], "--algorithms"),
    ("zero-runs", ["{cand}", "--as", "very_hard", "--runs", "0"], "--runs"),
    ("bad-override", ["{cand}", "--as", "very_hard", "--set", "generations=0"], "generations"),
    ("grid-override", ["{cand}", "--as", "very_hard", "--set", "maze=hard"], "--set"),
    ("same-name", ["{cand}", "{tmp}/sub/{stem}.txt", "--as", "very_hard"], "CANDIDATE"),
    ("out-is-a-file", ["{cand}", "--as", "very_hard", "--out", "{tmp}/bad.txt"], "--out"),
]


@pytest.mark.parametrize("case, argv, named", BAD, ids=[b[0] for b in BAD])
def test_bad_input_is_one_line_and_exit_status_2(tmp_path, capsys, no_taichi, case, argv, named):
    (tmp_path / "bad.txt").write_text("3\n1 2\n0\n")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / CANDIDATE.name).write_text(CANDIDATE.read_text())
    full = [a.replace("{tmp}", str(tmp_path)).replace("{cand}", str(CANDIDATE)).replace("{stem}", CANDIDATE.stem)
            for a in argv]
    if "--out" not in full:
        full += ["--out", str(tmp_path / "cal")]
    try:
        status = main(["mazes", "calibrate", *full])
    except SystemExit as stop:
        status = stop.code
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert status == 2 and len(err) == 1 and err[0].startswith("error: ") and named in err[0], err
