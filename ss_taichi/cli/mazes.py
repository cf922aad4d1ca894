"""``python -m ss_taichi.run mazes path|generate|show``: maze utilities."""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from ss_taichi.cli.common import parse_int_range, print_json
from ss_taichi.errors import InputError

__all__ = ["add_parser"]


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser("mazes", help="maze utilities: A* path length, generator, drawing")
    sub = parser.add_subparsers(dest="mazes_command", metavar="ACTION", required=True)

    path = sub.add_parser("path", help="shortest start-to-goal path (A*, the thesis' maze complexity)")
    path.add_argument("maze", help="authored maze name (medium, hard, very_hard, extremely_hard) or a maze file")
    path.add_argument("--clearance", type=float, default=None,
                      help="minimum distance of grid points from walls (default 0.75; see docs/maze.md)")
    path.add_argument("--json", action="store_true", help="print {length, path} as JSON")
    path.set_defaults(func=_path)

    gen = sub.add_parser("generate", help="procedural mazes by recursive division")
    gen.add_argument("--count", type=int, default=60, help="number of mazes (default 60)")
    gen.add_argument("--subdivisions", type=parse_int_range, default=(2, 6),
                     help="subdivision count or inclusive range A-B, drawn per maze (default 2-6)")
    gen.add_argument("--seed", type=int, required=True, help="root seed; the same seed gives the same mazes")
    gen.add_argument("--cell", type=float, default=25.0, help="cell size = minimum corridor and gap width (default 25)")
    gen.add_argument("--out", type=Path, required=True, help="output folder (created)")
    gen.add_argument("--png", action="store_true", help="also draw each maze as PNG")
    gen.set_defaults(func=_generate)

    show = sub.add_parser("show", help="draw a maze (with its A* path) as PNG")
    show.add_argument("maze", help="maze name or file")
    show.add_argument("--out", type=Path, required=True, help="PNG file to write")
    show.set_defaults(func=_show)


def _path(args: argparse.Namespace) -> int:
    from ss_taichi.maze.astar import DEFAULT_CLEARANCE, shortest_path  # noqa: PLC0415
    from ss_taichi.maze.mazes import resolve_maze  # noqa: PLC0415

    clearance = DEFAULT_CLEARANCE if args.clearance is None else args.clearance
    if not clearance > 0:
        raise InputError("--clearance", "", f"expected a positive number, got {clearance}")
    maze = resolve_maze(args.maze)
    result = shortest_path(maze, clearance)
    length = result.length if result.solvable else None
    if args.json:
        print_json({"maze": maze.name, "length": length, "clearance": clearance, "path": result.path.tolist()})
    else:
        print("unreachable" if length is None else f"{length:g}")
    return 0 if result.solvable else 1


def _generate(args: argparse.Namespace) -> int:
    from ss_taichi.maze.generator import GeneratorParams, generate_mazes  # noqa: PLC0415
    from ss_taichi.maze.plot import save_maze_png  # noqa: PLC0415

    if args.count < 1:
        raise InputError("--count", "", f"expected a positive integer, got {args.count}")
    try:
        params = GeneratorParams(cell=args.cell)
    except ValueError as error:
        raise InputError("--cell", "", str(error)) from None
    args.out.mkdir(parents=True, exist_ok=True)
    mazes = generate_mazes(args.count, args.subdivisions, args.seed, params)
    rows = []
    for maze in mazes:
        file = args.out / f"{maze.name}.txt"
        meta = maze.meta
        maze.save(file, comment=(f"ss_taichi generated maze {maze.name}: recursive division, seed {meta['seed']}, "
                                 f"index {meta['index']}, {meta['subdivisions']} subdivisions, "
                                 f"A* length {meta['astar_length']:g}"))
        if args.png:
            save_maze_png(maze, file.with_suffix(".png"),
                          title=f"{maze.name}: R={meta['subdivisions']}, L={meta['astar_length']:g}")
        rows.append({"name": maze.name, "file": file.name, "seed": meta["seed"], "index": meta["index"],
                     "subdivisions": meta["subdivisions"], "astar_length": meta["astar_length"]})
    with open(args.out / "index.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    (args.out / "index.json").write_text(json.dumps(
        {"generator": "recursive-division", "seed": args.seed, "subdivisions": list(args.subdivisions),
         "cell": args.cell, "mazes": rows}, indent=1) + "\n")
    print(f"wrote {len(rows)} mazes and index.csv/index.json to {args.out}")
    return 0


def _show(args: argparse.Namespace) -> int:
    from ss_taichi.maze.astar import shortest_path  # noqa: PLC0415
    from ss_taichi.maze.mazes import resolve_maze  # noqa: PLC0415
    from ss_taichi.maze.plot import save_maze_png  # noqa: PLC0415

    maze = resolve_maze(args.maze)
    result = shortest_path(maze)
    save_maze_png(maze, args.out, path=result.path, title=f"{maze.name}: A* length {result.length:g}")
    print(f"wrote {args.out}")
    return 0
