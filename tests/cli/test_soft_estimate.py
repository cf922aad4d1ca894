"""``run soft``'s cost model (ss_taichi.physics.softbody_cost): the announced run time, its warning above an hour,
and the one-line refusal of a lattice and population that do not fit the available memory. No simulation runs."""

from __future__ import annotations

import argparse
import tracemalloc
from types import SimpleNamespace

import numpy as np
import pytest

from ss_taichi import machine
from ss_taichi.cli import evolve_soft
from ss_taichi.errors import InputError
from ss_taichi.physics import softbody_cost
from ss_taichi.physics.softbody_packing import material_grid, pack_batch
from ss_taichi.physics.softbody_params import SoftBodyParams
from ss_taichi.run import main


def test_the_run_time_is_voxel_steps_times_the_cost_of_one_over_the_busy_cores(monkeypatch):
    monkeypatch.setattr(softbody_cost, "SECONDS_PER_VOXEL_STEP_CORE", 1e-6)
    assert softbody_cost.estimate_seconds(10, 2, 100, 2) == pytest.approx(10 * 8 * 100 * 1e-6 / 2)
    assert softbody_cost.estimate_seconds(3, 2, 100, 16) == pytest.approx(3 * 8 * 100 * 1e-6 / 3)  # 3 robots, 3 cores


def test_the_memory_is_the_baseline_plus_every_voxel_in_flight(monkeypatch):
    monkeypatch.setattr(softbody_cost, "BYTES_PER_VOXEL", 1000)
    monkeypatch.setattr(softbody_cost, "BASELINE_BYTES", 5)
    assert softbody_cost.estimate_bytes(10, 30) == 5 + 30 * 1000 * 1000


def test_the_bytes_per_voxel_cover_the_packing_peak_of_full_lattices():
    robots = [material_grid(np.full((5, 5, 5), 1 + i % 4)) for i in range(4)]
    tracemalloc.start()
    pack_batch(robots, SoftBodyParams(), "mass-spring")
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert 0.8 * softbody_cost.BYTES_PER_VOXEL < peak / (4 * 125) <= softbody_cost.BYTES_PER_VOXEL


def test_an_episode_of_the_stiffest_mix_has_the_shortest_time_step():
    assert softbody_cost.episode_steps("mass-spring") == 14480  # 0.4 s at dt = 27.6 µs (bench physics --robots full)
    assert softbody_cost.episode_steps("fem") > softbody_cost.episode_steps("mass-spring")


@pytest.mark.parametrize("seconds, text", [(0.2, "1 s"), (40, "40 s"), (720, "12 min"), (7800, "2 h 10 min"),
                                           (3 * 86400 + 4 * 3600, "3 d 4 h")])
def test_durations_read_in_two_units(seconds, text):
    assert softbody_cost.describe_duration(seconds) == text


def test_the_available_memory_is_read_from_the_system():
    available = machine.available_memory()
    assert available is None or available > 2**20


def fake_runs(generations: int, done: int, population: int, count: int):
    return [SimpleNamespace(params=SimpleNamespace(generations=generations, population_size=population),
                            generation=done) for _ in range(count)]


@pytest.mark.parametrize("cost, warned", [(1e-9, False), (1e-3, True)])
def test_the_estimate_is_one_stderr_line_with_a_warning_above_an_hour(monkeypatch, capsys, cost, warned):
    monkeypatch.setattr(softbody_cost, "SECONDS_PER_VOXEL_STEP_CORE", cost)
    args = argparse.Namespace(resolution=4, model="mass-spring")
    evolve_soft.announce_duration(args, fake_runs(generations=10, done=4, population=5, count=2), threads=1)
    err = capsys.readouterr().err
    seconds = 2 * 6 * 5 * 64 * 14480 * cost
    assert err.count("\n") == 1 and err.startswith("estimated run time: at most about ")
    assert f"about {softbody_cost.describe_duration(seconds)} on this machine (60 robot-episodes" in err
    assert ("warning: more than an hour" in err) == warned


def test_a_run_beyond_the_available_memory_is_refused_in_one_line_before_anything_is_written(monkeypatch, capsys,
                                                                                              tmp_path):
    monkeypatch.setattr(machine, "available_memory", lambda: 2**30)
    out = tmp_path / "run"
    assert main(["soft", "--res", "40", "--population", "30", "--runs", "2", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: --res: a launch of 60 robots of 40³ voxels needs about")
    assert "more than the 1.0 GiB available" in err and not out.exists()


def test_no_memory_check_where_the_available_memory_is_unknown(monkeypatch):
    monkeypatch.setattr(machine, "available_memory", lambda: None)
    evolve_soft.refuse_beyond_memory(1000, 30)  # nothing to compare with: the run goes ahead
    monkeypatch.setattr(machine, "available_memory", lambda: 10**9)
    with pytest.raises(InputError, match="^--res: "):
        evolve_soft.refuse_beyond_memory(1000, 1)
