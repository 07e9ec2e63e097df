"""A sweep's memory, disk, progress and worker processes, through the real CLI in its own
process: a design too large for the memory (``--samples 10000000`` grew to 7 GB with no
progress) or the disk is refused at once with the figures; progress starts before the
design is drawn; workers end with a sweep killed by SIGKILL or SIGTERM (they went on for
minutes); no more workers start than there are tasks."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from sweepcase import DATA, RIG, TINY_SPEC, write_spec

from pvtool.sweep.budget import MEMORY_BYTES_PER_CELL, MEMORY_FRACTION

ROBUSTNESS = DATA / "sweeps" / "robustness.toml"  # 2 moves x 4 controllers, 35 columns
GiB = 2**30
pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")


def _children() -> dict[int, list[int]]:
    """Every process's children (pid -> child pids), from psutil or /proc."""
    try:
        import psutil
    except ImportError:
        psutil = None
    kids: dict[int, list[int]] = {}
    if psutil is not None:
        for p in psutil.process_iter(["ppid"]):
            kids.setdefault(p.info["ppid"], []).append(p.pid)
        return kids
    for d in Path("/proc").iterdir():
        try:
            stat = (d / "stat").read_text()
        except (OSError, ValueError):
            continue
        kids.setdefault(int(stat.rsplit(")", 1)[1].split()[1]), []).append(int(d.name))
    return kids


def _descendants(pid: int) -> set[int]:
    kids, out, todo = _children(), set(), [pid]
    while todo:
        for c in kids.get(todo.pop(), []):
            if c not in out:
                out.add(c)
                todo.append(c)
    return out


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie has ended: it waits for its parent to reap it)."""
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0] \
            not in ("Z", "X")
    except OSError:
        return False


def _workers(pids: set[int]) -> set[int]:
    out = set()
    for p in pids:
        try:
            if b"spawn_main" in (Path("/proc") / str(p) / "cmdline").read_bytes():
                out.add(p)
        except OSError:
            pass
    return out


@contextmanager
def _sweep(*args: str | Path) -> Iterator[subprocess.Popen]:
    """``pvtool sweep --model RIG ARGS`` running; on leaving, it and every process it
    started (those it had then, and those in the set ``proc.family``) are killed, so that
    a failing test leaves nothing running."""
    proc = subprocess.Popen([sys.executable, "-m", "pvtool.cli", "sweep", "--model", str(RIG),
                             *map(str, args)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    proc.family = set()
    try:
        yield proc
    finally:
        left = _descendants(proc.pid) | proc.family
        proc.kill()
        proc.wait()
        for pid in left:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)


def _line(proc: subprocess.Popen, limit: float) -> str:
    """The next line of ``proc``'s stderr within ``limit`` seconds."""
    ready, _, _ = select.select([proc.stderr], [], [], limit)
    assert ready, f"no line on stderr within {limit} s"
    return proc.stderr.readline()


def _wait(cond, what: str, limit: float) -> None:
    end = time.monotonic() + limit
    while not cond():
        assert time.monotonic() < end, what
        time.sleep(0.02)


def test_a_design_too_large_for_the_memory_is_refused_at_once(pvtool, tmp_path):
    out = tmp_path / "big"
    t0 = time.perf_counter()
    res = pvtool("sweep", "--model", RIG, "--spec", ROBUSTNESS, "--out", out, "--samples",
                 "10000000", timeout=30, memory=4 * GiB)
    assert res.returncode == 2, res.stderr
    err = res.error()
    fits = int(4 * GiB * MEMORY_FRACTION) // (8 * 35 * MEMORY_BYTES_PER_CELL)
    assert err.startswith(f"error: {ROBUSTNESS}: --samples 10000000: 80000000 runs x 35 "
                          "result columns need about 358 GB of memory, more than the "), err
    assert f"of the address-space limit 4.29 GB); give --samples {fits} or fewer" in err, err
    assert time.perf_counter() - t0 < 30
    assert not out.exists()


def test_a_sweep_too_large_for_the_disk_is_refused_before_any_work(pvtool, small_disk):
    out = small_disk / "sweep"
    res = pvtool("sweep", "--model", RIG, "--spec", ROBUSTNESS, "--out", out, timeout=30)
    assert res.returncode == 2, res.stderr
    err = res.error()
    assert err.startswith(f"error: {out}: {ROBUSTNESS}'s 512 runs x 35 result columns need "
                          "about "), err
    assert "on disk (results.csv, results.parquet, chunks/)" in err and "free there" in err
    assert "free some space or give sweep.samples " in err
    assert not out.exists()


def test_progress_starts_before_the_design_and_sigterm_stops_it(tmp_path):
    """80000 runs: the plan is the first line, before the design is drawn (seconds at
    this size); SIGTERM then ends the sweep at once, exit 130, nothing written."""
    out = tmp_path / "sweep"
    t0 = time.monotonic()
    with _sweep("--spec", ROBUSTNESS, "--out", out, "--samples", "10000", "--workers",
                "2") as proc:
        first = _line(proc, 20)
        assert first.startswith("sweep: plan: 80000 runs in 10000 tasks, about "), first
        assert time.monotonic() - t0 < 20
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
    assert proc.returncode == 130, err
    assert err.splitlines()[-1] == "interrupted" and "Traceback" not in err
    assert not (out / "results.csv").exists()


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM],
                         ids=["SIGKILL", "SIGTERM"])
def test_workers_end_with_a_killed_sweep(tmp_path, sig):
    spec = write_spec(tmp_path / "in", TINY_SPEC.replace('"short.toml"', '"slow"')
                      .replace("samples = 4", "samples = 64"))  # 320 runs of the slow move
    with _sweep("--spec", spec, "--out", tmp_path / "sweep", "--workers", "2") as proc:
        _wait(lambda: len(_workers(_descendants(proc.pid))) == 2 or proc.poll() is not None,
              "the two workers never started", 120)
        while "runs, " not in _line(proc, 120):  # a chunk is done: the workers are busy
            pass
        family = proc.family = _descendants(proc.pid)  # the workers, the resource tracker
        assert proc.poll() is None, "the sweep ended before it could be killed"
        proc.send_signal(sig)
        proc.wait(timeout=20)
        _wait(lambda: not any(_alive(p) for p in family),
              f"left running: {sorted(p for p in family if _alive(p))}", 5)
    assert proc.returncode == (130 if sig == signal.SIGTERM else -signal.SIGKILL)


def test_no_more_workers_than_tasks(tmp_path):
    spec = write_spec(tmp_path / "in", TINY_SPEC.replace("chunk = 4", "chunk = 8"))  # 3 tasks
    out = tmp_path / "sweep"
    seen: set[int] = set()
    with _sweep("--spec", spec, "--out", out, "--workers", "16") as proc:
        while proc.poll() is None:
            seen |= _workers(_descendants(proc.pid))
            time.sleep(0.02)
        err = proc.stderr.read()
    assert proc.returncode == 0, err
    assert 1 <= len(seen) <= 3, seen
    assert json.loads((out / "sweep.json").read_text())["execution"] == "local, 3 workers"
