"""Spec errors: one line naming the file and the key, exit code 2, through the real CLI."""

from __future__ import annotations

import pytest
from sweepcase import RIG, TINY_SPEC, write_spec
from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.errors import InputError
from pvtool.sweep.spec import load_spec

runner = CliRunner()

BAD = [
    (TINY_SPEC.replace('design = "sobol"', 'design = "grid"'), "sweep.design"),
    (TINY_SPEC.replace("samples = 4", "samples = 6"), "power of 2"),
    (TINY_SPEC.replace("samples = 4", "samples = 0"), "sweep.samples"),
    (TINY_SPEC.replace("seed = 3", "seed = -1"), "sweep.seed"),
    (TINY_SPEC.replace("format = 1", "format = 9"), "sweep.format"),
    (TINY_SPEC.replace("chunk = 4", "chunk = 4\nchunks = 2"), "sweep.chunks"),
    (TINY_SPEC.replace('"offside"', '"offsite"'), "scenario[0].controllers"),
    (TINY_SPEC.replace('"short.toml"', '"nowhere.toml"'), "scenario[0].trajectory"),
    (TINY_SPEC.replace('controllers = ["offside"]', 'controllers = ["offside"]\n'
                       'payload = "-3"'), "scenario[0].payload"),
    (TINY_SPEC.replace("beta = {uniform = [0.7, 1.3]}", "bta = {uniform = [0.7, 1.3]}"),
     "parameters.bta"),
    (TINY_SPEC.replace("[0.7, 1.3]", "[1.3, 0.7]"), "parameters.beta.uniform"),
    (TINY_SPEC.replace("uniform = [0.7, 1.3]", "gauss = [1.0, 0.1]"), "parameters.beta.gauss"),
    (TINY_SPEC.replace("[0.85, 1.15]", "[0.85]"), "parameters.K.uniform"),
    (TINY_SPEC.replace("K = {", "K1 = {uniform = [0.9, 1.1]}\nK = {"), "parameters.K"),
    (TINY_SPEC.replace("[[scenario]]", "[[scenarios]]"), "scenarios"),
    (TINY_SPEC.replace('"sobol"', '"corners"').replace("samples = 4", "samples = 8"),
     "sweep.samples = 8: the corners design has 4 parameter sets for 3 sampled"),
    (TINY_SPEC.replace('"sobol"', '"corners"').replace("uniform = [0.7, 1.3]",
                                                       "normal = [1.0, 0.1]"),
     "parameters.beta.normal"),
]


@pytest.mark.parametrize(("text", "key"), BAD, ids=[k for _, k in BAD])
def test_bad_spec_names_the_key(tmp_path, text, key):
    path = write_spec(tmp_path, text)
    with pytest.raises(InputError) as err:
        load_spec(path)
    msg = str(err.value)
    assert key in msg and str(path) in msg and "\n" not in msg


def test_bad_spec_exit_code_2_through_cli(tmp_path):
    path = write_spec(tmp_path, TINY_SPEC.replace("samples = 4", "samples = 6"))
    res = runner.invoke(app, ["sweep", "--model", str(RIG), "--spec", str(path), "--out",
                              str(tmp_path / "out")])
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    errors = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and "sweep.samples" in errors[0]
    assert not (tmp_path / "out").exists()


def test_overrides_and_fixed_values(tmp_path):
    spec = load_spec(write_spec(tmp_path), samples=8, seed=5)
    assert (spec.samples, spec.seed) == (8, 5)
    assert [p.name for p in spec.sampled] == ["beta", "K", "payload"]
    assert [p.name for p in spec.parameters][-1] == "Tc"
    with pytest.raises(InputError, match="--samples"):
        load_spec(tmp_path / "spec.toml", samples=6)


def test_corners_samples_optional_or_the_row_count(tmp_path):
    text = TINY_SPEC.replace('"sobol"', '"corners"').replace("samples = 4\n", "")
    assert load_spec(write_spec(tmp_path, text)).samples == 4  # 3 sampled parameters
    text = TINY_SPEC.replace('"sobol"', '"corners"').replace("payload = {", "Gc0 = {")
    assert load_spec(write_spec(tmp_path, text)).samples == 4
    assert load_spec(tmp_path / "spec.toml", samples=4).samples == 4
    with pytest.raises(InputError, match="--samples = 8"):
        load_spec(tmp_path / "spec.toml", samples=8)
