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
from pvtool.identify.estimation.pressure_model import PressureModel
from pvtool.identify.parameters import ESTIMATED, Z95, ParameterSet
from pvtool.identify.readers import read_log
from pvtool.identify.settings import IdentifySettings
from pvtool.identify.uncertainty.compose import uncertainty
from pvtool.model.params import Rig
from pvtool.model.rigfile import load_rig
from pvtool.synth.logs import LogSpec, SynthSettings, synthesize_logs

DATA = Path(__file__).resolve().parents[3] / "data"
SEEDS = (7, 8, 9)
SETTINGS = IdentifySettings()
#: An estimate, its robust and its white-residual standard errors (None where the entry
#: is not estimated).
Fitted = tuple[ParameterSet, ParameterSet, ParameterSet]


@pytest.fixture(scope="module")
def fits(rig: Rig, tmp_path_factory) -> list[Fitted]:
    """Per seed: stage 2's estimate and its standard errors."""
    out = []
    truth = load_rig(DATA / "truth.toml")
    for seed in SEEDS:
        spec = LogSpec("ident.csv.gz", 20.0, 0.0)
        path = synthesize_logs(rig, truth, tmp_path_factory.mktemp(f"seed{seed}"),
                               SynthSettings(seed=seed, specs=(spec,)))[0]
        prep = prepare(read_log(path), rig, SETTINGS.preprocess)
        st = stack([prep], rig)
        s1 = equation_error(st, rig, SETTINGS.equation_error)
        model = PressureModel(rig, prep.dt, SETTINGS.output_error)
        s2 = output_error([prep], rig, s1, model, SETTINGS.output_error)
        unc = uncertainty(s1, s2, st, rig, SETTINGS)
        white = model.layout.named(np.sqrt(np.maximum(np.diag(unc.cov_p_white), 0.0)))

        def estimated(se: float, status: str) -> float | None:
            return se if status == ESTIMATED else None

        out.append((s2.params, unc.stderr.zip(unc.status, estimated),
                    white.zip(unc.status, estimated)))
    return out


def _targets() -> list[tuple[float, callable]]:
    """beta and four knots of v3 (linear in the truth: no interpolation error): the true
    value and how to take the entry from a :class:`ParameterSet`."""
    truth = load_rig(DATA / "truth.toml")
    v3 = truth.valves[2]
    grid = list(load_rig(DATA / "rig.toml").valves[2].opening_grid)

    def knot(j: int) -> callable:
        return lambda ps: ps.K[2][j]

    out = [(float(truth.fluid.beta), lambda ps: ps.beta)]
    for g in (1.0, 2.0, 3.0, 4.0):
        out.append((float(np.interp(g, v3.opening_grid, v3.K)), knot(grid.index(g))))
    return out


def test_intervals_cover_the_truth_not_near_zero(fits) -> None:
    hits = []
    for values, se, _ in fits:
        for true, entry in _targets():
            if entry(se) is not None:
                hits.append(abs(entry(values) - true) <= Z95 * entry(se))
    assert len(hits) >= 6, "too few estimated targets to check coverage"
    assert np.mean(hits) >= 1.0 / 3.0, f"coverage {100 * np.mean(hits):.0f} %"


def test_robust_errors_exceed_the_white_ones_for_beta(fits) -> None:
    """Correlated residuals carry less information than white ones: the sandwich's
    standard error of beta is larger than sigma^2 (J^T J)^-1's."""
    for _, se, se_w in fits:
        assert se.beta > se_w.beta
