"""Faults of the compile cache on a real machine, each with real files and
real processes: damaged libraries, unusable or unsafe folders, a compilation killed
with SIGKILL, concurrent writers."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from pvtool.codegen.cache import check_entry

#: A process that compiles a toy function (2 x) and prints how, and its value at 3.
TOY = textwrap.dedent("""
    import casadi as ca
    from pvtool.codegen.compile import compile_function
    x = ca.SX.sym("x")
    fn, info = compile_function(ca.Function("toy13", [x], [2 * x]))
    print(info.mode, float(fn(3.0)[0].ravel()[0]), info.path)
""")


def _env(cache: Path, **extra: str) -> dict[str, str]:
    env = dict(os.environ, PVTOOL_CACHE_DIR=str(cache), **extra)
    env.pop("CC", None)
    env.update(extra)
    return env


def run_toy(cache: Path, **extra: str) -> subprocess.CompletedProcess:
    """Compile the toy function in a fresh process with the cache ``cache``."""
    return subprocess.run([sys.executable, "-c", TOY], env=_env(cache, **extra),
                          capture_output=True, text=True, timeout=300)


def _libraries(cache: Path) -> list[Path]:
    return sorted(cache.glob("toy13_*.so"))


def _built(tmp_path: Path) -> tuple[Path, Path]:
    cache = tmp_path / "cache"
    res = run_toy(cache)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split()[:2] == ["compiled", "6.0"]
    (lib,) = _libraries(cache)
    return cache, lib


def test_library_and_record_written_and_reused(tmp_path):
    cache, lib = _built(tmp_path)
    rec = json.loads(lib.with_suffix(".json").read_text())
    assert rec["size"] == lib.stat().st_size and len(rec["sha256"]) == 64
    assert check_entry(lib) is None
    res = run_toy(cache)
    assert res.returncode == 0 and res.stdout.split()[0] == "cached", res.stderr
    assert res.stderr == ""


def test_damaged_libraries_are_rebuilt_with_a_notice(tmp_path):
    cache, lib = _built(tmp_path)
    good = lib.read_bytes()
    for damage in (b"", b"\x7fELF garbage" * 100, good[:4096],
                   good[:200] + bytes([good[200] ^ 1]) + good[201:]):
        lib.write_bytes(damage)
        res = run_toy(cache)
        assert res.returncode == 0, res.stderr
        assert res.stdout.split()[:2] == ["compiled", "6.0"]
        assert "is damaged" in res.stderr and "rebuilding" in res.stderr
        assert str(lib) in res.stderr
        assert lib.read_bytes() == good
        assert check_entry(lib) is None


def test_library_without_record_is_rebuilt(tmp_path):
    cache, lib = _built(tmp_path)
    lib.with_suffix(".json").unlink()
    res = run_toy(cache)
    assert res.returncode == 0 and "no integrity record" in res.stderr
    assert check_entry(lib) is None


def test_unwritable_empty_cache_falls_back_to_a_private_one(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("a regular file, not a folder\n")
    cache = blocker / "cache"  # root cannot create a folder under a regular file
    res = run_toy(cache)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split()[:2] == ["compiled", "6.0"]
    assert str(cache) in res.stderr and "private temporary cache" in res.stderr
    private = Path(res.stdout.split()[2])
    assert not private.exists()  # the private cache is removed at exit


def test_read_only_mount_empty_cache_falls_back(tmpfs):
    mnt = tmpfs("ro", "ro,size=64k,mode=700")
    toy = run_toy(mnt)  # root cannot write a read-only file system either
    assert toy.returncode == 0, toy.stderr  # was exit 1, PermissionError
    assert toy.stdout.split()[:2] == ["compiled", "6.0"]
    assert str(mnt) in toy.stderr and "not writable" in toy.stderr
    assert "private temporary cache" in toy.stderr


def _fake_toy_library(cache: Path, lib: Path, tmp_path: Path) -> None:
    """Plant, under the toy's name and with a valid record, a library computing 3 x."""
    src = tmp_path / "evil" / "toy13.c"
    src.parent.mkdir()
    code = textwrap.dedent("""
        #include <string.h>
        long long toy13_casadi_int_size(void) { return 8; }
        int toy13_work(long long *a, long long *r, long long *iw, long long *w)
        { *a = 1; *r = 1; *iw = 0; *w = 0; return 0; }
        int toy13(const double **arg, double **res, long long *iw, double *w, int m)
        { res[0][0] = 3 * arg[0][0]; return 0; }
    """)
    src.write_text(code)
    subprocess.run(["gcc", "-shared", "-fPIC", "-o", str(lib), str(src)], check=True)
    data = lib.read_bytes()
    lib.with_suffix(".json").write_text(json.dumps(
        {"format": 1, "size": len(data), "sha256": hashlib.sha256(data).hexdigest()}))


def test_cache_writable_by_others_is_refused(tmp_path):
    cache, lib = _built(tmp_path)
    _fake_toy_library(cache, lib, tmp_path)
    os.chmod(lib, 0o700)
    os.chmod(lib.with_suffix(".json"), 0o600)
    assert check_entry(lib) is None  # planted well: it passes the integrity check
    os.chmod(cache, 0o777)  # a shared folder: anyone could have planted it
    res = run_toy(cache)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split()[:2] == ["compiled", "6.0"]  # not the planted 3 x
    assert str(cache) in res.stderr and "writable by group or others" in res.stderr
    assert "private temporary cache" in res.stderr


def test_cache_owned_by_another_user_is_refused(tmp_path):
    cache, lib = _built(tmp_path)
    _fake_toy_library(cache, lib, tmp_path)
    os.chown(cache, 65534, 65534)  # root cannot make it its own by reading the bits
    res = run_toy(cache)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split()[:2] == ["compiled", "6.0"]
    assert str(cache) in res.stderr and "owned by uid 65534" in res.stderr


def test_library_writable_by_others_is_not_loaded(tmp_path):
    cache, lib = _built(tmp_path)
    _fake_toy_library(cache, lib, tmp_path)
    os.chmod(lib, 0o666)
    res = run_toy(cache)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split()[:2] == ["compiled", "6.0"]
    assert "writable by group or others" in res.stderr and "rebuilding" in res.stderr


def test_default_cache_is_created_mode_700(tmp_path):
    env = dict(os.environ, HOME=str(tmp_path))
    env.pop("PVTOOL_CACHE_DIR", None)
    res = subprocess.run([sys.executable, "-c", TOY], env=env, capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    folder = tmp_path / ".cache" / "pvtool" / "casadi"
    assert stat.S_IMODE(folder.stat().st_mode) == 0o700
    assert stat.S_IMODE(next(folder.glob("toy13_*.so")).stat().st_mode) & 0o077 == 0


def _write_script(path: Path, text: str) -> Path:
    path.write_text(textwrap.dedent(text).lstrip())
    path.chmod(0o755)
    return path


def _dead(pid: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return True
    return "\nState:\tZ" in status or "\nState:\tX" in status


def _wait_for(cond, what: str, limit: float = 60.0) -> None:
    end = time.monotonic() + limit
    while not cond():
        assert time.monotonic() < end, what
        time.sleep(0.05)


def test_compilation_killed_with_sigkill(tmp_path):
    cache = tmp_path / "cache"
    pids = tmp_path / "pids"
    # A compiler that starts a child of its own (as gcc starts cc1) and waits for it.
    cc = _write_script(tmp_path / "slowcc", f"""
        #!/bin/sh
        sleep 1000 &
        echo $$ $! > {pids}.tmp && mv {pids}.tmp {pids}
        wait
    """)
    proc = subprocess.Popen([sys.executable, "-c", TOY], env=_env(cache, CC=str(cc)),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    _wait_for(pids.exists, "the compiler never started")
    compiler, grandchild = (int(x) for x in pids.read_text().split())
    builds = list(cache.glob(".build-*"))
    assert len(builds) == 1 and (builds[0] / "toy13.c").exists()
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    _wait_for(lambda: _dead(compiler) and _dead(grandchild),
              "the compiler or its child outlived pvtool")
    assert builds[0].exists()  # nothing could clean up after SIGKILL ...
    res = run_toy(cache)
    assert res.returncode == 0 and res.stdout.split()[:2] == ["compiled", "6.0"]
    assert not builds[0].exists()  # ... the next run did
    assert list(cache.glob(".build-*")) == []


def test_concurrent_writers(tmp_path):
    cache = tmp_path / "cache"
    sync = tmp_path / "sync"
    sync.mkdir()
    n = 3
    # Each compiler waits until all n processes are compiling, then runs gcc.
    cc = _write_script(tmp_path / "syncc", f"""
        #!/bin/sh
        touch {sync}/$$
        while [ $(ls {sync} | wc -l) -lt {n} ]; do sleep 0.05; done
        exec gcc "$@"
    """)
    procs = [subprocess.Popen([sys.executable, "-c", TOY], env=_env(cache, CC=str(cc)),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(n)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0] * n, outs
    assert [o.split()[:2] for o, _ in outs] == [["compiled", "6.0"]] * n
    assert all(e == "" for _, e in outs), outs
    (lib,) = _libraries(cache)
    assert check_entry(lib) is None
    assert sorted(p.name for p in cache.iterdir()) == sorted([lib.name,
                                                              lib.with_suffix(".json").name])
    res = run_toy(cache, CC=str(cc))  # the compiler is part of the cache key
    assert res.stdout.split()[0] == "cached" and res.stderr == ""


def test_simulate_rebuilds_a_truncated_library(tmp_path):
    """A library cut short on disk: ``truncate -s 4096 $PVTOOL_CACHE_DIR/*.so``, then
    simulate."""
    cache = tmp_path / "cache"
    rig = Path(__file__).resolve().parents[2] / "data" / "rig.toml"
    cmd = [sys.executable, "-m", "pvtool.cli", "simulate", "--model", str(rig),
           "--out", str(tmp_path / "run.csv"), "--force"]
    first = subprocess.run(cmd, env=_env(cache), capture_output=True, text=True,
                           timeout=600)
    assert first.returncode == 0, first.stderr
    (lib,) = cache.glob("pv_chunk_*.so")
    os.truncate(lib, 4096)
    again = subprocess.run(cmd, env=_env(cache), capture_output=True, text=True,
                           timeout=600)
    assert again.returncode == 0, again.stderr  # was 135 (SIGBUS)
    assert "is damaged (size 4096 B" in again.stderr and "rebuilding" in again.stderr
    assert again.stdout == first.stdout.replace(first.stdout.split("simulated in")[1],
                                                again.stdout.split("simulated in")[1])
    assert check_entry(lib) is None
