"""``ss_taichi.files``: atomic writes and the run-directory lock (one writer; released by the OS on any exit)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest
from conftest import REPO

from ss_taichi.errors import InputError, OutputError
from ss_taichi.files import LOCK_NAME, DirectoryLock, atomic_write

HOLD = """
import sys, time
from pathlib import Path
from ss_taichi.files import DirectoryLock
lock = DirectoryLock(Path(sys.argv[1]))
print("held", flush=True)
time.sleep(120)
"""


def hold_in_subprocess(directory):
    """A process that takes the directory's lock and sleeps; returns it once the lock is held."""
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(directory)], cwd=REPO, stdout=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_atomic_write_replaces_whole_files(tmp_path):
    path = tmp_path / "f.bin"
    atomic_write(path, b"one")
    atomic_write(path, b"two")
    assert path.read_bytes() == b"two" and not (tmp_path / "f.bin.tmp").exists()


def test_one_writer_at_a_time_and_the_message_names_the_holder(tmp_path):
    proc = hold_in_subprocess(tmp_path)
    try:
        with pytest.raises(InputError) as err:
            DirectoryLock(tmp_path)
        assert f"pid {proc.pid}" in str(err.value) and str(tmp_path) in str(err.value)
        assert "\n" not in str(err.value)
    finally:
        proc.kill()
        proc.wait()


def test_a_killed_holder_leaves_no_stale_lock(tmp_path):
    proc = hold_in_subprocess(tmp_path)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert (tmp_path / LOCK_NAME).exists()  # the file stays; the OS lock went with the process
    with DirectoryLock(tmp_path) as lock:
        assert (tmp_path / LOCK_NAME).read_text().strip() == str(os.getpid())
    lock.release()  # idempotent
    DirectoryLock(tmp_path).release()  # free again after release


def test_the_same_process_cannot_take_a_lock_twice_until_it_releases(tmp_path):
    first = DirectoryLock(tmp_path)
    with pytest.raises(InputError):
        DirectoryLock(tmp_path)
    first.release()
    DirectoryLock(tmp_path).release()


def test_a_failed_atomic_write_is_one_line_and_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "f.bin"
    atomic_write(path, b"old")

    def refuse(src, dst):
        raise PermissionError(13, "Permission denied", str(dst))

    monkeypatch.setattr(os, "replace", refuse)
    with pytest.raises(OutputError) as err:
        atomic_write(path, b"new")
    assert str(err.value) == f"{path}: cannot be written (Permission denied); its previous version was kept"
    assert path.read_bytes() == b"old" and not (tmp_path / "f.bin.tmp").exists()
