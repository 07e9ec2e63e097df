"""CLI conventions: help with examples, --version, --debug tracebacks, exit codes."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from pvtool import __version__
from pvtool.cli import app

runner = CliRunner()
COMMANDS = ("simulate", "sweep", "report", "synth", "identify", "demo")


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_has_help_with_an_example(command):
    res = runner.invoke(app, [command, "--help"])
    assert res.exit_code == 0
    assert "Example" in res.output and f"pvtool {command}" in res.output


def test_top_level_help_lists_the_commands():
    res = runner.invoke(app, ["--help"])
    assert res.exit_code == 0
    for c in COMMANDS:
        assert c in res.output


def test_version():
    res = runner.invoke(app, ["--version"])
    assert res.exit_code == 0 and res.output.strip() == f"pvtool {__version__}"


def test_debug_shows_the_traceback_of_a_user_error(tmp_path):
    args = ["simulate", "--model", str(tmp_path / "none.toml"), "--out", str(tmp_path / "o.csv")]
    quiet = runner.invoke(app, args)
    assert quiet.exit_code == 2 and "Traceback" not in quiet.output
    loud = runner.invoke(app, ["--debug", *args])
    assert loud.exit_code == 2 and "Traceback" in loud.output and "InputError" in loud.output


def test_missing_required_option_is_exit_2(tmp_path):
    res = runner.invoke(app, ["simulate", "--out", str(tmp_path / "o.csv")])
    assert res.exit_code == 2
    assert not Path(tmp_path / "o.csv").exists()
