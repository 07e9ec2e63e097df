"""Report figures: the paper's panel order, units on every axis, controller colours, the
plotted data equal to the run files, and the identification figures' bands and shading."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest
from matplotlib.collections import LineCollection
from matplotlib.colors import to_hex
from matplotlib.text import Text

from pvtool.control.registry import matrix_controllers
from pvtool.report import figures as F
from pvtool.report.build import load_identification, load_matrix
from pvtool.report.html import figure_svg
from pvtool.report.style import (
    A4_PAGE_IN,
    CONTROLLER_COLORS,
    freeze_layout,
    report_style,
)
from pvtool.sim.metrics import MODE_NAMES

UNIT = re.compile(r"\((s|mrad|rad/s|MPa|kPa|kJ|V|L/min|ms|\u2013)\)")


@pytest.fixture(scope="module")
def matrix(matrix_dir):
    return load_matrix(matrix_dir)


@pytest.fixture(scope="module")
def ident(ident_summary):
    return load_identification(ident_summary).summary


@pytest.fixture(autouse=True)
def _style():
    with report_style():
        yield


def _csv(matrix_dir, label):
    return pd.read_csv(matrix_dir / f"{label}.csv")


def _hex(c) -> str:
    return to_hex(c).lower()


def _check_legible(fig):
    """Fits the A4 width and no text below 6.5 pt."""
    assert fig.get_figwidth() <= A4_PAGE_IN[0] - 0.9
    sizes = [t.get_fontsize() for t in fig.findobj(Text) if t.get_text().strip()]
    assert sizes and min(sizes) >= 6.5


def test_scenario_figure_panels_in_paper_order(matrix, matrix_dir):
    sc = next(s for s in matrix.scenarios if s.key == "fast_25kg")
    fig = F.scenario_figure(sc)
    axes = fig.axes
    assert len(axes) == 5
    labels = [a.get_ylabel() for a in axes]
    for label, word in zip(labels, ("z1", "velocity", "pressure", "energy", "mode"),
                           strict=True):
        assert word in label
    for label in labels[:4]:
        assert UNIT.search(label), label
    assert axes[-1].get_xlabel() == "time (s)"
    assert [t.get_text() for t in axes[-1].get_yticklabels()] == list(MODE_NAMES)
    _check_legible(fig)

    f = _csv(matrix_dir, "fast_25kg_offside")
    z1 = axes[0].get_lines()[0]
    np.testing.assert_allclose(z1.get_ydata(), f["z1"].to_numpy() * 1e3)
    assert _hex(z1.get_color()) == CONTROLLER_COLORS["offside"].lower()
    vel = {ln.get_label(): ln for ln in axes[1].get_lines()}
    np.testing.assert_allclose(vel["desired"].get_ydata(), f["qd_d"])
    np.testing.assert_allclose(vel["actual"].get_ydata(), f["qd"])
    pres = {ln.get_label(): ln for ln in axes[2].get_lines()}
    np.testing.assert_allclose(pres["P1 (head)"].get_ydata(), f["P1"] / 1e6)
    np.testing.assert_allclose(pres["P2 (rod)"].get_ydata(), f["P2"] / 1e6)
    p0 = next(ln for k, ln in pres.items() if k.startswith("P0"))
    np.testing.assert_allclose(p0.get_ydata(), [0.2, 0.2])  # 200 kPa in MPa
    energy = {ln.get_label(): ln for ln in axes[3].get_lines()}
    np.testing.assert_allclose(energy["constant pressure"].get_ydata()[-1],
                               f["E_supply"].iloc[-1] / 1e3)
    np.testing.assert_allclose(energy["anticipated load sensing (paper)"].get_ydata()[-1],
                               f["E_ls_anticipated"].iloc[-1] / 1e3)
    conv = _csv(matrix_dir, "fast_25kg_conventional")
    base = energy["constant pressure, conventional"]
    np.testing.assert_allclose(base.get_ydata()[-1], conv["E_supply"].iloc[-1] / 1e3)
    assert _hex(base.get_color()) == CONTROLLER_COLORS["conventional"].lower()
    mode = axes[4].get_lines()[0]
    np.testing.assert_array_equal(mode.get_ydata(), f["mode"].to_numpy())


def test_comparison_marks_every_mode_change(matrix, matrix_dir):
    fig = F.tracking_comparison_figure(matrix)
    assert len(fig.axes) == len(matrix.scenarios)
    _check_legible(fig)
    for ax, sc in zip(fig.axes, matrix.scenarios, strict=True):
        assert ax.get_ylabel() == "z1 (mrad)" and ax.get_xlabel() == "time (s)"
        lines = ax.get_lines()
        colors = [_hex(ln.get_color()) for ln in lines if len(ln.get_xdata()) > 2]
        assert colors == [CONTROLLER_COLORS["offside"].lower(),
                          CONTROLLER_COLORS["constp0"].lower()]
        ticks = [c for c in ax.collections if isinstance(c, LineCollection)]
        for col, ctrl in zip(ticks, ("offside", "constp0"), strict=True):
            mode = _csv(matrix_dir, f"{sc.key}_{ctrl}")["mode"].to_numpy()
            assert len(col.get_segments()) == np.count_nonzero(np.diff(mode))
            assert _hex(col.get_colors()[0]) == CONTROLLER_COLORS[ctrl].lower()


def test_energy_bars_heights_and_colours(matrix, matrix_dir):
    fig = F.energy_bars_figure(matrix)
    _check_legible(fig)
    ctrls = matrix_controllers()
    assert len(fig.axes) == 2
    for ax, supply in zip(fig.axes, ("constant", "load-sensing"), strict=True):
        assert ax.get_ylabel() == "energy (kJ)"
        scs = [sc for sc in matrix.scenarios if sc.supply == supply]
        bars = ax.patches
        assert len(bars) == len(scs) * len(ctrls) and scs
        k = 0
        for ctrl in ctrls:
            for sc in scs:
                f = _csv(matrix_dir, f"{sc.key}_{ctrl}")
                expect = (f["E_supply"].iloc[-1] - f["E_supply"].iloc[0]) / 1e3
                assert bars[k].get_height() == pytest.approx(expect, rel=1e-9)
                assert _hex(bars[k].get_facecolor()) == CONTROLLER_COLORS[ctrl].lower()
                k += 1


def test_energy_flow_bars_add_up_to_the_supply_energy(matrix, matrix_dir):
    """The stacked segments of each controller are the run's terms from its CSV and add
    up to its supply energy (the balance)."""
    sc = next(s for s in matrix.scenarios if s.key == "slow_25kg_ls")
    fig = F.energy_flow_figure(sc)
    _check_legible(fig)
    ax = fig.axes[0]
    n = len(sc.controllers)
    segs = ax.patches
    assert len(segs) == n * len(F.FLOW_SEGMENTS)
    for i, ctrl in enumerate(sc.controllers):
        f = _csv(matrix_dir, f"{sc.key}_{ctrl}")
        mine = segs[i::n]
        for bar, (col, _, _) in zip(mine, F.FLOW_SEGMENTS, strict=True):
            expect = (f[col].iloc[-1] - f[col].iloc[0]) / 1e3
            assert bar.get_width() == pytest.approx(abs(expect), rel=1e-9, abs=1e-12)
        total = sum(np.sign(b.get_x() + b.get_width()) * b.get_width() for b in mine)
        supply = (f["E_supply"].iloc[-1] - f["E_supply"].iloc[0]) / 1e3
        assert total == pytest.approx(supply, rel=5e-3)


def test_flow_map_band_and_unexcited_shading(ident):
    fig = F.flow_map_figure(ident)
    _check_legible(fig)
    valve_axes = fig.axes[:5]
    for ax in valve_axes:
        assert UNIT.search(ax.get_xlabel()) and UNIT.search(ax.get_ylabel())
    v1, v3 = valve_axes[0], valve_axes[2]
    spans = [p.get_x() for p in v1.patches]
    assert spans, "v1's knots above 6 V are not excited and must be shaded"
    x0 = min(p.get_x() for p in v1.patches)
    assert x0 == pytest.approx(6.5)  # half-way between the last excited knot and the next
    assert len(v1.collections) == 1  # the +-2 SE band
    band = v1.collections[0].get_paths()[0].vertices
    K = np.array(ident.valves["v1"].K, float) * 6e7
    se = np.array(ident.valves["v1"].K_stderr, float) * 6e7
    assert band[:, 1].max() == pytest.approx(np.nanmax(K + 2 * se))
    assert any("not identified" in t.get_text() for t in v3.texts)
    assert len(v3.get_lines()) == 1  # nominal only


def test_flow_map_band_is_the_95_percent_interval(ident):
    """With intervals in the summary the band is the interval, not +-2 SE."""
    import dataclasses
    v1 = ident.valves["v1"]
    K = np.array(v1.K, float)
    se = np.array(v1.K_stderr, float)
    lo = [None if not np.isfinite(k) else k - 3 * e for k, e in zip(K, se, strict=True)]
    hi = [None if not np.isfinite(k) else k + 3 * e for k, e in zip(K, se, strict=True)]
    v1 = dataclasses.replace(v1, K_ci95_low=tuple(lo), K_ci95_high=tuple(hi))
    fig = F.flow_map_figure(dataclasses.replace(ident, valves={**ident.valves, "v1": v1}))
    band = fig.axes[0].collections[0].get_paths()[0].vertices
    assert band[:, 1].max() == pytest.approx(np.nanmax(K + 3 * se) * 6e7)


def test_residual_figure_with_cross_correlation(ident):
    """With a cross-correlation in the summary the residual figure gets its panel, with
    the 95 % band of independent signals."""
    import dataclasses

    from pvtool.identify.results.summary import CrossCorrelation
    lags = tuple(float(x) for x in np.linspace(-0.25, 0.25, 51))
    cc = CrossCorrelation("xLd (cylinder velocity)", lags, tuple(0.5 * np.sin(lags)),
                          tuple(0.1 * np.cos(lags)), band=0.04)
    fig = F.autocorr_figure(dataclasses.replace(ident, residual_crosscorr=cc))
    _check_legible(fig)
    top, bottom = fig.axes[:2]
    assert "autocorrelation" in top.get_title(loc="left").lower()
    assert "cross-correlation" in bottom.get_title(loc="left")
    assert UNIT.search(bottom.get_xlabel())
    span = bottom.patches[0]  # the axhspan of the band (data units in y)
    assert (span.get_y(), span.get_y() + span.get_height()) == pytest.approx((-0.04, 0.04))


def test_identification_figures_units(ident):
    for fig in (F.validation_figure(ident), F.autocorr_figure(ident)):
        _check_legible(fig)
        for ax in fig.axes:
            assert UNIT.search(ax.get_ylabel()), ax.get_ylabel()
        assert UNIT.search(fig.axes[-1].get_xlabel())


def test_svg_is_inline_ready_and_deterministic(matrix):
    svgs = []
    for _ in range(2):
        fig = F.energy_bars_figure(matrix)
        svgs.append(figure_svg(fig, "f7", "bars"))
    assert svgs[0] == svgs[1]
    svg = svgs[0]
    assert svg.startswith("<svg") and "<?xml" not in svg and "<!DOCTYPE" not in svg
    head = svg[: svg.index(">")]
    assert " width=" not in head and " height=" not in head and "viewBox" in head
    ids = re.findall(r'\bid="([^"]+)"', svg)
    assert ids and all(i.startswith("f7-") for i in ids)
    assert len(ids) == len(set(ids))
    refs = re.findall(r'(?:href="#|url\(#)([^")]+)', svg)
    assert refs and set(refs) <= set(ids)


def test_freeze_layout_is_a_fixed_point(matrix):
    fig = F.scenario_figure(matrix.scenarios[0])
    freeze_layout(fig)
    frozen = np.array([a.get_position().bounds for a in fig.axes])
    np.testing.assert_allclose(frozen, np.round(frozen, 6), rtol=0, atol=1e-12)
    fig.draw_without_rendering()  # no layout engine any more: nothing moves
    np.testing.assert_array_equal([a.get_position().bounds for a in fig.axes], frozen)
    assert frozen[:, 2].min() > 0.8  # panels still span the width
