"""Leave-one-log-out cross-validation on two short synthetic logs
(``pvtool synth``'s generator, 5 s each), through the real CLI and the library: a fold
is what identifying on the other log and validating on the left-out one gives through
the public path; one log gives no folds; a fold the other logs cannot identify is
recorded with its reason; the folds in worker processes are the sequential ones;
summary.json round trip and its checks; the progress count; ``--no-cross-validate``."""

from __future__ import annotations

import copy
import gzip
import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.errors import InputError
from pvtool.identify.estimation.preprocess import prepare
from pvtool.identify.evaluation.crossval import leave_one_log_out
from pvtool.identify.pipeline import identify, n_progress_steps
from pvtool.identify.readers import read_log
from pvtool.identify.results.summary import IdentificationSummary
from pvtool.identify.settings import IdentifySettings
from pvtool.model.params import VALVE_NAMES
from pvtool.model.rigfile import load_rig
from pvtool.synth.logs import LogSpec, SynthSettings, synthesize_logs

SETTINGS = IdentifySettings()

DATA = Path(__file__).resolve().parents[3] / "data"
RIG = DATA / "rig.toml"
SPECS = (LogSpec("a.csv.gz", 5.0, 0.0, q0=-0.2), LogSpec("b.csv.gz", 5.0, 25.0, q0=0.0))
runner = CliRunner()


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> dict[str, Path]:
    """Logs a and b, and ``still``: log a with every valve command set to 0 V (its
    pressures and motion kept), which excites no valve."""
    out = tmp_path_factory.mktemp("crossval")
    a, b = synthesize_logs(load_rig(RIG), load_rig(DATA / "truth.toml"), out,
                           SynthSettings(specs=SPECS))
    lines = gzip.open(a, "rt").read().splitlines()
    head = next(i for i, ln in enumerate(lines) if not ln.startswith("#"))
    assert lines[head].split(",")[-5:] == list(VALVE_NAMES)
    still = out / "still.csv.gz"
    with gzip.open(still, "wt") as fh:
        fh.write("\n".join([*lines[:head + 1], *(
            ",".join(ln.split(",")[:-5] + ["0.000"] * 5) for ln in lines[head + 1:])]) + "\n")
    return {"a": a, "b": b, "still": still}


@pytest.fixture(scope="module")
def cli_run(logs, tmp_path_factory):
    """``pvtool identify a b --summary`` with the default (cross-validation on)."""
    out = tmp_path_factory.mktemp("cli")
    summary = out / "summary.json"
    res = runner.invoke(app, ["identify", str(logs["a"]), str(logs["b"]), "--rig", str(RIG),
                              "--out", str(out / "model.toml"), "--summary", str(summary)])
    assert res.exit_code == 0, res.output
    doc = json.loads(summary.read_text())
    return res, doc, IdentificationSummary.from_dict(doc, summary)


def test_a_fold_is_the_identification_on_the_other_log(cli_run, logs, rig):
    """The fold without log a equals ``identify([b], validation=a)`` (the public path,
    with the roles of the logs swapped by hand); with one log there are no folds."""
    _, _, s = cli_run
    fold = s.cross_validation[0]
    assert (fold.file, fold.fitted_on, fold.reason) == ("a.csv.gz", ("b.csv.gz",), None)
    ref = identify([logs["b"]], rig, logs["a"], cross_validate=True)
    assert ref.summary.cross_validation is None
    assert fold.fit_P1 == pytest.approx(ref.summary.validation.fit_P1, rel=1e-9)
    assert fold.fit_P2 == pytest.approx(ref.summary.validation.fit_P2, rel=1e-9)
    assert fold.beta == pytest.approx(ref.model.fluid.beta, rel=1e-9)
    for d, (name, v) in zip(fold.deadbands, ref.summary.valves.items(), strict=True):
        if v.identified and v.deadband.identified:
            assert d == pytest.approx(v.deadband.value, rel=1e-9), name
        else:
            assert d is None, name
    # the other fold is another fit: fitted on a, validated on b
    other = s.cross_validation[1]
    assert (other.file, other.fitted_on, other.reason) == ("b.csv.gz", ("a.csv.gz",), None)
    assert other.beta != fold.beta


def test_summary_json_round_trip_and_printed_folds(cli_run):
    res, doc, s = cli_run
    assert [f["file"] for f in doc["cross_validation"]] == ["a.csv.gz", "b.csv.gz"]
    assert json.loads(json.dumps(s.to_dict())) == doc
    assert s.timing_s.cross_validation > 0.0
    assert f"({s.timing_s.cross_validation:.1f} s of it cross-validation)" in res.stdout
    assert "leave-one-log-out cross-validation" in res.stdout
    for f in s.cross_validation:
        assert f"  without {f.file}: NRMSE fit P1 {f.fit_P1:.1f} %, P2 {f.fit_P2:.1f} %; " \
               f"beta {f.beta:.4g} Pa" in res.stdout
    # one progress line per step (stderr is not a terminal), one per fold among them
    steps = [ln for ln in res.stderr.splitlines() if ln.startswith("identify: ")]
    assert len(steps) == n_progress_steps(2, False, cross_validate=True) == 7
    assert sum("cross-validation without" in ln for ln in steps) == 2


def test_summary_without_folds_loads(cli_run):
    """A summary.json written before cross-validation existed loads, with None."""
    _, doc, _ = cli_run
    old = copy.deepcopy(doc)
    del old["cross_validation"], old["timing_s"]["cross_validation"]
    s = IdentificationSummary.from_dict(old, "old.json")
    assert s.cross_validation is None and s.timing_s.cross_validation == 0.0


@pytest.mark.parametrize(("change", "message"), [
    (lambda d: d.update(cross_validation="x"), "key 'cross_validation' must be a list"),
    (lambda d: d["cross_validation"][1].pop("file"), "missing key 'cross_validation[1].file'"),
    (lambda d: d["cross_validation"][0].update(fit_P1="x"),
     "key cross_validation[0].'fit_P1' must be a number or null"),
    (lambda d: d["cross_validation"][0].update(deadbands=[1.0, 2.0]),
     "key 'cross_validation[0].deadbands' has 2 entries, expected 5"),
    (lambda d: d["cross_validation"][0].update(fitted_on=[]),
     "key 'cross_validation[0].fitted_on' must be a list of file names"),
    (lambda d: d["cross_validation"][0].update(reason=3),
     "key 'cross_validation[0].reason' must be a string or null"),
])
def test_bad_fold_entries_are_one_line_errors(cli_run, change, message):
    _, doc, _ = cli_run
    bad = copy.deepcopy(doc)
    change(bad)
    with pytest.raises(InputError) as err:
        IdentificationSummary.from_dict(bad, "s.json")
    assert str(err.value).startswith(f"s.json: {message}")
    assert "\n" not in str(err.value)


def test_a_fold_that_cannot_identify_is_recorded(logs, rig):
    """Leaving log a out leaves only ``still``, which opens no valve: that fold records
    the reason, the other is fitted on a; the cross-validation does not fail."""
    preps = [prepare(read_log(logs[k]), rig, SETTINGS.preprocess) for k in ("a", "still")]
    labels: list[str] = []
    without_a, without_still = leave_one_log_out(preps, rig, SETTINGS, labels.append)
    assert labels == ["cross-validation without a.csv.gz",
                      "cross-validation without still.csv.gz"]
    assert without_a.fitted_on == ("still.csv.gz",)
    assert without_a.reason is not None and without_a.reason.startswith(
        "no valve is opened beyond its deadband") and "still.csv.gz" in without_a.reason
    assert (without_a.fit_P1, without_a.fit_P2, without_a.beta, without_a.deadbands) == (
        None, None, None, ())
    assert without_still.fitted_on == ("a.csv.gz",) and without_still.beta is not None
    assert len(without_still.deadbands) == len(VALVE_NAMES)
    with pytest.raises(ValueError):
        leave_one_log_out(preps[:1], rig, SETTINGS)


def test_folds_in_worker_processes_are_the_sequential_folds(cli_run, logs, rig):
    """The folds run in worker processes (two, and one taking both folds) are exactly the
    folds run one after another in this process, in the order of the logs, and those
    of the CLI (which runs them beside the main fit)."""
    preps = [prepare(read_log(logs[k]), rig, SETTINGS.preprocess) for k in ("a", "b")]
    sequential = leave_one_log_out(preps, rig, SETTINGS)
    assert [f.file for f in sequential] == ["a.csv.gz", "b.csv.gz"]
    for workers in (2, 1):
        labels: list[str] = []
        assert leave_one_log_out(preps, rig, SETTINGS, labels.append,
                                 workers=workers) == sequential
        assert labels == ["cross-validation without a.csv.gz",
                          "cross-validation without b.csv.gz"]
    assert cli_run[2].cross_validation == sequential


def test_no_cross_validate_flag(logs, tmp_path):
    summary = tmp_path / "summary.json"
    res = runner.invoke(app, ["identify", str(logs["a"]), str(logs["b"]), "--rig", str(RIG),
                              "--out", str(tmp_path / "model.toml"), "--summary", str(summary),
                              "--no-cross-validate"])
    assert res.exit_code == 0, res.output
    doc = json.loads(summary.read_text())
    assert doc["cross_validation"] is None and doc["timing_s"]["cross_validation"] == 0.0
    assert "cross-validation" not in res.output
    steps = [ln for ln in res.stderr.splitlines() if ln.startswith("identify: ")]
    assert len(steps) == n_progress_steps(2, False) == 5
