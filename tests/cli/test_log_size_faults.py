"""Rig logs that would exhaust the machine are refused at once, through the real CLI: a
gzip file that expands a hundredfold and more (repeated bytes or blank lines), and a
header of 100,000 fields (each one a frame column, and a name lookup that must not be
quadratic). Each run has a time limit well under what the file cost before, and an
address-space cap."""

from __future__ import annotations

import gzip
from pathlib import Path

import pytest

from pvtool.identify.readers.csvlog import GZIP_FLOOR, MAX_FIELDS, gunzip_limit

DATA = Path(__file__).resolve().parents[2] / "data"
RIG = DATA / "rig.toml"
GIB = 1 << 30


def _log_lines() -> list[str]:
    return gzip.decompress((DATA / "logs" / "validation.csv.gz").read_bytes()).decode(
        ).splitlines()


def _header_at(lines: list[str]) -> int:
    return next(i for i, line in enumerate(lines) if line.startswith("t,"))


@pytest.mark.parametrize("filler", [b"0", b"\n"])
def test_a_gzip_bomb_is_refused_before_it_fills_the_memory(pvtool, tmp_path, filler):
    lines = _log_lines()
    head = ("\n".join(lines[:_header_at(lines) + 2]) + "\n").encode()
    path = tmp_path / "bomb.csv.gz"
    with gzip.open(path, "wb", compresslevel=9) as fh:
        fh.write(head)
        for _ in range(1024):  # 1 GiB of one byte, about 1 MB compressed
            fh.write(filler * (1 << 20))
    assert gunzip_limit(path.stat().st_size) < 256 << 20
    res = pvtool("identify", path, "--rig", RIG, "--out", tmp_path / "m.toml",
                 timeout=30, memory=2 * GIB)
    assert res.returncode == 2
    assert str(path) in res.error() and "gzip data expands beyond" in res.error()
    assert not (tmp_path / "m.toml").exists()


def test_the_bundled_gzip_logs_are_within_the_limit():
    for path in (DATA / "logs").glob("*.csv.gz"):
        assert len(gzip.decompress(path.read_bytes())) <= gunzip_limit(path.stat().st_size)
    assert gunzip_limit(0) == GZIP_FLOOR


def test_a_header_of_100000_fields_is_refused_at_once(pvtool, tmp_path):
    lines = _log_lines()
    h = _header_at(lines)
    n = 100_000
    extra = ",".join(f"x{i}" for i in range(n))
    body = [line + "," * n for line in lines[h + 1:h + 200]]
    path = tmp_path / "wide.csv"
    path.write_text("\n".join(lines[:h] + [lines[h] + "," + extra] + body) + "\n")
    res = pvtool("identify", path, "--rig", RIG, "--out", tmp_path / "m.toml",
                 timeout=30, memory=3 * GIB)
    assert res.returncode == 2
    assert f"{n + 11} fields in the header" in res.error()
    assert f"the {MAX_FIELDS} of a rig log" in res.error()


def test_many_extra_channels_below_the_limit_are_read_in_linear_time(pvtool, tmp_path):
    """4000 extra channels (under the limit) are skipped as extra channels; the run
    fails for its few rows, not for the header, and quickly."""
    lines = _log_lines()
    h = _header_at(lines)
    n = MAX_FIELDS - 11
    extra = ",".join(f"x{i}" for i in range(n))
    body = [line + "," + ",".join(["0"] * n) for line in lines[h + 1:h + 40]]
    path = tmp_path / "wide.csv"
    path.write_text("\n".join(lines[:h] + [lines[h] + "," + extra] + body) + "\n")
    res = pvtool("identify", path, "--rig", RIG, "--out", tmp_path / "m.toml",
                 timeout=60, memory=3 * GIB)
    assert res.returncode == 2, res.stderr
    assert "fields in the header" not in res.stderr
