"""Fixtures of the report tests: the real run matrix and an identification summary.

The matrix is what ``pvtool simulate --matrix`` writes (:func:`pvtool.sim.matrix.run_matrix`
on the nominal rig, every matrix controller): the paper's four scenarios (slow and fast,
0 and 25 kg) on the constant supply and, to keep the suite's time down, one of them (slow,
25 kg) on the load-sensing pump instead of all four. Tests that build the whole report
again (determinism, no identification, tampered metrics) use the two slow 25 kg scenarios
alone (:func:`small_matrix_dir`).
The identification summary is synthetic but follows the schema of
:mod:`pvtool.identify.results.summary`, with cases the bundled data may not have (a valve not
identified, unexcited knots, a cross-validation fold that could not be identified).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from pvtool import __version__
from pvtool.control.trajectory import PRESETS
from pvtool.model.rigfile import load_rig
from pvtool.sim.matrix import MatrixSpec, run_matrix

REPO = Path(__file__).resolve().parents[2]
RIG = REPO / "data" / "rig.toml"
#: Scenario keys of :func:`small_matrix_dir`.
SMALL_KEYS = ("slow_25kg", "slow_25kg_ls")


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def merge_matrices(dirs: list[Path], dst: Path, keep=lambda run: True) -> Path:
    """One matrix directory from several: the CSVs of the runs ``keep`` accepts linked,
    their run lists concatenated (the rest of metrics.json from the last)."""
    dst.mkdir()
    runs = []
    for d in dirs:
        doc = json.loads((d / "metrics.json").read_text())
        for r in doc["runs"]:
            if keep(r):
                (dst / r["file"]).symlink_to((d / r["file"]).resolve())
                runs.append(r)
    doc["runs"] = runs
    (dst / "metrics.json").write_text(json.dumps(doc))
    return dst


def write_matrix(out: Path) -> Path:
    """Write the run matrix directory with the real `simulate --matrix` code: the four
    scenarios on the constant supply, slow 25 kg also on the load-sensing pump."""
    rig = load_rig(RIG)
    const, ls = out.with_name(out.name + "-constant"), out.with_name(out.name + "-ls")
    run_matrix(MatrixSpec(rig, (PRESETS["slow"], PRESETS["fast"]), model_path=RIG,
                          supplies=("constant",)), const)
    run_matrix(MatrixSpec(rig, (PRESETS["slow"],), model_path=RIG, payloads=(25.0,),
                          supplies=("load-sensing",)), ls)
    return merge_matrices([const, ls], out)


def write_identify_summary(path: Path, matrix_dir: Path) -> Path:
    """A plausible identification summary: v3 not identified, high openings of v1 and v4
    not excited, validation traces from a fixture run with deterministic 'sensor noise'."""
    rig = load_rig(RIG)
    rng = np.random.default_rng(5)
    valves = {}
    for i, v in enumerate(rig.valves, start=1):
        name = f"v{i}"
        grid = np.asarray(v.opening_grid, float)
        Kn = np.asarray(v.K, float)
        shape = 1.0 + 0.08 * np.sin(grid / grid[-1] * np.pi) - 0.04 * i / 5
        K = Kn * shape
        se = np.where(grid > 0, 0.02 * Kn[-1] * (1 + grid / grid[-1]), 0.0)
        ok = np.ones(len(grid), bool)
        if name in ("v1", "v4"):
            ok[grid > 6.0] = False
        identified = name != "v3"
        ok &= identified
        samples = np.where(ok, 2000 - 150 * np.arange(len(grid)), 3)
        valves[name] = {
            "identified": identified,
            "deadband": {"value": v.deadband + 0.1 * (i - 3) if identified else None,
                         "stderr": 0.02 if identified else None, "nominal": v.deadband,
                         "identified": identified},
            "opening_grid": grid.tolist(),
            "K": [float(k) if o else None for k, o in zip(K, ok, strict=True)],
            "K_stderr": [float(s) if o else None for s, o in zip(se, ok, strict=True)],
            "K_nominal": Kn.tolist(), "knot_identified": ok.tolist(),
            "knot_samples": samples.astype(int).tolist()}
    import pandas as pd
    f = pd.read_csv(matrix_dir / "slow_0kg_offside.csv").iloc[::10]
    t = f["t"].to_numpy()
    noise1 = rng.normal(0.0, 4e4, len(t))
    noise2 = rng.normal(0.0, 3e4, len(t))
    P1, P2 = f["P1"].to_numpy(), f["P2"].to_numpy()

    def fit(y, yhat):
        return float(100 * (1 - np.linalg.norm(y - yhat) / np.linalg.norm(y - y.mean())))

    lags = np.arange(0, 41) * 0.01

    def acf(r):
        r = r - r.mean()
        c = np.array([np.dot(r[: len(r) - k], r[k:]) for k in range(len(lags))])
        return (c / c[0]).tolist()

    doc = {
        "pvtool_version": __version__,
        "inputs": [{"path": "data/ident_a.csv.gz", "sha256": "a" * 64, "role": "identification"},
                   {"path": "data/ident_b.csv.gz", "sha256": "b" * 64, "role": "identification"},
                   {"path": "data/valid.csv.gz", "sha256": "c" * 64, "role": "validation"}],
        "beta": {"value": 7.2e8, "stderr": 6e6, "nominal": rig.fluid.beta, "identified": True},
        "valves": valves,
        "validation": {"file": "data/valid.csv.gz", "horizon_s": float(t[-1] - t[0]),
                       "initial_state": "pressures from the first samples, valves closed",
                       "fit_P1": fit(P1 + noise1, P1), "fit_P2": fit(P2 + noise2, P2),
                       "t": t.tolist(), "P1_meas": (P1 + noise1).tolist(),
                       "P1_sim": P1.tolist(), "P2_meas": (P2 + noise2).tolist(),
                       "P2_sim": P2.tolist()},
        "equation_error": {"fit_P1": 81.5, "fit_P2": 77.25, "data": "validation"},
        "residual_autocorr": {"lags_s": lags.tolist(),
                              "P1": acf(np.convolve(noise1, np.ones(5) / 5, "same")),
                              "P2": acf(noise2)},
        "timing_s": {"read": 0.5, "stage1": 1.5, "stage2": 21.0, "validation": 0.5,
                     "total": 23.5},
        # leave-one-log-out folds: one validated, one the other log could not identify
        "cross_validation": [
            {"file": "ident_a.csv.gz", "fitted_on": ["ident_b.csv.gz"], "fit_P1": 91.26,
             "fit_P2": 88.04, "beta": 7.351e8, "deadbands": [1.736, 2.31, None, 1.9, 2.254],
             "reason": None},
            {"file": "ident_b.csv.gz", "fitted_on": ["ident_a.csv.gz"], "fit_P1": None,
             "fit_P2": None, "beta": None, "deadbands": [],
             "reason": "no valve is opened beyond its deadband at a varying pressure drop "
                       "for 0.5 s in ident_a.csv.gz; nothing can be identified"}],
    }
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


@pytest.fixture(scope="session")
def merge_dirs():
    """:func:`merge_matrices`, for tests that combine matrix directories."""
    return merge_matrices


@pytest.fixture(scope="session")
def matrix_dir(tmp_path_factory) -> Path:
    """A run matrix directory (20 real runs: slow_0kg, slow_25kg, fast_0kg, fast_25kg,
    slow_25kg_ls, 4 controllers each)."""
    return write_matrix(tmp_path_factory.mktemp("matrix") / "runs")


@pytest.fixture(scope="session")
def small_matrix_dir(tmp_path_factory, matrix_dir) -> Path:
    """The runs of :data:`SMALL_KEYS` alone (8 runs, both supplies)."""
    return merge_matrices([matrix_dir], tmp_path_factory.mktemp("small") / "runs",
                          keep=lambda r: r["scenario"] in SMALL_KEYS)


@pytest.fixture(scope="session")
def ident_summary(tmp_path_factory, matrix_dir) -> Path:
    """An identification summary JSON."""
    return write_identify_summary(tmp_path_factory.mktemp("ident") / "summary.json",
                                  matrix_dir)


@pytest.fixture(scope="session")
def built_report(tmp_path_factory, matrix_dir, ident_summary) -> dict[str, Path]:
    """The HTML and PDF report of the fixture matrix with identification, built once."""
    from pvtool.commands.report import ReportOptions, run_report

    out = tmp_path_factory.mktemp("report")
    html, pdf = out / "report.html", out / "report.pdf"
    run_report(ReportOptions(matrix_dir, (html, pdf), ident_summary, "2024-01-02", False))
    return {"html": html, "pdf": pdf, "dir": out}


@pytest.fixture(scope="session")
def small_report(tmp_path_factory, small_matrix_dir, ident_summary) -> dict[str, Path]:
    """The HTML and PDF report of :func:`small_matrix_dir` with identification."""
    from pvtool.commands.report import ReportOptions, run_report

    out = tmp_path_factory.mktemp("small-report")
    html, pdf = out / "report.html", out / "report.pdf"
    run_report(ReportOptions(small_matrix_dir, (html, pdf), ident_summary, "2024-01-02",
                             False))
    return {"html": html, "pdf": pdf, "dir": out}
