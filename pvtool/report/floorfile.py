"""The floor.json files ``pvtool floor`` writes (:func:`pvtool.commands.floor.floor_document`),
read and checked for ``pvtool report --floor`` (the table: :mod:`pvtool.report.floors`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pvtool.errors import InputError
from pvtool.jsondoc import key, read_json
from pvtool.sim.floor import FLOOR_FORMAT


@dataclass(frozen=True)
class FloorFile:
    """One floor.json as the report reads it (SI units: J, rad).

    ``scenario`` the scenario key; ``E_resim`` the floor (re-simulated supply energy);
    ``valid`` whether that run tracks within ``tolerance``; ``max_error_resim`` its
    largest tracking error; ``status`` and ``iterations`` how IPOPT ended.
    """

    path: Path
    sha256: str
    scenario: str
    E_resim: float
    valid: bool
    tolerance: float
    max_error_resim: float
    status: str
    iterations: int


def read_floor(path: Path) -> FloorFile:
    """Read and check one floor.json."""
    doc, sha = read_json(path)
    fmt = key(path, doc, "format", int)
    if fmt != FLOOR_FORMAT:
        raise InputError(f"{path}: floor.json format {fmt}, this pvtool reads {FLOOR_FORMAT}")
    settings = key(path, doc, "settings", dict)
    return FloorFile(
        path=path, sha256=sha, scenario=key(path, doc, "scenario", str),
        E_resim=key(path, doc, "E_resim", float), valid=key(path, doc, "valid", bool),
        tolerance=key(path, settings, "tolerance", float, "settings"),
        max_error_resim=key(path, doc, "max_error_resim", float),
        status=key(path, doc, "status", str), iterations=key(path, doc, "iterations", int))


def load_floors(paths: tuple[Path, ...]) -> tuple[FloorFile, ...]:
    """The floor files of ``paths`` (each a floor.json or a folder of them, ``*.json``);
    one floor per scenario."""
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(p.glob("*.json"))
            if not found:
                raise InputError(f"--floor {p}: folder holds no .json file")
            files += found
        elif p.is_file():
            files.append(p)
        else:
            raise InputError(f"--floor {p}: not found")
    floors = tuple(read_floor(f) for f in files)
    seen: dict[str, Path] = {}
    for f in floors:
        if f.scenario in seen:
            raise InputError(f"{f.path}: a second floor of scenario {f.scenario!r} "
                             f"(the first: {seen[f.scenario]})")
        seen[f.scenario] = f.path
    return floors
