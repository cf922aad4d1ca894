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

With ``--check-simulator G`` it also runs ``G`` genomes made by our operators (seeded; hidden nodes, recurrent
links, self-loops, direct links) through the original's own ``mazesim()`` (a small driver that includes
noveltyexp.cpp, linked against the other objects) and through our kernel, 400 steps, weights rounded as the C++
rounds them, and reports how far apart the final positions are and whether any goal flag differs
(docs/cpp_comparison.md).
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

from ss_taichi import bench, runtime
from ss_taichi.cli.common import at_least_one, print_json
from ss_taichi.errors import InputError

__all__ = ["add_parser", "build", "build_simulator_driver", "check_simulator", "compare_positions", "neat_genome_text",
           "time_runs"]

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
    parser.add_argument("--check-simulator", type=at_least_one, default=None, metavar="G",
                        help="also run G genomes of ours through the original's mazesim() and our kernel and "
                             "compare their final positions")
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


#: The simulator check's driver: the original ``mazesim()`` on every genome of a NEAT genome file (argument 2) in
#: the maze of argument 1, one line ``id x y reached`` each. Including noveltyexp.cpp gives it the experiment's
#: globals (``env``, ``param``) and its static helpers.
SIMULATOR_DRIVER = r"""#include "noveltyexp.cpp"
#include <cstdio>
int main(int argc, char **argv) {
  NEAT::load_neat_params("maze.ne", false);
  env = new Environment(argv[1]);
  param = -1;
  ifstream genomes(argv[2]);
  char word[64];
  int id;
  while (genomes >> word) {
    if (strcmp(word, "genomestart") != 0) continue;
    genomes >> id;
    Genome *g = new Genome(id, genomes);
    Network *net = g->genesis(id);
    vector<vector<float> > trajectory;
    data_record rec;
    mazesim(net, trajectory, &rec);
    printf("%d %.9g %.9g %d\n", id, rec.ToRec[1], rec.ToRec[2], (int)rec.ToRec[3]);
    delete net;
    delete g;
  }
  return 0;
}
"""


def build_simulator_driver(built: Path) -> Path:
    """Compile :data:`SIMULATOR_DRIVER` in ``built`` (a directory :func:`build` filled) against the C++ objects
    other than the experiment's own (which it includes) and ``main``'s; returns the executable's path."""
    (built / "simcheck.cpp").write_text(SIMULATOR_DRIVER)
    objects = [f"{s}.o" for s in SOURCES if s not in ("noveltyexp", "neatmain")]
    _compile(["g++", "-O3", "-fpermissive", "-std=gnu++98", "-w", "simcheck.cpp", *objects, "-o", "simcheck",
              "-lm"], built)
    return built / "simcheck"


def neat_genome_text(genome, layout, genome_id: int) -> str:
    """``genome`` in the original's genome file format (mazestartgenes): one trait, a ``node id trait type
    placement`` line per node (type 1 sensor / 0 neuron; placement 3 bias, 1 input, 2 output, 0 hidden) and a
    ``gene trait src dst weight recurrent innovation mutation-number enabled`` line per gene."""
    lines = [f"genomestart {genome_id}", "trait 1 0.1 0 0 0 0 0 0 0"]
    outputs = set(layout.output_ids)
    for node in genome.node_ids():
        node = int(node)
        kind = "1 3" if node == 1 else "1 1" if node <= layout.n_sensors else "0 2" if node in outputs else "0 0"
        lines.append(f"node {node} 0 {kind}")
    for j in range(len(genome)):
        lines.append(f"gene 1 {int(genome.src[j])} {int(genome.dst[j])} {float(genome.weight[j])!r} "
                     f"{int(genome.recurrent[j])} {int(genome.innov[j])} {float(genome.mutnum[j])!r} "
                     f"{int(genome.enabled[j])}")
    lines.append(f"genomeend {genome_id}")
    return "\n".join(lines) + "\n"


def check_genomes(count: int, seed: int = 12345) -> list:
    """``count`` genomes made by our operators from the maze seed genome: every fourth a fresh spawn, the others
    grown by 5-39 structural or weight mutations (with and without the outputs-are-recurrent rule, so that
    recurrent-labelled links occur), every fourth of them with weights tripled (clamped to ±3)."""
    import numpy as np  # noqa: PLC0415  (NumPy import cost)

    from ss_taichi.evo import neat  # noqa: PLC0415  (NumPy import cost)

    rng = np.random.default_rng(seed)
    start = neat.seed_genome(neat.Layout())
    tracker = neat.InnovationTracker.for_seed(start)
    genomes = []
    for i in range(count):
        g = neat.spawn_genome(start, rng, 1.0)
        kind = i % 4
        if kind:
            for _ in range(int(rng.integers(5, 40))):
                r = rng.random()
                if r < 0.25:
                    neat.mutate_add_node(g, tracker, rng, 20)
                elif r < 0.7:
                    neat.mutate_add_link(g, tracker, rng, 40, 0.2 if kind == 1 else 0.5, kind == 2)
                else:
                    neat.mutate_weights(g, rng, 0.8 if kind < 3 else 2.0)
        if kind == 3:
            g.weight = np.clip(g.weight * 3, -3, 3)
        genomes.append(g)
    return genomes


def compare_positions(cpp_lines: list[str], positions, reached) -> dict:
    """The check's figures from the driver's ``id x y reached`` lines (ids 1..G in order) and ours (``(G, 2)``
    final positions, ``(G,)`` goal flags)."""
    import numpy as np  # noqa: PLC0415  (NumPy import cost)

    table = np.array([[float(v) for v in line.split()] for line in cpp_lines if line.strip()], np.float64)
    positions = np.asarray(positions, np.float64)
    if table.shape != (len(positions), 4) or not np.array_equal(table[:, 0], np.arange(1, len(positions) + 1)):
        raise RuntimeError(f"the simulator driver answered {len(table)} genomes of {len(positions)}")
    distance = np.hypot(*(positions - table[:, 1:3]).T)
    return {"genomes": len(positions), "within_0.001": int((distance <= 1e-3).sum()),
            "within_0.04": int((distance <= 0.04).sum()), "max_distance": float(distance.max()),
            "goal_flags_differing": int((np.asarray(reached, bool) != (table[:, 3] > 0)).sum())}


def check_simulator(driver: Path, maze: str, count: int) -> dict:
    """Run :func:`check_genomes` through the original's ``mazesim()`` (``driver``, :func:`build_simulator_driver`)
    and through our kernel on ``maze``, 400 steps, weights rounded; returns :func:`compare_positions`'s figures."""
    from ss_taichi.evo.neat import Layout  # noqa: PLC0415  (NumPy import cost)
    from ss_taichi.maze.evaluate import MazeEvaluator  # noqa: PLC0415  (NumPy import cost)
    from ss_taichi.maze.instances import resolve_maze  # noqa: PLC0415  (NumPy import cost)

    genomes = check_genomes(count)
    layout = Layout()
    genome_file = driver.parent / "simcheck_genomes.txt"
    genome_file.write_text("".join(neat_genome_text(g, layout, k) for k, g in enumerate(genomes, 1)))
    proc = subprocess.run([str(driver), MAZE_FILES[maze], genome_file.name], cwd=driver.parent, capture_output=True,
                          text=True, stdin=subprocess.DEVNULL)
    if proc.returncode:
        raise RuntimeError(f"the simulator driver failed: {(proc.stderr.strip().splitlines() or ['?'])[-1]}")
    runtime.init("cpu", threads=1)
    rollout = MazeEvaluator([resolve_maze(maze)], [400], round_weights=True).evaluate(
        [g.to_network() for g in genomes])
    return compare_positions(proc.stdout.splitlines(), rollout.position, rollout.reached_goal)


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
        check = (check_simulator(build_simulator_driver(Path(scratch)), args.maze, args.check_simulator)
                 if args.check_simulator else None)
        cpp = time_runs(executable, MAZE_FILES[args.maze], args.runs, args.timeout, args.budget)
    result = {"benchmark": "cpp", "maze": args.maze, "cpp": cpp}
    if check is not None:
        result["simulator_check"] = check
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
    if check is not None:
        print(f"simulator check on {args.maze}: {check['genomes']} genomes, {check['within_0.001']} end within "
              f"0.001 units of the C++, {check['within_0.04']} within 0.04; largest distance "
              f"{check['max_distance']:.3g}; goal flags differing: {check['goal_flags_differing']}")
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
