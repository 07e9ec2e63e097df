"""Look of the report: controller names and colours, line styles, display units and the
matplotlib settings that make figures legible at A4 and byte-for-byte reproducible.

Colours are the Okabe-Ito colour-blind-safe palette; a controller has the same colour in
every figure. Controller names, labels and colours come from the controller registry
(:mod:`pvtool.control.registry`). Quantities within one controller are told apart by
line style (solid P1 / dashed P2, solid constant-pressure / dashed load-sensing energy).

Figures are :class:`matplotlib.figure.Figure` objects saved through the non-interactive
Agg/SVG/PDF canvases; pyplot and the interactive backend are never used, so building a
report neither needs a display nor changes the backend of the calling process.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from types import MappingProxyType

import matplotlib as mpl
import numpy as np

from pvtool.control.registry import REGISTRY, matrix_controllers
from pvtool.sim.scenario import has_disturbance
from pvtool.sim.schedule import Schedule

#: Controllers of a run matrix, in report order (from :mod:`pvtool.control.registry`).
CONTROLLERS = matrix_controllers()
#: Human names of the matrix controllers.
CONTROLLER_LABELS = MappingProxyType({c: REGISTRY[c].label for c in CONTROLLERS})
#: One colour per matrix controller, used in every figure.
CONTROLLER_COLORS = MappingProxyType({c: REGISTRY[c].color for c in CONTROLLERS})
#: Lighter tints of the controller colours, for the second quantity of a panel (P2).
CONTROLLER_TINTS = MappingProxyType({c: REGISTRY[c].tint for c in CONTROLLERS})
#: Identification figures: identified values and the nominal (prior) model.
IDENTIFIED_COLOR = "#009E73"
NOMINAL_COLOR = "#000000"
MEASURED_COLOR = "#000000"
#: Desired trajectory and reference lines.
DESIRED_COLOR = "#000000"
#: Background shading of the energy-free modes (T3, R1, R3) in the mode panel.
ENERGY_FREE_SHADE = "#CCEBDD"
#: Shading of opening ranges that the identification logs did not excite.
UNEXCITED_SHADE = "#D9D9D9"

#: Figure width for a portrait A4 page with margins, in.
A4_WIDTH_IN = 7.3
#: A4 page size, in.
A4_PAGE_IN = (8.27, 11.69)

#: Fixed salt of matplotlib's SVG ids (reproducible output).
SVG_HASHSALT = "pvtool-report"

#: matplotlib settings of every report figure.
RC = MappingProxyType({
    "font.family": "DejaVu Sans",
    "font.size": 8.5,
    "axes.titlesize": 9.0,
    "axes.labelsize": 8.5,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "legend.fontsize": 7.5,
    "legend.framealpha": 0.9,
    "lines.linewidth": 1.2,
    "axes.grid": True,
    "grid.color": "#E0E0E0",
    "grid.linewidth": 0.6,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.axisbelow": True,
    "svg.hashsalt": SVG_HASHSALT,
    "svg.fonttype": "path",
    "pdf.fonttype": 42,
    "path.simplify": True,
    "figure.dpi": 100,
    "savefig.dpi": 100,
    # text from files (scenario, sweep and trajectory names) is drawn as written: a "$"
    # starts no mathtext and no LaTeX run, so "$x_{$" is text, not a parse error
    "text.parse_math": False,
    "text.usetex": False,
})


@contextmanager
def report_style() -> Iterator[None]:
    """Context in which report figures are built and saved (see :data:`RC`)."""
    with mpl.rc_context(dict(RC)):
        yield


def controller_label(name: str) -> str:
    """Display name of a controller (the name itself when unknown)."""
    return CONTROLLER_LABELS.get(name, name)


def controller_color(name: str) -> str:
    """Colour of a controller; unknown controllers get a neutral dark grey."""
    return CONTROLLER_COLORS.get(name, "#333333")


def controller_tint(name: str) -> str:
    """Lighter tint of a controller's colour."""
    return CONTROLLER_TINTS.get(name, "#999999")


def payload_text(payload: Schedule) -> str:
    """``25 kg``, or ``0 kg \u2192 25 kg at 4.8 s`` for a payload schedule."""
    parts = [f"{v:g} kg" + (f" at {t:g} s" if t > 0 else "")
             for t, v in zip(payload.times, payload.values, strict=True)]
    return " \u2192 ".join(parts)


def _scenario_extra(disturbance: Schedule, name: str, torque_prefix: str) -> str:
    """``", {name}"``, or without a name ``", {torque_prefix}{schedule} N m@s"`` when there
    is a disturbance torque, else nothing."""
    if name:
        return f", {name}"
    if has_disturbance(disturbance):
        return f", {torque_prefix}{disturbance.text} N m@s"
    return ""


#: How titles name a supply model (the paper's constant supply: nothing).
SUPPLY_WORDS = {"constant": "", "load-sensing": "load-sensing pump"}


def scenario_title(trajectory: str, payload: Schedule, disturbance: Schedule,
                   name: str = "", supply: str = "constant") -> str:
    """``"Fast trajectory, 25 kg payload"``; with a payload schedule ``"Slow trajectory,
    payload 0 kg \u2192 25 kg at 4.8 s"``; then the scenario's name (``", overrunning
    load"``) or, without one, ``", disturbance torque ..."`` when there is a torque; then
    ``", load-sensing pump"`` for that supply."""
    if len(payload.times) > 1:
        load = f"payload {payload_text(payload)}"
    else:
        load = "no payload" if payload.initial == 0 else f"{payload.initial:g} kg payload"
    return (f"{trajectory.capitalize()} trajectory, {load}"
            + _scenario_extra(disturbance, name, "disturbance torque ")
            + (f", {SUPPLY_WORDS[supply]}" if SUPPLY_WORDS.get(supply) else ""))


def scenario_short(trajectory: str, payload: Schedule, disturbance: Schedule,
                   name: str = "", supply: str = "constant") -> str:
    """``"fast, 25 kg"``, ``"slow, 0 kg, overrunning load"``, ``"fast, 25 kg, LS"``: a
    scenario in table rows (``LS``: load-sensing pump)."""
    return (f"{trajectory}, {payload_text(payload)}" + _scenario_extra(disturbance, name, "T ")
            + (", LS" if supply == "load-sensing" else ""))


def disturbance_note(disturbance: Schedule) -> str:
    """The disturbance torque in words (empty without one)."""
    if not has_disturbance(disturbance):
        return ""
    points = ", ".join(disturbance.text.split(","))
    return f"Disturbance torque, N m@s (linear in between; unknown to the controllers): {points}."


# ------------------------------------------------------------------ number formatting

def fmt_sig(x: float | None, digits: int = 3) -> str:
    """``x`` rounded to ``digits`` significant digits, plain notation for 1e-4..1e6.

    ``None`` and non-finite numbers give an em dash.
    """
    if x is None or not math.isfinite(x):
        return "\u2014"
    if x == 0:
        return "0"
    mag = math.floor(math.log10(abs(float(f"{x:.{digits - 1}e}"))))
    if mag < -4 or mag >= 6:
        return f"{x:.{digits - 1}e}"
    decimals = max(digits - 1 - mag, 0)
    return f"{x:.{decimals}f}"


def fmt_fixed(x: float | None, decimals: int = 1) -> str:
    """``x`` with a fixed number of decimals (em dash for ``None``/non-finite)."""
    if x is None or not math.isfinite(x):
        return "\u2014"
    s = f"{x:.{decimals}f}"
    return "0" + s[2:] if s.startswith("-0") and float(s) == 0 else s


# --------------------------------------------------------------- reproducible layout

#: Decimals of the frozen axes positions (figure fractions).
LAYOUT_DECIMALS = 6


def _snap(v: float) -> float:
    return round(float(v), LAYOUT_DECIMALS) + 0.0  # + 0.0 turns -0.0 into 0.0


def _snap_tree(fig) -> None:
    """Round the positions of the sub-figures and axes of ``fig``, recursively."""
    for sub in getattr(fig, "subfigs", []):
        pts = sub.bbox_relative.get_points()
        sub.bbox_relative.set_points(np.array([[_snap(v) for v in p] for p in pts]))
        _snap_tree(sub)
    for ax in fig.axes:
        x0, y0, w, h = ax.get_position(original=False).bounds
        ax.set_position([_snap(v) for v in (x0, y0, w, h)], which="both")


def freeze_layout(fig) -> None:
    """Run the figure's layout engine once, round every axes position to
    :data:`LAYOUT_DECIMALS` decimals and switch the engine off.

    Constrained layout's result can differ in the last bits between otherwise identical
    builds (font-metric caches warm up); those bits reach the output through SVG clip-path
    ids and path simplification. Rounded positions make the output byte-identical.
    """
    fig.draw_without_rendering()
    _snap_tree(fig)
    fig.set_layout_engine("none")
