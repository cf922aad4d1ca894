"""``python -m ss_taichi.run mazes path|generate|show|select|tournament|calibrate|variants``: maze utilities."""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

from ss_taichi.cli.common import (
    PhaseProgress,
    add_arch_flag,
    parse_int_range,
    parse_overrides,
    print_json,
    require_positive,
    seed_value,
    start_runtime,
)
from ss_taichi.errors import InputError
from ss_taichi.files import check_output_dir

__all__ = ["add_parser"]


def add_parser(subparsers) -> None:
    from ss_taichi.maze.astar import METRICS  # noqa: PLC0415  (NumPy import cost)

    parser = subparsers.add_parser("mazes", help="maze utilities: A* path length, generator, drawing")
    sub = parser.add_subparsers(dest="mazes_command", metavar="ACTION", required=True)

    path = sub.add_parser("path", help="shortest start-to-goal path (A*, the thesis' maze complexity)")
    path.add_argument("maze", metavar="MAZE", help="authored maze name (medium, hard, very_hard, extremely_hard) or a maze file")
    path.add_argument("--clearance", type=float, default=None,
                      help="minimum distance of grid points from walls (default 0.75; see docs/maze.md)")
    path.add_argument("--metric", choices=METRICS, default="chebyshev",
                      help="chebyshev: every move 1 unit, the thesis' complexity (default); octile: diagonals "
                      "sqrt(2), the travel length (with --clearance 8, the robot radius; docs/maze.md)")
    path.add_argument("--json", action="store_true", help="print {length, path} as JSON")
    path.set_defaults(func=_path)

    gen = sub.add_parser("generate", help="procedural mazes by recursive division")
    gen.add_argument("--count", type=int, default=60, help="number of mazes (default 60)")
    gen.add_argument("--subdivisions", type=parse_int_range, default=(2, 6),
                     help="subdivision count or inclusive range A-B, drawn per maze (default 2-6)")
    gen.add_argument("--seed", type=seed_value, required=True, help="root seed; the same seed gives the same mazes")
    gen.add_argument("--cell", type=float, default=25.0, help="cell size = minimum corridor and gap width (default 25)")
    gen.add_argument("--out", type=Path, required=True, help="output folder (created)")
    gen.add_argument("--png", action="store_true", help="also draw each maze as PNG")
    gen.set_defaults(func=_generate)

    sel = sub.add_parser("select", help="select deceptive generated mazes: objective search never solves them in R "
                         "runs, vanilla NS-LC at least once (thesis section 6.1.2); resumable")
    sel.add_argument("--candidates", type=int, default=800, help="candidate mazes generated (default 800)")
    sel.add_argument("--keep", type=int, default=60, help="stop when this many mazes are kept (default 60)")
    sel.add_argument("--seed", type=seed_value, required=True, help="root seed (mazes and runs)")
    sel.add_argument("--out", type=Path, required=True, help="output folder; rerun the same command to resume")
    sel.add_argument("--runs", type=int, default=50, help="R: runs per algorithm and maze (default 50)")
    sel.add_argument("--generations", type=int, default=600, help="budget in generations (default 600)")
    sel.add_argument("--population", type=int, default=250, help="population size (default 250)")
    sel.add_argument("--steps", type=int, default=300, help="simulation steps (default 300)")
    sel.add_argument("--subdivisions", type=parse_int_range, default=(5, 12), help="range A-B (default 5-12)")
    sel.add_argument("--n-lc", type=int, default=15, help="vanilla NS-LC n_LC (default 15)")
    sel.add_argument("--n-ns", type=int, default=15, help="vanilla NS-LC n_NS (default 15)")
    sel.add_argument("--batch-mazes", type=int, default=4,
                     help="mazes whose runs advance together in one driver / kernel launch (default 4)")
    sel.add_argument("--cell", type=float, default=25.0, help="generator cell size (default 25)")
    sel.add_argument("--indices", type=parse_int_range, default=None,
                     help="test only candidates A-B (0-based, inclusive): a shard for one machine; the same seed and "
                     "flags elsewhere give every maze the verdict of an unsharded selection")
    sel.add_argument("--max-chunks", type=int, default=None, help="stop after this many chunks (resume later)")
    sel.add_argument("--checkpoint-every", type=float, default=60.0, help="seconds between checkpoints")
    sel.add_argument("--sensor-layout", choices=("lehman2011", "fixed"), default="lehman2011")
    sel.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_arch_flag(sel)
    sel.set_defaults(func=_select)

    tour = sub.add_parser("tournament", help="run algorithms on a maze set and tabulate thesis Table 6.3 (share of "
                          "mazes where the row algorithm has strictly more successes); resumable")
    tour.add_argument("mazes", type=Path, help="folder of maze files (e.g. a `mazes select` output)")
    tour.add_argument("--algos", default="ns,ns-lc,nss-lc,ss-lc,ns-ss-lc",
                      help="comma-separated algorithms (default ns,ns-lc,nss-lc,ss-lc,ns-ss-lc); processes "
                      "with disjoint --algos may share one --out, and a last call naming them all writes the table")
    tour.add_argument("--runs", type=int, default=50, help="runs per algorithm and maze (default 50)")
    tour.add_argument("--seed", type=seed_value, required=True, help="root seed")
    tour.add_argument("--out", type=Path, required=True, help="output folder; rerun the same command to resume")
    tour.add_argument("--set", dest="overrides", action="append", default=[], metavar="NAME=VALUE",
                      help="parameter override for every algorithm, e.g. --set generations=100 (repeatable)")
    tour.add_argument("--checkpoint-every", type=float, default=60.0, help="seconds between checkpoints")
    tour.add_argument("--sensor-layout", choices=("lehman2011", "fixed"), default="lehman2011")
    tour.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_arch_flag(tour)
    tour.set_defaults(func=_tournament)

    cal = sub.add_parser("calibrate", help="run maze designs with the parameters of the maze they are to replace "
                         "and judge them by issue 20's bands (A*, OS/RS none, NS successes and mean); resumable")
    cal.add_argument("candidates", nargs="+", type=Path, metavar="CANDIDATE", help="maze files to calibrate")
    cal.add_argument("--as", dest="target", required=True, metavar="MAZE",
                     help="the maze each candidate is to replace: very_hard or extremely_hard (its chapter-4 "
                     "parameters and bands)")
    cal.add_argument("--out", type=Path, required=True, help="output folder (results.sqlite, calibration.md/json, "
                     "pictures); rerun the same command to resume")
    cal.add_argument("--stage", default="screen", metavar="STAGE",
                     help="screen (default: 5 NS runs) or confirm (20 runs of NS, OS and RS); they share the store")
    cal.add_argument("--runs", type=int, default=None, help="runs per algorithm (default: 5 screen, 20 confirm)")
    cal.add_argument("--algorithms", default=None,
                     help="comma-separated algorithms (default: ns for screen, ns,os,rs for confirm; add os to a "
                     "screen as a quick deception check; others are reported, never judged)")
    cal.add_argument("--seed", type=seed_value, default=2026, help="root seed of the calibration (default 2026)")
    cal.add_argument("--set", dest="overrides", action="append", default=[], metavar="NAME=VALUE",
                     help="parameter override for every run (repeatable; e.g. for a quick trial)")
    cal.add_argument("--checkpoint-every", type=float, default=300.0,
                     help="seconds between checkpoints of a running batch in the store (default 300)")
    cal.add_argument("--discard-changed", action="store_true",
                     help="delete stored results of a candidate whose file changed since they ran, and rerun it "
                     "(without it such a store is refused)")
    cal.add_argument("--no-progress", action="store_true", help="no progress bar")
    cal.add_argument("--keep-going", action="store_true",
                     help="run every algorithm of every candidate (default: the algorithms run in order, and a "
                     "candidate whose cell fails its band is not run with the later ones)")
    cal.add_argument("--tables-only", action="store_true",
                     help="run nothing: write calibration.md/json from what the store holds (e.g. while the "
                     "calibration runs in another process)")
    add_arch_flag(cal)
    cal.set_defaults(func=_calibrate)

    var = sub.add_parser("variants", help="random variants of a maze design (dead-end pockets, walls moved "
                         "sideways, lengthened or shortened) that pass a calibration band's geometry checks")
    var.add_argument("base", metavar="BASE", help="the design: an authored maze name or a maze file")
    var.add_argument("--as", dest="target", required=True, metavar="MAZE",
                     help="the maze the variants are candidates for: very_hard or extremely_hard (its A* band)")
    var.add_argument("--count", type=int, default=10, help="variants to write (default 10)")
    var.add_argument("--seed", type=seed_value, default=2026, help="root seed (default 2026)")
    var.add_argument("--edits", type=parse_int_range, default=(1, 3), metavar="LOW-HIGH",
                     help="edits per variant (default 1-3)")
    var.add_argument("--operators", default="pocket,shift,stretch",
                     help="comma-separated edits to draw from: pocket, shift, stretch, open (removes an interior "
                     "wall); default pocket,shift,stretch")
    var.add_argument("--out", type=Path, required=True, help="output folder (the variants' files, variants.json "
                     "and variants.csv); screen them with mazes calibrate")
    var.add_argument("--png", action="store_true", help="also draw each variant with its A* path")
    var.set_defaults(func=_variants)

    show = sub.add_parser("show", help="draw a maze (with its A* path) as PNG")
    show.add_argument("maze", metavar="MAZE", help="maze name or file")
    show.add_argument("--out", type=Path, required=True, help="PNG file to write")
    show.set_defaults(func=_show)


def _path(args: argparse.Namespace) -> int:
    from ss_taichi.maze.astar import DEFAULT_CLEARANCE, shortest_path  # noqa: PLC0415  (NumPy import cost)
    from ss_taichi.maze.instances import resolve_maze  # noqa: PLC0415  (NumPy import cost)

    clearance = DEFAULT_CLEARANCE if args.clearance is None else args.clearance
    if not clearance > 0:
        raise InputError("--clearance", "", f"expected a positive number, got {clearance}")
    maze = resolve_maze(args.maze, "MAZE")
    result = shortest_path(maze, clearance, args.metric)
    length = result.length if result.solvable else None
    if args.json:
        print_json({"maze": maze.name, "length": length, "clearance": clearance, "metric": args.metric,
                    "path": result.path.tolist()})
    else:
        print("unreachable" if length is None else f"{round(length, 1):g}")
    return 0 if result.solvable else 1


def _generate(args: argparse.Namespace) -> int:
    from ss_taichi.maze.generator import GeneratorParams, generate_mazes  # noqa: PLC0415  (NumPy import cost)
    from ss_taichi.maze.plot import save_maze_png  # noqa: PLC0415  (NumPy import cost)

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


def _variants(args: argparse.Namespace) -> int:
    from ss_taichi.maze.calibration import BANDS  # noqa: PLC0415  (NumPy import cost)
    from ss_taichi.maze.instances import resolve_maze  # noqa: PLC0415  (NumPy import cost)
    from ss_taichi.maze.variants import VariantParams, make_variants  # noqa: PLC0415  (NumPy import cost)

    if args.target not in BANDS:
        raise InputError("--as", "", f"expected one of {', '.join(BANDS)}, got {args.target!r}")
    if args.count < 1:
        raise InputError("--count", "", f"expected a positive integer, got {args.count}")
    operators = tuple(o.strip() for o in args.operators.split(",") if o.strip())
    try:
        params = VariantParams(edits=tuple(args.edits), operators=operators)
    except ValueError as error:
        raise InputError("--operators" if "operators" in str(error) else "--edits", "", str(error)) from None
    base = resolve_maze(args.base, "BASE")
    check_output_dir(args.out, "--out")
    band = BANDS[args.target]
    variants, drawn = make_variants(base, args.count, args.seed, band, params)
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for v in variants:
        file = args.out / f"{v.maze.name}.txt"
        edits = "; ".join(", ".join(f"{k} {val}" for k, val in e.items()) for e in v.edits)
        v.maze.save(file, comment=(f"ss_taichi variant {v.maze.name} of {args.base}, seed {args.seed}"
                                   f", for {args.target}: A* {v.geometry['astar']:g}\nedits: {edits}"))
        if args.png:
            from ss_taichi.maze.astar import shortest_path  # noqa: PLC0415  (NumPy import cost)
            from ss_taichi.maze.plot import save_maze_png  # noqa: PLC0415  (NumPy import cost)

            save_maze_png(v.maze, file.with_suffix(".png"), path=shortest_path(v.maze).path,
                          title=f"{v.maze.name}: A* {v.geometry['astar']:g}")
        rows.append({"name": v.maze.name, "file": file.name, "walls": v.maze.n_walls, "astar": v.geometry["astar"],
                     "travel_length": v.geometry["travel_length"], "edits": v.edits})
    (args.out / "variants.json").write_text(json.dumps(
        {"base": base.name, "base_argument": str(args.base), "target": args.target, "seed": args.seed,
         "astar_range": list(band.astar_range), "edits": list(params.edits), "operators": list(params.operators),
         "candidates_drawn": drawn, "variants": rows}, indent=1) + "\n")
    with open(args.out / "variants.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=["name", "file", "walls", "astar", "travel_length", "edits"])
        writer.writeheader()
        writer.writerows({**r, "edits": json.dumps(r["edits"])} for r in rows)
    low, high = band.astar_range
    if not variants:
        print(f"no variant of {base.name} passed the {args.target} geometry checks (A* {low:g}-{high:g}) in {drawn} "
              "candidates; try more --edits or other --operators", file=sys.stderr)
        return 1
    print(f"wrote {len(variants)} variants of {base.name} (A* {low:g}-{high:g}, {drawn} candidates drawn) to "
          f"{args.out}; screen them with: python -m ss_taichi.run mazes calibrate {args.out}/*.txt --as "
          f"{args.target} --out DIR")
    return 0


def _show(args: argparse.Namespace) -> int:
    from ss_taichi.maze.astar import shortest_path  # noqa: PLC0415  (NumPy import cost)
    from ss_taichi.maze.instances import resolve_maze  # noqa: PLC0415  (NumPy import cost)
    from ss_taichi.maze.plot import save_maze_png  # noqa: PLC0415  (NumPy import cost)

    maze = resolve_maze(args.maze, "MAZE")
    result = shortest_path(maze)
    save_maze_png(maze, args.out, path=result.path, title=f"{maze.name}: A* length {result.length:g}")
    print(f"wrote {args.out}")
    return 0


def _select(args: argparse.Namespace) -> int:
    from ss_taichi.maze.selection import SelectionParams, select_mazes  # noqa: PLC0415  (NumPy, Numba, SciPy import cost)

    require_positive(args, "candidates", "keep", "runs", "generations", "population", "steps", "n_lc", "n_ns",
                     "batch_mazes", "checkpoint_every")
    if args.indices is not None and args.indices[1] >= args.candidates:
        raise InputError("--indices", "", f"expected a range within the candidates 0-{args.candidates - 1}, "
                         f"got {args.indices[0]}-{args.indices[1]}")
    if args.max_chunks is not None and args.max_chunks < 0:
        raise InputError("--max-chunks", "", f"expected a non-negative integer, got {args.max_chunks}")
    sel = SelectionParams(candidates=args.candidates, keep=args.keep, runs=args.runs, generations=args.generations,
                          population_size=args.population, episode_steps=args.steps, subdivisions=args.subdivisions,
                          n_lc=args.n_lc, n_ns=args.n_ns, batch_mazes=args.batch_mazes, cell=args.cell,
                          indices=args.indices)
    start_runtime(args)
    bars = PhaseProgress(disable=args.no_progress)
    try:
        state = select_mazes(sel, args.seed, args.out, sensor_layout=args.sensor_layout,
                             checkpoint_every=args.checkpoint_every, max_chunks=args.max_chunks, log=bars.log,
                             on_step=bars)
    except ValueError as error:
        raise InputError(args.out, "", str(error)) from None
    finally:
        bars.close()
    tested = sum(1 for v in state["mazes"].values() if "verdict" in v)
    kept = sum(1 for v in state["mazes"].values() if v.get("verdict") == "kept")
    print(f"{tested} mazes tested, {kept} kept ({state['seconds']:.0f} s of selection in all); "
          f"{args.out}/selected.csv, summary.md, selection.json")
    return 0


def _tournament(args: argparse.Namespace) -> int:
    from ss_taichi.evo.algorithms import ALGORITHMS  # noqa: PLC0415  (SciPy, NumPy import cost)
    from ss_taichi.maze.instances import load_maze  # noqa: PLC0415  (NumPy import cost)
    from ss_taichi.maze.selection import tournament  # noqa: PLC0415  (NumPy, Numba, SciPy import cost)

    require_positive(args, "runs", "checkpoint_every")
    algos = [a.strip() for a in args.algos.split(",") if a.strip()]
    bad = [a for a in algos if a not in ALGORITHMS]
    if bad or len(algos) < 2:
        raise InputError("--algos", "", f"expected >= 2 of {', '.join(ALGORITHMS)}, got {args.algos!r}")
    files = sorted(p for p in args.mazes.glob("*.txt")) if args.mazes.is_dir() else []
    if not files:
        raise InputError(args.mazes, "", "no maze files (*.txt) in this folder")
    for file in files:  # a malformed maze is refused before the runtime starts
        load_maze(file)
    start_runtime(args)
    bars = PhaseProgress(disable=args.no_progress)
    try:
        tournament(algos, files, args.runs, args.seed, args.out, overrides=parse_overrides(args.overrides),
                   sensor_layout=args.sensor_layout, checkpoint_every=args.checkpoint_every, log=bars.log,
                   on_step=bars)
    except ValueError as error:
        raise InputError(args.out, "", str(error)) from None
    finally:
        bars.close()
    print((args.out / "tournament.md").read_text(), end="")
    print(f"per-maze successes in {args.out}/successes.csv")
    return 0


def _calibrate(args: argparse.Namespace) -> int:
    import signal  # noqa: PLC0415

    from ss_taichi.experiment.calibration import calibrate  # noqa: PLC0415  (NumPy, SciPy import cost)

    require_positive(args, "checkpoint_every", *(["runs"] if args.runs is not None else []))
    check_output_dir(args.out, "--out")
    algorithms = None if args.algorithms is None else [a.strip() for a in args.algorithms.split(",") if a.strip()]
    previous = {sig: signal.signal(sig, _stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        report = calibrate(args.candidates, args.target, args.out, stage=args.stage, runs=args.runs,
                           algorithms=algorithms, seed=args.seed, overrides=parse_overrides(args.overrides),
                           arch=args.arch, threads=args.threads, checkpoint_every=args.checkpoint_every,
                           discard_changed=args.discard_changed, progress=not args.no_progress,
                           run=not args.tables_only, keep_going=args.keep_going, log=_log)
    except KeyboardInterrupt:
        print(f"interrupted: finished runs and the running batch's checkpoint are stored in {args.out}; repeat the "
              "command to resume", file=sys.stderr)
        return 130
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    for c in report["candidates"]:
        parts = [f"{r['algorithm'].upper()} {r['successes']}/{r['done']}"
                 + (f", band distance {r['band_distance']:.2f}" if r.get("status") == "done"
                    and r.get("band_distance") is not None else "") for r in c["results"] if r.get("done")]
        print(f"{c['name']}: {c['verdict']}" + (f" ({', '.join(parts)})" if parts else ""))
    print(f"tables in {args.out}/calibration.md and calibration.json")
    return 0 if all(c["verdict"] != "incomplete" for c in report["candidates"]) else 1


def _stop(signum, frame):  # noqa: ARG001
    from ss_taichi.experiment.runner import STOP, request_stop  # noqa: PLC0415  (NumPy import cost)

    if STOP.is_set():
        raise KeyboardInterrupt
    request_stop()


def _log(line: str) -> None:
    print(line, flush=True)
