"""``python -m ss_taichi.bench cpp``: the original C++ novelty search, built and timed beside ours.

Speed is a ratio measured on the same machine in the same minutes (these VMs drift by ±50 % between hours), so
this builds Lehman's Novelty Search C++ (``git clone https://github.com/jal278/novelty-search-cpp``; pass the
checkout as ``--source``) in a scratch directory, runs its real-time maze novelty search (experiment 2) to
solution ``--runs`` times, one process at a time, and reports its evaluations per CPU-second (the children's user
+ system time). With ``--compare`` it then runs ``bench search --algo ns --runs 50 --generations 3 --threads 1``
in this process and prints both figures and their ratio.

Building on today's g++ needs ``-fpermissive -std=gnu++98`` and one fix: ``Species::reproduce_one`` returns
``false`` as an ``Organism*`` (species.cpp), which is rewritten to ``0`` in the scratch copy. The C++ seeds its
generator from the clock and pid, so its runs differ from one call to the next; its evaluations count the initial
population (250) and every offspring up to the solver (``Maze solved by indiv# N``).

With ``--budget N`` each run is also an outcome: it is stopped once it has evaluated ``N`` individuals without a
solver and counted unsolved at the budget, the thesis' measure (docs/results.md), so that the original code's
evaluations to solve can be set beside ours on the same maze. The C++ prints its offspring count every 50
generations; when it reads ``c`` it has evaluated ``250 + c``, so a run is stopped at the first such line with
``250 + c >= N``, after every solver within the budget would have been printed.
"""

from __future__ import annotations

import argparse
import re
import resource
import subprocess
import tempfile
import threading
import time
from pathlib import Path

from ss_taichi import bench
from ss_taichi.cli.common import at_least_one, print_json
from ss_taichi.errors import InputError

__all__ = ["add_parser", "build", "time_runs"]

#: The sources of the ``rtneat`` target of the C++ Makefile.
SOURCES = ("neat", "network", "nnode", "link", "trait", "gene", "genome", "innovation", "organism", "species",
           "population", "experiments", "noveltyexp", "neatmain", "noveltyset")
MAZE_FILES = {"medium": "medium_maze.txt", "hard": "hard_maze.txt"}
_SOLVED = re.compile(rb"Maze solved by indiv# (\d+)")
_OFFSPRING_COUNT = re.compile(rb"\d+")  # the generation marker: a line holding only the offspring count
#: the C++ experiment's population (maze.ne ``pop_size``): evaluated before the first offspring
CPP_POPULATION = 250


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser("cpp", help="the original C++ novelty search, built and timed beside ours",
                                   description=__doc__.splitlines()[0])
    parser.add_argument("--source", type=Path, required=True,
                        help="a checkout of github.com/jal278/novelty-search-cpp (or a git directory of it)")
    parser.add_argument("--maze", choices=sorted(MAZE_FILES), default="medium", help="maze (default medium)")
    parser.add_argument("--runs", type=at_least_one, default=3, help="C++ runs to solution (default 3)")
    parser.add_argument("--timeout", type=float, default=1800.0,
                        help="seconds after which one C++ run is stopped and left out (default 1800)")
    parser.add_argument("--budget", type=at_least_one, default=None,
                        help="stop a run after this many evaluations without a solver and count it unsolved at the "
                             "budget (default: every run to its solution)")
    parser.add_argument("--compare", action="store_true",
                        help="then time `bench search --algo ns --runs 50 --generations 3 --threads 1` (ours)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.set_defaults(func=_run)


def build(source: Path, into: Path) -> Path:
    """Copy the C++ sources from ``source`` (a work tree, or a bare git directory read with ``git show``) into
    ``into``, apply the one source fix and compile ``rtneat``; returns the executable's path."""
    into.mkdir(parents=True, exist_ok=True)
    wanted = [f"{s}.cpp" for s in SOURCES] + ["maze.ne", "mazestartgenes", *MAZE_FILES.values()]
    headers = [p.name for p in source.glob("*.h")] if (source / "neat.cpp").exists() else _git_headers(source)
    for name in [*wanted, *headers]:
        (into / name).write_bytes(_read_source(source, name))
    species = into / "species.cpp"
    text = species.read_text()
    head, sep, tail = text.partition("Organism *Species::reproduce_one")
    if sep:  # the first `return false;` of reproduce_one returns an Organism*
        tail = tail.replace("return false;", "return 0;", 1)
        species.write_text(head + sep + tail)
    objects = []
    for s in SOURCES:
        _compile(["g++", "-O3", "-fpermissive", "-std=gnu++98", "-w", "-c", f"{s}.cpp", "-o", f"{s}.o"], into)
        objects.append(f"{s}.o")
    _compile(["g++", "-O3", *objects, "-o", "rtneat", "-lm"], into)
    return into / "rtneat"


def _git_headers(git_dir: Path) -> list[str]:
    out = subprocess.run(["git", "--git-dir", str(git_dir), "ls-tree", "--name-only", "HEAD"], capture_output=True,
                         check=True).stdout.decode().split()
    return [n for n in out if n.endswith(".h")]


def _read_source(source: Path, name: str) -> bytes:
    if (source / name).exists():
        return (source / name).read_bytes()
    proc = subprocess.run(["git", "--git-dir", str(source), "show", f"HEAD:{name}"], capture_output=True)
    if proc.returncode:
        raise InputError(source, name, "not found: expected a checkout of github.com/jal278/novelty-search-cpp")
    return proc.stdout


def _compile(cmd: list[str], cwd: Path) -> None:
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if proc.returncode:
        last = (proc.stderr.strip().splitlines() or ["(no message)"])[-1]
        raise RuntimeError(f"building the C++ failed ({' '.join(cmd[:6])} ...): {last}")


def time_runs(executable: Path, maze_file: str, runs: int, timeout: float, budget: int | None = None) -> dict:
    """Run the C++ maze novelty search ``runs`` times one after another; returns evaluations, CPU seconds (the
    children's user + system time) and wall seconds of the runs that solved, how many were stopped (by the
    ``timeout`` in seconds, by the ``budget`` of evaluations, or after 2,000 generations without a solver) and, per
    run that was not timed out, ``evaluations_to_solve``: the solver's evaluation count or ``None`` (unsolved
    within the budget)."""
    evaluations = finished = stopped = timed_out = 0
    cpu = wall = 0.0
    per_run: list[int | None] = []
    for i in range(runs):
        out_dir = executable.parent / f"run{i}"
        out_dir.mkdir(exist_ok=True)
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        began = time.perf_counter()
        solver, timed = _one_run([str(executable), "maze.ne", f"{out_dir}/", maze_file, "2"], executable.parent,
                                 executable.parent / f"run{i}.log", timeout, budget)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if timed:
            timed_out += 1
        else:
            per_run.append(solver)
        if solver is None:
            stopped += 1
            continue
        evaluations += solver
        cpu += (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        wall += time.perf_counter() - began
        finished += 1
    return {"runs": finished, "stopped": stopped, "timed_out": timed_out, "evaluations": evaluations,
            "cpu_seconds": cpu, "wall_seconds": wall,
            "evaluations_per_cpu_second": evaluations / cpu if cpu else float("nan"), "budget": budget,
            "evaluations_to_solve": per_run}


def _one_run(command: list[str], cwd: Path, log: Path, timeout: float, budget: int | None) -> tuple[int | None, bool]:
    """One C++ run, its output copied to ``log``. Returns the solver's evaluation count (``None``: stopped at the
    ``budget``, a solver past it, or no solver in the C++'s 2,000 generations) and whether the ``timeout`` in
    seconds stopped it first (then the count is ``None`` and says nothing of the outcome)."""
    proc = subprocess.Popen(command, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL)
    fired = threading.Event()

    def stop() -> None:
        fired.set()
        proc.kill()

    timer = threading.Timer(timeout, stop)  # also stops a run that has gone quiet
    timer.start()
    solver = None
    try:
        with open(log, "wb") as sink:
            for line in proc.stdout:
                sink.write(line)
                found = _SOLVED.search(line)
                if found:  # the C++ ends its run here; reading on lets it finish (its CPU time is the rate's)
                    solver = int(found.group(1))
                    continue
                count = _OFFSPRING_COUNT.fullmatch(line.strip())
                if budget is not None and count and CPP_POPULATION + int(count.group(0)) >= budget:
                    break
    finally:
        timer.cancel()
        proc.kill()
        proc.wait()
        proc.stdout.close()
    if fired.is_set() and solver is None:
        return None, True
    if solver is not None and budget is not None and solver > budget:
        return None, False
    return solver, False


def _ours() -> dict:
    """``bench search --algo ns --runs 50 --generations 3 --threads 1`` in this process, as a dict."""
    import contextlib  # noqa: PLC0415
    import io  # noqa: PLC0415
    import json  # noqa: PLC0415

    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        bench.main(["search", "--algo", "ns", "--runs", "50", "--generations", "3", "--threads", "1", "--json"])
    result = json.loads(buffer.getvalue())
    result["evaluations_per_cpu_second"] = result["evaluations"] / result["parent_process_cpu_seconds"]
    return result


def _run(args: argparse.Namespace) -> int:
    if not args.source.exists():
        raise InputError("--source", "", f"{args.source} does not exist")
    with tempfile.TemporaryDirectory(prefix="ns-cpp-") as scratch:
        executable = build(args.source, Path(scratch))
        cpp = time_runs(executable, MAZE_FILES[args.maze], args.runs, args.timeout, args.budget)
    result = {"benchmark": "cpp", "maze": args.maze, "cpp": cpp}
    if args.compare:
        ours = _ours()
        result["ours"] = {k: ours[k] for k in ("evaluations", "seconds", "parent_process_cpu_seconds",
                                               "simulation_seconds", "bookkeeping_seconds",
                                               "evaluations_per_cpu_second")}
        result["ratio"] = ours["evaluations_per_cpu_second"] / cpp["evaluations_per_cpu_second"]
    if args.json:
        print_json(result)
        return 0
    print(f"C++ novelty search on {args.maze}: {cpp['evaluations_per_cpu_second']:,.0f} evaluations per CPU-second "
          f"({cpp['evaluations']:,} evaluations in {cpp['cpu_seconds']:.1f} CPU-s, {cpp['runs']} runs to solution"
          + (f", {cpp['stopped']} stopped" if cpp["stopped"] else "") + ")")
    if args.budget is not None:
        print(_outcome_line(cpp))
    if args.compare:
        o = result["ours"]
        print(f"ours (bench search --algo ns --runs 50 --generations 3 --threads 1): "
              f"{o['evaluations_per_cpu_second']:,.0f} evaluations per CPU-second (simulation "
              f"{o['simulation_seconds']:.1f} s, bookkeeping and scoring {o['bookkeeping_seconds']:.1f} s); "
              f"ratio {result['ratio']:.2f}x")
    return 0


def _outcome_line(cpp: dict) -> str:
    """The runs as the thesis reports them: solved x/N; mean evaluations, unsolved runs counted at the budget, and
    over solved runs only (each ± its 95 % CI)."""
    from ss_taichi.statistics import mean_with_ci  # noqa: PLC0415  (NumPy import cost)

    per_run, budget = cpp["evaluations_to_solve"], cpp["budget"]
    solved = [e for e in per_run if e is not None]
    counted = mean_with_ci([budget if e is None else e for e in per_run])
    only = mean_with_ci(solved)
    text = f"{len(solved)}/{len(per_run)} solved within {budget:,} evaluations"
    if per_run:
        text += f"; unsolved runs counted at the budget {counted[0]:,.0f} ± {counted[1]:,.0f}"
    if solved:
        text += f"; solved runs only {only[0]:,.0f} ± {only[1]:,.0f}"
    if cpp["timed_out"]:
        text += f" ({cpp['timed_out']} timed out, left out)"
    return text
