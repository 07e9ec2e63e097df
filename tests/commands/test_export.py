"""``pvtool export`` (pvtool.commands.export) through the real CLI: a model file written
by the identification's own writer (pvtool.identify.results.modelfile) read back from the .mat
with scipy.io.loadmat and from the CSV with pandas."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
import scipy.io as sio
from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.identify.parameters import (
    AT_BOUND,
    ESTIMATED,
    FROM_STAGE1,
    NOMINAL,
    NOT_DETERMINED,
    Estimate,
    ci95,
)
from pvtool.identify.results.modelfile import load_identification, model_toml
from pvtool.identify.results.summary import InputFile, ValveSummary
from pvtool.model.params import VALVE_NAMES
from pvtool.model.rigfile import load_rig

DATA = Path(__file__).resolve().parents[2] / "data"
runner = CliRunner()


def _valve(i: int, v) -> ValveSummary:
    n = len(v.opening_grid)
    ident = tuple(j < n - 2 for j in range(n))  # the two top knots not identified
    se = tuple(None if not ident[j] else (0.0 if j == 0 else 1e-9 * (i + 1) * j)
               for j in range(n))
    status = tuple(None if not ident[j] else (AT_BOUND if j == 3 else FROM_STAGE1 if j == 4
                                              else ESTIMATED) for j in range(n))
    cis = [ci95(k, s) for k, s in zip(v.K, se, strict=True)]
    sd = 0.01 * (i + 1)
    return ValveSummary(identified=True, deadband=Estimate(v.deadband, sd, 2.0, True,
                                                           ci95=ci95(v.deadband, sd)),
                        opening_grid=v.opening_grid, K=v.K, K_stderr=se, K_nominal=v.K,
                        knot_identified=ident, knot_samples=tuple(range(n)),
                        K_status=status, K_ci95_low=tuple(c and c[0] for c in cis),
                        K_ci95_high=tuple(c and c[1] for c in cis))


@pytest.fixture(scope="module")
def model(tmp_path_factory) -> Path:
    """A model file as pvtool identify writes it (beta not determined, v5 not identified,
    knot 4 kept from stage 1, v4's deadband left nominal)."""
    rig = load_rig(DATA / "truth.toml")
    valves = {name: _valve(i, v) for i, (name, v) in enumerate(zip(VALVE_NAMES, rig.valves,
                                                                    strict=True))}
    valves["v5"] = dataclasses.replace(valves["v5"], identified=False, deadband=Estimate(
        rig.valves[4].deadband, None, 2.0, False, NOT_DETERMINED))
    sd = 1.0 / math.sqrt(12.0)
    valves["v4"] = dataclasses.replace(valves["v4"], deadband=Estimate(
        2.0, sd, 2.0, False, NOMINAL, ci95(2.0, sd)))
    summary = SimpleNamespace(beta=Estimate(rig.fluid.beta, None, 7e8, True, NOT_DETERMINED),
                              valves=valves, validation=None, equation_error=None,
                              stage2=None, pvtool_version="test",
                              inputs=[InputFile("/logs/ident_1.csv.gz", "a" * 64,
                                                "identification")],
                              alpha0=Estimate(rig.fluid.alpha0, 3e-5, 0.0, False, FROM_STAGE1,
                                              ci95(rig.fluid.alpha0, 3e-5)))
    path = tmp_path_factory.mktemp("export") / "model.toml"
    path.write_text(model_toml(SimpleNamespace(summary=summary, model=rig), "2026-01-01"))
    return path


def test_mat_export_reads_back(model: Path, tmp_path: Path) -> None:
    out = tmp_path / "m.mat"
    res = runner.invoke(app, ["export", str(model), "--format", "mat", "--out", str(out)])
    assert res.exit_code == 0, res.output
    m = sio.loadmat(out, simplify_cells=True)["pvtool_model"]
    rig = load_rig(model)
    assert m["beta"] == rig.fluid.beta and math.isnan(m["beta_stderr"])
    assert m["beta_status"] == NOT_DETERMINED and m["units"]["beta"] == "Pa"
    assert m["alpha0"] == rig.fluid.alpha0 and m["alpha0_stderr"] == pytest.approx(3e-5)
    assert m["alpha0_status"] == FROM_STAGE1 and m["units"]["alpha0_stderr"] == "-"
    for i, name in enumerate(VALVE_NAMES):
        v, tv = m[name], rig.valves[i]
        n = len(tv.K)
        np.testing.assert_array_equal(v["K"][:n], tv.K)
        np.testing.assert_allclose(v["command"][:n], tv.deadband + np.array(tv.opening_grid))
        assert v["units"]["K_stderr"] == "m^3/s/sqrt(Pa)" and v["units"]["deadband"] == "V"
        # the table reaches v_max: the last knot's value held (the model's own rule)
        assert v["command"][-1] >= tv.v_max and v["K"][-1] == tv.K[-1]
        held = tv.deadband + tv.opening_grid[-1] < tv.v_max
        assert len(v["K"]) == n + held and all(
            len(np.atleast_1d(v[k])) == n + held for k in ("K_stderr", "K_status",
                                                           "knot_identified", "knot_samples"))
        assert (list(v["K_status"])[-1] == "held") == held
    v1 = m["v1"]
    assert v1["deadband_stderr"] == pytest.approx(0.01)
    assert v1["K_stderr"][2] == pytest.approx(2e-9) and np.isnan(v1["K_stderr"][-1])
    assert list(v1["K_status"])[3] == AT_BOUND and not v1["knot_identified"][-1]
    assert list(v1["K_status"])[-2] == "not identified"  # not '' as in the model file
    assert "held" in m["table_extrapolation"] and "v_max" in m["table_extrapolation"]
    assert not m["v5"]["identified"] and np.isnan(m["v5"]["deadband_stderr"])
    # the 95 % intervals of the model file, as written there
    ident = load_identification(model)
    for name in VALVE_NAMES:
        ci = ident.valves[name].deadband_ci95
        low, high = m[name]["deadband_ci95_low"], m[name]["deadband_ci95_high"]
        if ci is None:
            assert np.isnan(low) and np.isnan(high)
        else:
            assert (low, high) == pytest.approx(ci) and low < m[name]["deadband"] < high
        assert len(np.atleast_1d(m[name]["K_ci95_low"])) == len(m[name]["K"])
    assert ident.valves["v1"].deadband_ci95 is not None  # the fixture has intervals
    # a knot kept from stage 1 and a nominal deadband: their SE, status and interval
    assert list(v1["K_status"])[4] == FROM_STAGE1 and v1["K_stderr"][4] == pytest.approx(4e-9)
    assert v1["K_ci95_low"][4] == pytest.approx(rig.valves[0].K[4] - 1.959964 * 4e-9)
    v4 = m["v4"]
    assert v4["deadband_status"] == NOMINAL and not v4["deadband_identified"]
    assert v4["deadband_stderr"] == pytest.approx(0.288675, rel=1e-5)
    assert (v4["deadband_ci95_low"], v4["deadband_ci95_high"]) == pytest.approx(
        (2.0 - 0.565800, 2.0 + 0.565800), rel=1e-5)
    np.testing.assert_allclose(m["v1"]["K_ci95_high"][1:3], [
        k + 1.959964 * s for k, s in zip(rig.valves[0].K[1:3], m["v1"]["K_stderr"][1:3],
                                          strict=True)], rtol=1e-6)
    assert m["units"]["beta_ci95_low"] == "Pa"
    assert m["v1"]["units"]["K_ci95_high"] == "m^3/s/sqrt(Pa)"


def test_csv_export_reads_back(model: Path) -> None:
    res = runner.invoke(app, ["export", str(model), "--format", "csv"])
    assert res.exit_code == 0, res.output
    out = model.with_suffix(".csv")
    df = pd.read_csv(out, comment="#")
    rig = load_rig(model)
    held = sum(v.deadband + v.opening_grid[-1] < v.v_max for v in rig.valves)
    conv = df[df["valve"] == "conventional"]
    assert len(df) - len(conv) == sum(len(v.opening_grid) for v in rig.valves) + held
    assert conv["command [V]"].max() == rig.conventional.v_max
    np.testing.assert_allclose(conv["K [m^3/s/sqrt(Pa)]"].iloc[:len(rig.conventional.K)],
                               rig.conventional.K)
    v1 = df[df["valve"] == "v1"]
    assert v1["command [V]"].iloc[-1] == rig.valves[0].v_max
    assert v1["K_status [-]"].iloc[-1] == "held" and v1["K_status [-]"].iloc[-2] == \
        "not identified"
    v2 = df[df["valve"] == "v2"]
    np.testing.assert_allclose(v2["K [m^3/s/sqrt(Pa)]"], rig.valves[1].K)
    assert v2["deadband_stderr [V]"].iloc[0] == pytest.approx(0.02)
    assert v2["K_stderr [m^3/s/sqrt(Pa)]"].isna().sum() == 2
    text = out.read_text()
    assert f"# beta [Pa] = {rig.fluid.beta}" in text
    assert "# alpha0_identified [-] = false" in text and "# beta_identified [-] = true" in text
    assert f"# geometry.a [m] = {rig.geometry.a!r}" in text
    assert "# conventional.port_ratio [-] = 1.0" in text
    assert f"# input identification /logs/ident_1.csv.gz sha256 {'a' * 64}" in text
    again = runner.invoke(app, ["export", str(model), "--format", "csv"])
    assert again.exit_code == 2 and "--force" in again.output  # never replaced silently


@pytest.mark.parametrize("case", ["format", "nominal rig", "missing", "bad key"])
def test_bad_inputs_exit_2(case: str, model: Path, tmp_path: Path) -> None:
    path = model
    if case == "nominal rig":
        path = DATA / "rig.toml"
    elif case == "missing":
        path = tmp_path / "none.toml"
    elif case == "bad key":
        path = tmp_path / "bad.toml"
        path.write_text(model.read_text().replace("beta_status = ", "beta_status = 3 #"))
    fmt = "xlsx" if case == "format" else "mat"
    res = runner.invoke(app, ["export", str(path), "--format", fmt, "--out",
                              str(tmp_path / "o.mat")])
    assert res.exit_code == 2, res.output
    expected = {"format": "expected one of mat, csv", "nominal rig": "no [identification]",
                "missing": "no such file",
                "bad key": "key 'identification.beta_status' must be a str"}[case]
    assert expected in res.output and "Traceback" not in res.output
    assert not (tmp_path / "o.mat").exists()


def test_flowmap_export_is_the_orifice_law(model: Path, tmp_path: Path) -> None:
    """Q(dP, command) rows against K interpolated by hand from the table times sqrt(dP)
    (above the laminar transition), over the whole command range."""
    out = tmp_path / "fm.csv"
    res = runner.invoke(app, ["export", str(model), "--format", "flowmap", "--out", str(out)])
    assert res.exit_code == 0, res.output
    df = pd.read_csv(out, comment="#")
    rig = load_rig(model)
    v = rig.valves[2]
    v3 = df[(df["valve"] == "v3") & (df["dP [Pa]"] == 1e6)]
    assert v3["command [V]"].min() == v.v_min and v3["command [V]"].max() == v.v_max
    K = np.interp(v3["command [V]"] - v.deadband, v.opening_grid, v.K, left=0.0)
    # at dP = 100 dPt the laminar regularisation of sqrt is below 1e-4 relative
    np.testing.assert_allclose(v3["Q [m^3/s]"], K * 1e3, rtol=1e-4, atol=1e-15)
    assert df["dP [Pa]"].max() == rig.supply.Ps
    assert set(df["valve"]) == set(VALVE_NAMES)


def _logical_fields(path: Path) -> dict[str, bool]:
    """Each array of the MAT-file (``pvtool_model.v1.identified``) and whether it has
    MATLAB's logical flag: read from the v5 format's bytes (scipy.io reads logicals
    back as uint8, without the flag)."""
    data = path.read_bytes()
    out: dict[str, bool] = {}

    def element(pos: int) -> tuple[int, int, int]:
        """(size, where the data starts, where the next element starts)."""
        typ, size = (int(x) for x in np.frombuffer(data, "<u4", 2, pos))
        if typ >> 16:  # small data element: size in the upper half, data in 4 bytes
            return typ >> 16, pos + 4, pos + 8
        return size, pos + 8, pos + 8 + (size + 7) // 8 * 8

    def matrix(pos: int, name: str) -> None:
        _, at, p = element(pos)  # array flags
        flags = int(np.frombuffer(data, "<u4", 1, at)[0])
        _, _, p = element(p)  # dimensions
        size, at, p = element(p)  # array name
        name = name or data[at:at + size].decode()
        out[name] = bool(flags & 0x200)
        if flags & 0xFF == 2:  # struct: field name length, names, then each field
            _, at, p = element(p)
            length = int(np.frombuffer(data, "<i4", 1, at)[0])
            size, at, p = element(p)
            fields = [data[at + i:at + i + length].split(b"\0")[0].decode()
                      for i in range(0, size, length)]
            for field in fields:
                size, at, p = element(p)
                matrix(at, f"{name}.{field}")

    pos = 128
    while pos < len(data):
        _, at, pos = element(pos)
        matrix(at, "")
    return out


def test_mat_flags_are_logicals_with_provenance_and_rig(model: Path, tmp_path: Path) -> None:
    out = tmp_path / "m.mat"
    res = runner.invoke(app, ["export", str(model), "--format", "mat", "--out", str(out)])
    assert res.exit_code == 0, res.output
    logical = _logical_fields(out)
    for flag in ("beta_identified", "alpha0_identified", "v1.identified",
                 "v1.deadband_identified", "v1.knot_identified", "v5.identified"):
        assert logical[f"pvtool_model.{flag}"], flag
    assert not logical["pvtool_model.v1.K"] and not logical["pvtool_model.beta"]
    m = sio.loadmat(out, simplify_cells=True)["pvtool_model"]
    assert m["alpha0_identified"] == 0 and m["beta_identified"] == 1
    rig = load_rig(model)
    assert m["geometry"]["a"] == rig.geometry.a and m["geometry"]["units"]["phi0"] == "rad"
    assert m["cylinder"]["A1"] == rig.cylinder.A1 and m["arm"]["Gc0"] == rig.arm.Gc0
    conv = m["conventional"]
    np.testing.assert_allclose(conv["K"][:len(rig.conventional.K)], rig.conventional.K)
    assert conv["command"][-1] == rig.conventional.v_max
    prov = m["provenance"]
    assert prov["model_file"] == str(model) and len(prov["model_sha256"]) == 64
    assert prov["identified"] == "2026-01-01" and prov["identified_with"] == "test"
    assert prov["files"] == "/logs/ident_1.csv.gz" and prov["sha256"] == "a" * 64
    assert prov["pvtool_version"] and prov["exported"]


@pytest.mark.parametrize("fmt", ["csv", "flowmap"])
def test_text_exports_to_standard_output(model: Path, fmt: str) -> None:
    res = runner.invoke(app, ["export", str(model), "--format", fmt, "--out", "-"])
    assert res.exit_code == 0, res.output
    assert res.stdout.startswith("# pvtool") and "wrote" not in res.stdout
    assert "# input identification /logs/ident_1.csv.gz" in res.stdout
    assert not (model.parent / "-").exists()
    mat = runner.invoke(app, ["export", str(model), "--format", "mat", "--out", "-"])
    assert mat.exit_code == 2 and "binary" in mat.output
