"""The Dask path: a LocalCluster gives the local path's results, even with a worker killed
mid-sweep: no run lost, none counted twice (its tasks are rescheduled). One sweep, since
starting the workers (each builds the engine once) is most of the cost."""

from __future__ import annotations

import os
import signal

import pytest
from sweepcase import RIG, TINY_SPEC, write_spec

from pvtool.model.rigfile import load_rig
from pvtool.sweep.dask_run import LOCAL_CONFIG, MALLOC_TRIM, dask_executor, local_cluster
from pvtool.sweep.design import make_design
from pvtool.sweep.driver import SweepJob, execute
from pvtool.sweep.results import read_table
from pvtool.sweep.run import inline_executor, make_tasks, run_chunk, started
from pvtool.sweep.spec import load_spec

distributed = pytest.importorskip("distributed")

#: The tiny spec in chunks of 2 runs: 10 tasks, so that a worker dies with work left.
SPEC = TINY_SPEC.replace("chunk = 4", "chunk = 2")


@pytest.fixture(scope="module")
def cluster():
    with local_cluster(2) as c:
        yield c


def test_local_cluster_workers_have_its_settings(cluster):
    """The settings of LOCAL_CONFIG reach the worker processes (through their nannies),
    their environment has Dask's thread limits but not its malloc trim threshold, and
    the host's own configuration is left as it was."""
    import dask

    def worker_side():
        return ({k: dask.config.get(k) for k in LOCAL_CONFIG},
                {k: os.environ.get(k) for k in (MALLOC_TRIM, "OMP_NUM_THREADS")})

    with distributed.Client(cluster) as c:
        seen = c.run(worker_side)
    assert len(seen) == 2
    assert all(cfg == LOCAL_CONFIG and env == {MALLOC_TRIM: None, "OMP_NUM_THREADS": "1"}
               for cfg, env in seen.values())
    assert dask.config.get("distributed.worker.profile.enabled") is True
    assert MALLOC_TRIM in dask.config.get("distributed.nanny.pre-spawn-environ")


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    """The sweep on the local (in-process) path: (spec, model, its folder)."""
    folder = tmp_path_factory.mktemp("dask")
    spec = load_spec(write_spec(folder, SPEC))
    model = load_rig(RIG)
    execute(SweepJob(spec=spec, model=model, model_path=RIG, out=folder / "local"),
            inline_executor)
    return spec, model, folder


def test_local_cluster_equals_local_path_with_a_worker_killed(cluster, local, caplog):
    """One sweep on a 2-worker LocalCluster (through its tcp:// address), one worker
    killed (SIGKILL) after the first chunk: every run once, the local path's bytes, and
    a warning that the worker was lost and which chunks were redone."""
    spec, model, folder = local
    killed = []

    def kill_one(index: int) -> None:
        if killed:
            return
        with distributed.Client(cluster) as c:
            pids = c.run(os.getpid)
        pid = sorted(pids.values())[0]
        os.kill(pid, signal.SIGKILL)
        killed.append(pid)

    out = execute(SweepJob(spec=spec, model=model, model_path=RIG, out=folder / "kill",
                           warm=False, execution="dask"),
                  dask_executor(cluster.scheduler_address, 0, "kill"), on_chunk=kill_one)
    assert killed
    lost = [r.getMessage() for r in caplog.records if r.name == "pvtool.sweep"]
    assert len(lost) == 1 and lost[0].startswith("dask worker tcp://127.0.0.1:") and (
        "redone on the other workers" in lost[0] or "none of this sweep's" in lost[0]), lost
    f = read_table(folder / "kill").frame
    assert sorted(f["run"]) == list(range(20)) and out.ran == 20
    assert (f["status"] == "ok").all()
    for name in ("results.csv", "sensitivity.csv"):
        assert (folder / "kill" / name).read_bytes() == (folder / "local" / name).read_bytes()


def test_started_connects_before_the_call_and_serves_it(cluster, local):
    """DaskExecutor.started connects its client before any task (while the main process
    warms the engines); the call runs the tasks through that client, with the rows of
    the local path; on leaving, the client is closed."""
    spec, model, _ = local
    tasks = make_tasks(spec, make_design(spec), model)[:2]
    ex = dask_executor(cluster.scheduler_address, 0, "started")
    with started(ex):
        client = ex._client
        assert client is not None and client.status == "running"
        got = {r.index: r.rows for r in ex(tasks)}
        assert ex._client is client
    assert ex._client is None and client.status == "closed"
    here = {t.index: run_chunk(t).rows for t in tasks}
    assert {i: [(r.run, r.status, r.metrics) for r in rows] for i, rows in got.items()} == \
        {i: [(r.run, r.status, r.metrics) for r in rows] for i, rows in here.items()}
