"""``pvtool cache info`` and ``pvtool cache clear`` on a real cache folder, and the
cleanup of a cache folder that also holds the user's own folders."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.codegen.cache import BUILD_MARKER, build_marker, cache_dir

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


#: A process id above the kernel's default limit (2**22): no such process.
DEAD_PID = 2**22 + 12345


def _build(cache: Path, host: str, pid: int, tag: str, marker: str | None = None) -> Path:
    """A build folder of ``host`` and ``pid`` as pvtool makes it, with its marker file
    (``marker``: other marker text)."""
    path = cache / f".build-{host}-{pid}-{tag}"
    path.mkdir()
    (path / BUILD_MARKER).write_text(build_marker(host, pid) if marker is None else marker)
    (path / "f.c").write_text("int f;\n")
    return path


def test_info_and_clear(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    _compile(cache, "good13", "bad13")
    (bad,) = cache.glob("bad13_*.so")
    os.truncate(bad, 100)
    stale = _build(cache, "otherhost", 1, "abc")  # another host's: never touched
    _build(cache, socket.gethostname(), DEAD_PID, "xyz")  # no such pid
    unmarked = cache / f".build-{socket.gethostname()}-{DEAD_PID}-usr"  # not pvtool's
    unmarked.mkdir()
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
    assert sorted(p.name for p in cache.iterdir()) == [stale.name, unmarked.name,
                                                        "notes.txt"]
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


def test_cleanup_removes_only_pvtool_build_folders(pvtool, tmp_path):
    cache = tmp_path / "cache"
    cache.mkdir(mode=0o700)
    for lib in cache_dir().glob("*_*.*"):  # the shared libraries: nothing compiles
        shutil.copy2(lib, cache / lib.name)
    host, old = socket.gethostname(), time.time() - 7200  # two hours old
    users = [cache / "tmp", cache / "tmp_results", cache / "tmpab12cd34"]
    for folder in users:
        (folder / "keep").mkdir(parents=True)
        (folder / "keep" / "data.csv").write_text("1,2\n")
        os.utime(folder, (old, old))
    unmarked = cache / f".build-{host}-{DEAD_PID}-nomark"  # its name alone: not pvtool's
    unmarked.mkdir()
    other = _build(cache, host, DEAD_PID, "other", marker=build_marker(host, 1))
    live = _build(cache, host, os.getpid(), "live")
    dead = _build(cache, host, DEAD_PID, "dead")
    res = pvtool("-q", "simulate", "--model", Path(__file__).parents[2] / "data" / "rig.toml",
                 "--out", tmp_path / "run.csv", env={"PVTOOL_CACHE_DIR": str(cache)},
                 timeout=600)  # 600: compiling from scratch when the shared cache is empty
    assert res.returncode == 0, res.stderr
    assert not dead.exists()  # a killed run's build folder
    for folder in users:  # were removed: tmp* and an hour old
        assert (folder / "keep" / "data.csv").read_text() == "1,2\n", folder
    # kept: no marker, a marker of another process, a live process's; and the run's own
    # build folders are gone
    assert sorted(cache.glob(".build-*")) == sorted([unmarked, other, live])
