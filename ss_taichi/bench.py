"""Throughput benchmarks: ``python -m ss_taichi.bench maze|physics ...``.

Each benchmark lives in ``ss_taichi.benchmarks.<name>`` and exposes ``add_parser(subparsers)``;
speed goals live here, never in timed tests. Figures measured on the project machines are kept in
BENCHMARKS.md together with the command that produced them.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

from ss_taichi.cli.common import OneLineErrorParser
from ss_taichi.errors import InputError

__all__ = ["main", "BENCHMARKS"]

BENCHMARKS: dict[str, str] = {
    "maze": "ss_taichi.benchmarks.maze",
}


def main(argv: Sequence[str] | None = None) -> int:
    parser = OneLineErrorParser(prog="python -m ss_taichi.bench", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="benchmark", metavar="BENCHMARK", required=True)
    for module_name in BENCHMARKS.values():
        importlib.import_module(module_name).add_parser(sub)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except InputError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
