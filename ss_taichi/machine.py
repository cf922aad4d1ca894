"""What this machine offers a run: its available memory and the cores a run may use (read from the system, for the
commands' estimates and memory refusals; nothing here knows a simulator or a search)."""

from __future__ import annotations

import os

__all__ = ["available_memory", "cpu_cores"]


def available_memory() -> int | None:
    """Bytes of memory available to a new process: ``MemAvailable`` of ``/proc/meminfo``, else the free physical
    pages (``os.sysconf``), else None (unknown: no check)."""
    try:
        with open("/proc/meminfo") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return None


def cpu_cores(threads: int | None) -> int:
    """The cores a run uses: ``threads`` (``--threads``) if given, else the cores this process may run on."""
    if threads:
        return threads
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1
