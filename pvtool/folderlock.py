"""The lock of an output folder that one run writes into for a while (a sweep's folder).

The lock is the file :data:`LOCK_NAME` in the folder, holding ``PID HOST COMMAND`` of
the run that holds it. A run that finds the lock of a live process refuses the folder
(exit 2, naming the holder); a lock whose process is gone (same host: its pid no longer
exists) is stale and taken over. A lock of another host is never taken over: pvtool
cannot see that host's processes, so the message says which file to remove once that
run is known to be gone. Looking at the lock and creating it happen under a ``flock``
of the folder, so two runs starting together cannot both take it.
"""

from __future__ import annotations

import fcntl
import os
import socket
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

from pvtool.errors import InputError
from pvtool.fileio import physical, process_alive

#: Name of the lock file in a locked folder.
LOCK_NAME = ".pvtool.lock"


def _holder(lock: Path) -> tuple[int, str, str] | None:
    """The pid, host and command written in ``lock``; None when there is no lock or
    it is unreadable (a run killed while writing it: stale)."""
    try:
        pid, host, command = lock.read_text(encoding="utf-8").split()
        return int(pid), host, command
    except (OSError, UnicodeDecodeError, ValueError):
        return None


def _acquire(folder: Path, lock: Path, command: str) -> None:
    """Create ``lock`` for this process, taking over a stale one; ``InputError`` when a
    live run (or a run of another host) holds it."""
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)  # released by os.close, also when killed
        if os.path.lexists(lock):
            held = _holder(lock)
            here = socket.gethostname()
            if held is not None and (held[1] != here or process_alive(held[0])):
                pid, host, other = held
                where = "" if host == here else f" on host {host}"
                raise InputError(f"{folder}: another pvtool {other} (pid {pid}{where}) is "
                                 "writing into this folder; wait for it to end or give "
                                 f"another --out (if that run is gone, remove {lock})")
            lock.unlink()  # stale: its process is gone
        with open(lock, "x", encoding="utf-8") as fh:
            fh.write(f"{os.getpid()} {socket.gethostname()} {command}\n")
    finally:
        os.close(fd)


def _remove_if_empty(folder: Path) -> None:
    with suppress(OSError):
        folder.rmdir()


@contextmanager
def folder_lock(folder: str | os.PathLike, command: str) -> Iterator[Path]:
    """Hold the lock of ``folder`` (created when missing) while the block runs, for the
    pvtool ``command`` (a word, named to a run that is refused); yield the lock file.
    The lock is removed at the end, and the folder too when this created it and it is
    still empty (e.g. a check refused the run).

    Raises
    ------
    InputError
        Another live run holds the folder (module docstring).
    """
    folder = physical(folder)
    created = not os.path.lexists(folder)
    folder.mkdir(parents=True, exist_ok=True)
    lock = folder / LOCK_NAME
    try:
        _acquire(folder, lock, command)
    except BaseException:
        if created:
            _remove_if_empty(folder)
        raise
    try:
        yield lock
    finally:
        held = _holder(lock)
        if held is not None and held[0] == os.getpid():
            lock.unlink(missing_ok=True)
        if created:
            _remove_if_empty(folder)
