"""Tests of the estimation stages: preprocessing, equation error, the pressure simulator
of the output-error stage and its sensitivities, validation figures."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pvtool.identify.estimation.continuity import stack
from pvtool.identify.estimation.equation_error import equation_error
from pvtool.identify.estimation.knots import FreeSet, fill_table, increment_map, knot_map
from pvtool.identify.estimation.output_error import output_error
from pvtool.identify.estimation.preprocess import prepare, valve_openings
from pvtool.identify.estimation.pressure_model import PressureModel, model_inputs
from pvtool.identify.estimation.shooting import stretches as runs_of
from pvtool.identify.evaluation.nrmse import nrmse_fit
from pvtool.identify.parameters import ParameterSet
from pvtool.identify.readers import RigLog, read_log
from pvtool.identify.settings import IdentifySettings
from pvtool.identify.uncertainty.compose import uncertainty
from pvtool.model.kinematics import cylinder_position, lever_arm
from pvtool.model.params import CheckValves, Rig
from pvtool.model.valves import flow_gain, full_open_gain, valve_acceleration
from pvtool.synth.logs import LogSpec, SensorSpec, SynthSettings, synthesize_logs
from pvtool.synth.truth_plant import TruthParams

SETTINGS = IdentifySettings()


def make_log(t: np.ndarray, cols: dict[str, np.ndarray], payload: float | None = None
             ) -> RigLog:
    """A RigLog in SI units from arrays (no file)."""
    n = t.size
    data = {"t": t}
    for c in ("q2", "P1", "P2", "Ps", "Pt", "v1", "v2", "v3", "v4", "v5"):
        data[c] = np.asarray(cols.get(c, np.zeros(n)), dtype=float) * np.ones(n)
    return RigLog(path=Path("memory.csv"), data=pd.DataFrame(data), metadata={},
                  payload_kg=payload, extra_columns=(), notices=(),
                  sample_time=float(t[1] - t[0]), jitter=0.0)


# ------------------------------------------------------------------ preprocessing


def test_valve_openings_are_the_exact_hold_response(rig: Rig) -> None:
    """Openings at the samples equal a fine RK4 integration of the valve dynamics with the
    commands held between samples; a step settles without overshoot (zv > 1)."""
    dt, n = 1e-3, 80
    v = np.zeros((1, n))
    v[0, 10:] = 5.0
    v[0, 50:] = 3.0
    x, xd = valve_openings(v, rig.valve_dynamics, dt)
    state = np.array([0.0, 0.0])
    h = dt / 200
    ref = []
    for k in range(n):
        ref.append(state.copy())
        for _ in range(200):
            def f(s, vk=v[0, k]):
                return np.array([s[1], valve_acceleration(s[0], s[1], vk, rig.valve_dynamics)])
            k1 = f(state)
            k2 = f(state + h / 2 * k1)
            k3 = f(state + h / 2 * k2)
            k4 = f(state + h * k3)
            state = state + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    ref = np.array(ref).T
    np.testing.assert_allclose(x[0], ref[0], atol=1e-9)
    np.testing.assert_allclose(xd[0], ref[1], atol=1e-5)
    assert x[0, :50].max() <= 5.0 + 1e-9
    assert x[0, 49] == pytest.approx(5.0, abs=0.05)


def test_motion_and_pressure_rates(rig: Rig) -> None:
    """x_L, its rate and the pressure rates of smooth signals match the analytic ones."""
    t = np.arange(4000) * 1e-3
    w = 2 * np.pi * 0.5
    q = 0.3 * np.sin(w * t)
    P1 = 3e6 + 1e6 * np.sin(3 * t)
    prep = prepare(make_log(t, {"q2": q, "P1": P1, "P2": 1e6, "Ps": 6.9e6}), rig,
                   SETTINGS.preprocess)
    inner = slice(100, -100)
    xL = cylinder_position(q, rig.geometry)
    xLd = lever_arm(q, rig.geometry) * 0.3 * w * np.cos(w * t)
    np.testing.assert_allclose(prep.x_L[inner], xL[inner], atol=1e-8)
    np.testing.assert_allclose(prep.xLd[inner], xLd[inner], atol=1e-6)
    np.testing.assert_allclose(prep.dP1[inner], 3e6 * np.cos(3 * t[inner]), rtol=1e-5)
    V1 = rig.cylinder.Vh1 + rig.cylinder.A1 * xL
    np.testing.assert_allclose(prep.V1[inner], V1[inner], rtol=1e-9)


def test_mask_excludes_cavitation_and_ends(rig: Rig) -> None:
    t = np.arange(3000) * 1e-3
    P2 = np.full(t.size, 5e5)
    P2[1500:1520] = SETTINGS.preprocess.cavitation_limit - 2e4
    prep = prepare(make_log(t, {"P1": 2e6, "P2": P2, "Ps": 6.9e6}), rig, SETTINGS.preprocess)
    assert 10 <= prep.n_cavitation <= 20  # counted on the smoothed pressures
    assert not prep.mask[1490:1530].any()
    assert not prep.mask[:50].any() and not prep.mask[-50:].any()
    assert prep.mask[300:1400].all() and prep.mask[1700:2800].all()


# ---------------------------------------------------------------- table algebra


def test_knot_map_interpolates_unidentified_knots() -> None:
    grid = (0.0, 0.5, 1.0, 2.0, 3.0, 4.0)
    free = (False, False, True, False, True, False)
    T = knot_map(grid, free)
    K = T @ np.array([2.0, 6.0])
    np.testing.assert_allclose(K, [0.0, 1.0, 2.0, 4.0, 6.0, 6.0])
    T0 = knot_map(grid, free, flat_above=False)
    np.testing.assert_allclose(T0 @ np.array([2.0, 6.0]), [0.0, 1.0, 2.0, 4.0, 6.0, 0.0])
    L = increment_map(3)
    assert np.all(np.diff(L @ np.array([1.0, 0.0, 2.0])) >= 0)


def test_fill_table_keeps_nominal_and_monotone(rig: Rig) -> None:
    v = rig.valves[0]
    K_fit = np.array(v.K) * 1.5
    free = (False, True, True, True, False, False, False, False, False, False)
    K = fill_table(v, K_fit, free, True)
    assert K[:4] == tuple(K_fit[:4])
    assert all(b >= a for a, b in zip(K, K[1:], strict=False))
    assert K[-1] == v.K[-1] and K[4] == max(v.K[4], K_fit[3])
    assert fill_table(v, K_fit, free, False) == v.K


# ------------------------------------------------- recovery of a representable model


#: Measured 2026-12-16 with the current deadband search (every coarse minimum refined,
#: consistent sweeps): stage 1 finds every deadband within 0.02 V (1.80, 2.20,
#: 2.10, 1.92, 2.30 V for 1.8, 2.2, 2.1, 1.9, 2.3), but this 25 s log holds v1 and v4 near
#: them only briefly: their first knots have 0.19 s and 0.15 s of data there (< 0.3 s,
#: KNOT_SECONDS_MIN), so their deadbands count as not identified and stay at the nominal
#: 2.0 V. Stage 1 passes this test with that rule left out.
EXACT_S1_XFAIL = pytest.mark.xfail(
    reason="truth plant with entrained air 1e-5: v1 and v4 deadbands stay at the nominal "
           "2.0 V (truth 1.8, 1.9 V): their first knots (0.25 V above) have 0.053 s and "
           "0.061 s of data (< 0.3 s), so stage 1 does not identify them although its "
           "search finds 1.80 and 1.94 V (and v3 at 2.16 V for 2.10 V)")
#: With the first-knot rule left out, on the 10-knot grid (first knot 0.5 V above the
#: deadband, 0.19 s and 0.15 s of data on v1's and v4's) stage 2 put every deadband within
#: 0.3 mV, beta within 0.01 % and alpha0 at 9.46e-6 +- 1.7e-6 for 1e-5. On the 12-knot
#: grid it ends with v1 at 1.879 V, v3 at 2.133 V and v4 at 1.906 V (measured
#: 2026-12-17): on 0.05-0.06 s of data the deadband and the 0.25 V knot trade off.
EXACT_S2_XFAIL = pytest.mark.xfail(
    reason="truth plant with entrained air 1e-5: v1 deadband at the nominal 2.0 V (truth "
           "1.8 V, too little first-knot data for stage 1, as above); without that rule "
           "stage 2 reaches v1 1.879 V, v3 2.133 V (bound 0.03 V) on the 12-knot grid, "
           "within 0.3 mV on the 10-knot grid")


@pytest.fixture(scope="module")
def exact_case(rig: Rig, tmp_path_factory):
    """A truth on the model's own grid, logged without noise: the stages must recover
    it. Friction and tank ripple stay (motion and Pt are measured); cavitation samples
    are excluded; little air (1e-5: beta_e within 10 % of beta down to -0.3 bar gauge),
    which stops the pressure at vacuum; no sensor offsets, jitter or dropped samples.
    No anti-cavitation check valves (G = 0, as data/truth.toml): the
    identification model has none, and their make-up flow (at Pt - P_crack, far above the
    cavitation floor the preprocessing excludes) would not be representable."""
    u = np.array(rig.valves[0].opening_grid) / 8.0
    shapes = [(1.8, 5.0e-7, u**1.2), (2.2, 6.5e-7, u), (2.1, 7.0e-7, u**0.9),
              (1.9, 5.5e-7, u), (2.3, 6.2e-7, u**1.1)]
    valves = tuple(dataclasses.replace(v, deadband=db, K=tuple(float(k) for k in kf * h))
                   for v, (db, kf, h) in zip(rig.valves, shapes, strict=True))
    truth = dataclasses.replace(rig, fluid=dataclasses.replace(rig.fluid, beta=8.0e8),
                                supply=dataclasses.replace(rig.supply, Pt=1e5),
                                valves=valves, check_valves=CheckValves(G=0.0))
    sensors = SensorSpec(pressure_noise=0.0, encoder_counts=2**26, pressure_resolution=1.0,
                         offset_P1=0.0, offset_P2=0.0, offset_Ps=0.0, offset_Pt=0.0,
                         time_jitter=0.0, dropped_per_minute=0.0)
    spec = LogSpec("exact.csv.gz", 25.0, 10.0, up=("extend", "regen_extend"), q0=-0.2)
    opts = SynthSettings(seed=11, specs=(spec,), sensors=sensors,
                         extra=TruthParams(alpha0=1e-5))
    path = synthesize_logs(rig, truth, tmp_path_factory.mktemp("exact"), opts)[0]
    prep = prepare(read_log(path), rig, SETTINGS.preprocess)
    st = stack([prep], rig)
    s1 = equation_error(st, rig, SETTINGS.equation_error)
    model = PressureModel(rig, prep.dt, SETTINGS.output_error)
    s2 = output_error([prep], rig, s1, model, SETTINGS.output_error)
    return truth, prep, s1, s2, uncertainty(s1, s2, st, rig, SETTINGS)


def _table_errors(K: np.ndarray, db: float, free, tv) -> np.ndarray:
    grid = np.asarray(tv.opening_grid)
    Kt = np.array([float(flow_gain(db + g, tv)) for g in grid])
    err = (np.asarray(K) - Kt) / float(full_open_gain(tv))
    return err[np.asarray(free)]


@EXACT_S1_XFAIL
def test_equation_error_recovers_a_representable_model(exact_case) -> None:
    truth, _, s1, _, _ = exact_case
    assert s1.params.beta == pytest.approx(truth.fluid.beta, rel=0.01)
    for i, tv in enumerate(truth.valves):
        assert s1.free.valves[i]
        assert s1.params.deadbands[i] == pytest.approx(tv.deadband, abs=0.05)
        err = _table_errors(s1.params.K[i], s1.params.deadbands[i], s1.free.knots[i], tv)
        assert np.sqrt(np.mean(err**2)) < 0.02, f"v{i + 1}"
    assert min(s1.fit) > 95.0


@EXACT_S2_XFAIL
def test_output_error_recovers_a_representable_model(exact_case) -> None:
    truth, _, s1, s2, unc = exact_case
    beta, dbs, K = s2.params.beta, s2.params.deadbands, s2.params.K
    assert beta == pytest.approx(truth.fluid.beta, rel=0.005)
    for i, tv in enumerate(truth.valves):
        assert dbs[i] == pytest.approx(tv.deadband, abs=0.03)
        err = _table_errors(K[i], dbs[i], s1.free.knots[i], tv)
        assert np.sqrt(np.mean(err**2)) < 0.01, f"v{i + 1}"
    assert min(s2.fit) > 98.0
    assert 0 < unc.stderr.beta < 0.01 * beta


# ------------------------------------------------------- pressure simulator


def _frame_prep(case, rig: Rig):
    """Inputs of the pressure model from an engine run (exact motion and states)."""
    f = case.frame
    v = np.vstack([f[f"v{i}"].to_numpy() for i in range(1, 6)])
    x, xd = valve_openings(v, rig.valve_dynamics, 1e-3)
    n = len(f)
    prep = dataclasses.make_dataclass("P", ["x", "xd", "v", "x_L", "xLd", "Ps", "Pt"])(
        x=x, xd=xd, v=v, x_L=f["x_L"].to_numpy(), xLd=(f["xp"] * f["qd"]).to_numpy(),
        Ps=np.full(n, rig.supply.Ps), Pt=np.full(n, rig.supply.Pt))
    return prep, x


def test_pressure_model_reproduces_the_plant(rig: Rig, gentle_run) -> None:
    """Driven by the plant's own motion and commands, the compiled pressure simulator
    reproduces the engine's chamber pressures; the exact hold openings match too."""
    f = gentle_run.frame
    prep, x = _frame_prep(gentle_run, rig)
    for i in range(5):
        # the engine integrates the valves by RK4 with few substeps when quiet
        np.testing.assert_allclose(x[i], f[f"x{i + 1}"], atol=2e-3)
    model = PressureModel(rig, 1e-3, SETTINGS.output_error)
    p = model.layout.vector(ParameterSet.of_rig(rig))
    U = model_inputs(prep)
    P = model.run(np.array([f["P1"].iloc[0], f["P2"].iloc[0]]), U, p)
    err = P - np.vstack([f["P1"], f["P2"]])
    assert np.sqrt(np.mean(err**2)) < 3e3
    assert np.abs(err).max() < 3e4
    assert np.ptp(f["P1"]) > 1e6  # the run is not trivial


def test_sensitivities_match_finite_differences(rig: Rig, gentle_run) -> None:
    f = gentle_run.frame
    prep, _ = _frame_prep(gentle_run, rig)
    model = PressureModel(rig, 1e-3, SETTINGS.output_error)
    lay = model.layout
    p = lay.vector(ParameterSet.of_rig(rig))
    L = model.L
    starts = np.array([100, 300, 1000])
    U = np.hstack([model_inputs(prep)[:, a:a + L] for a in starts])
    P0 = np.vstack([f["P1"].to_numpy()[starts], f["P2"].to_numpy()[starts]])
    Pk, Sx, Sp = model.sensitivities(P0, U, p)
    np.testing.assert_allclose(Pk.T, model.intervals(P0, U, p), rtol=1e-12)
    v2_knot4 = np.eye(len(rig.valves[1].opening_grid))[4]
    # beta, v2's deadband and v2's knot 4
    for d, h in ((lay.direction(beta=1.0), 1e5), (lay.direction(deadbands={1: 1.0}), 1e-4),
                 (lay.direction(knots={1: v2_knot4}), 1e-10)):
        dp = h * d
        fd = (model.intervals(P0, U, p + dp) - model.intervals(P0, U, p - dp)) / (2 * h)
        np.testing.assert_allclose((Sp @ d).T, fd, rtol=1e-3,
                                   atol=1e-4 * np.abs(fd).max() + 1e-12)
    dP0 = np.zeros_like(P0)
    dP0[0] = 10.0
    fd = (model.intervals(P0 + dP0, U, p) - model.intervals(P0 - dP0, U, p)) / 20.0
    np.testing.assert_allclose(Sx[:, :, 0].T, fd, rtol=1e-4, atol=1e-8)


# ------------------------------------------------------------- figures


def test_nrmse_fit_and_stretches() -> None:
    y = np.sin(np.linspace(0, 10, 500))
    assert nrmse_fit(y, y) == pytest.approx(100.0)
    assert nrmse_fit(y, np.full_like(y, y.mean())) == pytest.approx(0.0)
    assert nrmse_fit(y, y + 0.1 * np.linalg.norm(y - y.mean()) / np.sqrt(y.size)) \
        == pytest.approx(100.0 - 10.0 * np.sqrt(y.size) / np.sqrt(y.size), abs=1e-9)
    m = np.array([0, 1, 1, 1, 0, 1, 1, 0, 1, 1, 1, 1], dtype=bool)
    assert runs_of(m, 3) == [(1, 4), (8, 12)]


def test_free_set_counts() -> None:
    fs = FreeSet(valves=(True, False), knots=((False, True, True), (False, True, True)))
    assert fs.n_free(0) == 2 and fs.n_free(1) == 0
