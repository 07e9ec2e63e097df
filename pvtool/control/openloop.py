"""Open-loop command schedules: piecewise-constant valve commands from a file.

CSV: columns ``t, v1..v5`` (programmable valve) or ``t, u`` (conventional valve), in s
and V; each row's commands hold from its ``t`` until the next row. TOML: a list of
tables ``[[step]]`` with ``t`` and ``v = [v1, .., v5]`` (or ``u``). The schedule does not
command the pump: its pump pressure command is 0 (the purely hydraulic load sense).
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pvtool.control.base import Controller
from pvtool.errors import InputError
from pvtool.fileio import TABLE_LIMIT, read_input
from pvtool.tomlfile import read_toml


@dataclass(frozen=True)
class CommandSchedule:
    """Piecewise-constant commands: ``t`` (s, increasing) and ``commands[k]`` (V) held
    from ``t[k]`` on; before ``t[0]`` the first row holds."""

    t: tuple[float, ...]
    commands: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        if not self.t or len(self.t) != len(self.commands):
            raise InputError("command schedule: needs one command row per time")
        if any(b <= a for a, b in zip(self.t, self.t[1:], strict=False)):
            raise InputError("command schedule: t must be strictly increasing")

    @property
    def n_u(self) -> int:
        """Number of commands per row."""
        return len(self.commands[0])

    def sample(self, t: np.ndarray) -> np.ndarray:
        """Commands (n_u, len(t)) in V held at times ``t`` (s)."""
        idx = np.searchsorted(np.asarray(self.t), t, side="right") - 1
        idx = np.clip(idx, 0, len(self.t) - 1)
        return np.asarray(self.commands, dtype=float)[idx].T


def load_schedule(path: str | Path, n_u: int = 5) -> CommandSchedule:
    """Read a command schedule from CSV or TOML (see module docstring)."""
    path = Path(path)
    names = ["u"] if n_u == 1 else [f"v{i}" for i in range(1, 6)]
    if path.suffix == ".toml":
        steps = read_toml(path).get("step")
        if not isinstance(steps, list) or not steps:
            raise InputError(f"{path}: expected [[step]] tables with t and v")
        key = "u" if n_u == 1 else "v"
        ts, rows = [], []
        for i, st in enumerate(steps):
            if "t" not in st or key not in st:
                raise InputError(f"{path}: step {i + 1} needs keys t and {key}")
            row = [st[key]] if n_u == 1 else list(st[key])
            if len(row) != n_u:
                raise InputError(f"{path}: step {i + 1}: {key} needs {n_u} values")
            ts.append(float(st["t"]))
            rows.append(tuple(float(v) for v in row))
        return CommandSchedule(tuple(ts), tuple(rows))
    raw = read_input(path, "CSV", TABLE_LIMIT)  # a regular file, bounded
    try:
        df = pd.read_csv(io.BytesIO(raw), comment="#")
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise InputError(f"{path}: not a readable CSV ({str(err).splitlines()[0]})") from None
    for col in ["t", *names]:
        if col not in df.columns:
            raise InputError(f"{path}: missing column {col}")
    data = df[["t", *names]].apply(pd.to_numeric, errors="coerce")
    if data.isna().any().any():
        row = int(np.argmax(data.isna().any(axis=1).to_numpy())) + 1
        raise InputError(f"{path}: non-numeric value in data row {row}")
    try:
        return CommandSchedule(tuple(data["t"]), tuple(map(tuple, data[names].to_numpy())))
    except InputError as err:
        raise InputError(f"{path}: {err}") from None


@dataclass(frozen=True)
class NoParams:
    """An empty parameter set."""


class OpenLoopController(Controller):
    """Applies a :class:`CommandSchedule` (zero-order hold per control period)."""

    name = "openloop"

    def __init__(self, schedule: CommandSchedule, plant_kind: str = "programmable") -> None:
        self.schedule = schedule
        self.plant_kind = plant_kind
        self.exo_names = tuple(["u"] if plant_kind == "conventional"
                               else [f"v{i}" for i in range(1, 6)])
        if schedule.n_u != len(self.exo_names):
            raise InputError(f"command schedule has {schedule.n_u} commands per row, the "
                             f"{plant_kind} plant needs {len(self.exo_names)}")

    @property
    def params(self) -> NoParams:
        return NoParams()

    def step(self, t, y, c, w, P):
        return [*(w[i] for i in range(len(self.exo_names))), 0.0 * t], [], {}

    def exogenous(self, t: np.ndarray) -> np.ndarray:
        return self.schedule.sample(t)

    def structure_key(self) -> str:
        return f"{super().structure_key()}:{self.plant_kind}"
