"""Compiled engine libraries handed from one process to another without their graph.

An engine's chunk function is found in the compile cache by the SHA-256 of its generated
C code, so a process must build the CasADi graph and generate the code before it can
load even a cached library: about 0.6-0.9 s per structure, which every worker of a
sweep paid on its first task. The sweep's main process builds (or compiles) each
structure once anyway (:func:`pvtool.sweep.run.warm_engines`); it describes the library
it loaded (:class:`LibraryRef`) and the workers register those descriptions
(:func:`register`). An engine of a registered structure then loads the library directly
(:func:`load`), and builds its graph only if something asks for it
(:attr:`pvtool.sim.engine.Engine.functions`, e.g. the scipy reference).

A reference is used only when its library still passes the cache's integrity rule
(:func:`pvtool.codegen.cache.check_entry`) and was compiled for this CPU (the code is built
with ``-march=native``; a cache folder shared by machines of different CPUs must not hand
one's library to the other); otherwise the engine builds its graph and finds or compiles
its library as before. The structure key names the generated code's structure and
settings (:meth:`pvtool.sim.engine.Engine.structure_key`); the library's file name holds
the code's hash, so a reference made by the same pvtool names the same code.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pvtool.codegen.cache import check_entry
from pvtool.codegen.compile import CompileInfo, NativeFunction, cpu_id


@dataclass(frozen=True)
class LibraryRef:
    """A compiled chunk function: the engine's structure key, the library's path in the
    compile cache, the function's name, its inputs' and outputs' (dense) shapes and the
    CPU it was compiled for (:func:`~pvtool.codegen.compile.cpu_id`)."""

    key: str
    path: Path
    name: str
    shapes_in: tuple[tuple[int, int], ...]
    shapes_out: tuple[tuple[int, int], ...]
    cpu: str


#: References registered in this process, by structure key.
_REFS: dict[str, LibraryRef] = {}


def library_ref(key: str, fn: object, info: CompileInfo) -> LibraryRef | None:
    """The reference of a chunk function ``fn`` loaded as ``info`` says, for the
    structure ``key``; None when it is not a library in the cache (CasADi's virtual
    machine, or a library the cache could not store)."""
    if not isinstance(fn, NativeFunction) or info.path is None:
        return None
    return LibraryRef(key, Path(info.path), fn.name, tuple(fn.shapes_in),
                      tuple(fn.shapes_out), cpu_id())


def register(refs: tuple[LibraryRef, ...]) -> None:
    """Make ``refs`` known to the engines of this process (later ones replace earlier
    ones of the same key)."""
    for ref in refs:
        _REFS[ref.key] = ref


def load(key: str) -> tuple[NativeFunction, CompileInfo] | None:
    """The registered library of structure ``key``, loaded; None when none is
    registered, or it fails the integrity rule, or it was compiled for another CPU."""
    ref = _REFS.get(key)
    if ref is None or ref.cpu != cpu_id() or check_entry(ref.path) is not None:
        return None
    try:
        fn = NativeFunction.from_library(ref.path, ref.name, list(ref.shapes_in),
                                         list(ref.shapes_out))
    except (OSError, AttributeError):
        return None
    return fn, CompileInfo("cached", 0.0, ref.path)


def forget() -> None:
    """Drop this process's registered references (tests)."""
    _REFS.clear()
