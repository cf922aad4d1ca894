"""User-facing input errors: one clear line naming the file, the field or line, and what was expected."""

from __future__ import annotations

__all__ = ["InputError", "OutputError", "FLAGS", "flag_of", "param_of", "require"]


class InputError(ValueError):
    """Bad user input (a file, a field, a command-line value).

    The command line prints ``str(error)`` as a single line and exits with status 2.

    Args:
        source: the file (or ``"--flag"``) the bad value came from.
        where: the line or field inside ``source`` (may be empty).
        message: what was wrong and what was expected.
    """

    def __init__(self, source: object, where: str, message: str) -> None:
        self.source = str(source)
        self.where = where
        self.message = message
        location = f"{self.source}: {where}" if where else self.source
        super().__init__(f"{location}: {message}")


class OutputError(RuntimeError):
    """A file the program writes could not be written (a full disk, a folder made read-only mid-run...).

    The command line prints ``str(error)`` as a single line and exits with status 1; the file's previous version
    (a checkpoint) is left as it was.

    Args:
        path: the file that could not be written.
        message: what happened.
    """

    def __init__(self, path: object, message: str) -> None:
        self.path = str(path)
        self.message = message
        super().__init__(f"{self.path}: {message}")


#: Parameters whose command-line flag is not their name with dashes (the flags users type: ``run maze --population``).
FLAGS = {"population_size": "--population", "episode_steps": "--steps", "resolution": "--res",
         "algorithm": "--algo"}


def flag_of(name: str) -> str:
    """The command-line flag of parameter ``name`` (``n_ss`` -> ``--n-ss``; :data:`FLAGS` where they differ)."""
    return FLAGS.get(name, "--" + name.replace("_", "-"))


def param_of(flag: str) -> str:
    """The parameter a flag of :func:`flag_of` sets (``--n-ss`` -> ``n_ss``, ``--population`` -> ``population_size``)."""
    by_flag = {v: k for k, v in FLAGS.items()}
    return by_flag.get(flag, flag.lstrip("-").replace("-", "_"))


def require(ok: bool, name: str, message: str) -> None:
    """Raise :class:`InputError` naming parameter ``name``'s flag with ``message`` unless ``ok`` (the one
    parameter check of every parameter class)."""
    if not ok:
        raise InputError(flag_of(name), "", message)
