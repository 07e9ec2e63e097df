"""Fuzzing the CLI with mutated rig TOML files: never a traceback, never a silent success
on a file that does not say what was simulated."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.model.rigfile import load_rig

DATA = Path(__file__).resolve().parents[2] / "data"
RIG_BYTES = (DATA / "rig.toml").read_bytes()
SHORT = """[trajectory]
name = "short"
q0 = -0.2
dq = 0.05
vmax = 0.2
amax = 1.0
jmax = 20.0
t_up = 0.05
t_down = 0.7
t_end = 1.3
"""
runner = CliRunner()


def _mutate(data: bytes, kind: str, pos: int, byte: int) -> bytes:
    pos = pos % max(len(data), 1)
    if kind == "truncate":
        return data[:pos]
    if kind == "flip":
        return data[:pos] + bytes([byte]) + data[pos + 1:]
    if kind == "delete_line":
        lines = data.split(b"\n")
        del lines[pos % len(lines)]
        return b"\n".join(lines)
    lines = data.split(b"\n")  # swap two lines
    i, j = pos % len(lines), (pos * 7 + byte) % len(lines)
    lines[i], lines[j] = lines[j], lines[i]
    return b"\n".join(lines)


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(kind=st.sampled_from(["truncate", "flip", "delete_line", "swap"]),
       pos=st.integers(0, 20000), byte=st.integers(0, 255))
def test_mutated_rig_never_tracebacks(tmp_path_factory, kind, pos, byte):
    tmp = tmp_path_factory.mktemp("fuzz")
    rig = tmp / "rig.toml"
    rig.write_bytes(_mutate(RIG_BYTES, kind, pos, byte))
    traj = tmp / "short.toml"
    traj.write_text(SHORT)
    out = tmp / "run.csv"
    res = runner.invoke(app, ["simulate", "--model", str(rig), "--trajectory", str(traj),
                              "--controller", "position", "--out", str(out)],
                        catch_exceptions=False)
    assert "Traceback" not in res.output
    assert "internal error" not in res.output, res.output
    assert res.exit_code in (0, 1, 2), res.output
    if res.exit_code == 2:
        errors = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
        assert len(errors) == 1 and str(rig) in errors[0], res.output
        assert not out.exists()
    elif res.exit_code == 1:
        assert "diverged at t =" in res.output, res.output
        assert not out.exists()
    else:
        # Success only if the file really is a valid rig, and the run used its values.
        doc = tomllib.loads(rig.read_text())
        loaded = load_rig(rig)
        assert loaded.cylinder.A1 == float(doc["cylinder"]["A1"])
        df = pd.read_csv(out, comment="#")
        assert np.isfinite(df[["q", "P1", "P2"]].to_numpy()).all()
