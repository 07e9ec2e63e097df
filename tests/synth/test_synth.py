"""Tests of the truth plant (pvtool.synth.truth_plant) and synthetic logs (synth)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from pvtool.errors import InputError
from pvtool.identify.readers import read_log
from pvtool.model.arm import coulomb
from pvtool.model.params import Rig
from pvtool.model.plant import PlantParams, ProgrammableValvePlant
from pvtool.model.rigfile import load_rig
from pvtool.model.valves import flow_gain
from pvtool.synth.acquisition import dropped_samples, load_synth_effects
from pvtool.synth.logs import DEFAULT_LOGS, LogSpec, SensorSpec, SynthSettings, synthesize_logs
from pvtool.synth.truth_plant import (
    TruthParams,
    TruthPlant,
    TruthPlantParams,
    effective_bulk_modulus,
    tank_pressure,
)

DATA = Path(__file__).resolve().parents[2] / "data"
SHORT = LogSpec("short.csv.gz", 6.0, 25.0, pressure_unit="bar", q0=-0.2)


@pytest.fixture(scope="module")
def truth() -> Rig:
    return load_rig(DATA / "truth.toml")


@pytest.fixture(scope="module")
def short_log(rig: Rig, truth: Rig, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth")
    return synthesize_logs(rig, truth, out, SynthSettings(seed=3, specs=(SHORT,)))[0]


def _state(plant, q=0.1, qd=0.3, P1=3e6, P2=1.5e6, x=(2.5, 3.0, 0.0, 0.0, 4.0)):
    s = np.zeros(plant.n_x)
    s[:4] = q, qd, P1, P2
    s[4:9] = x
    return s


# ------------------------------------------------------------------ truth plant


def test_truth_plant_without_extras_is_the_model(truth: Rig) -> None:
    """No friction, no ripple, no air: the truth plant's derivative is the model plant's,
    with the tank pressure input equal to the rig's Pt."""
    extra = TruthParams(Fc=0.0, alpha0=0.0, Pt_ripple=0.0)
    tp, mp = TruthPlant(), ProgrammableValvePlant()
    x = _state(tp)
    u = [2.5, 3.0, 0.0, 0.0, 4.0, 0.0]  # the valves and no pump command
    d_truth = tp.derivative(x, [*u, truth.supply.Pt], TruthPlantParams(truth, mL=10.0,
                                                                      extra=extra))
    d_model = mp.derivative(x, u, PlantParams(truth, mL=10.0))
    np.testing.assert_allclose(d_truth, d_model, rtol=1e-12, atol=1e-12)


def test_coulomb_friction_opposes_motion() -> None:
    assert coulomb(0.1, 200.0, 1e-3) == pytest.approx(200.0, rel=1e-4)
    assert coulomb(-0.1, 200.0, 1e-3) == pytest.approx(-200.0, rel=1e-4)
    assert coulomb(0.0, 200.0, 1e-3) == 0.0
    tp = TruthPlant()
    pp = TruthPlantParams(load_rig(DATA / "truth.toml"))
    u = [0.0] * 6 + [1e5]
    up = tp.signals(_state(tp, qd=0.2), u, pp)["qdd"]
    no = tp.signals(_state(tp, qd=0.2), u, dataclasses.replace(
        pp, extra=dataclasses.replace(pp.extra, Fc=0.0)))["qdd"]
    assert up < no  # friction decelerates a rising boom


def test_effective_bulk_modulus_is_the_mixture_compliance() -> None:
    """Independent check: -V dp/dV of oil (modulus beta) plus air at p V^n = const, by a
    central difference of the mixture volume; beta_e -> beta at high pressure and -> 0 at
    vacuum."""
    beta, a0, n, p0 = 8.3e8, 1e-4, 1.4, 101325.0

    def volume(p: float) -> float:  # 1 m^3 of mixture at p0: oil + air
        return (1 - a0) * np.exp(-(p - p0) / beta) + a0 * (p0 / p) ** (1 / n)

    for P in (-0.99e5, -0.5e5, 0.0, 5e5, 5e6):
        p, h = P + p0, 1e-3 * (P + p0)
        numeric = -volume(p) * 2 * h / (volume(p + h) - volume(p - h))
        assert effective_bulk_modulus(P, beta, a0, n, p0) == pytest.approx(numeric, rel=2e-3)
    assert effective_bulk_modulus(2e7, beta, a0, n, p0) == pytest.approx(beta, rel=1e-3)
    assert effective_bulk_modulus(-p0 + 1.0, beta, a0, n, p0) < 1e-6 * beta
    assert effective_bulk_modulus(1e6, beta, 0.0, n, p0) == beta


def test_entrained_air_slows_the_pressure_near_vacuum(truth: Rig) -> None:
    """The truth plant's chamber pressure rates are the model's times beta_e / beta."""
    tp, pp = TruthPlant(), TruthPlantParams(truth)
    e = pp.extra
    u = [2.5, 3.0, 0.0, 0.0, 4.0, 0.0, truth.supply.Pt]
    for P1 in (-0.95e5, 2e6):
        x = _state(tp, P1=P1)
        air = tp.signals(x, u, pp)["dP1"]
        none = tp.signals(x, u, dataclasses.replace(pp, extra=dataclasses.replace(
            e, alpha0=0.0)))["dP1"]
        ratio = effective_bulk_modulus(P1, truth.fluid.beta, e.alpha0, e.n_air,
                                       e.P_atm) / truth.fluid.beta
        assert air == pytest.approx(none * ratio, rel=1e-9)
    assert ratio > 0.99


def test_synth_effects_from_the_truth_file(tmp_path: Path) -> None:
    """data/truth.toml documents every setting, at the defaults; bad keys exit 2."""
    extra, sensors = load_synth_effects(DATA / "truth.toml")
    assert (extra, sensors) == (TruthParams(), SensorSpec())
    text = (DATA / "truth.toml").read_text()
    for f in (*dataclasses.fields(TruthParams), *dataclasses.fields(SensorSpec)):
        assert f"\n{f.name} = " in text, f.name
    bad = tmp_path / "bad.toml"
    bad.write_text("[synth.sensors]\ntime_jiter = 1e-5\n")
    with pytest.raises(InputError, match="bad.toml: unknown key synth.sensors.time_jiter"):
        load_synth_effects(bad)
    bad.write_text("[synth.sensors]\nencoder_counts = 1.5\n")
    with pytest.raises(InputError, match="encoder_counts must be an integer"):
        load_synth_effects(bad)


def test_tank_pressure_input_drives_the_tank_valves(truth: Rig) -> None:
    tp = TruthPlant()
    pp = TruthPlantParams(truth)
    x = _state(tp, x=(5.0, 0.0, 0.0, 0.0, 5.0))
    lo = tp.signals(x, [5.0, 0, 0, 0, 5.0, 0.0, 0.0], pp)
    hi = tp.signals(x, [5.0, 0, 0, 0, 5.0, 0.0, 5e5], pp)
    assert hi["Qv1"] < lo["Qv1"] and hi["Qv5"] < lo["Qv5"]
    assert lo["Qv2"] == hi["Qv2"]
    t = np.linspace(0, 1, 1001)
    Pt = tank_pressure(t, 1e5, TruthParams())
    assert Pt.mean() == pytest.approx(1e5, rel=1e-3)
    assert Pt.max() - Pt.min() == pytest.approx(2 * TruthParams().Pt_ripple, rel=1e-2)


# ------------------------------------------------------------------ synthetic logs


def test_log_follows_the_format(short_log: Path, truth: Rig) -> None:
    log = read_log(short_log)
    assert log.payload_kg == 25.0
    assert log.metadata["rig"].startswith(truth.name)
    assert "seed 3" in log.metadata["note"]
    assert log.sample_time == pytest.approx(1e-3)
    d = log.data
    assert 6000 - 5 <= len(d) <= 6000  # a few dropped samples at most
    g = truth.geometry
    assert g.q_min < d["q2"].min() and d["q2"].max() < g.q_max  # inside the stroke
    assert ((d[[f"v{i}" for i in range(1, 6)]] >= 0) & (d[[f"v{i}" for i in range(1, 6)]]
                                                        <= 10)).all().all()


def test_sensor_effects(short_log: Path, truth: Rig) -> None:
    """Encoder counts, pressure noise and offset, sample-time jitter and dropped samples
    as specified; chambers at vacuum read below -1 bar (within the reader's tolerance)."""
    sp = SensorSpec()
    log = read_log(short_log)
    d = log.data
    counts = d["q2"].to_numpy() / (2 * np.pi / sp.encoder_counts)
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-3)
    noise = d["Ps"].to_numpy() - truth.supply.Ps
    assert noise.std() == pytest.approx(sp.pressure_noise, rel=0.1)
    assert noise.mean() == pytest.approx(sp.offset_Ps, abs=300.0)
    dt = np.diff(d["t"].to_numpy())
    gaps = dt > 1.5e-3
    assert gaps.sum() == 6000 - len(d)
    np.testing.assert_allclose(dt[gaps], 2e-3, atol=0.5e-3)
    jitter = dt[~gaps] - 1e-3
    assert jitter.std() == pytest.approx(np.sqrt(2) * sp.time_jitter, rel=0.15)
    assert (d[["P1", "P2"]] < -1e5).any().any()
    assert any("below vacuum" in n for n in log.notices)


def test_excitation_opens_every_valve(truth: Rig) -> None:
    """The bundled identification logs open every valve well beyond its deadband, and
    every valve pair of the recommended excitation occurs."""
    for name in ("ident_1.csv.gz", "ident_2.csv.gz"):
        d = read_log(DATA / "logs" / name).data
        opened = {i: d[f"v{i + 1}"] > v.deadband + 0.5 for i, v in enumerate(truth.valves)}
        for i in range(5):
            assert opened[i].mean() > 0.05, f"{name}: v{i + 1} hardly opened"
        for a, b in ((1, 4), (0, 3), (2, 4), (1, 2)):
            assert (opened[a] & opened[b]).mean() > 0.02, f"{name}: pair v{a + 1}+v{b + 1}"


def test_synth_is_deterministic(rig: Rig, truth: Rig, short_log: Path, tmp_path: Path
                                ) -> None:
    again = synthesize_logs(rig, truth, tmp_path / "a", SynthSettings(seed=3, specs=(SHORT,)))[0]
    other = synthesize_logs(rig, truth, tmp_path / "b", SynthSettings(seed=4, specs=(SHORT,)))[0]
    assert again.read_bytes() == short_log.read_bytes()
    assert other.read_bytes() != short_log.read_bytes()


def test_truth_differs_from_nominal(rig: Rig, truth: Rig) -> None:
    assert abs(truth.fluid.beta / rig.fluid.beta - 1) > 0.1
    for v, tv in zip(rig.valves, truth.valves, strict=True):
        assert tv.deadband != v.deadband
        k_truth = float(flow_gain(tv.deadband + 8.0, tv))
        assert k_truth != pytest.approx(float(flow_gain(v.deadband + 8.0, v)), rel=0.02)
        # curve shape: K at mid opening relative to full opening differs
        mid = float(flow_gain(tv.deadband + 4.0, tv)) / float(flow_gain(tv.deadband + 8, tv))
        assert abs(mid - 0.5) > 0.02 or tv.opening_grid != v.opening_grid


def test_bundled_logs(rig: Rig) -> None:
    """At least two identification logs and one validation log, gzip, < 10 MB together,
    all readable, with and without payload."""
    paths = [DATA / "logs" / s.name for s in DEFAULT_LOGS]
    assert sum(p.stat().st_size for p in paths) < 10e6
    logs = [read_log(p) for p in paths]
    for p in paths:
        assert p.read_bytes()[:2] == b"\x1f\x8b"
    names = [p.name for p in paths]
    assert sum(n.startswith("ident") for n in names) >= 2 and "validation.csv.gz" in names
    payloads = {log.payload_kg for log in logs}
    assert 0.0 in payloads and max(payloads) > 0.0
    for log in logs:  # a few dropped samples (Poisson, 6 per minute: 3 or 5 expected)
        gaps = np.diff(log.data["t"].to_numpy()) > 1.5 * log.sample_time
        assert 1 <= gaps.sum() <= 15 and any(" gap" in n for n in log.notices), log.path


def test_dropped_samples_rate() -> None:
    """An hour at 1 kHz drops 360 samples on average (Poisson: within 4 sigma), singly,
    none near the ends."""
    rows = dropped_samples(3_600_000, 1e-3, 6.0, np.random.default_rng(0))
    assert abs(rows.size - 360) < 4 * np.sqrt(360)
    assert np.diff(rows).min() > 1 and rows.min() >= 500 and rows.max() <= 3_600_000 - 500


def test_bundled_logs_regenerate(rig: Rig, truth: Rig, tmp_path: Path) -> None:
    """The bundled validation log is what synth makes with seed 1 (first 5 s compared,
    so the test does not depend on the last bit of a long chaotic run; rows matched by
    their time stamps, since the short log drops no sample in its last 0.5 s)."""
    spec = DEFAULT_LOGS[2]
    short = dataclasses.replace(spec, duration=5.0)
    new = read_log(synthesize_logs(rig, truth, tmp_path,
                                   SynthSettings(seed=1, specs=(short,)))[0]).data
    old = read_log(DATA / "logs" / spec.name).data
    assert "seed 1" in read_log(DATA / "logs" / spec.name).metadata["note"]
    old = old[old["t"] <= new["t"].iloc[-1]].reset_index(drop=True)
    both = np.intersect1d(new["t"], old["t"])
    assert both.size >= len(new) - 2 and both.size >= len(old) - 2  # same jitter, drops
    new = new[new["t"].isin(both)].reset_index(drop=True)
    old = old[old["t"].isin(both)].reset_index(drop=True)
    for c in ("q2", "v1", "v2", "v3", "v4", "v5"):
        np.testing.assert_allclose(new[c], old[c], atol=1e-6)
    # pressures: the noise draws depend on the duration, the physics does not
    for c in ("P1", "P2"):
        assert np.abs(new[c] - old[c]).max() < 10 * SensorSpec().pressure_noise
