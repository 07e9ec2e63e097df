"""The designs: Saltelli's layout as scipy builds it, Latin hypercube strata, seeds."""

from __future__ import annotations

import numpy as np
from scipy.stats._sensitivity_analysis import sample_A_B, sample_AB
from sweepcase import TINY_SPEC, write_spec

from pvtool.sweep.design import make_design, unit_points
from pvtool.sweep.spec import load_spec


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
