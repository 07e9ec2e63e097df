"""The projection bounds a scenario gives the run metrics: the ARC controllers' boxes
from their model and settings, the regulators' only on the programmable valve, none for
the position controllers."""

from __future__ import annotations

from dataclasses import replace

import pytest

from pvtool.control.estimates import estimate_bounds
from pvtool.control.settings import ControllerSettings
from pvtool.control.trajectory import PRESETS
from pvtool.sim.scenario import Scenario, estimate_bounds_of

TH = ("th1", "th2", "th3", "th4", "th5", "th6")


@pytest.mark.parametrize(("controller", "names"), [
    ("offside", (*TH, "thp1", "thp2")), ("constp0", (*TH, "thp1", "thp2")),
    ("conventional", TH), ("conventional-matched", TH), ("position", ()),
    ("position-conventional", ())])
def test_bounds_per_controller(rig, controller, names) -> None:
    b = estimate_bounds_of(Scenario(rig, PRESETS["slow"], controller=controller))
    assert tuple(b) == names
    if not names:
        return
    lo, hi, plo, phi = estimate_bounds(rig, ControllerSettings().arc)
    assert [b[k] for k in TH] == list(zip(lo, hi, strict=True))
    if "thp1" in b:
        assert [b["thp1"], b["thp2"]] == list(zip(plo, phi, strict=True))


def test_bounds_come_from_the_controller_s_model_not_the_plant(rig) -> None:
    plant = replace(rig, fluid=replace(rig.fluid, beta=2 * rig.fluid.beta))
    base = estimate_bounds_of(Scenario(rig, PRESETS["slow"]))
    assert estimate_bounds_of(Scenario(rig, PRESETS["slow"], plant=plant)) == base
    model = replace(rig, fluid=replace(rig.fluid, beta=2 * rig.fluid.beta))
    other = estimate_bounds_of(Scenario(model, PRESETS["slow"]))
    assert other["th4"] == pytest.approx((2 * base["th4"][0], 2 * base["th4"][1]))
    assert other["th1"] == base["th1"]


def test_bounds_follow_the_scenario_s_settings(rig) -> None:
    s = ControllerSettings()
    s = replace(s, arc=replace(s.arc, th1_bounds=(0.3, 0.95)))
    b = estimate_bounds_of(Scenario(rig, PRESETS["slow"], settings=s))
    assert b["th1"] == (0.3, 0.95)
