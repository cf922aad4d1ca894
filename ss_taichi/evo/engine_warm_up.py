"""Compile the compiled engine in a child process while a run starts with the reference engine (the same decisions).

``python -m ss_taichi.evo.engine_warm_up`` is the child: it runs small steady-state runs with the compiled engine (a
single-score one and a multi-objective one, whose species breeding uses the compiled NSGA-II fitness), which
compiles every compiled function with the argument types runs use and writes Numba's on-disk cache.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numba

from ss_taichi.evo import (
    neat_compiled,
    novelty_compiled,
    nsga2_compiled,
    numpy_sums,
    pcg64,
    population_compiled,
    speciation_compiled,
)
from ss_taichi.evo.engines import get_engine
from ss_taichi.evo.lockstep import LockstepRuns, WeightHashEvaluator
from ss_taichi.evo.params import SteadyStateParams

__all__ = ["COMPILED_MODULES", "EngineWarmUp", "cache_is_warm", "compile_engine"]


#: The modules whose Numba functions the compiled engine uses (their on-disk cache is what a warm-up fills).
COMPILED_MODULES = (neat_compiled, pcg64, numpy_sums, speciation_compiled, population_compiled, nsga2_compiled,
                    novelty_compiled)


def _compiled_functions() -> list:
    """The Numba dispatchers of :data:`COMPILED_MODULES` (each once)."""
    seen: dict[int, object] = {}
    for module in COMPILED_MODULES:
        for value in vars(module).values():
            if isinstance(value, numba.core.registry.CPUDispatcher):
                seen.setdefault(id(value), value)
    return list(seen.values())


def cache_is_warm() -> bool:
    """True when every compiled function has a Numba cache index newer than its source (then nothing compiles;
    Numba's cache locations are read from the dispatchers, and anything unexpected counts as cold)."""
    try:
        for function in _compiled_functions():
            index = Path(function._cache._cache_file._index_path)
            source = Path(function.py_func.__code__.co_filename)
            if not index.exists() or index.stat().st_mtime < source.stat().st_mtime:
                return False
    except (AttributeError, OSError):
        return False
    return True


class EngineWarmUp:
    """Compile the compiled engine without making a run wait for it.

    Compiling the engine takes 10–20 s on a small VM the first time after install (then Numba's cache loads it in
    under a second). Engines make the same decisions, so a driver can start with the reference engine while a child
    process compiles the compiled one into the cache, and switch (:meth:`poll`, after every round) when the child
    is done. With a warm cache, or ``engine="reference"``, the driver uses ``engine`` at once and nothing starts.

    Args:
        driver: anything with ``use_engine(name)`` (the lock-step drivers, the soft search).
        engine: the engine the user asked for.
    """

    def __init__(self, driver, engine: str) -> None:
        self.driver = driver
        self.engine = get_engine(engine).name
        self.child: subprocess.Popen | None = None
        if self.engine == "compiled" and not cache_is_warm():
            self.child = subprocess.Popen([sys.executable, "-m", "ss_taichi.evo.engine_warm_up"], stdin=subprocess.DEVNULL,
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            driver.use_engine("reference")
        else:
            driver.use_engine(self.engine)

    def poll(self) -> None:
        """Switch the driver to the compiled engine once the child has compiled it (a failed child: keep the
        reference engine, which is the same search, and say so once)."""
        if self.child is None or self.child.poll() is None:
            return
        code, self.child = self.child.returncode, None
        if code == 0:
            self.driver.use_engine(self.engine)
        else:
            print(f"warning: compiling the NEAT engine failed (exit {code}); continuing with the reference engine "
                  "(the same search, slower)", file=sys.stderr)

    def close(self) -> None:
        """Stop a child still compiling (the run ended first)."""
        if self.child is not None and self.child.poll() is None:
            self.child.kill()
            self.child.wait()
        self.child = None


def compile_engine() -> None:
    """Compile (or load) every compiled function with the argument types runs use: small steady-state runs (``ss``,
    and ``ns-lc`` for the NSGA-II fitness of species breeding)."""
    for algorithm, generations in (("ss", 4), ("ns-lc", 2)):
        params = dataclasses.replace(SteadyStateParams(algorithm=algorithm, population_size=30,
                                                       generations=generations), record_positions=False)
        LockstepRuns(params, WeightHashEvaluator(), root_seed=0, run_indices=[0], engine="compiled").run()


if __name__ == "__main__":
    compile_engine()
