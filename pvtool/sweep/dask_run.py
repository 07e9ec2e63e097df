"""The sweep's tasks on a Dask distributed cluster (optional extra ``pvtool[dask]``).

``local`` starts a :class:`distributed.LocalCluster` of worker processes on this machine;
``tcp://host:8786`` connects to a running scheduler (its workers need pvtool installed,
and compile the engine once per worker process into their own cache). Each chunk is one
Dask task with a key naming the sweep and the chunk; a worker lost mid-task has its tasks
rescheduled on the others by the scheduler, and since each chunk's result is written
once, under its chunk number, no run is lost or counted twice; a warning names the lost
worker and the chunks redone (:func:`report_lost_workers`).
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager

from pvtool.errors import InputError
from pvtool.sweep.run import ChunkResult, ChunkTask, Executor, StartingExecutor, run_chunk

log = logging.getLogger("pvtool.sweep")

#: Install line named when dask.distributed is missing.
DASK_EXTRA = "pip install 'pvtool[dask]'"

#: Dask settings of a ``local`` cluster's processes (its nannies pass them on to the
#: workers): no statistical profiler (for the dashboard's profile page, it samples the
#: task's thread every 10 ms) and the event loops' tick, which only watches for blocked
#: loops, every second instead of every 20 ms: both cost CPU the runs need, and the
#: workers share this machine's cores (dask/distributed#2156). A remote cluster keeps
#: its own configuration.
LOCAL_CONFIG = {"distributed.worker.profile.enabled": False,
                "distributed.admin.tick.interval": "1s"}
#: The variable Dask's nannies set for their workers that ``local`` leaves out: glibc
#: then hands freed memory back to the OS above 64 KiB, and a run's arrays fault their
#: pages in again (measured: the engine 20 % slower in one process with it).
MALLOC_TRIM = "MALLOC_TRIM_THRESHOLD_"


def local_config() -> dict:
    """:data:`LOCAL_CONFIG`, and the nannies' worker environment of the current Dask
    configuration without :data:`MALLOC_TRIM` (the thread limits kept)."""
    import dask

    env = dask.config.get("distributed.nanny.pre-spawn-environ", default={}) or {}
    return {**LOCAL_CONFIG, "distributed.nanny.pre-spawn-environ":
            {k: v for k, v in env.items() if k != MALLOC_TRIM}}


def _distributed():
    try:
        import distributed
    except ImportError:
        raise InputError(f"--scheduler needs dask.distributed: {DASK_EXTRA}") from None
    return distributed


#: Seconds to wait for the scheduler's port to answer (a TCP connect): a host on the
#: network answers in milliseconds, and a refused or unreachable port is then reported
#: at once, not after the client's 30 s of retries.
CONNECT_TIMEOUT = 3.0
#: The Dask scheduler's port when the address names none.
DEFAULT_PORT = 8786


def check_scheduler(address: str) -> None:
    """Refuse a ``--scheduler`` that is neither ``local`` nor a ``tcp://`` / ``tls://``
    address, dask.distributed missing, or an address whose port does not answer within
    :data:`CONNECT_TIMEOUT` (``InputError``)."""
    if address != "local" and not address.startswith(("tcp://", "tls://")):
        raise InputError(f"--scheduler {address}: give 'local' or an address like "
                         "tcp://host:8786")
    _distributed()
    if address != "local":
        _check_reachable(address)


def _check_reachable(address: str) -> None:
    """Refuse a scheduler address whose port refuses or does not answer a TCP connect."""
    import socket
    from urllib.parse import urlsplit

    try:
        parts = urlsplit(address)
        host, port = parts.hostname, parts.port or DEFAULT_PORT
    except ValueError as err:
        raise InputError(f"--scheduler {address}: not an address ({err})") from None
    if not host:
        raise InputError(f"--scheduler {address}: no host; give tcp://host:8786")
    try:
        socket.create_connection((host, port), timeout=CONNECT_TIMEOUT).close()
    except OSError as err:
        raise InputError(f"--scheduler {address}: cannot connect to {host}:{port} "
                         f"({err.strerror or err}); is the scheduler running?") from None


def local_cluster(workers: int):
    """A :class:`distributed.LocalCluster` of ``workers`` single-threaded processes on
    this host, with :func:`local_config` (a context manager)."""
    import dask

    distributed = _distributed()
    # on this host only; the dashboard on a free port (None does not disable it:
    # dask/distributed#8136); the workers' logs silenced below CRITICAL: at shutdown a
    # worker's last heartbeat may meet the closed scheduler and log a traceback
    # (dask/distributed#7192), and a failing run is a row of the results, not a log line
    with dask.config.set(local_config()):
        return distributed.LocalCluster(
            n_workers=max(workers, 1), threads_per_worker=1, processes=True,
            host="127.0.0.1", dashboard_address="127.0.0.1:0",
            silence_logs=logging.CRITICAL)


class DaskExecutor(StartingExecutor):
    """Run the tasks on the Dask scheduler at ``address`` (``local``: a LocalCluster of
    ``workers`` single-threaded processes); ``tag`` makes the task keys unique to the
    sweep.

    Within :meth:`started` the cluster starts (or the client connects) ahead of the
    call, while the main process warms the engines, as the local workers do
    (:class:`~pvtool.sweep.run.ProcessExecutor`); without it the call connects itself.
    """

    def __init__(self, address: str, workers: int, tag: str) -> None:
        self._distributed = _distributed()
        self.address, self.workers, self.tag = address, workers, tag
        self._client = None

    @contextmanager
    def started(self, tasks: int | None = None) -> Iterator[None]:
        """Start the local cluster (at most ``tasks`` workers) or connect to the
        scheduler now; close on leaving."""
        distributed = self._distributed
        # distributed logs every start and connection at INFO; pvtool prints warnings only
        logging.getLogger("distributed").setLevel(logging.WARNING)
        with ExitStack() as stack:
            if self.address == "local":
                n = self.workers if tasks is None else max(1, min(self.workers, tasks))
                cluster = stack.enter_context(local_cluster(n))
                client = stack.enter_context(distributed.Client(cluster))
            else:
                try:
                    client = stack.enter_context(distributed.Client(self.address,
                                                                    timeout=30))
                except OSError as err:
                    raise InputError(f"--scheduler {self.address}: cannot connect "
                                     f"({err})") from None
                except Exception as err:  # noqa: BLE001 - e.g. a MemoryError decoding
                    # the first bytes of a server that is no Dask scheduler as a length
                    raise InputError(f"--scheduler {self.address}: no Dask scheduler "
                                     f"answers there ({type(err).__name__}); check the "
                                     "address and port") from None
            self._client = client
            try:
                yield
            finally:
                self._client = None

    @property
    def running(self) -> bool:
        return self._client is not None

    def _results(self, tasks: tuple[ChunkTask, ...]) -> Iterator[ChunkResult]:
        client = self._client
        keys = {f"pvtool-sweep-{self.tag}-{t.index}": t.index for t in tasks}
        futures = [client.submit(run_chunk, t, key=k, pure=False)
                   for k, t in zip(keys, tasks, strict=True)]
        seen: set = set()
        try:
            for fut in self._distributed.as_completed(futures):
                report_lost_workers(client, keys, seen)
                yield fut.result()
        finally:
            report_lost_workers(client, keys, seen)
            client.cancel(futures)


def report_lost_workers(client, keys: dict[str, int], seen: set) -> None:
    """Log a warning for each worker the scheduler removed (its ``remove-worker`` events,
    those in ``seen`` already told) with the chunks among ``keys`` (task key -> chunk)
    that were on it and are run again on the other workers."""
    try:
        events = client.get_events("all")
    except Exception:  # the scheduler gone at shutdown: nothing more to tell
        return
    for stamp, msg in events:
        if not isinstance(msg, dict) or msg.get("action") != "remove-worker" \
                or (stamp, msg.get("worker")) in seen:
            continue
        seen.add((stamp, msg.get("worker")))
        lost = sorted(keys[k] for k in (*msg.get("processing-tasks", ()),
                                        *msg.get("lost-computed-tasks", ())) if k in keys)
        if lost or not msg.get("expected", False):
            redone = (f"chunks {', '.join(map(str, lost))} redone on the other workers "
                      "(each chunk's result is written once)" if lost
                      else "none of this sweep's chunks was on it")
            log.warning("dask worker %s lost: %s", msg.get("worker"), redone)


def dask_executor(address: str, workers: int, tag: str) -> Executor:
    """Run the tasks on the Dask scheduler at ``address`` (:class:`DaskExecutor`)."""
    return DaskExecutor(address, workers, tag)
