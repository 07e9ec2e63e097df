"""The floor.json files ``pvtool floor`` writes (:func:`pvtool.commands.floor.floor_document`),
read and checked for ``pvtool report --floor`` (the table: :mod:`pvtool.report.floors`)."""

from __future__ import annotations

from collections.abc import Collection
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
    largest tracking error; ``status`` and ``iterations`` how IPOPT ended;
    ``model_sha256`` the sha256 of the model file it was computed for (None in files
    written before pvtool recorded it).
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
    model_sha256: str | None = None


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
        status=key(path, doc, "status", str), iterations=key(path, doc, "iterations", int),
        model_sha256=key(path, doc, "model_sha256", str) if "model_sha256" in doc else None)


def shown_floors(floors: tuple[FloorFile, ...], scenario_keys: Collection[str],
                 model_sha256: str) -> tuple[tuple[FloorFile, ...], tuple[str, ...]]:
    """The floors a report of a run folder (its scenario keys and the sha256 of its
    model file) shows, and a notice for each other one: a scenario not in the folder, a
    floor computed for another model file (another plant); also a notice for a floor
    shown whose model was not recorded."""
    shown, notices = [], []
    for f in floors:
        if f.scenario not in scenario_keys:
            notices.append(f"{f.path.name}: scenario {f.scenario!r} is not in the run "
                           "folder; floor not shown")
        elif f.model_sha256 is not None and f.model_sha256 != model_sha256:
            notices.append(f"{f.path.name}: computed for another model file than the run "
                           "folder's (sha256 differs); floor not shown")
        else:
            shown.append(f)
            if f.model_sha256 is None:
                notices.append(f"{f.path.name}: its model file is not recorded; check it "
                               "is the run folder's")
    return tuple(shown), tuple(notices)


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
