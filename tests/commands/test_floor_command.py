"""``pvtool floor`` as a command: bad input is one line and exit code 2, before any
optimisation; an existing output needs --force. (The optimisation itself is tested in
tests/sim/test_floor.py.)"""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from pvtool.cli import app

RIG = Path(__file__).resolve().parents[2] / "data" / "rig.toml"


@pytest.mark.parametrize(("args", "message"), [
    (["--starts", "bogus"], "--starts bogus"),
    (["--max-iter", "0"], "--max-iter 0"),
    (["--payload", "-5"], "--payload"),
    (["--trajectory", "nowhere.toml"], "nowhere.toml"),
])
def test_bad_input_exits_2(tmp_path: Path, args: list[str], message: str) -> None:
    res = CliRunner().invoke(app, ["floor", "--model", str(RIG), "--out",
                                   str(tmp_path / "floor.json"), *args])
    assert res.exit_code == 2, res.output
    assert message in res.output
    assert "Traceback" not in res.output
    assert not (tmp_path / "floor.json").exists()


def test_existing_output_needs_force(tmp_path: Path) -> None:
    out = tmp_path / "floor.json"
    out.write_text("{}")
    res = CliRunner().invoke(app, ["floor", "--model", str(RIG), "--out", str(out)])
    assert res.exit_code == 2 and "--force" in res.output
    assert out.read_text() == "{}"
