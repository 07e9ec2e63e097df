"""``pvtool synth`` with implausible truth-plant and acquisition settings, through the
real CLI in its own process: each is exit 2 naming the key and its allowed range, at
once (a billion dropped samples a minute hung it; a resolution of 0 was a traceback)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from pvtool.synth.acquisition import RANGES

DATA = Path(__file__).resolve().parents[2] / "data"
GiB = 2**30


@pytest.mark.parametrize("key, value", [("dropped_per_minute", "1e9"),
                                        ("time_resolution", "0.0"),
                                        ("encoder_counts", "0"),
                                        ("n_air", "0.5")])
def test_implausible_synth_settings_are_refused_at_once(pvtool, tmp_path, key, value):
    table = "synth.plant" if key == "n_air" else "synth.sensors"
    text, n = re.subn(rf"^{key} = [^#\n]*", f"{key} = {value}  ",
                      (DATA / "truth.toml").read_text(), flags=re.M)
    assert n == 1
    truth = tmp_path / "truth.toml"
    truth.write_text(text)
    out = tmp_path / "logs"
    res = pvtool("synth", "--rig", DATA / "rig.toml", "--truth", truth, "--out", out,
                 timeout=30, memory=3 * GiB)
    assert res.returncode == 2, res.stderr
    lo, hi = RANGES[key]
    shown = int(value) if key == "encoder_counts" else float(value)  # as TOML reads it
    assert res.error() == (f"error: {truth}: {table}.{key} = {shown!r} is out of its range "
                           f"{lo:g} ... {hi:g} (data/truth.toml documents the keys)")
    assert not out.exists()
    assert truth.read_text() == text
