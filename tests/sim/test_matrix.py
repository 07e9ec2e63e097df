"""The scenario matrix: file names, metrics.json contents, metrics recomputed from the
CSVs, and byte-identical outputs for identical inputs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.control.registry import get_spec, matrix_controllers
from pvtool.control.trajectory import PRESETS
from pvtool.model.rigfile import load_rig
from pvtool.sim.matrix import MatrixSpec, run_matrix

RIG = Path(__file__).resolve().parents[2] / "data" / "rig.toml"


@pytest.fixture(scope="module")
def fast_matrix(tmp_path_factory):
    out = tmp_path_factory.mktemp("m1")
    res = run_matrix(MatrixSpec(load_rig(RIG), (PRESETS["fast"],), model_path=RIG,
                                payloads=(0.0,), supplies=("constant",)), out)
    return out, res


def test_files_and_metrics_document(fast_matrix):
    out, res = fast_matrix
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([*(f"fast_0kg_{c}.csv" for c in matrix_controllers()),
                            "metrics.json"])
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["model"]["path"] == str(RIG) and len(doc["model"]["sha256"]) == 64
    assert [r["controller"] for r in doc["runs"]] == list(matrix_controllers())
    assert {r["supply"] for r in doc["runs"]} == {"constant"}
    for r in doc["runs"]:
        frame = pd.read_csv(out / r["file"])
        for col in ("q_d", "z1", "P_Ld", "mode", "mode_name", "Q_off", "th1", "th6", "thp1"):
            assert col in frame, col
        # metrics.json figures are those of the CSV, recomputed independently here
        z1 = frame["z1"].to_numpy()
        m = r["metrics"]
        assert m["max_abs_z1"] == pytest.approx(np.abs(z1).max(), rel=1e-8)
        assert m["final_abs_z1"] == pytest.approx(abs(z1[-1]), rel=1e-6, abs=1e-15)
        E = np.trapezoid(6.895e6 * (frame["Qv2"] + frame["Qv4"]), frame["t"])
        assert m["E_supply"] == pytest.approx(E, rel=2e-3)
        assert sum(m["time_in_mode"].values()) == pytest.approx(m["duration"], rel=1e-9)
        assert set(frame["mode_name"]) <= set(m["time_in_mode"])
        # the estimates' swings with the controller's bounds: the regulators' on the
        # programmable valve only
        regulators = {"thp1", "thp2"} if get_spec(r["controller"]).plant_kind == \
            "programmable" else set()
        assert set(m["estimate_swing_counts"]) == {f"th{i}" for i in range(1, 7)} | regulators
        assert m["estimate_swings"] == max(m["estimate_swing_counts"].values())


def test_identical_inputs_give_identical_bytes(fast_matrix, tmp_path):
    out, _ = fast_matrix
    run_matrix(MatrixSpec(load_rig(RIG), (PRESETS["fast"],), model_path=RIG, payloads=(0.0,),
                          supplies=("constant",)), tmp_path)
    for p in out.iterdir():
        assert (tmp_path / p.name).read_bytes() == p.read_bytes(), p.name


def test_cli_matrix_refuses_to_overwrite(fast_matrix):
    out, _ = fast_matrix
    before = (out / "metrics.json").read_bytes()
    res = CliRunner().invoke(app, ["simulate", "--model", str(RIG), "--matrix", "--out",
                                   str(out)])
    assert res.exit_code == 2 and "--force" in res.output
    assert (out / "metrics.json").read_bytes() == before


def test_cli_matrix_writes_every_run(tmp_path):
    out = tmp_path / "runs"
    res = CliRunner().invoke(app, ["simulate", "--model", str(RIG), "--matrix", "--out",
                                   str(out)], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    # the paper's 4 scenarios and the overrunning-load one for every matrix controller,
    # on both supplies
    n = 5 * 2 * len(matrix_controllers())
    assert f"{n} runs in" in res.output and "fast_25kg_conventional" in res.output
    assert "slow_0kg_overrunning-load_offside" in res.output
    assert "fast_25kg_ls_conventional-matched" in res.output
    doc = json.loads((out / "metrics.json").read_text())
    assert sorted(r["file"] for r in doc["runs"]) == sorted(
        p.name for p in out.glob("*.csv"))
    assert len(doc["runs"]) == n
    over = [r for r in doc["runs"] if r["name"] == "overrunning load"]
    k = len(matrix_controllers())
    assert [r["controller"] for r in over] == 2 * list(matrix_controllers())
    assert [r["supply"] for r in over] == k * ["constant"] + k * ["load-sensing"]
    for r in over:
        assert r["scenario"] == ("slow_0kg_overrunning-load"
                                 + ("_ls" if r["supply"] == "load-sensing" else ""))
        assert r["trajectory"] == "slow"
        assert r["payload"] == "0" and r["payload_kg"] == 0.0
        assert r["disturbance"] == "0@0,0@1,1000@2,1000@3,0@4,0@5.5,1000@6.5,1000@7.5,0@8.5"
        frame = pd.read_csv(out / r["file"])
        assert frame["T_dist"].max() == 1000.0 and (frame["mL"] == 0.0).all()
