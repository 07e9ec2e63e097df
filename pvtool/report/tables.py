"""The report's tables, as display-ready text (units in the headers), shared by the HTML
and the PDF. Every number comes from :func:`pvtool.sim.metrics.run_metrics` of the run
CSVs (see :mod:`pvtool.report.build`) or from the identification summary.

Display units: tracking errors in mrad, chamber pressures in MPa, off-side deviations in
kPa, energies in kJ, times in s, savings in % of the ``conventional`` run of the same
scenario (positive = less energy than conventional).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from pvtool.report.build import NOT_RECORDED, IdentSummary, RunMatrix, Scenario, ValveIdent
from pvtool.report.style import controller_label, fmt_fixed, fmt_sig
from pvtool.sim.metrics import ENERGY_FREE

#: Displayed flow gain: flow at a 1 MPa pressure drop in L/min, from m^3/s/sqrt(Pa).
K_TO_LPM_AT_1MPA = math.sqrt(1e6) * 6e4
NOT_IDENTIFIED = "not identified"
_NUMBER_TEXT = re.compile(r"^[-+]?(\d+(\.\d*)?|\.\d+)([eE][-+]?\d+)?$")
DASH = "\u2014"


def provenance_rows(inputs) -> list[tuple[str, str]]:
    """(label, value) rows of the report's provenance block: versions, model and plant
    files with their sha256, the runs folder and the identification summary."""
    m, ident = inputs.matrix, inputs.ident
    rows = [("generated", inputs.generated),
            ("report by", f"pvtool {inputs.report_version}"),
            ("simulations by", f"pvtool {m.pvtool_version}"),
            ("model", m.model_path),
            ("model sha256", m.model_sha256)]
    if m.plant_path != NOT_RECORDED:
        rows += [("plant", m.plant_path), ("plant sha256", m.plant_sha256)]
    rows.append(("runs", str(m.runs_dir)))
    if ident is not None:
        rows.append(("identification", f"{ident.path} (pvtool {ident.pvtool_version})"))
    return rows


def is_number_text(text: str) -> bool:
    """Whether a cell shows a number (or the em dash of a missing one)."""
    return text == DASH or bool(_NUMBER_TEXT.match(text))


@dataclass(frozen=True)
class Table:
    """A table of text cells. ``columns[0]`` labels the row-header column; ``key`` is a
    stable id (HTML ``id="table-<key>"``)."""

    key: str
    title: str
    columns: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    note: str = ""

    def numeric_columns(self) -> tuple[bool, ...]:
        """Columns after the first whose cells are mostly numbers (right-aligned)."""
        out = [False]
        for j in range(1, len(self.columns)):
            cells = [r[j] for r in self.rows]
            out.append(sum(is_number_text(c) for c in cells) > len(cells) / 2)
        return tuple(out)


#: Rows of a scenario table: (label, unit, metrics key, scale to display unit).
SCENARIO_ROWS = (
    ("max |z1|", "mrad", "max_abs_z1", 1e3),
    ("RMS z1", "mrad", "rms_z1", 1e3),
    ("final |z1|", "mrad", "final_abs_z1", 1e3),
    ("max |z1| within 0.3 s after a mode change", "mrad", "max_abs_z1_after_switch", 1e3),
    ("max P1", "MPa", "max_P1", 1e-6),
    ("max P2", "MPa", "max_P2", 1e-6),
    ("max off-side deviation |P_off - P0|", "kPa", "offside_dev_max", 1e-3),
    ("RMS off-side deviation", "kPa", "offside_dev_rms", 1e-3),
    ("energy, constant-pressure supply", "kJ", "E_cp", 1e-3),
    ("energy, load-sensing pump", "kJ", "E_ls", 1e-3),
    ("mechanical work", "kJ", "W_mech", 1e-3),
    ("throttling loss", "kJ", "E_thr", 1e-3),
    (f"time in energy-free modes ({', '.join(ENERGY_FREE)})", "s", "energy_free_time", 1.0),
    ("mode changes", "-", "n_switches", 1.0),
)


def metric_text(metrics: dict, key: str, scale: float) -> str:
    """A metric in display units (3 significant digits; counts as integers)."""
    v = metrics.get(key)
    if v is None:
        return "\u2014"
    if key == "n_switches":
        return str(int(v))
    return fmt_sig(float(v) * scale)


def saving_percent(E: float, E_conv: float) -> float | None:
    """Energy saving ``100 (E_conv - E) / E_conv`` in %, ``None`` if ``E_conv <= 0``."""
    if not E_conv > 0:
        return None
    return 100.0 * (E_conv - E) / E_conv


def scenario_table(sc: Scenario) -> Table:
    """Tracking, pressure and energy figures of each controller of a scenario."""
    ctrls = sc.controllers
    rows = []
    for label, unit, key, scale in SCENARIO_ROWS:
        rows.append((label, unit, *(metric_text(sc.runs[c].metrics, key, scale)
                                    for c in ctrls)))
    return Table(
        key=f"scenario-{sc.key}", title=f"{sc.title}: figures of merit",
        columns=("quantity", "unit", *(controller_label(c) for c in ctrls)),
        rows=tuple(rows),
        note=("z1 = q - q_d; the off-side deviation is taken over the tracking modes "
              "T1-T5 with P0 = 200 kPa; energies over the whole run."))


def savings_table(matrix: RunMatrix) -> Table:
    """Energy saving of each non-conventional controller against ``conventional``."""
    others = [c for c in matrix.controllers if c != "conventional"]
    cols = ["scenario"]
    for c in others:
        cols += [f"{controller_label(c)}, constant pressure (%)",
                 f"{controller_label(c)}, load sensing (%)"]
    rows = []
    for sc in matrix.scenarios:
        conv = sc.runs["conventional"].metrics
        cells = [sc.short]
        for c in others:
            m = sc.runs[c].metrics
            for k in ("E_cp", "E_ls"):
                cells.append(fmt_fixed(saving_percent(m[k], conv[k]), 1))
        rows.append(tuple(cells))
    return Table(key="savings", title="Energy savings against the conventional valve",
                 columns=tuple(cols), rows=tuple(rows),
                 note="100 (E_conventional - E) / E_conventional on the same scenario; "
                      "positive = less supply energy.")


def summary_table(matrix: RunMatrix) -> Table:
    """One row per scenario and controller: tracking error, energies and savings."""
    rows = []
    for sc in matrix.scenarios:
        conv = sc.runs["conventional"].metrics
        for c, run in sc.runs.items():
            m = run.metrics
            sav = ["\u2014", "\u2014"] if c == "conventional" else [
                fmt_fixed(saving_percent(m[k], conv[k]), 1) for k in ("E_cp", "E_ls")]
            rows.append((sc.short, controller_label(c), metric_text(m, "max_abs_z1", 1e3),
                         metric_text(m, "final_abs_z1", 1e3), metric_text(m, "E_cp", 1e-3),
                         metric_text(m, "E_ls", 1e-3), *sav))
    return Table(key="summary", title="Summary",
                 columns=("scenario", "controller", "max |z1| (mrad)", "final |z1| (mrad)",
                          "E const. pressure (kJ)", "E load sensing (kJ)",
                          "saving const. pressure (%)", "saving load sensing (%)"),
                 rows=tuple(rows),
                 note="Savings in % of the conventional valve on the same scenario.")


def comparison_table(matrix: RunMatrix, controllers: tuple[str, ...] = ("offside", "constp0")
                     ) -> Table:
    """Transient tracking error around mode changes, ``offside`` against ``constp0``."""
    rows = []
    for sc in matrix.scenarios:
        for c in controllers:
            m = sc.runs[c].metrics
            rows.append((sc.short, controller_label(c),
                         metric_text(m, "max_abs_z1_after_switch", 1e3),
                         metric_text(m, "rms_z1_after_switch", 1e3),
                         metric_text(m, "max_abs_z1", 1e3),
                         metric_text(m, "n_switches", 1.0)))
    return Table(key="comparison", title="Tracking error after mode changes",
                 columns=("scenario", "controller", "max |z1| after change (mrad)",
                          "RMS z1 after change (mrad)", "max |z1| (mrad)", "mode changes"),
                 rows=tuple(rows),
                 note="'After change': within 0.3 s after any change of the working mode.")


# ------------------------------------------------------------------ identification

def _pm(value: float | None, se: float | None, scale: float, ok: bool) -> tuple[str, str]:
    if not ok or value is None or not math.isfinite(value):
        return NOT_IDENTIFIED, "\u2014"
    return fmt_sig(value * scale), fmt_sig(None if se is None else se * scale, 2)


def full_open_gain(v: ValveIdent) -> tuple[float, float, float, bool]:
    """Last-knot gain (identified, SE, nominal) in m^3/s/sqrt(Pa) and whether identified."""
    ok = bool(v.identified and v.knot_identified[-1] and np.isfinite(v.K[-1]))
    return float(v.K[-1]), float(v.K_se[-1]), float(v.K_nominal[-1]), ok


def ident_parameter_table(ident: IdentSummary) -> Table:
    """Bulk modulus, deadbands and full-open flow gains with standard errors."""
    rows = []
    val, se = _pm(ident.beta, ident.beta_se, 1e-6, ident.beta_identified)
    rows.append(("bulk modulus beta", "MPa", val, se, fmt_sig(_mul(ident.beta_nominal, 1e-6))))
    for v in ident.valves:
        ok = v.identified and v.deadband is not None
        val, se = _pm(v.deadband, v.deadband_se, 1.0, ok)
        rows.append((f"{v.name} deadband", "V", val, se, fmt_sig(v.deadband_nominal)))
    for v in ident.valves:
        K, Kse, Kn, ok = full_open_gain(v)
        val, se = _pm(K, Kse, K_TO_LPM_AT_1MPA, ok)
        rows.append((f"{v.name} flow gain, full open ({fmt_sig(v.opening_grid[-1])} V)",
                     "L/min at 1 MPa", val, se, fmt_sig(Kn * K_TO_LPM_AT_1MPA)))
    return Table(key="ident-parameters", title="Identified parameters",
                 columns=("parameter", "unit", "identified", "standard error", "nominal"),
                 rows=tuple(rows),
                 note=("Standard errors from sigma^2 (J^T J)^-1. 'not identified': the logs "
                       "do not excite it and the nominal value is kept. Flow gains are "
                       "shown as the flow at a 1 MPa drop (1e-7 m^3/s/sqrt(Pa) = "
                       f"{fmt_sig(1e-7 * K_TO_LPM_AT_1MPA)} L/min)."))


def _mul(x: float | None, s: float) -> float | None:
    return None if x is None else x * s


def ident_knot_table(v: ValveIdent) -> Table:
    """Flow-table knots of one valve: identified, standard error, nominal, samples."""
    rows = []
    for j, s in enumerate(v.opening_grid):
        ok = bool(v.identified and v.knot_identified[j])
        val, se = _pm(float(v.K[j]), float(v.K_se[j]), K_TO_LPM_AT_1MPA, ok)
        rows.append((fmt_sig(float(s)), val, se,
                     fmt_sig(float(v.K_nominal[j]) * K_TO_LPM_AT_1MPA),
                     str(int(v.knot_samples[j]))))
    status = "" if v.identified else " (valve not identified: nominal kept)"
    return Table(key=f"ident-knots-{v.name}", title=f"Valve {v.name} flow table{status}",
                 columns=("opening above deadband (V)", "K (L/min at 1 MPa)", "standard error",
                          "nominal", "samples"),
                 rows=tuple(rows))


def ident_fit_table(ident: IdentSummary) -> Table | None:
    """Fit % on the validation log and of the equation error, with how they were made."""
    rows = []
    val = ident.validation
    if val is not None:
        how = (f"free-run simulation over {fmt_sig(float(val['horizon_s']))} s of "
               f"{val['file']}; initial state: {val['initial_state']}")
        rows.append(("validation log, P1", fmt_fixed(float(val["fit_P1"]), 1), how))
        rows.append(("validation log, P2", fmt_fixed(float(val["fit_P2"]), 1), how))
    eq = ident.equation_error
    if eq is not None:
        how = "one-step equation error of the continuity equations (identification logs)"
        rows.append(("equation error, P1", fmt_fixed(float(eq["fit_P1"]), 1), how))
        rows.append(("equation error, P2", fmt_fixed(float(eq["fit_P2"]), 1), how))
    if not rows:
        return None
    return Table(key="ident-fit", title="Model fit",
                 columns=("signal", "NRMSE fit (%)", "how"), rows=tuple(rows),
                 note="fit = 100 (1 - ||y - y_hat|| / ||y - mean(y)||).")
