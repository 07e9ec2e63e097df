"""Values outside what a rig can be, through the real CLI in its own process: absurd rig
numbers, trajectory angles past the end stops, a run of a million seconds, sweep samples
that make an unphysical plant. Each is refused in one line naming the file and the key
(exit 2), or recorded as a failed run, never simulated into non-finite figures."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from sweepcase import probe_spec

from pvtool.control.trajectory import T_END_MAX
from pvtool.errors import NumericalError
from pvtool.model.params import PLAUSIBLE
from pvtool.model.rigfile import load_rig
from pvtool.sim.guard import check_columns

DATA = Path(__file__).resolve().parents[2] / "data"
RIG = DATA / "rig.toml"

TRAJECTORY = """[trajectory]
name = "probe"
q0 = {q0}
dq = {dq}
vmax = 0.08
amax = 0.2
jmax = 2.0
t_up = 0.5
t_down = 5.0
t_end = {t_end}
"""


def _rig_with(tmp: Path, key: str, value: str) -> Path:
    """data/rig.toml with ``key = value`` in its table (the first such key)."""
    text, n = re.subn(rf"(?m)^{re.escape(key)} = [^#\n]*", f"{key} = {value}",
                      RIG.read_text(), count=1)
    assert n == 1, key
    path = tmp / f"rig_{key}.toml"
    path.write_text(text)
    return path


def _trajectory(tmp: Path, q0: float = -0.2, dq: float = 0.3, t_end: str = "12.0") -> Path:
    path = tmp / "probe.toml"
    path.write_text(TRAJECTORY.format(q0=q0, dq=dq, t_end=t_end))
    return path


@pytest.mark.parametrize(("key", "value", "named"), [
    ("beta", "1e-300", "fluid.beta"),
    ("stroke", "1e300", "cylinder.stroke"),
    ("Jc", "1e308", "arm.Jc"),
    ("Ps", "1e308", "supply.Ps"),
])
def test_absurd_rig_value_is_refused_naming_the_key(pvtool, tmp_path, key, value, named):
    rig = _rig_with(tmp_path, key, value)
    out = tmp_path / "run.csv"
    res = pvtool("simulate", "--model", rig, "--trajectory", "fast", "--out", out)
    assert res.returncode == 2, res.stderr
    err = res.error()
    assert str(rig) in err and named in err and "plausible range" in err
    assert not out.exists()


def test_every_plausible_range_holds_the_shipped_rigs():
    for path in (RIG, DATA / "truth.toml"):
        load_rig(path)  # the ranges refuse no real rig
    for key, (low, high, why) in PLAUSIBLE.items():
        assert low < high and why, key


def test_trajectory_past_the_end_stop_is_refused(pvtool, tmp_path):
    traj = _trajectory(tmp_path, q0=5.0)
    out = tmp_path / "run.csv"
    res = pvtool("simulate", "--model", RIG, "--trajectory", traj, "--out", out)
    assert res.returncode == 2, res.stderr
    err = res.error()
    assert str(traj) in err and "q0 = 5 rad" in err and "working range" in err
    assert not out.exists()


def test_trajectory_end_angle_is_checked_too(pvtool, tmp_path):
    traj = _trajectory(tmp_path, q0=0.5, dq=0.3)  # q0 inside, q0 + dq = 0.8 rad not
    res = pvtool("simulate", "--model", RIG, "--trajectory", traj, "--out",
                 tmp_path / "run.csv")
    assert res.returncode == 2 and "q0 + dq = 0.8 rad" in res.error()


def test_run_of_a_million_seconds_is_refused_before_allocating(pvtool, tmp_path):
    traj = _trajectory(tmp_path, t_end="1e6")
    res = pvtool("simulate", "--model", RIG, "--trajectory", traj, "--out",
                 tmp_path / "run.csv", memory=2 << 30)
    assert res.returncode == 2, res.stderr
    err = res.error()
    assert str(traj) in err and "t_end" in err and f"{T_END_MAX:g} s" in err


def test_sweep_scenario_past_the_end_stop_is_refused_before_running(pvtool, tmp_path):
    _trajectory(tmp_path, q0=5.0)
    spec = _spec(tmp_path, 'K1 = {uniform = [0.9, 1.1]}', trajectory="probe.toml")
    res = pvtool("sweep", "--model", RIG, "--spec", spec, "--out", tmp_path / "sw",
                 "--workers", "1")
    assert res.returncode == 2, res.stderr
    err = res.error()
    assert str(spec) in err and "scenario[0]" in err and "q0 = 5 rad" in err


def _spec(tmp: Path, parameters: str, trajectory: str = "fast") -> Path:
    path = tmp / "spec.toml"
    path.write_text(probe_spec(trajectory=trajectory, parameters=parameters))
    return path


@pytest.mark.parametrize(("parameters", "reason"), [
    ("K1 = {uniform = [-1.0, -0.5]}", "valves.v1.K[1]"),
    ("Ps = {uniform = [-1.0, -0.5]}", "supply.Ps"),
    ("db2 = {uniform = [49.0, 50.0]}", "valves.v2.deadband"),
])
def test_sweep_sample_with_unphysical_plant_is_a_failed_run(pvtool, tmp_path, parameters,
                                                            reason):
    spec = _spec(tmp_path, parameters)
    out = tmp_path / "sw"
    res = pvtool("sweep", "--model", RIG, "--spec", spec, "--out", out, "--workers", "1",
                 timeout=120)
    assert res.returncode == 0, res.stderr
    frame = pd.read_csv(out / "results.csv")
    assert (frame["status"] == "failed").all(), frame[["status", "reason"]]
    assert frame["reason"].str.contains("InputError: sample").all()
    assert frame["reason"].str.contains(reason, regex=False).all(), frame["reason"][0]
    assert frame["max_abs_z1"].isna().all()  # never run


def test_a_sweep_runs_the_valid_samples_beside_the_invalid_ones(pvtool, tmp_path):
    spec = _spec(tmp_path, "K1 = {uniform = [-1.0, 1.5]}").read_text()
    spec = spec.replace("samples = 2", "samples = 6")
    (tmp_path / "spec.toml").write_text(spec)
    out = tmp_path / "sw"
    res = pvtool("sweep", "--model", RIG, "--spec", tmp_path / "spec.toml", "--out", out,
                 "--workers", "1", timeout=120)
    assert res.returncode == 0, res.stderr
    frame = pd.read_csv(out / "results.csv")
    ok = frame["status"] == "ok"
    assert (ok == (frame["K1"] >= 0)).all(), frame[["K1", "status"]]
    assert ok.any() and (~ok).any()
    assert np.isfinite(frame.loc[ok, "max_abs_z1"]).all()


def test_non_finite_columns_are_a_divergence():
    cols = {"t": np.array([0.0, 0.001, 0.002]), "q": np.zeros(3),
            "E_supply": np.array([0.0, np.inf, np.nan])}
    with pytest.raises(NumericalError, match=r"diverged at t = 0\.0010 s: E_supply = inf"):
        check_columns(cols)
