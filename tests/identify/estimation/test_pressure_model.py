"""The output-error stage's pressure model: one compiled library per structure."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pvtool.identify.estimation.pressure_model import PressureModel
from pvtool.identify.parameters import ParameterSet
from pvtool.identify.settings import OutputErrorSettings
from pvtool.model.rigfile import load_rig

RIG = Path(__file__).resolve().parents[3] / "data" / "rig.toml"
SETTINGS = OutputErrorSettings()


def test_sample_times_that_differ_in_their_last_bits_share_the_library():
    """The median steps of the bundled 1 kHz logs (0.001000000000000112 and
    0.0010000000000012221 s) once embedded different constants, so every log compiled
    its own three libraries (about 40 s); the substep is an input now."""
    rig = load_rig(RIG)
    a = PressureModel(rig, 0.001000000000000112, SETTINGS)
    b = PressureModel(rig, 0.0010000000000012221, SETTINGS)
    for name, info in a.compile_info.items():
        assert info.path is not None and b.compile_info[name].path == info.path, name
        assert b.compile_info[name].mode != "compiled", name
    # the substep is really used: a step 0.1 % shorter (the same 4 substeps and
    # 100-sample intervals, so the same library) changes the pressures
    P0 = np.array([2.0e6, 1.0e6])
    U = np.zeros((23, 50))
    U[19:21] = 7.0e6  # supply
    U[0] = U[10] = 5.0  # v1 (head to tank) open at 5 V and held there: P1 falls
    p = a.layout.vector(ParameterSet.of_rig(rig))
    ra, rb = a.run(P0, U, p), b.run(P0, U, p)
    np.testing.assert_allclose(ra, rb, rtol=1e-9)
    c = PressureModel(rig, 0.000999, SETTINGS)
    assert c.compile_info["run"].path == a.compile_info["run"].path
    assert not np.allclose(c.run(P0, U, p), ra, rtol=1e-6)
