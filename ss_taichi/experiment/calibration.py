"""``mazes calibrate``: run maze designs with the parameters of the maze they are to replace and judge them by the
calibration bands of issue 20 (:mod:`ss_taichi.maze.calibration`).

Each call writes an experiment file, ``DIR/calibration_<target>.toml``, whose cells are the candidates x the
algorithms with the target maze's chapter-4 parameters (Table A.2; behaviour box, steps, budget, n_NS, k_SS, n_SS,
λ), every run stopping at its first solution, and runs it with the experiment runner into the store
``DIR/results.sqlite`` (:mod:`ss_taichi.experiment.runner`): each finished run is one transaction, a running
batch checkpoints into the store, so a killed calibration repeated resumes with nothing lost; the store's maze
digests refuse results of a candidate file edited since. ``python -m ss_taichi.run experiment
DIR/calibration_<target>.toml --out DIR`` runs the same cells.

A screen (default: 5 novelty-search runs) and a confirmation (default: 20 runs of NS, OS and RS) share the store:
run ``i`` of a cell has the same seed at every run count, so the confirmation reuses the screen's runs. The
algorithms run in order, and a candidate out of a band is not run with the later ones (``keep_going`` runs them).

Outputs: ``DIR/calibration.md`` and ``DIR/calibration.json`` (per candidate: the geometry checks, per algorithm
solved x/N, the budget-counted and the solved-only mean with 95 % intervals, the verdicts), ``DIR/<name>.png``
(the design with its A* path, as ``mazes show``) and ``DIR/<name>_<target>_<algo>_positions.png`` (where every
evaluation of a finished cell ended).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from ss_taichi.errors import InputError
from ss_taichi.evo.algorithms import ALGORITHMS
from ss_taichi.evo.params import apply_overrides
from ss_taichi.experiment.config import load_experiment
from ss_taichi.experiment.runner import STOP, instance_digest, run_experiment
from ss_taichi.experiment.store import STORE_NAME, Store
from ss_taichi.files import atomic_write
from ss_taichi.maze.astar import shortest_path
from ss_taichi.maze.calibration import (
    BANDS,
    BOX_TOLERANCE,
    FAIL,
    INCONSISTENT,
    TARGETS,
    Band,
    check_geometry,
    judge,
    overall,
)
from ss_taichi.maze.instances import load_maze
from ss_taichi.maze.params import defaults_for
from ss_taichi.maze.plot import save_maze_png, save_positions_png

__all__ = ["calibrate", "calibration_params", "STAGES", "EXPERIMENT_NAME"]

EXPERIMENT_NAME = "maze-calibration"
#: Stage -> (default runs, default algorithms).
STAGES = {"screen": (5, ("ns",)), "confirm": (20, ("ns", "os", "rs"))}
#: Parameters the experiment's grid sets (a ``--set`` of them is refused).
_GRID = ("algorithm", "maze")


def calibration_params(target: str, algorithm: str, overrides: dict | None = None):
    """The parameters a candidate for ``target`` runs ``algorithm`` with: ``defaults_for(target, algorithm,
    chapter=4)`` (the target's behaviour box included), ``stop_at_solution`` on (a run's result here is when it
    solved, nothing after), then ``overrides``; ``maze`` stays the target's name (a label only)."""
    params = dataclasses.replace(defaults_for(target, algorithm, chapter=4), stop_at_solution=True)
    return apply_overrides(params, overrides or {})


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(float(value)) if isinstance(value, float) else str(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML form for {value!r}")


def _experiment_text(files: Sequence[Path], target: str, algorithms: Sequence[str], runs: int, seed: int,
                     overrides: dict) -> str:
    """The experiment file of a calibration: the fields in which the target's parameters differ from those a maze
    file gets by default (the generated mazes' row), its behaviour box, ``stop_at_solution`` and the overrides."""
    mine = calibration_params(target, algorithms[0], overrides)
    base = defaults_for("generated", algorithms[0], chapter=4)
    table = {f.name: getattr(mine, f.name) for f in dataclasses.fields(mine)
             if f.name not in _GRID and getattr(mine, f.name) != getattr(base, f.name)}
    table["behaviour_bounds"] = mine.behaviour_bounds   # a maze file would otherwise get its own box
    if any(dataclasses.is_dataclass(v) for v in table.values()):  # NEAT fields: as flat overrides
        nested = {k: v for k, v in table.items() if dataclasses.is_dataclass(v)}
        for k, v in nested.items():
            del table[k]
            table.update({f"neat.{n}": getattr(v, n) for n in (f.name for f in dataclasses.fields(v))
                          if getattr(v, n) != getattr(getattr(base, k), n)})
    lines = [f'name = "{EXPERIMENT_NAME}"',
             f'description = "issue 20: candidates run with the {target} maze\'s chapter-4 parameters"',
             f"seed = {int(seed)}", f"runs = {int(runs)}", f"algorithms = {_toml_value(list(algorithms))}",
             "chapter = 4", "", "[maze]", f"mazes = {_toml_value([str(Path(f).resolve()) for f in files])}", "",
             "[params]"]
    lines += [f"{json.dumps(k) if '.' in k else k} = {_toml_value(v)}" for k, v in sorted(table.items())]
    lines += ["", "[[variant]]", f'name = "as_{target}"', "params = {}", ""]
    return "\n".join(lines)


def _check_overrides(target: str, algorithms: Sequence[str], overrides: dict) -> None:
    for name in overrides:
        if name.replace("-", "_") in _GRID:
            raise InputError("--set", "", f"{name} is set by the calibration (--as and --algorithms), not by --set")
    for algorithm in algorithms:
        calibration_params(target, algorithm, overrides)   # InputError naming the parameter's flag


def calibrate(files: Sequence[str | Path], target: str, out: Path, *, stage: str = "screen", runs: int | None = None,
              algorithms: Sequence[str] | None = None, seed: int = 2026, overrides: dict | None = None,
              arch: str = "cpu", threads: int | None = None, checkpoint_every: float = 300.0,
              discard_changed: bool = False, progress: bool = True, pictures: bool = True, run: bool = True,
              keep_going: bool = False, log: Callable[[str], None] = print) -> dict:
    """Run (or continue) a calibration of the maze files ``files`` as ``target`` into ``out``; returns the report
    (``calibration.json``'s content).

    The algorithms run one after another in the order given (a confirmation: NS, then OS, then RS), and a candidate
    whose finished cell fails its band (``FAIL``, or ``inconsistent`` in a screen) is not run with the algorithms
    after it: its verdict cannot change, and OS and RS are the long cells (every run to the budget). ``keep_going``
    runs every algorithm of every candidate. Bad input (a missing or malformed file, an unknown target, stage or
    algorithm, a bad override) raises :class:`InputError` before anything runs; Ctrl-C / SIGTERM
    (:func:`~ss_taichi.experiment.runner.request_stop`) raise ``KeyboardInterrupt`` after the tables of what has
    finished are written. ``run=False`` only writes the tables of what the store holds (e.g. while another
    process runs the calibration)."""
    STOP.clear()   # a stop requested from here on (the CLI's signal handlers are set) stops this calibration
    if target not in BANDS:
        raise InputError("--as", "", f"expected one of {', '.join(TARGETS)}, got {target!r}")
    if stage not in STAGES:
        raise InputError("--stage", "", f"expected one of {', '.join(STAGES)}, got {stage!r}")
    default_runs, default_algorithms = STAGES[stage]
    runs = default_runs if runs is None else int(runs)
    if runs < 1:
        raise InputError("--runs", "", f"expected a positive integer, got {runs}")
    algorithms = list(default_algorithms if algorithms is None else algorithms)
    bad = [a for a in algorithms if a not in ALGORITHMS]
    if bad or not algorithms or len(set(algorithms)) != len(algorithms):
        raise InputError("--algorithms", "", f"expected distinct names of {', '.join(ALGORITHMS)}, got "
                         f"{','.join(algorithms)!r}")
    overrides = dict(overrides or {})
    _check_overrides(target, algorithms, overrides)
    if not files:
        raise InputError("CANDIDATE", "", "expected at least one maze file")
    mazes = [load_maze(f) for f in files]
    names = [m.name for m in mazes]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError("CANDIDATE", "", f"two candidates share the file name {dup[0]!r} (cells are named by it)")
    band = BANDS[target]
    geometry = {m.name: check_geometry(m, band) for m in mazes}
    for m in mazes:
        g = geometry[m.name]
        if not g["ok"]:
            log(f"{m.name}: not run: " + "; ".join(_geometry_faults(g, band)))
    runnable = [Path(f) for f, m in zip(files, mazes, strict=True) if geometry[m.name]["ok"]]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cells = []

    def tables(pictures: bool) -> dict:   # calibration.md/json of what the store holds for the cells so far
        return _write_report(out, mazes, files, geometry, cells, band, stage, runs, algorithms, seed, overrides,
                             pictures)

    if runnable:
        toml = out / f"calibration_{target}.toml"
        atomic_write(toml, _experiment_text(runnable, target, algorithms, runs, seed, overrides).encode())
        exp = load_experiment(toml)
        cells = exp.cells
        if not run:
            _refuse_changed(exp.cells, out)
        try:
            if run:
                failed: set[str] = set()   # candidates out of a band: their later algorithms are not run
                for algorithm in algorithms:
                    todo = [c for c in exp.cells if c.algorithm == algorithm and c.instance not in failed]
                    if todo:
                        run_experiment(dataclasses.replace(exp, cells=todo), out, arch=arch, threads=threads,
                                       progress=progress, checkpoint_every=checkpoint_every,
                                       discard_changed=discard_changed)
                    if not keep_going:
                        failed |= _out_of_band(tables(False), algorithm, algorithms, failed, log)
        except KeyboardInterrupt:  # the tables of what has finished, then stop (a refused store writes none)
            tables(pictures)
            raise
    return tables(pictures)


def _out_of_band(report: dict, algorithm: str, algorithms: Sequence[str], failed: set[str],
                 log: Callable[[str], None]) -> set[str]:
    """The candidates of ``report`` (not yet in ``failed``) whose finished ``algorithm`` cell failed its band, each
    said in a line."""
    out_of_band = set()
    later = [a.upper() for a in algorithms[algorithms.index(algorithm) + 1:]]
    for c in report["candidates"]:
        r = next(x for x in c["results"] if x["algorithm"] == algorithm)
        if c["name"] not in failed and r.get("status") == "done" and r.get("verdict") in (FAIL, INCONSISTENT):
            out_of_band.add(c["name"])
            if later:
                log(f"{c['name']}: {algorithm.upper()} {r['verdict']} ({r['successes']}/{r['done']} solved), so "
                    f"{', '.join(later)} not run for it (--keep-going runs them)")
    return out_of_band


def _refuse_changed(cells, out: Path) -> None:
    """As the runner does before it runs: refuse a store whose results were computed on another version of a
    candidate (here read-only, for ``run=False``)."""
    if not (out / STORE_NAME).exists():
        return
    with Store(out) as store:
        meta = store.meta()
    for c in cells:
        recorded = meta.get(f"instance_digest:{c.key}")
        if recorded is not None and recorded != instance_digest(c):
            raise InputError(out, "", f"holds results of cell {c.key} run on another version of its maze (the maze "
                             "file changed); use another --out")


def _box(box) -> str:
    return ", ".join(f"{v:g}" for v in box)


def _geometry_faults(g: dict, band: Band) -> list[str]:
    faults = []
    low, high = g["astar_range"]
    if g["astar_verdict"] != "PASS":
        length = "unreachable" if g["astar"] is None else f"{g['astar']:g}"
        faults.append(f"A* length {length} outside {band.astar:g} ± {100 * band.astar_tolerance:g} % "
                      f"({low:.1f}-{high:.1f})")
    if not g["reachable_by_robot"]:
        faults.append("the robot cannot reach the goal (no path at its clearance)")
    if g["box_verdict"] != "PASS":
        faults.append(f"outer size unlike the {band.outer_like} maze's (walls' box {_box(g['box'])}, "
                      f"{band.outer_like} {_box(g['reference_box'])}, each side within {BOX_TOLERANCE:g} units)")
    return faults


def _write_report(out: Path, mazes, files, geometry: dict, cells, band: Band, stage: str, runs: int,
                  algorithms: Sequence[str], seed: int, overrides: dict, pictures: bool) -> dict:
    rows: list[dict] = []
    if cells and (out / STORE_NAME).exists():
        with Store(out) as store:
            rows = store.runs()
            arrays = {}
            if pictures:
                for c in cells:
                    mine = [r for r in rows if r["cell"] == c.key and r["run_index"] < c.runs]
                    if len(mine) == c.runs:
                        arrays[c.key] = [store.array(c.key, r["run_index"], "positions") for r in mine]
    by_cell = {c.key: c for c in cells}
    candidates = []
    for file, maze in zip(files, mazes, strict=True):
        g = geometry[maze.name]
        results = []
        for algorithm in algorithms:
            key = f"maze/{maze.name}/{algorithm}/as_{band.target}"
            cell = by_cell.get(key)
            if cell is None:
                results.append({"algorithm": algorithm, "runs": 0, "done": 0, "verdict": None, "status": "not run"})
                continue
            mine = [r for r in rows if r["cell"] == key and r["run_index"] < runs]
            if len(mine) < runs:
                # runs of a batch finish in order of solving: a partial cell is biased, so it is not judged
                j = judge(algorithm, [r["evaluations_to_solve"] for r in mine], cell.max_evaluations, band)
                j.update(verdict=None, successes_verdict=None, mean_verdict=None, status=f"{len(mine)} of {runs} "
                         "runs done")
            else:
                j = judge(algorithm, [r["evaluations_to_solve"] for r in mine], cell.max_evaluations, band)
                j["status"] = "done"
            j.update(done=len(mine), runs=runs, cell=key, seed=cell.seed)
            results.append(j)
        done = [r for r in results if r.get("status") == "done"]
        settled = len(done) == len(results) or not g["ok"] or any(r.get("verdict") in (FAIL, INCONSISTENT)
                                                                  for r in done)  # a failed band settles it
        entry = {"name": maze.name, "file": str(file), "geometry": g, "results": results,
                 "verdict": overall(g, done, band) if settled else "incomplete"}
        if pictures:
            entry["pictures"] = _pictures(out, maze, band, cells, arrays if cells and rows else {})
        candidates.append(entry)
    params = calibration_params(band.target, algorithms[0], overrides)
    report = {"target": band.target, "stage": stage, "runs": runs, "algorithms": list(algorithms), "seed": seed,
              "overrides": overrides, "band": dataclasses.asdict(band), "episode_steps": params.episode_steps,
              "max_evaluations": params.max_evaluations, "candidates": candidates}
    atomic_write(out / "calibration.json", (json.dumps(_strict(report), indent=1) + "\n").encode())
    atomic_write(out / "calibration.md", (calibration_markdown(report) + "\n").encode())
    return report


def _pictures(out: Path, maze, band: Band, cells, arrays: dict) -> dict:
    result = shortest_path(maze)
    length = f"{result.length:g}" if result.solvable else "unreachable"
    drawn = {"maze": f"{maze.name}.png"}
    save_maze_png(maze, out / drawn["maze"], path=result.path, title=f"{maze.name}: A* length {length}")
    for c in cells:
        if c.instance == maze.name and c.key in arrays:
            name = f"{maze.name}_{band.target}_{c.algorithm}_positions.png"
            points = np.concatenate([np.asarray(a, np.float64).reshape(-1, 2) for a in arrays[c.key]])
            save_positions_png(maze, points, out / name,
                               title=f"{maze.name} as {band.target}\n{c.algorithm.upper()}: final positions, {c.runs} runs")
            drawn[c.algorithm] = name
    return drawn


def _strict(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _strict(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_strict(v) for v in obj]
    return obj


def _k(value) -> str:
    return "–" if value is None or not math.isfinite(value) else f"{value / 1000:.1f}k"


def _mean_text(mean, ci) -> str:
    if mean is None or not math.isfinite(mean):
        return "–"
    return _k(mean) + (f" ± {_k(ci)}" if ci is not None and math.isfinite(ci) else "")


def rule_text(band: Band, runs: int) -> str:
    if runs == band.runs:
        return (f"{runs} runs, the bands' own run count: each criterion PASS or FAIL on the measured values.")
    return (f"{runs} runs (the bands are for {band.runs}): screening rule, each criterion consistent or inconsistent. "
            "Successes are consistent when their exact (Clopper-Pearson) 95 % interval for the success rate meets the "
            f"band's rates (NS {band.ns_successes[0]}/{band.runs}-{band.ns_successes[1]}/{band.runs}; OS and RS: "
            "consistent only with 0 successes); NS's budget-counted mean is consistent when its 95 % interval meets "
            "the band of means. A screen can reject a design, not accept one: that takes "
            f"`--stage confirm` ({band.runs} runs of NS, OS and RS).")


def calibration_markdown(report: dict) -> str:
    """``calibration.md``: the parameters, the bands, the rule, and per candidate its checks and results."""
    band = BANDS[report["target"]]
    low, high = band.astar_range
    lines = [f"# Maze calibration as {band.target} ({report['stage']})", "",
             f"Parameters: the {band.target} maze's chapter-4 parameters (thesis Table A.2): "
             f"{report['episode_steps']} steps, {report['max_evaluations']:,} evaluations per run, every run stopping "
             f"at its first solution; seed {report['seed']}; {report['runs']} runs of "
             f"{', '.join(a.upper() for a in report['algorithms'])}"
             + (f"; overrides {', '.join(f'{k}={v}' for k, v in report['overrides'].items())}"
                if report["overrides"] else "") + ".", "",
             f"Bands (issue 20, for {band.runs} runs): A* {band.astar:g} ± {100 * band.astar_tolerance:g} % "
             f"({low:.1f}-{high:.1f}, checked first: a design outside it is not run); OS and RS solve 0; NS solves "
             f"{band.ns_successes[0]}-{band.ns_successes[1]} with a budget-counted mean (unsolved runs at the budget) "
             f"of {_k(band.ns_mean[0])}-{_k(band.ns_mean[1])}. Other algorithms are reported, never judged.", "",
             "Rule: " + rule_text(band, report["runs"]), ""]
    ranked = sorted((r["band_distance"], c["name"], r) for c in report["candidates"] for r in c["results"]
                    if r.get("status") == "done" and r.get("band_distance") is not None)
    if ranked:
        lines += ["## Nearest the band", "",
                  "Novelty search's point estimates against the band's centre: the larger of the success rate's and "
                  "the budget-counted mean's distances from it, each in half-widths of its band (0 = the centre, "
                  "1 = an edge; `band_distance`). Confirm the nearest first.", "",
                  "| candidate | NS solved | budget-counted mean | band distance |", "| --- | --- | --- | --- |"]
        lines += [f"| {name} | {r['successes']}/{r['done']} | {_k(r['mean'])} | {d:.2f} |" for d, name, r in ranked]
        lines.append("")
    for c in report["candidates"]:
        g = c["geometry"]
        lines += [f"## {c['name']}: {c['verdict']}", "", f"File `{c['file']}`.", ""]
        pics = c.get("pictures", {})
        if pics:
            lines += [" ".join(f"![{k}]({v})" for k, v in pics.items()), ""]
        astar = "unreachable" if g["astar"] is None else f"{g['astar']:g}"
        travel = "–" if g["travel_length"] is None else (f"{g['travel_length']:.1f} "
                                                       f"({g['travel_length'] / report['episode_steps']:.2f} per step)")
        lines += ["| check | measured | band | verdict |", "| --- | --- | --- | --- |",
                  f"| A* length | {astar} | {low:.1f}-{high:.1f} | {g['astar_verdict']} |",
                  f"| robot reaches the goal (A* at clearance 8.5) | {'yes' if g['reachable_by_robot'] else 'no'} "
                  f"| yes | {'PASS' if g['reachable_by_robot'] else 'FAIL'} |",
                  f"| walls' box (xmin, ymin, xmax, ymax) | {_box(g['box'])} | each side within {BOX_TOLERANCE:g} of "
                  f"{band.outer_like}'s {_box(g['reference_box'])} | {g['box_verdict']} |",
                  f"| travel length (octile, clearance 8) | {travel} | – | info |", ""]
        if not g["ok"]:
            lines += ["Not run: " + "; ".join(_geometry_faults(g, band)) + ".", ""]
            continue
        lines += ["| algorithm | solved | budget-counted mean ± 95 % CI | solved-only mean ± 95 % CI | successes "
                  "| budget-counted mean | verdict |", "| --- | --- | --- | --- | --- | --- | --- |"]
        for r in c["results"]:
            name = r["algorithm"].upper()
            if r.get("status") == "not run":
                lines.append(f"| {name} | not run | | | | | |")
                continue
            solved = f"{r['successes']}/{r['done']}" + ("" if r["status"] == "done" else f" ({r['status']})")
            succ = "–"
            if r["successes_band"] is not None:
                lo, hi = r["successes_band"]
                succ = f"band {lo}-{hi}/{band.runs}" if lo != hi else f"band {lo}/{band.runs}"
                if r.get("successes_interval") is not None:
                    a, b = r["successes_interval"]
                    succ += f", rate 95 % CI {a:.2f}-{b:.2f}"
                if r["successes_verdict"] is not None:
                    succ += f": **{r['successes_verdict']}**"
            mean = "–"
            if r["mean_band"] is not None:
                mean = f"band {_k(r['mean_band'][0])}-{_k(r['mean_band'][1])}"
                if r["mean_verdict"] is not None:
                    mean += f": **{r['mean_verdict']}**"
            verdict = r["verdict"] if r["verdict"] is not None else ("not judged" if r["status"] == "done"
                                                                     else "incomplete")
            lines.append(f"| {name} | {solved} | {_mean_text(r['mean'], r['ci'])} | "
                         f"{_mean_text(r['solved_mean'], r['solved_ci'])} | {succ} | {mean} | {verdict} |")
        lines.append("")
    return "\n".join(lines).rstrip()
