"""The report groups runs by scenario (trajectory, payload or payload schedule,
disturbance, name): the overrunning-load scenario of the matrix next to the paper's, a
payload schedule, and metrics.json files written before these keys existed."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pvtool.commands.report import ReportOptions, run_report
from pvtool.control.registry import matrix_controllers
from pvtool.control.trajectory import PRESETS
from pvtool.errors import InputError
from pvtool.model.rigfile import load_rig
from pvtool.report import figures as F
from pvtool.report import tables as T
from pvtool.report.build import load_matrix
from pvtool.report.style import report_style
from pvtool.sim.matrix import MatrixSpec, overrunning_case, run_matrix

RIG = Path(__file__).resolve().parents[2] / "data" / "rig.toml"
OVERRUN = "slow_0kg_overrunning-load"
TITLE = "Slow trajectory, no payload, overrunning load"


@pytest.fixture(scope="module")
def overrun_dir(tmp_path_factory) -> Path:
    """The overrunning-load scenario alone, as `simulate --matrix` writes it."""
    out = tmp_path_factory.mktemp("overrun")
    run_matrix(MatrixSpec(load_rig(RIG), (), model_path=RIG, supplies=("constant",),
                          cases=(overrunning_case(PRESETS["slow"]),)), out)
    return out


@pytest.fixture(scope="module")
def full_dir(tmp_path_factory, matrix_dir, overrun_dir, merge_dirs) -> Path:
    """The fixture matrix and the overrunning-load scenario (as in the CLI's matrix)."""
    return merge_dirs([matrix_dir, overrun_dir], tmp_path_factory.mktemp("full") / "runs")


def test_scenarios_grouped_and_ordered(full_dir) -> None:
    m = load_matrix(full_dir)
    # the constant supply's scenarios first, then the load-sensing pump's
    assert [sc.key for sc in m.scenarios] == ["slow_0kg", "slow_25kg", OVERRUN, "fast_0kg",
                                              "fast_25kg", "slow_25kg_ls"]
    sc = m.scenarios[2]
    assert sc.title == TITLE and sc.short == "slow, 0 kg, overrunning load"
    assert sc.name == "overrunning load" and sc.disturbance.values[2] == 1000.0
    assert sc.controllers == matrix_controllers()
    ls = m.scenarios[5]
    assert ls.supply == "load-sensing" and ls.short == "slow, 25 kg, LS"
    assert ls.title == "Slow trajectory, 25 kg payload, load-sensing pump"
    assert [r.label for r in sc.runs.values()] == [f"{OVERRUN}_{c}" for c in sc.controllers]
    assert m.scenarios[0].title == "Slow trajectory, no payload"  # the paper's unchanged


def _cell(table: T.Table, row: str, column: str, first: str | None = None) -> str:
    j = table.columns.index(column)
    for r in table.rows:
        if (first is None and r[0] == row) or (first is not None and r[:2] == (first, row)):
            return r[j]
    raise KeyError(row)


def test_report_shows_the_overrunning_scenario(full_dir, overrun_dir, tmp_path) -> None:
    out = tmp_path / "r.html"
    res = run_report(ReportOptions(overrun_dir, (out,), None, "2024-01-02", False))
    assert not res.notices, res.notices  # stored metrics equal the recomputed ones
    text = out.read_text()
    assert f'id="scenario-{OVERRUN}"' in text and f'id="table-scenario-{OVERRUN}"' in text
    assert TITLE in text and "1000@2" in text  # the disturbance is stated
    m = load_matrix(full_dir)
    tab = T.scenario_table(m.scenarios[2])
    f = pd.read_csv(full_dir / f"{OVERRUN}_offside.csv")
    shown = float(_cell(tab, "max |z1|", "off-side ARC"))
    assert shown == pytest.approx(np.abs(f["z1"]).max() * 1e3, rel=5e-3)
    assert "1000@2" in tab.note and "R1-R3" in tab.note
    comp = T.comparison_table(m)
    assert len(comp.rows) == len(m.scenarios) * 2 == 6 * 2 and "T1-T6" in comp.note
    short = "slow, 0 kg, overrunning load"
    n = int(_cell(comp, "off-side ARC", "mode changes", first=short))
    assert n == np.count_nonzero(np.diff(f["mode"].to_numpy()))
    assert len(T.summary_table(m).rows) == 6 * len(matrix_controllers())


def test_scenario_figure_shows_the_plant_inputs_only_when_they_change(full_dir) -> None:
    m = load_matrix(full_dir)
    with report_style():
        plain = F.scenario_figure(m.scenarios[0])
        over = F.scenario_figure(m.scenarios[2])
    assert len(plain.axes) == 5
    assert len(over.axes) == 6
    ax = over.axes[5]
    assert "disturbance torque" in ax.get_ylabel() and "(N m)" in ax.get_ylabel()
    y = ax.lines[0].get_ydata()
    f = pd.read_csv(full_dir / f"{OVERRUN}_offside.csv")
    assert np.array_equal(y, f["T_dist"].to_numpy())


def test_payload_schedule_is_its_own_scenario(matrix_dir, tmp_path) -> None:
    """Runs with a payload schedule form a scenario of their own (files relabelled here:
    the report takes every figure from the CSVs)."""
    d = tmp_path / "m"
    d.mkdir()
    doc = json.loads((matrix_dir / "metrics.json").read_text())
    for p in matrix_dir.glob("*.csv"):
        (d / p.name).symlink_to(p)
    for c in matrix_controllers():
        src = matrix_dir / f"slow_25kg_{c}.csv"
        label = f"slow_0kg@0s+25kg@4.8s_{c}"
        (d / f"{label}.csv").symlink_to(src)
        entry = dict(next(r for r in doc["runs"] if r["label"] == f"slow_25kg_{c}"))
        entry.update(label=label, file=f"{label}.csv", payload="0@0,25@4.8", payload_kg=0.0,
                     scenario="slow_0kg@0s+25kg@4.8s")
        doc["runs"].append(entry)
    (d / "metrics.json").write_text(json.dumps(doc))
    m = load_matrix(d)
    keys = [sc.key for sc in m.scenarios]
    assert keys[:5] == ["slow_0kg", "slow_0kg@0s+25kg@4.8s", "slow_25kg", "fast_0kg",
                        "fast_25kg"]
    sc = m.scenarios[1]
    assert sc.title == "Slow trajectory, payload 0 kg \u2192 25 kg at 4.8 s"
    assert sc.payload_kg == 0.0 and sc.payload.values == (0.0, 25.0)
    # payload_kg must be the schedule's value at t = 0
    bad = json.loads((d / "metrics.json").read_text())
    bad["runs"][-1]["payload_kg"] = 25.0
    (d / "metrics.json").write_text(json.dumps(bad))
    last = len(bad["runs"]) - 1
    with pytest.raises(InputError, match=rf"runs\[{last}\]\.payload_kg"):
        load_matrix(d)
    bad["runs"][-1].update(payload_kg=0.0, payload="0@0,25")
    (d / "metrics.json").write_text(json.dumps(bad))
    with pytest.raises(InputError, match=rf"runs\[{last}\]\.payload"):
        load_matrix(d)


def test_metrics_json_without_the_scenario_keys_still_loads(full_dir, tmp_path) -> None:
    """A run list written before payload schedules existed (no scenario, name, payload,
    disturbance keys) is the paper's matrix as before."""
    d = tmp_path / "old"
    d.mkdir()
    doc = json.loads((full_dir / "metrics.json").read_text())
    doc["runs"] = [r for r in doc["runs"] if not r["name"] and r["supply"] == "constant"]
    for r in doc["runs"]:
        for k in ("scenario", "name", "payload", "disturbance", "supply"):
            r.pop(k)
        (d / r["file"]).symlink_to((full_dir / r["file"]).resolve())
    (d / "metrics.json").write_text(json.dumps(doc))
    m = load_matrix(d)
    assert [sc.key for sc in m.scenarios] == ["slow_0kg", "slow_25kg", "fast_0kg",
                                              "fast_25kg"]
    shutil.rmtree(d)
