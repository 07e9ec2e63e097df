"""The identification summary's statuses (pvtool.identify.parameters, read and written by
pvtool.identify.results.summary): the values stage 2 keeps from stage 1 ("from stage 1",
"nominal") print and keep their standard error and interval through summary.json; files
written before (null standard errors, "not determined") still read as they did."""

from __future__ import annotations

import json

import pytest
from identcase import SD_NOMINAL, kept_summary

from pvtool.errors import InputError
from pvtool.identify.parameters import (
    AT_BOUND,
    ESTIMATED,
    FROM_STAGE1,
    NOMINAL,
    NOT_DETERMINED,
    STATUSES,
    WITH_STDERR,
    Estimate,
)
from pvtool.identify.results.summary import IdentificationSummary
from pvtool.model.params import VALVE_NAMES, Rig


def test_new_statuses_have_a_standard_error_and_say_where_it_comes_from():
    assert set(WITH_STDERR) == {ESTIMATED, FROM_STAGE1, NOMINAL} <= set(STATUSES)
    assert Estimate(1.94, 0.012, 2.0, True, FROM_STAGE1).text() == \
        "1.940 +- 0.012 (from stage 1)"
    assert Estimate(2.0, SD_NOMINAL, 2.0, False, NOMINAL).text() == "2.000 +- 0.29 (nominal)"
    assert Estimate(1.94, 0.012, 2.0, True).text() == "1.940 +- 0.012"
    # never "+- 0", whatever the status
    assert Estimate(1.94, 0.0, 2.0, True, FROM_STAGE1).text() == "1.940 (from stage 1)"
    assert Estimate(1.94, None, 2.0, True, AT_BOUND).text() == "1.940 (at bound)"


def test_summary_round_trip_keeps_the_kept_values_standard_errors(rig: Rig):
    s = kept_summary(rig)
    doc = json.loads(json.dumps(s.to_dict(), allow_nan=False))
    back = IdentificationSummary.from_dict(doc, "summary.json")
    for name in VALVE_NAMES:
        assert back.valves[name] == s.valves[name]
    v = back.valves["v1"]
    j = len(v.K) - 2
    assert v.K_status[j] == FROM_STAGE1 and v.K_stderr[j] == 2e-9
    assert v.K_ci95_low[j] == pytest.approx(v.K[j] - 1.959964 * 2e-9, rel=1e-12)
    db = back.valves["v2"].deadband
    assert db.status == NOMINAL and db.stderr == SD_NOMINAL and not db.identified
    assert db.ci95 == pytest.approx((db.value - 0.565800, db.value + 0.565800), rel=1e-5)


def test_summary_written_before_reads_as_before(rig: Rig):
    """A file of before the statuses existed (null SE, "not determined") still reads: the
    entries stay not determined, without a standard error; an unknown status is refused
    with the key."""
    doc = json.loads(json.dumps(kept_summary(rig).to_dict()))
    v1 = doc["valves"]["v1"]
    j = len(v1["K"]) - 2
    v1["K_status"][j], v1["K_stderr"][j] = NOT_DETERMINED, None
    v1["K_ci95_low"][j] = v1["K_ci95_high"][j] = None
    d2 = doc["valves"]["v2"]["deadband"]
    d2.update(status=ESTIMATED, stderr=None, ci95=None)  # how a nominal deadband was written
    back = IdentificationSummary.from_dict(doc, "summary.json")
    assert back.valves["v1"].K_status[j] == NOT_DETERMINED
    assert back.valves["v1"].K_stderr[j] is None
    assert back.valves["v2"].deadband.stderr is None
    assert back.valves["v2"].deadband.text() == f"{d2['value']:.3f} (not determined)"
    v1["K_status"][j] = "guessed"
    with pytest.raises(InputError, match=r"valves\.v1\.K_status"):
        IdentificationSummary.from_dict(doc, "summary.json")
