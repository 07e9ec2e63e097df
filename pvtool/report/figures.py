"""The report's figures (matplotlib, Agg backend), built from the checked inputs of
:mod:`pvtool.report.build`.

* :func:`scenario_figure`: the paper's five panels (Figs. 4-7) for one scenario: tracking
  error z1; angular velocity, desired and actual; P1 and P2 with P0 marked; cumulative
  supply energy with a constant-pressure supply and with a load-sensing pump; working mode.
* :func:`tracking_comparison_figure`: ``offside`` against ``constp0`` tracking error per
  scenario, with their mode changes marked.
* :func:`energy_bars_figure`: supply energy per controller and scenario, grouped bars.
* :func:`flow_map_figure`, :func:`validation_figure`, :func:`autocorr_figure`: the
  identification results.

Figures are created with :class:`matplotlib.figure.Figure` (no pyplot state) and must be
built and saved inside :func:`pvtool.report.style.report_style`.
"""

from __future__ import annotations

import textwrap

import numpy as np
from matplotlib.figure import Figure, SubFigure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

from pvtool.identify.parameters import ESTIMATED
from pvtool.identify.results.summary import IdentificationSummary
from pvtool.report.build import RunData, RunMatrix, Scenario
from pvtool.report.style import (
    A4_WIDTH_IN,
    DESIRED_COLOR,
    ENERGY_FREE_SHADE,
    IDENTIFIED_COLOR,
    MEASURED_COLOR,
    NOMINAL_COLOR,
    UNEXCITED_SHADE,
    controller_color,
    controller_label,
    controller_tint,
    fmt_fixed,
    fmt_sig,
)
from pvtool.report.tables import K_TO_LPM_AT_1MPA, knot_band, valve_gains
from pvtool.sim.metrics import ENERGY_FREE, MODE_NAMES, P0_DEFAULT, mode_names

#: Roles of the five cartridges (docs/EQUATIONS.md, "Plant").
VALVE_ROLES = {"v1": "head \u2192 tank", "v2": "supply \u2192 head",
               "v3": "head \u2194 rod (cross-port)", "v4": "supply \u2192 rod",
               "v5": "rod \u2192 tank"}
#: Controller whose run the five-panel figure shows (the paper's).
MAIN_CONTROLLER = "offside"
#: Baseline drawn for reference in the energy panel.
BASELINE_CONTROLLER = "conventional"


def _col(run: RunData, name: str) -> np.ndarray:
    return run.frame[name].to_numpy(dtype=float)


def _panel_letter(ax, letter: str) -> None:
    ax.text(0.0, 1.02, f"({letter})", transform=ax.transAxes, ha="left", va="bottom",
            fontweight="bold", fontsize=9)


def _legend_above(ax, **kw) -> None:
    """Legend in one row just above the axes, right-aligned, so it never hides data."""
    handles, _ = ax.get_legend_handles_labels()
    kw.setdefault("ncols", max(len(handles), len(kw.get("handles", ()))))
    ax.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), frameon=False,
              borderaxespad=0.1, handlelength=2.0, columnspacing=1.2, **kw)


def mode_change_times(run: RunData) -> np.ndarray:
    """Times (s) at which the working mode changes."""
    names = mode_names(run.frame)
    t = _col(run, "t")
    return t[np.flatnonzero(names[1:] != names[:-1]) + 1]


def _figure(fig: Figure | SubFigure | None, height_in: float) -> Figure | SubFigure:
    """``fig`` or, when None, a new constrained-layout figure of the report width."""
    if fig is None:
        return Figure(figsize=(A4_WIDTH_IN, height_in), layout="constrained")
    return fig


def scenario_figure(sc: Scenario, controller: str = MAIN_CONTROLLER,
                    fig: Figure | SubFigure | None = None) -> Figure | SubFigure:
    """The paper's five-panel figure of ``controller``'s run in scenario ``sc`` (drawn
    into ``fig`` when given)."""
    run = sc.runs[controller]
    color, tint = controller_color(controller), controller_tint(controller)
    t = _col(run, "t")
    fig = _figure(fig, 8.6)
    inputs = varying_plant_inputs(run)
    # the mode panel's nine tick labels need its height when a sixth panel shares the page
    ratios = (1, 1, 1.1, 1.1, 1.5, 0.8) if inputs else (1, 1, 1.1, 1.1, 1.15)
    axes = fig.subplots(len(ratios), 1, sharex=True, height_ratios=ratios)
    fig.suptitle(f"{sc.title}: {controller_label(controller)}", fontsize=10,
                 fontweight="bold")

    ax = axes[0]
    ax.plot(t, _col(run, "z1") * 1e3, color=color, label="z1 = q \u2212 q_d")
    ax.axhline(0.0, color="#888888", lw=0.6)
    ax.set_ylabel("tracking error\nz1 (mrad)")
    _legend_above(ax)

    ax = axes[1]
    ax.plot(t, _col(run, "qd_d"), color=DESIRED_COLOR, ls="--", lw=1.0, label="desired")
    ax.plot(t, _col(run, "qd"), color=color, label="actual")
    ax.set_ylabel("angular velocity\n(rad/s)")
    _legend_above(ax)

    ax = axes[2]
    ax.plot(t, _col(run, "P1") * 1e-6, color=color, label="P1 (head)")
    ax.plot(t, _col(run, "P2") * 1e-6, color=tint, ls="--", label="P2 (rod)")
    ax.axhline(P0_DEFAULT * 1e-6, color=DESIRED_COLOR, ls=":", lw=1.0,
               label=f"P0 = {P0_DEFAULT * 1e-3:g} kPa")
    ax.set_ylabel("chamber pressure\n(MPa)")
    ax.set_ylim(bottom=0.0)
    _legend_above(ax)

    ax = axes[3]
    supply = "load-sensing pump" if sc.supply == "load-sensing" else "constant pressure"
    ax.plot(t, _col(run, "E_supply") * 1e-3, color=color, label=supply)
    if sc.supply == "constant":
        ax.plot(t, _col(run, "E_ls_anticipated") * 1e-3, color=color, ls="--",
                label="anticipated load sensing (paper)")
    base = sc.runs.get(BASELINE_CONTROLLER)
    if base is not None and controller != BASELINE_CONTROLLER:
        tb, bc = _col(base, "t"), controller_color(BASELINE_CONTROLLER)
        ax.plot(tb, _col(base, "E_supply") * 1e-3, color=bc, lw=0.9, zorder=1,
                label=f"{supply}, {BASELINE_CONTROLLER}")
    ax.set_ylabel("supply energy\n(kJ)")
    ax.set_ylim(bottom=0.0)
    _legend_above(ax)

    ax = axes[4]
    ids = np.rint(_col(run, "mode"))
    for i, name in enumerate(MODE_NAMES, start=1):
        if name in ENERGY_FREE:
            ax.axhspan(i - 0.5, i + 0.5, color=ENERGY_FREE_SHADE, lw=0, zorder=0)
    ax.step(t, ids, where="post", color=color, lw=1.2)
    ax.set_yticks(np.arange(1, len(MODE_NAMES) + 1), labels=list(MODE_NAMES), fontsize=6.5)
    ax.set_ylim(0.5, len(MODE_NAMES) + 0.5)
    ax.invert_yaxis()
    ax.grid(axis="y", visible=False)
    ax.set_ylabel("working mode")
    _legend_above(ax, handles=[Patch(color=ENERGY_FREE_SHADE,
                                     label=f"energy-free modes ({', '.join(ENERGY_FREE)})")])
    if inputs:
        _plant_inputs_panel(axes[5], run, inputs)
    axes[-1].set_xlabel("time (s)")
    ax.set_xlim(t[0], t[-1])
    for a, letter in zip(axes, "abcdef", strict=False):
        _panel_letter(a, letter)
        a.yaxis.set_label_coords(-0.065, 0.5)
    return fig


#: Plant inputs a scenario figure shows when they change during the run: CSV column,
#: display scale and label.
PLANT_INPUT_ROWS = (("T_dist", 1.0, "disturbance torque (N m)"), ("mL", 1.0, "payload (kg)"))


def varying_plant_inputs(run: RunData) -> tuple[str, ...]:
    """The plant input columns (``T_dist``, ``mL``) of a run that are in its CSV and not
    zero throughout (the disturbance) or not constant (the payload)."""
    out = []
    for name, _, _ in PLANT_INPUT_ROWS:
        if name in run.frame:
            v = _col(run, name)
            if (name == "T_dist" and np.any(v != 0)) or (name == "mL" and np.ptp(v) > 0):
                out.append(name)
    return tuple(out)


def _plant_inputs_panel(ax, run: RunData, inputs: tuple[str, ...]) -> None:
    """Panel (f): the disturbance torque and/or payload the plant got (the second on a
    right-hand axis)."""
    t = _col(run, "t")
    labels = {name: label for name, _, label in PLANT_INPUT_ROWS}
    styles = ("-", "--")
    axes = [ax] if len(inputs) == 1 else [ax, ax.twinx()]
    handles = []
    for a, name, ls in zip(axes, inputs, styles, strict=False):
        (line,) = a.plot(t, _col(run, name), color=DESIRED_COLOR, ls=ls, lw=1.0,
                         label=labels[name].split(" (")[0])
        a.set_ylabel(labels[name].replace(" (", "\n("))
        handles.append(line)
    if len(axes) > 1:
        axes[1].grid(False)
        axes[1].spines["right"].set_visible(True)
    _legend_above(ax, handles=handles)


def tracking_comparison_figure(matrix: RunMatrix,
                               controllers: tuple[str, ...] = ("offside", "constp0"),
                               fig: Figure | SubFigure | None = None) -> Figure | SubFigure:
    """Tracking error z1 of two controllers per scenario, mode changes marked as ticks
    along the top of each panel."""
    n = len(matrix.scenarios)
    fig = _figure(fig, 1.0 + 1.9 * n)
    axes = np.atleast_1d(fig.subplots(n, 1, squeeze=False)[:, 0])
    fig.suptitle("Tracking error, " + " vs ".join(controller_label(c) for c in controllers),
                 fontsize=10, fontweight="bold")
    for ax, sc in zip(axes, matrix.scenarios, strict=True):
        t_max = 0.0
        for k, c in enumerate(controllers):
            run = sc.runs[c]
            t = _col(run, "t")
            t_max = max(t_max, float(t[-1]))
            ax.plot(t, _col(run, "z1") * 1e3, color=controller_color(c),
                    lw=1.1 if k == 0 else 1.0, ls="-" if k == 0 else "--", zorder=3 - k)
            ts = mode_change_times(run)
            top = 1.0 - 0.06 * k
            ax.vlines(ts, top - 0.06, top, transform=ax.get_xaxis_transform(),
                      color=controller_color(c), lw=0.8)
        ax.axhline(0.0, color="#888888", lw=0.6)
        ax.set_title(sc.title, loc="left")
        ax.set_ylabel("z1 (mrad)")
        ax.set_xlim(0.0, t_max)
        ax.set_xlabel("time (s)")
        ax.yaxis.set_major_locator(MaxNLocator(nbins=3))  # short panels: few y ticks
        ax.margins(y=0.25)
    handles = [Line2D([], [], color=controller_color(c), ls="-" if k == 0 else "--",
                      label=controller_label(c)) for k, c in enumerate(controllers)]
    handles.append(Line2D([], [], color="#444444", marker="|", ls="none", markersize=8,
                          label="mode change (ticks at the top)"))
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles))
    return fig


#: Panels of :func:`energy_bars_figure`: (supply model, title).
SUPPLY_PANELS = (("constant", "constant-pressure supply"),
                 ("load-sensing", "load-sensing pump (simulated)"))


def energy_bars_figure(matrix: RunMatrix,
                       fig: Figure | SubFigure | None = None) -> Figure | SubFigure:
    """Simulated supply energy (kJ) per controller per scenario, one panel per supply."""
    ctrls = matrix.controllers
    panels = [(s, t, [sc for sc in matrix.scenarios if sc.supply == s])
              for s, t in SUPPLY_PANELS]
    panels = [p for p in panels if p[2]]
    fig = _figure(fig, 2.7 * len(panels))
    axes = np.atleast_1d(fig.subplots(len(panels), 1))
    fig.suptitle("Supply energy per scenario", fontsize=10, fontweight="bold")
    width = 0.8 / len(ctrls)
    for ax, (_, title, scs) in zip(axes, panels, strict=True):
        x = np.arange(len(scs))
        top = 0.0
        for k, c in enumerate(ctrls):
            vals = np.array([sc.runs[c].metrics.E_supply * 1e-3 for sc in scs])
            top = max(top, float(vals.max()))
            xs = x + (k - (len(ctrls) - 1) / 2) * width
            bars = ax.bar(xs, vals, width * 0.92, color=controller_color(c),
                          label=controller_label(c))
            ax.bar_label(bars, labels=[fmt_sig(v) for v in vals], fontsize=6.5, padding=1.5,
                         rotation=90)  # upright, the labels of neighbouring bars overlap
        ax.set_ylim(0.0, top * 1.3 if top > 0 else 1.0)
        ax.set_ylabel("energy (kJ)")
        ax.set_title(title, loc="left")
        ax.grid(axis="x", visible=False)
        ax.set_xticks(x, labels=[sc.short.replace(", LS", "").replace(", ", "\n")
                                 for sc in scs], fontsize=7)
    handles, _ = axes[0].get_legend_handles_labels()  # in rows of three: one is too wide
    fig.legend(handles=handles, loc="outside lower center", ncols=min(3, len(ctrls)),
               frameon=False)
    return fig


#: Segments of :func:`energy_flow_figure`: (PhaseEnergy attribute, label, colour).
FLOW_SEGMENTS = (
    ("W_mech", "mechanical work (net)", "#000000"),
    ("E_thr1", "throttling v1 (head \u2192 tank)", "#E69F00"),
    ("E_thr2", "throttling v2 (supply \u2192 head)", "#56B4E9"),
    ("E_thr3", "throttling v3 (cross-port)", "#009E73"),
    ("E_thr4", "throttling v4 (supply \u2192 rod)", "#0072B2"),
    ("E_thr5", "throttling v5 (rod \u2192 tank)", "#D55E00"),
    ("E_thr_check", "check valves", "#CC79A7"),
    ("E_compw", "compression", "#F0E442"),
)


def energy_flow_figure(sc: Scenario,
                       fig: Figure | SubFigure | None = None) -> Figure | SubFigure:
    """Where the supply energy of each controller goes over the whole run, stacked: net
    mechanical work, throttling per valve and compression (their sum is the supply energy,
    marked); lowering's released potential energy appears as throttling."""
    ctrls = sc.controllers
    fig = _figure(fig, 2.9)
    ax = fig.subplots(1, 1)
    fig.suptitle(f"{sc.title}: where the energy goes", fontsize=10, fontweight="bold")
    y = np.arange(len(ctrls))
    runs = [sc.runs[c].metrics.phase("run") for c in ctrls]
    pos, neg = np.zeros(len(ctrls)), np.zeros(len(ctrls))
    for attr, label, color in FLOW_SEGMENTS:
        vals = np.array([getattr(r, attr) * 1e-3 if r else 0.0 for r in runs])
        left = np.where(vals >= 0, pos, neg + vals)
        ax.barh(y, np.abs(vals), left=left, color=color, height=0.6, label=label,
                edgecolor="white", linewidth=0.4)
        pos += np.where(vals >= 0, vals, 0.0)
        neg += np.where(vals < 0, vals, 0.0)
    supply = np.array([r.E_supply * 1e-3 if r else 0.0 for r in runs])
    ax.plot(supply, y, "k|", ms=16, mew=2, label="supply energy")
    for yi, s in zip(y, supply, strict=True):
        ax.annotate(f"{fmt_sig(s)} kJ", (s, yi), xytext=(4, 6), textcoords="offset points",
                    fontsize=6.5)
    ax.set_yticks(y, labels=[controller_label(c) for c in ctrls], fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("energy over the run (kJ)")
    ax.axvline(0.0, color="#888888", lw=0.6)
    ax.legend(fontsize=6.5, ncols=3, loc="upper center", bbox_to_anchor=(0.5, -0.28),
              frameon=False)
    return fig


# ------------------------------------------------------------------ identification

def _unexcited_spans(grid: np.ndarray, ok: np.ndarray) -> list[tuple[float, float]]:
    """Opening ranges around knots that are not identified (half-way to neighbours)."""
    edges = np.concatenate([[grid[0]], (grid[1:] + grid[:-1]) / 2, [grid[-1]]])
    spans: list[tuple[float, float]] = []
    for j in np.flatnonzero(~ok):
        a, b = float(edges[j]), float(edges[j + 1])
        if spans and abs(spans[-1][1] - a) < 1e-12:
            spans[-1] = (spans[-1][0], b)
        else:
            spans.append((a, b))
    return spans


def flow_map_figure(ident: IdentificationSummary,
                    fig: Figure | SubFigure | None = None) -> Figure | SubFigure:
    """Identified against nominal flow table of each valve, with the 95 % interval band
    (robust to correlated residuals; +-2 SE for summaries without intervals) and the
    openings the logs did not excite shaded."""
    fig = _figure(fig, 8.0)
    axes = fig.subplots(3, 2).ravel()
    fig.suptitle("Valve flow maps: identified vs nominal", fontsize=10, fontweight="bold")
    s = K_TO_LPM_AT_1MPA
    for ax, (name, v) in zip(axes, ident.valves.items(), strict=False):
        g = np.asarray(v.opening_grid, dtype=float)
        K_id, K_se, K_nominal = valve_gains(v)
        ok = np.zeros(len(g), bool)
        if v.identified:
            ok = np.asarray(v.knot_identified, dtype=bool) & np.isfinite(K_id)
        for a, b in _unexcited_spans(g, ok):
            ax.axvspan(a, b, color=UNEXCITED_SHADE, lw=0, zorder=0)
        ax.plot(g, K_nominal * s, color=NOMINAL_COLOR, ls="--", lw=1.0, marker=".",
                markersize=4, label="nominal")
        if v.identified:
            K = np.where(ok, K_id, np.nan) * s
            lo, hi = knot_band(v, ok)
            ax.fill_between(g, lo * s, hi * s, color=IDENTIFIED_COLOR, alpha=0.25, lw=0)
            ax.plot(g, K, color=IDENTIFIED_COLOR, marker="o", markersize=3.5, lw=1.3)
        else:
            ax.text(0.5, 0.5, "not identified\n(nominal kept)", transform=ax.transAxes,
                    ha="center", va="center", fontsize=9, color="#444444",
                    bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.85})
        db = ""
        if v.identified and v.deadband.value is not None:
            db = f"deadband {fmt_sig(v.deadband.value)} V"
            if v.deadband.nominal is not None:
                db += f" (nominal {fmt_sig(v.deadband.nominal)})"
        # role and deadband on two lines: on one, the titles of v3 and v4 overlapped
        ax.set_title(f"{name}: {VALVE_ROLES.get(name, '')}\n{db}".rstrip(), loc="left",
                     fontsize=9)
        ax.set_xlabel("opening above deadband (V)")
        ax.set_ylabel("flow at 1 MPa (L/min)")
        ax.set_xlim(g[0], g[-1])
        ax.set_ylim(bottom=0.0)
    legend_ax = axes[-1]
    legend_ax.axis("off")
    handles = [Line2D([], [], color=IDENTIFIED_COLOR, marker="o", markersize=3.5,
                      label="identified"),
               Patch(color=IDENTIFIED_COLOR, alpha=0.25, label="95 % interval"),
               Line2D([], [], color=NOMINAL_COLOR, ls="--", marker=".", label="nominal"),
               Patch(color=UNEXCITED_SHADE, label="not excited (nominal kept)")]
    legend_ax.legend(handles=handles, loc="center", fontsize=8.5, frameon=False)
    b = ident.beta
    beta = ("bulk modulus: not identified" if not b.identified or b.value is None
            else f"bulk modulus \u03b2 = {fmt_sig(b.value * 1e-6)} MPa"
                 + (f" ({b.status})" if b.status != ESTIMATED else "" if b.stderr is None
                    else f" \u00b1 {fmt_sig(b.stderr * 1e-6, 2)} MPa (1 SE)"
                    + ("" if b.ci95 is None else f", 95 % [{fmt_sig(b.ci95[0] * 1e-6, 5)}, "
                       f"{fmt_sig(b.ci95[1] * 1e-6, 5)}]")))
    legend_ax.text(0.5, 0.06, beta, transform=legend_ax.transAxes, ha="center", fontsize=8.5)
    return fig


def validation_figure(ident: IdentificationSummary,
                      fig: Figure | SubFigure | None = None) -> Figure | SubFigure:
    """Measured against free-run simulated P1 and P2 on the validation log."""
    val = ident.validation
    assert val is not None
    t = np.asarray(val.t, dtype=float)
    fig = _figure(fig, 4.6)
    axes = fig.subplots(2, 1, sharex=True)
    head = (f"Validation on {val.file}: free-run simulation over "
            f"{fmt_sig(val.horizon_s)} s")
    init = textwrap.fill(f"initial state: {val.initial_state}", width=110)
    fig.suptitle(f"{head}\n{init}", fontsize=9.5)
    series = (("P1", val.P1_meas, val.P1_sim, val.fit_P1),
              ("P2", val.P2_meas, val.P2_sim, val.fit_P2))
    for ax, (k, meas, sim, fit) in zip(axes, series, strict=True):
        ax.plot(t, np.asarray(meas, float) * 1e-6, color=MEASURED_COLOR, lw=0.8,
                label="measured")
        ax.plot(t, np.asarray(sim, float) * 1e-6, color=IDENTIFIED_COLOR,
                lw=1.1, ls="--", label="simulated (identified model)")
        ax.set_ylabel(f"{k} (MPa)")
        ax.set_title(f"{k}: fit {fmt_fixed(fit, 1)} %", loc="left")
        _legend_above(ax)
    axes[-1].set_xlabel("time (s)")
    axes[-1].set_xlim(t[0], t[-1])
    return fig


def autocorr_figure(ident: IdentificationSummary,
                    fig: Figure | SubFigure | None = None) -> Figure | SubFigure:
    """Autocorrelation of the pressure residuals against lag and, when the summary has
    it, their cross-correlation with the input (cylinder velocity) with its 95 % band."""
    ac, cc = ident.residual_autocorr, ident.residual_crosscorr
    assert ac is not None
    fig = _figure(fig, 2.6 if cc is None else 4.8)
    axes = [fig.subplots()] if cc is None else list(fig.subplots(2, 1))
    panels = [(axes[0], ac.lags_s, ac.P1, ac.P2, "autocorrelation",
               "Residual autocorrelation")]
    if cc is not None:
        panels.append((axes[1], cc.lags_s, cc.P1, cc.P2, "cross-correlation",
                       f"Residual cross-correlation with the input {cc.input}"))
        axes[1].axhspan(-cc.band, cc.band, color=UNEXCITED_SHADE, lw=0, zorder=0)
    for ax, lags_s, p1, p2, what, title in panels:
        lags = np.asarray(lags_s, float) * 1e3
        ax.plot(lags, np.asarray(p1, float), color=IDENTIFIED_COLOR, marker=".",
                markersize=3, label="P1 residual")
        ax.plot(lags, np.asarray(p2, float), color="#CC79A7", ls="--", marker=".",
                markersize=3, label="P2 residual")
        ax.axhline(0.0, color="#888888", lw=0.6)
        ax.set_xlabel("lag (ms)")
        ax.set_ylabel(f"{what} (\u2013)")
        ax.set_ylim(-1.05, 1.05)
        ax.set_xlim(lags[0], lags[-1])
        ax.set_title(title, loc="left")
        _legend_above(ax)
    return fig
