"""One BLAS thread for the identification, whatever the machine's cores.

The identification's matrix products are small (ten-odd regressor rows over the samples),
and BLAS threads gain little on them; with the leave-one-log-out folds running in worker
processes beside the main fit (:mod:`~pvtool.identify.evaluation.crossval`), each
process's threads would compete for the same cores, and OpenBLAS's waiting threads spin:
on 2 cores a fit took twice as long. A threaded product also sums in an order that
depends on the thread count, so the last digits of the results depended on the
machine's cores. threadpoolctl (the scikit-learn maintainers' library for this) finds
every BLAS the process has loaded (numpy's and scipy's OpenBLAS, or MKL, BLIS) and sets
and restores their thread counts.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy  # noqa: F401  (loads numpy's BLAS, so that threadpoolctl sees it)
import scipy.linalg  # noqa: F401  (and scipy's)
from threadpoolctl import threadpool_limits


def set_single_blas_thread() -> None:
    """Set every BLAS this process loaded to one thread for good (worker processes)."""
    threadpool_limits(limits=1, user_api="blas")


@contextmanager
def single_blas_thread() -> Iterator[None]:
    """Run the body with one BLAS thread (module docstring); the counts are restored on
    leaving."""
    with threadpool_limits(limits=1, user_api="blas"):
        yield
