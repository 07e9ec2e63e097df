"""A sweep's size, planned before anything is allocated: its runs, result columns and
tasks from the spec alone (:func:`sweep_size`), the memory and disk they take, and the
refusal of a sweep that cannot fit (:func:`check_size`).

The results of every run are held in memory until the end (the run plans, the chunks'
rows, the results table) and written to ``results.csv``, ``results.parquet`` and the
chunk files; both grow with runs x columns. The figures per cell are measured, rounded
up (:data:`MEMORY_BYTES_PER_CELL`, :data:`DISK_BYTES_PER_CELL`). A sweep may take
:data:`MEMORY_FRACTION` of the physical memory (or of the address-space limit, if lower)
and the free space of its folder's file system; a larger one is exit 2 with the figures
and the most samples that fit, before the design is drawn.
"""

from __future__ import annotations

import math
import os
import resource
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pvtool.errors import InputError
from pvtool.sweep.run import METRICS, TEXT_METRICS
from pvtool.sweep.spec import SweepSpec

#: Result columns besides the parameters and the metrics: run, set, block, point,
#: scenario, trajectory, controller, supply, payload_schedule, disturbance_schedule,
#: status, reason (:mod:`pvtool.sweep.results`).
FIXED_COLUMNS = 12
#: Peak memory per result cell (runs x columns), bytes: 102-109 measured for the
#: robustness spec at 40 000 and 160 000 runs (plans, rows, records, table, CSV text).
MEMORY_BYTES_PER_CELL = 128
#: Disk per result cell, bytes: results.csv 12, results.parquet 3 and the chunk files 10,
#: measured on the acceptance sweep (11 264 runs x 38 columns).
DISK_BYTES_PER_CELL = 32
#: Disk per chunk file beyond its cells: a file system block.
DISK_BYTES_PER_CHUNK = 4096
#: Memory per bootstrap resample and base point of the Sobol intervals, bytes (the
#: resampled indices and the statistic's copies).
BOOTSTRAP_BYTES = 16
#: Share of the physical memory (or of the address-space limit) a sweep may take.
MEMORY_FRACTION = 0.5


@dataclass(frozen=True)
class SweepSize:
    """What a sweep holds: parameter sets, runs, result columns and tasks, and its
    estimated peak memory and disk use in bytes."""

    sets: int
    runs: int
    columns: int
    tasks: int
    memory: int
    disk: int


#: Whether a sweep of a size fits (:func:`most_samples`).
Fits = Callable[[SweepSize], bool]


def n_sets(spec: SweepSpec, samples: int | None = None) -> int:
    """Parameter sets of ``spec`` (with ``samples`` instead of its own): ``samples`` x
    (d + 2) for the Sobol design, ``samples`` otherwise."""
    n = spec.samples if samples is None else samples
    return n * (len(spec.sampled) + 2) if spec.design == "sobol" else n


def sweep_size(spec: SweepSpec, samples: int | None = None) -> SweepSize:
    """The size of ``spec``'s sweep (with ``samples`` instead of its own), from the spec
    alone: nothing is drawn."""
    n = spec.samples if samples is None else samples
    sets = n_sets(spec, n)
    groups = sum(len(sc.controllers) for sc in spec.scenarios)
    runs = sets * groups
    columns = FIXED_COLUMNS + len(spec.parameters) + len(METRICS) + len(TEXT_METRICS)
    tasks = groups * math.ceil(sets / spec.chunk)
    memory = runs * columns * MEMORY_BYTES_PER_CELL
    if spec.design == "sobol":
        memory += spec.bootstrap * n * BOOTSTRAP_BYTES
    disk = runs * columns * DISK_BYTES_PER_CELL + tasks * DISK_BYTES_PER_CHUNK
    return SweepSize(sets, runs, columns, tasks, memory, disk)


def physical_memory() -> int:
    """This machine's physical memory, bytes."""
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def memory_budget() -> tuple[int, str]:
    """The memory a sweep may take (bytes) and what it is a share of, in words."""
    phys = physical_memory()
    limit = resource.getrlimit(resource.RLIMIT_AS)[0]
    if limit != resource.RLIM_INFINITY and limit < phys:
        return int(limit * MEMORY_FRACTION), f"the address-space limit {size_text(limit)}"
    return int(phys * MEMORY_FRACTION), f"this machine's {size_text(phys)}"


def size_text(n: float) -> str:
    """A byte count in GB, MB or kB (3 digits)."""
    for unit, size in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n:.0f} bytes"


def most_samples(spec: SweepSpec, fits: Fits) -> int:
    """The most samples for which ``fits(size)`` holds (a power of 2 for the Sobol
    design), 0 when none does."""
    lo, hi = 0, max(spec.samples, 1)
    while fits(sweep_size(spec, hi)):
        lo, hi = hi, hi * 2
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if fits(sweep_size(spec, mid)) else (lo, mid)
    if spec.design == "sobol" and lo:
        lo = 1 << (lo.bit_length() - 1)
    return lo


def _fix(spec: SweepSpec, samples_key: str, fits: Fits) -> str:
    if spec.design == "corners":
        return "use fewer scenarios or controllers"
    n = most_samples(spec, fits)
    return (f"give {samples_key} {n} or fewer" if n else
            "use fewer scenarios or controllers")


def _chunks_written(out: Path) -> int:
    folder = Path(out) / "chunks"
    return sum(1 for _ in folder.glob("chunk_*.json")) if folder.is_dir() else 0


def _free_disk(out: Path) -> int:
    """Free bytes on the file system where ``out`` is (or would be made)."""
    path = Path(out).absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return shutil.disk_usage(path).free


def check_size(spec: SweepSpec, out: Path, samples_key: str = "sweep.samples",
               resume: bool = False) -> SweepSize:
    """The size of ``spec``'s sweep into ``out``; ``InputError`` naming the spec (memory)
    or the folder (disk), the figures and the fix when it does not fit. ``samples_key``
    is where the sample count came from (``--samples`` or ``sweep.samples``); with
    ``resume`` the chunk files already in ``out`` are not counted again."""
    size = sweep_size(spec)
    budget, of = memory_budget()
    what = f"{size.runs} runs x {size.columns} result columns"
    key = f"{samples_key} {spec.samples}" if samples_key.startswith("--") else \
        f"{samples_key} = {spec.samples}"
    if size.memory > budget:
        fix = _fix(spec, samples_key, lambda s: s.memory <= budget)
        raise InputError(f"{spec.source}: {key}: {what} need about "
                         f"{size_text(size.memory)} of memory, more than the "
                         f"{size_text(budget)} a sweep may take ({MEMORY_FRACTION:.0%} of "
                         f"{of}); {fix}")
    written = _chunks_written(out) if resume else 0
    need = size.disk - min(written, size.tasks) * (size.disk // max(size.tasks, 1))
    free = _free_disk(out)
    if need > free:
        fix = _fix(spec, samples_key, lambda s: s.disk <= free)
        raise InputError(f"{out}: {spec.source}'s {what} need about {size_text(need)} on "
                         f"disk (results.csv, results.parquet, chunks/), {size_text(free)} "
                         f"free there; free some space or {fix}")
    return size
