"""A sweep's output folder on a real machine, through the real CLI in its own process:
files already there, two sweeps into one folder, a lock left by a killed sweep, a
rerun with --force, a path through ``x/..``."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from sweepcase import RIG, write_spec

from pvtool.folderlock import LOCK_NAME


@pytest.fixture
def spec(tmp_path: Path) -> Path:
    """The tiny sweep spec (20 runs of a 2 s move) in the test's folder."""
    return write_spec(tmp_path / "in")


def _sweep(pvtool, spec: Path, out: Path, *extra: str):
    return pvtool("-q", "sweep", "--model", RIG, "--spec", spec, "--out", out,
                  "--workers", "1", *extra)


def _worst_matches_table(out: Path) -> None:
    """worst/ holds exactly the plant files that worst.csv lists, all of this sweep."""
    listed = {Path(p).name for p in pd.read_csv(out / "worst.csv")["plant"]}
    assert {p.name for p in (out / "worst").iterdir()} == listed


@pytest.mark.parametrize("kind", ["file", "dangling symlink"])
@pytest.mark.parametrize("name", ["results.csv", "worst.csv", "worst/run_00004.toml"])
def test_sweep_outputs_already_there_need_force(pvtool, spec, tmp_path, name, kind):
    out = tmp_path / "sweep"
    existing = out / name
    existing.parent.mkdir(parents=True)
    if kind == "file":
        existing.write_text("a user's file\n")
    else:
        existing.symlink_to(tmp_path / "gone")
    res = _sweep(pvtool, spec, out)
    assert res.returncode == 2, res.stderr  # was exit 0, the file replaced
    err = res.error()
    assert str(existing) in err and "output exists" in err and "--force" in err
    if kind == "file":
        assert existing.read_text() == "a user's file\n"
    else:
        assert existing.is_symlink()
    assert not (out / "chunks").exists() and not (out / LOCK_NAME).exists()  # no work
    res = _sweep(pvtool, spec, out, "--force")
    assert res.returncode == 0, res.stderr
    assert pd.read_csv(out / "results.csv")["run"].tolist() == list(range(20))
    _worst_matches_table(out)


def _wait_for(cond, what: str, limit: float = 120.0) -> None:
    end = time.monotonic() + limit
    while not cond():
        assert time.monotonic() < end, what
        time.sleep(0.01)


def test_second_sweep_into_a_busy_folder_is_refused(pvtool, spec, tmp_path):
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "pvtool.cli", "-q", "sweep", "--model", str(RIG), "--spec",
           str(spec), "--out", str(out), "--workers", "1", "--samples", "64"]
    first = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                             text=True)
    try:
        _wait_for(lambda: (out / LOCK_NAME).exists() or first.poll() is not None,
                  "the first sweep never locked its folder")
        first.send_signal(signal.SIGSTOP)  # holds the folder while the second one tries
        assert first.poll() is None, "the first sweep ended before it could be paused"
        res = _sweep(pvtool, spec, out, "--seed", "9")
        first.send_signal(signal.SIGCONT)
        _, first_err = first.communicate(timeout=120)
    finally:
        first.kill()
        first.wait()
    assert res.returncode == 2, res.stderr  # was exit 0, mixing both sweeps
    err = res.error()
    assert str(out) in err and f"another pvtool sweep (pid {first.pid})" in err
    assert first.returncode == 0, first_err
    frame = pd.read_csv(out / "results.csv")
    assert frame["run"].tolist() == list(range(320))  # the first sweep's, whole
    _worst_matches_table(out)
    assert not (out / LOCK_NAME).exists()


def _dead_pid() -> int:
    proc = subprocess.Popen(["true"])
    proc.wait()
    return proc.pid


def test_a_stale_lock_is_taken_over(pvtool, spec, tmp_path):
    out = tmp_path / "sweep"
    out.mkdir()
    (out / LOCK_NAME).write_text(f"{_dead_pid()} {socket.gethostname()} sweep\n")
    res = _sweep(pvtool, spec, out)
    assert res.returncode == 0, res.stderr
    assert len(pd.read_csv(out / "results.csv")) == 20
    assert not (out / LOCK_NAME).exists()


def test_a_lock_of_another_host_is_refused_with_the_fix(pvtool, spec, tmp_path):
    out = tmp_path / "sweep"
    out.mkdir()
    lock = out / LOCK_NAME
    lock.write_text("4242 some-other-host sweep\n")
    res = _sweep(pvtool, spec, out)
    assert res.returncode == 2, res.stderr
    err = res.error()
    assert "pid 4242 on host some-other-host" in err and f"remove {lock}" in err
    assert lock.read_text() == "4242 some-other-host sweep\n"
    assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]


def test_force_rerun_keeps_only_its_own_worst_plants(pvtool, spec, tmp_path):
    out = tmp_path / "sweep"
    assert _sweep(pvtool, spec, out).returncode == 0
    before = {p.name for p in (out / "worst").iterdir()}
    res = _sweep(pvtool, spec, out, "--force", "--seed", "9")
    assert res.returncode == 0, res.stderr
    _worst_matches_table(out)
    assert {p.name for p in (out / "worst").iterdir()} != before  # other worst runs


def test_sweep_through_dot_dot_makes_no_folder_x(pvtool, spec, tmp_path):
    res = _sweep(pvtool, spec, Path(f"{tmp_path}/x/../sweep"))
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "sweep" / "results.csv").exists()
    assert not os.path.lexists(tmp_path / "x")
