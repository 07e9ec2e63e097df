"""The demo data ships inside the package: ``pvtool demo`` finds it from any folder, and
a non-editable wheel carries the bytes of ``data/``."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.commands.demo import packaged_data

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "data"
FILES = ["rig.toml", "logs/ident_1.csv.gz", "logs/ident_2.csv.gz", "logs/validation.csv.gz"]
runner = CliRunner()


def test_packaged_data_is_the_repository_data():
    for name in FILES:
        assert (packaged_data() / name).read_bytes() == (DATA / name).read_bytes(), name


def test_demo_finds_its_data_from_any_folder(tmp_path, monkeypatch):
    """From a folder without data/, the demo reads the packaged data: it gets as far as
    refusing to replace an existing output (without the data it would stop earlier with
    "expected rig.toml")."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "model.toml").write_text("old")
    res = runner.invoke(app, ["--quiet", "demo", "--out", "out"], catch_exceptions=False)
    assert res.exit_code == 2, res.output
    assert "--force" in res.output and "expected rig.toml" not in res.output
    assert (tmp_path / "out" / "model.toml").read_text() == "old"


def test_wheel_carries_the_demo_data(tmp_path):
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(ROOT),
                    "-w", str(tmp_path)], check=True, capture_output=True)
    (wheel,) = tmp_path.glob("pvtool-*.whl")
    with zipfile.ZipFile(wheel) as z:
        for name in FILES:
            assert z.read(f"pvtool/demodata/{name}") == (DATA / name).read_bytes(), name
