"""Stage 2's check of the tables' start (pvtool.identify.flatstart), through the real CLI
on a log of pvtool synth's truth plant (data/truth.toml, every effect on) on which the
first stage-2 fit ends one grid step low: seed 1006 of the coverage benchmark."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.identify.acquisition import load_synth_effects
from pvtool.identify.synth import LogSpec, SynthSettings, synthesize_logs
from pvtool.model.rigfile import load_rig

DATA = Path(__file__).resolve().parents[2] / "data"
TRUTH = DATA / "truth.toml"
#: Deadband bound of the identification acceptance (BENCHMARKS.md, "Identification"), V.
DB_TOL = 0.25
#: Table bound of the identification acceptance: fraction of the full-open gain.
K_TOL = 0.05


@pytest.fixture(scope="module")
def seed_1006(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("flat")
    extra, sensors = load_synth_effects(TRUTH)
    spec = LogSpec("ident.csv.gz", 20.0, 0.0, pressure_unit="bar")
    (path,) = synthesize_logs(load_rig(DATA / "rig.toml"), load_rig(TRUTH), out,
                              SynthSettings(seed=1006, specs=(spec,), sensors=sensors,
                                            extra=extra))
    return path


def test_flat_start_refitted_a_grid_step_higher(seed_1006, tmp_path):
    model, summary = tmp_path / "model.toml", tmp_path / "summary.json"
    res = CliRunner().invoke(app, ["identify", str(seed_1006), "--rig", str(DATA / "rig.toml"),
                                   "--out", str(model), "--summary", str(summary)])
    assert res.exit_code == 0, res.output
    truth = load_rig(TRUTH).valves[4]
    m = re.search(r"v5: stage 2 ended with a flat first table segment .*refitted from v5 "
                  r"([\d.]+) -> ([\d.]+) V: residual RMS P1 (\d+) -> (\d+) Pa, "
                  r"P2 (\d+) -> (\d+) Pa, refit kept", res.output)
    assert m, res.output
    before, start = float(m[1]), float(m[2])
    # the first fit was the failure the check is for: a deadband about a grid step low
    assert truth.deadband - before > DB_TOL, before
    assert start == pytest.approx(before + 0.5, abs=1.5e-3)
    p1, p1b, p2, p2b = (int(m[k]) for k in (3, 4, 5, 6))
    assert p1b ** 2 + p2b ** 2 < p1 ** 2 + p2 ** 2
    doc = json.loads(summary.read_text())
    assert any(n.startswith("v5: stage 2 ended with a flat") for n in doc["notices"])
    v5 = doc["valves"]["v5"]
    assert abs(v5["deadband"]["value"] - truth.deadband) < DB_TOL, v5["deadband"]
    # the refitted table starts where the truth's does (its first knot, 0.5 V above the
    # deadband), within the acceptance's 5 % of the full-open gain
    assert v5["K_status"][1] == "estimated"
    assert abs(v5["K"][1] - truth.K[1]) < K_TOL * truth.K[-1], (v5["K"][:3], truth.K[:3])
