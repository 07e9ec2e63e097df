"""The effective bulk modulus with entrained air (pvtool.model.fluid), checked against
the truth plant's own formula (pvtool.synth.truth_plant, Merritt's exact series
compliance, written apart), closed forms and CasADi."""

from __future__ import annotations

import tomllib
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from pvtool.errors import InputError
from pvtool.model.fluid import P_ATM, air_compliance, bulk_modulus, chamber_moduli
from pvtool.model.params import Fluid
from pvtool.model.rigfile import load_rig, rig_from_dict, rig_to_toml
from pvtool.synth.truth_plant import effective_bulk_modulus

BETA = 8.3e8


def test_no_air_is_the_constant_modulus_exactly():
    P = np.linspace(-1e5, 3e7, 7)
    assert bulk_modulus(P, BETA, 0.0, 1.4) is BETA
    b1, b2 = chamber_moduli(P, P, Fluid(beta=BETA))
    assert b1 is BETA and b2 is BETA


@pytest.mark.parametrize("alpha0", [1e-5, 1e-4, 1e-3])
def test_matches_the_truth_plants_exact_formula(alpha0):
    # the model drops the air's share of the total volume: X / (1 + X) -> X, X <= 3e-3
    P = np.concatenate([np.linspace(-0.99e5, 0.0, 50), np.geomspace(1e3, 3e7, 200)])
    model = bulk_modulus(P, BETA, alpha0, 1.4)
    truth = effective_bulk_modulus(P, BETA, alpha0, 1.4, P_ATM)
    X = alpha0 / (1 - alpha0) * (P_ATM / (P + P_ATM)) ** (1 / 1.4)
    assert np.all(np.abs(model / truth - 1.0) <= 1.01 * X + 1e-12)
    assert np.all(np.diff(model[50:]) > 0)  # stiffer with pressure
    assert model[-1] / BETA > 0.999  # close to the oil's at 300 bar


def test_closed_form_at_atmospheric_pressure():
    # 1/beta_e = 1/beta + alpha0 / (n P_atm) at 0 bar gauge
    assert bulk_modulus(0.0, BETA, 1e-4, 1.4) == pytest.approx(
        1.0 / (1.0 / BETA + 1e-4 / (1.4 * P_ATM)), rel=1e-14)
    assert air_compliance(0.0, 1.0) == pytest.approx(1.0 / P_ATM, rel=1e-14)


def test_casadi_gives_the_numpy_values():
    P, a = ca.SX.sym("P"), ca.SX.sym("a")
    f = ca.Function("b", [P, a], [bulk_modulus(P, BETA, a, 1.4)])
    for p in (-0.9e5, 0.0, 2e5, 1e7):
        assert float(f(p, 2e-4)) == pytest.approx(bulk_modulus(p, BETA, 2e-4, 1.4), rel=1e-13)
    # d beta_e / d alpha0 by AD against a central difference
    g = ca.Function("g", [P, a], [ca.jacobian(bulk_modulus(P, BETA, a, 1.4), a)])
    h = 1e-8
    fd = (bulk_modulus(1e5, BETA, 2e-4 + h, 1.4) - bulk_modulus(1e5, BETA, 2e-4 - h, 1.4)) / (2 * h)
    assert float(g(1e5, 2e-4)) == pytest.approx(fd, rel=1e-5)


def test_rig_file_round_trip_and_range_checks():
    rig = load_rig(Path(__file__).resolve().parents[2] / "data" / "rig.toml")
    assert rig.fluid.alpha0 == 0.0 and rig.fluid.n_air == 1.4
    text = rig_to_toml(rig).replace("alpha0 = 0.0", "alpha0 = 0.0002", 1)
    assert rig_from_dict(tomllib.loads(text), "r.toml").fluid.alpha0 == 2e-4
    bad = rig_to_toml(rig).replace("alpha0 = 0.0", "alpha0 = 0.5", 1)
    with pytest.raises(InputError, match=r"r\.toml: fluid\.alpha0 = 0\.5 must lie in"):
        rig_from_dict(tomllib.loads(bad), "r.toml")
    bad = rig_to_toml(rig).replace("n_air = 1.4", "n_air = 2.0", 1)
    with pytest.raises(InputError, match=r"fluid\.n_air = 2\.0 must lie in \[1, 1\.4\]"):
        rig_from_dict(tomllib.loads(bad), "r.toml")
