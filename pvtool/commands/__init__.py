"""What each ``pvtool`` command does, apart from parsing its command line.

One module per command (:mod:`~pvtool.commands.identify`, :mod:`~pvtool.commands.synth`,
:mod:`~pvtool.commands.sweep`, :mod:`~pvtool.commands.columns`,
:mod:`~pvtool.commands.simulate`, :mod:`~pvtool.commands.report`,
:mod:`~pvtool.commands.demo`). Each takes typed arguments (an options dataclass), checks
its inputs and outputs before any work, writes its outputs atomically, and returns a
result object whose :class:`Output` holds the lines to print (``lines`` for stdout,
``notices`` for stderr). Nothing here prints: :mod:`pvtool.cli` parses, prints and maps
exceptions to exit codes. Progress is reported through a ``progress`` factory
(:data:`pvtool.progress.ProgressFactory`) that the caller supplies.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Output:
    """Text a command produced: ``lines`` for standard output, ``notices`` (without the
    ``note: `` prefix) for standard error; ``data``: an output written to standard
    output (``--out -``), as is; the ``lines`` then go to standard error."""

    lines: list[str] = field(default_factory=list)
    notices: list[str] = field(default_factory=list)
    data: str | None = None

    def extend(self, other: Output) -> None:
        """Append another command's text."""
        self.lines += other.lines
        self.notices += other.notices
