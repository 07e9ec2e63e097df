"""The floor's compiled interval function (pvtool.sim.floorcode) against CasADi's own
evaluation of the same symbolic function: values and Jacobian on states of a real
open-loop run with random commands, alone and mapped over intervals as in the NLP (where
CasADi forms directional derivatives from the compiled Jacobian). The library has the
plant, payload and settings of tests/sim/test_floor.py's problem, so the two share one
compilation."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from pvtool.model.plant import PlantParams, make_plant
from pvtool.sim.floor import FloorSettings, core_states, interval_function, warm_start
from pvtool.sim.floorcode import compiled_interval

N_PER = int(round(FloorSettings().interval / 1e-3))


@pytest.fixture(scope="module")
def functions(rig):
    plant = make_plant("programmable")
    F = interval_function(plant, PlantParams(rig, mL=25.0, T0=0.0), 1e-3, N_PER,
                          FloorSettings().substeps)
    ext, info = compiled_interval(F)
    return plant, F, ext, info


@pytest.fixture(scope="module")
def points(rig, gentle_run, functions):
    """Core states at every 15th interval start of the gentle run, commands drawn uniformly
    within each valve's range."""
    plant = functions[0]
    X, _ = warm_start(gentle_run.frame, plant, N_PER, len(gentle_run.frame) // N_PER)
    X = X[list(core_states(plant))][:, 2::15]
    rng = np.random.default_rng(11)
    lo = np.array([v.v_min for v in rig.valves])
    hi = np.array([v.v_max for v in rig.valves])
    U = lo[:, None] + (hi - lo)[:, None] * rng.random((plant.n_v, X.shape[1]))
    return X, U


def _close(a, b, rtol=1e-9):
    a, b = np.asarray(ca.DM(a)), np.asarray(ca.DM(b))
    assert np.all(np.isfinite(a))
    assert np.allclose(a, b, rtol=rtol, atol=rtol * np.max(np.abs(b))), np.max(np.abs(a - b))


def test_compiled_not_interpreted(functions):
    assert functions[3].mode in ("compiled", "cached")
    assert functions[2].class_name() == "External"


def test_values_and_jacobian_match(functions, points):
    _, F, ext, _ = functions
    X, U = points
    JF, JE = F.jacobian(), ext.jacobian()
    for k in range(X.shape[1]):
        outF, outE = F(X[:, k], U[:, k]), ext(X[:, k], U[:, k])
        for a, b in zip(outE, outF, strict=True):
            _close(a, b)
        for a, b in zip(JE(X[:, k], U[:, k], *outE), JF(X[:, k], U[:, k], *outF),
                        strict=True):
            _close(a, b)


def test_mapped_jacobian_matches(functions, points):
    """The Jacobian of the mapped call, as the NLP's constraint Jacobian builds it."""
    _, F, ext, _ = functions
    X, U = points
    n = X.shape[1]
    x = ca.MX.sym("x", *X.shape)
    u = ca.MX.sym("u", *U.shape)
    jac = []
    for f in (ext, F):
        xn, q = f.map(n)(x, u)
        out = ca.vertcat(ca.vec(xn), ca.vec(q))
        jac.append(ca.Function("j", [x, u], [ca.jacobian(out, ca.vertcat(ca.vec(x),
                                                                          ca.vec(u)))]))
    _close(jac[0](X, U), jac[1](X, U))
