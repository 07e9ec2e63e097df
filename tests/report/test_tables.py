"""Report tables: the numbers the HTML shows are recomputed here independently from the
run CSVs and the identification summary with plain numpy (not run_metrics), and must be
right to the last digit shown. Also the input checks of run_report."""

from __future__ import annotations

import json
import math
import shutil
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from identcase import SD_NOMINAL, kept_summary

from pvtool.commands.report import ReportOptions, run_report
from pvtool.control.modes import R1, R3, T1, T2, T3, T4, T5
from pvtool.errors import InputError
from pvtool.identify.parameters import FROM_STAGE1, NOMINAL
from pvtool.report.style import fmt_sig
from pvtool.report.tables import (
    K_TO_LPM_AT_1MPA,
    ident_knot_table,
    ident_parameter_table,
    knot_band,
)
from pvtool.sim.metrics import MODE_NAMES

CONTROLLER_NAMES = {"offside": "off-side ARC",
                    "offside-regen": "off-side ARC, regenerative raise",
                    "constp0": "constant-P0 ARC",
                    "conventional": "conventional valve",
                    "conventional-matched": "conventional valve, matched ports"}
BASELINES = ("conventional", "conventional-matched")
#: The fixture matrix's scenarios (tests/report/conftest.py).
SCENARIOS = ("slow_0kg", "slow_25kg", "fast_0kg", "fast_25kg", "slow_25kg_ls")
P0 = 2.0e5


class _Tables(HTMLParser):
    """Collects every <table id=...>: header cells and body rows as text."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: dict[str, dict] = {}
        self._cur: dict | None = None
        self._cell: list[str] | None = None
        self._row: list[str] | None = None
        self._head = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table":
            self._cur = {"columns": [], "rows": []}
            self.tables[a.get("id", f"anon{len(self.tables)}")] = self._cur
        elif tag == "thead":
            self._head = True
        elif tag == "tr" and self._cur is not None:
            self._row = []
        elif tag in ("td", "th") and self._row is not None:
            self._cell = []

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self._row.append("".join(self._cell).strip())
            self._cell = None
        elif tag == "tr" and self._row is not None:
            (self._cur["columns"] if self._head else self._cur["rows"]).append(self._row)
            self._row = None
        elif tag == "thead":
            self._head = False
        elif tag == "table":
            self._cur = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def html_tables(path: Path) -> dict[str, dict]:
    p = _Tables()
    p.feed(path.read_text(encoding="utf-8"))
    for t in p.tables.values():
        t["columns"] = t["columns"][0]
    return p.tables


def cell(table: dict, row_label: str, column: str, *, first: str | None = None) -> str:
    """Cell of the row whose first cell is ``row_label`` (and, for two-key tables, whose
    first cell is ``first`` and second ``row_label``) in column ``column``."""
    j = table["columns"].index(column)
    for r in table["rows"]:
        if first is None and r[0] == row_label:
            return r[j]
        if first is not None and r[0] == first and r[1] == row_label:
            return r[j]
    raise KeyError(row_label)


def assert_shown(text: str, value: float, *, sig: int | None = 3) -> None:
    """``text`` is ``value`` correct to its last digit (half a unit of it); with ``sig``,
    at least that many significant digits are shown."""
    shown = float(text)
    mantissa, _, exponent = text.lower().partition("e")  # 2.38e-06: 2 decimals at 1e-6
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    unit = 10.0 ** (int(exponent or 0) - decimals)
    assert abs(shown - value) <= 0.5 * unit * (1 + 1e-9) + 1e-15, (text, value)
    if sig is not None and value != 0:
        # the magnitude of what is shown (0.99987 rounds up to 1.00, still 3 digits)
        mag = math.floor(math.log10(max(abs(value), abs(shown))))
        assert unit <= 10 ** (mag - sig + 1) * (1 + 1e-9), (text, value)


def recompute(path: Path) -> dict[str, float]:
    """The figures of merit of one run, from its CSV with plain numpy."""
    f = pd.read_csv(path)
    t, z1, mode = f["t"].to_numpy(), f["z1"].to_numpy(), f["mode"].to_numpy().astype(int)
    dt = np.median(np.diff(t))
    tracking = np.isin(mode, (T1, T2, T3, T4, T5))  # the off-side held at P0
    p_off = np.where(np.isin(mode, (T2, T5)), f["P1"], f["P2"])
    dev = np.abs(p_off[tracking] - P0)
    out = {"max_z1": np.abs(z1).max() * 1e3, "rms_z1": np.sqrt(np.mean(z1**2)) * 1e3,
           "final_z1": abs(z1[-1]) * 1e3, "max_P1": f["P1"].max() / 1e6,
           "max_P2": f["P2"].max() / 1e6,
           # a spool valve (conventional, column xs) regulates no off-side pressure
           "dev_max": None if "xs" in f else dev.max() / 1e3,
           "dev_rms": None if "xs" in f else np.sqrt(np.mean(dev**2)) / 1e3,
           "free": np.isin(mode, (T3, R1, R3)).sum() * dt,
           "changes": np.count_nonzero(np.diff(mode))}
    for k in ("E_supply", "E_ls_anticipated", "W_mech"):
        out[k] = (f[k].iloc[-1] - f[k].iloc[0]) / 1e3
    out["E_compw"] = f["E_compw"].iloc[-1] - f["E_compw"].iloc[0]  # J
    thr = sum(f[f"E_thr{i}"] for i in range(1, 6)) + f["E_thr_check"]
    out["E_thr"] = (thr.iloc[-1] - thr.iloc[0]) / 1e3
    return out


@pytest.fixture(scope="module")
def tables(built_report):
    return html_tables(built_report["html"])


@pytest.fixture(scope="module")
def truth(matrix_dir):
    return {(sc, c): recompute(matrix_dir / f"{sc}_{c}.csv")
            for sc in SCENARIOS for c in CONTROLLER_NAMES}


ROWS = (("max |z1|", "max_z1"), ("RMS z1", "rms_z1"), ("final |z1|", "final_z1"),
        ("max P1", "max_P1"), ("max P2", "max_P2"),
        ("max off-side deviation |P_off - P0|", "dev_max"),
        ("RMS off-side deviation", "dev_rms"),
        ("supply energy (this scenario's supply, simulated)", "E_supply"),
        ("anticipated load-sensing energy (paper's estimate)", "E_ls_anticipated"),
        ("mechanical work", "W_mech"), ("throttling loss", "E_thr"),
        ("compression work", "E_compw"),  # in J
        ("time in energy-free modes (T3, R1, R3)", "free"))


@pytest.mark.parametrize("sc", SCENARIOS)
def test_scenario_tables_match_the_csvs(tables, truth, sc):
    tab = tables[f"table-scenario-{sc}"]
    assert tab["columns"][2:] == list(CONTROLLER_NAMES.values())
    units = {r[0]: r[1] for r in tab["rows"]}
    assert units["max |z1|"] == "mrad" and units["max P1"] == "MPa"
    assert units["RMS off-side deviation"] == "kPa" and units["mechanical work"] == "kJ"
    for c, name in CONTROLLER_NAMES.items():
        for label, key in ROWS:
            if truth[(sc, c)][key] is None:
                assert cell(tab, label, name) == "\u2014", (sc, c, label)
            else:
                assert_shown(cell(tab, label, name), truth[(sc, c)][key])
        assert int(cell(tab, "mode changes", name)) == truth[(sc, c)]["changes"]


def test_summary_and_savings_match_the_csvs(tables, truth):
    summ, sav = tables["table-summary"], tables["table-savings"]
    assert len(summ["rows"]) == len(SCENARIOS) * len(CONTROLLER_NAMES)
    for sc in SCENARIOS:
        traj, kg, *ls = sc.split("_")
        short = f"{traj}, {kg[:-2]} kg" + (", LS" if ls else "")
        for c, name in CONTROLLER_NAMES.items():
            m = truth[(sc, c)]
            assert_shown(cell(summ, name, "max |z1| (mrad)", first=short), m["max_z1"])
            assert_shown(cell(summ, name, "supply energy (kJ)", first=short), m["E_supply"])
            for b in BASELINES:
                col = f"saving vs {CONTROLLER_NAMES[b]} (%)"
                if c == b:
                    assert cell(summ, name, col, first=short) == "\u2014"
                    continue
                base = truth[(sc, b)]["E_supply"]
                saving = 100 * (base - m["E_supply"]) / base
                assert_shown(cell(summ, name, col, first=short), saving, sig=None)
                if c not in BASELINES:
                    assert_shown(cell(sav, short, f"{name} vs {CONTROLLER_NAMES[b]} (%)"),
                                 saving, sig=None)
            if c in BASELINES:
                continue
            paper = cell(sav, short, f"{name}, anticipated LS vs conventional (%)")
            if ls:  # the pump is simulated there: no after-the-fact figure
                assert paper == "\u2014"
            else:
                conv = truth[(sc, "conventional")]["E_ls_anticipated"]
                assert_shown(paper, 100 * (conv - m["E_ls_anticipated"]) / conv, sig=None)


def test_comparison_table_match_the_csvs(tables, truth):
    tab = tables["table-comparison"]
    assert len(tab["rows"]) == len(SCENARIOS) * 2
    for sc in SCENARIOS:
        traj, kg, *ls = sc.split("_")
        short = f"{traj}, {kg[:-2]} kg" + (", LS" if ls else "")
        for c in ("offside", "constp0"):
            name = CONTROLLER_NAMES[c]
            assert_shown(cell(tab, name, "max |z1| (mrad)", first=short), truth[(sc, c)]["max_z1"])
            assert int(cell(tab, name, "mode changes", first=short)) == \
                truth[(sc, c)]["changes"]


def test_identification_tables_match_the_summary(tables, ident_summary):
    doc = json.loads(ident_summary.read_text())
    par = tables["table-ident-parameters"]
    beta = doc["beta"]
    assert_shown(cell(par, "bulk modulus beta", "identified"), beta["value"] / 1e6)
    assert_shown(cell(par, "bulk modulus beta", "standard error"), beta["stderr"] / 1e6, sig=2)
    assert_shown(cell(par, "bulk modulus beta", "nominal"), beta["nominal"] / 1e6)
    for name, v in doc["valves"].items():
        db = cell(par, f"{name} deadband", "identified")
        if v["identified"]:
            assert_shown(db, v["deadband"]["value"])
            assert_shown(cell(par, f"{name} deadband", "standard error"),
                         v["deadband"]["stderr"], sig=2)
        else:
            assert db == "not identified"
        knots = tables[f"table-ident-knots-{name}"]
        assert len(knots["rows"]) == len(v["opening_grid"])
        for j, row in enumerate(knots["rows"]):
            assert_shown(row[0], v["opening_grid"][j])
            # flow at a 1 MPa drop in L/min: K sqrt(1e6 Pa) in m^3/s times 6e4
            assert_shown(row[3], v["K_nominal"][j] * 1e3 * 6e4)
            assert int(row[4]) == v["knot_samples"][j]
            if v["identified"] and v["knot_identified"][j]:
                assert_shown(row[1], v["K"][j] * 1e3 * 6e4)
                if v["K_stderr"][j]:
                    assert_shown(row[2], v["K_stderr"][j] * 1e3 * 6e4, sig=2)
            else:
                assert row[1] == "not identified"
    fit = tables["table-ident-fit"]
    assert_shown(cell(fit, "validation log, P1", "NRMSE fit (%)"), doc["validation"]["fit_P1"],
                 sig=None)
    assert_shown(cell(fit, "equation error, P2", "NRMSE fit (%)"),
                 doc["equation_error"]["fit_P2"], sig=None)
    how = cell(fit, "validation log, P2", "how")
    assert doc["validation"]["initial_state"] in how and "free-run" in how
    # the equation error is evaluated on the log the summary names (here the held-out one)
    assert "(validation log)" in cell(fit, "equation error, P1", "how")


def test_cross_validation_table_matches_the_summary(tables, ident_summary):
    """One row for the main fit (validated on the held-out log) and one per fold, with
    the numbers of summary.json; a fold that could not be identified says why."""
    doc = json.loads(ident_summary.read_text())
    tab = tables["table-ident-crossval"]
    assert [r[0] for r in tab["rows"]] == ["all identification logs"] + [
        f"without {f['file']}" for f in doc["cross_validation"]]
    main = "all identification logs"
    assert_shown(cell(tab, main, "fit P1 (%)"), doc["validation"]["fit_P1"], sig=None)
    assert_shown(cell(tab, main, "beta (MPa)"), doc["beta"]["value"] / 1e6)
    ok, failed = doc["cross_validation"]
    row = f"without {ok['file']}"
    assert_shown(cell(tab, row, "fit P1 (%)"), ok["fit_P1"], sig=None)
    assert_shown(cell(tab, row, "fit P2 (%)"), ok["fit_P2"], sig=None)
    assert_shown(cell(tab, row, "beta (MPa)"), ok["beta"] / 1e6)
    shown = cell(tab, row, "deadbands v1-v5 (V)").split()
    assert len(shown) == 5 and shown[2] == "\u2014"
    for text, value in zip(shown, ok["deadbands"], strict=True):
        if value is not None:
            assert_shown(text, value, sig=None)
    row = f"without {failed['file']}"
    assert cell(tab, row, "fit P1 (%)") == cell(tab, row, "beta (MPa)") == "\u2014"
    assert cell(tab, row, "how") == f"not identified: {failed['reason']}"


def test_inputs_table_lists_every_file_with_its_hash(tables, matrix_dir, ident_summary):
    import hashlib

    rows = tables["table-inputs"]["rows"]
    files = {Path(r[1]).name: r[2] for r in rows}
    for p in [*matrix_dir.glob("*.csv"), matrix_dir / "metrics.json", ident_summary]:
        assert files[p.name] == hashlib.sha256(p.read_bytes()).hexdigest()


# ---------------------------------------------------------------------- input checks

def _clone(matrix_dir: Path, dst: Path) -> Path:
    """A matrix directory whose CSVs link to the shared matrix fixture's and whose
    metrics.json is a copy (editable)."""
    dst.mkdir()
    for p in matrix_dir.glob("*.csv"):
        (dst / p.name).symlink_to(p)
    shutil.copy(matrix_dir / "metrics.json", dst / "metrics.json")
    return dst


def _edit_metrics(d: Path, fn) -> None:
    doc = json.loads((d / "metrics.json").read_text())
    fn(doc)
    (d / "metrics.json").write_text(json.dumps(doc))


def _rewrite_csv(d: Path, label: str, fn) -> Path:
    p = d / f"{label}.csv"
    f = pd.read_csv(p.resolve())
    p.unlink()
    f = fn(f)
    f.to_csv(p, index=False)
    return p


def _fails(d: Path, tmp_path: Path, *words: str, outs=None, identify=None) -> str:
    outs = outs or [tmp_path / "r.html"]
    before = {o: o.exists() for o in outs}
    with pytest.raises(InputError) as err:
        run_report(ReportOptions(d, tuple(outs), identify, "2024-01-02", False))
    msg = str(err.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, msg
    for o, existed in before.items():
        assert o.exists() == existed  # nothing written
    assert not list(tmp_path.glob(".*.tmp"))
    return msg


def test_missing_runs_dir_or_metrics(tmp_path):
    _fails(tmp_path / "nope", tmp_path, "nope", "not a directory")
    (tmp_path / "empty").mkdir()
    _fails(tmp_path / "empty", tmp_path, "metrics.json", "not found")


def test_run_list_must_match_files(matrix_dir, tmp_path):
    d = _clone(matrix_dir, tmp_path / "a")
    (d / "fast_0kg_constp0.csv").unlink()
    _fails(d, tmp_path, "fast_0kg_constp0.csv", "not found")

    d = _clone(matrix_dir, tmp_path / "b")
    (d / "fast_50kg_offside.csv").symlink_to(matrix_dir / "fast_0kg_offside.csv")
    _fails(d, tmp_path, "fast_50kg_offside.csv", "not listed")

    d = _clone(matrix_dir, tmp_path / "c")
    _edit_metrics(d, lambda doc: doc["runs"][0].update(label="slow_0kg_other"))
    _fails(d, tmp_path, "metrics.json", "runs[0].label")

    d = _clone(matrix_dir, tmp_path / "e")

    def drop_conv(doc):
        doc["runs"] = [r for r in doc["runs"] if r["label"] != "fast_25kg_conventional"]
    _edit_metrics(d, drop_conv)
    (d / "fast_25kg_conventional.csv").unlink()
    _fails(d, tmp_path, "fast_25kg", "conventional")

    d = _clone(matrix_dir, tmp_path / "f")
    _edit_metrics(d, lambda doc: doc.pop("model"))
    _fails(d, tmp_path, "metrics.json", "'model'")


def test_bad_csv_content_is_named(matrix_dir, tmp_path):
    d = _clone(matrix_dir, tmp_path / "a")
    p = _rewrite_csv(d, "fast_0kg_offside", lambda f: f.drop(columns=["z1"]))
    _fails(d, tmp_path, str(p), "missing column 'z1'")

    d = _clone(matrix_dir, tmp_path / "b")

    def text_in_p1(f):
        f["P1"] = f["P1"].astype(object)
        f.loc[41, "P1"] = "oops"
        return f
    p = _rewrite_csv(d, "fast_0kg_offside", text_in_p1)
    _fails(d, tmp_path, str(p), "column 'P1'", "line 43")

    d = _clone(matrix_dir, tmp_path / "c")

    def bad_mode(f):
        f.loc[10, "mode"] = len(MODE_NAMES) + 1
        return f
    p = _rewrite_csv(d, "fast_0kg_offside", bad_mode)
    _fails(d, tmp_path, str(p), "column 'mode'", "line 12")


def test_outputs_are_checked_before_anything_is_written(matrix_dir, ident_summary, tmp_path):
    _fails(matrix_dir, tmp_path, "unknown report format", outs=[tmp_path / "r.docx"])
    exists = tmp_path / "exists.html"
    exists.write_text("keep me")
    _fails(matrix_dir, tmp_path, "exists", "--force", outs=[exists, tmp_path / "r.pdf"])
    assert exists.read_text() == "keep me" and not (tmp_path / "r.pdf").exists()
    disguised = tmp_path / "summary.html"
    shutil.copy(ident_summary, disguised)
    _fails(matrix_dir, tmp_path, "overwrite an input", outs=[disguised], identify=disguised)
    _fails(matrix_dir, tmp_path, "twice", outs=[tmp_path / "r.html", tmp_path / "r.html"])


def test_report_uses_csv_numbers_not_stored_ones(small_matrix_dir, tmp_path, truth):
    d = _clone(small_matrix_dir, tmp_path / "a")

    def tamper(doc):
        for r in doc["runs"]:
            if r["label"] == "slow_25kg_offside":
                r["metrics"]["E_supply"] = 999e3
    _edit_metrics(d, tamper)
    out = tmp_path / "r.html"
    res = run_report(ReportOptions(d, (out,), None, "2024-01-02", False))
    assert any("slow_25kg_offside" in n and "E_supply" in n for n in res.notices)
    tab = html_tables(out)["table-scenario-slow_25kg"]
    assert_shown(cell(tab, "supply energy (this scenario's supply, simulated)", "off-side ARC"),
                 truth[("slow_25kg", "offside")]["E_supply"])
    assert "slow_25kg_offside" in out.read_text()  # the notice is in the report
    # an existing output is replaced only with force
    with pytest.raises(InputError):
        run_report(ReportOptions(d, (out,), None, "2024-01-02", False))
    run_report(ReportOptions(d, (out,), None, "2024-01-03", True))
    assert "2024-01-03" in out.read_text()


def test_bad_identification_summary_is_named(matrix_dir, ident_summary, tmp_path):
    doc = json.loads(ident_summary.read_text())
    doc["valves"]["v2"]["K"] = doc["valves"]["v2"]["K"][:-1]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    _fails(matrix_dir, tmp_path, str(bad), "valves.v2.K", identify=bad)
    doc = json.loads(ident_summary.read_text())
    del doc["beta"]
    bad.write_text(json.dumps(doc))
    _fails(matrix_dir, tmp_path, "missing key 'beta'", identify=bad)
    bad.write_text("{not json")
    _fails(matrix_dir, tmp_path, "not valid JSON", identify=bad)
    _fails(matrix_dir, tmp_path, "not found", identify=tmp_path / "missing.json")


def test_kept_values_show_their_standard_error_and_source(rig):
    """A knot stage 2 kept from stage 1 and a deadband left nominal: the table cell gives
    the SE and where it comes from, and the flow-map band covers the kept knot (built
    from a summary, no report)."""
    s = kept_summary(rig)
    v1 = s.valves["v1"]
    j = len(v1.K) - 2
    row = ident_knot_table("v1", v1).rows[j]
    assert row[2] == f"{fmt_sig(2e-9 * K_TO_LPM_AT_1MPA, 2)} ({FROM_STAGE1})"
    assert ident_knot_table("v1", v1).rows[1][2] == fmt_sig(1e-9 * K_TO_LPM_AT_1MPA, 2)
    rows = {r[0]: r for r in ident_parameter_table(s).rows}
    assert rows["v2 deadband"][3] == f"{fmt_sig(SD_NOMINAL, 2)} ({NOMINAL})" == "0.29 (nominal)"
    ok = np.array(v1.knot_identified)
    lo, hi = knot_band(v1, ok)
    assert lo[j] < v1.K[j] < hi[j] and hi[j] - lo[j] == pytest.approx(2 * 1.959964 * 2e-9)
    assert np.isnan(lo[-1]) and np.isnan(hi[-1])  # the knot not identified: no band
