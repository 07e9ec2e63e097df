"""Sample parameters change the plant rig as their meanings say (and nothing else)."""

from __future__ import annotations

import dataclasses

import pytest

from pvtool.sweep.plant import perturbed_plant


def test_factors_shifts_and_values(rig):
    p = perturbed_plant(rig, {"beta": 1.3, "K": 0.9, "K2": 2.0, "db4": -0.5, "Gc0": 0.8,
                              "Df": 1.2, "Tc": 30.0, "Ps": 0.5, "wv": 0.6, "payload": 12.0})
    assert p.fluid.beta == pytest.approx(1.3 * rig.fluid.beta)
    assert p.arm.Gc0 == pytest.approx(0.8 * rig.arm.Gc0)
    assert p.arm.Df == pytest.approx(1.2 * rig.arm.Df)
    assert p.valve_dynamics.wv == pytest.approx(0.6 * rig.valve_dynamics.wv)
    assert p.valve_dynamics.zv == rig.valve_dynamics.zv
    assert p.friction.Tc == 30.0 and p.supply.Ps == pytest.approx(0.5 * rig.supply.Ps)
    for i, (v, v0) in enumerate(zip(p.valves, rig.valves, strict=True), start=1):
        f = 0.9 * (2.0 if i == 2 else 1.0)
        assert v.K == pytest.approx(tuple(k * f for k in v0.K))
        assert v.deadband == pytest.approx(v0.deadband - (0.5 if i == 4 else 0.0))
    assert p.conventional.K == pytest.approx(tuple(0.9 * k for k in rig.conventional.K))
    # untouched parts are the model's
    assert p.cylinder == rig.cylinder and p.arm.Jc == rig.arm.Jc
    assert dataclasses.replace(p.supply, Ps=rig.supply.Ps, P_max=rig.supply.P_max) == rig.supply


def test_no_values_is_the_model(rig):
    assert perturbed_plant(rig, {}) == rig
