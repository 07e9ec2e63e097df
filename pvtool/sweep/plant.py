"""A sample's parameters applied to the simulated rig (the controller keeps the model).

The meaning of each name (factor, shift or value) is
:data:`pvtool.sweep.spec.PARAMETERS`; ``payload`` is not a rig parameter and goes to the
scenario instead (:func:`payload_of`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace

from pvtool.errors import InputError
from pvtool.model.params import Rig, Valve
from pvtool.model.rigfile import validate_rig

#: Parameters that are not part of the rig (they change the scenario).
SCENARIO_PARAMETERS = ("payload",)


def _scaled(v, factor: float):
    return replace(v, K=tuple(k * factor for k in v.K))


def _valves(rig: Rig, values: Mapping[str, float]) -> tuple[Valve, ...]:
    out = []
    for i, v in enumerate(rig.valves, start=1):
        f = values.get("K", 1.0) * values.get(f"K{i}", 1.0)
        if f != 1.0:
            v = _scaled(v, f)
        if f"db{i}" in values:
            v = replace(v, deadband=v.deadband + values[f"db{i}"])
        out.append(v)
    return tuple(out)


def perturbed_plant(rig: Rig, values: Mapping[str, float]) -> Rig:
    """``rig`` with the sample ``values`` (name -> number, :data:`PARAMETERS` meanings)
    applied: beta, flow tables (K, K1..K5, Kc), deadband shifts (db1..db5, V), the valves'
    natural frequency wv (every cartridge and the four-way valve's spool), Gc0 and Df
    factors, Coulomb friction Tc (N m), supply pressure factor Ps (with a finite relief
    P_max). Names it does not know (``payload``) are left to the caller."""
    arm = replace(rig.arm, Gc0=rig.arm.Gc0 * values.get("Gc0", 1.0),
                  Df=rig.arm.Df * values.get("Df", 1.0))
    fluid = replace(rig.fluid, beta=rig.fluid.beta * values.get("beta", 1.0))
    fc = values.get("K", 1.0) * values.get("Kc", 1.0)
    conventional = _scaled(rig.conventional, fc) if fc != 1.0 else rig.conventional
    supply = rig.supply
    if "Ps" in values:
        f = values["Ps"]
        P_max = supply.P_max * f if math.isfinite(supply.P_max) else supply.P_max
        supply = replace(supply, Ps=supply.Ps * f, P_max=P_max)
    friction = replace(rig.friction, Tc=values["Tc"]) if "Tc" in values else rig.friction
    dyn = replace(rig.valve_dynamics, wv=rig.valve_dynamics.wv * values.get("wv", 1.0))
    return replace(rig, arm=arm, fluid=fluid, valves=_valves(rig, values),
                   conventional=conventional, supply=supply, friction=friction,
                   valve_dynamics=dyn)


def checked_plant(rig: Rig, values: Mapping[str, float]) -> Rig:
    """:func:`perturbed_plant`, checked as a rig file is
    (:func:`~pvtool.model.rigfile.validate_rig`: signs, ranges, plausible values): a
    sample that makes an unphysical plant (a negative flow gain or supply pressure, a
    deadband beyond the command range) is an ``InputError`` naming the sample and the
    key, and is never run. So is a negative payload."""
    label = "sample " + ", ".join(f"{k} = {v:.6g}" for k, v in values.items())
    mL = payload_of(values)
    if mL is not None and not mL >= 0.0:
        raise InputError(f"{label}: payload = {mL:.6g} kg must be >= 0")
    plant = perturbed_plant(rig, values)
    validate_rig(plant, label)
    return plant


def payload_of(values: Mapping[str, float]) -> float | None:
    """The sample's payload (kg), None when the sweep does not vary it."""
    return values.get("payload")
