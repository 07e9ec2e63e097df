"""The read side of the identified model file (:mod:`pvtool.identify.modelfile`): its
``[identification]`` table as typed records, for the commands that hand a model on
(``pvtool export``).

:func:`load_identified_model` returns the :class:`~pvtool.model.params.Rig` of the model
and a :class:`ModelUncertainty`: per estimate whether it was identified, its standard
error (``None`` where the file has ``nan``: not estimated) and its status. A field added
to these records (e.g. a confidence interval written by the model file) is read under its
own name, and the exports write every field of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from pvtool.errors import InputError
from pvtool.model.params import VALVE_NAMES, Rig
from pvtool.model.rigfile import rig_from_dict
from pvtool.tomlfile import read_toml


@dataclass(frozen=True)
class ValveUncertainty:
    """One valve of ``[identification.valves.vN]``: identified or nominal, the deadband's
    standard error (V) and status, per knot whether identified, its standard error
    (m^3/s/sqrt(Pa)), its status (``""`` where not identified) and its usable samples."""

    identified: bool
    deadband_identified: bool
    deadband_stderr: float | None
    deadband_status: str
    knot_identified: tuple[bool, ...]
    K_stderr: tuple[float | None, ...]
    K_status: tuple[str, ...]
    knot_samples: tuple[int, ...]


@dataclass(frozen=True)
class ModelUncertainty:
    """``[identification]`` of a model file: the bulk modulus' (Pa) and each valve's."""

    beta_identified: bool
    beta_stderr: float | None
    beta_status: str
    valves: tuple[ValveUncertainty, ...]


def _value(src: str, key: str, kind: str, x: Any) -> Any:
    """``x`` as the field type ``kind`` (the annotation text); nan -> None."""
    if kind.startswith("tuple["):
        if not isinstance(x, list):
            raise InputError(f"{src}: {key} must be a list")
        inner = kind[len("tuple["):-len(", ...]")]
        return tuple(_value(src, f"{key}[{i}]", inner, v) for i, v in enumerate(x))
    ok = {"bool": isinstance(x, bool), "str": isinstance(x, str),
          "int": isinstance(x, int) and not isinstance(x, bool),
          "float | None": isinstance(x, int | float) and not isinstance(x, bool)}[kind]
    if not ok:
        raise InputError(f"{src}: {key} must be {kind.replace(' | None', '')}, got {x!r}")
    if kind == "float | None":
        return None if math.isnan(x) else float(x)
    return x


def _record(cls: type, table: Any, src: str, prefix: str, skip: tuple[str, ...] = ()
            ) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise InputError(f"{src}: [{prefix}] must be a table")
    out = {}
    for f in fields(cls):
        if f.name in skip:
            continue
        if f.name not in table:
            raise InputError(f"{src}: missing key {prefix}.{f.name}")
        out[f.name] = _value(src, f"{prefix}.{f.name}", str(f.type), table[f.name])
    return out


def load_identified_model(path: str | Path) -> tuple[Rig, ModelUncertainty]:
    """The rig and the ``[identification]`` table of a model file written by ``pvtool
    identify``.

    Raises
    ------
    InputError
        One line naming the file and the key: not a model file (no ``[identification]``,
        e.g. a nominal rig), a missing key, a wrong type.
    """
    src = str(path)
    doc = read_toml(path)
    rig = rig_from_dict(doc, src)
    ident = doc.get("identification")
    if not isinstance(ident, dict):
        raise InputError(f"{src}: no [identification] table: not a model written by "
                         "pvtool identify")
    head = _record(ModelUncertainty, ident, src, "identification", skip=("valves",))
    vdoc = ident.get("valves")
    if not isinstance(vdoc, dict):
        raise InputError(f"{src}: missing table [identification.valves]")
    valves = []
    for name in VALVE_NAMES:
        table = vdoc.get(name)
        if table is None:
            raise InputError(f"{src}: missing table [identification.valves.{name}]")
        valves.append(ValveUncertainty(**_record(
            ValveUncertainty, table, src, f"identification.valves.{name}")))
    return rig, ModelUncertainty(**head, valves=tuple(valves))
