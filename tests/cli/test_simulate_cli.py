"""The real `pvtool simulate` command through typer's CliRunner: outputs and bad input."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.model.rigfile import load_rig, save_rig

DATA = Path(__file__).resolve().parents[2] / "data"
RIG = DATA / "rig.toml"
runner = CliRunner()


def _invoke(*args: str):
    return runner.invoke(app, list(args), catch_exceptions=False)


def _assert_user_error(res, *needles: str, code: int = 2) -> None:
    assert res.exit_code == code, res.output
    assert "Traceback" not in res.output
    err_lines = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert len(err_lines) == 1, res.output
    for n in needles:
        assert n in err_lines[0], (n, err_lines[0])


def test_simulate_writes_csv_and_summary(tmp_path):
    out = tmp_path / "run.csv"
    res = _invoke("simulate", "--model", str(RIG), "--controller", "position",
                  "--trajectory", "fast", "--payload", "0", "--out", str(out))
    assert res.exit_code == 0, res.output
    assert "fast_0kg_position" in res.output and "max|z1|" in res.output
    df = pd.read_csv(out, comment="#")
    assert len(df) == 6000
    for col in ("t", "q", "qd", "P1", "P2", "Pp", "x1", "v5", "Qv3", "Qs", "E_supply",
                "E_ls_anticipated", "z1"):
        assert col in df
    assert df["t"].iloc[-1] == pytest.approx(5.999)
    # the boom went up and came back (the run did something physical)
    assert df["q"].max() > df["q"].iloc[0] + 0.5


def test_existing_output_needs_force(tmp_path):
    out = tmp_path / "run.csv"
    out.write_text("keep me")
    res = _invoke("simulate", "--model", str(RIG), "--controller", "position", "--trajectory",
                  "fast", "--out", str(out))
    _assert_user_error(res, str(out), "--force")
    assert out.read_text() == "keep me"
    res = _invoke("simulate", "--model", str(RIG), "--controller", "position", "--trajectory",
                  "fast", "--out", str(out), "--force")
    assert res.exit_code == 0, res.output
    assert out.read_text().startswith("# pvtool")


def test_output_never_overwrites_input(tmp_path):
    rig = tmp_path / "rig.toml"
    rig.write_bytes(RIG.read_bytes())
    res = _invoke("simulate", "--model", str(rig), "--controller", "position", "--out",
                  str(rig), "--force")
    _assert_user_error(res, "overwrite an input")
    assert rig.read_bytes() == RIG.read_bytes()


def test_payload_and_disturbance_schedules_reach_the_csv(tmp_path):
    out = tmp_path / "run.csv"
    res = _invoke("simulate", "--model", str(RIG), "--controller", "position",
                  "--payload", "0@0,25@4.8", "--disturbance", "0@0,0@1,300@2,300@3,0@4",
                  "--out", str(out))
    assert res.exit_code == 0, res.output
    assert "slow_0kg@0s+25kg@4.8s_T0Nm@0s+0Nm@1s+300Nm@2s+300Nm@3s+0Nm@4s_position" \
        in res.output
    df = pd.read_csv(out, comment="#")
    t = df["t"].to_numpy()
    assert (df["mL"][t < 4.8 - 1e-9] == 0).all() and (df["mL"][t >= 4.8 - 1e-9] == 25).all()
    assert df["T_dist"][np.isclose(t, 1.5)].item() == pytest.approx(150.0)
    assert df["T_dist"][np.isclose(t, 2.5)].item() == 300.0 and df["T_dist"].iloc[-1] == 0.0
    for col in ("Qc1", "Qc2"):
        assert col in df and (df[col] >= 0).all()
    # a plain number still works and is a constant
    res = _invoke("simulate", "--model", str(RIG), "--controller", "position", "--payload",
                  "25", "--disturbance", "-50", "--out", str(out), "--force")
    assert res.exit_code == 0 and "slow_25kg_T-50Nm_position" in res.output, res.output
    df = pd.read_csv(out, comment="#")
    assert (df["mL"] == 25).all() and (df["T_dist"] == -50).all()


@pytest.mark.parametrize("args,needles", [
    (["--payload", "-1"], ["--payload"]),
    (["--payload", "0@0,-3@1"], ["--payload", "negative"]),
    (["--payload", "0@0,25@5,30@4"], ["--payload", "increase"]),
    (["--payload", "0@0;25@4.8"], ["--payload"]),
    (["--payload", "25@4.8"], ["--payload", "0 s"]),
    (["--disturbance", "0@0,100@1,50@1"], ["--disturbance", "increase"]),
    (["--disturbance", "lots"], ["--disturbance", "not a number"]),
    (["--disturbance", "0@0,900"], ["--disturbance", "value@time"]),
    (["--matrix", "--payload", "25"], ["--payload", "--matrix"]),
    (["--controller", "magic"], ["--controller", "offside"]),
    (["--trajectory", "nosuch"], ["nosuch"]),
])
def test_bad_options(tmp_path, args, needles):
    res = _invoke("simulate", "--model", str(RIG), "--out", str(tmp_path / "r.csv"), *args)
    _assert_user_error(res, *needles)
    assert not (tmp_path / "r.csv").exists()


def test_bad_rig_files(tmp_path):
    res = _invoke("simulate", "--model", str(tmp_path / "missing.toml"), "--out",
                  str(tmp_path / "r.csv"))
    _assert_user_error(res, "missing.toml")
    rig = load_rig(RIG)
    bad = dataclasses.replace(rig, cylinder=dataclasses.replace(rig.cylinder, A1=-1.0))
    path = tmp_path / "neg.toml"
    save_rig(bad, path)
    res = _invoke("simulate", "--model", str(path), "--out", str(tmp_path / "r.csv"))
    _assert_user_error(res, "neg.toml", "cylinder.A1")
    garbage = tmp_path / "garbage.toml"
    garbage.write_bytes(b"\x00\xff\xfe not toml")
    res = _invoke("simulate", "--model", str(garbage), "--out", str(tmp_path / "r.csv"))
    _assert_user_error(res, "garbage.toml")


def test_diverging_run_exits_1_naming_time_and_state(tmp_path):
    rig = load_rig(RIG)
    big = tuple(dataclasses.replace(v, K=tuple(k * 50 for k in v.K)) for v in rig.valves)
    plant = tmp_path / "big.toml"
    save_rig(dataclasses.replace(rig, valves=big), plant)
    out = tmp_path / "r.csv"
    res = _invoke("simulate", "--model", str(RIG), "--plant", str(plant), "--controller",
                  "position", "--trajectory", "fast", "--out", str(out))
    _assert_user_error(res, "diverged at t =", "P1 = ", "Pa outside", code=1)
    assert not out.exists()


def test_version():
    res = _invoke("--version")
    assert res.exit_code == 0 and res.output.startswith("pvtool ")
