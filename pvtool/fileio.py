"""Safe output writing: write to a temporary name in the target folder, then rename.

A command's outputs form an :class:`OutputSet`: each is written to a temporary name
``.NAME.pPIDhHOST.XXXXXXXX.tmp`` next to it, and all are renamed onto their names at the
end (:func:`output_set`), or none when anything fails. Temporary files of processes that
are gone (killed runs) are removed by the next run writing into that folder. Only
regular files are ever replaced: a device node, a FIFO or a socket at an output path is
refused, ``--force`` or not, and a symlink there counts as an existing output, even when
it points nowhere. A full disk is a one-line :class:`~pvtool.errors.WriteError` naming
the file. A folder that a run writes for a while (a sweep) is held by a lock file
(:func:`pvtool.folderlock.folder_lock`).

Inputs are read by :func:`read_input`: regular files only (after following symlinks; a
FIFO or a device is never opened), and no larger than a limit of their kind.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import re
import socket
import stat
import tempfile
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from pvtool import interrupt
from pvtool.errors import InputError, WriteError

#: errno values of a full disk or quota.
NO_SPACE = (errno.ENOSPC, errno.EDQUOT)
#: Temporary output names of this pvtool: ``.NAME.p{pid}h{host}.{random}.tmp``.
TEMP_RE = re.compile(r"^\..+\.p(?P<pid>\d+)h(?P<host>[0-9a-f]{6})\.[^.]+\.tmp$")
#: Temporary names of pvtool 0.1 (``.NAME.{random}.tmp``, no process id, NAME one of
#: pvtool's output kinds): removed once this old (s).
LEGACY_TEMP_RE = re.compile(r"^\..+\.(csv|csv\.gz|json|toml|html|htm|pdf)\.[A-Za-z0-9_]{8}\.tmp$")
LEGACY_TEMP_AGE = 3600.0

#: Largest TOML input (bytes): a rig, gains, settings, spec, trajectory or channel map is
#: a few kilobytes, and a model.toml with its identification records about 15 KB, so
#: 1 MiB is far above any of them and still refuses a wrong file (a log, an archive,
#: /dev/zero behind a symlink) before the pure-Python TOML parser spends seconds on it.
TOML_LIMIT = 1 << 20
#: Largest CSV command schedule or JSON document of pvtool (bytes): a 10-minute schedule
#: at 1 kHz is about 30 MB and an identification's summary.json a few hundred kB; 64 MiB
#: leaves room for those and keeps the memory of a wrong file bounded.
TABLE_LIMIT = 64 << 20

#: Kinds of files that are not regular files, for the messages.
_SPECIAL = ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
            (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def _size_text(n: int) -> str:
    return f"{n / (1 << 20):.3g} MiB" if n >= 1 << 20 else f"{n} bytes"


def _input_check(path: Path, st: os.stat_result, kind: str, limit: int) -> None:
    """Refuse an input whose ``stat`` is not a regular file or is over ``limit``."""
    if stat.S_ISDIR(st.st_mode):
        raise InputError(f"{path}: is a directory, expected a {kind} file")
    if not stat.S_ISREG(st.st_mode):
        what = next((name for test, name in _SPECIAL if test(st.st_mode)), "not a file")
        raise InputError(f"{path}: not a regular file ({what}); give a {kind} file, "
                         "pvtool reads regular files only")
    if st.st_size > limit:
        raise InputError(f"{path}: {_size_text(st.st_size)}, more than the "
                         f"{_size_text(limit)} limit of a {kind} input; check that it is "
                         "the right file")


def read_input(path: str | os.PathLike, kind: str, limit: int) -> bytes:
    """The bytes of the input file ``path``: a regular file once symlinks are followed
    (never a FIFO, device or socket: those are not even opened) of at most ``limit``
    bytes; ``kind`` (``"TOML"``) names the expected file in the messages.

    Raises
    ------
    InputError
        One line naming the file: missing, a folder, not a regular file, too large, or
        unreadable.
    """
    path = Path(path)
    try:
        _input_check(path, os.stat(path), kind, limit)
        # O_NONBLOCK: should the name become a FIFO after the check, open does not block
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
        with os.fdopen(fd, "rb") as fh:
            _input_check(path, os.fstat(fd), kind, limit)
            data = fh.read(limit + 1)
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except PermissionError:
        raise InputError(f"{path}: permission denied") from None
    except OSError as err:
        raise InputError(f"{path}: cannot read ({err.strerror or err})") from None
    if len(data) > limit:  # it grew while being read
        raise InputError(f"{path}: more than the {_size_text(limit)} limit of a {kind} "
                         "input; check that it is the right file")
    return data


def physical(path: str | os.PathLike) -> Path:
    """``path`` with each ``..`` resolved as the system resolves it (the symlinks before
    it followed, a missing folder before it dropped), so that writing to ``x/../f`` makes
    no folder ``x``; the part after the last ``..`` is kept as given."""
    path = Path(path)
    parts = path.parts
    if ".." not in parts:
        return path
    last = len(parts) - parts[::-1].index("..")
    return Path(os.path.realpath(Path(*parts[:last]))).joinpath(*parts[last:])


def output_file(text: str | os.PathLike | None, option: str = "--out") -> Path | None:
    """The path of a file output given on the command line as ``text`` (None: None): a
    trailing ``/`` names a folder, which a file output cannot be (``InputError``; a
    path type would drop the ``/`` and write a file of the folder's name)."""
    if text is None:
        return None
    s = os.fspath(text)
    if s.endswith("/"):
        raise InputError(f"{s}: {option} ends with '/', which names a folder; give a file "
                         f"name (e.g. {s}NAME) or drop the '/'")
    return Path(s)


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


def _loops(path: Path) -> bool:
    """Whether following ``path``'s symlinks never ends (a symlink loop)."""
    try:
        os.stat(path)
    except OSError as err:
        return err.errno == errno.ELOOP
    return False


def temp_prefix(name: str) -> str:
    """The start of the temporary name of the output ``name`` (:data:`TEMP_RE`); the name
    is this, :data:`TEMP_RANDOM` random characters and ``.tmp``."""
    return f".{name}.p{os.getpid()}h{host_tag()}."


#: Random characters of a temporary name (:func:`tempfile.mkstemp`'s).
TEMP_RANDOM = 8
#: errno values of a folder that takes no new file (read-only, not ours, not a real
#: folder such as /proc): the output is at fault, exit 2.
_NOT_WRITABLE = (errno.EROFS, errno.EACCES, errno.EPERM, errno.ENOENT, errno.ENOTDIR,
                 errno.ENAMETOOLONG, errno.ELOOP)


def _nbytes(name: str) -> int:
    return len(name.encode("utf-8", "surrogateescape"))


def _base_folder(given: Path, out: Path) -> Path:
    """The nearest existing folder of ``out`` (``given`` as the user wrote it): a path
    component that is not a folder, or a symlink loop, is an ``InputError``; then the
    names to make there (the folders, the file and its temporary name) are checked
    against the filesystem's NAME_MAX."""
    base = Path(".")
    for parent in out.parents:
        try:
            there = os.path.lexists(parent) or parent.exists()
        except OSError:  # a name too long: checked below
            continue
        if there:
            if _loops(parent):
                raise InputError(f"{given}: {parent} is a symlink loop (too many levels of "
                                 "symbolic links); remove it or give another folder")
            if not parent.is_dir():
                raise InputError(f"{given}: {parent} is not a folder")
            base = parent
            break
    try:
        name_max = os.pathconf(base, "PC_NAME_MAX")
    except (OSError, ValueError):
        name_max = 255
    for part in out.relative_to(base).parts if out.is_relative_to(base) else (out.name,):
        if _nbytes(part) > name_max:
            raise InputError(f"{given}: a name of {_nbytes(part)} bytes, more than the "
                             f"{name_max} this filesystem takes; give a shorter name")
    extra = _nbytes(temp_prefix("")) + TEMP_RANDOM + 4
    if out.name and _nbytes(out.name) + extra > name_max:
        raise InputError(f"{given}: the file name of {_nbytes(out.name)} bytes is too long: "
                         f"pvtool writes it under a temporary name {extra} bytes longer and "
                         f"this filesystem takes {name_max}; give a name of at most "
                         f"{name_max - extra} bytes")
    return base


def _check_writable(given: Path, base: Path) -> None:
    """Refuse, before any work, an output whose nearest existing folder ``base`` takes no
    new file (read-only, permission denied, /proc): a file is made there and removed."""
    try:
        fd, probe = tempfile.mkstemp(prefix=temp_prefix("probe"), suffix=".tmp", dir=base)
    except OSError as err:
        if err.errno not in _NOT_WRITABLE:
            return  # e.g. a full disk: the write itself says so
        raise InputError(f"{given}: cannot write in {base} ({err.strerror or err}); give "
                         "an output in a folder you can write") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(probe)


def check_target(out: Path, force: bool) -> None:
    """Refuse an output path that cannot be written safely: under a path component that
    is not a folder (or a symlink loop), a name too long for the filesystem (with its
    temporary name), a folder, a file that is not a regular file (always), an existing
    file without ``force``, or a folder that takes no new file (read-only, /proc).

    Raises
    ------
    InputError
        One line naming the output.
    """
    given = out = Path(out)
    out = physical(out)
    base = _base_folder(given, out)
    if os.path.islink(out) and _loops(out) and not force:
        raise InputError(f"{given}: output exists (a symlink loop); pass --force to "
                         "replace it")
    if out.is_dir() or out.name in ("", ".", ".."):
        raise InputError(f"{given}: is a directory, expected a file name")
    if out.exists() and not out.is_file():
        raise InputError(f"{given}: exists and is not a regular file (a device, FIFO or "
                         "socket); pvtool never replaces it, --force or not")
    if os.path.islink(out) and not out.exists() and not force:
        raise InputError(f"{given}: output exists (a symlink to {os.readlink(out)}, which "
                         "is missing); pass --force to replace it")
    if os.path.lexists(out) and not force:
        raise InputError(f"{given}: output exists; pass --force to replace it")
    _check_writable(given, base)


def check_folder(folder: Path) -> None:
    """Refuse an output folder that exists as something else, or lies under a path
    component that is not a folder (``InputError`` naming it)."""
    folder = Path(folder)
    if os.path.lexists(physical(folder)) and not physical(folder).is_dir():
        loop = " (a symlink loop)" if _loops(physical(folder)) else ""
        raise InputError(f"{folder}: exists and is not a folder{loop}")
    _check_writable(folder, _base_folder(folder, physical(folder / "_")))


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
        self.retired: list[Path] = []
        self.current: Path | None = None
        self._cleaned: set[Path] = set()

    def stage(self, target: str | os.PathLike) -> Path:
        """A new temporary file next to ``target`` (folders created) to write it into;
        renamed onto ``target`` by :meth:`commit`."""
        check_target(target, self.force)
        self.current = Path(target)
        target = physical(target)  # x/../f: no folder x
        target.parent.mkdir(parents=True, exist_ok=True)
        if target.parent not in self._cleaned:
            clean_stale_temps(target.parent)
            self._cleaned.add(target.parent)
        fd, tmp = tempfile.mkstemp(prefix=temp_prefix(target.name),
                                   suffix=".tmp", dir=target.parent)
        os.close(fd)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; outputs get the usual mode
        self.staged.append((Path(tmp), target))
        return Path(tmp)

    def retire(self, path: str | os.PathLike) -> None:
        """Remove ``path``, an earlier output that no staged file replaces, at the
        commit (after the renames), so that a folder of outputs holds this set only."""
        self.retired.append(Path(path))

    def commit(self) -> None:
        """Rename every staged file onto its target (checked again just before), then
        remove the retired files."""
        for _, target in self.staged:
            check_target(target, self.force)
        for tmp, target in self.staged:
            self.current = target
            os.replace(tmp, target)
        self.staged = []
        for path in self.retired:
            if path.is_symlink() or path.is_file():
                path.unlink(missing_ok=True)
        self.retired = []

    def discard(self) -> None:
        """Remove the staged files that were not committed."""
        for tmp, _ in self.staged:
            tmp.unlink(missing_ok=True)
        self.staged = []


@contextmanager
def output_set(force: bool = True) -> Iterator[OutputSet]:
    """An :class:`OutputSet` committed when the block ends normally (and no SIGINT or
    SIGTERM came: :func:`pvtool.interrupt.check`), discarded otherwise; a full disk
    becomes :class:`~pvtool.errors.WriteError` naming the file being written."""
    outs = OutputSet(force)
    try:
        yield outs
        interrupt.check()  # an interrupted command commits nothing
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
    except (OSError, RuntimeError):  # RuntimeError: a symlink loop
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
