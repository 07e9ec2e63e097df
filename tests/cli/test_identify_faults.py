"""Identification results on a short real log, through the real CLI: an
estimate the data do not determine says so (never "+- 0"), a full disk leaves
neither model.toml nor summary.json, and the same log gives the same bytes."""

from __future__ import annotations

import json
import os
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.identify.estimation.shooting import Parametrisation
from pvtool.identify.parameters import (
    AT_BOUND,
    ESTIMATED,
    FROM_STAGE1,
    NOMINAL,
    NOT_DETERMINED,
    WITH_STDERR,
)
from pvtool.identify.results.summary import IdentificationSummary
from pvtool.identify.uncertainty.status import parameter_status
from pvtool.model.rigfile import load_rig
from pvtool.synth.logs import LogSpec, SynthSettings, synthesize_logs

DATA = Path(__file__).resolve().parents[2] / "data"
RIG = DATA / "rig.toml"
runner = CliRunner()
#: 5 s of the synthetic excitation: too little for some estimates (knots of v2 and v3
#: are not determined).
SHORT = LogSpec("short.csv.gz", 5.0, 25.0, q0=-0.2)


@pytest.fixture(scope="module")
def short_log(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("short")
    (path,) = synthesize_logs(load_rig(RIG), load_rig(DATA / "truth.toml"), out,
                              SynthSettings(specs=(SHORT,)))
    return path


def _identify(log: Path, out: Path, summary: Path):
    return runner.invoke(app, ["identify", str(log), "--rig", str(RIG), "--out", str(out),
                               "--summary", str(summary)])


def test_disk_full_leaves_neither_output(short_log, small_disk):
    (small_disk / "filler").write_bytes(b"x" * (200 * 1024 - 3 * 4096))
    model, summary = small_disk / "model.toml", small_disk / "summary.json"
    res = _identify(short_log, model, summary)
    assert res.exit_code == 1, res.output
    errors = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert errors == [f"error: no space left writing {summary}"], res.output
    assert sorted(os.listdir(small_disk)) == ["filler"]  # model.toml was not left alone


def test_the_same_log_gives_the_same_bytes(short_log, tmp_path, monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    outs = []
    for name in ("a", "b"):
        model, summary = tmp_path / name / "model.toml", tmp_path / name / "summary.json"
        res = _identify(short_log, model, summary)
        assert res.exit_code == 0, res.output
        doc = json.loads(summary.read_text())
        doc.pop("timing_s")  # the stages' wall times
        outs.append((model.read_bytes(), doc))
    assert outs[0][0] == outs[1][0]
    assert outs[0][1] == outs[1][1]
    assert b'date = "2023-11-14"' in outs[0][0]


def _se_cell(status: str, se: float | None, scale: float = 1.0) -> str:
    """A report table's standard-error cell for an estimate stage 2 did not determine."""
    from pvtool.report.style import fmt_sig
    return status if status == NOT_DETERMINED else f"{fmt_sig(se * scale, 2)} ({status})"


def test_undetermined_estimates_say_so(short_log, tmp_path):
    """Estimates stage 2 does not determine say so: "not determined" without a standard
    error, or, kept from stage 1 or nominal, with the standard error of stage 1 or of the
    design range and its source; never "+- 0"."""
    from pvtool.report.tables import K_TO_LPM_AT_1MPA, ident_knot_table, ident_parameter_table
    model, summary = tmp_path / "model.toml", tmp_path / "summary.json"
    res = _identify(short_log, model, summary)
    assert res.exit_code == 0, res.output
    assert not re.search(r"\+- 0(?![.\d])", res.output), res.output
    doc = json.loads(summary.read_text())
    s = IdentificationSummary.from_dict(doc, summary)
    kept = (NOT_DETERMINED, FROM_STAGE1, NOMINAL)
    dead = [n for n, v in s.valves.items() if v.deadband.status in kept]
    knots = [(n, j) for n, v in s.valves.items() for j, st in enumerate(v.K_status)
             if st in kept]
    assert dead or knots, "the short log was meant to leave an estimate to stage 1"
    for v in s.valves.values():
        for st, se in zip(v.K_status, v.K_stderr, strict=True):
            assert (st in WITH_STDERR) == (se is not None), (st, se)
    ident = tomllib.loads(model.read_text())["identification"]
    rows = {r[0]: r for r in ident_parameter_table(s).rows}
    for name in dead:  # the command line, model file and report say so; "+- 0" before
        db = s.valves[name].deadband
        line = next(ln for ln in res.output.splitlines() if ln.startswith(name))
        assert db.text(".3f") in line and f"({db.status})" in line
        assert ident["valves"][name]["deadband_status"] == db.status
        assert np.isnan(ident["valves"][name]["deadband_stderr"]) == (db.stderr is None)
        if s.valves[name].identified:  # the report says "not identified" otherwise
            assert rows[f"{name} deadband"][3] == _se_cell(db.status, db.stderr)
    for name, j in knots:
        v = s.valves[name]
        assert ident["valves"][name]["K_status"][j] == v.K_status[j]
        assert np.isnan(ident["valves"][name]["K_stderr"][j]) == (v.K_stderr[j] is None)
        assert ident_knot_table(name, v).rows[j][2] == _se_cell(
            v.K_status[j], v.K_stderr[j], K_TO_LPM_AT_1MPA)
    for name, v in s.valves.items():
        for row in ident_knot_table(name, v).rows:
            assert row[2] not in ("0", "0.0"), (name, row)  # no standard error of 0
    # the factor on stage 1's covariance (twostep.discrepancy_scale): summary.json, the
    # command line and the model file's note give the same figure
    scale = s.stage2.stage1_cov_scale
    assert scale == doc["stage2"]["stage1_cov_scale"] and scale > 1.0, scale
    assert f"values kept from stage 1: its covariance x {scale:.3g} " in res.output
    assert f"(its covariance x {scale:.3g}, from its discrepancy with stage 2)" in ident["note"]
    # the grid term (gridterm): the same count and largest share in summary.json and the
    # command line; the model file's note says the knots' SEs include it
    n, rel = s.stage2.grid_knots, s.stage2.grid_se_rel_max
    assert n == doc["stage2"]["grid_knots"] and rel == doc["stage2"]["grid_se_rel_max"]
    assert n > 0 and 0.0 < rel < 1.0, (n, rel)
    assert (f"table knots: the SE of {n} includes the grid term (the tables' curvature between "
            f"knots), at most {100 * rel:.2g} % of the valve's full-open gain") in res.output
    assert "knot SEs include the grid term" in ident["note"]


def _par(lb, ub, M=None) -> Parametrisation:
    n = len(lb)
    return Parametrisation(p0=np.zeros(n), M=np.eye(n) if M is None else M,
                           lb=np.asarray(lb, float), ub=np.asarray(ub, float),
                           theta0=np.zeros(n), kind=np.zeros(n, int), valve=np.zeros(n, int))


def test_parameter_status_at_bound_singular_and_estimated():
    par = _par([0.0, 0.0, 0.0], [1.0, 1.0, 1.0])
    H = np.array([[2.0, 0.0, 0.0], [0.0, 1.0, 1.0], [0.0, 1.0, 1.0]])  # 2 and 3 collinear
    assert parameter_status(par, np.array([0.5, 0.5, 0.5]), H) == [ESTIMATED,
                                                                    NOT_DETERMINED,
                                                                    NOT_DETERMINED]
    assert parameter_status(par, np.array([1.0, 0.5, 0.5]), np.eye(3))[0] == AT_BOUND
    assert parameter_status(par, np.array([0.0, 0.5, 0.5]), np.eye(3))[0] == AT_BOUND
    # An entry of p no free parameter sets (frozen) is not determined.
    par2 = _par([0.0], [1.0], M=np.array([[1.0], [0.0]]))
    assert parameter_status(par2, np.array([0.5]), np.eye(1)) == [ESTIMATED, NOT_DETERMINED]


def test_summary_without_status_reads_a_zero_error_as_not_determined(tmp_path):
    from pvtool.identify.parameters import Estimate, status_of
    assert status_of(0.0, None) == NOT_DETERMINED and status_of(0.1, None) == ESTIMATED
    assert Estimate(1.94, 0.0, 2.0, True).text() == "1.940 (not determined)"
    assert Estimate(1.94, None, 2.0, True, AT_BOUND).text() == "1.940 (at bound)"
    assert Estimate(1.94, 0.012, 2.0, True).text() == "1.940 +- 0.012"
