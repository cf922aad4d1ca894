"""The results store of an experiment directory: one SQLite database, ``DIR/results.sqlite``.

* One transaction per finished run (``runs`` row + its ``arrays`` rows), so a run is either wholly stored or
  absent, whenever the writing process dies (SQLite's atomic commit, WAL journal, ``synchronous=FULL``).
* Several writers may share the file (WAL mode, ``busy_timeout``); a run stored twice keeps the first copy
  (``INSERT OR IGNORE`` on the primary key ``(cell, run_index)``: runs are deterministic, so both are equal).
* Domain-generic: ``runs`` holds the columns every domain has; domain-specific numbers go into ``metrics``
  (JSON) and per-run arrays into ``arrays`` (NumPy ``.npy`` bytes or JSON, zlib-compressed).

Schema (``SCHEMA_VERSION`` in ``meta``) is documented in ``docs/experiments.md``.
"""

from __future__ import annotations

import io
import json
import math
import os
import socket
import sqlite3
import time
import zlib
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ss_taichi import __version__
from ss_taichi.errors import InputError

__all__ = ["Store", "RunRecord", "MergeCounts", "STORE_NAME", "SCHEMA_VERSION", "TIMING_COLUMNS", "encode_array",
           "decode_array", "result_snapshot", "snapshots_equal"]

STORE_NAME = "results.sqlite"
SCHEMA_VERSION = 1

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS cells (
    cell TEXT PRIMARY KEY, domain TEXT NOT NULL, instance TEXT NOT NULL, algorithm TEXT NOT NULL,
    variant TEXT NOT NULL, seed INTEGER NOT NULL, source TEXT NOT NULL, params TEXT NOT NULL,
    max_evaluations INTEGER NOT NULL, experiment TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS runs (
    cell TEXT NOT NULL REFERENCES cells(cell), run_index INTEGER NOT NULL,
    domain TEXT NOT NULL, instance TEXT NOT NULL, algorithm TEXT NOT NULL, variant TEXT NOT NULL,
    seed INTEGER NOT NULL, params TEXT NOT NULL, version TEXT NOT NULL,
    evaluations INTEGER NOT NULL, max_evaluations INTEGER NOT NULL, solved INTEGER NOT NULL,
    evaluations_to_solve INTEGER, best REAL, connections REAL, hidden_nodes REAL, metrics TEXT NOT NULL,
    backend TEXT NOT NULL, host TEXT NOT NULL, pid INTEGER NOT NULL, batch_runs INTEGER NOT NULL,
    started REAL NOT NULL, finished REAL NOT NULL, seconds REAL NOT NULL, stored REAL NOT NULL,
    PRIMARY KEY (cell, run_index));
CREATE TABLE IF NOT EXISTS checkpoints (
    cell TEXT NOT NULL, runs TEXT NOT NULL, state BLOB NOT NULL, evaluations INTEGER NOT NULL, saved REAL NOT NULL,
    PRIMARY KEY (cell, runs));
CREATE TABLE IF NOT EXISTS arrays (
    cell TEXT NOT NULL, run_index INTEGER NOT NULL, name TEXT NOT NULL, format TEXT NOT NULL,
    data BLOB NOT NULL, PRIMARY KEY (cell, run_index, name));
"""

#: Columns that depend on when and where a run was computed, not on its result.
TIMING_COLUMNS = ("backend", "host", "pid", "batch_runs", "started", "finished", "seconds", "stored", "version")


def encode_array(value: Any) -> tuple[str, bytes]:
    """``(format, blob)``: NumPy arrays as zlib-compressed ``.npy``, anything else as zlib-compressed JSON."""
    if isinstance(value, np.ndarray):
        buf = io.BytesIO()
        np.save(buf, value, allow_pickle=False)
        return "npy+zlib", zlib.compress(buf.getvalue(), 6)
    return "json+zlib", zlib.compress(json.dumps(value, default=_json_default).encode(), 6)


def decode_array(fmt: str, blob: bytes) -> Any:
    raw = zlib.decompress(blob)
    if fmt == "npy+zlib":
        return np.load(io.BytesIO(raw), allow_pickle=False)
    if fmt == "json+zlib":
        return json.loads(raw)
    raise ValueError(f"unknown array format {fmt!r}")


def _json_default(obj):
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _finite(x):
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else x


@dataclass
class RunRecord:
    """One finished run, as a backend hands it to the store (plain data: it crosses process boundaries)."""

    cell: str
    run_index: int
    evaluations: int
    solved: bool
    evaluations_to_solve: int | None
    best: float | None                    # maze: champion's final distance to the goal; soft: best fitness
    connections: float | None
    hidden_nodes: float | None
    metrics: dict = field(default_factory=dict)
    arrays: dict = field(default_factory=dict)   # name -> np.ndarray or JSON-able value
    started: float = 0.0
    finished: float = 0.0
    batch_runs: int = 1
    backend: str = "local"
    host: str = field(default_factory=socket.gethostname)
    pid: int = field(default_factory=os.getpid)


@dataclass
class MergeCounts:
    """What :meth:`Store.merge_from` copied: cells registered, runs added, runs already there (equal results),
    array rows and checkpoints copied."""

    cells: int = 0
    runs: int = 0
    runs_present: int = 0
    arrays: int = 0
    checkpoints: int = 0


class Store:
    """Open (creating if needed) ``DIR/results.sqlite``. Use as a context manager or call :meth:`close`."""

    def __init__(self, directory: str | Path, *, create: bool = True, timeout: float = 120.0) -> None:
        self.directory = Path(directory)
        self.path = self.directory / STORE_NAME
        if not create and not self.path.exists():

            raise InputError(self.directory, "", f"no {STORE_NAME} here (not an experiment directory)")
        self.directory.mkdir(parents=True, exist_ok=True)
        self.db = sqlite3.connect(self.path, timeout=timeout, isolation_level=None)
        self.db.execute(f"PRAGMA busy_timeout = {int(timeout * 1000)}")
        self.db.execute("PRAGMA journal_mode = WAL")
        self.db.execute("PRAGMA synchronous = FULL")
        self.db.execute("PRAGMA foreign_keys = ON")
        with self.transaction():
            for stmt in _SCHEMA.strip().split(";"):
                if stmt.strip():
                    self.db.execute(stmt)
            self.db.execute("INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),))
        version = int(self.meta().get("schema_version", SCHEMA_VERSION))
        if version != SCHEMA_VERSION:
            raise RuntimeError(f"{self.path}: store schema {version}, this version reads {SCHEMA_VERSION}")

    # ------------------------------------------------------------------------------------------ basics
    def transaction(self):
        return _Transaction(self.db)

    def close(self) -> None:
        self.db.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def meta(self) -> dict[str, str]:
        return dict(self.db.execute("SELECT key, value FROM meta").fetchall())

    def set_meta(self, **values: str) -> None:
        with self.transaction():
            for k, v in values.items():
                self.db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (k, str(v)))

    # ------------------------------------------------------------------------------------------ cells
    def register_cells(self, cells: Iterable, experiment: str) -> list[str]:
        """Record the cells (idempotent). Returns the keys of cells already stored with OTHER parameters (compared by
        ``cell.matches_stored``: parameters added by a later version count as equal while at their defaults)."""
        conflicts = []
        with self.transaction():
            for c in cells:
                pj = c.params_json()
                row = self.db.execute("SELECT params, seed FROM cells WHERE cell = ?", (c.key,)).fetchone()
                if row is None:
                    self.db.execute("INSERT INTO cells VALUES (?,?,?,?,?,?,?,?,?,?)",
                                    (c.key, c.domain, c.instance, c.algorithm, c.variant, c.seed, c.source, pj,
                                     c.max_evaluations, experiment))
                elif int(row[1]) != c.seed or not c.matches_stored(row[0]):
                    conflicts.append(c.key)
        return conflicts

    def check_instances(self, digests: dict[str, str | None]) -> list[str]:
        """Compare each cell's instance digest (``cell key -> digest``, ``None`` = nothing to check) with the one
        recorded in ``meta`` (``instance_digest:<cell>``) and record the ones not seen before. Returns the keys whose
        recorded digest differs. Stores written before digests were recorded get them on their next run."""
        changed = []
        with self.transaction():
            for key, digest in digests.items():
                if digest is None:
                    continue
                row = self.db.execute("SELECT value FROM meta WHERE key = ?", (f"instance_digest:{key}",)).fetchone()
                if row is None:
                    self.db.execute("INSERT INTO meta VALUES (?, ?)", (f"instance_digest:{key}", digest))
                elif row[0] != digest:
                    changed.append(key)
        return changed

    def discard_cells(self, digests: dict[str, str]) -> int:
        """Delete everything stored for these cells (``cell key -> its maze's new digest``) -- runs, arrays and
        checkpoints -- and record the new digest; their registration (same parameters) stays. One transaction, so a
        kill leaves either the old results or none; returns the number of runs deleted."""
        deleted = 0
        with self.transaction():
            for key, digest in digests.items():
                deleted += self.db.execute("DELETE FROM runs WHERE cell = ?", (key,)).rowcount
                self.db.execute("DELETE FROM arrays WHERE cell = ?", (key,))
                self.db.execute("DELETE FROM checkpoints WHERE cell = ?", (key,))
                self.db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (f"instance_digest:{key}", digest))
        return deleted

    def cells(self) -> list[dict]:
        cur = self.db.execute("SELECT * FROM cells ORDER BY rowid")
        names = [d[0] for d in cur.description]
        return [dict(zip(names, row)) for row in cur.fetchall()]

    def done(self, cell: str | None = None) -> set[tuple[str, int]] | set[int]:
        """Finished runs: ``{(cell, run_index)}``, or ``{run_index}`` of one cell."""
        if cell is None:
            return {(c, int(i)) for c, i in self.db.execute("SELECT cell, run_index FROM runs")}
        return {int(i) for (i,) in self.db.execute("SELECT run_index FROM runs WHERE cell = ?", (cell,))}

    # ------------------------------------------------------------------------------------------ runs
    def write_run(self, rec: RunRecord, cell_row: dict | None = None) -> bool:
        """Store one finished run and its arrays in ONE transaction; False if it was already stored."""

        with self.transaction():
            c = self.db.execute("SELECT domain, instance, algorithm, variant, seed, params, max_evaluations "
                                "FROM cells WHERE cell = ?", (rec.cell,)).fetchone()
            if c is None:
                raise KeyError(f"cell {rec.cell!r} is not registered in {self.path}")
            cur = self.db.execute(
                "INSERT OR IGNORE INTO runs VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
                (rec.cell, int(rec.run_index), c[0], c[1], c[2], c[3], c[4], c[5], __version__,
                 int(rec.evaluations), int(c[6]), int(bool(rec.solved)),
                 None if rec.evaluations_to_solve is None else int(rec.evaluations_to_solve),
                 _finite(None if rec.best is None else float(rec.best)),
                 _finite(None if rec.connections is None else float(rec.connections)),
                 _finite(None if rec.hidden_nodes is None else float(rec.hidden_nodes)),
                 json.dumps(rec.metrics, sort_keys=True, default=_json_default),
                 rec.backend, rec.host, int(rec.pid), int(rec.batch_runs), float(rec.started),
                 float(rec.finished), float(rec.finished - rec.started), time.time()))
            if cur.rowcount == 0:
                return False
            for name, value in rec.arrays.items():
                fmt, blob = encode_array(value)
                self.db.execute("INSERT INTO arrays VALUES (?,?,?,?,?)", (rec.cell, int(rec.run_index), name, fmt,
                                                                        sqlite3.Binary(blob)))
        return True

    # ------------------------------------------------------------------------------------------ checkpoints
    def save_checkpoint(self, cell: str, runs: Iterable[int], state: bytes, evaluations: int) -> None:
        """Replace the checkpoint of the batch ``runs`` of ``cell`` (one transaction)."""
        key = json.dumps(sorted(int(i) for i in runs))
        with self.transaction():
            self.db.execute("INSERT OR REPLACE INTO checkpoints VALUES (?,?,?,?,?)",
                            (cell, key, sqlite3.Binary(zlib.compress(state, 1)), int(evaluations), time.time()))

    def checkpoints(self, cell: str) -> list[tuple[tuple[int, ...], int]]:
        """``(run indices, evaluations)`` of the stored checkpoints of ``cell``."""
        return [(tuple(json.loads(k)), int(e)) for k, e in
                self.db.execute("SELECT runs, evaluations FROM checkpoints WHERE cell = ? ORDER BY saved", (cell,))]

    def load_checkpoint(self, cell: str, runs: Iterable[int]) -> bytes | None:
        key = json.dumps(sorted(int(i) for i in runs))
        row = self.db.execute("SELECT state FROM checkpoints WHERE cell = ? AND runs = ?", (cell, key)).fetchone()
        return None if row is None else zlib.decompress(bytes(row[0]))

    def drop_checkpoint(self, cell: str, runs: Iterable[int]) -> None:
        key = json.dumps(sorted(int(i) for i in runs))
        with self.transaction():
            self.db.execute("DELETE FROM checkpoints WHERE cell = ? AND runs = ?", (cell, key))

    # ------------------------------------------------------------------------------------------ reading
    def runs(self, **where) -> list[dict]:
        """Run rows (dicts), optionally filtered by column equality, ordered by cell registration and run."""
        sql = "SELECT runs.* FROM runs JOIN cells USING (cell)"
        args = []
        if where:
            sql += " WHERE " + " AND ".join(f"runs.{k} = ?" for k in where)
            args = list(where.values())
        cur = self.db.execute(sql + " ORDER BY cells.rowid, runs.run_index", args)
        names = [d[0] for d in cur.description]
        out = []
        for row in cur.fetchall():
            d = dict(zip(names, row))
            d["metrics"] = json.loads(d["metrics"])
            d["solved"] = bool(d["solved"])
            out.append(d)
        return out

    def array(self, cell: str, run_index: int, name: str) -> Any:
        row = self.db.execute("SELECT format, data FROM arrays WHERE cell = ? AND run_index = ? AND name = ?",
                              (cell, int(run_index), name)).fetchone()
        return None if row is None else decode_array(row[0], bytes(row[1]))

    def array_names(self, cell: str, run_index: int) -> list[str]:
        return [n for (n,) in self.db.execute("SELECT name FROM arrays WHERE cell = ? AND run_index = ? ORDER BY "
                                              "name", (cell, int(run_index)))]


    # ------------------------------------------------------------------------------------------ merging
    def merge_from(self, source: Store, *, arrays: bool = True, checkpoints: bool = False) -> MergeCounts:
        """Copy ``source``'s cells, finished runs and (``arrays``) their arrays into this store, in ONE transaction,
        so a store can be carried or combined: several machines' stores into one, or a small copy without the
        arrays (``arrays=False``: efficiency and robustness tables and ``report compare`` still work; heatmaps need
        the positions) kept under version control. A run already here is kept if its results equal the source's
        (runs are deterministic) and refused otherwise; a cell registered here with another seed, parameters or
        maze digest is refused (:class:`InputError` naming the source and the cell, nothing copied). Other ``meta``
        entries (the experiment's name and text) are copied where this store has none.
        ``checkpoints`` also copies the checkpoints of batches none of whose runs is finished here and that have
        no checkpoint here yet, so an interrupted batch resumes from the copy."""
        counts = MergeCounts()
        where = str(source.path)
        with self.transaction():
            mine = {c["cell"]: c for c in self.cells()}
            for c in source.cells():
                have = mine.get(c["cell"])
                if have is None:
                    self.db.execute("INSERT INTO cells VALUES (?,?,?,?,?,?,?,?,?,?)",
                                    tuple(c[k] for k in _CELL_COLUMNS))
                    counts.cells += 1
                elif any(have[k] != c[k] for k in ("domain", "instance", "algorithm", "variant", "seed", "params",
                                                   "max_evaluations")):
                    raise InputError(where, f"cell {c['cell']}", f"registered in {self.path} with another seed or "
                                                                 "other parameters; merge only stores of the same runs")
            for key, value in source.meta().items():
                if key.startswith("instance_digest:"):
                    row = self.db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
                    if row is None:
                        self.db.execute("INSERT INTO meta VALUES (?, ?)", (key, value))
                    elif row[0] != value:
                        raise InputError(where, f"cell {key.partition(':')[2]}",
                                         f"ran on another maze file than the runs in {self.path} (digests differ)")
                else:  # the experiment's name and text, creation time: the first store's stay
                    self.db.execute("INSERT OR IGNORE INTO meta VALUES (?, ?)", (key, value))
            names = [d[1] for d in self.db.execute("PRAGMA table_info(runs)")]
            cols = ", ".join(names)
            for row in source.db.execute(f"SELECT {cols} FROM runs ORDER BY cell, run_index"):
                record = dict(zip(names, row))
                here = self.db.execute(f"SELECT {cols} FROM runs WHERE cell = ? AND run_index = ?",
                                       (record["cell"], record["run_index"])).fetchone()
                if here is not None:
                    old = dict(zip(names, here))
                    if any(old[k] != record[k] for k in names if k not in TIMING_COLUMNS):
                        raise InputError(where, f"run {record['run_index']} of cell {record['cell']}",
                                         f"its results differ from the same run in {self.path}")
                    counts.runs_present += 1
                    continue
                self.db.execute(f"INSERT INTO runs VALUES ({', '.join('?' * len(names))})", row)
                counts.runs += 1
                if arrays:
                    for arow in source.db.execute("SELECT cell, run_index, name, format, data FROM arrays "
                                                  "WHERE cell = ? AND run_index = ?",
                                                  (record["cell"], record["run_index"])):
                        self.db.execute("INSERT OR IGNORE INTO arrays VALUES (?,?,?,?,?)", arow)
                        counts.arrays += 1
            if checkpoints:
                finished = self.done()
                for crow in source.db.execute("SELECT cell, runs, state, evaluations, saved FROM checkpoints"):
                    batch = {int(i) for i in json.loads(crow[1])}
                    # a batch whose runs are finished here, or partly checkpointed in another batching, is not
                    # resumable from the copy without running some run twice
                    taken = {i for runs, _ in self.checkpoints(crow[0]) for i in runs}
                    if any((crow[0], i) in finished for i in batch) or batch & taken:
                        continue
                    cur = self.db.execute("INSERT OR IGNORE INTO checkpoints VALUES (?,?,?,?,?)", crow)
                    counts.checkpoints += cur.rowcount
        return counts


_CELL_COLUMNS = ("cell", "domain", "instance", "algorithm", "variant", "seed", "source", "params", "max_evaluations",
                 "experiment")


class _Transaction:
    """``BEGIN IMMEDIATE`` … ``COMMIT`` (``ROLLBACK`` on error): takes the write lock up front, so concurrent
    writers queue on ``busy_timeout`` instead of failing with 'database is locked' at commit."""

    def __init__(self, db: sqlite3.Connection) -> None:
        self.db = db

    def __enter__(self):
        self.db.execute("BEGIN IMMEDIATE")
        return self.db

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.db.execute("COMMIT")
        else:
            self.db.execute("ROLLBACK")


def result_snapshot(store: Store) -> dict:
    """Everything a store holds about its runs except where and when they were computed (timing columns):
    ``{(cell, run_index): (row, {array name: value})}``. Two stores with equal snapshots hold the same results."""
    out = {}
    for row in store.runs():
        key = (row["cell"], row["run_index"])
        clean = {k: v for k, v in row.items() if k not in TIMING_COLUMNS}
        out[key] = (clean, {n: store.array(*key, n) for n in store.array_names(*key)})
    return out


def snapshots_equal(a: dict, b: dict) -> bool:
    """Whether two :func:`result_snapshot` values are equal (arrays compared exactly)."""
    if a.keys() != b.keys():
        return False
    for key in a:
        (ra, xa), (rb, xb) = a[key], b[key]
        if ra != rb or xa.keys() != xb.keys():
            return False
        for name in xa:
            va, vb = xa[name], xb[name]
            if isinstance(va, np.ndarray) or isinstance(vb, np.ndarray):
                if not (isinstance(va, np.ndarray) and isinstance(vb, np.ndarray) and va.dtype == vb.dtype
                        and np.array_equal(va, vb)):
                    return False
            elif json.dumps(va, sort_keys=True) != json.dumps(vb, sort_keys=True):
                return False
    return True
