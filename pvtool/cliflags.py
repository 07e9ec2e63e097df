"""The eager options of pvtool's command line (:mod:`pvtool.cli`): ``--version`` and the
``--print-...`` options that print a settings file of defaults; each prints and exits
before the command runs."""

from __future__ import annotations

import importlib
from collections.abc import Callable

import typer

from pvtool import __version__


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
