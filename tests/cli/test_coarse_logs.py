"""Logs sampled slower than the bundled 1 kHz, through the real CLI: a log too coarse
for the valve dynamics is refused at once, before any code is generated, and a coarse
one that is accepted compiles a pressure model whose code does not grow with the
substeps per sample (a 10 Hz log once made a 67 MB C file that gcc compiled for more
than 15 minutes at 2.7 GB)."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pvtool.identify.estimation import pressure_model as pm
from pvtool.identify.settings import OutputErrorSettings
from pvtool.model.rigfile import load_rig

DATA = Path(__file__).resolve().parents[2] / "data"
RIG = DATA / "rig.toml"
LOG = DATA / "logs" / "ident_1.csv.gz"  # 50 s at 1 kHz
GiB = 2**30


def _resampled(tmp: Path, rate: float) -> Path:
    """The bundled log at ``rate`` Hz: the row nearest after each ``k / rate`` s."""
    frame = pd.read_csv(LOG, comment="#")
    t = frame["t"].to_numpy()
    rows = np.unique(np.searchsorted(t, np.arange(0.0, t[-1], 1.0 / rate)))
    path = tmp / f"log_{rate:g}hz.csv"
    frame.iloc[rows[rows < len(t)]].to_csv(path, index=False)
    return path


def _libraries(cache: Path) -> list[Path]:
    return sorted(cache.rglob("*.so"))


def test_a_10_hz_log_is_refused_before_any_code_is_generated(tmp_path, pvtool):
    log = _resampled(tmp_path, 10.0)
    before = log.read_bytes()
    assert len(pd.read_csv(log)) == 500
    model, cache = tmp_path / "model.toml", tmp_path / "cache"
    t0 = time.perf_counter()
    res = pvtool("identify", log, "--rig", RIG, "--out", model, timeout=30,
                 env={"PVTOOL_CACHE_DIR": str(cache)}, memory=3 * GiB)
    assert res.returncode == 2, res.stderr
    err = res.error()
    rig = load_rig(RIG).valve_dynamics
    tau_ms = 2e3 * rig.zv / rig.wv
    assert err == (f"error: {log}: sampled too coarsely for the valve dynamics: 100 ms "
                   f"between samples (10 Hz), more than the valves' time constant 2 zv / wv "
                   f"= {tau_ms:.3g} ms ([valve_dynamics] of the rig); log at "
                   f"{math.ceil(1e3 / tau_ms)} Hz or faster"), err
    assert time.perf_counter() - t0 < 30
    assert not model.exists() and _libraries(cache) == []  # nothing compiled
    assert log.read_bytes() == before


def test_a_200_hz_log_compiles_a_model_of_the_usual_size(tmp_path, pvtool):
    """200 Hz, just above the limit (172 Hz on data/rig.toml): 20 substeps per sample.
    Unrolled, the sensitivities' library was 1 MB and took 88 s to build on a shared
    machine; now every library stays under 400 kB and the whole run well under a
    minute, with the same estimates."""
    log = _resampled(tmp_path, 200.0)
    model, cache = tmp_path / "model.toml", tmp_path / "cache"
    res = pvtool("identify", log, "--rig", RIG, "--out", model,
                 timeout=60, env={"PVTOOL_CACHE_DIR": str(cache)}, memory=3 * GiB)
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr
    libs = _libraries(cache)
    assert any("pv_psint" in p.name for p in libs), libs
    assert all(p.stat().st_size < 400_000 for p in libs), [(p.name, p.stat().st_size)
                                                             for p in libs]
    beta = float(next(ln for ln in res.stdout.splitlines() if ln.startswith("beta"))
                 .split()[1])
    assert beta == pytest.approx(load_rig(DATA / "truth.toml").fluid.beta, rel=0.03)


def test_generated_code_does_not_grow_with_the_substeps():
    """The C code of the pressure model at 1 kHz (4 substeps per sample), 50 Hz (80)
    and 10 Hz (400): about the same size (unrolled it grew with the substeps: 67 MB at
    10 Hz)."""
    import casadi as ca

    rig = load_rig(RIG)
    sizes = {}
    for dt in (1e-3, 0.02, 0.1):
        model = pm.PressureModel(rig, dt, OutputErrorSettings(), use_compiler=False)
        cg = ca.CodeGenerator("pv_size.c", {"with_header": False})
        for fn in model.functions.values():
            cg.add(fn)
        sizes[dt] = len(cg.dump())
    assert sizes[0.1] < 1.2 * sizes[1e-3] and sizes[0.02] < 1.2 * sizes[1e-3], sizes
    assert sizes[1e-3] < 400_000, sizes
