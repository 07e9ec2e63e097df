"""Stage 2 from other stage-1 starts (pvtool.identify.refits, pvtool.identify.polish) on a
log of pvtool synth's truth plant (data/truth.toml, every effect on) on which stage 1's
search ends with v5's deadband 0.35 V low and stage 2 then with a flat first segment:
seed 1006 of the coverage benchmark. Through the real CLI, and each refit on its own."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.identify import refits
from pvtool.identify.acquisition import load_synth_effects
from pvtool.identify.continuity import stack
from pvtool.identify.equation_error import equation_error
from pvtool.identify.preprocess import prepare
from pvtool.identify.pressure_model import PressureModel
from pvtool.identify.readers import read_log
from pvtool.identify.synth import LogSpec, SynthSettings, synthesize_logs
from pvtool.model.rigfile import load_rig

DATA = Path(__file__).resolve().parents[2] / "data"
TRUTH = DATA / "truth.toml"
#: Deadband bound of the identification acceptance (BENCHMARKS.md, "Identification"), V.
DB_TOL = 0.25
#: Table bound of the identification acceptance: fraction of the full-open gain.
K_TOL = 0.05
V5 = 4


@pytest.fixture(scope="module")
def seed_1006(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("refit")
    extra, sensors = load_synth_effects(TRUTH)
    spec = LogSpec("ident.csv.gz", 20.0, 0.0, pressure_unit="bar")
    (path,) = synthesize_logs(load_rig(DATA / "rig.toml"), load_rig(TRUTH), out,
                              SynthSettings(seed=1006, specs=(spec,), sensors=sensors,
                                            extra=extra))
    return path


def _move(text: str, valve: str) -> tuple[float, float]:
    m = re.search(rf"{valve} ([\d.]+) -> ([\d.]+) V", text)
    assert m, text
    return float(m[1]), float(m[2])


def _rms(text: str) -> tuple[int, ...]:
    m = re.search(r"residual RMS P1 (\d+) -> (\d+) Pa, P2 (\d+) -> (\d+) Pa", text)
    assert m, text
    return tuple(int(m[k]) for k in (1, 2, 3, 4))


def test_deadbands_scored_against_the_joint_fit(seed_1006, tmp_path):
    model, summary = tmp_path / "model.toml", tmp_path / "summary.json"
    res = CliRunner().invoke(app, ["identify", str(seed_1006), "--rig", str(DATA / "rig.toml"),
                                   "--out", str(model), "--summary", str(summary)])
    assert res.exit_code == 0, res.output
    truth = load_rig(TRUTH).valves[V5]
    line = next((ln for ln in res.output.splitlines()
                 if "stage 1's deadbands scored against its joint fit moved" in ln), None)
    assert line is not None and line.endswith("refit kept"), res.output
    searched, polished = _move(line, "v5")
    # the search's end was off by more than the acceptance's bound; the joint fit's is not
    assert truth.deadband - searched > DB_TOL and abs(polished - truth.deadband) < DB_TOL
    p1, p1b, p2, p2b = _rms(line)
    assert p1b ** 2 + p2b ** 2 < p1 ** 2 + p2 ** 2
    doc = json.loads(summary.read_text())
    assert line.removeprefix("note: ") in doc["notices"]
    v5 = doc["valves"]["v5"]
    assert abs(v5["deadband"]["value"] - truth.deadband) < DB_TOL, v5["deadband"]
    # the table starts where the truth's does (its first knot, 0.5 V above the deadband),
    # within the acceptance's 5 % of the full-open gain
    assert v5["K_status"][1] == "estimated"
    assert abs(v5["K"][1] - truth.K[1]) < K_TOL * truth.K[-1], (v5["K"][:3], truth.K[:3])


def test_flat_start_refitted_a_grid_step_higher(seed_1006, monkeypatch):
    # without the joint-fit check, stage 2 from the search's deadbands ends with v5's
    # table flat at its start; the refit from a grid step higher must find the truth's
    monkeypatch.setattr(refits, "polished_deadbands", lambda *a: None)
    rig = load_rig(DATA / "rig.toml")
    prep = prepare(read_log(seed_1006), rig)
    s1 = equation_error(stack([prep], rig), rig)
    model = PressureModel(rig, prep.dt)
    s1k, s2, done = refits.checked_stage2([prep], rig, s1, model)
    assert [r.kind for r in done] == [refits.FLAT_START], [r.text() for r in done]
    r = done[0]
    assert r.valves == (V5,) and r.kept, r.text()
    truth = load_rig(TRUTH).valves[V5]
    assert truth.deadband - r.db_before[0] > DB_TOL, r.text()
    assert r.db_start[0] == pytest.approx(r.db_before[0] + rig.valves[V5].opening_grid[1])
    assert sum(np.square(r.rms_after)) < sum(np.square(r.rms_before))
    assert s1k.deadbands[V5] == pytest.approx(r.db_start[0])
    _, dbs, K = model.layout.unpack(s2.p)
    assert abs(dbs[V5] - truth.deadband) < DB_TOL
    assert abs(K[V5][1] - truth.K[1]) < K_TOL * truth.K[-1]
    assert "stage 2 ended with a flat first table segment" in r.text()
