"""Throughput benchmarks: ``python -m ss_taichi.bench maze|search|physics|cpp ...``.

Each benchmark lives in ``ss_taichi.benchmarks.<name>`` and exposes ``add_parser(subparsers)``;
speed goals live here, never in timed tests. Figures measured on the project machines are kept in
BENCHMARKS.md together with the command that produced them.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from ss_taichi.cli.common import build_dispatcher, dispatch

__all__ = ["main", "BENCHMARKS"]

BENCHMARKS: dict[str, str] = {
    "maze": "ss_taichi.benchmarks.maze",
    "search": "ss_taichi.benchmarks.search",
    "physics": "ss_taichi.benchmarks.physics",
    "cpp": "ss_taichi.benchmarks.cpp",
}


def main(argv: Sequence[str] | None = None) -> int:
    """Run a benchmark; returns the process exit status (2 for bad input)."""
    return dispatch(build_dispatcher("python -m ss_taichi.bench", __doc__.splitlines()[0], BENCHMARKS, "BENCHMARK"),
                    argv)


if __name__ == "__main__":
    sys.exit(main())
