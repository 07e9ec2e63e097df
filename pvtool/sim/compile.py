"""Compile CasADi functions to shared libraries with the machine's C compiler, cached.

The cache key is the SHA-256 of the generated C code, the compiler command and the
CasADi version, so a second run of the same structure loads the library at once. The
cache lives in ``$PVTOOL_CACHE_DIR`` or ``~/.cache/pvtool/casadi``. Without a C compiler
the function runs in CasADi's virtual machine instead, with a notice.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

log = logging.getLogger("pvtool")

#: No -ffast-math: it flips flush-to-zero for the whole process (DESIGN.md §6).
CFLAGS = ("-O2", "-fno-math-errno", "-fPIC", "-shared")


@dataclass(frozen=True)
class CompileInfo:
    """How a function was made ready: ``mode`` is compiled, cached or interpreted;
    ``seconds`` is the time spent generating and compiling (0 for cache hits)."""

    mode: str
    seconds: float
    path: Path | None


def cache_dir() -> Path:
    """Folder of the compiled-function cache."""
    env = os.environ.get("PVTOOL_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "pvtool" / "casadi"


def find_compiler() -> str | None:
    """Path of the C compiler (``$CC``, gcc, cc) or None."""
    for cand in (os.environ.get("CC"), "gcc", "cc"):
        if cand and shutil.which(cand):
            return shutil.which(cand)
    return None


def compile_function(fn: ca.Function, *, use_compiler: bool = True) -> tuple[ca.Function,
                                                                              CompileInfo]:
    """Return a compiled (or cached) equivalent of ``fn`` and how it was obtained."""
    cc = find_compiler() if use_compiler else None
    if cc is None:
        if use_compiler:
            log.warning("no C compiler found: running the simulation uncompiled (slower)")
        return fn, CompileInfo("interpreted", 0.0, None)
    t0 = time.perf_counter()
    cg = ca.CodeGenerator(f"{fn.name()}.c", {"with_header": False})
    cg.add(fn)
    src = cg.dump()
    key = hashlib.sha256(
        "\n".join([src, cc, " ".join(CFLAGS), ca.__version__]).encode()).hexdigest()[:24]
    folder = cache_dir()
    so_path = folder / f"{fn.name()}_{key}.so"
    if so_path.exists():
        return ca.external(fn.name(), str(so_path)), CompileInfo("cached", 0.0, so_path)
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        c_file = Path(tmp) / f"{fn.name()}.c"
        c_file.write_text(src)
        out = Path(tmp) / "out.so"
        cmd = [cc, *CFLAGS, "-o", str(out), str(c_file), "-lm"]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            log.warning("C compiler failed (%s); running uncompiled", res.stderr.strip()[:200])
            return fn, CompileInfo("interpreted", time.perf_counter() - t0, None)
        os.replace(out, so_path)
    compiled = ca.external(fn.name(), str(so_path))
    return compiled, CompileInfo("compiled", time.perf_counter() - t0, so_path)
