"""The designs: Saltelli's layout as scipy builds it, Latin hypercube strata, seeds, the
corners design's orthogonal array at the ranges' ends."""

from __future__ import annotations

import numpy as np
from scipy.stats._sensitivity_analysis import sample_A_B, sample_AB
from sweepcase import DATA, TINY_SPEC, write_spec

from pvtool.sweep.design import make_design, unit_points
from pvtool.sweep.spec import corner_rows, load_spec


class _Unit:
    """The identity distribution for scipy's sample_A_B (ppf(u) = u)."""

    @staticmethod
    def ppf(u):
        return u


def test_sobol_blocks_are_scipys_saltelli_matrices(tmp_path):
    spec = load_spec(write_spec(tmp_path))
    u, block, point = unit_points(spec)
    d, n = 3, 4
    assert u.shape == (n * (d + 2), d)
    A, B = sample_A_B(n=n, dists=[_Unit()] * d, rng=np.random.default_rng(spec.seed))
    AB = sample_AB(A, B)
    np.testing.assert_array_equal(u[block == 0].T, A)
    np.testing.assert_array_equal(u[block == 1].T, B)
    for i in range(d):
        np.testing.assert_array_equal(u[block == 2 + i].T, AB[i])
    assert list(point[:n]) == list(range(n))


def test_values_in_ranges_fixed_value_and_seed(tmp_path):
    spec = load_spec(write_spec(tmp_path))
    a, b = make_design(spec), make_design(spec)
    np.testing.assert_array_equal(a.values, b.values)
    beta = a.values[:, a.names.index("beta")]
    assert beta.min() >= 0.7 and beta.max() <= 1.3
    assert np.all(a.values[:, a.names.index("Tc")] == 30.0)
    other = make_design(load_spec(tmp_path / "spec.toml", seed=4))
    assert not np.array_equal(a.values, other.values)


def test_lhs_one_point_per_stratum(tmp_path):
    text = TINY_SPEC.replace('"sobol"', '"lhs"').replace("samples = 4", "samples = 10")
    spec = load_spec(write_spec(tmp_path, text))
    u, block, _ = unit_points(spec)
    assert u.shape == (10, 3) and set(block) == {0}
    for j in range(3):
        assert sorted(np.floor(u[:, j] * 10).astype(int)) == list(range(10))


def _corners_spec(n_params: int) -> str:
    """The tiny spec's head with the corners design over ``n_params`` parameters (the
    deadband shifts and flow gains, then Gc0, Df, ... as needed) and a fixed one."""
    names = [*(f"db{i}" for i in range(1, 6)), *(f"K{i}" for i in range(1, 6)), "Gc0",
             "Df", "beta", "wv", "Tc", "Ps"]
    head = TINY_SPEC[:TINY_SPEC.index("[parameters]")].replace('"sobol"', '"corners"')
    head = head.replace("samples = 4\n", "")
    lines = [f"{k} = {{uniform = [{-0.1 - j}, {0.2 + j}]}}" for j, k in
             enumerate(names[:n_params])]
    return head + "[parameters]\n" + "\n".join([*lines, "payload = {value = 12.0}"]) + "\n"


def test_corner_rows_are_the_smallest_power_of_2_that_fits():
    assert [corner_rows(d) for d in (1, 2, 3, 4, 7, 8, 15, 16)] == [2, 4, 4, 8, 8, 16, 16, 32]


def test_corners_are_an_orthogonal_array_at_the_ranges_ends(tmp_path):
    for d in (3, 7, 15):
        spec = load_spec(write_spec(tmp_path, _corners_spec(d)))
        design = make_design(spec)
        n = corner_rows(d)
        assert spec.samples == n and design.values.shape == (n, d + 1)
        lo = np.array([p.dist.a for p in spec.sampled])
        hi = np.array([p.dist.b for p in spec.sampled])
        x = design.values[:, :d]
        assert np.all((x == lo) | (x == hi))  # the ends as written, no rounding
        signs = np.where(x == hi, 1, -1)
        assert np.all(signs.sum(axis=0) == 0)  # every column balanced
        np.testing.assert_array_equal(signs.T @ signs, n * np.eye(d, dtype=int))
        assert np.all(design.values[:, d] == 12.0)  # the fixed value
        assert len({tuple(r) for r in signs}) == n  # no corner twice
        assert list(design.point) == list(range(n)) and set(design.block) == {0}


def test_corners_spec_of_the_bundle():
    spec = load_spec(DATA / "sweeps" / "corners.toml")
    assert spec.design == "corners" and spec.samples == 16 and len(spec.sampled) == 15
    assert [(s.trajectory.name, s.payload.text) for s in spec.scenarios] == [
        ("slow", "0"), ("slow", "25"), ("fast", "0"), ("fast", "25")]
    assert {c for s in spec.scenarios for c in s.controllers} == {"offside", "constp0"}
    ranges = {p.name: (p.dist.a, p.dist.b) for p in spec.parameters}
    assert ranges["wv"] == (0.6, 1.3) and ranges["Tc"] == (0.0, 30.0)
    assert ranges["db3"] == (-0.1, 0.1) and ranges["K5"] == (0.85, 1.15)
    assert make_design(spec).values.shape == (16, 15)
