"""``run experiment``: experiment files, the results store, resume after SIGKILL, equality with ``run maze``."""

from __future__ import annotations

import dataclasses
import json
import os
import random
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ss_taichi.experiment.config import load_experiment, parse_experiment
from ss_taichi.experiment.store import RunRecord, Store, result_snapshot, snapshots_equal
from ss_taichi.run import main

REPO = Path(__file__).resolve().parents[2]
FULL = os.environ.get("SS_TAICHI_FULL", "0") == "1"

TINY = """
name = "tiny"
seed = 7
runs = 3
algorithms = ["ss", "ns"]
[maze]
mazes = ["medium"]
[params]
population_size = 40
generations = 4
episode_steps = 120
k_ss = 10
"""


def write(tmp_path: Path, text: str, name: str = "exp.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def run_exp(path: Path, out: Path, *extra: str) -> int:
    return main(["experiment", str(path), "--out", str(out), "--no-progress", *extra])


def test_every_shipped_experiment_file_parses():
    from ss_taichi.maze.params import SearchParams
    from ss_taichi.softbody.search import SoftSearchParams

    files = sorted((REPO / "experiments").glob("*.toml"))
    assert len(files) >= 10
    for f in files:
        exp = load_experiment(f)
        assert exp.cells and all(c.runs >= 1 for c in exp.cells), f
        keys = [c.key for c in exp.cells]
        assert len(set(keys)) == len(keys), f
        assert len({c.seed for c in exp.cells}) == len(keys), f
        kind = SoftSearchParams if exp.domain == "soft" else SearchParams
        assert all(isinstance(c.params, kind) and c.params.algorithm == c.algorithm for c in exp.cells), f


def test_chapter_6_and_soft_files_have_the_thesis_parameters():
    from ss_taichi.maze.params import defaults_for

    exp = load_experiment(REPO / "experiments" / "ch6_qd_authored.toml")
    cells = {(c.instance, c.algorithm): c.params for c in exp.cells}
    for (maze, algo), p in cells.items():          # as `run maze --chapter 6`
        assert p == defaults_for(maze, algo, chapter=6), (maze, algo)
    assert cells["hard", "ss-lc"].n_lc == 10 and cells["hard", "ns-lc"].n_lc == 5 and cells["hard", "ns"].lam == 0.7
    sweep = load_experiment(REPO / "experiments" / "sensitivity_n_lc.toml")
    assert {c.params.n_lc for c in sweep.cells if c.algorithm == "ss-lc"} == {5, 10, 15, 20}
    soft = load_experiment(REPO / "experiments" / "ch5_soft.toml")
    c = next(c for c in soft.cells if c.key == "soft/7x7x7/ns-ss/default")
    assert (c.params.resolution, c.params.population_size, c.params.generations, c.params.k_ss) == (7, 30, 1000, 15)
    assert c.max_evaluations == 30_000 and c.options == {"model": "mass-spring", "record_behaviours": False}


def test_ch4_file_has_the_thesis_parameters():
    exp = load_experiment(REPO / "experiments" / "ch4_authored.toml")
    cells = {(c.instance, c.algorithm): c.params for c in exp.cells}
    assert len(cells) == 24 and exp.runs == 100
    assert cells["medium", "ss"].k_ss == 200 and cells["hard", "ss"].k_ss == 100
    assert cells["very_hard", "ss"].n_ss == 2 and cells["extremely_hard", "ns"].n_ns == 10
    assert cells["hard", "ns"].max_evaluations == 75_000 and cells["very_hard", "os"].max_evaluations == 250_000
    assert cells["extremely_hard", "ss"].episode_steps == 1000 and all(p.stops_at_solution for p in cells.values())


def test_grid_layers_and_sweep():
    text = TINY + """
[instance_params.medium]
n_ns = 7
[algorithm_params.ss]
k_ss = 12
[sweep]
history = [1, 3]
"""
    exp = parse_experiment(text)
    assert [c.key for c in exp.cells] == ["maze/medium/ss/history=1", "maze/medium/ss/history=3",
                                          "maze/medium/ns/history=1", "maze/medium/ns/history=3"]
    ss = exp.cells[1].params
    assert ss.k_ss == 12 and ss.n_ns == 7 and ss.history == 3 and ss.population_size == 40
    assert exp.cells[2].params.k_ss == 10
    assert parse_experiment(TINY, runs=5).cells[0].runs == 5
    # the seed of a cell depends on the experiment seed and the cell's key only
    other = parse_experiment(TINY.replace('["ss", "ns"]', '["ns"]'))
    assert other.cells[0].seed == parse_experiment(TINY).cells[1].seed


@pytest.mark.parametrize("change, key", [
    (("[maze]", "colour = 3\n[maze]"), "colour"),
    (('algorithms = ["ss", "ns"]', 'algorithms = ["ss", "xs"]'), "algorithms"),
    (('[maze]\nmazes = ["medium"]', 'domain = "soft"\n[soft]\nresolutions = [3]'), "params.episode_steps"),
    (("seed = 7", "seed = 7\nchapter = 7"), "chapter"),
    (("k_ss = 10", "k_ss = 10\nmoea = \"nsga4\""), "params.moea"),
    (("k_ss = 10", "k_ss = 10\n[algorithm_params.ss]\nn_lc = 0"), "algorithm_params.ss.n_lc"),
    (("runs = 3", "runs = 0"), "runs"),
    (("seed = 7", "seed = -1"), "seed"),
    (("k_ss = 10", "k_ss = 10\nn_ss = 11"), "params.n_ss"),
    (("k_ss = 10", "k_ss = 10\nlam = 1.5"), "params.lam"),
    (("k_ss = 10", "k_ss = 10\nno_such_parameter = 1"), "params.no_such_parameter"),
    (('mazes = ["medium"]', 'mazes = ["nowhere"]'), "maze.mazes"),
    (('mazes = ["medium"]', 'mazes = ["medium"]\nsensor_layout = "x"'), "maze.sensor_layout"),
    (("k_ss = 10", "k_ss = 10\n[sweep]\nn_ns = []"), "sweep.n_ns"),
    (("seed = 7", "seed = 7 7"), ""),
])
def test_bad_experiment_files_are_one_line_errors_naming_the_key(tmp_path, capsys, change, key, base=TINY):
    path = write(tmp_path, base.replace(*change))
    assert run_exp(path, tmp_path / "out") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {path}: {key}"), err
    assert not (tmp_path / "out").exists()


def test_tiny_experiment_store_contents_rerun_and_more_runs(taichi_cpu, tmp_path):
    path = write(tmp_path, TINY)
    out = tmp_path / "out"
    assert run_exp(path, out) == 0
    exp = load_experiment(path)
    with Store(out) as store:
        rows = store.runs()
        assert [(r["algorithm"], r["run_index"]) for r in rows] == [("ss", 0), ("ss", 1), ("ss", 2), ("ns", 0),
                                                                    ("ns", 1), ("ns", 2)]
        for r in rows:
            cell = next(c for c in exp.cells if c.key == r["cell"])
            assert r["seed"] == cell.seed and r["version"] == "0.1.0" and r["max_evaluations"] == 160
            assert json.loads(r["params"])["params"]["k_ss"] == 10 and r["seconds"] >= 0
            assert r["solved"] == (r["evaluations_to_solve"] is not None)
            assert store.array_names(r["cell"], r["run_index"]) == ["champion", "generations", "positions"]
            assert store.array(r["cell"], r["run_index"], "positions").shape == (r["evaluations"], 2)
        first = result_snapshot(store)
    assert run_exp(path, out) == 0          # everything is stored: nothing is recomputed
    with Store(out) as store:
        assert [r["stored"] for r in store.runs()] == [r["stored"] for r in rows]
    assert run_exp(path, out, "--runs", "4") == 0
    with Store(out) as store:
        snap = result_snapshot(store)
    assert len(snap) == 8 and snapshots_equal({k: v for k, v in snap.items() if k[1] < 3}, first)
    # another experiment with other parameters for the same cells is refused
    assert run_exp(write(tmp_path, TINY.replace("k_ss = 10", "k_ss = 11"), "b.toml"), out) == 2


def test_a_changed_maze_file_under_stored_results_is_refused(taichi_cpu, tmp_path, capsys):
    import shutil

    from ss_taichi.experiment.runner import instance_digest
    from ss_taichi.experiment.store import Store

    maze = tmp_path / "m.txt"
    shutil.copy(Path(__file__).resolve().parents[2] / "mazes" / "medium.txt", maze)
    text = TINY.replace('mazes = ["medium"]', 'mazes = ["m.txt"]').replace("runs = 3", "runs = 1")
    path = write(tmp_path, text.replace('algorithms = ["ss", "ns"]', 'algorithms = ["ns"]'))
    out = tmp_path / "out"
    assert run_exp(path, out) == 0
    cell = parse_experiment(path.read_text(), base=tmp_path).cells[0]
    with Store(out) as store:
        assert store.meta()[f"instance_digest:{cell.key}"] == instance_digest(cell)
    original, original_digest = maze.read_text(), instance_digest(cell)
    lines = original.splitlines()
    last = next(i for i in range(len(lines) - 1, -1, -1) if lines[i].strip() and not lines[i].startswith("#"))
    ax, ay, bx, by = lines[last].split()
    lines[last] = f"{ax} {ay} {float(bx) - 3} {by}"  # one wall 3 units shorter
    maze.write_text("\n".join(lines) + "\n")
    capsys.readouterr()
    assert run_exp(path, out, "--runs", "2") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "another version of its maze" in err[0] and cell.key in err[0]
    maze.write_text(original)
    assert run_exp(path, out, "--runs", "2") == 0  # the same maze again: resumes
    with Store(out) as store:
        assert [r["run_index"] for r in store.runs(cell=cell.key)] == [0, 1]
    maze.write_text("\n".join(lines) + "\n")  # changed again; this time its results are discarded and rerun
    capsys.readouterr()
    assert run_exp(path, out, "--runs", "1", "--discard-changed") == 0
    assert "discarded 2 runs of 1 cells whose maze file changed" in capsys.readouterr().err
    with Store(out) as store:
        assert store.meta()[f"instance_digest:{cell.key}"] == instance_digest(cell) != original_digest
        after = store.runs(cell=cell.key)
    assert [r["run_index"] for r in after] == [0]  # both old runs deleted, run 0 run again on the changed maze
    assert run_exp(path, out, "--runs", "1") == 0  # and the store now resumes on the changed maze
    assert instance_digest(dataclasses.replace(cell, domain="soft")) is None


def test_a_store_from_before_a_new_parameter_stays_resumable(tmp_path):
    """A parameter added by a later version (here: removed from the stored JSON, as an older version wrote it) is
    no conflict while the cell leaves it at its default; a non-default value or a removed parameter is."""
    exp = parse_experiment(TINY, base=tmp_path)
    cell = exp.cells[0]
    with Store(tmp_path) as store:
        assert store.register_cells(exp.cells, exp.name) == []
        older = json.loads(cell.params_json())
        del older["params"]["species_refresh"], older["params"]["neat"]["innovation_reset_births"]
        store.db.execute("UPDATE cells SET params = ? WHERE cell = ?", (json.dumps(older, sort_keys=True), cell.key))
        store.db.commit()
        assert store.register_cells(exp.cells, exp.name) == []
        changed = dataclasses.replace(cell, params=dataclasses.replace(cell.params, species_refresh=True))
        assert store.register_cells([changed], exp.name) == [cell.key]
        nested = dataclasses.replace(cell, params=dataclasses.replace(
            cell.params, neat=dataclasses.replace(cell.params.neat, innovation_reset_births=250)))
        assert store.register_cells([nested], exp.name) == [cell.key]
        older["params"]["retired_parameter"] = 1
        store.db.execute("UPDATE cells SET params = ? WHERE cell = ?", (json.dumps(older, sort_keys=True), cell.key))
        store.db.commit()
        assert store.register_cells(exp.cells, exp.name) == [cell.key]
        assert store.register_cells([dataclasses.replace(cell, seed=cell.seed + 1)], exp.name) == [cell.key]
    # fields whose default is not the behaviour from before they existed (SearchParams.BEFORE_IT_EXISTED): stored runs
    # predicted from "newest", clustered the initial population twice, bred the Pareto algorithms by tournament --
    # a conflict, unless the field cannot change the cell's algorithm (inert_fields): novelty search has no surprise
    # model, and the single-score algorithms do not breed by the Pareto policy
    def as_algorithm(name: str):
        return dataclasses.replace(cell, algorithm=name, params=dataclasses.replace(cell.params, algorithm=name))

    for folder, algorithm, field, default, before, conflict in (
            ("b", "ss", "surprise_predict_from", "previous", "newest", True),
            ("c", "ss", "surprise_initial_update", "once", "twice", True),
            ("d", "ns-lc", "moea_breeding", "species", "tournament", True),
            ("e", "ns", "surprise_initial_update", "once", "twice", False),
            ("f", "ns", "surprise_predict_from", "previous", "newest", False),
            ("g", "ss", "moea_breeding", "species", "tournament", False),
            ("h", "ns-lc", "surprise_initial_update", "once", "twice", False)):
        this = as_algorithm(algorithm)
        with Store(tmp_path / folder) as store:
            older = json.loads(this.params_json())
            del older["params"][field]
            store.register_cells([this], exp.name)
            store.db.execute("UPDATE cells SET params = ? WHERE cell = ?",
                             (json.dumps(older, sort_keys=True), this.key))
            assert getattr(this.params, field) == default
            assert (field in this.params.inert_fields()) is not conflict
            assert store.register_cells([this], exp.name) == ([this.key] if conflict else [])
            pinned = dataclasses.replace(this, params=dataclasses.replace(this.params, **{field: before}))
            assert store.register_cells([pinned], exp.name) == []
            # an inert field is not a licence for other differences: a retired parameter still conflicts
            store.db.execute("UPDATE cells SET params = ? WHERE cell = ?",
                             (json.dumps({**older, "params": {**older["params"], "retired": 1}}, sort_keys=True),
                              this.key))
            assert store.register_cells([this], exp.name) == [this.key]


def test_a_run_equals_run_maze_with_the_cell_seed(taichi_cpu, tmp_path):
    path = write(tmp_path, TINY)
    assert run_exp(path, tmp_path / "exp") == 0
    cell = load_experiment(path).cells[0]
    assert main(["maze", "--maze", "medium", "--algo", "ss", "--runs", "3", "--population", "40", "--generations",
                 "4", "--k-ss", "10", "--steps", "120", "--no-progress", "--seed", str(cell.seed),
                 "--out", str(tmp_path / "maze")]) == 0
    positions = np.load(tmp_path / "maze" / "positions.npz")
    runs = json.loads((tmp_path / "maze" / "results.json").read_text())["runs"]
    with Store(tmp_path / "exp") as store:
        for i in range(3):
            np.testing.assert_array_equal(store.array(cell.key, i, "positions"), positions[f"run_{i:03d}"])
            row = store.runs(cell=cell.key, run_index=i)[0]
            assert row["evaluations_to_solve"] == runs[i]["evaluations_to_solve"]
            assert row["connections"] == runs[i]["champion_connections"]


def _writer(path: str, start: int) -> None:
    with Store(path) as store:
        for i in range(start, start + 40):
            store.write_run(RunRecord("c", i, 10, False, None, 1.0, 2.0, 0.0, arrays={"x": np.arange(i)}))


class _FakeCell:
    key, domain, instance, algorithm, variant, seed, source, max_evaluations = "c", "maze", "m", "ss", "d", 1, "", 10

    def params_json(self):
        return "{}"


def test_concurrent_writers_lose_nothing(tmp_path):
    import multiprocessing as mp

    with Store(tmp_path) as store:
        store.register_cells([_FakeCell()], "x")
    ctx = mp.get_context("spawn")
    procs = [ctx.Process(target=_writer, args=(str(tmp_path), k * 20)) for k in range(3)]  # overlapping indices
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
        assert p.exitcode == 0
    with Store(tmp_path) as store:
        assert sorted(store.done("c")) == list(range(80))
        assert all(len(store.array("c", i, "x")) == i for i in range(80))
        assert sqlite3.connect(store.path).execute("PRAGMA journal_mode").fetchone()[0] == "wal"


# long enough (about 5 s with start-up) that the kills at 1.5-3.5 s land while it runs
KILLABLE = TINY.replace("generations = 4", "generations = 12").replace("runs = 3", "runs = 4")


@pytest.fixture(scope="module")
def straight(taichi_cpu, tmp_path_factory):
    """The uninterrupted KILLABLE experiment: ``(experiment file, its result snapshot)``."""
    tmp = tmp_path_factory.mktemp("straight")
    path = write(tmp, KILLABLE)
    assert run_exp(path, tmp / "out") == 0
    with Store(tmp / "out") as store:
        return path, result_snapshot(store)


def _kill_and_resume(path: Path, out: Path, kills: int, seed: int) -> tuple[int, Path]:
    """Start the experiment in a subprocess, SIGKILL it at random moments ``kills`` times, then let it finish.

    The moments are random fractions of the time an uninterrupted subprocess takes on this machine, so that the
    first kill lands before the end however fast or slow the machine is; when the machine's load changes so much
    that every attempt finished before its kill, it starts again in a fresh folder with the moments scaled down.
    Returns the number of kills that landed and the folder of the attempt that was killed."""
    rng = random.Random(seed)

    def command(target: Path) -> list[str]:
        return [sys.executable, "-m", "ss_taichi.run", "experiment", str(path), "--out", str(target),
                "--no-progress", "--batch-runs", "2", "--checkpoint-every", "0.3"]

    env = dict(os.environ, PYTHONPATH=str(REPO))
    start = time.perf_counter()
    assert subprocess.run(command(out.parent / f"{out.name}-timing"), cwd=REPO, env=env,
                          capture_output=True).returncode == 0
    duration = time.perf_counter() - start
    for attempt, scale in enumerate((1.0, 0.5, 0.25, 0.1)):
        target = out.parent / f"{out.name}-{attempt}"
        cmd = command(target)
        killed = 0
        for _ in range(kills):
            proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            time.sleep(rng.uniform(0.3, 0.8) * duration * scale)
            if proc.poll() is None:
                os.kill(proc.pid, signal.SIGKILL)
                killed += 1
            proc.wait()
        assert subprocess.run(cmd, cwd=REPO, env=env, capture_output=True).returncode == 0
        if killed:
            break
    return killed, target


@pytest.mark.parametrize("kills", [2, pytest.param(6, marks=[pytest.mark.slow, pytest.mark.skipif(
    not FULL, reason="six kills only with SS_TAICHI_FULL=1")])])
def test_killed_at_random_moments_and_resumed_equals_uninterrupted(straight, tmp_path, kills):
    path, sa = straight
    killed, out = _kill_and_resume(path, tmp_path / "killed", kills, seed=kills)
    assert killed >= 1
    with Store(out) as b:
        sb = result_snapshot(b)
    assert len(sa) == 8 and snapshots_equal(sa, sb)


class _Stop(Exception):
    pass


def _interrupt(store: Store, cell, runs: tuple[int, ...], after: int) -> list[int]:
    """Run the batch ``runs`` of ``cell`` into ``store``, checkpointing after every round, and "kill" it (raise)
    after the ``after``-th checkpoint; returns the evaluations at each checkpoint."""
    from ss_taichi.experiment.runner import Batch, run_batch

    saves = []

    def checkpoint(blob, evaluations):
        store.save_checkpoint(cell.key, runs, blob, evaluations)
        saves.append(evaluations)
        if len(saves) == after:
            raise _Stop

    with pytest.raises(_Stop):
        run_batch(Batch(cell, runs), store.write_run, checkpoint=checkpoint, checkpoint_every=0.0)
    return saves


def test_an_interrupted_batch_continues_from_its_checkpoint(straight, tmp_path):
    from ss_taichi.experiment.runner import plan_batches, run_experiment

    path, reference = straight
    exp = load_experiment(path)
    cell = exp.cells[0]
    with Store(tmp_path / "cp") as store:
        store.register_cells(exp.cells, exp.name)
        saves = _interrupt(store, cell, (1, 3), after=3)
        assert store.checkpoints(cell.key) == [((1, 3), saves[-1])] and 0 < saves[-1] < 2 * cell.max_evaluations
        batches = plan_batches(exp.cells, store, 2)
        assert batches[0].run_indices == (1, 3) and batches[1].run_indices == (0, 2)
        summary = run_experiment(exp, tmp_path / "cp", batch_runs=2, progress=False)
        assert store.checkpoints(cell.key) == []
        assert snapshots_equal(reference, result_snapshot(store))
        # the checkpoint's evaluations were done before: not this call's work
        assert summary["evaluations"] == sum(r["evaluations"] for r in store.runs()) - saves[-1]


def test_a_store_merged_with_its_checkpoints_resumes_elsewhere_to_the_same_results(straight, tmp_path):
    """Two machines: one ran runs 0 and 2 and was stopped inside the batch (1, 3); their stores are merged into a
    third with ``report merge --checkpoints``, which resumes to the uninterrupted results."""
    from ss_taichi.experiment.runner import Batch, run_batch, run_experiment
    from ss_taichi.report import main as report_main

    path, reference = straight
    exp = load_experiment(path)
    cell = exp.cells[0]
    with Store(tmp_path / "a") as a:
        a.register_cells(exp.cells, exp.name)
        saves = _interrupt(a, cell, (1, 3), after=2)
    with Store(tmp_path / "b") as b:
        b.register_cells(exp.cells, exp.name)
        run_batch(Batch(cell, (0, 2)), b.write_run)
    assert report_main(["merge", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "c"),
                        "--checkpoints"]) == 0
    with Store(tmp_path / "c") as c:
        assert c.checkpoints(cell.key) == [((1, 3), saves[-1])] and c.done(cell.key) == {0, 2}
    run_experiment(exp, tmp_path / "c", batch_runs=2, progress=False)
    with Store(tmp_path / "c") as c:
        assert c.checkpoints(cell.key) == [] and snapshots_equal(reference, result_snapshot(c))


def test_sigterm_checkpoints_the_running_batch_and_exits_130(taichi_cpu, tmp_path):
    path = write(tmp_path, KILLABLE.replace("generations = 24", "generations = 80"))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "ss_taichi.run", "experiment", str(path), "--out", str(out), "--no-progress"]
    proc = subprocess.Popen(cmd, cwd=REPO, env=dict(os.environ, PYTHONPATH=str(REPO)), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    end = time.monotonic() + 60
    while not (out / "results.sqlite").exists() and time.monotonic() < end:  # the handler is installed by then
        time.sleep(0.1)
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "resume" in err
    with Store(out) as store:
        assert store.checkpoints(load_experiment(path).cells[0].key)


def test_subsets_and_dry_run(taichi_cpu, tmp_path, capsys):
    path = write(tmp_path, TINY.replace('mazes = ["medium"]', 'mazes = ["medium", "hard"]'))
    out = tmp_path / "out"
    assert run_exp(path, out, "--dry-run") == 0
    assert "4 cells, 12 of 12 runs pending" in capsys.readouterr().out and not out.exists()
    assert run_exp(path, out, "--instances", "hard", "--algorithms", "ns", "--runs", "1") == 0
    with Store(out) as store:
        assert [r["cell"] for r in store.runs()] == ["maze/hard/ns/default"]
    capsys.readouterr()
    assert run_exp(path, out, "--dry-run", "--runs", "1") == 0
    assert "4 cells, 3 of 4 runs pending" in capsys.readouterr().out
    assert run_exp(path, out, "--instances", "very_hard") == 2
    assert capsys.readouterr().err.startswith("error: --instances: 'very_hard' is not in the experiment")


# ---------------------------------------------------------------------------------------------- QD algorithms
QD = """
name = "qd"
seed = 11
runs = 2
chapter = 6
algorithms = ["ns-lc", "ss-lc"]
[maze]
mazes = ["medium"]
[params]
population_size = 20
generations = 3
episode_steps = 100
k_ss = 5
[algorithm_params.ss-lc]
n_lc = 3
"""


def test_a_qd_run_equals_run_maze_chapter_6_with_the_cell_seed(taichi_cpu, tmp_path):
    path = write(tmp_path, QD)
    assert run_exp(path, tmp_path / "exp") == 0
    exp = load_experiment(path)
    cell = next(c for c in exp.cells if c.algorithm == "ss-lc")
    assert cell.params.lam == 0.7 and cell.params.n_ss == 2 and cell.params.n_lc == 3     # Table 6.2 + override
    assert exp.cells[0].params.n_lc == 5
    assert main(["maze", "--maze", "medium", "--algo", "ss-lc", "--chapter", "6", "--runs", "2", "--population",
                 "20", "--generations", "3", "--k-ss", "5", "--n-lc", "3", "--steps", "100", "--no-progress",
                 "--seed", str(cell.seed), "--out", str(tmp_path / "maze")]) == 0
    config = json.loads((tmp_path / "maze" / "config.json").read_text())
    assert json.loads(cell.params_json())["params"] == config["params"]        # the same parameters
    positions = np.load(tmp_path / "maze" / "positions.npz")
    runs = json.loads((tmp_path / "maze" / "results.json").read_text())["runs"]
    with Store(tmp_path / "exp") as store:
        assert len(store.runs()) == 4
        for i in range(2):
            np.testing.assert_array_equal(store.array(cell.key, i, "positions"), positions[f"run_{i:03d}"])
            row = store.runs(cell=cell.key, run_index=i)[0]
            assert row["evaluations_to_solve"] == runs[i]["evaluations_to_solve"]
            assert row["connections"] == runs[i]["champion_connections"]


# ---------------------------------------------------------------------------------------------- soft robots
SOFT = """
name = "soft"
domain = "soft"
seed = 5
runs = 2
algorithms = ["os", "ns-ss"]
[soft]
resolutions = [3]
[params]
population_size = 6
generations = 3
k_ss = 2
n_ss = 1
"""


@pytest.fixture(scope="module")
def soft_straight(taichi_cpu, tmp_path_factory):
    """The uninterrupted SOFT experiment: ``(experiment file, store directory, result snapshot)``."""
    tmp = tmp_path_factory.mktemp("soft")
    path = write(tmp, SOFT)
    assert run_exp(path, tmp / "out", "--threads", "1") == 0
    with Store(tmp / "out") as store:
        return path, tmp / "out", result_snapshot(store)


def test_a_soft_run_equals_run_soft_with_the_cell_seed(soft_straight, tmp_path):
    path, out, snap = soft_straight
    cell = next(c for c in load_experiment(path).cells if c.algorithm == "ns-ss")
    assert cell.instance == "3x3x3" and cell.params.resolution == 3 and cell.max_evaluations == 18
    assert main(["soft", "--res", "3", "--algo", "ns-ss", "--runs", "2", "--population", "6", "--generations", "3",
                 "--k-ss", "2", "--n-ss", "1", "--seed", str(cell.seed), "--no-progress", "--threads", "1",
                 "--out", str(tmp_path / "soft")]) == 0
    config = json.loads((tmp_path / "soft" / "config.json").read_text())
    assert json.loads(cell.params_json())["params"] == config["params"]["ns-ss"]
    runs = json.loads((tmp_path / "soft" / "results.json").read_text())["runs"]
    assert len(snap) == 4
    for i in range(2):
        row, arrays = snap[cell.key, i]
        d = tmp_path / "soft" / "runs" / f"{i:03d}-ns-ss"
        assert row["best"] == runs[i]["best_fitness"] and row["solved"] is False
        assert row["evaluations"] == 18 and row["metrics"]["explored_bins"] == runs[i]["explored_bins"]
        history = (d / "history.csv").read_text().splitlines()
        column = history[0].split(",").index("best_fitness")
        assert arrays["best_fitness"].shape == arrays["mean_fitness"].shape == (3,)
        np.testing.assert_array_equal(arrays["best_fitness"], [float(h.split(",")[column]) for h in history[1:]])
        assert arrays["champion"] == json.loads((d / "best_robot.json").read_text())
        assert arrays["features"] == json.loads((d / "features.json").read_text())
        trail = np.loadtxt(d / "best_trajectory.csv", delimiter=",", skiprows=1)
        np.testing.assert_allclose(arrays["champion_trajectory"], trail[:, 1:], rtol=0, atol=1e-12)
        np.testing.assert_allclose(trail[1, 0], row["metrics"]["sample_interval"])


def test_an_interrupted_soft_batch_continues_from_its_checkpoint(soft_straight, tmp_path):
    from ss_taichi.experiment.runner import Batch, plan_batches, run_batch, run_experiment

    path, _, reference = soft_straight
    exp = load_experiment(path)
    cell = exp.cells[1]
    with Store(tmp_path / "cp") as store:
        store.register_cells(exp.cells, exp.name)
        assert _interrupt(store, cell, (0, 1), after=1) == [12]     # killed after the first generation
        assert store.checkpoints(cell.key) == [((0, 1), 12)] and not store.done(cell.key)
        assert plan_batches(exp.cells, store, None)[1] == Batch(cell, (0, 1))
        run_experiment(exp, tmp_path / "cp", progress=False)
        assert store.checkpoints(cell.key) == []
        assert snapshots_equal(reference, result_snapshot(store))
    # a batch of one run (another batch size) gives the same runs too
    with Store(tmp_path / "single") as store:
        store.register_cells(exp.cells, exp.name)
        run_batch(Batch(cell, (1,)), store.write_run)
        assert snapshots_equal({k: v for k, v in reference.items() if k == (cell.key, 1)}, result_snapshot(store))


@pytest.mark.parametrize("change, key", [
    (("n_ss = 1", "n_ss = 1\nepisode_steps = 100"), "params.episode_steps"),
    (("n_ss = 1", "n_ss = 1\n[algorithm_params.os]\nk_ss = 7"), "algorithm_params.os.k_ss"),
    (("n_ss = 1", "n_ss = 1\nbody_length = \"hull\""), "params.body_length"),
    (("n_ss = 1", "n_ss = 1\nresolution = 4"), "params.resolution"),
    (('["os", "ns-ss"]', '["os", "ns-lc"]'), "algorithms"),
    (("resolutions = [3]", "resolutions = [3]\nmodel = \"rigid\""), "soft.model"),
    (("seed = 5", "seed = 5\nchapter = 6"), "chapter"),
    (("n_ss = 1", "n_ss = 1\n[instance_params.3x3x3]\npopulation_size = 1"), "instance_params.3x3x3.population_size"),
])
def test_bad_soft_experiment_files_are_one_line_errors_naming_the_key(tmp_path, capsys, change, key):
    test_bad_experiment_files_are_one_line_errors_naming_the_key(tmp_path, capsys, change, key, base=SOFT)


def test_a_resumed_batch_counts_in_the_bar_but_not_in_its_rate(capsys):
    from types import SimpleNamespace

    from ss_taichi.experiment.runner import Progress

    class EmptyStore:
        def runs(self):
            return []

    cell = SimpleNamespace(key="m", domain="maze", runs=1, max_evaluations=1000)
    progress = Progress(EmptyStore(), [cell], disable=False, desc="x")
    progress.batch_resumed(0, 500)  # a checkpoint of 500 evaluations
    tq = progress.bar
    assert tq.n == 500 and tq.initial == 500 and progress.initial == 500
    tq.start_t -= 10.0  # 10 s later, 10 more evaluations
    tq.last_print_t -= 10.0
    progress.batch_progress(0, 510)
    assert tq.n == 510
    assert tq.format_dict["rate"] < 2.0  # ~1 evaluation/s; the jump to 500 would read as ~50/s
    progress.batch_finished(0)
    assert progress.base - progress.initial == 10
    progress.close()


def test_progress_bar_shows_solutions_for_mazes_and_best_fitness_for_soft_robots():
    from types import SimpleNamespace

    from ss_taichi.experiment.runner import Progress

    class FakeStore:
        def runs(self):
            return [{"cell": "m", "run_index": 0, "solved": True, "evaluations": 10, "best": 0.0},
                    {"cell": "s", "run_index": 0, "solved": False, "evaluations": 30, "best": 4.5}]

    maze = SimpleNamespace(key="m", domain="maze", runs=2, max_evaluations=100)
    soft = SimpleNamespace(key="s", domain="soft", runs=2, max_evaluations=60)
    bar = Progress(FakeStore(), [maze, soft], disable=True, desc="x")
    assert bar.bar.postfix == "runs 2/4 solved 1 best 4.50 BL"
    bar.run_finished(RunRecord("s", 1, 60, False, None, 7.25, 0.0, 0.0), 60, True)
    assert bar.bar.postfix == "runs 3/4 solved 1 best 7.25 BL"
    only_soft = Progress(FakeStore(), [soft], disable=True, desc="x")
    assert only_soft.bar.postfix == "runs 1/2 best 4.50 BL"
