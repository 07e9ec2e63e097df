"""``pvtool cache info`` and ``pvtool cache clear``: the compiled-engine cache
(:mod:`pvtool.codegen.cache`: layout and integrity rule)."""

from __future__ import annotations

from pathlib import Path

from pvtool.codegen.cache import clear, contents
from pvtool.commands import Output
from pvtool.errors import InputError


def run_cache_info(folder: Path | None = None) -> Output:
    """The cache folder, whether pvtool uses it, its libraries (size, integrity) and
    build folders."""
    c = contents(folder)
    lines = [f"cache folder: {c.folder}" + ("" if c.folder.exists() else " (not created yet)")]
    if c.unsafe:
        lines.append(f"not used: {c.unsafe}; pvtool compiles into a private temporary "
                     "cache instead")
    total = sum(sz for _, sz, _ in c.libraries)
    damaged = [(p, why) for p, _, why in c.libraries if why is not None]
    lines.append(f"libraries: {len(c.libraries)} ({total / 1e6:.1f} MB), "
                 f"{len(damaged)} failing the integrity check (rebuilt on next use)")
    lines += [f"  {p.name}: {why}" for p, why in damaged]
    stale = sum(1 for _, s in c.builds if s)
    lines.append(f"build folders: {len(c.builds)} ({stale} left by killed runs)")
    lines.append("integrity rule: a library NAME_KEY.so is loaded only when NAME_KEY.json "
                 "records its size and SHA-256, from a folder owned by you and not "
                 "writable by group or others")
    return Output(lines)


def run_cache_clear(folder: Path | None = None) -> Output:
    """Remove the cache's libraries and stale build folders (other files are kept).

    Raises
    ------
    InputError
        The folder is not owned by this user (nothing is removed then).
    """
    c = contents(folder)
    if c.unsafe and "owned by" in c.unsafe:
        raise InputError(f"{c.folder}: {c.unsafe}; not clearing it")
    n, size = clear(c.folder)
    return Output([f"removed {n} entries ({size / 1e6:.1f} MB) from {c.folder}"])
