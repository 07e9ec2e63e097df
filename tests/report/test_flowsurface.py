"""The flow surfaces of the identification pages (pvtool.report.flowsurface)."""

from __future__ import annotations

import numpy as np
import pytest

from pvtool.report.build import load_identification
from pvtool.report.flowsurface import (
    M3S_TO_LPM,
    dp_range,
    flow_surface,
    flow_surface_figure,
    model_table,
)


@pytest.fixture(scope="module")
def ident(ident_summary):
    return load_identification(ident_summary).summary


def test_surface_is_the_orifice_law_of_the_model_table(ident):
    """Q against the table interpolated by hand times sqrt(dP); closed below the
    deadband; nominal knots where the summary has none identified."""
    dP = np.array([0.0, 1e5, 1e6, 4e6])
    for v in ident.valves.values():
        db = v.deadband.value if v.deadband.value is not None else v.deadband.nominal
        cmd = np.array([0.0, db - 0.1, db + 1.3, db + v.opening_grid[-1]])
        K = np.interp(cmd - db, v.opening_grid, model_table(v), left=0.0)
        np.testing.assert_allclose(flow_surface(v, dP, cmd), K[:, None] * np.sqrt(dP),
                                   rtol=1e-12, atol=1e-18)
        assert not flow_surface(v, dP, cmd)[:2].any()
        if not v.identified:
            np.testing.assert_array_equal(model_table(v), np.asarray(v.K_nominal, float))


def test_figure_has_a_panel_per_valve_on_one_scale(ident):
    fig = flow_surface_figure(ident)
    panels = [ax for ax in fig.axes if ax.get_title(loc="left")]
    assert [ax.get_title(loc="left").split()[0] for ax in panels] == list(ident.valves)
    for ax in panels:
        assert "(MPa)" in ax.get_xlabel() and "(V)" in ax.get_ylabel()
    q_max = max(flow_surface(v, np.array([dp_range(ident)]),
                             np.array([(v.deadband.value or v.deadband.nominal)
                                       + v.opening_grid[-1]])).max()
                for v in ident.valves.values()) * M3S_TO_LPM
    bar = [ax for ax in fig.axes if "L/min" in ax.get_xlabel()]
    assert len(bar) == 1 and bar[0].get_xlim()[1] == pytest.approx(q_max, rel=1e-9)
