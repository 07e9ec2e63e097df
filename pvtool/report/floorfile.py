"""floor.json files as ``pvtool report --floor`` reads them (written by ``pvtool floor``,
:mod:`pvtool.commands.floor`): checked, with the notices about floors a report cannot use
as they are. The table they make is :mod:`pvtool.report.floors`."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path

from pvtool.errors import InputError

#: The floor.json layout this reads (:data:`pvtool.commands.floor.FLOOR_FORMAT`).
FLOOR_FORMAT = 1


@dataclass(frozen=True)
class FloorRecord:
    """A floor.json as the report reads it: the file and its sha256, the scenario key,
    the floor's supply energy re-simulated with the engine ``E_floor`` (J), whether that
    re-simulation tracks within the tolerance (``valid``), its largest tracking error
    (rad) and the tolerance (rad), IPOPT's status and iterations, and the model file the
    floor was computed for."""

    path: Path
    sha256: str
    scenario: str
    E_floor: float
    valid: bool
    max_error: float
    tolerance: float
    status: str
    iterations: int
    model: str


def _get(doc: dict, path: Path, key: str, kind: type | tuple[type, ...]):
    if key not in doc:
        raise InputError(f"{path}: key {key!r} missing (is this a floor.json of "
                         "pvtool floor?)")
    value = doc[key]
    if isinstance(value, bool) and kind is not bool or not isinstance(value, kind):
        what = kind.__name__ if isinstance(kind, type) else "number"
        raise InputError(f"{path}: key {key!r} has {value!r}, not a {what}")
    return value


def load_floor(path: Path) -> FloorRecord:
    """Read and check a floor.json (``InputError`` naming the file and key)."""
    path = Path(path)
    try:
        data = path.read_bytes()
        doc = json.loads(data)
    except OSError as err:
        raise InputError(f"{path}: cannot read the floor file ({err.strerror or err})") from err
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise InputError(f"{path}: not a JSON floor file ({err})") from err
    if not isinstance(doc, dict):
        raise InputError(f"{path}: not a floor file (a JSON object expected)")
    fmt = _get(doc, path, "format", int)
    if fmt != FLOOR_FORMAT:
        raise InputError(f"{path}: floor format {fmt}; this pvtool reads {FLOOR_FORMAT}")
    number = (int, float)
    E = float(_get(doc, path, "E_resim", number))
    settings = _get(doc, path, "settings", dict)
    if not isinstance(settings.get("tolerance"), number):
        raise InputError(f"{path}: key 'settings.tolerance' missing or not a number")
    return FloorRecord(path=path, sha256=hashlib.sha256(data).hexdigest(),
                       scenario=str(_get(doc, path, "scenario", str)), E_floor=E,
                       valid=bool(_get(doc, path, "valid", bool)),
                       max_error=float(_get(doc, path, "max_error_resim", number)),
                       tolerance=float(settings["tolerance"]),
                       status=str(_get(doc, path, "status", str)),
                       iterations=int(_get(doc, path, "iterations", int)),
                       model=str(_get(doc, path, "model", str)))


def usable_floors(floors: tuple[FloorRecord, ...], scenario_keys: Collection[str],
                  model_path: str, model_sha256: str
                  ) -> tuple[tuple[FloorRecord, ...], tuple[str, ...]]:
    """The floors a report of a matrix (its scenario keys, its model file and that file's
    sha256) can show, and a notice for each other one: a scenario the matrix does not
    have, or a floor computed for another model file (another plant)."""
    keep, notices = [], []
    for f in floors:
        model = Path(f.model)
        sha = hashlib.sha256(model.read_bytes()).hexdigest() if model.is_file() else None
        if f.scenario not in scenario_keys:
            notices.append(f"{f.path}: scenario {f.scenario!r} is not in the run matrix; "
                           "its floor is not shown")
        elif sha != model_sha256:
            notices.append(f"{f.path}: computed for the model {f.model}, not the run "
                           f"matrix's ({model_path}); its floor is not shown")
        else:
            keep.append(f)
    return tuple(keep), tuple(notices)
