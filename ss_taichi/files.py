"""Small file helpers shared by the commands and the long-running drivers."""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

from ss_taichi.errors import InputError, OutputError

__all__ = ["atomic_write", "check_output_dir", "check_output_file", "DirectoryLock", "LOCK_NAME"]

#: The lock file a writing process holds in a run directory.
LOCK_NAME = ".lock"


def atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that a kill leaves either the old file or the new one, never a torn one
    (write a sibling ``.tmp``, fsync, rename over).

    Raises:
        OutputError: the file could not be written (one line naming it); ``path`` keeps its previous content.
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except OSError as error:
        if tmp.is_file():
            tmp.unlink(missing_ok=True)
        raise OutputError(path, f"cannot be written ({error.strerror or type(error).__name__}); "
                          f"{'its previous version was kept' if path.exists() else 'nothing was written'}") from None


def check_output_dir(path: Path, flag: str) -> None:
    """Raise :class:`InputError` (``flag``, one line naming ``path``) unless ``path`` is a directory or can become
    one (it does not exist)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(flag, "", f"{path} is an existing file; expected a directory (a new or an existing one)")


def check_output_file(path: Path, flag: str) -> None:
    """Raise :class:`InputError` (``flag``, one line naming ``path``) unless ``path`` can be written as a file: not a
    directory, and in a folder that exists."""
    path = Path(path)
    if path.is_dir():
        raise InputError(flag, "", f"{path} is a directory; expected a file to write")
    if not path.parent.is_dir():
        raise InputError(flag, "", f"{path}: the folder {path.parent} does not exist (create it first)")


class DirectoryLock:
    """An exclusive OS lock (``flock``) on ``directory/.lock``, held while one process writes a run directory.

    The operating system releases it when the process ends however it ends (kill -9 included), so a lock is never
    stale; the file keeps the holder's pid for the message a second writer gets. Use as a context manager or call
    :meth:`release`.

    Raises:
        InputError: another process holds the lock (one line naming the directory and the holder's pid).
    """

    def __init__(self, directory: Path) -> None:
        self.path = Path(directory) / LOCK_NAME
        self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(self._fd, 32, 0).decode(errors="replace").strip() or "unknown"
            os.close(self._fd)
            self._fd = None
            raise InputError(directory, "", f"is being written by another process (pid {holder}); wait for it to "
                             "end or choose another --out") from None
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, f"{os.getpid()}\n".encode(), 0)

    def release(self) -> None:
        """Give the lock up (idempotent)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> DirectoryLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()
