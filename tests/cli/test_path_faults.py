"""Inputs at fault that once ended as "internal error", through the real CLI in its own
process: outputs in a read-only folder, in /proc, behind a symlink loop or with names
too long for the filesystem; a non-numeric SOURCE_DATE_EPOCH, a negative seed, a zero
encoder resolution, inputs nested thousands deep, damaged sweep chunks, a BOM before a
rig. Each is exit 2 with one line naming the file (or the option) and the fix."""

from __future__ import annotations

import json
import os
import re
import time
from pathlib import Path

import pytest
from sweepcase import probe_spec

from pvtool.fileio import temp_prefix
from pvtool.model.rigfile import load_rig

DATA = Path(__file__).resolve().parents[2] / "data"
RIG = DATA / "rig.toml"
LOG = DATA / "logs" / "ident_1.csv.gz"
SPEC = probe_spec()


@pytest.fixture
def read_only(tmpfs) -> Path:
    """A read-only tmpfs on a fresh folder: a folder no one, root included, can write."""
    return tmpfs("ro", "ro,size=64k")


def test_identify_into_a_read_only_folder_is_refused_before_the_fit(pvtool, read_only,
                                                                    short_log):
    t0 = time.perf_counter()
    res = pvtool("identify", short_log, "--rig", RIG, "--out", read_only / "model.toml")
    assert res.returncode == 2, res.stderr
    err = res.error()
    assert str(read_only / "model.toml") in err and "Read-only file system" in err
    assert "identify:" not in res.stderr  # no step of the fit ran
    assert time.perf_counter() - t0 < 30


def test_sweep_into_a_read_only_folder_is_refused(pvtool, read_only, tmp_path):
    (tmp_path / "spec.toml").write_text(SPEC)
    res = pvtool("sweep", "--model", RIG, "--spec", tmp_path / "spec.toml", "--out",
                 read_only / "sw", "--workers", "1")
    assert res.returncode == 2 and "Read-only file system" in res.error()


@pytest.mark.parametrize("out", ["/proc/run.csv", "/proc/self/run.csv"])
def test_output_in_proc_is_refused(pvtool, out):
    res = pvtool("simulate", "--model", RIG, "--trajectory", "fast", "--out", out)
    assert res.returncode == 2, res.stderr
    assert res.error().startswith(f"error: {out}: cannot write in")


def _loop(tmp: Path) -> Path:
    a, b = tmp / "loop_a", tmp / "loop_b"
    a.symlink_to(b)
    b.symlink_to(a)
    return a


def test_symlink_loop_as_output_is_refused(pvtool, tmp_path):
    loop = _loop(tmp_path)
    res = pvtool("simulate", "--model", RIG, "--trajectory", "fast", "--out", loop)
    assert res.returncode == 2 and "symlink loop" in res.error()
    res = pvtool("simulate", "--model", RIG, "--trajectory", "fast", "--out", loop / "x.csv")
    assert res.returncode == 2 and f"{loop} is a symlink loop" in res.error()


def test_symlink_loop_as_input_is_refused(pvtool, tmp_path):
    loop = _loop(tmp_path)
    res = pvtool("simulate", "--model", loop, "--out", tmp_path / "x.csv")
    assert res.returncode == 2 and str(loop) in res.error()
    res = pvtool("identify", loop, "--rig", RIG, "--out", tmp_path / "m.toml")
    assert res.returncode == 2 and str(loop) in res.error()


def test_name_that_fits_but_its_temporary_name_does_not_is_refused(pvtool, tmp_path):
    name_max = os.pathconf(tmp_path, "PC_NAME_MAX")
    extra = len(temp_prefix("")) + 8 + 4
    out = tmp_path / ("r" * (name_max - 1))  # 254 characters: the temporary is over
    assert len(out.name) + extra > name_max
    res = pvtool("simulate", "--model", RIG, "--trajectory", "fast", "--out", out)
    assert res.returncode == 2, res.stderr
    # the temporary name carries the writing process's id, whose digits may differ from
    # this process's by one
    said = re.search(r"(\d+) bytes longer .* at most (\d+) bytes", res.error())
    assert said and abs(int(said[1]) - extra) <= 1, res.error()
    assert int(said[2]) == name_max - int(said[1])
    ok = tmp_path / ("r" * (name_max - extra - 1))
    res = pvtool("simulate", "--model", RIG, "--trajectory", "fast", "--out", ok)
    assert res.returncode == 0, res.stderr
    assert ok.is_file()


def test_folder_name_over_name_max_is_refused(pvtool, tmp_path):
    out = tmp_path / ("d" * 300) / "run.csv"
    res = pvtool("simulate", "--model", RIG, "--trajectory", "fast", "--out", out)
    assert res.returncode == 2 and "300 bytes" in res.error()


@pytest.mark.parametrize("value", ["abc", "1.5e9", "-5"])
def test_source_date_epoch_not_a_number_is_refused(pvtool, tmp_path, value):
    res = pvtool("identify", LOG, "--rig", RIG, "--out", tmp_path / "m.toml",
                 env={"SOURCE_DATE_EPOCH": value})
    assert res.returncode == 2, res.stderr
    assert "SOURCE_DATE_EPOCH" in res.error() and repr(value) in res.error()


def test_negative_synth_seed_is_refused(pvtool, tmp_path):
    res = pvtool("synth", "--rig", RIG, "--truth", DATA / "truth.toml", "--out",
                 tmp_path / "logs", "--seed", "-1")
    assert res.returncode == 2 and "--seed" in res.error()


def test_zero_encoder_counts_is_refused(pvtool, tmp_path):
    truth = tmp_path / "truth.toml"
    text = (DATA / "truth.toml").read_text()
    assert "encoder_counts = 65536" in text
    truth.write_text(text.replace("encoder_counts = 65536", "encoder_counts = 0"))
    res = pvtool("synth", "--rig", RIG, "--truth", truth, "--out", tmp_path / "logs")
    assert res.returncode == 2, res.stderr
    assert str(truth) in res.error() and "synth.sensors.encoder_counts" in res.error()


def test_deeply_nested_inputs_are_refused(pvtool, tmp_path):
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 100_000 + "]" * 100_000 + "\n")
    res = pvtool("simulate", "--model", deep, "--out", tmp_path / "x.csv")
    assert res.returncode == 2 and str(deep) in res.error()
    runs = tmp_path / "sweep"
    runs.mkdir()
    (runs / "sweep.json").write_text("[" * 100_000 + "]" * 100_000)
    res = pvtool("report", runs, "--out", tmp_path / "r.html")
    assert res.returncode == 2 and "nested too deeply" in res.error()


def _sweep(pvtool, tmp: Path, *extra: str):
    spec = tmp / "spec.toml"
    spec.write_text(SPEC)
    # quiet: the sweep's plan is a progress line on stderr before any error
    return pvtool("-q", "sweep", "--model", RIG, "--spec", spec, "--out", tmp / "sw",
                  "--workers", "1", *extra, timeout=120)


@pytest.mark.parametrize("damage", ["other run", "no rows", "unknown status"])
def test_damaged_chunk_rows_on_resume_are_refused(pvtool, tmp_path, damage):
    assert _sweep(pvtool, tmp_path).returncode == 0
    chunk = tmp_path / "sw" / "chunks" / "chunk_00000.json"
    doc = json.loads(chunk.read_text())
    if damage == "other run":
        doc["rows"][0]["run"] = 7
    elif damage == "no rows":
        doc["rows"] = []
    else:
        doc["rows"][0]["status"] = "weird"
    chunk.write_text(json.dumps(doc))
    res = _sweep(pvtool, tmp_path, "--resume")
    assert res.returncode == 2, res.stderr
    assert str(chunk) in res.error() and "damaged chunk file" in res.error()


def test_rig_with_a_byte_order_mark_loads(pvtool, tmp_path):
    rig = tmp_path / "bom.toml"
    rig.write_bytes(b"\xef\xbb\xbf" + RIG.read_bytes())
    res = pvtool("simulate", "--model", rig, "--trajectory", "fast", "--out",
                 tmp_path / "run.csv")
    assert res.returncode == 0, res.stderr
    assert load_rig(rig) == load_rig(RIG)
