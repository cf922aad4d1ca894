"""Shared fixtures. The Taichi runtime is started once per session through ss_taichi.runtime."""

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


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
