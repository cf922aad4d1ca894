"""Shared fixtures. The Taichi runtime is started once per session through ss_taichi.runtime; the compiled NEAT
engine is compiled (or loaded from Numba's cache) once at the start, so that the commands tests run in child
processes find the cache warm instead of each compiling it."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
#: Statistical / large-batch tests run in full only when SS_TAICHI_FULL=1 (CI runs a reduced form).
FULL = os.environ.get("SS_TAICHI_FULL", "0") == "1"


@pytest.fixture(scope="session")
def taichi_cpu():
    """Initialise Taichi on the CPU once for the whole session and return the RuntimeInfo."""
    from ss_taichi import runtime

    info = runtime.current()
    if info is None or info.is_gpu:
        info = runtime.init("cpu")
    return info


@pytest.fixture(scope="session", autouse=True)
def compiled_engine():
    """Fill Numba's on-disk cache of the compiled engine before any test (a fresh clone compiles it here, once)."""
    from ss_taichi.evo.engine_warm_up import cache_is_warm, compile_engine

    compile_engine()
    assert cache_is_warm()


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
