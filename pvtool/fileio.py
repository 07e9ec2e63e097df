"""Safe output writing: write to a temporary name in the target folder, then rename.

A command's outputs form an :class:`OutputSet`: each is written to a temporary name
``.NAME.pPIDhHOST.XXXXXXXX.tmp`` next to it, and all are renamed onto their names at the
end (:func:`output_set`), or none when anything fails. Temporary files of processes that
are gone (killed runs) are removed by the next run writing into that folder. Only
regular files are ever replaced: a device node, a FIFO or a socket at an output path is
refused, ``--force`` or not. A full disk is a one-line :class:`~pvtool.errors.WriteError`
naming the file.
"""

from __future__ import annotations

import errno
import hashlib
import os
import re
import socket
import tempfile
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from pvtool.errors import InputError, WriteError

#: errno values of a full disk or quota.
NO_SPACE = (errno.ENOSPC, errno.EDQUOT)
#: Temporary output names of this pvtool: ``.NAME.p{pid}h{host}.{random}.tmp``.
TEMP_RE = re.compile(r"^\..+\.p(?P<pid>\d+)h(?P<host>[0-9a-f]{6})\.[^.]+\.tmp$")
#: Temporary names of pvtool 0.1 (``.NAME.{random}.tmp``, no process id, NAME one of
#: pvtool's output kinds): removed once this old (s).
LEGACY_TEMP_RE = re.compile(r"^\..+\.(csv|csv\.gz|json|toml|html|htm|pdf)\.[A-Za-z0-9_]{8}\.tmp$")
LEGACY_TEMP_AGE = 3600.0


def host_tag() -> str:
    """Six hex digits naming this host in temporary names."""
    return hashlib.sha1(socket.gethostname().encode()).hexdigest()[:6]


def process_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists on this host."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_stale_temps(folder: Path) -> list[Path]:
    """Remove the temporary outputs in ``folder`` left by pvtool processes of this host
    that are gone (and pvtool 0.1's older than :data:`LEGACY_TEMP_AGE`); return them."""
    removed: list[Path] = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    host = host_tag()
    for ent in entries:
        if not ent.is_file(follow_symlinks=False):
            continue
        m = TEMP_RE.match(ent.name)
        if m:
            stale = m["host"] == host and not process_alive(int(m["pid"]))
        elif LEGACY_TEMP_RE.match(ent.name):
            stale = time.time() - ent.stat(follow_symlinks=False).st_mtime > LEGACY_TEMP_AGE
        else:
            continue
        if stale:
            try:
                os.unlink(ent.path)
                removed.append(Path(ent.path))
            except OSError:
                pass
    return removed


def check_target(out: Path, force: bool) -> None:
    """Refuse an output path that cannot be written safely: under a path component that
    is not a folder, a folder, a file that is not a regular file (always), or an existing
    file without ``force``.

    Raises
    ------
    InputError
        One line naming the output.
    """
    out = Path(out)
    for parent in out.parents:
        if os.path.lexists(parent) or parent.exists():
            if not parent.is_dir():
                raise InputError(f"{out}: {parent} is not a folder")
            break
    if out.is_dir():
        raise InputError(f"{out}: is a directory, expected a file name")
    if out.exists() and not out.is_file():
        raise InputError(f"{out}: exists and is not a regular file (a device, FIFO or "
                         "socket); pvtool never replaces it, --force or not")
    if out.exists() and not force:
        raise InputError(f"{out}: output exists; pass --force to replace it")


def check_folder(folder: Path) -> None:
    """Refuse an output folder that exists as something else, or lies under a path
    component that is not a folder (``InputError`` naming it)."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{folder}: exists and is not a folder")
    check_target(folder / "_", force=True)


class OutputSet:
    """Outputs of one command, written to temporary names and renamed together.

    Parameters
    ----------
    force : bool
        Replace existing regular files (never anything else).
    """

    def __init__(self, force: bool = True) -> None:
        self.force = force
        self.staged: list[tuple[Path, Path]] = []
        self.current: Path | None = None
        self._cleaned: set[Path] = set()

    def stage(self, target: str | os.PathLike) -> Path:
        """A new temporary file next to ``target`` (folders created) to write it into;
        renamed onto ``target`` by :meth:`commit`."""
        target = Path(target)
        check_target(target, self.force)
        self.current = target
        target.parent.mkdir(parents=True, exist_ok=True)
        if target.parent not in self._cleaned:
            clean_stale_temps(target.parent)
            self._cleaned.add(target.parent)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.p{os.getpid()}h{host_tag()}.",
                                   suffix=".tmp", dir=target.parent)
        os.close(fd)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; outputs get the usual mode
        self.staged.append((Path(tmp), target))
        return Path(tmp)

    def commit(self) -> None:
        """Rename every staged file onto its target (checked again just before)."""
        for _, target in self.staged:
            check_target(target, self.force)
        for tmp, target in self.staged:
            self.current = target
            os.replace(tmp, target)
        self.staged = []

    def discard(self) -> None:
        """Remove the staged files that were not committed."""
        for tmp, _ in self.staged:
            tmp.unlink(missing_ok=True)
        self.staged = []


@contextmanager
def output_set(force: bool = True) -> Iterator[OutputSet]:
    """An :class:`OutputSet` committed when the block ends normally, discarded
    otherwise; a full disk becomes :class:`~pvtool.errors.WriteError` naming the file
    being written."""
    outs = OutputSet(force)
    try:
        yield outs
        outs.commit()
    except OSError as err:
        if err.errno in NO_SPACE:
            raise WriteError(f"no space left writing {outs.current or err.filename}") \
                from err
        raise
    finally:
        outs.discard()


@contextmanager
def atomic_path(target: str | os.PathLike, *, force: bool = True) -> Iterator[Path]:
    """Yield a temporary path next to ``target``; rename it onto ``target`` on success.

    Parameters
    ----------
    target : path
        Final output path.
    force : bool
        When False and ``target`` exists, raise ``InputError`` instead of replacing it.
    """
    with output_set(force) as outs:
        yield outs.stage(target)


def write_text_atomic(target: str | os.PathLike, text: str, *, force: bool = True) -> None:
    """Write ``text`` to ``target`` through a temporary file and a rename."""
    with atomic_path(target, force=force) as tmp:
        tmp.write_text(text, encoding="utf-8")


def _same(a: Path, b: Path) -> bool:
    try:
        return Path(a).resolve() == Path(b).resolve()
    except OSError:
        return False


def check_outputs(outputs: Sequence[Path], inputs: Sequence[Path | None], force: bool) -> None:
    """Refuse, before anything is written, an output that is an input, the same output
    given twice, or what :func:`check_target` refuses (a path under a file, a folder, a
    special file, an existing output without ``force``).

    Raises
    ------
    InputError
        One line naming the output.
    """
    for i, out in enumerate(outputs):
        out = Path(out)
        for p in inputs:
            if p is not None and _same(out, Path(p)):
                raise InputError(f"{out}: output would overwrite the input {p} (outputs never "
                                 "overwrite an input)")
        for other in outputs[:i]:
            if _same(out, Path(other)):
                raise InputError(f"{out}: the same file given twice, as two different outputs")
        check_target(out, force)



def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes (read in blocks of 1 MiB)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
