"""Experiment files (TOML): a grid of cells ``domain × instance × algorithm × variant``, each with ``runs`` runs.

See ``docs/experiments.md`` for every key. :func:`load_experiment` reads and validates a file (every error is an
:class:`~ss_taichi.errors.InputError` naming the file and the key) and expands it into :class:`Cell` objects, each
with its full, validated parameters and its own root seed.

Seeding: cell ``c`` has the root seed :func:`cell_seed` ``(seed, c.key)`` (a 63-bit integer derived from the
experiment seed and the cell's key, so adding or removing cells changes no other cell), and run ``i`` of the cell
uses ``SeedSequence(cell.seed, spawn_key=(i,))``, exactly as ``run maze --seed <cell.seed>`` does for its run ``i``.
"""

from __future__ import annotations

import dataclasses
import glob
import hashlib
import itertools
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ss_taichi import domains
from ss_taichi.domains import get_domain
from ss_taichi.errors import InputError, param_of
from ss_taichi.maze.instances import AUTHORED_MAZES, load_maze

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["Cell", "Experiment", "load_experiment", "parse_experiment", "cell_seed", "DOMAINS"]

DOMAINS = tuple(domains.DOMAINS)
SENSOR_LAYOUTS = ("lehman2011", "fixed")
SOFT_MODELS = ("mass-spring", "fem")

_TOP_KEYS = {"name", "description", "domain", "seed", "runs", "algorithms", "chapter", "maze", "soft", "params",
             "algorithm_params", "instance_params", "sweep", "variant"}
_MAZE_KEYS = {"mazes", "generated", "sensor_layout", "round_weights"}
_GENERATED_KEYS = {"count", "seed", "subdivisions", "cell", "prefix"}
_SOFT_KEYS = {"resolutions", "model", "record_behaviours"}
_VARIANT_KEYS = {"name", "params"}


@dataclass(frozen=True)
class Cell:
    """One grid cell: ``runs`` runs of one algorithm on one instance with one parameter set.

    Attributes:
        domain: ``maze`` or ``soft``.
        instance: maze name (authored name, file stem or generated name) or soft-robot lattice (``"4x4x4"``).
        algorithm: algorithm name (maze: ``ss_taichi.evo.algorithms.ALGORITHMS``; soft:
            ``ss_taichi.softbody.search.SOFT_ALGORITHMS``).
        variant: name of the parameter variant (``default`` without ``[sweep]``/``[[variant]]``).
        params: the full, validated parameters (:class:`~ss_taichi.maze.params.SearchParams` for the maze,
            :class:`~ss_taichi.softbody.search.SoftSearchParams` for soft robots).
        seed: the cell's root seed (run ``i``: ``SeedSequence(seed, spawn_key=(i,))``).
        runs: number of runs.
        source: where the instance comes from (maze file path, ``generated:<seed>:<index>``, ``resolution:<n>``).
        options: domain options (maze: ``sensor_layout``, ``round_weights``; soft: ``model``,
            ``record_behaviours``).
    """

    domain: str
    instance: str
    algorithm: str
    variant: str
    params: Any
    seed: int
    runs: int
    source: str = ""
    options: dict = field(default_factory=dict)

    @property
    def key(self) -> str:
        return f"{self.domain}/{self.instance}/{self.algorithm}/{self.variant}"

    def params_json(self) -> str:
        """Canonical JSON of the parameters and options (the store compares it on resume)."""
        return json.dumps({"params": dataclasses.asdict(self.params), "options": self.options}, sort_keys=True)

    def matches_stored(self, stored_json: str) -> bool:
        """Whether ``stored_json`` (this cell's :meth:`params_json` as an earlier version stored it) describes the same
        runs: equal, or equal except for parameters added since, which this cell sets to the value that reproduces
        the behaviour from before they existed (their default, or ``BEFORE_IT_EXISTED`` of the parameter class)
        or which cannot change this cell's algorithm (``inert_fields``), so a long experiment's store stays
        resumable across versions; a parameter that was removed, or a new one set to another value, is a
        conflict."""
        current = self.params_json()
        if stored_json == current:
            return True
        params_type = type(self.params)
        before = getattr(params_type, "BEFORE_IT_EXISTED", {})  # where the old behaviour is not the default
        defaults = {"params": json.loads(json.dumps({**dataclasses.asdict(params_type()), **before})), "options": {}}
        inert = getattr(self.params, "inert_fields", frozenset)()
        stored, now = json.loads(stored_json), json.loads(current)
        for name in inert - set(stored.get("params", {})):  # added since, and no value of it changes these runs
            now["params"].pop(name, None)
        return _agrees_but_new_defaults(stored, now, defaults)

    @property
    def max_evaluations(self) -> int:
        return int(self.params.max_evaluations)


def _agrees_but_new_defaults(stored: Any, current: Any, default: Any) -> bool:
    """``stored == current`` where keys missing from ``stored`` (nested dicts) are at their value in ``default``."""
    if not (isinstance(stored, dict) and isinstance(current, dict)):
        return stored == current
    if set(stored) - set(current):
        return False
    default = default if isinstance(default, dict) else {}
    return all(_agrees_but_new_defaults(stored[k], v, default.get(k)) if k in stored
               else (k in default and default[k] == v) for k, v in current.items())


@dataclass
class Experiment:
    """A parsed experiment file."""

    name: str
    description: str
    domain: str
    seed: int
    runs: int
    algorithms: list[str]
    cells: list[Cell]
    path: str
    text: str


def cell_seed(seed: int, key: str) -> int:
    """Root seed of the cell ``key`` in an experiment with root seed ``seed`` (a 63-bit integer)."""
    digest = int.from_bytes(hashlib.sha256(key.encode()).digest()[:8], "little")
    state = np.random.SeedSequence([int(seed), digest]).generate_state(2, np.uint32)
    return int((int(state[0]) << 31) ^ int(state[1])) & (2**63 - 1)


def load_experiment(path: str | Path, *, runs: int | None = None) -> Experiment:
    """Read, validate and expand an experiment file (``runs`` overrides the file's ``runs``)."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise InputError(path, "", "no such experiment file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(path, "", f"cannot read the experiment file ({error})") from None
    return parse_experiment(text, source=str(path), base=path.parent, runs=runs)


def parse_experiment(text: str, *, source: str = "<string>", base: str | Path = ".",
                     runs: int | None = None) -> Experiment:
    """:func:`load_experiment` on a string (``base``: folder that relative maze paths start from)."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise InputError(source, "", f"not valid TOML ({error})") from None
    p = _Parser(source, Path(base))
    return p.experiment(doc, text, runs)


class _Parser:
    def __init__(self, source: str, base: Path) -> None:
        self.source, self.base = source, base
        self.bounds: dict[str, tuple] = {}  # behaviour bounds of maze files (as run maze sets them)

    def fail(self, key: str, message: str):
        raise InputError(self.source, key, message)

    def keys(self, table: dict, allowed: set[str], prefix: str = "") -> None:
        for k in table:
            if k not in allowed:
                self.fail(prefix + k, f"unknown key (expected one of {', '.join(sorted(allowed))})")

    def table(self, doc: dict, key: str) -> dict:
        value = doc.get(key, {})
        if not isinstance(value, dict):
            self.fail(key, f"expected a table, got {type(value).__name__}")
        return value

    def int_(self, value, key: str, low: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            self.fail(key, f"expected an integer >= {low}, got {value!r}")
        return int(value)

    def choice(self, table: dict, key: str, choices: tuple[str, ...]) -> str:
        """``table[key's last part]``, one of ``choices`` (default: the first)."""
        value = table.get(key.rsplit(".", 1)[-1], choices[0])
        if value not in choices:
            self.fail(key, f"expected one of {', '.join(choices)}, got {value!r}")
        return value

    def flag(self, table: dict, key: str, default: bool = False) -> bool:
        value = table.get(key.rsplit(".", 1)[-1], default)
        if not isinstance(value, bool):
            self.fail(key, f"expected true or false, got {value!r}")
        return value

    def str_list(self, value, key: str, choices: tuple[str, ...] | None = None) -> list[str]:
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
            self.fail(key, f"expected a non-empty list of strings, got {value!r}")
        if len(set(value)) != len(value):
            self.fail(key, f"lists a value twice: {value!r}")
        if choices is not None:
            for v in value:
                if v not in choices:
                    self.fail(key, f"unknown value {v!r} (expected one of {', '.join(choices)})")
        return list(value)

    # ------------------------------------------------------------------------------------------------
    def experiment(self, doc: dict, text: str, runs_override: int | None) -> Experiment:
        self.keys(doc, _TOP_KEYS)
        name = doc.get("name")
        if not isinstance(name, str) or not name.strip():
            self.fail("name", f"expected a non-empty string, got {name!r}")
        description = doc.get("description", "")
        if not isinstance(description, str):
            self.fail("description", "expected a string")
        domain = doc.get("domain", "maze")
        if domain not in DOMAINS:
            self.fail("domain", f"expected one of {', '.join(DOMAINS)}, got {domain!r}")
        if "seed" not in doc:
            self.fail("seed", "missing (the experiment's root seed, an integer >= 0)")
        seed = self.int_(doc["seed"], "seed", 0)
        runs = self.int_(doc.get("runs", 10), "runs", 1)
        if runs_override is not None:
            if runs_override < 1:
                raise InputError("--runs", "", f"expected a positive integer, got {runs_override}")
            runs = int(runs_override)
        if "algorithms" not in doc:
            self.fail("algorithms", "missing (a list of algorithm names)")
        algorithms = self.str_list(doc["algorithms"], "algorithms")
        dom = get_domain(domain)
        known = dom.algorithms
        for a in algorithms:
            if a not in known:
                self.fail("algorithms", f"unknown {domain} algorithm {a!r} (expected one of {', '.join(known)})")
        chapter = doc.get("chapter")
        chapters = dom.chapters
        if chapter is not None and (not isinstance(chapter, int) or isinstance(chapter, bool)
                                    or chapter not in chapters[0]):
            self.fail("chapter", f"expected {chapters[1]}, got {chapter!r}")
        params = self.table(doc, "params")
        by_algo = self.table(doc, "algorithm_params")
        for a, t in by_algo.items():
            if a not in algorithms:
                self.fail(f"algorithm_params.{a}", f"names an algorithm not in algorithms ({', '.join(algorithms)})")
            if not isinstance(t, dict):
                self.fail(f"algorithm_params.{a}", "expected a table of parameters")
        by_inst = self.table(doc, "instance_params")
        for i, t in by_inst.items():
            if not isinstance(t, dict):
                self.fail(f"instance_params.{i}", "expected a table of parameters")
        variants = self.variants(doc)

        if domain == "maze":
            if "soft" in doc:
                self.fail("soft", "a maze experiment takes a [maze] table, not [soft]")
            instances, options = self.maze_instances(self.table(doc, "maze"))
        else:
            if "maze" in doc:
                self.fail("maze", "a soft experiment takes a [soft] table, not [maze]")
            instances, options = self.soft_instances(self.table(doc, "soft"))
        names = [i[0] for i in instances]
        for i in by_inst:
            if i not in names:
                self.fail(f"instance_params.{i}", f"names an instance not in the experiment ({', '.join(names)})")

        cells = []
        for inst, src, family in instances:
            for algo in algorithms:
                for vname, vparams in variants:
                    layers = [("params", params), (f"instance_params.{inst}", by_inst.get(inst, {})),
                              (f"algorithm_params.{algo}", by_algo.get(algo, {})), (vname_key(vname), vparams)]
                    cell_params = self.cell_params(domain, family, inst, algo, chapter, layers)
                    key = f"{domain}/{inst}/{algo}/{vname}"
                    cells.append(Cell(domain, inst, algo, vname, cell_params, cell_seed(seed, key), runs, src,
                                      dict(options)))
        return Experiment(name.strip(), description, domain, seed, runs, algorithms, cells, self.source, text)

    def variants(self, doc: dict) -> list[tuple[str, dict]]:
        sweep = self.table(doc, "sweep")
        explicit = doc.get("variant", [])
        if sweep and explicit:
            self.fail("variant", "give either [sweep] or [[variant]] tables, not both")
        if sweep:
            axes = []
            for k, values in sweep.items():
                if not isinstance(values, list) or not values:
                    self.fail(f"sweep.{k}", f"expected a non-empty list of values, got {values!r}")
                if len(set(map(repr, values))) != len(values):
                    self.fail(f"sweep.{k}", f"lists a value twice: {values!r}")
                axes.append([(k, v) for v in values])
            return [(",".join(f"{k}={v}" for k, v in combo), dict(combo)) for combo in itertools.product(*axes)]
        if not explicit:
            return [("default", {})]
        if not isinstance(explicit, list) or not all(isinstance(v, dict) for v in explicit):
            self.fail("variant", "expected [[variant]] tables with name and params")
        out, seen = [], set()
        for j, v in enumerate(explicit):
            self.keys(v, _VARIANT_KEYS, f"variant[{j}].")
            vname = v.get("name")
            if not isinstance(vname, str) or not vname or "/" in vname:
                self.fail(f"variant[{j}].name", f"expected a non-empty name without '/', got {vname!r}")
            if vname in seen:
                self.fail(f"variant[{j}].name", f"duplicate variant name {vname!r}")
            seen.add(vname)
            vp = v.get("params", {})
            if not isinstance(vp, dict):
                self.fail(f"variant[{j}].params", "expected a table of parameters")
            out.append((vname, vp))
        return out

    def maze_instances(self, table: dict) -> tuple[list[tuple[str, str, str]], dict]:
        from ss_taichi.maze.params import MAZES  # noqa: PLC0415  (SciPy import cost)

        self.keys(table, _MAZE_KEYS, "maze.")
        out: list[tuple[str, str, str]] = []
        if "mazes" not in table and "generated" not in table:
            self.fail("maze.mazes", "missing (a list of maze names or files, or a maze.generated table)")
        for entry in (self.str_list(table["mazes"], "maze.mazes") if "mazes" in table else []):
            key = entry.replace("-", "_")
            if key in AUTHORED_MAZES:
                out.append((key, key, key))
                continue
            pattern = str(self.base / entry) if not Path(entry).is_absolute() else entry
            files = sorted(glob.glob(pattern))
            if not files:
                self.fail("maze.mazes", f"{entry!r} is neither an authored maze ({', '.join(AUTHORED_MAZES)}) "
                          "nor an existing maze file or glob")
            for f in files:

                try:
                    xmin, ymin, xmax, ymax = load_maze(f).bounds()
                except InputError as error:
                    self.fail("maze.mazes", f"{f}: {error.message}")
                self.bounds[Path(f).stem] = ((xmin, xmax), (ymin, ymax))
                out.append((Path(f).stem, str(Path(f).resolve()), "generated"))
        if "generated" in table:
            g = table["generated"]
            if not isinstance(g, dict):
                self.fail("maze.generated", "expected a table {count, seed, subdivisions, cell, prefix}")
            self.keys(g, _GENERATED_KEYS, "maze.generated.")
            count = self.int_(g.get("count", 60), "maze.generated.count", 1)
            if "seed" not in g:
                self.fail("maze.generated.seed", "missing (the generator's seed)")
            gseed = self.int_(g["seed"], "maze.generated.seed", 0)
            sub = g.get("subdivisions", [2, 6])
            if (not isinstance(sub, list) or len(sub) != 2 or not all(isinstance(s, int) for s in sub)
                    or sub[0] < 0 or sub[1] < sub[0]):
                self.fail("maze.generated.subdivisions", f"expected [lo, hi] with 0 <= lo <= hi, got {sub!r}")
            cell = g.get("cell", 25.0)
            if isinstance(cell, bool) or not isinstance(cell, (int, float)) or not 8 < cell <= 100:
                self.fail("maze.generated.cell", f"expected a cell size in (8, 100], got {cell!r}")
            prefix = g.get("prefix", "gen")
            if not isinstance(prefix, str) or not prefix or "/" in prefix:
                self.fail("maze.generated.prefix", f"expected a name prefix without '/', got {prefix!r}")
            for i in range(count):
                out.append((f"{prefix}_{i:03d}",
                            f"generated:seed={gseed}:index={i}:count={count}:subdivisions={sub[0]}-{sub[1]}"
                            f":cell={float(cell):g}", "generated"))
        names = [o[0] for o in out]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            self.fail("maze.mazes", f"names a maze twice: {', '.join(sorted(dup))}")
        assert all(f in MAZES for _, _, f in out)
        return out, {"sensor_layout": self.choice(table, "maze.sensor_layout", SENSOR_LAYOUTS),
                     "round_weights": self.flag(table, "maze.round_weights")}

    def soft_instances(self, table: dict) -> tuple[list[tuple[str, str, str]], dict]:
        self.keys(table, _SOFT_KEYS, "soft.")
        res = table.get("resolutions")
        if (not isinstance(res, list) or not res or not all(isinstance(r, int) and not isinstance(r, bool)
                                                            for r in res) or any(r < 2 for r in res)):
            self.fail("soft.resolutions", f"expected a non-empty list of lattice sides >= 2, got {res!r}")
        if len(set(res)) != len(res):
            self.fail("soft.resolutions", f"lists a resolution twice: {res!r}")
        return ([(f"{r}x{r}x{r}", f"resolution:{r}", r) for r in res],
                {"model": self.choice(table, "soft.model", SOFT_MODELS),
                 "record_behaviours": self.flag(table, "soft.record_behaviours")})

    def cell_params(self, domain: str, family: str, instance: str, algorithm: str, chapter, layers):
        """Defaults (maze: ``defaults_for`` as ``run maze --chapter`` uses it; soft: Table A.5, as ``run soft``),
        then every layer of overrides; the result is validated once by the domain's validator (so a layer may
        rely on a later one, e.g. ``k_ss`` per algorithm after ``population_size`` for all). Errors name the key
        as the last layer that set it."""
        from ss_taichi.evo.params import apply_overrides  # noqa: PLC0415  (SciPy import cost)

        dom = get_domain(domain)
        grid, validator = dom.grid_fields, dom.validate
        params = dom.default_params(family, algorithm, chapter=chapter)
        if instance in self.bounds:  # a maze file: its own box (as run maze sets it)
            params = dataclasses.replace(params, behaviour_bounds=self.bounds[instance])
        set_by: dict[str, str] = {}   # parameter -> the last layer that set it
        for where, overrides in layers:
            for k, v in overrides.items():
                if isinstance(v, dict):
                    self.fail(f"{where}.{k}", "expected a parameter value, got a table")
                if k in grid:
                    self.fail(f"{where}.{k}", "is set by the grid, not by a parameter override")
            try:
                params = apply_overrides(params, _tomlish(overrides), lambda p: p)
            except InputError as error:
                self.fail(f"{where}.{_param_name(error)}", error.message)
            except (TypeError, ValueError) as error:
                self.fail(where, f"bad parameter value ({error})")
            set_by.update({_strip_neat(k): where for k in overrides})
        try:
            return validator(params)
        except InputError as error:
            name = _param_name(error)
            self.fail(f"{set_by[name]}.{name}" if name in set_by else name, error.message)
        except (TypeError, ValueError) as error:
            self.fail(next(reversed(set_by.values()), "params"), f"bad parameter value ({error})")


def _param_name(error: InputError) -> str:
    """The parameter an :class:`InputError` of a validator names (its source is the flag, ``--n-ss``)."""
    return _strip_neat(param_of(str(error.source)))


def _strip_neat(name: str) -> str:
    name = name.replace("-", "_")
    return name[5:] if name.startswith("neat.") else name


def vname_key(vname: str) -> str:
    return "variant" if vname == "default" else f"variant {vname!r}"


def _tomlish(overrides: dict) -> dict:
    """TOML arrays become tuples (``behaviour_bounds``); everything else is passed through."""
    return {k: (tuple(tuple(x) if isinstance(x, list) else x for x in v) if isinstance(v, list) else v)
            for k, v in overrides.items()}
