"""Stage 2 from other starts (pvtool.identify.estimation.starts, with the joint-fit check
of pvtool.identify.estimation.deadbands) on a
log of pvtool synth's truth plant (data/truth.toml, every effect on) on which stage 1's
search ends with v5's deadband 0.35 V low and stage 2 then with a flat first segment:
seed 1006 of the coverage benchmark, identified with the 10-knot grid data/rig.toml had
before its knots at 0.25 and 1.5 V were added. Through the real CLI, and each
refit on its own. With data/rig.toml's 12-knot grid stage 1 finds v5's deadband on that
log without a refit (the last test)."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.identify.estimation.continuity import stack
from pvtool.identify.estimation.equation_error import equation_error
from pvtool.identify.estimation.knots import valid_start
from pvtool.identify.estimation.preprocess import prepare
from pvtool.identify.estimation.pressure_model import PressureModel
from pvtool.identify.estimation.starts import FLAT_START, Candidate, Refit, best_fit, better
from pvtool.identify.readers import read_log
from pvtool.identify.settings import IdentifySettings, StartsSettings
from pvtool.model.params import Rig
from pvtool.model.rigfile import load_rig, save_rig
from pvtool.synth.acquisition import load_synth_effects
from pvtool.synth.logs import LogSpec, SynthSettings, synthesize_logs

DATA = Path(__file__).resolve().parents[3] / "data"
TRUTH = DATA / "truth.toml"
SETTINGS = IdentifySettings()
#: Deadband bound of the identification acceptance (tests/identify/test_pipeline.py), V.
DB_TOL = 0.25
#: Table bound of the identification acceptance: fraction of the full-open gain.
K_TOL = 0.05
V5 = 4
#: The cartridges' grid (V above the deadband) before the knots at 0.25 and 1.5 V.
COARSE_GRID = (0.0, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0)


def _coarse(rig: Rig) -> Rig:
    """``rig`` with every cartridge's table on :data:`COARSE_GRID`, interpolated."""
    valves = tuple(dataclasses.replace(
        v, opening_grid=COARSE_GRID,
        K=tuple(float(k) for k in np.interp(COARSE_GRID, v.opening_grid, v.K)))
        for v in rig.valves)
    return dataclasses.replace(rig, valves=valves)


@pytest.fixture(scope="module")
def coarse_rig(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("coarse") / "rig.toml"
    save_rig(_coarse(load_rig(DATA / "rig.toml")), path)
    return path


def _coverage_log(out: Path, seed: int, seconds: float) -> Path:
    """The coverage benchmark's log of ``seed`` (``--seconds``), every effect on."""
    extra, sensors = load_synth_effects(TRUTH)
    spec = LogSpec("ident.csv.gz", seconds, 0.0, pressure_unit="bar")
    (path,) = synthesize_logs(load_rig(DATA / "rig.toml"), load_rig(TRUTH), out,
                              SynthSettings(seed=seed, specs=(spec,), sensors=sensors,
                                            extra=extra))
    return path


@pytest.fixture(scope="module")
def seed_1006(tmp_path_factory) -> Path:
    return _coverage_log(tmp_path_factory.mktemp("refit"), 1006, 20.0)


@pytest.fixture(scope="module")
def seed_1009_50s(tmp_path_factory) -> Path:
    return _coverage_log(tmp_path_factory.mktemp("refit50"), 1009, 50.0)


def _move(text: str, valve: str) -> tuple[float, float]:
    m = re.search(rf"{valve} ([\d.]+) -> ([\d.]+) V", text)
    assert m, text
    return float(m[1]), float(m[2])


def _rms(text: str) -> tuple[int, ...]:
    m = re.search(r"residual RMS P1 (\d+) -> (\d+) Pa, P2 (\d+) -> (\d+) Pa", text)
    assert m, text
    return tuple(int(m[k]) for k in (1, 2, 3, 4))


def test_deadbands_scored_against_the_joint_fit(seed_1006, coarse_rig, tmp_path):
    model, summary = tmp_path / "model.toml", tmp_path / "summary.json"
    res = CliRunner().invoke(app, ["identify", str(seed_1006), "--rig", str(coarse_rig),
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


def _best_fit(log: Path, rig: Rig, settings: IdentifySettings = SETTINGS):
    """Stage 1 on ``log``, then stage 2 from every start ``settings`` allows: stage 1's
    result, the fit kept and the other starts tried."""
    prep = prepare(read_log(log), rig, settings.preprocess)
    st = stack([prep], rig)
    s1 = equation_error(st, rig, settings.equation_error)
    model = PressureModel(rig, prep.dt, settings.output_error)
    return (s1, *best_fit([prep], st, rig, s1, model, settings))


def test_flat_start_refitted_a_grid_step_higher(seed_1006, coarse_rig):
    # without the joint-fit check, stage 2 from the search's deadbands ends with v5's
    # table flat at its start; the refit from a grid step higher must find the truth's
    rig = load_rig(coarse_rig)
    no_joint = dataclasses.replace(SETTINGS, starts=StartsSettings(joint_fit=False))
    _, best, done = _best_fit(seed_1006, rig, no_joint)
    assert [r.kind for r in done] == [FLAT_START], [r.text() for r in done]
    r = done[0]
    assert r.valves == (V5,) and r.kept, r.text()
    truth = load_rig(TRUTH).valves[V5]
    assert truth.deadband - r.db_before[0] > DB_TOL, r.text()
    assert r.db_start[0] == pytest.approx(r.db_before[0] + rig.valves[V5].opening_grid[1])
    assert sum(np.square(r.rms_after)) < sum(np.square(r.rms_before))
    assert best.s1.params.deadbands[V5] == pytest.approx(r.db_start[0])
    dbs, K = best.s2.params.deadbands, best.s2.params.K
    assert abs(dbs[V5] - truth.deadband) < DB_TOL
    assert abs(K[V5][1] - truth.K[1]) < K_TOL * truth.K[-1]
    assert "stage 2 ended with a flat first table segment" in r.text()


def test_fine_grid_finds_the_deadband_without_a_refit(seed_1006):
    # data/rig.toml's knots at 0.25 and 1.5 V follow the truth's curved start, so stage 1's
    # search no longer moves v5's deadband down to match it with a straight segment
    rig = load_rig(DATA / "rig.toml")
    assert rig.valves[V5].opening_grid[:5] == (0.0, 0.25, 0.5, 1.0, 1.5)
    s1, best, done = _best_fit(seed_1006, rig)
    truth = load_rig(TRUTH).valves[V5]
    assert abs(s1.params.deadbands[V5] - truth.deadband) < DB_TOL
    assert abs(best.s2.params.deadbands[V5] - truth.deadband) < DB_TOL
    assert not any(r.kept for r in done), [r.text() for r in done]


def test_flat_start_not_kept_against_a_refit_that_rises_from_its_deadband(seed_1009_50s):
    # v3's table is linear in the truth, so with the 0.25 V first knot the map a grid step
    # lower with a flat first segment fits about as well (2 % higher residual RMS the
    # other way round); that table is not admissible, and the refit is kept
    rig = load_rig(DATA / "rig.toml")
    V3 = 2
    _, best, done = _best_fit(seed_1009_50s, rig)
    flat = [r for r in done if r.kind == FLAT_START]
    assert len(flat) == 1 and V3 in flat[0].valves and flat[0].kept, [r.text() for r in done]
    r = flat[0]
    truth = load_rig(TRUTH).valves[V3]
    assert truth.deadband - r.db_before[r.valves.index(V3)] > 0.2, r.text()
    dbs, K = best.s2.params.deadbands, best.s2.params.K
    assert abs(dbs[V3] - truth.deadband) < DB_TOL
    assert valid_start(K[V3], rig.valves[V3].opening_grid, SETTINGS.equation_error)
    if sum(np.square(r.rms_after)) >= sum(np.square(r.rms_before)):
        assert "its table rises from its deadband" in r.text()


def test_one_criterion_fewest_flat_tables_then_the_lowest_residual():
    def cand(rms: float, flat: tuple[int, ...]) -> Candidate:
        return Candidate(s1=None, s2=SimpleNamespace(rms=(rms, rms)), flat=flat)

    flat_low, rising_high, rising_low = cand(10.0, (V5,)), cand(20.0, ()), cand(5.0, ())
    assert better(rising_high, flat_low) and not better(flat_low, rising_high)
    assert better(rising_low, rising_high) and not better(rising_high, rising_low)
    assert not better(rising_low, rising_low)  # a tie keeps the fit there is
    # the notice says why, for each way the criterion decides
    kw = dict(kind=FLAT_START, valves=(V5,), db_before=(1.9,), db_start=(2.15,))
    texts = {(lo, kept): Refit(rms_before=(10.0, 10.0), rms_after=(5.0, 5.0) if lo
                               else (20.0, 20.0), kept=kept, **kw).text()
             for lo in (True, False) for kept in (True, False)}
    assert texts[True, True].endswith("refit kept")
    assert texts[False, True].endswith("its table rises from its deadband, the first "
                                       "fit's did not")
    assert texts[False, False].endswith("not lower: first fit kept")
    assert texts[True, False].endswith("first fit kept: the refit's table starts flat")
