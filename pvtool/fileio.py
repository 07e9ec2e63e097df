"""Safe output writing: write to a temporary name in the target folder, then rename."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator, Sequence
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


def _same(a: Path, b: Path) -> bool:
    try:
        return Path(a).resolve() == Path(b).resolve()
    except OSError:
        return False


def check_outputs(outputs: Sequence[Path], inputs: Sequence[Path | None], force: bool) -> None:
    """Refuse, before anything is written, an output that is an input, the same output
    given twice, an output that is a directory, or an existing output without ``force``.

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
        if out.is_dir():
            raise InputError(f"{out}: is a directory, expected a file name")
        if out.exists() and not force:
            raise InputError(f"{out}: output exists; pass --force to replace it")
