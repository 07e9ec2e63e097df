"""Compile CasADi functions to shared libraries with the machine's C compiler, cached.

The cache key is the SHA-256 of the generated C code, the compiler command and the
CasADi version, so a second run of the same structure loads the library at once. The
cache lives in ``$PVTOOL_CACHE_DIR`` or ``~/.cache/pvtool/casadi``; its layout and
integrity rule are in :mod:`pvtool.codegen.cache`. Without a C compiler the function runs in
CasADi's virtual machine instead, with a notice.
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import platform
import re
import shutil
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import casadi as ca
import numpy as np

from pvtool.codegen.cache import Store, check_entry, open_store
from pvtool.codegen.cache import fallback as fallback_store
from pvtool.codegen.compiler import run_compiler

log = logging.getLogger("pvtool")

#: What :func:`compile_library`'s ``load`` makes of a library (a NativeFunction, a CDLL).
T = TypeVar("T")

#: No -ffast-math: it flips flush-to-zero for the whole process (docs/engine.md,
#: "The compiled closed loop").
#: -march=native: the library is built for this CPU; the cache key names the CPU.
#: The optimisation level comes first, :func:`compile_library`'s ``opt`` (default -O2).
CFLAGS = ("-fno-math-errno", "-march=native", "-fPIC", "-shared")

#: CasADi's casadi_fmin/fmax call libm's fmin/fmax (14 % of a closed-loop run, perf;
#: BENCHMARKS.md); their own pre-C99 form ``x < y ? x : y`` is one instruction. Same
#: results for every number; a NaN second argument propagates instead of being dropped
#: (the divergence guard wants NaN to propagate). Only these two bodies change.
_MINMAX = (("return fmin(x, y);", "return x<y ? x : y;"),
           ("return fmax(x, y);", "return x>y ? x : y;"))

#: CasADi's auxiliary functions (``casadi_fmin``, ``casadi_sq``, ``casadi_copy`` ...) are
#: global, so in a shared library every call goes through the PLT and cannot be inlined;
#: each call also makes the caller spill its floating-point registers. Made
#: ``static inline`` they inline (the slow move 1.7x faster, BENCHMARKS.md). The
#: generated functions are static already and the entry points are marked
#: CASADI_SYMBOL_EXPORT, so neither matches.
_HELPER = re.compile(r"^(casadi_real|casadi_int|void|int) (casadi_\w+)\(", re.M)


def _inline_helpers(src: str, static: bool = True) -> str:
    """``src`` with CasADi's fmin/fmax helpers in their branch form (:data:`_MINMAX`)
    and, with ``static``, its auxiliary functions ``static inline`` (:data:`_HELPER`)."""
    for old, new in _MINMAX:
        src = src.replace(old, new)
    return _HELPER.sub(r"static inline \1 \2(", src) if static else src


def cpu_id() -> str:
    """Text identifying this CPU (model and feature flags), for the cache key."""
    try:
        info = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.machine() + platform.processor()
    keep = [ln for ln in info.splitlines() if ln.startswith(("model name", "flags"))][:2]
    return platform.machine() + "\n" + "\n".join(keep)


class NativeFunction:
    """Call a compiled CasADi function through ctypes with numpy buffers (no copies).

    CasADi's own Python call converts every output through a Python list, which costs
    as much as the simulation itself for large logs; this calls the generated C entry
    point directly. All inputs and outputs must be dense (checked).

    Each thread calling it gets its own argument and work buffers (a Dask worker may run
    several tasks of one process at once; ctypes releases the GIL during the call).

    Parameters
    ----------
    fn : the CasADi function that was compiled (for names and shapes)
    so_path : the shared library built from its generated code
    """

    def __init__(self, fn: ca.Function, so_path: Path) -> None:
        name = fn.name()
        for i in range(fn.n_in()):
            if not fn.sparsity_in(i).is_dense():
                raise RuntimeError(f"input {i} of {name} is sparse")
        for i in range(fn.n_out()):
            if not fn.sparsity_out(i).is_dense():
                raise RuntimeError(f"output {i} of {name} is sparse")
        self._open(so_path, name, [fn.size_in(i) for i in range(fn.n_in())],
                   [fn.size_out(i) for i in range(fn.n_out())])

    @classmethod
    def from_library(cls, so_path: Path, name: str, shapes_in: list[tuple[int, int]],
                     shapes_out: list[tuple[int, int]]) -> NativeFunction:
        """The function ``name`` of a library compiled before (by this process or
        another), with its dense inputs' and outputs' shapes, without the CasADi
        function (:mod:`pvtool.codegen.prebuilt`)."""
        self = cls.__new__(cls)
        self._open(so_path, name, list(shapes_in), list(shapes_out))
        return self

    def _open(self, so_path: Path, name: str, shapes_in: list[tuple[int, int]],
              shapes_out: list[tuple[int, int]]) -> None:
        self._lib = ctypes.CDLL(str(so_path))
        if self._lib[f"{name}_casadi_int_size"]() != 8:
            raise RuntimeError("unexpected casadi_int size in generated code")
        self._fn = self._lib[name]
        self._fn.restype = ctypes.c_int
        self.shapes_in = [tuple(s) for s in shapes_in]
        self.shapes_out = [tuple(s) for s in shapes_out]
        sz = [ctypes.c_longlong() for _ in range(4)]
        self._lib[f"{name}_work"](*[ctypes.byref(v) for v in sz])
        self._sizes = tuple(max(int(v.value), 1) for v in sz)
        self._local = threading.local()
        self.name = name

    def _buffers(self) -> tuple:
        """This thread's ``(arg, res, iw, w)`` buffers, made on its first call."""
        buf = getattr(self._local, "buf", None)
        if buf is None:
            n_arg, n_res, n_iw, n_w = self._sizes
            buf = ((ctypes.c_void_p * n_arg)(), (ctypes.c_void_p * n_res)(),
                   np.zeros(n_iw, dtype=np.int64), np.zeros(n_w))
            self._local.buf = buf
        return buf

    def __call__(self, *inputs: np.ndarray, out: dict[int, np.ndarray] | None = None
                 ) -> list[np.ndarray]:
        """Evaluate; inputs are broadcast like CasADi does for repeated columns.

        ``out`` maps output numbers to arrays to write them into (Fortran-contiguous, of
        the output's shape, float64), e.g. column blocks of a larger log; the others are
        allocated.
        """
        arg, res, iw, w = self._buffers()
        keep = []
        for i, (shape, x) in enumerate(zip(self.shapes_in, inputs, strict=True)):
            a = np.asarray(x, dtype=float)
            a = a.reshape(-1, 1) if a.ndim < 2 else a
            if a.shape != shape:
                a = np.broadcast_to(a, shape)
            a = np.asfortranarray(a)
            keep.append(a)
            arg[i] = a.ctypes.data
        outs = [np.empty(shape, order="F") for shape in self.shapes_out]
        for i, o in (out or {}).items():
            if o.shape != self.shapes_out[i] or o.dtype != np.float64 or \
                    not o.flags.f_contiguous:
                raise ValueError(f"output {i} of {self.name}: needs a Fortran-contiguous "
                                 f"float64 array of shape {self.shapes_out[i]}")
            outs[i] = o
        for i, o in enumerate(outs):
            res[i] = o.ctypes.data
        flag = self._fn(arg, res, iw.ctypes.data_as(ctypes.c_void_p),
                        w.ctypes.data_as(ctypes.c_void_p), 0)
        if flag:
            raise RuntimeError(f"{self.name} returned error flag {flag}")
        return outs


@dataclass(frozen=True)
class CompileInfo:
    """How a function was made ready: ``mode`` is compiled, cached or interpreted;
    ``seconds`` is the time spent generating and compiling (0 for cache hits)."""

    mode: str
    seconds: float
    path: Path | None


def find_compiler() -> str | None:
    """Path of the C compiler (``$CC``, gcc, cc) or None."""
    for cand in (os.environ.get("CC"), "gcc", "cc"):
        if cand and shutil.which(cand):
            return shutil.which(cand)
    return None


def compile_function(fn: ca.Function, *, use_compiler: bool = True,
                     static_helpers: bool = True, source: Callable[[], str] | None = None,
                     load: Callable[[Path], T] | None = None, key_parts: tuple[str, ...] = (),
                     fallback: str = "running the simulation uncompiled", opt: str = "-O2"
                     ) -> tuple[NativeFunction | T | ca.Function, CompileInfo]:
    """Return a compiled (or cached) equivalent of ``fn`` and how it was obtained.

    ``static_helpers=False`` keeps CasADi's auxiliary functions global, as CasADi
    generates them (:data:`_HELPER`; for benchmarks/bench_codegen.py's comparison).
    ``source`` makes the library's C code when it is not CasADi's code of ``fn`` alone
    (:func:`pvtool.sim.loop.loop_source`, :func:`pvtool.sim.floorcode.interval_source`),
    ``load`` loads the library (default :class:`NativeFunction`), ``key_parts`` go into
    the cache key, ``fallback`` names in the notices what happens without a library,
    ``opt`` is the optimisation level (:func:`compile_library`).

    The compiled equivalent is a :class:`NativeFunction` returning numpy arrays; without
    a compiler, or without any usable cache folder, it is ``fn`` itself (CasADi's
    virtual machine, returning DM), with a notice. The cache and its integrity rule are
    described in :mod:`pvtool.codegen.cache`: a damaged library is rebuilt with a notice, an
    unusable folder is replaced by a private temporary one with a notice.
    """
    cc = find_compiler() if use_compiler else None
    if cc is None:
        if use_compiler:
            log.warning("no C compiler found: %s (slower)", fallback)
        return fn, CompileInfo("interpreted", 0.0, None)
    if source is None:
        cg = ca.CodeGenerator(f"{fn.name()}.c", {"with_header": False})
        cg.add(fn)
        src = cg.dump()
    else:
        src = source()
    lib, info = compile_library(
        fn.name(), _inline_helpers(src, static_helpers), cc,
        load or (lambda path: NativeFunction(fn, path)), (ca.__version__, *key_parts),
        fallback=fallback, opt=opt)
    return (fn if lib is None else lib), info


def compile_library(name: str, src: str, cc: str, load: Callable[[Path], T],
                    key_parts: tuple[str, ...] = (),
                    fallback: str = "running the simulation uncompiled",
                    suffix: str = ".c", opt: str = "-O2") -> tuple[T | None, CompileInfo]:
    """Compile the source ``src`` (C; C++ with ``suffix=".cpp"`` and a C++ compiler)
    into a shared library with ``cc`` at optimisation level ``opt`` and :data:`CFLAGS`,
    cached, and ``load`` it (e.g. ctypes); None when it cannot be built or stored
    anywhere (then the caller takes its ``fallback``, named in the notice).

    The cache key is the SHA-256 of the source, the compiler and its flags,
    ``key_parts`` and the CPU; the cache's layout and integrity rule are in
    :mod:`pvtool.codegen.cache` (a damaged library is rebuilt with a notice, an unusable
    folder replaced by a private temporary one with a notice).
    """
    t0 = time.perf_counter()
    command = (cc, opt, *CFLAGS)
    key = hashlib.sha256(
        "\n".join([src, cc, " ".join(command[1:]), *key_parts, cpu_id()]).encode()
    ).hexdigest()[:24]
    store = open_store()
    if store is not None:
        so_path = store.library(name, key)
        why = check_entry(so_path)
        if why is None:
            try:
                return load(so_path), CompileInfo("cached", 0.0, so_path)
            except (OSError, AttributeError) as err:
                why = f"cannot be loaded ({err})"
        if why == "no integrity record":
            log.warning("compile cache: %s has no integrity record (an older pvtool's?); "
                        "rebuilding it", so_path)
        elif why != "missing":
            log.warning("compile cache: %s is damaged (%s); rebuilding it", so_path, why)
    while store is not None:
        try:
            build = store.build_dir()
        except OSError as err:
            if store.private:
                log.warning("private compile cache %s is not writable (%s): %s (slower)",
                            store.folder, err.strerror or err, fallback)
                break
            store = fallback_store(store.folder, f"is not writable ({err.strerror or err})")
            continue
        try:
            return _build(_Source(name + suffix, src, command, key), load, store, build, t0,
                          fallback)
        finally:
            shutil.rmtree(build, ignore_errors=True)
    return None, CompileInfo("interpreted", time.perf_counter() - t0, None)


@dataclass(frozen=True)
class _Source:
    """What :func:`_build` compiles: the source file's name and text, the compiler
    command (the compiler and its flags) and the cache key."""

    file: str
    text: str
    command: tuple[str, ...]
    key: str


def _build(source: _Source, load: Callable[[Path], T], store: Store, build: Path,
           t0: float, fallback: str) -> tuple[T | None, CompileInfo]:
    """Compile ``source`` in the build folder ``build`` of ``store`` and move the
    library to its final name (loaded from the build folder when that fails, e.g. a
    full disk)."""
    c_name, src, command, key = source.file, source.text, source.command, source.key
    name = Path(c_name).stem
    try:
        (build / c_name).write_text(src)
    except OSError as err:
        log.warning("compile cache %s: cannot write the C file (%s); %s",
                    store.folder, err.strerror or err, fallback)
        return None, CompileInfo("interpreted", time.perf_counter() - t0, None)
    # Relative names: the library's bytes do not depend on the build folder's name.
    code, err_text = run_compiler([*command, "-o", "out.so", c_name, "-lm"], build)
    if code != 0:
        log.warning("C compiler failed (%s); %s", err_text.strip()[:200], fallback)
        return None, CompileInfo("interpreted", time.perf_counter() - t0, None)
    so_path = store.library(name, key)
    try:
        store.commit(build / "out.so", so_path)
    except OSError as err:
        log.warning("compile cache %s: cannot store the library (%s); using it uncached",
                    store.folder, err.strerror or err)
        compiled = load(build / "out.so")
        return compiled, CompileInfo("compiled", time.perf_counter() - t0, None)
    compiled = load(so_path)
    return compiled, CompileInfo("compiled", time.perf_counter() - t0, so_path)
