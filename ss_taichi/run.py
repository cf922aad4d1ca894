"""Command line: ``python -m ss_taichi.run <command> ...``.

This module only parses arguments and dispatches; each command lives in ``ss_taichi.cli.<module>``
and exposes ``add_parser(subparsers)`` (which sets ``func``). Commands are imported lazily so that
``--help`` stays fast and a broken optional dependency only affects its own command.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from ss_taichi.cli.common import OneLineErrorParser
from ss_taichi.errors import InputError

__all__ = ["main", "COMMANDS"]

#: command name -> module under ss_taichi.cli that implements it.
COMMANDS: dict[str, str] = {
    "maze": "ss_taichi.cli.maze",
    "mazes": "ss_taichi.cli.mazes",
    "replay": "ss_taichi.cli.replay",
}


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineErrorParser(
        prog="python -m ss_taichi.run",
        description="Surprise search, novelty search and quality diversity on Taichi simulators.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module_name in COMMANDS.values():
        importlib.import_module(module_name).add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit status (2 for bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except InputError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
