"""The report's energy-floor page (``pvtool report --floor``, pvtool.report.floors): each
controller's supply energy above the floor, recomputed here from metrics.json; floors
that are not floors, of other scenarios or of another model; bad floor files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from test_tables import html_tables
from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.report.build import load_inputs
from pvtool.report.floors import floor_table

runner = CliRunner()


def _floor(path: Path, model: str, scenario: str, E: float, valid: bool = True,
           **change) -> Path:
    """A floor.json with the fields pvtool floor writes (pvtool.commands.floor)."""
    doc = {"format": 1, "pvtool": "test", "model": model, "scenario": scenario,
           "warm_start_controller": "offside", "settings": {"tolerance": 1e-3},
           "E_floor": E, "E_resim": E, "E_warm": 2 * E, "warm_above_floor": 1.0,
           "valid": valid, "start": "regeneration", "status": "Maximum_Iterations_Exceeded",
           "success": False, "iterations": 150, "max_error_nodes": 9e-4,
           "max_error_resim": 9.2e-4 if valid else 3.3e-3, "wall_time": 1.0,
           "phases": [], "schedule": {"t": [0.0], "commands": [[0.0] * 5]}}
    doc.update(change)
    path.write_text(json.dumps(doc))
    return path


@pytest.fixture(scope="module")
def stored(small_matrix_dir):
    """metrics.json of the small matrix: its model file and each run's stored E_supply."""
    doc = json.loads((small_matrix_dir / "metrics.json").read_text())
    return doc["model"]["path"], {(r["scenario"], r["controller"]): r["metrics"]["E_supply"]
                                  for r in doc["runs"]}


def test_report_shows_each_controller_above_the_floor(small_matrix_dir, stored, tmp_path):
    model, E = stored
    controllers = [c for s, c in E if s == "slow_25kg"]
    floor = 0.7 * min(E["slow_25kg", c] for c in controllers)
    f1 = _floor(tmp_path / "slow.json", model, "slow_25kg", floor)
    f2 = _floor(tmp_path / "fast.json", model, "fast_0kg", floor)  # not in the matrix
    res = runner.invoke(app, ["report", str(small_matrix_dir), "--out", str(tmp_path / "r.html"),
                              "--floor", str(f1), "--floor", str(f2),
                              "--generated", "2024-01-02"])
    assert res.exit_code == 0, res.output
    assert "fast.json: scenario 'fast_0kg' is not in the run matrix" in res.output
    table = html_tables(tmp_path / "r.html")["table-energy-floor"]
    assert len(table["rows"]) == 1
    row = dict(zip(table["columns"], table["rows"][0], strict=True))
    assert row["scenario"] == "slow, 25 kg"
    assert float(row["floor (kJ)"]) == pytest.approx(floor * 1e-3, rel=5e-3)
    cells = [v for k, v in row.items() if k.endswith("kJ (above the floor)")]
    assert len(cells) == len(controllers) >= 2
    want = sorted(f"({100 * (E['slow_25kg', c] - floor) / floor:+.1f} %)" for c in controllers)
    assert sorted(c.split(" ", 1)[1] for c in cells) == want
    inputs_table = html_tables(tmp_path / "r.html")["table-inputs"]
    assert any(str(f1) in " ".join(r) for r in inputs_table["rows"])


def test_a_floor_that_does_not_track_is_not_a_floor(small_matrix_dir, stored, tmp_path):
    model, _ = stored
    f = _floor(tmp_path / "f.json", model, "slow_25kg", 1.0e4, valid=False)
    inputs = load_inputs(small_matrix_dir, None, "2024-01-02", "test", (f,))
    table = floor_table(inputs.matrix, inputs.floors)
    assert table is not None
    cells = table.rows[0][4:]
    assert cells and all("not a floor: it tracks within 3.3 mrad, not 1" in c for c in cells)


def test_a_floor_of_another_model_is_not_shown(small_matrix_dir, tmp_path):
    other = tmp_path / "other.toml"
    other.write_text("# another model\n")
    f = _floor(tmp_path / "f.json", str(other), "slow_25kg", 1.0e4)
    inputs = load_inputs(small_matrix_dir, None, "2024-01-02", "test", (f,))
    assert inputs.floors == () and floor_table(inputs.matrix, inputs.floors) is None
    assert any("computed for the model" in n and "not shown" in n for n in inputs.notices)


@pytest.mark.parametrize("change,words", [({"E_resim": None}, "'E_resim' has None"),
                                          ({"format": 2}, "floor format 2"),
                                          ({"valid": "yes"}, "'valid' has 'yes'")])
def test_bad_floor_file_exits_2_naming_file_and_key(small_matrix_dir, tmp_path, change,
                                                    words):
    f = _floor(tmp_path / "bad.json", "m.toml", "slow_25kg", 1.0, **change)
    res = runner.invoke(app, ["report", str(small_matrix_dir), "--out",
                              str(tmp_path / "r.html"), "--floor", str(f)])
    assert res.exit_code == 2, res.output
    assert "bad.json" in res.output and words in res.output
    assert not (tmp_path / "r.html").exists()


def test_floor_file_without_a_key_exits_2(small_matrix_dir, tmp_path):
    missing = _floor(tmp_path / "short.json", "m.toml", "slow_25kg", 1.0)
    doc = json.loads(missing.read_text())
    del doc["max_error_resim"]
    missing.write_text(json.dumps(doc))
    res = runner.invoke(app, ["report", str(small_matrix_dir), "--out",
                              str(tmp_path / "r.html"), "--floor", str(missing)])
    assert res.exit_code == 2 and "short.json: key 'max_error_resim' missing" in res.output
