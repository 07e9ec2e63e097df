"""The report of a sweep folder (``pvtool report SWEEPDIR``): its sections, figures and
tables, laid out by :mod:`pvtool.report.sweep_render` with the report's HTML and PDF
machinery.

1. ``sweep-summary``: what ran (design, samples, seed, model) and, per scenario and
   controller, runs, failures, the share of runs meeting the paper's 0.01 rad on max |z1|
   and the median and worst figures;
2. ``sweep-coordination``: the robustness page's coordination figures next to tracking,
   per scenario and controller: the worst and median max |z1|, off-side deviation from
   P0 (RMS, max), mode switches, short modes, final-hold supply energy and estimate
   swings, each with its acceptance bound (:mod:`pvtool.sweep.acceptance`), and the
   share of runs meeting them all;
3. ``sweep-distributions``: empirical CDFs of max |z1|, final |z1| and the supply energy,
   one line per controller, one row of panels per scenario;
4. ``sweep-worst``: the worst runs with their parameters, and the ``pvtool simulate``
   command that reruns each (``worst.csv``, :mod:`pvtool.sweep.worst`);
5. ``sweep-sensitivity`` (design ``sobol`` only): first-order and total Sobol indices
   with their 95 % bootstrap intervals as bars, and the table;
6. ``inputs``: the files read, with their sha256.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure, SubFigure

from pvtool.errors import InputError
from pvtool.fileio import file_sha256
from pvtool.report import tables as T
from pvtool.report.sections import FigureItem, Page, Section, TableItem
from pvtool.report.style import A4_WIDTH_IN, controller_color, controller_label, fmt_sig
from pvtool.sweep.acceptance import ACCEPTANCE, Bound, meets_all
from pvtool.sweep.results import SWEEP_JSON, SweepTable, read_document, read_table
from pvtool.sweep.run import COUNT_METRICS
from pvtool.sweep.sensitivity import SENSITIVITY_CSV, SOBOL_METRICS
from pvtool.sweep.worst import WORST_CSV

#: The paper's bound on max |z1|, rad.
Z1_BOUND = 0.01
#: Metrics shown: column, axis label, scale to the shown unit.
SHOWN = (("max_abs_z1", "max |z1| (mrad)", 1e3), ("final_abs_z1", "final |z1| (mrad)", 1e3),
         ("E_supply", "supply energy (kJ)", 1e-3))
#: Coordination figures of the worst-runs table (columns of the results, with their
#: acceptance bounds; the coordination page has all of them).
WORST_SHOWN = ("offside_dev_max", "n_switches", "n_short_modes", "E_supply_final_hold",
               "estimate_swings")
#: Axis range of the Sobol bars: indices lie in [0, 1]; estimates beyond are sampling
#: noise of a small design (the table has every number).
SOBOL_YLIM = (-0.25, 1.25)
#: Title of the sweep report.
SWEEP_TITLE = "Programmable-valve boom: sweep report"


@dataclass(frozen=True, eq=False)
class SweepInputs:
    """Everything a sweep report is built from: the folder, its results table, the
    sweep.json document, the worst-runs table, the Sobol indices (None unless design
    ``sobol``), the ``generated`` text and pvtool's version."""

    folder: Path
    table: SweepTable
    document: dict
    worst: pd.DataFrame
    sensitivity: pd.DataFrame | None
    generated: str
    report_version: str

    @property
    def notices(self) -> tuple[str, ...]:
        n = int(self.document.get("failed", 0))
        return (f"{n} runs failed (divergence guard or errors); see the worst runs",) \
            if n else ()

    def input_files(self) -> list[tuple[str, str, str]]:
        """``(role, path, sha256)`` of every file the report reads."""
        names = [("sweep record", SWEEP_JSON), ("results", "results.csv"),
                 ("worst runs", WORST_CSV)]
        if self.sensitivity is not None:
            names.append(("Sobol indices", SENSITIVITY_CSV))
        return [(role, str(self.folder / n), file_sha256(self.folder / n))
                for role, n in names]


def is_sweep_folder(folder: Path) -> bool:
    """Whether ``folder`` is a sweep folder (it has sweep.json)."""
    return (Path(folder) / SWEEP_JSON).is_file()


def load_sweep(folder: Path, generated: str, version: str) -> SweepInputs:
    """Read and check a sweep folder (``InputError`` naming the file)."""
    folder = Path(folder)
    doc = read_document(folder)
    table = read_table(folder)
    wpath = folder / WORST_CSV
    if not wpath.is_file():
        raise InputError(f"{wpath}: no such file (not a finished sweep folder)")
    worst = pd.read_csv(wpath, dtype={"plant": str, "command": str})
    sens = None
    if doc.get("design") == "sobol":
        spath = folder / SENSITIVITY_CSV
        if not spath.is_file():
            raise InputError(f"{spath}: no such file (a sobol sweep writes it)")
        sens = pd.read_csv(spath, keep_default_na=False, na_values=[""],
                           dtype={"supply": str})
    return SweepInputs(folder, table, doc, worst, sens, generated, version)


def _groups(frame: pd.DataFrame):
    return frame.groupby(["scenario", "controller"], sort=False)


def _move(r: pd.Series, sampled_payload: bool) -> str:
    """A run's trajectory and the scenario's payload (unless the sweep samples it)."""
    return r["trajectory"] if sampled_payload else f"{r['trajectory']}, " \
                                                   f"{r['payload_schedule']} kg"


def _scenario_name(g: pd.DataFrame) -> str:
    """Trajectory, the scenario's payload (unless the sweep samples it) and supply."""
    return f"{_move(g.iloc[0], 'payload' in g)}, {g.iloc[0]['supply']} supply"


def summary_table(inputs: SweepInputs) -> T.Table:
    """Runs, failures, share within 0.01 rad, median and worst per scenario and controller."""
    rows = []
    for (_, ctrl), g in _groups(inputs.table.frame):
        ok = g[g["status"] == "ok"]
        share = (ok["max_abs_z1"] < Z1_BOUND).sum() / len(g)
        rows.append((_scenario_name(g), controller_label(ctrl), str(len(g)),
                     str(len(g) - len(ok)), f"{share * 100:.1f}",
                     fmt_sig(ok["max_abs_z1"].median() * 1e3 if len(ok) else None),
                     fmt_sig(ok["max_abs_z1"].max() * 1e3 if len(ok) else None),
                     fmt_sig(ok["final_abs_z1"].median() * 1e3 if len(ok) else None),
                     fmt_sig(ok["E_supply"].median() / 1e3 if len(ok) else None)))
    return T.Table("sweep-summary", "Runs meeting the paper's 0.01 rad",
                   ("scenario", "controller", "runs", "failed", "max|z1| < 10 mrad (%)",
                    "median max|z1| (mrad)", "worst max|z1| (mrad)",
                    "median final|z1| (mrad)", "median E_supply (kJ)"), tuple(rows),
                   note=f"Model {inputs.document['model']['path']}; the parameters change the "
                        "simulated plant only, the controllers keep the model. Shares count "
                        "failed runs as not meeting the bound.")


def _worst_median(values: pd.Series, bound: Bound) -> str:
    """``worst (median)`` of a metric's values (SI) in the bound's unit; a dash where
    the metric does not apply."""
    v = values.dropna().to_numpy(dtype=float)
    if not len(v):
        return T.DASH
    return f"{_shown(float(v.max()), bound)} ({_shown(float(np.median(v)), bound)})"


def _shown(value: float, bound: Bound) -> str:
    """A figure (SI) in the bound's unit: counts as whole numbers (a median may end in
    a half), the others to 3 significant digits."""
    if bound.column in COUNT_METRICS and np.isfinite(value):
        return f"{value:g}"
    return fmt_sig(value * bound.scale)


def coordination_table(inputs: SweepInputs) -> T.Table:
    """Per scenario and controller: the share of runs meeting every acceptance bound and
    the worst (median) of each bounded figure, with the estimate of the worst swings."""
    rows = []
    for (_, ctrl), g in _groups(inputs.table.frame):
        ok = g[g["status"] == "ok"]
        met = meets_all(g["status"].to_numpy(),
                        {b.column: g[b.column].to_numpy(dtype=float) for b in ACCEPTANCE})
        swings = ok["estimate_swings"].astype(float)
        swung = ok.loc[swings.idxmax(), "estimate_swings_of"] if swings.notna().any() else ""
        rows.append((_scenario_name(g), controller_label(ctrl), str(len(g)),
                     f"{met.mean() * 100:.1f}",
                     *(_worst_median(ok[b.column], b) for b in ACCEPTANCE),
                     swung or T.DASH))
    return T.Table("sweep-coordination", "Coordination next to tracking: worst (median)",
                   ("scenario", "controller", "runs", "meets all (%)",
                    *(b.heading for b in ACCEPTANCE), "worst estimate"), tuple(rows),
                   note="Each cell: the worst run's figure, the median in brackets; in the "
                        "header the acceptance bound (< below, else at most). Off-side: "
                        "|P_off - P0| while tracking (none on the four-way valve); short "
                        "modes: entered and left within 10 ms; final-hold energy: supply "
                        "energy of the run's last second; estimate swings: crossings of "
                        "one estimate from a projection bound to the other, the worst "
                        "estimate the one that swung most in the worst run. A failed run "
                        "meets no bound.")


def ecdf_figure(inputs: SweepInputs, fig: Figure | SubFigure | None = None):
    """ECDFs of :data:`SHOWN` per controller, a row of panels per scenario."""
    f = inputs.table.frame
    scen = list(dict.fromkeys(f["scenario"]))
    fig = fig or Figure(figsize=(A4_WIDTH_IN, 1.0 + 1.9 * len(scen)), layout="constrained")
    axes = fig.subplots(len(scen), len(SHOWN), squeeze=False)
    for i, si in enumerate(scen):
        g = f[f["scenario"] == si]
        for j, (col, label, scale) in enumerate(SHOWN):
            ax = axes[i, j]
            for ctrl, gc in g.groupby("controller", sort=False):
                x = np.sort(gc.loc[gc["status"] == "ok", col].to_numpy(dtype=float)) * scale
                y = np.arange(1, len(x) + 1) / len(gc)
                ax.step(x, y, where="post", color=controller_color(ctrl),
                        label=controller_label(ctrl), lw=1.2)
            if col == "max_abs_z1":
                ax.axvline(Z1_BOUND * 1e3, color="#000000", lw=0.8, ls="--")
            ax.set_ylim(0, 1.02)
            ax.set_xlabel(label)
            if j == 0:
                ax.set_ylabel(f"{_scenario_name(g)}\nshare of runs")
    axes[0, 0].legend(fontsize=6.5, loc="lower right")
    return fig


def worst_table(inputs: SweepInputs) -> T.Table:
    """The worst runs with their tracking and coordination figures."""
    f = inputs.table.frame.set_index("run")
    shown = [b for b in ACCEPTANCE if b.column in WORST_SHOWN]
    rows = []
    for run in inputs.worst["run"]:
        r = f.loc[int(run)]
        rows.append((str(int(run)), _move(r, "payload" in f), controller_label(r["controller"]),
                     r["status"] + (f": {r['reason']}" if r["reason"] else ""),
                     fmt_sig(r["max_abs_z1"] * 1e3), fmt_sig(r["final_abs_z1"] * 1e3),
                     *(_shown(float(r[b.column]), b) for b in shown),
                     r["estimate_swings_of"] or T.DASH))
    return T.Table("sweep-worst", "Worst runs (largest max |z1|, and failed runs)",
                   ("run", "move", "controller", "status", "max|z1| (mrad)",
                    "final|z1| (mrad)", *(b.heading for b in shown), "swinging estimate"),
                   tuple(rows),
                   note="The bounds in the headers as on the coordination page; their "
                        "parameters in the next table.")


def worst_parameters_table(inputs: SweepInputs) -> T.Table:
    """The parameters of the worst runs, in spec order."""
    f = inputs.table.frame.set_index("run")
    names = [p["name"] for p in inputs.document["spec"]["parameters"]]
    rows = tuple((str(int(run)), *(fmt_sig(float(f.loc[int(run), k]), 4) for k in names))
                 for run in inputs.worst["run"])
    return T.Table("sweep-worst-parameters", "Their parameters", ("run", *names), rows,
                   note="Parameters as in the spec: factors on the model's value, "
                        "shifts in V, Tc in N m, payload in kg.")


def command_table(inputs: SweepInputs) -> T.Table:
    """The command that reruns each worst run as one ``pvtool simulate``."""
    rows = tuple((str(int(r["run"])), str(r["command"])) for _, r in inputs.worst.iterrows())
    return T.Table("sweep-commands", "Rerun one of them", ("run", "command"), rows)


def sobol_figure(inputs: SweepInputs, fig: Figure | SubFigure | None = None):
    """First-order (solid) and total (light) Sobol indices with 95 % intervals, a row of
    panels per scenario and controller, a column per metric."""
    s = inputs.sensitivity
    assert s is not None
    groups = list(dict.fromkeys(zip(s["scenario"], s["controller"], strict=True)))
    fig = fig or Figure(figsize=(A4_WIDTH_IN, 0.8 + 1.7 * len(groups)), layout="constrained")
    axes = fig.subplots(len(groups), len(SOBOL_METRICS), squeeze=False)
    for i, (si, ctrl) in enumerate(groups):
        for j, metric in enumerate(SOBOL_METRICS):
            ax = axes[i, j]
            d = s[(s["scenario"] == si) & (s["controller"] == ctrl) & (s["metric"] == metric)]
            x = np.arange(len(d))
            for off, key, alpha in ((-0.2, "S1", 1.0), (0.2, "ST", 0.45)):
                v = d[key].to_numpy(dtype=float)
                err = np.vstack([v - d[f"{key}_low"].to_numpy(dtype=float),
                                 d[f"{key}_high"].to_numpy(dtype=float) - v])
                ax.bar(x + off, v, 0.4, color=controller_color(ctrl), alpha=alpha,
                       label=key, yerr=np.clip(err, 0, None), ecolor="#333333",
                       error_kw={"lw": 0.6, "capsize": 1.5})
            ax.set_xticks(x, d["parameter"], fontsize=6, rotation=90)
            ax.axhline(0, color="#000000", lw=0.5)
            ax.set_ylim(*SOBOL_YLIM)
            ax.set_title(f"{d['trajectory'].iloc[0]}, {controller_label(ctrl)}: "
                         f"{metric}", fontsize=7)
    axes[0, 0].legend(fontsize=6.5)
    return fig


def sobol_tables(inputs: SweepInputs) -> list[T.Table]:
    """The indices with their intervals, a table per scenario and controller."""
    assert inputs.sensitivity is not None
    return [_sobol_table(g) for _, g in inputs.sensitivity.groupby(
        ["scenario", "controller"], sort=False)]


def _sobol_table(s: pd.DataFrame) -> T.Table:

    def ci(r, k):
        return f"{fmt_sig(r[k])} [{fmt_sig(r[k + '_low'])}, {fmt_sig(r[k + '_high'])}]"

    r0 = s.iloc[0]
    rows = tuple((r["metric"], r["parameter"], ci(r, "S1"), ci(r, "ST"))
                 for _, r in s.iterrows())
    return T.Table(f"sweep-sobol-{int(r0['scenario'])}-{r0['controller']}",
                   f"Sobol indices, {r0['trajectory']}, {controller_label(r0['controller'])}"
                   " (95 % bootstrap intervals)",
                   ("metric", "parameter", "first order S1", "total ST"), rows,
                   note=f"{int(s['n'].iloc[0])} base points per scenario and controller "
                        "(Saltelli design); a group with a failed run has none.")


def inputs_table(inputs: SweepInputs) -> T.Table:
    """Every file the report reads, with its sha256."""
    return T.Table("inputs", "Input files", ("file", "path", "sha256"),
                   tuple(inputs.input_files()))


def sweep_intro(inputs: SweepInputs) -> str:
    """What ran: the spec's name, design, samples, seed, runs, failures, the model."""
    d = inputs.document
    return (f"Sweep {d['spec']['name']!r}: design {d['design']}, {d['spec']['samples']} "
            f"samples, seed {d['seed']}, {d['runs']} runs ({d['failed']} failed).")


def sweep_sections(inputs: SweepInputs) -> tuple[Section, ...]:
    """The sections of the sweep report (module docstring)."""
    n_scen = len(set(inputs.table.frame["scenario"]))
    secs = [
        Section("sweep-summary", "Sweep summary", (Page(
            "Sweep summary", (TableItem(summary_table(inputs), max_chars=28),),
            layout="tables", heading=SWEEP_TITLE, intro=sweep_intro(inputs)),)),
        Section("sweep-coordination", "Coordination figures", (Page(
            "Coordination next to tracking",
            (TableItem(coordination_table(inputs), fontsize=6.5, max_chars=22),),
            layout="tables", heading="Coordination figures",
            intro="Off-side pressure, mode chatter, hold energy and estimates next to "
                  "tracking, with the robustness corners' acceptance bounds."),)),
        Section("sweep-distributions", "Metric distributions", (Page(
            "Metric distributions", (FigureItem(
                "sweep-ecdf", partial(ecdf_figure, inputs),
                "Empirical CDF of each metric over the runs, per controller (failed runs "
                "never reach 1); dashed: the paper's 0.01 rad.",
                min(1.0 + 1.9 * n_scen, 9.5)),)),)),
        Section("sweep-worst", "Worst runs", (
            Page("Worst runs and their parameters",
                 (TableItem(worst_table(inputs), fontsize=6.0, max_chars=40),
                  TableItem(worst_parameters_table(inputs), fontsize=6.0, max_chars=40)),
                 layout="tables", heading="Worst runs"),
            Page("How to rerun the worst runs",
                 (TableItem(command_table(inputs), fontsize=5.5, max_chars=150),),
                 layout="tables", heading="Rerun the worst runs"))),
    ]
    if inputs.sensitivity is not None:
        n_groups = len(set(zip(inputs.sensitivity["scenario"],
                               inputs.sensitivity["controller"], strict=True)))
        secs.append(Section("sweep-sensitivity", "Sensitivity", (
            Page("Sobol indices", (FigureItem(
                "sweep-sobol", partial(sobol_figure, inputs),
                "First-order (solid) and total (light) Sobol indices of each parameter "
                "with 95 % bootstrap intervals; axis cut at -0.25 and 1.25 (indices lie "
                "in 0..1, estimates beyond are sampling noise; the tables have them all).",
                min(0.8 + 1.7 * n_groups, 9.8)),)),
            *(Page(f"Sobol indices: {t.title}", (TableItem(t, fontsize=6.5, max_chars=40),),
                   layout="tables", heading="Sobol indices") for t in sobol_tables(inputs)))))
    secs.append(Section("inputs", "Inputs", (Page(
        "Input files and their sha256", (TableItem(inputs_table(inputs), fontsize=6.5,
                                                   max_chars=64),),
        layout="tables", heading="Inputs"),)))
    return tuple(secs)
