"""Outputs on real machines, through the real CLI: special files, run
folders that are not what they seem, paths under a file, a full disk, killed runs,
dangling symlinks, a trailing ``/`` and ``x/..`` in a path, SIGINT and SIGTERM."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.errors import WriteError
from pvtool.fileio import output_set

DATA = Path(__file__).resolve().parents[2] / "data"
RIG = DATA / "rig.toml"
runner = CliRunner()


def _one_error(res) -> str:
    assert "Traceback" not in res.output
    errors = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1, res.output
    return errors[0]


def _simulate(out: Path, *extra: str):
    return runner.invoke(app, ["simulate", "--model", str(RIG), "--out", str(out), *extra])


@pytest.mark.parametrize("force", [False, True])
def test_fifo_output_is_never_replaced(tmp_path, force):
    fifo = tmp_path / "run.csv"
    os.mkfifo(fifo)
    res = _simulate(fifo, *(["--force"] if force else []))
    assert res.exit_code == 2, res.output
    err = _one_error(res)
    assert str(fifo) in err and "not a regular file" in err
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)  # still the FIFO, never opened
    assert not list(tmp_path.glob(".*.tmp"))


def test_device_node_output_is_never_replaced(tmp_path):
    node = tmp_path / "report.html"
    os.mknod(node, 0o666 | stat.S_IFCHR, os.makedev(1, 3))  # a /dev/null-like node
    res = runner.invoke(app, ["report", str(tmp_path), "--out",
                              str(tmp_path / "report.html"), "--force"])
    assert res.exit_code == 2 and "not a regular file" in _one_error(res)
    assert stat.S_ISCHR(os.lstat(node).st_mode)


def test_matrix_folder_with_run_csvs_but_no_metrics(tmp_path):
    runs = tmp_path / "runs"
    runs.mkdir()
    first = runs / "slow_0kg_offside.csv"
    first.write_text("a user's file\n")
    (runs / "fast_25kg_conventional.csv").write_text("another\n")
    res = runner.invoke(app, ["simulate", "--model", str(RIG), "--matrix", "--out", str(runs)])
    assert res.exit_code == 2, res.output
    err = _one_error(res)
    assert str(first) in err and "--force" in err
    assert first.read_text() == "a user's file\n"
    assert not (runs / "metrics.json").exists()


def test_matrix_with_force_replaces_the_run_csvs(tmp_path):
    runs = tmp_path / "runs"
    runs.mkdir()
    (runs / "slow_0kg_offside.csv").write_text("old\n")
    res = runner.invoke(app, ["-q", "simulate", "--model", str(RIG), "--matrix", "--supply",
                              "constant", "--out", str(runs), "--force"])
    assert res.exit_code == 0, res.output
    assert (runs / "metrics.json").exists()
    assert (runs / "slow_0kg_offside.csv").read_text().startswith("t,")
    assert not list(runs.glob(".*.tmp"))


def test_out_under_a_regular_file_is_refused_before_any_work(tmp_path):
    blocker = tmp_path / "results"
    blocker.write_text("a file\n")
    for args in (["--out", str(blocker / "run.csv")],
                 ["--matrix", "--out", str(blocker / "runs")],
                 ["--matrix", "--out", str(blocker)]):
        res = runner.invoke(app, ["simulate", "--model", str(RIG), *args])
        assert res.exit_code == 2, res.output
        err = _one_error(res)
        assert str(blocker) in err and "not a folder" in err
        assert "simulated" not in res.output
    for args in (["demo", "--data", str(DATA), "--out", str(blocker / "out")],
                 ["synth", "--rig", str(RIG), "--truth", str(DATA / "truth.toml"),
                  "--out", str(blocker / "logs")]):
        res = runner.invoke(app, args)
        assert res.exit_code == 2, res.output
        assert str(blocker) in _one_error(res) and "not a folder" in _one_error(res)
    assert blocker.read_text() == "a file\n"


def test_disk_full_while_writing_a_run(small_disk):
    out = small_disk / "run.csv"
    res = _simulate(out)
    assert res.exit_code == 1, res.output
    err = _one_error(res)
    assert err == f"error: no space left writing {out}"
    assert "internal error" not in res.output
    assert os.listdir(small_disk) == []  # no partial file, no temporary file


def test_outputs_are_committed_together_or_none(small_disk):
    (small_disk / "filler").write_bytes(b"x" * (200 * 1024 - 3 * 4096))
    model, summary = small_disk / "model.toml", small_disk / "summary.json"
    with pytest.raises(WriteError, match=f"no space left writing {summary}"):
        with output_set() as outs:
            outs.stage(model).write_text("m" * 6000)  # fits
            outs.stage(summary).write_text("s" * 9000)  # does not
    assert sorted(os.listdir(small_disk)) == ["filler"]


def _wait_for(cond, what: str, limit: float = 300.0) -> None:
    end = time.monotonic() + limit
    while not cond():
        assert time.monotonic() < end, what
        time.sleep(0.05)


def test_sigkill_during_matrix_leaves_nothing_the_next_run_keeps(tmp_path):
    runs = tmp_path / "runs"
    cmd = [sys.executable, "-m", "pvtool.cli", "-q", "simulate", "--model", str(RIG),
           "--matrix", "--out", str(runs)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_for(lambda: len(list(runs.glob(".*.csv.*.tmp"))) >= 2, "no run was written")
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    stray = list(runs.glob(".*.tmp"))
    assert stray  # what the killed run was writing
    assert not list(runs.glob("*.csv"))  # nothing committed: outputs go all together
    res = _simulate(runs / "one.csv")  # the next run into that folder
    assert res.exit_code == 0, res.output
    assert not list(runs.glob(".*.tmp"))
    assert sorted(p.name for p in runs.iterdir()) == ["one.csv"]


@pytest.mark.parametrize("force", [False, True])
def test_a_dangling_symlink_at_an_output_is_an_existing_output(pvtool, tmp_path, force):
    out = tmp_path / "run.csv"
    out.symlink_to(tmp_path / "elsewhere" / "gone.csv")
    res = pvtool("-q", "simulate", "--model", RIG, "--out", out, *(["--force"] * force))
    if not force:
        assert res.returncode == 2, res.stderr
        err = res.error()
        assert str(out) in err and "output exists" in err and "--force" in err
        assert out.is_symlink() and not out.exists()  # left as it was
    else:
        assert res.returncode == 0, res.stderr
        assert not out.is_symlink() and out.read_text().startswith("#")
    assert not (tmp_path / "elsewhere").exists()  # the link's target is never written
    assert not list(tmp_path.glob(".*.tmp"))


#: A file output per command, with a trailing slash: it names a folder.
SLASHED = {
    "simulate": ["simulate", "--model", RIG, "--out", "{d}/"],
    "floor": ["floor", "--model", RIG, "--out", "{d}/"],
    "export": ["export", DATA / "rig.toml", "--format", "csv", "--out", "{d}/"],
    "report": ["report", DATA, "--out", "{d}/"],
    "identify --out": ["identify", DATA / "logs" / "ident_1.csv.gz", "--rig", RIG,
                       "--out", "{d}/"],
    "identify --summary": ["identify", DATA / "logs" / "ident_1.csv.gz", "--rig", RIG,
                           "--out", "{d}.toml", "--summary", "{d}/"],
}


@pytest.mark.parametrize("command", list(SLASHED))
def test_a_trailing_slash_on_a_file_output_is_refused(pvtool, tmp_path, command):
    newdir = tmp_path / "out" / "newdir"  # neither exists
    res = pvtool(*(str(a).format(d=newdir) for a in SLASHED[command]))
    assert res.returncode == 2, res.stderr  # was a file named newdir
    err = res.error()
    assert f"{newdir}/" in err and "names a folder" in err and "file name" in err
    assert sorted(tmp_path.iterdir()) == []


def test_dot_dot_in_an_output_leaves_no_empty_folder(pvtool, tmp_path):
    res = pvtool("-q", "simulate", "--model", RIG, "--out", f"{tmp_path}/x/../run.csv")
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv"]  # no folder x
    (tmp_path / "sub").mkdir()
    res = pvtool("simulate", "--model", RIG, "--out", f"{tmp_path}/sub/x/../../run.csv")
    assert res.returncode == 2 and "output exists" in res.error()  # the same file
    assert sorted(p.name for p in (tmp_path / "sub").iterdir()) == []


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_during_matrix_cleans_up_and_says_so(tmp_path, sig):
    runs = tmp_path / "runs"
    cmd = [sys.executable, "-m", "pvtool.cli", "-q", "simulate", "--model", str(RIG),
           "--matrix", "--out", str(runs)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(lambda: list(runs.glob(".*.csv.*.tmp")), "no run was written", 120)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == 130, err  # SIGTERM was: killed, temporary files left
    assert err.splitlines() == ["interrupted"], err
    assert sorted(runs.iterdir()) == []  # nothing committed, no temporary file left
