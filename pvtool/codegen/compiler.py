"""Running the C compiler as a child that dies with pvtool.

The compiler runs in its own process group. It is killed with SIGKILL when pvtool dies
(``PR_SET_PDEATHSIG``, Linux), and a watchdog (``sh``, reading a pipe only pvtool
holds) kills the whole group, the compiler's own children (``cc1``, ``as``, ``ld``)
included, when that pipe closes without a word: pvtool was killed, even by SIGKILL.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
from pathlib import Path

#: ``prctl`` option: signal sent to this process when its parent dies (Linux).
PR_SET_PDEATHSIG = 1
#: The watchdog: read one line; anything but "done" (EOF: pvtool is gone) kills the group.
WATCHDOG = 'read x; [ "$x" = done ] || kill -9 -"$1" 2>/dev/null'


def _die_with_parent() -> None:
    """In the child before exec: SIGKILL when the parent dies (no-op off Linux)."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):
        pass


def run_compiler(cmd: list[str], cwd: Path) -> tuple[int, str]:
    """Run ``cmd`` in ``cwd``; return its exit code and standard error.

    The compiler and all its children are killed when pvtool dies or is interrupted
    (see the module docstring).
    """
    proc = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=_die_with_parent)
    try:
        watch = subprocess.Popen(["/bin/sh", "-c", WATCHDOG, "sh", str(proc.pid)],
                                 stdin=subprocess.PIPE, start_new_session=True)
    except OSError:
        watch = None
    try:
        _, err = proc.communicate()
    except BaseException:
        _kill_group(proc.pid)
        proc.wait()
        raise
    finally:
        if watch is not None:
            assert watch.stdin is not None
            try:
                watch.stdin.write(b"done\n")
                watch.stdin.close()
            except OSError:
                pass
            watch.wait()
    return proc.returncode, err or ""


def _kill_group(pgid: int) -> None:
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
