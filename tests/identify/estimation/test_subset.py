"""The excitation-chosen subset of long logs (docs/identification.md, "Long logs"): what
it keeps, that it is chosen by excitation, and the pipeline's report of it."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import pvtool.identify.estimation.subset as subset
from pvtool.cli import app
from pvtool.identify.estimation.preprocess import Prepared, prepare
from pvtool.identify.readers import read_log
from pvtool.identify.results.summary import IdentificationSummary
from pvtool.identify.settings import IdentifySettings, SubsetSettings
from pvtool.model.params import Rig
from pvtool.model.rigfile import load_rig

DATA = Path(__file__).resolve().parents[3] / "data"
IDENT = [DATA / "logs" / "ident_1.csv.gz", DATA / "logs" / "ident_2.csv.gz"]
SETTINGS = IdentifySettings()


def _budget(seconds: float) -> IdentifySettings:
    """The default settings with a budget of ``seconds`` s."""
    return dataclasses.replace(SETTINGS, subset=SubsetSettings(budget_s=seconds))


@pytest.fixture(scope="module")
def preps(rig: Rig) -> list[Prepared]:
    return [prepare(read_log(p), rig, SETTINGS.preprocess) for p in IDENT]


def test_logs_within_the_budget_are_used_whole(preps: list[Prepared], rig: Rig) -> None:
    out, sub = subset.select(preps, rig, _budget(200.0))
    assert not sub.used and out[0] is preps[0] and out[1] is preps[1]
    assert sub.seconds_used == sub.seconds_total


def test_subset_keeps_the_budget_and_masks_the_joins(preps: list[Prepared], rig: Rig
                                                     ) -> None:
    out, sub = subset.select(preps, rig, _budget(24.0))
    assert sub.used and sum(sub.seconds_used) <= 24.0 + 1e-9
    seg = int(round(SETTINGS.subset.segment_s / preps[0].dt))
    assert sum(p.n for p in out) == sum(sub.segments) * seg
    for p in out:
        # no unmasked sample next to a jump in time (a join of two segments)
        jumps = np.flatnonzero(np.abs(np.diff(p.t) - p.dt) > 0.5 * p.dt) + 1
        for j in jumps:
            assert not p.mask[max(0, j - p.window):j + p.window].any()
        assert p.P1.shape == p.t.shape and p.x.shape == (5, p.n)
    assert "24 s of 100 s" in sub.text(["ident_1", "ident_2"])


def test_subset_is_chosen_by_excitation(preps: list[Prepared], rig: Rig) -> None:
    """The greedy choice covers at least as many of the knots the logs excite, and
    scores higher on the diminishing-returns objective, than the same number of
    segments taken from the start of the logs or at regular intervals."""
    seg = int(round(SETTINGS.subset.segment_s / preps[0].dt))
    feats = np.vstack([subset.segment_excitation(p, rig, seg, SETTINGS.equation_error)
                       for p in preps])
    assert feats.shape == (24, 1 + sum(len(v.opening_grid) - 1 for v in rig.valves))
    n_pick = 6
    excited = feats.sum(axis=0) > 0

    def score(rows: np.ndarray) -> tuple[int, float]:
        got = feats[rows].sum(axis=0)
        return int((got[excited] > 0).sum()), float(np.log1p(got).sum())

    best = score(subset.greedy(feats, n_pick))
    for other in (np.arange(n_pick), np.linspace(0, len(feats) - 1, n_pick).astype(int)):
        covered, objective = score(other)
        assert best[0] >= covered and best[1] > objective


def test_identify_reports_the_subset(tmp_path: Path) -> None:
    """With a budget below the logs' length ``pvtool identify`` says what it fitted and
    validates on the full logs; the estimates still meet the identification acceptance
    bound for beta (3 %)."""
    settings = tmp_path / "settings.toml"
    settings.write_text("[subset]\nbudget_s = 40.0\n")
    summary = tmp_path / "s.json"
    res = CliRunner().invoke(app, ["identify", *map(str, IDENT), "--rig",
                                   str(DATA / "rig.toml"), "--out", str(tmp_path / "m.toml"),
                                   "--summary", str(summary), "--no-cross-validate",
                                   "--settings", str(settings)])
    assert res.exit_code == 0, res.output
    s = IdentificationSummary.from_dict(json.loads(summary.read_text()), summary)
    assert s.subset is not None and s.subset.used
    assert sum(s.subset.seconds_used) <= 40.0 + 1e-9
    assert s.subset.seconds_total == pytest.approx((50.0, 50.0), abs=0.01)
    assert len(s.subset.full_log_fit_P1) == 2
    assert min(s.subset.full_log_fit_P1 + s.subset.full_log_fit_P2) > 90.0
    assert [i.path for i in s.inputs if i.role == "settings"] == [str(settings)]
    assert "long logs: the estimator fits 40 s of 100 s" in res.output
    assert "chosen by excitation; free-run fit on the full" in res.output
    truth = load_rig(DATA / "truth.toml")
    assert abs(s.beta.value / truth.fluid.beta - 1) < 0.03
