"""The model file's ``[identification]`` (pvtool.identify.results.modelfile): the values stage 2
keeps from stage 1 ("from stage 1", "nominal") are written with their standard error and
95 % interval and read back the same; a file written before them (their status "not
determined", nan) still loads."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from types import SimpleNamespace

import pytest
from identcase import SD_NOMINAL, kept_summary

from pvtool.identify.parameters import FROM_STAGE1, NOMINAL, NOT_DETERMINED
from pvtool.identify.results.modelfile import load_identification, model_toml
from pvtool.model.params import VALVE_NAMES, Rig
from pvtool.model.rigfile import load_rig


def _write(rig: Rig, path: Path) -> Path:
    result = SimpleNamespace(summary=kept_summary(rig), model=rig)
    path.write_text(model_toml(result, "2026-01-01"))
    return path


def test_kept_values_round_trip(rig: Rig, tmp_path: Path) -> None:
    s = kept_summary(rig)
    path = _write(rig, tmp_path / "model.toml")
    assert load_rig(path) == rig
    rec = load_identification(path)
    for name in VALVE_NAMES:
        v, r = s.valves[name], rec.valves[name]
        assert r.K_status == tuple(st or "" for st in v.K_status)
        assert r.K_stderr == v.K_stderr
        assert r.K_ci95_low == v.K_ci95_low and r.K_ci95_high == v.K_ci95_high
        assert (r.deadband_status, r.deadband_stderr, r.deadband_ci95) == (
            v.deadband.status, v.deadband.stderr, v.deadband.ci95)
    j = len(rig.valves[0].opening_grid) - 2
    assert rec.valves["v1"].K_status[j] == FROM_STAGE1 and rec.valves["v1"].K_stderr[j] == 2e-9
    v2 = rec.valves["v2"]
    assert v2.deadband_status == NOMINAL and v2.deadband_stderr == SD_NOMINAL
    assert not v2.deadband_identified
    lo, hi = v2.deadband_ci95
    assert hi - lo == pytest.approx(2 * 1.959964 * SD_NOMINAL, rel=1e-12)


def test_model_file_written_before_still_loads(rig: Rig, tmp_path: Path) -> None:
    """As identification wrote them before: the kept knot "not determined" with nan SE
    and interval, the nominal deadband "estimated" with nan."""
    path = _write(rig, tmp_path / "model.toml")
    doc = tomllib.loads(path.read_text())["identification"]["valves"]
    j = len(rig.valves[0].opening_grid) - 2
    text = path.read_text().replace(f'"{FROM_STAGE1}"', f'"{NOT_DETERMINED}"')
    text = text.replace(f'deadband_status = "{NOMINAL}"', 'deadband_status = "estimated"')
    text = text.replace(repr(doc["v2"]["deadband_stderr"]), "nan")
    for key in ("K_stderr", "K_ci95_low", "K_ci95_high"):
        old = doc["v1"][key][j]
        text = text.replace(repr(old), "nan")
    old_path = tmp_path / "old.toml"
    old_path.write_text(text)
    rec = load_identification(old_path)
    assert rec.valves["v1"].K_status[j] == NOT_DETERMINED
    assert rec.valves["v1"].K_stderr[j] is None and rec.valves["v1"].K_ci95_low[j] is None
    assert rec.valves["v2"].deadband_stderr is None
    assert rec.valves["v2"].deadband_status == "estimated"
    assert not math.isnan(rec.valves["v1"].K_stderr[1])  # the others untouched
