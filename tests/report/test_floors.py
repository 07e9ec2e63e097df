"""``pvtool report --floor``: the energy-floor table through the real CLI, on the small
fixture matrix, with floor.json files written here in the layout ``pvtool floor`` writes
(pvtool.commands.floor.floor_document; no optimisation). The expected percentages come
from the folder's metrics.json, not from the report's code."""

from __future__ import annotations

import json
import re
from pathlib import Path

from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.sim.floor import FLOOR_FORMAT, FloorSettings


def _floor_doc(scenario: str, E_resim: float, valid: bool = True,
               model_sha256: str | None = None) -> dict:
    """The fields of floor.json (pvtool.commands.floor.floor_document) the report reads,
    with the others as that function writes them; ``model_sha256`` None: a file from
    before pvtool recorded it."""
    extra = {} if model_sha256 is None else {"model_sha256": model_sha256}
    return {**extra, "format": FLOOR_FORMAT, "pvtool": "test", "model": "data/rig.toml",
            "scenario": scenario, "warm_start_controller": "offside",
            "settings": {"tolerance": FloorSettings().tolerance, "max_iter": 300},
            "E_floor": E_resim, "E_resim": E_resim, "E_warm": 0.0, "warm_above_floor": 0.0,
            "valid": valid, "start": "regeneration",
            "status": "Maximum_Iterations_Exceeded", "success": False, "iterations": 300,
            "max_error_nodes": 9.0e-4, "max_error_resim": 9.1e-4 if valid else 2.5e-3,
            "wall_time": 1.0, "phases": [], "schedule": {"t": [0.0], "commands": [[0.0] * 5]}}


def _energy(runs_dir: Path, scenario: str, controller: str) -> float:
    doc = json.loads((runs_dir / "metrics.json").read_text())
    (run,) = [r for r in doc["runs"] if r["scenario"] == scenario
              and r["controller"] == controller]
    return run["metrics"]["E_supply"]


def _model_sha(runs_dir: Path) -> str:
    return json.loads((runs_dir / "metrics.json").read_text())["model"]["sha256"]


def _table_rows(html: str) -> list[str]:
    table = html[html.index('id="table-floor"'):]
    return re.findall(r"<tr>(.*?)</tr>", table[:table.index("</table>")], re.S)


def test_report_shows_each_controller_above_the_floor(tmp_path, small_matrix_dir):
    E_off = _energy(small_matrix_dir, "slow_25kg", "offside")
    E_conv = _energy(small_matrix_dir, "slow_25kg", "conventional")
    floors = tmp_path / "floors"
    floors.mkdir()
    (floors / "slow.json").write_text(json.dumps(_floor_doc(
        "slow_25kg", E_off / 1.25, model_sha256=_model_sha(small_matrix_dir))))
    (floors / "fast.json").write_text(json.dumps(_floor_doc("fast_0kg", 1000.0)))
    out = tmp_path / "report.html"
    res = CliRunner().invoke(app, ["report", str(small_matrix_dir), "--floor", str(floors),
                                   "--out", str(out), "--generated", "2024-01-02"])
    assert res.exit_code == 0, res.output
    assert "fast.json: scenario 'fast_0kg' is not in the run folder" in res.output
    html = out.read_text()
    rows = _table_rows(html)
    assert len(rows) == 2  # the header and slow_25kg; no row for the stray floor
    assert "+25.0 %" in rows[1]
    assert f"{(E_conv / (E_off / 1.25) - 1) * 100:+.1f} %" in rows[1]
    assert "upper bound of the true minimum" in html
    assert str(floors / "slow.json") in html  # listed with its sha256 among the inputs


def test_floors_of_another_model_or_that_do_not_track(tmp_path, small_matrix_dir):
    """A floor of another model file is left out with a notice; one whose re-simulation
    does not track is shown as no floor, without percentages; one from before the model
    was recorded is shown with a notice."""
    from pvtool.report.build import load_inputs
    from pvtool.report.floors import floor_table

    sha = _model_sha(small_matrix_dir)
    paths = []
    for name, doc in (("other.json", _floor_doc("slow_25kg", 500.0, model_sha256="0" * 64)),
                      ("ls.json", _floor_doc("slow_25kg_ls", 500.0, False, sha)),
                      ("old.json", _floor_doc("slow_25kg", 500.0))):
        paths.append(tmp_path / name)
        paths[-1].write_text(json.dumps(doc))
    inputs = load_inputs(small_matrix_dir, None, "2024-01-02", "test", tuple(paths[:2]))
    assert any("other.json: computed for another model file" in n for n in inputs.notices)
    table = floor_table(inputs.floors, inputs.matrix)
    assert len(table.rows) == 1 and table.rows[0][0].startswith("slow, 25 kg")
    assert "not a floor" in table.rows[0][2]
    assert all(c.endswith("(no floor to compare)") for c in table.rows[0][4:])
    old = load_inputs(small_matrix_dir, None, "2024-01-02", "test", (paths[2],))
    assert any("old.json: its model file is not recorded" in n for n in old.notices)
    assert len(floor_table(old.floors, old.matrix).rows) == 1


def test_bad_floor_file_exits_2(tmp_path, small_matrix_dir):
    bad = tmp_path / "floor.json"
    doc = _floor_doc("slow_25kg", 100.0)
    del doc["E_resim"]
    bad.write_text(json.dumps(doc))
    out = tmp_path / "report.html"
    res = CliRunner().invoke(app, ["report", str(small_matrix_dir), "--floor", str(bad),
                                   "--out", str(out)])
    assert res.exit_code == 2, res.output
    assert "floor.json: missing key 'E_resim'" in res.output
    assert "Traceback" not in res.output
    assert not out.exists()
