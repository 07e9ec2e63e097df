"""The worst runs of a sweep, each with the plant file and the ``pvtool simulate``
command that reruns it on its own.

Per scenario and controller: the failed runs and the :data:`N_WORST` runs of largest
max |z1| (at most :data:`N_WORST` failed ones). Their plants are written as rig files
``DIR/worst/run_NNNNN.toml`` (the model with the run's parameters,
:func:`pvtool.sweep.plant.perturbed_plant`; floats written exactly), so the command
reproduces the run's numbers; ``DIR/worst.csv`` lists them with their commands.
"""

from __future__ import annotations

import shlex
from pathlib import Path

import pandas as pd

from pvtool.model.params import Rig
from pvtool.model.rigfile import rig_to_toml
from pvtool.sweep.plant import perturbed_plant
from pvtool.sweep.spec import SweepSpec

#: Runs kept per scenario and controller (worst ones, and failed ones).
N_WORST = 3
WORST_DIR = "worst"
#: Table of the worst runs' plant files and rerun commands: columns run, plant, command.
WORST_CSV = "worst.csv"


def worst_runs(frame: pd.DataFrame) -> pd.DataFrame:
    """The worst rows of each scenario and controller (module docstring), failed first,
    then by max |z1| descending."""
    parts = []
    for _, g in frame.groupby(["scenario", "controller"], sort=False):
        bad = g[g["status"] != "ok"].head(N_WORST)
        ok = g[g["status"] == "ok"].sort_values(["max_abs_z1", "run"],
                                                ascending=[False, True]).head(N_WORST)
        parts += [bad, ok]
    return pd.concat(parts) if parts else frame.head(0)


def plant_file(out: Path, run: int) -> Path:
    """The plant rig file of run ``run`` in the sweep folder ``out``."""
    return Path(out) / WORST_DIR / f"run_{run:05d}.toml"


def worst_plants(spec: SweepSpec, model: Rig, frame: pd.DataFrame) -> dict[int, str]:
    """Run number -> plant rig TOML text of each of :func:`worst_runs`."""
    names = [p.name for p in spec.parameters]
    out = {}
    for _, row in worst_runs(frame).iterrows():
        values = {k: float(row[k]) for k in names}
        head = f"# plant of run {int(row['run'])} of the sweep {spec.name!r}: the model with " \
               + ", ".join(f"{k} = {v!r}" for k, v in values.items())
        out[int(row["run"])] = head + "\n" + rig_to_toml(perturbed_plant(model, values))
    return out


def rerun_command(spec: SweepSpec, row: pd.Series, model_path: str, out: Path) -> str:
    """The ``pvtool simulate`` command that reruns the run of ``row`` on its own."""
    sc = spec.scenarios[int(row["scenario"])]
    payload = repr(float(row["payload"])) if "payload" in row and any(
        p.name == "payload" for p in spec.parameters) else sc.payload.text
    run = int(row["run"])
    args = ["pvtool", "simulate", "--model", model_path, "--plant",
            str(plant_file(out, run)), "--trajectory", sc.trajectory_ref,
            "--controller", str(row["controller"]), "--payload", payload]
    if any(v != 0.0 for v in sc.disturbance.values):
        args += ["--disturbance", sc.disturbance.text]
    if sc.supply:
        args += ["--supply", sc.supply]
    args += ["--out", f"run_{run:05d}.csv"]
    return shlex.join(args)
