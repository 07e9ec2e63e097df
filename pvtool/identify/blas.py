"""One BLAS thread for the identification, whatever the machine's cores.

The identification's matrix products are small (ten-odd regressor rows over the samples),
and OpenBLAS's threads gain little on them; with the leave-one-log-out folds running in
worker processes beside the main fit (:mod:`~pvtool.identify.evaluation.crossval`), each
process's threads would compete for the same cores, and OpenBLAS's waiting threads spin:
on 2 cores a fit took twice as long. A threaded product also sums in an order that
depends on the thread count, so the last digits of the results depended on the
machine's cores. :func:`single_blas_thread` sets every OpenBLAS this process has loaded
(numpy's and scipy's, found in ``/proc/self/maps``) to one thread, and restores the
count on leaving. Where no OpenBLAS is found (another BLAS, another system) it does
nothing.
"""

from __future__ import annotations

import ctypes
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

#: (set, get) function names of the OpenBLAS builds numpy's and scipy's wheels bundle.
_NAMES = (("scipy_openblas_set_num_threads64_", "scipy_openblas_get_num_threads64_"),
          ("scipy_openblas_set_num_threads", "scipy_openblas_get_num_threads"),
          ("openblas_set_num_threads64_", "openblas_get_num_threads64_"),
          ("openblas_set_num_threads", "openblas_get_num_threads"))


def _loaded_openblas() -> list[tuple[ctypes._CFuncPtr, ctypes._CFuncPtr]]:
    """The (set, get) thread functions of every OpenBLAS library this process loaded."""
    import numpy  # noqa: F401  (loads numpy's OpenBLAS)
    import scipy.linalg  # noqa: F401  (and scipy's)

    try:
        maps = Path("/proc/self/maps").read_text()
    except OSError:
        return []
    paths = sorted({line.split(None, 5)[-1] for line in maps.splitlines()
                    if "openblas" in line.lower() and len(line.split(None, 5)) == 6})
    found = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for set_name, get_name in _NAMES:
            if hasattr(lib, set_name) and hasattr(lib, get_name):
                found.append((getattr(lib, set_name), getattr(lib, get_name)))
                break
    return found


def set_single_blas_thread() -> None:
    """Set every OpenBLAS this process loaded to one thread for good (worker processes)."""
    for set_threads, _get in _loaded_openblas():
        set_threads(1)


@contextmanager
def single_blas_thread() -> Iterator[None]:
    """Run the body with one OpenBLAS thread (module docstring)."""
    libs = _loaded_openblas()
    before = [int(get()) for _set, get in libs]
    for set_threads, _get in libs:
        set_threads(1)
    try:
        yield
    finally:
        for (set_threads, _get), n in zip(libs, before, strict=True):
            set_threads(n)
