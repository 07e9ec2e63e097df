"""Progress reporting: what the library calls, and the terminal drawing the CLI uses.

Long-running library functions take ``progress: Progress | None``, a callable
``progress(label)`` called after each step. Commands (:mod:`pvtool.commands`) take a
:data:`ProgressFactory`, ``factory(total, title)``, a context manager that yields such a
callable; :func:`silent` draws nothing and :func:`terminal` (used by :mod:`pvtool.cli`)
draws a rich progress bar on a terminal or writes one line per step to stderr when stderr
is not a terminal (a log file, CI).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from pvtool import interrupt

#: Called with a label after each step of a long computation.
ProgressCallback = Callable[[str], None]
#: ``factory(total, title)``: a context manager yielding a :data:`ProgressCallback`.
ProgressFactory = Callable[[int, str], AbstractContextManager[ProgressCallback]]


@contextmanager
def silent(total: int, title: str) -> Iterator[ProgressCallback]:
    """A :data:`ProgressFactory` that reports nothing."""
    yield lambda label: None


@contextmanager
def _bar(total: int, title: str) -> Iterator[ProgressCallback]:
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[label]}"), TimeElapsedColumn(),
                  console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task(title, total=total, label="")

        def advance(label: str) -> None:
            bar.update(task, advance=1, label=label)

        yield advance


@contextmanager
def _lines(total: int, title: str) -> Iterator[ProgressCallback]:
    t0 = time.perf_counter()

    def line(label: str) -> None:
        print(f"{title}: {label} ({time.perf_counter() - t0:.1f} s)", file=sys.stderr,
              flush=True)

    yield line


def _interruptible(factory: ProgressFactory) -> ProgressFactory:
    """``factory`` whose steps first raise a SIGINT or SIGTERM that was received
    (:func:`pvtool.interrupt.check`): the command stops after the step under way."""
    @contextmanager
    def checked(total: int, title: str) -> Iterator[ProgressCallback]:
        with factory(total, title) as advance:
            def step(label: str) -> None:
                interrupt.check()
                advance(label)

            yield step

    return checked


def terminal(quiet: bool, *, lines: bool = True) -> ProgressFactory:
    """The CLI's :data:`ProgressFactory`: nothing with ``quiet``; a bar when stderr is a
    terminal; otherwise one line per step on stderr (``lines``) or nothing. Each step
    first raises a SIGINT or SIGTERM that was received."""
    if quiet:
        return _interruptible(silent)
    if sys.stderr.isatty():
        return _interruptible(_bar)
    return _interruptible(_lines if lines else silent)
