"""Tests of pvtool.model.kinematics: the mounting triangle, x'(q) and chamber volumes."""

from __future__ import annotations

import casadi as ca
import numpy as np

from pvtool.model.chambers import chamber_volumes
from pvtool.model.kinematics import cylinder_length, cylinder_position, lever_arm
from pvtool.model.params import Rig


def _q_range(rig: Rig, n: int = 401) -> np.ndarray:
    return np.linspace(rig.geometry.q_min, rig.geometry.q_max, n)


def test_cylinder_length_is_the_distance_between_the_pins(rig: Rig) -> None:
    g = rig.geometry
    q = _q_range(rig)
    # joint at the origin, cylinder base at distance a on one arm, rod eye at distance b on
    # the other, the arms an angle q + phi0 apart
    theta = q + g.phi0
    base = np.array([g.a, 0.0])[:, None]
    eye = g.b * np.vstack([np.cos(theta), np.sin(theta)])
    L = np.linalg.norm(eye - base, axis=0)
    assert np.allclose(cylinder_length(q, g), L, rtol=1e-14)
    assert np.allclose(cylinder_position(q, g), L - g.Lmin, rtol=0, atol=1e-15)


def test_lever_arm_is_the_derivative_of_x_L_by_finite_differences(rig: Rig) -> None:
    g = rig.geometry
    q = _q_range(rig)
    h = 1e-5
    fd = (cylinder_position(q + h, g) - cylinder_position(q - h, g)) / (2 * h)
    assert np.allclose(lever_arm(q, g), fd, rtol=1e-8, atol=0)


def test_lever_arm_is_the_derivative_of_x_L_by_casadi_ad(rig: Rig) -> None:
    g = rig.geometry
    qs = ca.SX.sym("q")
    d = ca.Function("d", [qs], [ca.jacobian(cylinder_position(qs, g), qs), lever_arm(qs, g)])
    for q in _q_range(rig, 41):
        ad, xp = (float(v) for v in d(q))
        assert abs(ad - xp) <= 1e-14 * abs(xp), q
        assert abs(xp - float(lever_arm(q, g))) <= 1e-15  # numpy and SX agree


def test_x_L_stays_inside_the_stroke_and_grows_with_q(rig: Rig) -> None:
    g, c = rig.geometry, rig.cylinder
    q = _q_range(rig, 2001)
    xL = cylinder_position(q, g)
    assert xL.min() >= 0.0 and xL.max() <= c.stroke
    assert np.all(lever_arm(q, g) > 0) and np.all(np.diff(xL) > 0)
    # the working range uses most of the stroke
    assert xL.max() - xL.min() > 0.5 * c.stroke


def test_chamber_volumes_are_positive_and_swept_by_the_areas(rig: Rig) -> None:
    c = rig.cylinder
    xL = np.linspace(0.0, c.stroke, 101)
    V1, V2 = chamber_volumes(xL, c)
    assert np.all(V1 > 0) and np.all(V2 > 0)
    assert np.allclose(np.diff(V1) / np.diff(xL), c.A1, rtol=1e-9)
    assert np.allclose(np.diff(V2) / np.diff(xL), -c.A2, rtol=1e-9)
    assert V1[0] == c.Vh1 and V2[0] == c.Vh2


def test_prepared_offsets_give_the_same_geometry_and_gravity(rig: Rig) -> None:
    """prepare_rig turns phi0 and psi into Offsets (their cosine and sine, computed
    once): cos(q + a) = cos q cos a - sin q sin a must give the direct values, with
    numbers and in CasADi."""
    from pvtool.model import ops
    from pvtool.model.arm import boom_gravity_torque, payload_lever, potential_energy
    from pvtool.model.plant import prepare_rig

    prep = prepare_rig(rig)
    assert isinstance(prep.geometry.phi0, ops.Offset) and isinstance(prep.arm.psi, ops.Offset)
    q = np.linspace(-np.pi, np.pi, 721)
    for a in (rig.geometry.phi0, rig.arm.psi, 0.0, 2.5, -1.0):
        off = ops.offset(a)
        assert np.allclose(ops.cos_sum(q, off), np.cos(q + a), rtol=0, atol=2e-15)
        assert np.allclose(ops.sin_sum(q, off), np.sin(q + a), rtol=0, atol=2e-15)
    qs = ca.SX.sym("q")
    q = _q_range(rig)
    for f, g_raw, g_prep in (
            (cylinder_position, rig.geometry, prep.geometry),
            (lever_arm, rig.geometry, prep.geometry),
            (payload_lever, rig.arm, prep.arm),
            (boom_gravity_torque, rig.arm, prep.arm),
            (lambda q, arm: potential_energy(q, arm, 25.0), rig.arm, prep.arm)):
        direct = f(q, g_raw)
        assert np.allclose(f(q, g_prep), direct, rtol=1e-13, atol=1e-15)
        sym = ca.Function("f", [qs], [f(qs, g_prep)])
        assert np.allclose(np.asarray(sym(q[None, :])).ravel(), direct, rtol=1e-13, atol=1e-15)
