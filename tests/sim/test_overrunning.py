"""The overrunning-load scenario of the matrix (docs/control.md, "Trajectories and
scenarios"): a disturbance torque beyond the boom's gravity torque makes P_Lda change sign
while tracking, so the working side moves to the rod chamber (T2 while raising, T5 while
lowering) and the off-side regulator works on P1."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pvtool.control.trajectory import PRESETS
from pvtool.model.rigfile import load_rig
from pvtool.sim.matrix import OVERRUNNING_NAME, OVERRUNNING_TORQUE, overrunning_case
from pvtool.sim.metrics import OFFSIDE, mode_names, run_metrics
from pvtool.sim.scenario import Scenario, run_scenario

RIG = Path(__file__).resolve().parents[2] / "data" / "rig.toml"


@pytest.fixture(scope="module")
def runs() -> dict[str, pd.DataFrame]:
    rig = load_rig(RIG)
    case = overrunning_case(PRESETS["slow"])
    out = {}
    for c in ("offside", "constp0"):
        sc = Scenario(rig, case.trajectory, case.payload, c, disturbance=case.disturbance,
                      name=case.name)
        assert sc.label == f"slow_0kg_overrunning-load_{c}"
        out[c] = run_scenario(sc).frame
    return out


def test_torque_overruns_the_gravity_load() -> None:
    """Sized from the rig: 1000 N m against Gc0 cos q <= 603 N m (no payload)."""
    rig = load_rig(RIG)
    traj = PRESETS["slow"]
    q = np.linspace(traj.q0, traj.q0 + traj.dq, 50)
    assert max(OVERRUNNING_TORQUE.values) > 1.5 * rig.arm.Gc0 * np.cos(q).max()
    assert OVERRUNNING_TORQUE.values[0] == 0.0 and OVERRUNNING_TORQUE.values[-1] == 0.0
    assert OVERRUNNING_NAME == "overrunning load"


@pytest.mark.parametrize("ctrl", ["offside", "constp0"])
def test_working_side_changes_while_tracking(runs, ctrl) -> None:
    """The plant side of the scenario: the load force P1 A1 - P2 A2 changes sign during
    each move, and the mode logic moves the working side to the rod chamber (T2 and/or
    T5) and the off-side between P1 and P2 while tracking."""
    f = runs[ctrl]
    rig = load_rig(RIG)
    names = mode_names(f)
    tracking = np.isin(names, ("T1", "T2", "T3", "T4", "T5"))
    assert {"T2", "T5"} & set(names[tracking]), "no mode with the rod chamber working"
    off = np.array([OFFSIDE[m] for m in names])
    assert {"P1", "P2"} <= set(off[tracking]), "the off-side must move between chambers"
    PL = (f.P1 * rig.cylinder.A1 - f.P2 * rig.cylinder.A2).to_numpy()
    for move in ((f.qd_d > 0).to_numpy(), (f.qd_d < 0).to_numpy()):
        assert PL[move].min() < -1000.0 < 1000.0 < PL[move].max()
    # the plant got the torque (the controller has no input for it)
    assert f.T_dist.max() == 1000.0 and np.allclose(f.T_dist, OVERRUNNING_TORQUE.at(f.t))
    m = run_metrics(f)
    assert m.time_in_mode["T2"] + m.time_in_mode["T5"] > 0.5


@pytest.mark.xfail(strict=True, reason=(
    "measured offside 6.85 vs constp0 6.75 mrad: with the acceleration observer and the "
    "off-side regulators' integral action both designs keep the off-side pressure near "
    "P0 through the switches, and the measured off-side term makes no difference"))
def test_offside_beats_constp0_after_switches_into_tracking_modes(runs) -> None:
    """The paper's off-side term matters right after a mode change that moves
    the off-side from one chamber to the other: offside has the smaller max |z1| within
    0.3 s after switches into tracking modes."""
    a = run_metrics(runs["offside"]).max_abs_z1_after_switch
    b = run_metrics(runs["constp0"]).max_abs_z1_after_switch
    assert a < b


def test_offside_tracks_the_overrunning_load(runs) -> None:
    """The paper's accuracy bound holds with the load overrunning (measured 6.9 mrad: the
    acceleration observer takes up the unknown torque, docs/control.md, "Adaptation")."""
    z1 = runs["offside"]["z1"].to_numpy()
    assert np.max(np.abs(z1)) < 0.01 and abs(z1[-1]) < 1e-3
