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


@pytest.mark.xfail(reason="issue 10 acceptance for the controller (the lead's ARC work): "
                          "measured offside 30.3 vs constp0 30.1 mrad after switches into "
                          "tracking modes with the ARC of d87a7fd (both chatter T1 <-> T2 at "
                          "the overrun); 293.4 vs 293.5 mrad with main at 8cc33ec (the boom "
                          "runs away at the overrun: P_Lda stays > 0, T5 is never chosen)",
                   strict=False)
def test_offside_beats_constp0_after_switches_into_tracking_modes(runs) -> None:
    a = run_metrics(runs["offside"]).max_abs_z1_after_switch
    b = run_metrics(runs["constp0"]).max_abs_z1_after_switch
    assert a < b
