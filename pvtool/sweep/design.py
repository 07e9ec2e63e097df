"""The parameter sets of a sweep, drawn with :mod:`scipy.stats.qmc` from the spec's seed.

Points are drawn in the unit cube and mapped through each distribution's inverse CDF
(``ppf``). ``random``: ``samples`` independent uniform points
(:func:`numpy.random.default_rng`); ``lhs``: a Latin hypercube
(:class:`scipy.stats.qmc.LatinHypercube`); ``sobol``: Saltelli's design as
:func:`scipy.stats.sobol_indices` builds it, a scrambled Sobol' sequence of dimension
``2 d`` split into the matrices A and B (``samples`` points each, a power of 2) and the
``d`` matrices AB_i (A with column i of B): ``samples x (d + 2)`` sets in the order A, B,
AB_1 .. AB_d (:attr:`Design.block`: 0 for A, 1 for B, 2 + i for AB_i); ``corners``: a
two-level orthogonal array, the columns 2 .. d + 1 of the Sylvester Hadamard matrix of
:func:`pvtool.sweep.spec.corner_rows` rows (:func:`scipy.linalg.hadamard`), -1 the low
end of a parameter's range and +1 the high end: every parameter is at each end in half
the sets, and any two parameters are at each pair of ends equally often (the main
effects are estimated free of one another). The seed does not enter it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats
from scipy.linalg import hadamard
from scipy.stats import qmc

from pvtool.sweep.spec import Distribution, SweepSpec


@dataclass(frozen=True)
class Design:
    """The parameter sets of a sweep: ``names`` of every parameter (sampled and fixed,
    spec order), ``values`` (sets x names; in each parameter's unit), ``block`` and
    ``point`` of each set (Saltelli block and row within it; block 0 and point = set
    index for ``random``/``lhs``), and the base sample count ``n``."""

    names: tuple[str, ...]
    values: np.ndarray
    block: np.ndarray
    point: np.ndarray
    n: int

    @property
    def n_sets(self) -> int:
        """Number of parameter sets."""
        return int(self.values.shape[0])

    def set_values(self, i: int) -> dict[str, float]:
        """Parameter set ``i`` as name -> value."""
        return {k: float(v) for k, v in zip(self.names, self.values[i], strict=True)}


def ppf(dist: Distribution, u: np.ndarray) -> np.ndarray:
    """Values of ``dist`` at the unit-cube coordinates ``u`` (inverse CDF)."""
    if dist.kind == "uniform":
        return dist.a + u * (dist.b - dist.a)
    if dist.kind == "loguniform":
        return np.exp(np.log(dist.a) + u * (np.log(dist.b) - np.log(dist.a)))
    if dist.kind == "normal":
        return stats.norm.ppf(u, loc=dist.a, scale=dist.b)
    return np.full_like(u, dist.a)


def unit_points(spec: SweepSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit-cube points (sets x sampled parameters), their block and point indices."""
    d, n = len(spec.sampled), spec.samples
    rng = np.random.default_rng(spec.seed)
    if spec.design == "random":
        u = rng.random((n, d))
    elif spec.design == "lhs":
        u = qmc.LatinHypercube(d=d, rng=rng).random(n)
    elif spec.design == "corners":
        u = (hadamard(n)[:, 1:d + 1] + 1) / 2.0  # 0: the low end, 1: the high end
    else:
        # as scipy.stats.sobol_indices (sample_A_B): one Sobol' sequence of 2d columns
        ab = qmc.Sobol(d=2 * d, rng=rng, bits=64).random(n)
        A, B = ab[:, :d], ab[:, d:]
        blocks = [A, B]
        for i in range(d):
            AB = A.copy()
            AB[:, i] = B[:, i]
            blocks.append(AB)
        u = np.vstack(blocks)
    block = np.repeat(np.arange(len(u) // n), n)
    point = np.tile(np.arange(n), len(u) // n)
    return u, block, point


def make_design(spec: SweepSpec) -> Design:
    """The parameter sets of ``spec`` (module docstring); the same spec and seed give
    the same numbers."""
    u, block, point = unit_points(spec)
    cols, j = [], 0
    for p in spec.parameters:
        if p.dist.sampled and spec.design == "corners":  # the ends as written
            cols.append(np.where(u[:, j] > 0.5, p.dist.b, p.dist.a))
            j += 1
        elif p.dist.sampled:
            cols.append(ppf(p.dist, u[:, j]))
            j += 1
        else:
            cols.append(np.full(len(u), p.dist.a))
    values = np.column_stack(cols)
    return Design(tuple(p.name for p in spec.parameters), values, block, point, spec.samples)
