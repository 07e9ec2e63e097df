"""``pvtool identify`` as a command (pvtool.commands.identify): outputs and inputs."""

from __future__ import annotations

from pathlib import Path

import pytest

from pvtool.commands.identify import IdentifyOptions, run_identify
from pvtool.errors import InputError
from pvtool.fileio import check_outputs

DATA = Path(__file__).resolve().parents[2] / "data"


def test_outputs_never_overwrite_inputs(tmp_path: Path) -> None:
    log = tmp_path / "log.csv"
    log.write_text("x")
    with pytest.raises(InputError, match="overwrite the input"):
        check_outputs([log], [log], force=True)
    out = tmp_path / "model.toml"
    out.write_text("old")
    with pytest.raises(InputError, match="--force"):
        check_outputs([out], [log], force=False)
    check_outputs([out], [log], force=True)
    with pytest.raises(InputError, match="two different outputs"):
        check_outputs([tmp_path / "s.json", tmp_path / "s.json"], [], force=True)
    with pytest.raises(InputError, match="overwrite the input"):
        run_identify(IdentifyOptions(logs=(log,), rig=DATA / "rig.toml", out=log,
                                     force=True))
    assert log.read_text() == "x"


def test_no_log_is_an_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="at least one log"):
        run_identify(IdentifyOptions(logs=(), rig=DATA / "rig.toml", out=tmp_path / "m"))
