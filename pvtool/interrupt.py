"""SIGINT and SIGTERM end a command the same way: ``kill PID`` (a batch system's or a
container's stop) as Ctrl-C, with the same cleanup of the temporary outputs, the same
message and the same exit code (130), instead of dying where it stands.

The handler raises ``KeyboardInterrupt`` and remembers the signal. The exception can be
lost when it is raised inside Python code that C++ calls back (CasADi's conversions
catch everything there while building a graph); :func:`check` raises it again, and is
called after each progress step and before outputs are committed
(:func:`pvtool.fileio.output_set`), so an interrupted command never commits its
outputs and stops at the latest after the step under way.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from types import FrameType

#: The signal received since the handler was installed (0: none).
_received = [0]


def _handler(signum: int, frame: FrameType | None) -> None:
    _received[0] = signum
    raise KeyboardInterrupt


def check() -> None:
    """Raise ``KeyboardInterrupt`` when SIGINT or SIGTERM was received (see the module
    docstring); nothing otherwise, and nothing when the handler is not installed."""
    if _received[0]:
        raise KeyboardInterrupt


def _no_restore() -> None:
    """Nothing to restore (the handler was not installed)."""


def sigterm_as_interrupt() -> Callable[[], None]:
    """Install the handler of SIGINT and SIGTERM (module docstring) in the main thread,
    except where a signal is ignored; return the function that restores the previous
    handlers. Outside the main thread (where handlers cannot be set) nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        return _no_restore
    _received[0] = 0
    previous = {s: signal.signal(s, _handler) for s in (signal.SIGINT, signal.SIGTERM)
                if signal.getsignal(s) is not signal.SIG_IGN}  # e.g. nohup: left ignored

    def restore() -> None:
        for s, h in previous.items():
            signal.signal(s, h)
        _received[0] = 0

    return restore
