"""Safe output writing: write to a temporary name in the target folder, then rename."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from pvtool.errors import InputError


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
    target = Path(target)
    if target.exists() and not force:
        raise InputError(f"{target}: output exists; pass --force to replace it")
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; outputs get the usual mode
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.replace(tmp_path, target)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def write_text_atomic(target: str | os.PathLike, text: str, *, force: bool = True) -> None:
    """Write ``text`` to ``target`` through a temporary file and a rename."""
    with atomic_path(target, force=force) as tmp:
        tmp.write_text(text, encoding="utf-8")
