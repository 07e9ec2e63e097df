"""Worker processes end with the sweep that started them, however it ends.

A sweep killed with SIGKILL (an out-of-memory killer, a batch system's hard stop) runs no
cleanup, and its workers went on with their chunks, and the multiprocessing resource
tracker with them, for minutes, their results written nowhere. Each worker now calls
:func:`die_with_parent` first (the pool's initializer): on Linux the kernel sends it
SIGKILL when its parent ends (``prctl(PR_SET_PDEATHSIG)``, through ctypes); everywhere a
daemon thread checks every :data:`WATCH_S` seconds that its parent is still the one that
started it, and ends the worker when not. Once the workers are gone the resource tracker
sees its pipe close and ends too.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time

#: ``PR_SET_PDEATHSIG`` of ``<linux/prctl.h>``.
PR_SET_PDEATHSIG = 1
#: How often the watch thread checks the parent, s.
WATCH_S = 0.5


def _pdeathsig() -> bool:
    """Ask the Linux kernel for SIGKILL when the parent ends; whether it took."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch(parent: int) -> None:
    while True:
        time.sleep(WATCH_S)
        if os.getppid() != parent:
            os._exit(1)


def die_with_parent(parent: int) -> None:
    """End this process when its parent, the process ``parent``, ends (module
    docstring); at once when it has already ended."""
    _pdeathsig()
    if os.getppid() != parent:  # it ended before the kernel was asked
        os._exit(1)
    threading.Thread(target=_watch, args=(parent,), name="pvtool-parent-watch",
                     daemon=True).start()
