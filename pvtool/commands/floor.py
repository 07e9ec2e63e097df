"""``pvtool floor``: the energy floor of one move (:mod:`pvtool.sim.floor`) to a JSON file:
the least supply energy IPOPT finds for a command schedule of the programmable valve that
tracks the move within 1 mrad, its re-simulation with the engine, and how much more the
warm-start controller (``offside``) uses."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from pvtool import __version__
from pvtool.commands import Output
from pvtool.control.trajectory import get_trajectory
from pvtool.errors import InputError
from pvtool.fileio import check_outputs, file_sha256, write_text_atomic
from pvtool.model.rigfile import load_rig
from pvtool.sim.floor import (
    FLOOR_FORMAT,
    START_NAMES,
    FloorResult,
    FloorSettings,
    solve_floor,
)
from pvtool.sim.scenario import Scenario
from pvtool.sim.schedule import parse_schedule

#: ``--out -``: floor.json to standard output.
STDOUT = Path("-")


@dataclass(frozen=True)
class FloorOptions:
    """Inputs of ``pvtool floor``: the rig (model and plant), the output JSON, the
    trajectory preset or TOML, the payload (kg), the warm-start controller, IPOPT's
    iteration limit, the warm starts (comma separated, :data:`START_NAMES`) and whether
    to replace the output."""

    model: Path
    out: Path
    trajectory: str = "slow"
    payload: str = "0"
    controller: str = "offside"
    max_iter: int = 300
    starts: str = ",".join(START_NAMES)
    force: bool = False


def floor_document(sc: Scenario, res: FloorResult, settings: FloorSettings,
                   model: Path) -> dict[str, Any]:
    """The content of floor.json (SI units: J, rad, s, V)."""
    return {
        "format": FLOOR_FORMAT, "pvtool": __version__, "model": str(model),
        "model_sha256": file_sha256(model),
        "scenario": sc.key, "warm_start_controller": sc.controller,
        "settings": asdict(settings),
        "E_floor": res.E_floor, "E_resim": res.E_resim, "E_warm": res.E_warm,
        "warm_above_floor": res.E_warm / res.E_resim - 1.0,
        "valid": res.max_error_resim <= settings.tolerance,
        "start": res.start, "status": res.status, "success": res.success,
        "iterations": res.iterations, "max_error_nodes": res.max_error_nodes,
        "max_error_resim": res.max_error_resim, "wall_time": res.wall_time,
        "phases": [ph.to_dict() for ph in res.phases],
        "schedule": {"t": list(res.schedule.t),
                     "commands": [list(c) for c in res.schedule.commands]},
    }


def run_floor(opts: FloorOptions) -> Output:
    """Solve the floor of ``opts``'s move, write floor.json; return the text to print."""
    payload = parse_schedule(opts.payload, "--payload", "step", unit="kg", nonnegative=True)
    starts = tuple(s.strip() for s in opts.starts.split(",") if s.strip())
    bad = [s for s in starts if s not in START_NAMES]
    if bad or not starts:
        raise InputError(f"--starts {opts.starts}: use one or more of "
                         f"{', '.join(START_NAMES)}")
    if opts.max_iter < 1:
        raise InputError(f"--max-iter {opts.max_iter}: must be at least 1")
    to_stdout = opts.out == STDOUT
    if not to_stdout:
        check_outputs([opts.out], [opts.model], opts.force)
    sc = Scenario(model=load_rig(opts.model), trajectory=get_trajectory(opts.trajectory),
                  payload=payload, controller=opts.controller, supply="constant")
    settings = FloorSettings(max_iter=opts.max_iter, starts=starts)
    res = solve_floor(sc, settings)
    doc = floor_document(sc, res, settings, opts.model)
    text = json.dumps(doc, indent=1) + "\n"
    if not to_stdout:
        write_text_atomic(opts.out, text, force=opts.force)
    valid = res.max_error_resim <= settings.tolerance
    what = "floor" if valid else "no valid floor (the schedule does not track), best"
    out = Output([f"{sc.key}: {what} {res.E_resim:.1f} J (re-simulated; {res.E_floor:.1f} J "
                  f"in the problem), {sc.controller} {res.E_warm:.1f} J = "
                  f"{doc['warm_above_floor'] * 100:.1f} % above it; tracking "
                  f"{res.max_error_resim * 1e3:.3f} mrad; IPOPT {res.status} after "
                  f"{res.iterations} iterations ({res.start} start)"],
                 data=text if to_stdout else None)
    if not valid:
        out.notices.append(f"the schedule tracks within {res.max_error_resim * 1e3:.3f} mrad,"
                           f" not {settings.tolerance * 1e3:.1f} mrad: raise --max-iter")
    return out
