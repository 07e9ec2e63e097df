"""The named parameter set (pvtool.identify.parameters) and the one place that orders it
into the pressure model's vector (pvtool.identify.estimation.pressure_model.Layout)."""

from __future__ import annotations

import dataclasses

import numpy as np

from pvtool.identify.estimation.pressure_model import Layout
from pvtool.identify.parameters import ESTIMATED, ParameterSet
from pvtool.model.params import Rig


def _layout(rig: Rig) -> Layout:
    return Layout(tuple(tuple(v.opening_grid) for v in rig.valves))


def _distinct(rig: Rig) -> ParameterSet[float]:
    """A parameter set whose every entry differs from every other."""
    K = tuple((0.0, *(1e-9 * (100 * i + j) for j in range(1, len(v.K))))
              for i, v in enumerate(rig.valves))
    return ParameterSet(beta=8.3e8, alpha0=1e-4, deadbands=(1.7, 2.3, 2.1, 1.8, 2.2), K=K)


def test_vector_and_named_are_inverse(rig: Rig) -> None:
    lay, ps = _layout(rig), _distinct(rig)
    p = lay.vector(ps)
    assert p.shape == (lay.size,) and len(set(p.tolist())) == lay.size
    assert lay.named(p) == ps
    # any entry type: statuses in the same order, K[0] given
    status = ps.map(lambda x: f"s{x!r}")
    back = lay.named(lay.vector(status, dtype=object), k0="first")
    assert back.beta == status.beta and back.deadbands == status.deadbands
    assert all(b[0] == "first" and b[1:] == s[1:] for b, s in zip(back.K, status.K,
                                                                  strict=True))


def test_a_direction_sets_only_its_entry(rig: Rig) -> None:
    lay, ps = _layout(rig), _distinct(rig)
    p = lay.vector(ps)
    e4 = np.eye(len(rig.valves[1].opening_grid))[4]
    for where, value in (({"beta": 1.0}, ps.beta), ({"alpha0": 1.0}, ps.alpha0),
                         ({"deadbands": {3: 1.0}}, ps.deadbands[3]),
                         ({"knots": {1: e4}}, ps.K[1][4])):
        d = lay.direction(**where)
        assert np.count_nonzero(d) == 1 and d @ p == value, where


def test_of_rig_and_on_rig_round_trip(rig: Rig) -> None:
    ps = _distinct(rig)
    moved = ps.on_rig(rig)
    assert ParameterSet.of_rig(moved) == ps
    assert moved.cylinder == rig.cylinder and moved.valves[0].opening_grid == \
        rig.valves[0].opening_grid
    assert dataclasses.replace(moved, fluid=rig.fluid, valves=rig.valves) == rig


def test_map_zip_entries(rig: Rig) -> None:
    ps = _distinct(rig)
    n = 2 + len(ps.deadbands) + sum(len(K) for K in ps.K)
    assert len(ps.entries()) == n and ps.entries()[:2] == [ps.beta, ps.alpha0]
    doubled = ps.zip(ps, lambda a, b: a + b)
    assert doubled.entries() == [2 * x for x in ps.entries()]
    assert set(ps.map(lambda _: ESTIMATED).entries()) == {ESTIMATED}
