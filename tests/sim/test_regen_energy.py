"""The regenerative raise on the paper's moves, constant supply (docs/energy.md,
"Regenerative raise"): ``offside-regen`` draws at least 20 % less supply energy than
``offside`` on the slow and the fast move with 25 kg, tracks within 10 mrad, closes its
energy balance to 0.5 %; ``offside`` keeps the paper's table (no T6) and its energy."""

from __future__ import annotations

import numpy as np
import pytest

from pvtool.control.modes import T6
from pvtool.control.trajectory import get_trajectory
from pvtool.sim.energy import balance_error, energy_breakdown
from pvtool.sim.scenario import Scenario, run_scenario

MOVES = (("slow", 25.0), ("fast", 25.0), ("slow", 0.0), ("fast", 0.0))


@pytest.fixture(scope="module")
def runs(rig):
    out = {}
    for move, payload in MOVES:
        for ctrl in ("offside", "offside-regen"):
            sc = Scenario(model=rig, trajectory=get_trajectory(move), payload=payload,
                          controller=ctrl, supply="constant")
            out[move, payload, ctrl] = run_scenario(sc).frame
    return out


def _E(frame):
    return float(frame["E_supply"].to_numpy()[-1])


@pytest.mark.parametrize("move", ["slow", "fast"])
def test_regeneration_saves_a_fifth_with_25_kg(runs, move):
    off, regen = runs[move, 25.0, "offside"], runs[move, 25.0, "offside-regen"]
    assert _E(regen) <= 0.8 * _E(off)
    assert np.abs(regen["z1"].to_numpy()).max() < 0.010


@pytest.mark.parametrize(("move", "payload"), MOVES)
def test_regeneration_raises_in_t6_and_balances(runs, move, payload):
    f = runs[move, payload, "offside-regen"]
    mode = f["mode"].to_numpy().astype(int)
    raising = f["qd_d"].to_numpy() > 0.0
    assert np.mean(mode[raising] == T6) > 0.5
    assert balance_error(energy_breakdown(f, phases=False)[0]) < 5.0e-3
    assert np.abs(f["z1"].to_numpy()).max() < 0.010


@pytest.mark.parametrize(("move", "payload"), MOVES)
def test_the_paper_table_has_no_t6(runs, move, payload):
    assert not np.any(runs[move, payload, "offside"]["mode"].to_numpy().astype(int) == T6)
