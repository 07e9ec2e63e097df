"""What the command line checks and maps around a command (:mod:`pvtool.cli`): the
environment it runs in, the warnings it shows, and the failures that reach its catch-all.

A failure that no check turned into a :class:`~pvtool.errors.PvtoolError` is still
mapped by what it says about the inputs: a ``RecursionError`` is an input nested too
deeply (exit 2), a ``MemoryError`` a run larger than the machine (exit 1), an
``OSError`` naming a path that does not exist, cannot be read or written, loops or has
too long a name is that path's fault (exit 2). Anything else is an internal error
(exit 1), shown in full with ``--debug``.
"""

from __future__ import annotations

import errno
import os
import traceback
import warnings

import typer

from pvtool.errors import InputError

#: errno values of an ``OSError`` that the path it names is at fault for.
PATH_ERRNOS = (errno.ENOENT, errno.ENOTDIR, errno.EISDIR, errno.EACCES, errno.EPERM,
               errno.EROFS, errno.ELOOP, errno.ENAMETOOLONG, errno.ENXIO, errno.ENODEV)


def check_environment() -> None:
    """Refuse an environment the run cannot use: ``SOURCE_DATE_EPOCH`` (reproducible
    builds) must be a whole number of seconds since 1970 when set; numpy and scipy
    read it on import and fail on anything else. An empty one counts as unset."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if epoch is None:
        return
    if not epoch.strip():
        del os.environ["SOURCE_DATE_EPOCH"]
        return
    if not epoch.strip().isdigit():
        raise InputError(f"SOURCE_DATE_EPOCH = {epoch!r} is not a whole number of seconds "
                         "since 1970-01-01; set it to one (e.g. $(date +%s)) or unset it")


def quiet_warnings(debug: bool) -> None:
    """Keep Python's RuntimeWarnings (numpy's overflow or invalid value in a
    computation) off stderr: a run reports its outcome in one line, and a non-finite
    figure is refused where it is made. ``--debug`` shows them."""
    if not debug:
        warnings.simplefilter("ignore", RuntimeWarning)
        # worker processes (a sweep's, Dask's) start Python afresh: tell them too
        given = os.environ.get("PYTHONWARNINGS", "")
        if "RuntimeWarning" not in given:
            os.environ["PYTHONWARNINGS"] = ",".join(
                filter(None, [given, "ignore::RuntimeWarning"]))


def internal(err: BaseException, debug: bool) -> typer.Exit:
    """Print a failure that reached the catch-all (module docstring) in one line, or
    its traceback too with ``debug``; the exit to raise."""
    if debug:
        traceback.print_exception(err)
    if isinstance(err, RecursionError):
        typer.echo("error: an input is nested too deeply to read (thousands of levels); "
                   "check the input files", err=True)
        return typer.Exit(2)
    if isinstance(err, MemoryError):
        typer.echo(f"error: out of memory ({err or 'MemoryError'}); the run needs more "
                   "memory than this machine gives it: check the run's length and sizes",
                   err=True)
        return typer.Exit(1)
    if isinstance(err, OSError) and err.errno in PATH_ERRNOS and err.filename:
        typer.echo(f"error: {err.filename}: {err.strerror or err}", err=True)
        return typer.Exit(2)
    typer.echo(f"internal error: {type(err).__name__}: {err} (rerun with --debug)", err=True)
    return typer.Exit(1)
