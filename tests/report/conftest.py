"""Fixtures of the report tests: a small but real run matrix and an identification summary.

The matrix is made of REAL closed-loop simulations (compiled engine, nominal rig) with
the simple position controller standing in for the ARC variants until
``pvtool simulate --matrix`` exists: programmable plant for ``offside`` and ``constp0``
(different gains so the runs differ), conventional plant for ``conventional``. The
controller-log columns of the contract that the stand-in does not produce are added:
``qd_d`` from the trajectory, ``mode`` from the signs of ``qd_d`` and ``z1`` (raising T1,
lowering T3 (T4 for the conventional valve), holding R1/R2/R3 by the sign of z1), and the
ARC internals (P_Ld, thetas, ...) as zeros. ``metrics.json`` comes from run_metrics.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from pvtool import __version__
from pvtool.control.simple import PositionController, PositionGains
from pvtool.control.trajectory import PRESETS, evaluate
from pvtool.model.params import load_rig
from pvtool.model.plant import PlantParams, make_plant
from pvtool.sim.engine import Engine, SimConfig
from pvtool.sim.metrics import run_metrics

REPO = Path(__file__).resolve().parents[2]
RIG = REPO / "data" / "rig.toml"
#: Scenarios of the fixture matrix: (trajectory, payload kg).
SCENARIOS = (("slow", 0.0), ("slow", 25.0), ("fast", 0.0), ("fast", 25.0))
#: Stand-in controllers: name -> (plant kind, kp V/rad, kff V/(rad/s)); stable on both
#: trajectories with and without the 25 kg payload.
STAND_INS = {"offside": ("programmable", 6.0, 2.0),
             "constp0": ("programmable", 10.0, 1.5),
             "conventional": ("conventional", 8.0, 2.5)}
#: Holding: |z1| above this (rad) is regulation mode R1 (z1 > 0) or R2 (z1 < 0), else R3.
EPS_HOLD = 2e-3
ZERO_LOGS = ("z2", "z3", "P_Ld", "P_Lda", "Q1M", "Q2M", "Q_off", "th1", "th2", "th3", "th4",
             "th5", "th6", "thp1", "thp2", "clip")


def synthetic_mode(qd_d: np.ndarray, z1: np.ndarray, conventional: bool) -> np.ndarray:
    """Mode ids 1..8 from the desired velocity and the tracking error (see module doc)."""
    hold = np.where(z1 > EPS_HOLD, 6, np.where(z1 < -EPS_HOLD, 7, 8))
    lower = 4 if conventional else 3
    return np.where(qd_d > 1e-9, 1, np.where(qd_d < -1e-9, lower, hold)).astype(int)


def simulate_run(trajectory: str, payload: float, controller: str):
    """One real closed-loop run with the contract's columns (a DataFrame)."""
    kind, kp, kff = STAND_INS[controller]
    rig = load_rig(RIG)
    spec = PRESETS[trajectory]
    plant = make_plant(kind)
    pp = PlantParams(rig, mL=payload)
    db = rig.valves[1].deadband if kind == "programmable" else rig.conventional.deadband
    ctrl = PositionController(spec, PositionGains(kp=kp, kff=kff, deadband=db), kind)
    frame = Engine(plant, ctrl, pp, SimConfig()).run(
        plant.initial_state(spec.q0, pp), spec.t_end, pp).frame
    frame["qd_d"] = evaluate(spec, frame["t"].to_numpy()).qd_d
    frame["mode"] = synthetic_mode(frame["qd_d"].to_numpy(), frame["z1"].to_numpy(),
                                   kind == "conventional")
    for k in ZERO_LOGS:
        frame[k] = 0.0
    return frame


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def write_matrix(out: Path, scenarios=SCENARIOS) -> Path:
    """Write a run matrix directory as `pvtool simulate --matrix` will."""
    out.mkdir(parents=True, exist_ok=True)
    runs = []
    for traj, payload in scenarios:
        for ctrl in STAND_INS:
            label = f"{traj}_{payload:g}kg_{ctrl}"
            frame = simulate_run(traj, payload, ctrl)
            frame.to_csv(out / f"{label}.csv", index=False, float_format="%.10g")
            runs.append({"label": label, "file": f"{label}.csv", "trajectory": traj,
                         "payload_kg": payload, "controller": ctrl,
                         "metrics": run_metrics(frame)})
    doc = {"pvtool_version": __version__, "model": {"path": str(RIG), "sha256": sha256(RIG)},
           "runs": runs}
    (out / "metrics.json").write_text(json.dumps(doc, indent=1), encoding="utf-8")
    return out


def write_identify_summary(path: Path, matrix_dir: Path) -> Path:
    """A plausible identification summary: v3 not identified, high openings of v1 and v4
    not excited, validation traces from a fixture run with deterministic 'sensor noise'."""
    rig = load_rig(RIG)
    rng = np.random.default_rng(5)
    valves = {}
    for i, v in enumerate(rig.valves, start=1):
        name = f"v{i}"
        grid = np.asarray(v.opening_grid, float)
        Kn = np.asarray(v.K, float)
        shape = 1.0 + 0.08 * np.sin(grid / grid[-1] * np.pi) - 0.04 * i / 5
        K = Kn * shape
        se = np.where(grid > 0, 0.02 * Kn[-1] * (1 + grid / grid[-1]), 0.0)
        ok = np.ones(len(grid), bool)
        if name in ("v1", "v4"):
            ok[grid > 6.0] = False
        identified = name != "v3"
        ok &= identified
        samples = np.where(ok, 2000 - 150 * np.arange(len(grid)), 3)
        valves[name] = {
            "identified": identified,
            "deadband": {"value": v.deadband + 0.1 * (i - 3) if identified else None,
                         "stderr": 0.02 if identified else None, "nominal": v.deadband},
            "opening_grid": grid.tolist(),
            "K": [float(k) if o else None for k, o in zip(K, ok, strict=True)],
            "K_stderr": [float(s) if o else None for s, o in zip(se, ok, strict=True)],
            "K_nominal": Kn.tolist(), "knot_identified": ok.tolist(),
            "knot_samples": samples.astype(int).tolist()}
    import pandas as pd
    f = pd.read_csv(matrix_dir / "slow_0kg_offside.csv").iloc[::10]
    t = f["t"].to_numpy()
    noise1 = rng.normal(0.0, 4e4, len(t))
    noise2 = rng.normal(0.0, 3e4, len(t))
    P1, P2 = f["P1"].to_numpy(), f["P2"].to_numpy()

    def fit(y, yhat):
        return float(100 * (1 - np.linalg.norm(y - yhat) / np.linalg.norm(y - y.mean())))

    lags = np.arange(0, 41) * 0.01

    def acf(r):
        r = r - r.mean()
        c = np.array([np.dot(r[: len(r) - k], r[k:]) for k in range(len(lags))])
        return (c / c[0]).tolist()

    doc = {
        "pvtool_version": __version__,
        "inputs": [{"path": "data/ident_a.csv.gz", "sha256": "a" * 64, "role": "identification"},
                   {"path": "data/ident_b.csv.gz", "sha256": "b" * 64, "role": "identification"},
                   {"path": "data/valid.csv.gz", "sha256": "c" * 64, "role": "validation"}],
        "beta": {"value": 7.2e8, "stderr": 6e6, "nominal": rig.fluid.beta, "identified": True},
        "valves": valves,
        "validation": {"file": "data/valid.csv.gz", "horizon_s": float(t[-1] - t[0]),
                       "initial_state": "pressures from the first samples, valves closed",
                       "fit_P1": fit(P1 + noise1, P1), "fit_P2": fit(P2 + noise2, P2),
                       "t": t.tolist(), "P1_meas": (P1 + noise1).tolist(),
                       "P1_sim": P1.tolist(), "P2_meas": (P2 + noise2).tolist(),
                       "P2_sim": P2.tolist()},
        "equation_error": {"fit_P1": 81.5, "fit_P2": 77.25},
        "residual_autocorr": {"lags_s": lags.tolist(),
                              "P1": acf(np.convolve(noise1, np.ones(5) / 5, "same")),
                              "P2": acf(noise2)},
        "timing_s": {"equation_error": 1.5, "output_error": 21.0},
    }
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


@pytest.fixture(scope="session")
def matrix_dir(tmp_path_factory) -> Path:
    """A run matrix directory (12 real runs: slow and fast, 0 and 25 kg, 3 controllers)."""
    return write_matrix(tmp_path_factory.mktemp("matrix"))


@pytest.fixture(scope="session")
def ident_summary(tmp_path_factory, matrix_dir) -> Path:
    """An identification summary JSON."""
    return write_identify_summary(tmp_path_factory.mktemp("ident") / "summary.json",
                                  matrix_dir)


@pytest.fixture(scope="session")
def built_report(tmp_path_factory, matrix_dir, ident_summary) -> dict[str, Path]:
    """The HTML and PDF report of the fixture matrix with identification, built once."""
    from pvtool.report.commands import run_report

    out = tmp_path_factory.mktemp("report")
    html, pdf = out / "report.html", out / "report.pdf"
    run_report(matrix_dir, [html, pdf], ident_summary, "2024-01-02", False)
    return {"html": html, "pdf": pdf, "dir": out}
