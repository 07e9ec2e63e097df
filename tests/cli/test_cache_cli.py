"""``pvtool cache info`` and ``pvtool cache clear`` on a real cache folder."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

from typer.testing import CliRunner

from pvtool.cli import app

runner = CliRunner()
TOY = textwrap.dedent("""
    import sys
    import casadi as ca
    from pvtool.codegen.compile import compile_function
    x = ca.SX.sym("x")
    for name in sys.argv[1:]:
        compile_function(ca.Function(name, [x], [2 * x]))
""")


def _compile(cache: Path, *names: str) -> None:
    env = dict(os.environ, PVTOOL_CACHE_DIR=str(cache))
    subprocess.run([sys.executable, "-c", TOY, *names], env=env, check=True, timeout=300)


def test_info_and_clear(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    _compile(cache, "good13", "bad13")
    (bad,) = cache.glob("bad13_*.so")
    os.truncate(bad, 100)
    stale = cache / ".build-otherhost-1-abc"  # another host's: never touched
    stale.mkdir()
    dead = cache / f".build-{os.uname().nodename}-{2**22 + 12345}-xyz"  # no such pid
    dead.mkdir()
    (cache / "notes.txt").write_text("a user's file\n")
    monkeypatch.setenv("PVTOOL_CACHE_DIR", str(cache))
    res = runner.invoke(app, ["cache", "info"])
    assert res.exit_code == 0, res.output
    assert f"cache folder: {cache}" in res.output
    assert "libraries: 2" in res.output and "1 failing the integrity check" in res.output
    assert f"{bad.name}: size 100 B" in res.output
    assert "build folders: 2 (1 left by killed runs)" in res.output
    res = runner.invoke(app, ["cache", "clear"])
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in cache.iterdir()) == [stale.name, "notes.txt"]
    assert "libraries: 0" in runner.invoke(app, ["cache", "info"]).output


def test_info_names_an_unsafe_folder_and_clear_refuses_a_foreign_one(tmp_path, monkeypatch):
    cache = tmp_path / "shared"
    _compile(cache, "toy13")
    monkeypatch.setenv("PVTOOL_CACHE_DIR", str(cache))
    os.chmod(cache, 0o777)
    res = runner.invoke(app, ["cache", "info"])
    assert "not used: writable by group or others (mode 777;" in res.output
    os.chown(cache, 65534, 65534)
    res = runner.invoke(app, ["cache", "clear"])
    assert res.exit_code == 2 and "owned by uid 65534" in res.output
    assert list(cache.glob("toy13_*.so"))  # nothing removed


def test_cache_commands_have_help_with_an_example():
    for sub in ("info", "clear"):
        res = runner.invoke(app, ["cache", sub, "--help"])
        assert res.exit_code == 0 and "Example" in res.output
        assert f"pvtool cache {sub}" in res.output
    assert "cache" in runner.invoke(app, ["--help"]).output
