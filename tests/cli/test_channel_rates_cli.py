"""Channels at different rates through the real command line (docs/rig-logs.md,
"Formats"): an MDF4 log with the valve commands at 500 Hz (as a 500 Hz controller sent
them, held between its periods) and the pressures and the angle at 1 kHz identifies the
model of the same data written at 1 kHz throughout: the commands are resampled by
zero-order hold, not interpolated, the notice says so, and a warning gives the figure
by which the 500 Hz commands limit the identification.

The truth: the synthetic operator runs the truth plant at 500 Hz, then its commands,
each held for 2 ms, drive the truth plant again at 1 kHz, where the acquisition samples
the pressures and the angle (noise, jitter)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from logwriters import DEFAULT_UNITS, in_units, write_log
from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.identify.readers import COLUMNS
from pvtool.model.rigfile import load_rig
from pvtool.sim.engine import Engine, SimConfig
from pvtool.synth.acquisition import load_synth_effects, sensor_readings
from pvtool.synth.logs import LogSpec, simulate_log
from pvtool.synth.operator import ExcitationOperator, OperatorParams
from pvtool.synth.truth_plant import TruthPlant, TruthPlantParams, tank_pressure

ROOT = Path(__file__).resolve().parents[2]
RIG = ROOT / "data" / "rig.toml"
TRUTH = ROOT / "data" / "truth.toml"
runner = CliRunner()


def held_commands_log(duration: float = 6.0) -> dict[str, np.ndarray]:
    """SI columns at 1 kHz of the truth plant driven by 500 Hz commands held 2 ms."""
    rig, truth = load_rig(RIG), load_rig(TRUTH)
    extra, sensors = load_synth_effects(TRUTH)
    sensors = dataclasses.replace(sensors, dropped_per_minute=0.0)
    rng = np.random.default_rng(7)
    spec = LogSpec("slow.csv", duration, 25.0, rate=500.0, q0=-0.2)
    slow = simulate_log(rig, truth, spec, rng, sensors=sensors, extra=extra)
    dt = 1e-3
    n = 2 * len(slow)
    t = np.arange(n) * dt
    cmds = np.repeat(np.vstack([slow[f"v{i}"].to_numpy() for i in range(1, 6)]), 2, axis=1)
    exo = np.vstack([cmds, cmds, np.zeros((2, n)), tank_pressure(t, truth.supply.Pt,
                                                                  extra)[None, :]])
    # the operator with its throttles and reversals out of play: it passes the commands on
    inert = OperatorParams(q_low=-1e3, q_high=1e3, k_limit=0.0, P_low=-1e12, dt=dt)
    plant, pp = TruthPlant(), TruthPlantParams(truth, mL=25.0, extra=extra)
    engine = Engine(plant, ExcitationOperator(exo, inert), pp,
                    SimConfig(dt=dt, substeps=10, adaptive=False, chunk=1000))
    frame = engine.run(plant.initial_state(spec.q0, pp, P2=truth.supply.Pt + 2.0e5),
                       n * dt, pp).frame
    data = sensor_readings(frame, t, truth, extra, sensors, np.random.default_rng(8))
    return {s: data[s].to_numpy() for s in COLUMNS}


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> tuple[Path, Path]:
    """The log at 1 kHz (text) and the same data in MDF4, commands at 500 Hz."""
    cols = held_commands_log()
    folder = tmp_path_factory.mktemp("rates")
    values = in_units(cols, DEFAULT_UNITS)
    text = write_log("csv", folder / "csv", values, DEFAULT_UNITS)
    t_cmd = np.arange(0, cols["t"].size, 2) * 1e-3
    slow = {**values, **{f"v{i}": values[f"v{i}"][::2] for i in range(1, 6)}}
    times = {f"v{i}": t_cmd for i in range(1, 6)} | {s: cols["t"] for s in
                                                     ("q2", "P1", "P2", "Ps", "Pt")}
    mdf = write_log("mdf", folder / "mdf", slow, DEFAULT_UNITS, times=times)
    return text, mdf


def identify(log: Path):
    res = runner.invoke(app, ["identify", str(log), "--rig", str(RIG), "--out",
                              str(log.parent / "model.toml"), "--summary",
                              str(log.parent / "summary.json"), "--no-cross-validate"])
    assert res.exit_code == 0, res.output
    assert "Traceback" not in res.output
    return res, json.loads((log.parent / "summary.json").read_text())


def test_commands_at_half_the_rate_are_held_not_interpolated(logs):
    text, mdf = logs
    _, expected = identify(text)
    res, got = identify(mdf)
    notes = [ln for ln in res.output.splitlines() if "resampled" in ln]
    assert len(notes) == 1 and "by zero-order hold (commands, held between their samples): " \
        "'v1' (500 Hz), 'v2' (500 Hz)" in notes[0], res.output
    assert "linear interpolation" not in notes[0]
    warning = [ln for ln in res.output.splitlines() if "limit the identification" in ln]
    assert len(warning) == 1 and "commands v1, v2, v3, v4, v5 recorded at 500 Hz" in warning[0]
    assert "placed only to 2 ms, 0.71 x the valves' time constant 1/wv = 2.83 ms" in warning[0]
    for key in ("beta", "alpha0"):
        assert got[key]["value"] == pytest.approx(expected[key]["value"], rel=1e-9), key
        assert got[key]["stderr"] == pytest.approx(expected[key]["stderr"], rel=1e-6), key
    assert got["beta"]["identified"] and expected["beta"]["identified"]
    for name, valve in expected["valves"].items():
        assert got["valves"][name]["identified"] == valve["identified"]
        np.testing.assert_allclose(got["valves"][name]["K"], valve["K"], rtol=1e-9)


def test_a_slow_pressure_channel_is_warned_about(tmp_path, logs):
    """P1 at 200 Hz: fewer samples in the Savitzky-Golay window than its cubic needs."""
    text, _ = logs
    from pvtool.identify.readers import read_log

    log = read_log(text)
    cols = {s: log.data[s].to_numpy() for s in COLUMNS}
    values = in_units(cols, DEFAULT_UNITS)
    values["P1"] = values["P1"][::5]
    times = {s: cols["t"] for s in COLUMNS if s not in ("t", "P1")} | {"P1": cols["t"][::5]}
    path = write_log("mdf", tmp_path, values, DEFAULT_UNITS, times=times)
    res = runner.invoke(app, ["identify", str(path), "--rig", str(RIG), "--out",
                              str(tmp_path / "model.toml"), "--no-cross-validate"])
    assert "Traceback" not in res.output
    warning = [ln for ln in res.output.splitlines() if "limits the identification" in ln]
    assert len(warning) == 1 and "column 'P1' recorded at 200 Hz" in warning[0], res.output
    assert "3 samples in the 15 ms Savitzky-Golay window, its rates need 5" in warning[0]
