"""Run directories of ``run maze`` and ``run soft``: their record ``config.json``, their checkpoint, and ``--resume``.

``config.json`` records the command (the run's domain), the root seed, every flag that defines the run (``flags``:
the value each had, given or default) and the parameters, and, updated with every checkpoint, the wall time and
evaluations of all the processes that advanced the run (``elapsed``). ``--resume --out DIR`` alone continues the
run with the recorded flags; a flag given with it must agree with the record. The record is read and its domain
checked before any checkpoint is unpickled.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path

from ss_taichi.cli.common import override_key, parse_overrides
from ss_taichi.errors import InputError
from ss_taichi.files import DirectoryLock, atomic_write, check_output_dir

__all__ = ["CONFIG", "mark_run_flags", "recorded_flags", "start_run_flags", "open_run_dir", "load_checkpoint", "ElapsedTime"]

#: The run's record inside its directory.
CONFIG = "config.json"


def mark_run_flags(parser: argparse.ArgumentParser, dests: tuple[str, ...]) -> None:
    """Mark the flags (by destination) that define a run: their argparse default becomes None, so that
    ``--resume`` tells a given flag from an absent one, and :func:`start_run_flags` fills in the old default for a
    new run (None = the algorithm's thesis value, resolved by the parameters)."""
    specs = {}
    for action in parser._actions:
        if action.dest in dests:
            specs[action.dest] = (action.option_strings[0], action.default)
            action.default = None
    missing = set(dests) - set(specs)
    assert not missing, f"no such flags: {sorted(missing)}"
    parser.set_defaults(run_flags=specs)


def recorded_flags(args: argparse.Namespace, params) -> dict:
    """The run flags' values for ``config.json``: a thesis default (None) as the value the parameters took."""
    return {dest: _as_json(getattr(params, dest, None) if getattr(args, dest) is None else getattr(args, dest))
            for dest in args.run_flags}


def start_run_flags(args: argparse.Namespace, command: str, checkpoint: str,
                    recorded_params: Callable[[dict], dict]) -> dict | None:
    """Give every run flag (:func:`mark_run_flags`) its value before the parameters are built.

    A new run: flags not given take their defaults; returns None. ``--resume``: the directory is locked and its
    ``config.json`` read and checked (the domain ``command`` included, before anything is unpickled); flags not
    given take the recorded values, and a given flag that contradicts the record is refused naming the flag and
    the recorded value; returns the stored config.

    Args:
        recorded_params: ``stored config -> parameter dict`` (``--set NAME=VALUE`` is compared with its ``NAME``).
    """
    specs = args.run_flags
    if not args.resume:
        _fill_defaults(args, specs)
        return None
    stored = _read_config(args, command, checkpoint)
    recorded = stored.get("flags")
    if not isinstance(recorded, dict):  # a run recorded before flags were: the command must repeat them
        _fill_defaults(args, specs)
        return stored
    _refuse_contradictions(args, stored, recorded, recorded_params(stored))
    for dest in specs:
        if dest in recorded and dest != "overrides" and getattr(args, dest) is None:
            setattr(args, dest, recorded[dest])
    _fill_defaults(args, specs)  # flags newer than the record
    args.overrides = list(recorded.get("overrides") or []) + list(args.overrides or [])
    return stored


def _fill_defaults(args: argparse.Namespace, specs: dict) -> None:
    """The flags not given take their defaults."""
    for dest, (_, default) in specs.items():
        if getattr(args, dest) is None:
            setattr(args, dest, list(default) if isinstance(default, list) else default)


def _read_config(args: argparse.Namespace, command: str, checkpoint: str) -> dict:
    """Lock ``--out`` and return its ``config.json`` if it is a ``command`` run with a checkpoint."""
    if args.out is None:
        raise InputError("--resume", "", "needs --out DIR of the run to continue")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(out, "", "is a file, not a run directory to resume")
    config_path, ckpt = out / CONFIG, out / checkpoint
    if not ckpt.exists() or not config_path.exists():
        raise InputError(out, "", f"no {checkpoint} and {CONFIG} to resume from")
    args.run_dir_lock = DirectoryLock(out)  # released by dispatch when the command ends
    try:
        stored = json.loads(config_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise InputError(config_path, "", f"cannot be read as JSON ({_first_line(error)}); the run directory was "
                         "left unchanged") from None
    if not isinstance(stored, dict) or not isinstance(stored.get("command"), str) or "seed" not in stored:
        raise InputError(config_path, "command", "expected the record of a run (with its command and seed); the "
                         "run directory was left unchanged")
    if stored["command"] != command:
        raise InputError(out, "", f"holds a `run {stored['command']}` run, not a `run {command}` one: continue it "
                         f"with python -m ss_taichi.run {stored['command']} --resume --out {out}")
    return stored


def _refuse_contradictions(args: argparse.Namespace, stored: dict, recorded: dict, params: dict) -> None:
    """A given run flag (``--seed`` and ``--set NAME=VALUE`` included) must have the recorded value."""
    out = Path(args.out)
    given_seed = getattr(args, "seed", None)
    if given_seed is not None and given_seed != stored["seed"]:
        _contradiction("--seed", stored["seed"], out)
    for dest, (flag, _) in args.run_flags.items():
        given = getattr(args, dest)
        if given is None or dest == "overrides" or dest not in recorded:
            continue
        if _as_json(given) != recorded[dest]:
            _contradiction(flag, recorded[dest], out)
    for name, value in parse_overrides(args.overrides or []).items():
        key = override_key(name)
        have = params.get(key, (params.get("neat") or {}).get(key, _MISSING))
        if have is not _MISSING and _as_json(value) != have:
            _contradiction(f"--set {name}", have, out)


_MISSING = object()


def _contradiction(flag: str, recorded, out: Path) -> None:
    shown = "(the default)" if recorded is None else recorded if isinstance(recorded, str) else json.dumps(recorded)
    given_as = f"{flag}={shown}" if flag.startswith("--set ") else f"{flag} {shown}"
    raise InputError(flag, "", f"the run in {out} was recorded with {given_as}; leave the flag out to resume it "
                     "with the recorded value, or start a new run with another --out")


def _as_json(value):
    """``value`` as it reads back from ``config.json`` (tuples become lists)."""
    return json.loads(json.dumps(value))


def _first_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    return f"{type(error).__name__}: {text[0]}" if text else type(error).__name__


def open_run_dir(args: argparse.Namespace, checkpoint: str, default_out, same_run, config: dict,
                 stored: dict | None) -> tuple[int, dict]:
    """Resolve the root seed and ``config.json`` of a checkpointed run directory (``--out``, ``--resume``).

    Args:
        args: needs ``out`` (a Path or None), ``resume`` and ``seed``.
        checkpoint: checkpoint file name inside the directory.
        default_out: ``seed -> Path`` of the default directory when ``--out`` is not given.
        same_run: ``stored config -> bool``; False when ``--resume`` was given other parameters.
        config: the new run's ``config.json`` content (without ``seed``).
        stored: the record :func:`start_run_flags` returned (``--resume``), else None.
    Returns:
        ``(seed, config)``: the stored config when resuming, else the written one (``args.out`` is set).
    Raises:
        InputError: ``--resume`` with other parameters, or ``--out`` holding a run or not a directory.
    """
    import numpy as np  # noqa: PLC0415

    if args.resume:
        if not same_run(stored):
            raise InputError(Path(args.out) / CONFIG, "params", "the resumed run was started with other "
                             "parameters; resume it with --resume --out DIR alone")
        return int(stored["seed"]), stored
    seed = int(np.random.SeedSequence().entropy % 2**63) if args.seed is None else args.seed
    if args.out is None:
        args.out = default_out(seed)
    out = Path(args.out)
    check_output_dir(out, "--out")
    _refuse_a_run_in(out, checkpoint)
    out.mkdir(parents=True, exist_ok=True)
    args.run_dir_lock = DirectoryLock(out)  # released by dispatch when the command ends
    _refuse_a_run_in(out, checkpoint)  # a writer that held the lock before us
    config = {**config, "seed": seed, "elapsed": {"seconds": 0.0, "evaluations": 0}}
    atomic_write(out / CONFIG, (json.dumps(config, indent=1) + "\n").encode())
    return seed, config


def _refuse_a_run_in(out: Path, checkpoint: str) -> None:
    if (out / checkpoint).exists() or (out / "results.json").exists():
        raise InputError(out, "", "already holds a run: pass --resume to continue it, or another --out")


def load_checkpoint(path: Path, loader: Callable[[bytes], object]):
    """``loader(path's bytes)``; a truncated or corrupt checkpoint is one line naming it (the file is left as it
    is: checkpoints are written atomically, so it is the last one written, and no earlier one is kept)."""
    try:
        return loader(Path(path).read_bytes())
    except Exception as error:  # any unpickling failure: EOFError, UnpicklingError, AttributeError, KeyError...
        raise InputError(path, "", f"cannot be read as a checkpoint, truncated or corrupt ({_first_line(error)}); "
                         "it was left unchanged and no earlier checkpoint is kept: start again with another --out"
                         ) from None


class ElapsedTime:
    """Wall time and evaluations of a run summed over every process that advanced it (``config.json``'s
    ``elapsed``, saved with each checkpoint), so that a resumed run's ``results.json`` times the whole run.

    Args:
        config: the run's record (its ``elapsed``, if any, is the time of the earlier processes).
        evaluations: evaluations done when this process starts.
    """

    def __init__(self, config: dict, evaluations: int) -> None:
        earlier = config.get("elapsed") or {}
        self.config = config
        self._seconds0 = float(earlier.get("seconds", 0.0))
        self._evaluations0 = int(earlier.get("evaluations", 0))
        self._began = time.perf_counter()
        self._start_evaluations = evaluations

    def totals(self, evaluations: int) -> tuple[float, int]:
        """``(seconds, evaluations)`` of the earlier processes plus this one's so far."""
        return (self._seconds0 + time.perf_counter() - self._began,
                self._evaluations0 + evaluations - self._start_evaluations)

    def save(self, out: Path, evaluations: int) -> None:
        """Record the totals in ``out/config.json`` (after a checkpoint: the time the checkpoint holds)."""
        seconds, done = self.totals(evaluations)
        self.config["elapsed"] = {"seconds": seconds, "evaluations": done}
        atomic_write(Path(out) / CONFIG, (json.dumps(self.config, indent=1) + "\n").encode())
