"""The identification settings (pvtool.identify.settings): the file ``pvtool identify
--print-settings`` writes reads back as the defaults, a partial file changes only its
keys, and a bad file is one line naming the file and the key, exit 2, through the real
CLI."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.errors import InputError
from pvtool.identify.settings import (
    IdentifySettings,
    SubsetSettings,
    default_toml,
    load_settings,
    settings_problem,
)

DATA = Path(__file__).resolve().parents[2] / "data"
runner = CliRunner()


def test_printed_defaults_read_back_as_the_defaults(tmp_path: Path) -> None:
    res = runner.invoke(app, ["identify", "--print-settings"])
    assert res.exit_code == 0, res.output
    assert res.output == default_toml()
    path = tmp_path / "settings.toml"
    path.write_text(res.output)
    assert load_settings(path) == IdentifySettings()
    doc = tomllib.loads(res.output)
    # every part and every key is written, whole numbers as whole numbers
    defaults = IdentifySettings()
    for part in dataclasses.fields(defaults):
        fields = dataclasses.fields(getattr(defaults, part.name))
        assert set(doc[part.name]) == {f.name for f in fields}, part.name
    assert doc["equation_error"]["db_sweeps"] == 4 and isinstance(
        doc["equation_error"]["db_sweeps"], int)
    assert doc["preprocess"]["sg_order"] == 3
    assert doc["starts"]["joint_fit"] is True


def test_a_partial_file_changes_only_its_keys(tmp_path: Path) -> None:
    path = tmp_path / "budget.toml"
    path.write_text("[subset]\nbudget_s = 40.0\n[equation_error]\ndb_sweeps = 2\n")
    got = load_settings(path)
    want = IdentifySettings()
    want = dataclasses.replace(
        want, subset=SubsetSettings(budget_s=40.0),
        equation_error=dataclasses.replace(want.equation_error, db_sweeps=2))
    assert got == want


@pytest.mark.parametrize("text, key", [
    ("[subset]\nbudget = 40.0\n", "subset.budget"),
    ("[subsets]\nbudget_s = 40.0\n", "[subsets]"),
    ("[equation_error]\ndb_sweeps = 2.5\n", "equation_error.db_sweeps"),
    ("[starts]\njoint_fit = 1\n", "starts.joint_fit"),
    ("[subset]\nbudget_s = -1.0\n", "subset.budget_s"),
    ("[preprocess]\ncavitation_limit = 1000.0\n", "preprocess.cavitation_limit"),
    ("[identify]\nformat = 9\n", "identify.format"),
])
def test_a_bad_file_is_one_line_naming_the_key(tmp_path: Path, text: str, key: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InputError, match=str(path)):
        load_settings(path)
    res = runner.invoke(app, ["identify", str(DATA / "logs" / "ident_1.csv.gz"), "--rig",
                              str(DATA / "rig.toml"), "--out", str(tmp_path / "m.toml"),
                              "--settings", str(path)])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and key in lines[0] and str(path) in lines[0], res.output
    assert "Traceback" not in res.output and not (tmp_path / "m.toml").exists()


def test_the_defaults_are_usable() -> None:
    assert settings_problem(IdentifySettings()) is None
    odd = dataclasses.replace(IdentifySettings(), validation=dataclasses.replace(
        IdentifySettings().validation, n_lags=1))
    assert "validation.n_lags" in settings_problem(odd)
