"""The scenario the engine benchmarks time (imported by bench_codegen.py,
bench_columns.py and bench_scaling.py): command-line options, a fresh compile cache, the
scenario's parts."""

from __future__ import annotations

import argparse
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path


def parse_args(doc: str | None) -> argparse.Namespace:
    """``--controller``, ``--trajectory``, ``--payload`` (kg) and ``--repeat``; then a
    fresh compile cache for this process (``PVTOOL_CACHE_DIR``), so every build is timed
    from scratch."""
    ap = argparse.ArgumentParser(description=doc)
    ap.add_argument("--controller", default="offside")
    ap.add_argument("--trajectory", default="slow")
    ap.add_argument("--payload", type=float, default=0.0)
    ap.add_argument("--repeat", type=int, default=15)
    args = ap.parse_args()
    os.environ["PVTOOL_CACHE_DIR"] = tempfile.mkdtemp(prefix="pvtool-bench-cache-")
    return args


@dataclass(frozen=True)
class Case:
    """The benchmark's scenario, its controller and plant, the plant parameters and the
    initial state."""

    sc: object
    ctrl: object
    plant: object
    pp: object
    x0: object


def engine_case(args: argparse.Namespace) -> Case:
    """The scenario of ``args`` on the nominal rig of data/rig.toml."""
    from pvtool.control.trajectory import get_trajectory
    from pvtool.model.plant import PlantParams, make_plant
    from pvtool.model.rigfile import load_rig
    from pvtool.sim.scenario import Scenario, build_controller

    rig = load_rig(Path(__file__).resolve().parents[1] / "data" / "rig.toml")
    traj = get_trajectory(args.trajectory)
    sc = Scenario(model=rig, trajectory=traj, payload=args.payload,
                  controller=args.controller)
    ctrl = build_controller(sc)
    plant = make_plant(ctrl.plant_kind)
    pp = PlantParams(rig, mL=args.payload)
    return Case(sc, ctrl, plant, pp, plant.initial_state(traj.q0, pp))
