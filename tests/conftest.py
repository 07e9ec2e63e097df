"""Shared fixtures: the nominal rig of data/rig.toml, one gentle open-loop run of it, and
real small filesystems (tmpfs) for the fault tests."""

from __future__ import annotations

import subprocess
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pvtool.control.openloop import CommandSchedule, OpenLoopController
from pvtool.model.params import Rig
from pvtool.model.plant import PlantParams, make_plant
from pvtool.model.rigfile import load_rig
from pvtool.sim.engine import Engine

ROOT = Path(__file__).resolve().parents[1]
RIG_TOML = ROOT / "data" / "rig.toml"

#: A 2 s programmable-valve sequence (t in s, v1..v5 in V; deadbands are 2 V): hold,
#: raise on v2 + v5 (meter-in / meter-out), close in steps, hold, lower in regeneration
#: on v1 + v3 (head to tank and head to rod), hand the rod side over to v4 (supply to
#: rod), close in steps. Every valve opens; the pressures stay well above -1 bar.
GENTLE_STEPS = (
    (0.0, (0.0, 0.0, 0.0, 0.0, 0.0)),
    (0.1, (0.0, 3.2, 0.0, 0.0, 3.2)),
    (0.6, (0.0, 2.7, 0.0, 0.0, 2.7)),
    (0.7, (0.0, 2.3, 0.0, 0.0, 2.3)),
    (0.8, (0.0, 0.0, 0.0, 0.0, 0.0)),
    (1.0, (2.4, 0.0, 3.6, 0.0, 0.0)),
    (1.3, (2.3, 0.0, 2.6, 2.4, 0.0)),
    (1.4, (2.15, 0.0, 0.0, 2.2, 0.0)),
    (1.5, (0.0, 0.0, 0.0, 0.0, 0.0)),
)
GENTLE_Q0 = -0.2  # rad
GENTLE_T_END = 2.0  # s


def pytest_collection_modifyitems(config, items) -> None:
    """Groups for pytest-xdist's ``--dist loadgroup`` (pyproject's addopts): each test file
    runs on one worker, so its module fixtures are built once, and the report tests
    (tests/report, sharing one matrix and one report built per test run) all on one."""
    for item in items:
        rel = Path(item.path).resolve().relative_to(ROOT)
        group = "tests/report" if rel.parts[:2] == ("tests", "report") else rel.as_posix()
        item.add_marker(pytest.mark.xdist_group(group))


@dataclass(frozen=True)
class OpenLoopCase:
    """An engine, its start state and parameters, and the frame of its run."""

    engine: Engine
    x0: np.ndarray
    pp: PlantParams
    frame: pd.DataFrame


@pytest.fixture(scope="session")
def rig() -> Rig:
    """The nominal rig, loaded from data/rig.toml."""
    return load_rig(RIG_TOML)


@pytest.fixture(scope="session")
def gentle_schedule() -> CommandSchedule:
    """The programmable-valve command sequence :data:`GENTLE_STEPS`."""
    return CommandSchedule(tuple(t for t, _ in GENTLE_STEPS), tuple(v for _, v in GENTLE_STEPS))


@pytest.fixture(scope="session")
def gentle_run(rig: Rig, gentle_schedule: CommandSchedule) -> OpenLoopCase:
    """The gentle sequence on the nominal rig, no payload, from rest at q = -0.2 rad."""
    plant = make_plant("programmable")
    pp = PlantParams(rig, mL=0.0)
    engine = Engine(plant, OpenLoopController(gentle_schedule), pp)
    x0 = plant.initial_state(GENTLE_Q0, pp)
    return OpenLoopCase(engine, x0, pp, engine.run(x0, GENTLE_T_END, pp).frame)


@pytest.fixture
def tmpfs(tmp_path: Path) -> Iterator[Callable[[str, str], Path]]:
    """``tmpfs(name, options)``: a tmpfs with mount ``options`` on a fresh folder ``name``
    (pvtool's tests run as root), unmounted after the test. Not skipped when it cannot
    be mounted: the test fails and says why."""
    mounted: list[Path] = []

    def mount(name: str, options: str) -> Path:
        mnt = tmp_path / name
        mnt.mkdir()
        res = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(mnt)],
                             capture_output=True, text=True)
        if res.returncode != 0:
            pytest.fail(f"cannot mount a tmpfs ({options}): {res.stderr}")
        mounted.append(mnt)
        return mnt

    yield mount
    for mnt in mounted:
        subprocess.run(["umount", "-l", str(mnt)], check=False)
