"""The overrunning-load scenario of the matrix (issue 10 §3): a disturbance torque
beyond the boom's gravity torque makes P_Lda change sign while tracking, so the working
side moves to the rod chamber (T2 while raising, T5 while lowering) and the off-side
regulator works on P1."""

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
    f = runs[ctrl]
    names = mode_names(f)
    raising = (f.qd_d > 0).to_numpy()
    lowering = (f.qd_d < 0).to_numpy()
    assert {"T1", "T2"} <= set(names[raising]), "T1 <-> T2 while raising"
    assert "T5" in set(names[lowering]) and set(names[lowering]) & {"T3", "T4"}
    # the off-side moves between the chambers during tracking
    off = np.array([OFFSIDE[m] for m in names])
    assert {"P1", "P2"} <= set(off[raising]) and {"P1", "P2"} <= set(off[lowering])
    # the desired load force changes sign, beyond the mode logic's band
    assert f.P_Ld.min() < -1000.0 and f.P_Ld.max() > 1000.0
    # the plant got the torque (the controller has no input for it)
    assert f.T_dist.max() == 1000.0 and np.allclose(f.T_dist, OVERRUNNING_TORQUE.at(f.t))
    m = run_metrics(f)
    assert m.time_in_mode["T2"] > 0.5 and m.time_in_mode["T5"] > 0.5


@pytest.mark.xfail(reason="issue 10 acceptance for the controller (the lead's redesign): "
                          "with the ARC of main, offside 30.3 mrad vs constp0 30.1 mrad "
                          "after switches into tracking modes on this scenario; both "
                          "chatter T1 <-> T2 at the overrun", strict=False)
def test_offside_beats_constp0_after_switches_into_tracking_modes(runs) -> None:
    a = run_metrics(runs["offside"]).max_abs_z1_after_switch
    b = run_metrics(runs["constp0"]).max_abs_z1_after_switch
    assert a < b
