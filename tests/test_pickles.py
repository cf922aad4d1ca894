"""Run directories and experiment stores written before the Domain refactor resume after it, to the same results.

The fixtures (``tests/fixtures/pre_domain/``, see its README) were written by the code at commit 3f6f35b: run
directories stopped mid-run and an experiment store with a checkpointed batch, with the files that code wrote
when it finished them.
"""

from __future__ import annotations

import json
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest

from ss_taichi.experiment.store import Store, result_snapshot, snapshots_equal
from ss_taichi.run import main

FIXTURES = Path(__file__).resolve().parent / "fixtures" / "pre_domain"
EXPECTED = json.loads((FIXTURES / "expected.json").read_text())


def _same_files(final: Path, produced: Path) -> None:
    expected = sorted(p.relative_to(final) for p in final.rglob("*") if p.is_file())
    assert expected
    for rel in expected:
        got = produced / rel
        assert got.is_file(), rel
        if rel.suffix == ".npz":
            a, b = np.load(final / rel), np.load(got)
            assert sorted(a.files) == sorted(b.files), rel
            for name in a.files:
                assert a[name].dtype == b[name].dtype and np.array_equal(a[name], b[name]), (rel, name)
        else:
            assert (final / rel).read_bytes() == got.read_bytes(), rel


def _with_out(args: list[str], out: Path) -> list[str]:
    args = list(args)
    args[args.index("--out") + 1] = str(out)
    return args


@pytest.mark.parametrize("name", ["maze-ss", "maze-nss-lc", "maze-ns", "soft"])
def test_an_old_run_directory_resumes_to_the_old_results(taichi_cpu, tmp_path, name):
    out = tmp_path / name
    shutil.copytree(FIXTURES / name, out)
    assert main([*_with_out(EXPECTED[name]["args"], out), "--resume"]) == 0
    _same_files(FIXTURES / f"{name}-final", out)


def test_an_old_experiment_store_resumes_to_the_old_results(taichi_cpu, tmp_path):
    """The store's cells were recorded before ``surprise_initial_update`` and ``moea_breeding`` existed (they
    clustered the initial population twice, and nss-lc bred by tournament) and with ``outputs_recurrent = true``
    (the default until decision 48): the experiment file without them is refused, and resumes once it pins the old
    values."""
    out = tmp_path / "experiment"
    shutil.copytree(FIXTURES / "experiment", out)
    with Store(out) as store:
        assert store.checkpoints("maze/medium/ss/default")  # the interrupted batch is there to continue
    args = ["--out", str(out), "--no-progress", "--threads", "1"]
    assert main(["experiment", str(FIXTURES / "experiment.toml"), *args]) == 2  # other parameters than stored
    pinned = tmp_path / "experiment.toml"  # its last table is [params]
    pinned.write_text((FIXTURES / "experiment.toml").read_text()
                      + '    surprise_initial_update = "twice"\n    moea_breeding = "tournament"\n'
                      + '    "neat.outputs_recurrent" = true\n')
    assert main(["experiment", str(pinned), *args]) == 0
    expected = pickle.loads((FIXTURES / "experiment_expected.pkl").read_bytes())
    with Store(out) as store:
        assert snapshots_equal(expected, result_snapshot(store))
