"""A run starts with the reference engine while a child compiles the compiled one, and switches without a trace."""

from __future__ import annotations

import dataclasses

import pytest

from ss_taichi.evo import engine_warm_up
from ss_taichi.evo.engine_warm_up import EngineWarmUp
from ss_taichi.evo.lockstep import LockstepRuns, WeightHashEvaluator
from ss_taichi.evo.params import SteadyStateParams


class _Driver:
    def __init__(self) -> None:
        self.engines: list[str] = []

    def use_engine(self, name: str) -> None:
        self.engines.append(name)


class _Child:
    def __init__(self, code: int | None) -> None:
        self.returncode = code

    def poll(self):
        return self.returncode


def test_a_warm_cache_or_the_reference_engine_starts_nothing(monkeypatch):
    monkeypatch.setattr(engine_warm_up, "cache_is_warm", lambda: True)
    driver = _Driver()
    assert EngineWarmUp(driver, "compiled").child is None and driver.engines == ["compiled"]
    monkeypatch.setattr(engine_warm_up, "cache_is_warm", lambda: False)
    driver = _Driver()
    assert EngineWarmUp(driver, "reference").child is None and driver.engines == ["reference"]


def test_a_cold_cache_compiles_in_a_child_and_the_driver_switches_when_it_is_done(monkeypatch):
    monkeypatch.setattr(engine_warm_up, "cache_is_warm", lambda: False)
    driver = _Driver()
    warm = EngineWarmUp(driver, "compiled")  # a real child: it compiles (or loads) the engine and exits 0
    assert driver.engines == ["reference"]
    assert warm.child.wait(timeout=600) == 0
    warm.poll()
    assert driver.engines == ["reference", "compiled"] and warm.child is None
    warm.poll()
    assert driver.engines == ["reference", "compiled"]


def test_a_failed_child_keeps_the_reference_engine_and_says_so_once(monkeypatch, capsys):
    monkeypatch.setattr(engine_warm_up, "cache_is_warm", lambda: True)
    driver = _Driver()
    warm = EngineWarmUp(driver, "compiled")
    warm.child = _Child(None)
    warm.poll()
    assert driver.engines == ["compiled"]  # still compiling: no switch
    warm.child = _Child(3)
    warm.poll()
    warm.poll()
    err = capsys.readouterr().err
    assert err.count("warning: compiling the NEAT engine failed (exit 3)") == 1
    assert driver.engines == ["compiled"]


@pytest.mark.parametrize("algorithm", ["ss", "ns-lc"])
@pytest.mark.parametrize("switch_after", [1, 7])
def test_switching_engines_mid_run_changes_nothing(switch_after, algorithm):
    params = dataclasses.replace(SteadyStateParams(algorithm=algorithm, population_size=30, generations=4),
                                 record_positions=False)

    def run(first: str, then: str):
        driver = LockstepRuns(params, WeightHashEvaluator(), root_seed=2, run_indices=[0, 1], engine=first)
        rounds = 0
        while driver.step():
            rounds += 1
            if rounds == switch_after:
                driver.use_engine(then)
        return [([r.genomes[s] for s in r.order], r.fitness[r.order].tolist(), r.spid[r.order].tolist())
                for r in driver.runs]

    assert run("reference", "compiled") == run("compiled", "compiled") == run("reference", "reference")
