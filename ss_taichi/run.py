"""Command line: ``python -m ss_taichi.run <command> ...``.

This module only parses arguments and dispatches; each command lives in ``ss_taichi.cli.<module>``
and exposes ``add_parser(subparsers)`` (which sets ``func``). Command modules import their heavy
dependencies (Taichi, the simulators, the evolution loop) only when they run, so ``--help`` is fast.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from ss_taichi.cli.common import build_dispatcher, dispatch

__all__ = ["main", "COMMANDS"]

#: command name -> module under ss_taichi.cli that implements it.
COMMANDS: dict[str, str] = {
    "experiment": "ss_taichi.cli.experiment",
    "maze": "ss_taichi.cli.evolve_maze",
    "mazes": "ss_taichi.cli.maze_tools",
    "replay": "ss_taichi.cli.replay",
    "simulate": "ss_taichi.cli.simulate",
    "soft": "ss_taichi.cli.evolve_soft",
}


def build_parser() -> argparse.ArgumentParser:
    return build_dispatcher("python -m ss_taichi.run",
                            "Surprise search, novelty search and quality diversity on Taichi simulators.",
                            COMMANDS, "COMMAND")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit status (2 for bad input)."""
    return dispatch(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
