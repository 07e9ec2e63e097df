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
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pvtool.identify.parameters import ESTIMATED, WITH_STDERR, Estimate
from pvtool.identify.results.summary import IdentificationSummary, ValveSummary
from pvtool.report.build import RunMatrix, Scenario
from pvtool.report.style import controller_label, disturbance_note, fmt_fixed, fmt_sig
from pvtool.sim.energy import PhaseEnergy
from pvtool.sim.metrics import ENERGY_FREE, RunMetrics

#: Displayed flow gain: flow at a 1 MPa pressure drop in L/min, from m^3/s/sqrt(Pa).
K_TO_LPM_AT_1MPA = math.sqrt(1e6) * 6e4
NOT_IDENTIFIED = "not identified"
_NUMBER_TEXT = re.compile(r"^[-+]?(\d+(\.\d*)?|\.\d+)([eE][-+]?\d+)?$")
DASH = "\u2014"


def is_number_text(text: str) -> bool:
    """Whether a cell shows a number (or the em dash of a missing one)."""
    return text == DASH or bool(_NUMBER_TEXT.match(text))


@dataclass(frozen=True)
class Table:
    """A table of text cells. ``columns[0]`` labels the row-header column; ``key`` is a
    stable id (HTML ``id="table-<key>"``); ``short_columns``, when given, are the headers
    for a narrow layout (the PDF's two-column page)."""

    key: str
    title: str
    columns: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    note: str = ""
    short_columns: tuple[str, ...] | None = None

    def numeric_columns(self) -> tuple[bool, ...]:
        """Columns after the first whose cells are mostly numbers (right-aligned)."""
        out = [False]
        for j in range(1, len(self.columns)):
            cells = [r[j] for r in self.rows]
            out.append(sum(is_number_text(c) for c in cells) > len(cells) / 2)
        return tuple(out)


def metric_text(value: float | int | None, scale: float = 1.0) -> str:
    """A metric in display units: 3 significant digits of ``value * scale``; a count
    (an ``int``) as an integer; an em dash for a missing metric."""
    if value is None:
        return DASH
    if isinstance(value, int):
        return str(value)
    return fmt_sig(float(value) * scale)


#: Rows of a scenario table: (label, unit, the metric in display units).
SCENARIO_ROWS: tuple[tuple[str, str, Callable[[RunMetrics], str]], ...] = (
    ("max |z1|", "mrad", lambda m: metric_text(m.max_abs_z1, 1e3)),
    ("RMS z1", "mrad", lambda m: metric_text(m.rms_z1, 1e3)),
    ("final |z1|", "mrad", lambda m: metric_text(m.final_abs_z1, 1e3)),
    ("max |z1| within 0.3 s after entering T1-T6", "mrad",
     lambda m: metric_text(m.max_abs_z1_after_switch, 1e3)),
    ("max P1", "MPa", lambda m: metric_text(m.max_P1, 1e-6)),
    ("max P2", "MPa", lambda m: metric_text(m.max_P2, 1e-6)),
    ("max off-side deviation |P_off - P0|", "kPa",
     lambda m: metric_text(m.offside_dev_max, 1e-3)),
    ("RMS off-side deviation", "kPa", lambda m: metric_text(m.offside_dev_rms, 1e-3)),
    ("max pump pressure", "MPa", lambda m: metric_text(m.max_Pp, 1e-6)),
    ("supply energy (this scenario's supply, simulated)", "kJ",
     lambda m: metric_text(m.E_supply, 1e-3)),
    ("anticipated load-sensing energy (paper's estimate)", "kJ",
     lambda m: metric_text(m.E_ls_anticipated, 1e-3)),
    ("mechanical work", "kJ", lambda m: metric_text(m.W_mech, 1e-3)),
    ("throttling loss", "kJ", lambda m: metric_text(m.E_thr, 1e-3)),
    ("compression work", "J", lambda m: metric_text(m.E_compw)),
    ("energy balance error", "%", lambda m: fmt_sig(100 * m.energy_balance_error, 2)),
    (f"time in energy-free modes ({', '.join(ENERGY_FREE)})", "s",
     lambda m: metric_text(m.energy_free_time)),
    ("mode changes", "-", lambda m: metric_text(m.n_switches)),
)
#: The conventional baselines the savings compare against (registry names), in order.
BASELINES = ("conventional", "conventional-matched")
#: The paper's comparison: the anticipated load-sensing energy against the symmetric valve
#: on the constant supply (Figs. 4-7).
PAPER_BASELINE = "conventional"


def saving_percent(E: float, E_conv: float) -> float | None:
    """Energy saving ``100 (E_conv - E) / E_conv`` in %, ``None`` if ``E_conv <= 0``."""
    if not E_conv > 0:
        return None
    return 100.0 * (E_conv - E) / E_conv


def scenario_table(sc: Scenario) -> Table:
    """Tracking, pressure and energy figures of each controller of a scenario."""
    ctrls = sc.controllers
    rows = []
    for label, unit, text in SCENARIO_ROWS:
        rows.append((label, unit, *(text(sc.runs[c].metrics) for c in ctrls)))
    return Table(
        key=f"scenario-{sc.key}", title=f"{sc.title}: figures of merit",
        columns=("quantity", "unit", *(controller_label(c) for c in ctrls)),
        rows=tuple(rows),
        note=" ".join(x for x in (
            "z1 = q - q_d; 'after entering T1-T6': after each switch into a tracking mode "
            "(entries into R1-R3, where the boom is parked, do not count); the off-side "
            "deviation is taken over T1-T5 with P0 = 200 kPa; energies over the whole run.",
            disturbance_note(sc.disturbance)) if x))


def _baselines(matrix: RunMatrix) -> tuple[str, ...]:
    return tuple(b for b in BASELINES if b in matrix.controllers)


def _savings(sc: Scenario, c: str, baselines: tuple[str, ...]) -> list[str]:
    """Supply-energy savings (%) of controller ``c`` against each baseline on ``sc``."""
    m = sc.runs[c].metrics
    return [DASH if c == b else fmt_fixed(saving_percent(m.E_supply,
                                                         sc.runs[b].metrics.E_supply), 1)
            for b in baselines]


def _anticipated_saving(sc: Scenario, c: str) -> str:
    """The paper's figure: anticipated load-sensing energy of ``c`` against the symmetric
    valve's, on the constant supply only (a dash on a load-sensing run, where the pump is
    simulated)."""
    if sc.supply != "constant" or c == PAPER_BASELINE or PAPER_BASELINE not in sc.runs:
        return DASH
    return fmt_fixed(saving_percent(sc.runs[c].metrics.E_ls_anticipated,
                                    sc.runs[PAPER_BASELINE].metrics.E_ls_anticipated), 1)


def savings_table(matrix: RunMatrix) -> Table:
    """Supply-energy saving of each programmable-valve controller against each
    conventional baseline, on each scenario's simulated supply, and the paper's
    anticipated load-sensing saving on the constant supply."""
    bases = _baselines(matrix)
    others = [c for c in matrix.controllers if c not in bases]
    cols = ["scenario"]
    for c in others:
        cols += [f"{controller_label(c)} vs {controller_label(b)} (%)" for b in bases]
        cols.append(f"{controller_label(c)}, anticipated LS vs {PAPER_BASELINE} (%)")
    rows = []
    for sc in matrix.scenarios:
        cells = [sc.short]
        for c in others:
            cells += [*_savings(sc, c, bases), _anticipated_saving(sc, c)]
        rows.append(tuple(cells))
    return Table(key="savings", title="Energy savings against the conventional valves",
                 columns=tuple(cols), rows=tuple(rows),
                 note="100 (E_baseline - E) / E_baseline of the simulated supply energy on "
                      "the same scenario and supply (rows 'LS': a load-sensing pump "
                      "simulated with its dynamics; the others: the paper's constant "
                      "supply); baselines: the symmetric four-way valve ('conventional "
                      "valve') and one with its B-port orifices matched to the cylinder's "
                      "area ratio ('matched ports'). 'Anticipated LS': the paper's "
                      "after-the-fact estimate, (fed chamber pressure + 500 kPa) x supply "
                      "flow over the constant-supply run, against the symmetric valve; it "
                      "is biased against the conventional valve, whose fed-chamber pressure "
                      "a load-sensing pump would lower. Positive = less supply energy.")


def summary_table(matrix: RunMatrix) -> Table:
    """One row per scenario and controller: tracking error, supply energy and savings
    against each baseline."""
    bases = _baselines(matrix)
    rows = []
    for sc in matrix.scenarios:
        for c, run in sc.runs.items():
            m = run.metrics
            rows.append((sc.short, controller_label(c), metric_text(m.max_abs_z1, 1e3),
                         metric_text(m.final_abs_z1, 1e3), metric_text(m.E_supply, 1e-3),
                         *_savings(sc, c, bases)))
    return Table(key="summary", title="Summary",
                 columns=("scenario", "controller", "max |z1| (mrad)", "final |z1| (mrad)",
                          "supply energy (kJ)",
                          *(f"saving vs {controller_label(b)} (%)" for b in bases)),
                 rows=tuple(rows),
                 note="Supply energy of the scenario's supply (LS: load-sensing pump, "
                      "simulated; otherwise constant pressure); savings in % of each "
                      "conventional baseline on the same scenario and supply.")


#: Columns of the energy breakdown: (heading, the term of a PhaseEnergy in display units).
BREAKDOWN_COLUMNS: tuple[tuple[str, Callable[[PhaseEnergy], str]], ...] = (
    ("supply (kJ)", lambda p: metric_text(p.E_supply, 1e-3)),
    ("mech. work (kJ)", lambda p: metric_text(p.W_mech, 1e-3)),
    *((f"thr. v{i} (kJ)", lambda p, i=i: metric_text(getattr(p, f"E_thr{i}"), 1e-3))
      for i in range(1, 6)),
    ("thr. check valves (kJ)", lambda p: metric_text(p.E_thr_check, 1e-3)),
    ("compression (kJ)", lambda p: metric_text(p.E_compw, 1e-3)),
    ("regen. volume (L)", lambda p: metric_text(p.V_regen, 1e3)),
    ("potential energy change (kJ)", lambda p: metric_text(p.dE_pot, 1e-3)),
    ("balance residual (J)", lambda p: fmt_sig(p.residual, 2)),
)


def energy_breakdown_table(sc: Scenario) -> Table:
    """Where the energy goes on one scenario: per controller and phase (raise, hold,
    lower, whole run) the supply energy, mechanical work, throttling loss per valve,
    compression work, regeneration volume and potential energy change."""
    rows = []
    for c, run in sc.runs.items():
        for p in run.metrics.energy_phases:
            rows.append((controller_label(c), p.phase, *(f(p) for _, f in BREAKDOWN_COLUMNS)))
    return Table(key=f"energy-{sc.key}", title=f"{sc.title}: where the energy goes",
                 columns=("controller", "phase", *(h for h, _ in BREAKDOWN_COLUMNS)),
                 rows=tuple(rows),
                 note="Phases by the desired velocity (raise > 0, lower < 0, hold = 0). "
                      "Supply = mechanical work + throttling (v1 head->tank, v2 "
                      "supply->head, v3 cross-port, v4 supply->rod, v5 rod->tank, check "
                      "valves) + compression; the residual is what does not close "
                      "(RK4 error). The potential energy change is part of the mechanical "
                      "work (negative: released by the lowering load, then throttled or "
                      "regenerated through v3).")


def comparison_table(matrix: RunMatrix, controllers: tuple[str, ...] = ("offside", "constp0")
                     ) -> Table:
    """Transient tracking error around mode changes, ``offside`` against ``constp0``."""
    rows = []
    for sc in matrix.scenarios:
        for c in controllers:
            m = sc.runs[c].metrics
            rows.append((sc.short, controller_label(c),
                         metric_text(m.max_abs_z1_after_switch, 1e3),
                         metric_text(m.rms_z1_after_switch, 1e3),
                         metric_text(m.max_abs_z1, 1e3), metric_text(m.n_switches)))
    return Table(key="comparison", title="Tracking error after switches into tracking modes",
                 columns=("scenario", "controller", "max |z1| after change (mrad)",
                          "RMS z1 after change (mrad)", "max |z1| (mrad)", "mode changes"),
                 rows=tuple(rows),
                 note="'After change': within 0.3 s after a switch into a tracking mode "
                      "(T1-T6); entries into the regulation modes R1-R3, where the boom is "
                      "parked, do not count. 'Mode changes' counts every change.")


# ------------------------------------------------------------------ identification

def _pm(value: float | None, se: float | None, scale: float, ok: bool,
        status: str | None = ESTIMATED) -> tuple[str, str]:
    """Value and SE cells; at a bound or not determined: the status instead (never an SE
    of 0); kept from stage 1 or nominal: the SE and its source (``1.1e-09 (nominal)``)."""
    if not ok or value is None or not math.isfinite(value):
        return NOT_IDENTIFIED, DASH
    kept = status not in (None, ESTIMATED)
    if kept and (status not in WITH_STDERR or not (se is not None and se > 0)):
        return fmt_sig(value * scale), str(status)
    return fmt_sig(value * scale), fmt_sig(None if se is None else se * scale, 2) + (
        f" ({status})" if kept else "")


def _knot_status(v: ValveSummary, j: int) -> str | None:
    return v.K_status[j] if j < len(v.K_status) else ESTIMATED


def valve_gains(v: ValveSummary) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """K, its standard error and the nominal K of a valve's flow table as float arrays
    (m^3/s/sqrt(Pa); NaN where the summary has none)."""
    return (np.asarray(v.K, dtype=float), np.asarray(v.K_stderr, dtype=float),
            np.asarray(v.K_nominal, dtype=float))


def knot_band(v: ValveSummary, ok: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper edge (m^3/s/sqrt(Pa), NaN where none) of the band around a valve's
    knots ``ok``: the 95 % intervals (+-2 SE in a summary written before them)."""
    K, K_se, _ = valve_gains(v)
    if len(v.K_ci95_low) == len(K):
        lo = np.array([np.nan if x is None else x for x in v.K_ci95_low], dtype=float)
        hi = np.array([np.nan if x is None else x for x in v.K_ci95_high], dtype=float)
        lo[0] = hi[0] = 0.0  # K[0] = 0 exactly
    else:
        se = np.where(np.isfinite(K_se), K_se, np.nan)
        lo, hi = K - 2 * se, K + 2 * se
    return np.where(ok, lo, np.nan), np.where(ok, hi, np.nan)


def full_open_gain(v: ValveSummary) -> tuple[float, float, float, bool]:
    """Last-knot gain (identified, SE, nominal) in m^3/s/sqrt(Pa) and whether identified."""
    K, K_se, K_nominal = valve_gains(v)
    ok = bool(v.identified and v.knot_identified[-1] and np.isfinite(K[-1]))
    return float(K[-1]), float(K_se[-1]), float(K_nominal[-1]), ok


def _scalar_row(label: str, unit: str, e: Estimate, scale: float) -> tuple[str, ...]:
    """Parameter-table row of a scalar estimate (beta, alpha0) shown in ``scale`` units."""
    val, se = _pm(e.value, e.stderr, scale, e.identified, e.status)
    return (label, unit, val, se, fmt_sig(_mul(e.nominal, scale)))


def ident_parameter_table(ident: IdentificationSummary) -> Table:
    """Bulk modulus, deadbands and full-open flow gains with standard errors."""
    rows = [_scalar_row("bulk modulus beta", "MPa", ident.beta, 1e-6)]
    if ident.alpha0 is not None:
        rows.append(_scalar_row("entrained air alpha0", "% vol", ident.alpha0, 1e2))
    for name, v in ident.valves.items():
        db = v.deadband
        val, se = _pm(db.value, db.stderr, 1.0, v.identified and db.value is not None,
                      db.status)
        rows.append((f"{name} deadband", "V", val, se, fmt_sig(db.nominal)))
    for name, v in ident.valves.items():
        K, Kse, Kn, ok = full_open_gain(v)
        val, se = _pm(K, Kse, K_TO_LPM_AT_1MPA, ok, _knot_status(v, len(v.K) - 1))
        rows.append((f"{name} flow gain, full open ({fmt_sig(v.opening_grid[-1])} V)",
                     "L/min at 1 MPa", val, se, fmt_sig(Kn * K_TO_LPM_AT_1MPA)))
    return Table(key="ident-parameters", title="Identified parameters",
                 columns=("parameter", "unit", "identified", "standard error", "nominal"),
                 rows=tuple(rows),
                 note=("Standard errors robust to correlated residuals (HAC sandwich over the "
                       "shooting intervals; 95 % intervals +- 1.96 SE in summary.json and "
                       "model.toml); '(from stage 1)': kept at its stage-1 value, stage 1's SE "
                       "scaled by its discrepancy with stage 2; '(nominal)': left nominal, SE of "
                       "the design range; flow-gain SEs include the grid term (the tables' "
                       "curvature between knots). 'not identified': the logs do not excite it "
                       "and the nominal value is kept. Flow gains: the flow at a 1 MPa drop ("
                       f"1e-7 m^3/s/sqrt(Pa) = {fmt_sig(1e-7 * K_TO_LPM_AT_1MPA)} L/min)."))


def _mul(x: float | None, s: float) -> float | None:
    return None if x is None else x * s


def ident_knot_table(name: str, v: ValveSummary) -> Table:
    """Flow-table knots of valve ``name``: identified, standard error, nominal, samples."""
    K, K_se, K_nominal = valve_gains(v)
    rows = []
    for j, s in enumerate(v.opening_grid):
        ok = bool(v.identified and v.knot_identified[j])
        val, se = _pm(float(K[j]), float(K_se[j]), K_TO_LPM_AT_1MPA, ok, _knot_status(v, j))
        if j == 0 and ok:
            se = "exact (closed)"  # K = 0 at the deadband edge by definition, no estimate
        rows.append((fmt_sig(float(s)), val, se, fmt_sig(float(K_nominal[j]) * K_TO_LPM_AT_1MPA),
                     str(int(v.knot_samples[j]))))
    status = "" if v.identified else " (valve not identified: nominal kept)"
    return Table(key=f"ident-knots-{name}", title=f"Valve {name} flow table{status}",
                 columns=("opening above deadband (V)", "K (L/min at 1 MPa)", "standard error",
                          "nominal", "samples"),
                 rows=tuple(rows),
                 short_columns=("opening (V)", "K (L/min at 1 MPa)", "SE", "nominal",
                                "samples"))


def ident_fit_table(ident: IdentificationSummary) -> Table | None:
    """Fit % on the validation log and of the equation error, with how they were made;
    None when the summary has neither."""
    rows = []
    val = ident.validation
    if val is not None:
        how = (f"free-run simulation over {fmt_sig(val.horizon_s)} s of "
               f"{val.file}; initial state: {val.initial_state}")
        rows.append(("validation log, P1", fmt_fixed(val.fit_P1, 1), how))
        rows.append(("validation log, P2", fmt_fixed(val.fit_P2, 1), how))
    eq = ident.equation_error
    if eq is not None:
        logs = "validation log" if eq.data == "validation" else "identification logs"
        how = f"one-step equation error of the continuity equations ({logs})"
        rows.append(("equation error, P1", fmt_fixed(eq.fit_P1, 1), how))
        rows.append(("equation error, P2", fmt_fixed(eq.fit_P2, 1), how))
    if not rows:
        return None
    return Table(key="ident-fit", title="Model fit",
                 columns=("signal", "NRMSE fit (%)", "how"), rows=tuple(rows),
                 note="fit = 100 (1 - ||y - y_hat|| / ||y - mean(y)||).")


def ident_crossval_table(ident: IdentificationSummary) -> Table | None:
    """The leave-one-log-out folds beside the main fit (validated on the held-out log):
    fit %, beta and deadbands per fold, or why a fold has none; None without folds."""
    folds = ident.cross_validation
    if not folds:
        return None

    def dbs(values: tuple[float | None, ...]) -> str:
        return " ".join(fmt_fixed(d, 2) for d in values) if values else DASH

    val = ident.validation
    main = ["all identification logs", fmt_fixed(val.fit_P1 if val else None, 1),
            fmt_fixed(val.fit_P2 if val else None, 1),
            fmt_sig(_mul(ident.beta.value, 1e-6), 4),
            dbs(tuple(v.deadband.value if v.identified and v.deadband.identified else None
                      for v in ident.valves.values())),
            f"the model{_beta_interval(ident)}; fit on the held-out log {val.file}" if val
            else f"the model{_beta_interval(ident)} (no held-out log)"]
    rows = [tuple(main)]
    for f in folds:
        note = f"fitted on {', '.join(f.fitted_on)}"
        if f.reason is not None:
            note = f"{'not validated' if f.beta is not None else 'not identified'}: {f.reason}"
        rows.append((f"without {f.file}", fmt_fixed(f.fit_P1, 1), fmt_fixed(f.fit_P2, 1),
                     fmt_sig(_mul(f.beta, 1e-6), 4), dbs(f.deadbands), note))
    return Table(key="ident-crossval", title="Leave-one-log-out cross-validation",
                 columns=("model", "fit P1 (%)", "fit P2 (%)", "beta (MPa)",
                          "deadbands v1-v5 (V)", "how"), rows=tuple(rows),
                 note="Each fold refits the model on the other identification logs (same "
                      "estimator) and free-runs it on the log left out; fit = NRMSE fit, "
                      "100 (1 - ||y - y_hat|| / ||y - mean(y)||). The spread of beta and "
                      "the deadbands over the folds shows how much they depend on the logs "
                      "fitted. \u2014: not identified (a deadband) or not computed.")


def _beta_interval(ident: IdentificationSummary) -> str:
    """`` (beta 95 % interval lo-hi MPa)``, or nothing without one."""
    ci = ident.beta.ci95
    return "" if ci is None else \
        f" (beta 95 % interval {fmt_sig(ci[0] * 1e-6, 4)}-{fmt_sig(ci[1] * 1e-6, 4)} MPa)"
