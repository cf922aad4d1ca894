"""``Store.merge_from`` and ``report merge``: stores combined without losing, doubling or mixing runs."""

from __future__ import annotations

import numpy as np
import pytest

from ss_taichi.errors import InputError
from ss_taichi.experiment.store import RunRecord, Store, result_snapshot, snapshots_equal
from ss_taichi.report import main as report_main


class _Cell:
    domain, instance, algorithm, variant, source, max_evaluations = "maze", "m", "ss", "default", "", 100

    def __init__(self, key: str = "maze/m/ss/default", seed: int = 1, params: str = "{}") -> None:
        self.key, self.seed, self._params = key, seed, params

    def params_json(self) -> str:
        return self._params

    def matches_stored(self, stored: str) -> bool:
        return stored == self._params


def _record(i: int, *, solved: bool | None = None, cell: str = "maze/m/ss/default") -> RunRecord:
    solved = i % 2 == 0 if solved is None else solved
    return RunRecord(cell, i, 60 + i, solved, 50 + i if solved else None, float(i), 3.0 + i, 1.0,
                     metrics={"i": i}, arrays={"positions": np.arange(2 * i, dtype=np.float32).reshape(i, 2)})


def _store(path, runs, cells=None, digest="abc"):
    cells = cells or [_Cell()]
    with Store(path) as store:
        store.set_meta(experiment_text=path.name)
        store.register_cells(cells, "exp")
        store.check_instances({c.key: digest for c in cells})
        for i in runs:
            store.write_run(_record(i))
    return path


def test_merging_disjoint_and_overlapping_runs_gives_the_store_that_ran_them_all(tmp_path):
    _store(tmp_path / "all", range(6))
    _store(tmp_path / "a", [0, 1, 2])
    _store(tmp_path / "b", [2, 3, 4, 5])
    with Store(tmp_path / "m") as m, Store(tmp_path / "a") as a, Store(tmp_path / "b") as b:
        first, second = m.merge_from(a), m.merge_from(b)
        assert (first.cells, first.runs, first.runs_present, first.arrays) == (1, 3, 0, 3)
        assert (second.cells, second.runs, second.runs_present, second.arrays) == (0, 3, 1, 3)
        with Store(tmp_path / "all") as everything:
            assert snapshots_equal(result_snapshot(everything), result_snapshot(m))
        assert m.meta()["instance_digest:maze/m/ss/default"] == "abc" and m.meta()["experiment_text"] == "a"


def test_without_arrays_the_runs_come_and_the_positions_stay(tmp_path):
    _store(tmp_path / "a", range(4))
    with Store(tmp_path / "m") as m, Store(tmp_path / "a") as a:
        counts = m.merge_from(a, arrays=False)
        assert (counts.runs, counts.arrays) == (4, 0)
        assert [r["evaluations_to_solve"] for r in m.runs()] == [50, None, 52, None]
        assert m.array("maze/m/ss/default", 2, "positions") is None
        assert a.array("maze/m/ss/default", 2, "positions").shape == (2, 2)


@pytest.mark.parametrize("change", ["seed", "params", "digest", "result"])
def test_a_conflicting_source_is_refused_whole(tmp_path, change):
    _store(tmp_path / "m", [0])
    cell = _Cell(seed=2) if change == "seed" else _Cell(params='{"k": 1}') if change == "params" else _Cell()
    with Store(tmp_path / "a") as a:
        a.register_cells([cell, _Cell("maze/other/ss/default")], "exp")
        a.check_instances({cell.key: "xyz" if change == "digest" else "abc"})
        a.write_run(_record(0, solved=change != "result"))   # run 0 differs only in the "result" case
        a.write_run(_record(1))
    with Store(tmp_path / "m") as m, Store(tmp_path / "a") as a:
        before = result_snapshot(m)
        with pytest.raises(InputError) as error:
            m.merge_from(a)
        assert str(a.path) in str(error.value)
        assert snapshots_equal(before, result_snapshot(m)) and [c["cell"] for c in m.cells()] == [cell.key]


def test_checkpoints_come_only_for_batches_still_to_run(tmp_path):
    _store(tmp_path / "m", [0])
    with Store(tmp_path / "m") as m:
        m.save_checkpoint("maze/m/ss/default", (4, 5), b"here", 7)
    with Store(tmp_path / "a") as a:
        a.register_cells([_Cell()], "exp")
        a.save_checkpoint("maze/m/ss/default", (0, 1), b"finished here", 10)   # run 0 is done in m
        a.save_checkpoint("maze/m/ss/default", (2, 3), b"resumable", 20)
        a.save_checkpoint("maze/m/ss/default", (5, 6), b"overlaps m's", 30)
    with Store(tmp_path / "m") as m, Store(tmp_path / "a") as a:
        assert m.merge_from(a).checkpoints == 0
        assert m.merge_from(a, checkpoints=True).checkpoints == 1
        assert sorted(m.checkpoints("maze/m/ss/default")) == [((2, 3), 20), ((4, 5), 7)]
        assert m.load_checkpoint("maze/m/ss/default", (2, 3)) == b"resumable"


def test_report_merge_command(tmp_path, capsys):
    _store(tmp_path / "a", [0, 1])
    _store(tmp_path / "b", [1, 2])
    assert report_main(["merge", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "m"),
                        "--no-arrays"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].endswith("1 runs added (1 already there), 0 arrays, 0 checkpoints")
    with Store(tmp_path / "m") as m:
        assert m.done("maze/m/ss/default") == {0, 1, 2}
        assert m.runs()[2]["metrics"] == {"i": 2} and m.array("maze/m/ss/default", 2, "positions") is None
    # bad input: one line, exit 2, nothing created
    assert report_main(["merge", str(tmp_path / "nothing"), "--out", str(tmp_path / "n")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nothing" in err and "results.sqlite" in err
    assert not (tmp_path / "n").exists()
    assert report_main(["merge", str(tmp_path / "a"), "--out", str(tmp_path / "a")]) == 2
    assert "--out store itself" in capsys.readouterr().err
