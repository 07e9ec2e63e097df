"""The flow surfaces of the identification pages: contours of the steady-state flow
Q(dP, command) of each valve's model table, besides the 1 MPa slice of
:func:`pvtool.report.figures.flow_map_figure`."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure, SubFigure

from pvtool.identify.results.summary import IdentificationSummary
from pvtool.model.valves import table_gain
from pvtool.report.style import A4_WIDTH_IN
from pvtool.report.tables import valve_gains

#: m^3/s -> L/min.
M3S_TO_LPM = 6.0e4
#: Grid of the contours: pressure drops and commands.
N_DP, N_CMD = 61, 81
#: Largest pressure drop shown when the summary has no supply pressure (older files), Pa.
DP_FALLBACK = 7.0e6


def dp_range(ident: IdentificationSummary) -> float:
    """Largest pressure drop of the surfaces: the model's supply pressure, Pa."""
    return ident.supply.Ps if ident.supply is not None else DP_FALLBACK


def model_table(v) -> np.ndarray:
    """The valve's table as the model uses it: identified knots, nominal elsewhere
    (m^3/s/sqrt(Pa))."""
    K, _, K_nominal = valve_gains(v)
    ok = np.asarray(v.knot_identified, bool) & np.isfinite(K) if v.identified else \
        np.zeros(len(K), bool)
    return np.where(ok, K, K_nominal)


def flow_surface(v, dP: np.ndarray, command: np.ndarray) -> np.ndarray:
    """Q (m^3/s) on the grid ``command`` (V, rows) x ``dP`` (Pa, columns): the orifice law
    K(command - deadband) sqrt(dP), Eq. (5), of :func:`model_table`."""
    db = v.deadband.value if v.deadband.value is not None else v.deadband.nominal
    s = np.clip(command - float(db), 0.0, None)
    K = np.asarray(table_gain(s, v.opening_grid, model_table(v)), dtype=float)
    return K[:, None] * np.sqrt(np.clip(dP, 0.0, None))[None, :]


def flow_surface_figure(ident: IdentificationSummary,
                        fig: Figure | SubFigure | None = None) -> Figure | SubFigure:
    """Filled contours of Q(dP, command) in L/min per valve, one colour scale."""
    if fig is None:
        fig = Figure(figsize=(A4_WIDTH_IN, 8.0), layout="constrained")
    axes = fig.subplots(3, 2).ravel()
    fig.suptitle("Valve flow surfaces Q(\u0394P, command) of the model", fontsize=10,
                 fontweight="bold")
    dP = np.linspace(0.0, dp_range(ident), N_DP)
    surfaces = {}
    for name, v in ident.valves.items():
        top = float(v.deadband.value or v.deadband.nominal or 0.0) + v.opening_grid[-1]
        cmd = np.linspace(0.0, top, N_CMD)
        surfaces[name] = (cmd, flow_surface(v, dP, cmd) * M3S_TO_LPM)
    q_max = max(float(q.max()) for _, q in surfaces.values())
    levels = np.linspace(0.0, q_max if q_max > 0 else 1.0, 13)
    cs = None
    for ax, (name, (cmd, Q)) in zip(axes, surfaces.items(), strict=False):
        cs = ax.contourf(dP * 1e-6, cmd, Q, levels=levels, cmap="viridis")
        ax.contour(dP * 1e-6, cmd, Q, levels=levels[1::2], colors="white",
                   linewidths=0.4)
        v = ident.valves[name]
        db = v.deadband.value if v.deadband.value is not None else v.deadband.nominal
        ax.axhline(db, color="white", ls="--", lw=0.8)
        state = "" if v.identified else " (nominal: not identified)"
        ax.set_title(f"{name}{state}", loc="left", fontsize=9)
        ax.set_xlabel("pressure drop \u0394P (MPa)")
        ax.set_ylabel("command (V)")
    axes[-1].axis("off")
    if cs is not None:
        bar = fig.colorbar(cs, ax=axes[-1], location="bottom", fraction=0.6, aspect=12)
        bar.set_label("flow Q (L/min); dashed line: deadband")
    return fig
