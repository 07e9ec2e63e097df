"""Helpers of pvtool's command line (:mod:`pvtool.cli`): the eager options ``--version``
and ``--print-...`` (they print a settings file of defaults and exit before the command
runs), the command group that takes the global flags after the subcommand too, and the
options and printing shared by the commands."""

from __future__ import annotations

import importlib
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from functools import wraps
from typing import Any

import typer
from typer.core import TyperGroup

from pvtool import __version__
from pvtool.cliguard import check_environment, internal, quiet_warnings
from pvtool.commands import Output
from pvtool.errors import PvtoolError
from pvtool.fileio import NO_SPACE


def show_version(value: bool) -> None:
    """The callback of ``--version``."""
    if value:
        typer.echo(f"pvtool {__version__}")
        raise typer.Exit()


def print_defaults(module: str) -> Callable[[bool], None]:
    """The callback of an eager ``--print-...`` option: print the settings file of the
    defaults of ``module`` (its ``default_toml()``, imported only then) and exit."""
    def callback(value: bool) -> None:
        if value:
            typer.echo(importlib.import_module(module).default_toml(), nl=False)
            raise typer.Exit()
    return callback


#: The global flags of ``pvtool`` that are accepted after the subcommand too.
GLOBAL_FLAGS = ("-q", "--quiet", "--debug")


class GlobalFlagsGroup(TyperGroup):
    """pvtool's command group: ``-q``/``--quiet`` and ``--debug`` anywhere before a
    ``--`` are global flags (``pvtool identify LOG -q`` as ``pvtool -q identify LOG``)."""

    def parse_args(self, ctx: typer.Context, args: list[str]) -> list[str]:
        end = args.index("--") if "--" in args else len(args)
        flags = [a for a in args[:end] if a in GLOBAL_FLAGS]
        rest = [a for a in args[:end] if a not in GLOBAL_FLAGS] + args[end:]
        return super().parse_args(ctx, flags + rest)


@dataclass(frozen=True)
class CliState:
    """Global options, kept in typer's context object (``ctx.obj``)."""

    debug: bool = False
    quiet: bool = False


def state(ctx: typer.Context | None) -> CliState:
    """The global options of the command being run (children see their parent's)."""
    obj = ctx.obj if ctx is not None else None
    return obj if isinstance(obj, CliState) else CliState()


def printer(ctx: typer.Context) -> Callable[[Output], None]:
    """Printing of a command's text: notices on stderr (unless --quiet), lines on stdout."""
    quiet = state(ctx).quiet

    def emit(out: Output) -> None:
        if not quiet:
            for note in out.notices:
                typer.echo(f"note: {note}", err=True)
        for line in out.lines:
            typer.echo(line, err=out.data is not None)  # stdout carries the data then
        if out.data is not None:
            typer.echo(out.data, nl=False)

    return emit


def print_output(ctx: typer.Context, out: Output) -> None:
    """Print a command's text (see :func:`printer`)."""
    printer(ctx)(out)


def guarded(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Map pvtool errors to one-line messages and exit codes (2 input, 1 numerical)."""

    @wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        debug = state(kwargs.get("ctx")).debug
        try:
            check_environment()
            quiet_warnings(debug)
            return fn(*args, **kwargs)
        except typer.Exit:
            raise
        except PvtoolError as err:
            if debug:
                traceback.print_exc()
            typer.echo(f"error: {err}", err=True)
            raise typer.Exit(err.exit_code) from None
        except KeyboardInterrupt:
            typer.echo("interrupted", err=True)
            raise typer.Exit(130) from None
        except OSError as err:
            if err.errno not in NO_SPACE:
                raise internal(err, debug) from None
            if debug:
                traceback.print_exc()
            typer.echo(f"error: no space left writing {err.filename or 'an output'}", err=True)
            raise typer.Exit(1) from None
        except Exception as err:  # internal failure: short message unless --debug
            raise internal(err, debug) from None

    return wrapper

