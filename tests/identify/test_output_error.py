"""The output-error stage's robust covariance: coverage of its 95 % intervals on
synthetic logs with a known truth, over a few seeds.

The logs come from ``pvtool synth``'s generator and truth plant (data/truth.toml; a
simulator written apart from the estimator, with effects the identification model does
not have). The target is about 95 % coverage over many seeds (measured by
benchmarks/coverage.py; docs/identification.md, "Coverage on synthetic logs"); over three
20 s logs (as the benchmark's; 12 s of the synthetic excitation leave too few of the
targets estimated) this checks that it is not near 0 %, as the white-residual intervals
were (beta +- 0.016 MPa on 830 MPa).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pvtool.identify.estimation.continuity import stack
from pvtool.identify.estimation.equation_error import equation_error
from pvtool.identify.estimation.output_error import output_error
from pvtool.identify.estimation.preprocess import prepare
from pvtool.identify.estimation.pressure_model import Layout
from pvtool.identify.parameters import Z95
from pvtool.identify.readers import read_log
from pvtool.model.params import Rig
from pvtool.model.rigfile import load_rig
from pvtool.synth.logs import LogSpec, SynthSettings, synthesize_logs

DATA = Path(__file__).resolve().parents[2] / "data"
SEEDS = (7, 8, 9)


@pytest.fixture(scope="module")
def fits(rig: Rig, tmp_path_factory) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per seed: estimate, robust and white-residual standard errors of p."""
    out = []
    truth = load_rig(DATA / "truth.toml")
    for seed in SEEDS:
        spec = LogSpec("ident.csv.gz", 20.0, 0.0)
        path = synthesize_logs(rig, truth, tmp_path_factory.mktemp(f"seed{seed}"),
                               SynthSettings(seed=seed, specs=(spec,)))[0]
        prep = prepare(read_log(path), rig)
        s2, _ = output_error([prep], rig, equation_error(stack([prep], rig), rig))
        est = np.array([st == "estimated" for st in s2.status_p])
        se = np.where(est, np.sqrt(np.maximum(np.diag(s2.cov_p), 0.0)), np.nan)
        se_w = np.where(est, np.sqrt(np.maximum(np.diag(s2.cov_p_white), 0.0)), np.nan)
        out.append((s2.p, se, se_w))
    return out


def _targets(rig: Rig) -> dict[int, float]:
    """beta and four knots of v3 (linear in the truth: no interpolation error)."""
    truth = load_rig(DATA / "truth.toml")
    v3 = truth.valves[2]
    sl = Layout(tuple(tuple(v.opening_grid) for v in rig.valves)).knot_slice(2)
    grid = list(rig.valves[2].opening_grid)
    out = {0: float(truth.fluid.beta)}
    for g in (1.0, 2.0, 3.0, 4.0):
        out[sl.start + grid.index(g) - 1] = float(np.interp(g, v3.opening_grid, v3.K))
    return out


def test_intervals_cover_the_truth_not_near_zero(fits, rig: Rig) -> None:
    hits = []
    for p, se, _ in fits:
        for j, true in _targets(rig).items():
            if np.isfinite(se[j]):
                hits.append(abs(p[j] - true) <= Z95 * se[j])
    assert len(hits) >= 6, "too few estimated targets to check coverage"
    assert np.mean(hits) >= 1.0 / 3.0, f"coverage {100 * np.mean(hits):.0f} %"


def test_robust_errors_exceed_the_white_ones_for_beta(fits) -> None:
    """Correlated residuals carry less information than white ones: the sandwich's
    standard error of beta is larger than sigma^2 (J^T J)^-1's."""
    for _, se, se_w in fits:
        assert se[0] > se_w[0]
