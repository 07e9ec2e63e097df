"""The on-disk store of compiled CasADi libraries, and its integrity rule.

Layout of the cache folder (``$PVTOOL_CACHE_DIR``, default ``~/.cache/pvtool/casadi``,
created mode 700)::

    NAME_KEY.so      a compiled library (KEY: 24 hex digits of the cache key)
    NAME_KEY.json    its integrity record: {"format": 1, "size": bytes, "sha256": hex}
    .build-HOST-PID-XXXX/   a compilation under way (the C file and the library), with
                     the marker file .pvtool-build: "pvtool build HOST PID"

Integrity rule: a library is loaded only when its record exists and the file's size and
SHA-256 match it, and only from a folder (and files) owned by the user and not writable
by group or others (as ssh treats keys). A library that fails the check is rebuilt,
with a notice. A library reaches its final name only through ``os.replace`` of a
complete file (then its record, the same way), so concurrent writers never expose a
partial file. A build folder whose process is gone (same host) is removed by the next
process that uses the cache, and by ``pvtool cache clear``. Only what pvtool made is ever
removed: a build folder is one by its name *and* by its marker naming the same host and
process; any other file or folder in the cache folder (a user's ``tmp/``) is left alone.

When the folder cannot be used (not writable, not creatable, unsafe), compilation goes
to a private temporary cache of this process (removed at exit), with a notice naming
the folder; :func:`open_store` returns None when even that is impossible (then the
caller runs CasADi's virtual machine).
"""

from __future__ import annotations

import atexit
import hashlib
import json
import logging
import os
import re
import shutil
import socket
import stat
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from pvtool.fileio import process_alive

log = logging.getLogger("pvtool")

#: Version of the integrity record's layout.
RECORD_FORMAT = 1
#: File names of the store: libraries and their records.
ENTRY_RE = re.compile(r"^(?P<stem>[A-Za-z0-9_]+_[0-9a-f]{24})\.(?P<ext>so|json)$")
#: Build folders: ``.build-HOST-PID-random``.
BUILD_PREFIX = ".build-"
BUILD_RE = re.compile(r"^\.build-(?P<host>.+)-(?P<pid>\d+)-[^-]+$")
#: The marker file pvtool writes first into each of its build folders.
BUILD_MARKER = ".pvtool-build"


def cache_dir() -> Path:
    """Folder of the compiled-function cache: ``$PVTOOL_CACHE_DIR`` or
    ``~/.cache/pvtool/casadi``."""
    env = os.environ.get("PVTOOL_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "pvtool" / "casadi"


def unsafe_reason(path: Path) -> str | None:
    """Why ``path`` must not be trusted (None: it may be): not owned by the user, or
    writable by group or others, or (for a file) not a regular file."""
    st = os.stat(path) if path.is_dir() else os.lstat(path)
    if not (stat.S_ISDIR(st.st_mode) or stat.S_ISREG(st.st_mode)):
        return "not a regular file or folder"
    if st.st_uid != os.getuid():
        return f"owned by uid {st.st_uid}, not by this user (uid {os.getuid()})"
    if st.st_mode & 0o022:
        return (f"writable by group or others (mode {stat.S_IMODE(st.st_mode):03o}; "
                f"chmod go-w {path} if that is safe)")
    return None


def file_digest(path: Path) -> tuple[int, str]:
    """Size (bytes) and SHA-256 hex digest of a file."""
    h = hashlib.sha256()
    size = 0
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
            size += len(block)
    return size, h.hexdigest()


def record_path(so_path: Path) -> Path:
    """The integrity record of a library."""
    return so_path.with_suffix(".json")


def check_entry(so_path: Path) -> str | None:
    """None when ``so_path`` passes the integrity rule, else why not (one phrase);
    ``"missing"`` when there is no library."""
    if not os.path.lexists(so_path):
        return "missing"
    rec = record_path(so_path)
    try:
        bad = unsafe_reason(so_path) or (unsafe_reason(rec) if rec.exists() else None)
        if bad:
            return bad
        doc = json.loads(rec.read_text(encoding="utf-8"))
        size, digest = file_digest(so_path)
    except FileNotFoundError:
        return "no integrity record"
    except (OSError, ValueError) as err:
        return f"unreadable ({getattr(err, 'strerror', None) or err})"
    if not isinstance(doc, dict) or doc.get("format") != RECORD_FORMAT:
        return "integrity record of an unknown format"
    if doc.get("size") != size:
        return f"size {size} B, recorded {doc.get('size')} B"
    if doc.get("sha256") != digest:
        return "SHA-256 differs from the record"
    return None


def build_marker(host: str, pid: int) -> str:
    """The text of the marker file of the build folder of process ``pid`` on ``host``."""
    return f"pvtool build {host} {pid}\n"


def build_folder(path: Path) -> tuple[str, int] | None:
    """The host and process of ``path`` when it is one of pvtool's build folders: a
    real folder (not a symlink) named ``.build-HOST-PID-XXXX`` that holds the marker
    file naming the same host and process; else None."""
    m = BUILD_RE.match(path.name)
    if not m or path.is_symlink() or not path.is_dir():
        return None
    marker = path / BUILD_MARKER
    try:
        if marker.is_symlink() or not marker.is_file() or marker.stat().st_size > 256:
            return None
        text = marker.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None
    host, pid = m["host"], int(m["pid"])
    return (host, pid) if text == build_marker(host, pid) else None


def stale_build(path: Path) -> bool:
    """Whether ``path`` is a build folder (:func:`build_folder`) of a process of this
    host that is gone."""
    owner = build_folder(path)
    return owner is not None and owner[0] == socket.gethostname() \
        and not process_alive(owner[1])


def clean_stale(folder: Path) -> list[Path]:
    """Remove the build folders of processes of this host that are gone
    (:func:`stale_build`); return them. Nothing else in ``folder`` is touched."""
    try:
        entries = [Path(ent.path) for ent in os.scandir(folder)]
    except OSError:
        return []
    removed = []
    for path in entries:
        if stale_build(path):
            shutil.rmtree(path, ignore_errors=True)
            removed.append(path)
    return removed


@dataclass
class Store:
    """A usable cache folder; ``private`` for this process's temporary one."""

    folder: Path
    private: bool = False
    notices: list[str] = field(default_factory=list)

    def library(self, name: str, key: str) -> Path:
        """Final path of the library of function ``name`` with cache key ``key``."""
        return self.folder / f"{name}_{key}.so"

    def build_dir(self) -> Path:
        """A new build folder (mode 700) named after this host and process, with its
        marker file (:func:`build_folder`)."""
        host, pid = socket.gethostname(), os.getpid()
        path = Path(tempfile.mkdtemp(prefix=f"{BUILD_PREFIX}{host}-{pid}-", dir=self.folder))
        try:
            (path / BUILD_MARKER).write_text(build_marker(host, pid), encoding="utf-8")
        except OSError:
            shutil.rmtree(path, ignore_errors=True)
            raise
        return path

    def commit(self, built: Path, so_path: Path) -> None:
        """Move the complete library ``built`` (in a build folder of this store) to
        ``so_path`` and write its integrity record, each by ``os.replace``."""
        os.chmod(built, 0o700)
        size, digest = file_digest(built)
        tmp_rec = built.with_name("record.json")
        tmp_rec.write_text(json.dumps({"format": RECORD_FORMAT, "size": size,
                                       "sha256": digest}) + "\n", encoding="utf-8")
        os.chmod(tmp_rec, 0o600)
        os.replace(built, so_path)
        os.replace(tmp_rec, record_path(so_path))


#: Folders already opened by this process (path -> Store or None), and the private one.
_OPENED: dict[str, Store | None] = {}
_PRIVATE: list[Store] = []


def private_store() -> Store | None:
    """This process's private temporary cache (mode 700, removed at exit), or None
    when no temporary folder can be made."""
    if not _PRIVATE:
        try:
            folder = Path(tempfile.mkdtemp(prefix="pvtool-cache-"))
        except OSError:
            return None
        atexit.register(shutil.rmtree, folder, True)
        _PRIVATE.append(Store(folder, private=True))
    return _PRIVATE[0]


def _usable(folder: Path, writable: bool) -> str | None:
    """None when ``folder`` can serve as the cache (created mode 700 if missing), else
    why not."""
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        bad = unsafe_reason(folder)
    except OSError as err:
        return f"cannot be created ({err.strerror or err})"
    if bad:
        return bad
    if writable and not os.access(folder, os.W_OK | os.X_OK):
        return "not writable"
    return None


def fallback(folder: Path, reason: str) -> Store | None:
    """The private store, with a notice that ``folder`` is not used and why."""
    store = private_store()
    what = ("compiling into a private temporary cache" if store is not None
            else "running the simulation uncompiled (slower)")
    log.warning("compile cache %s %s: %s", folder, reason, what)
    return store


def open_store(folder: Path | None = None) -> Store | None:
    """The store to use for ``folder`` (default :func:`cache_dir`): that folder when it
    is safe, else the private one with a notice (once per process), None when neither
    can be used. Stale build folders are removed on the first use."""
    folder = cache_dir() if folder is None else Path(folder)
    k = str(folder)
    if k not in _OPENED:
        reason = _usable(folder, writable=False)
        if reason is None:
            clean_stale(folder)
            _OPENED[k] = Store(folder)
        else:
            _OPENED[k] = fallback(folder, reason)
    return _OPENED[k]


def forget() -> None:
    """Forget the folders this process opened (tests and ``pvtool cache clear``)."""
    _OPENED.clear()


@dataclass(frozen=True)
class CacheContents:
    """What a cache folder holds: its libraries (path, size in bytes, None or why it
    fails the integrity rule), build folders (path, whether its process is gone) and
    why the folder itself is not used (None: it is)."""

    folder: Path
    libraries: tuple[tuple[Path, int, str | None], ...]
    builds: tuple[tuple[Path, bool], ...]
    unsafe: str | None


def contents(folder: Path | None = None) -> CacheContents:
    """The libraries and build folders of ``folder`` (default :func:`cache_dir`); empty
    when the folder does not exist."""
    folder = cache_dir() if folder is None else Path(folder)
    if not folder.is_dir():
        return CacheContents(folder, (), (), None if not folder.exists() else "not a folder")
    libs, builds = [], []
    for p in sorted(folder.iterdir()):
        m = ENTRY_RE.match(p.name)
        if m and m["ext"] == "so":
            libs.append((p, p.lstat().st_size, check_entry(p)))
        if build_folder(p) is not None:
            builds.append((p, stale_build(p)))
    return CacheContents(folder, tuple(libs), tuple(builds), unsafe_reason(folder))


def clear(folder: Path | None = None) -> tuple[int, int]:
    """Remove the libraries, their records and the build folders of processes that are
    gone from ``folder`` (default :func:`cache_dir`); other files are left alone.
    Returns how many entries and bytes were removed."""
    c = contents(folder)
    n = size = 0
    for p, sz, _ in c.libraries:
        for q in (p, record_path(p)):
            if os.path.lexists(q):
                size += q.lstat().st_size if q != p else sz
                q.unlink()
                n += 1
    for p in c.folder.glob("*.json") if c.folder.is_dir() else ():
        if ENTRY_RE.match(p.name):  # records whose library is gone
            size += p.stat().st_size
            p.unlink()
            n += 1
    for p, stale in c.builds:
        if stale and stale_build(p):  # checked again just before
            shutil.rmtree(p, ignore_errors=True)
            n += 1
    forget()
    return n, size
