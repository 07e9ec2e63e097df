"""What the binary readers share: the file as a message source, reading its bytes'
errors as one line, and the channel values as float vectors."""

from __future__ import annotations

import gc
import logging
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from pvtool.identify.readers.source import Source, read_bytes


class BinarySource(Source):
    """A binary log file for the messages: its channels stand for the header."""

    def __init__(self, path: Path, what: str) -> None:
        super().__init__(path)
        self.what = what
        self.header = "channels"


def check_readable(src: BinarySource) -> None:
    """The one-line errors of a file that cannot be opened (missing, a directory, not a
    regular file, no read permission, under a regular file) or is empty, before a library
    tries."""
    if not read_bytes(src, 1):
        raise src.error(None, None, f"empty file (expected a {src.what} file)")


def library_error(src: BinarySource, err: BaseException) -> Exception:
    """The one-line error of a library that could not read the file."""
    text = str(err).strip() or type(err).__name__
    return src.error(None, None, f"cannot read the {src.what} file (truncated or not "
                     f"{src.what}?): {text}")


@contextmanager
def quiet_library(logger: str) -> Iterator[list[str]]:
    """Collect the warnings a library logs on ``logger`` (instead of printing them) and
    silence the exceptions its destructors raise on a half-read file (asammdf's on a
    truncated file): the reader turns what matters into its one-line message."""
    caught: list[str] = []

    class _Collect(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            caught.append(record.getMessage())

    names = [logger] + [n for n in logging.root.manager.loggerDict
                        if n.startswith(logger + ".")]
    saved = {}
    for name in names:  # npTDMS gives each of its loggers its own stream handler
        log = logging.getLogger(name)
        saved[name] = (log.handlers[:], log.propagate)
        log.handlers, log.propagate = [_Collect(level=logging.WARNING)], False
    hook = sys.unraisablehook
    sys.unraisablehook = lambda _unraisable: None
    try:
        yield caught
    finally:
        gc.collect()  # half-built objects of a failed read go now, with the hook silenced
        sys.unraisablehook = hook
        for name, (handlers, propagate) in saved.items():
            log = logging.getLogger(name)
            log.handlers, log.propagate = handlers, propagate


def vector(values: object) -> np.ndarray | None:
    """``values`` as a 1-D array when it is a vector (N, 1xN, Nx1) of numbers or of text;
    None otherwise (scalars, matrices, structs)."""
    arr = np.asarray(values)
    if arr.ndim == 2 and 1 in arr.shape:
        arr = arr.reshape(-1)
    if arr.ndim != 1 or arr.size < 2 or arr.dtype.kind not in "fiubUSO":
        return None
    return arr
