"""The single owner of the Taichi runtime: the only module in the package that calls ``ti.init``.

Kernels compile lazily on first use, so importing ``ss_taichi.physics`` does no work; whoever
runs a simulation first calls :func:`init` (the CLI does it from ``--arch``), or the simulators call
:func:`ensure_initialized`, which initialises the CPU backend with the defaults below.

Decisions (documented in docs/architecture.md):
    * ``fast_math=False`` by default, so that kernels follow IEEE float semantics and agree with the
      NumPy references in ``tests/`` to float32 rounding; pass ``fast_math=True`` to trade that for speed.
    * ``--arch gpu`` asks for CUDA, then Vulkan; when neither is present the CPU backend is used and a
      one-line warning is printed to stderr.
"""

from __future__ import annotations

import contextlib
import io
import sys
from dataclasses import dataclass

__all__ = ["ARCHES", "RuntimeInfo", "init", "ensure_initialized", "current", "reset"]

ARCHES = ("cpu", "gpu", "cuda", "vulkan")


@dataclass(frozen=True)
class RuntimeInfo:
    """What :func:`init` actually started.

    Attributes:
        requested: the arch the caller asked for (``cpu``, ``gpu``, ``cuda`` or ``vulkan``).
        arch: the backend Taichi runs on (``x64``, ``arm64``, ``cuda``, ``vulkan``).
        threads: CPU threads Taichi may use (``None`` = all cores).
        seed: the seed handed to ``ti.init(random_seed=...)``.
        debug: whether bounds checks are on.
        fast_math: whether Taichi's fast-math optimisations are on.
    """

    requested: str
    arch: str
    threads: int | None
    seed: int
    debug: bool
    fast_math: bool = False

    @property
    def is_gpu(self) -> bool:
        return self.arch in ("cuda", "vulkan", "metal", "opengl", "gles", "dx11", "dx12", "amdgpu")


_current: RuntimeInfo | None = None


def _ti():
    import taichi as ti  # noqa: PLC0415  (imported lazily: no Taichi work at package import)

    return ti


def init(
    arch: str = "cpu",
    *,
    seed: int = 0,
    debug: bool = False,
    threads: int | None = None,
    fast_math: bool = False,
    device_memory_fraction: float | None = None,
) -> RuntimeInfo:
    """Initialise Taichi once for this process (re-initialising resets it and recompiles kernels).

    Args:
        arch: ``cpu`` (default), ``gpu`` (CUDA, else Vulkan, else CPU with a warning),
            ``cuda`` or ``vulkan`` (the same fallback applies).
        seed: Taichi's ``random_seed``; the package keeps all randomness on the NumPy side, so this
            only matters to user kernels.
        debug: enable Taichi's bounds checks (slow; used by the test-suite).
        threads: cap on CPU threads; ``1`` makes multithreaded reductions deterministic.
        fast_math: allow Taichi's fast-math optimisations.
        device_memory_fraction: fraction of GPU memory to pre-allocate (CUDA only).

    Returns:
        The :class:`RuntimeInfo` describing the backend actually in use.
    """
    global _current
    if arch not in ARCHES:
        raise ValueError(f"arch must be one of {', '.join(ARCHES)}, got {arch!r}")
    if (_current is not None and _current.requested == arch and _current.threads == threads
            and _current.seed == int(seed) and _current.debug == bool(debug) and _current.fast_math == bool(fast_math)):
        return _current  # already running as asked: re-initialising would only recompile every kernel
    ti = _ti()
    kwargs: dict = dict(random_seed=int(seed), debug=bool(debug), fast_math=bool(fast_math), log_level=ti.ERROR)
    if threads is not None:
        kwargs["cpu_max_num_threads"] = int(threads)
    if device_memory_fraction is not None:
        kwargs["device_memory_fraction"] = float(device_memory_fraction)
    if _current is not None:
        ti.reset()
    # ti.init prints "[Taichi] Starting on arch=..." to stdout, which would corrupt --json output.
    with contextlib.redirect_stdout(io.StringIO()):
        _start(ti, arch, kwargs)
    _current = RuntimeInfo(requested=arch, arch=_arch_name(ti), threads=threads, seed=int(seed), debug=bool(debug),
                           fast_math=bool(fast_math))
    return _current


def _start(ti, arch: str, kwargs: dict) -> None:
    if arch == "cpu":
        ti.init(arch=ti.cpu, **kwargs)
    else:
        candidates = {"gpu": (ti.cuda, ti.vulkan), "cuda": (ti.cuda,), "vulkan": (ti.vulkan,)}[arch]
        started = False
        for candidate in candidates:
            try:
                ti.init(arch=candidate, **kwargs)
            except Exception:  # noqa: BLE001  (a missing driver surfaces as various runtime errors)
                continue
            if _arch_name(ti) not in ("x64", "arm64"):
                started = True
                break
            ti.reset()
        if not started:
            print(f"warning: --arch {arch}: no CUDA or Vulkan device found, running on the CPU", file=sys.stderr)
            ti.init(arch=ti.cpu, **kwargs)


def _arch_name(ti) -> str:
    from taichi.lang import impl  # noqa: PLC0415

    return str(impl.current_cfg().arch).split(".")[-1]


def ensure_initialized() -> RuntimeInfo:
    """Return the running backend, initialising the default CPU backend if nobody has yet."""
    return _current if _current is not None else init("cpu")


def current() -> RuntimeInfo | None:
    """The backend started by :func:`init`, or ``None``."""
    return _current


def reset() -> None:
    """Tear the runtime down (tests use this between backends)."""
    global _current
    if _current is not None:
        _ti().reset()
        _current = None
