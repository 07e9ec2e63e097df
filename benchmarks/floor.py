"""The energy floor of moves (pvtool.sim.floor): for each scenario, the floor's supply
energy (re-simulated with the engine), its tracking error, IPOPT's status, and the
matrix controllers' supply energy on the same move as % above the floor.

Usage: python benchmarks/floor.py [--trajectory fast] [--payload 25] [--max-iter 300]
       [--starts warm,regeneration] [--short] [--uncompiled]

``--short``: the short move of tests/sim/test_floor.py instead of ``--trajectory``;
``--uncompiled``: the NLP in CasADi's virtual machine instead of the compiled interval
function (pvtool.sim.floorcode).
The last columns: seconds to build the problem (compile or cache load included), seconds
in IPOPT and seconds per IPOPT iteration.

Prints a Markdown table. Nothing is asserted (tests/sim/test_floor.py checks a short
move); the numbers are the runs of this process. A full move is a large problem (the
fast move: 300 command intervals, 6000 RK4 steps): expect minutes per warm start.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    from pvtool.control.registry import matrix_controllers
    from pvtool.control.trajectory import TrajectorySpec, get_trajectory
    from pvtool.model.rigfile import load_rig
    from pvtool.sim.floor import FloorSettings
    from pvtool.sim.metrics import run_metrics
    from pvtool.sim.scenario import Scenario, run_scenario

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trajectory", action="append", help="preset or TOML (repeatable)")
    ap.add_argument("--payload", action="append", type=float, help="kg (repeatable)")
    ap.add_argument("--max-iter", type=int, default=300)
    ap.add_argument("--starts", default="warm,regeneration")
    ap.add_argument("--short", action="store_true", help="the test's 1.2 s move")
    ap.add_argument("--uncompiled", action="store_true")
    args = ap.parse_args(argv)
    rig = load_rig(ROOT / "data" / "rig.toml")
    settings = FloorSettings(max_iter=args.max_iter, starts=tuple(args.starts.split(",")),
                             compiled=not args.uncompiled)
    # the move of tests/sim/test_floor.py (MOVE there)
    short = TrajectorySpec(name="short", q0=-0.2, dq=0.04, vmax=0.3, amax=1.5, jmax=20.0,
                           t_up=0.1, t_down=0.6, t_end=1.2)
    moves = [short] if args.short else [get_trajectory(t) for t in args.trajectory or ["fast"]]
    print("| scenario | floor (J) | tracking (mrad), valid | IPOPT | start | "
          + " | ".join(f"{c} (J, % above)" for c in matrix_controllers())
          + " | time (s) | build (s) | IPOPT (s) | s per iteration |")
    print("|---|---|---|---|---|" + "---|" * len(matrix_controllers()) + "---|---|---|---|")
    for traj in moves:
        for mL in args.payload or [25.0]:
            sc = Scenario(model=rig, trajectory=traj, payload=mL)
            t0 = time.perf_counter()
            res, built = _solve(sc, settings)
            wall = time.perf_counter() - t0
            cells = []
            for name in matrix_controllers():
                run = run_scenario(Scenario(model=rig, trajectory=sc.trajectory,
                                            payload=mL, controller=name))
                E = run_metrics(run.frame).E_supply
                cells.append(f"{E:.0f}, {(E / res.E_resim - 1) * 100:+.0f} %")
            valid = "yes" if res.max_error_resim <= settings.tolerance else "NO (not a floor)"
            print(f"| {sc.key} | {res.E_resim:.0f} | {res.max_error_resim * 1e3:.3f}, {valid} | "
                  f"{res.status}, {res.iterations} it | {res.start} | "
                  + " | ".join(cells) + f" | {wall:.0f} | {built:.1f} | {res.wall_time:.1f} | "
                  f"{res.wall_time / max(res.iterations, 1):.3f} |", flush=True)
    return 0


def _solve(sc, settings):
    """solve_floor, and the seconds spent building the problem (nlpsol, with the
    compilation or the cache load of the interval function), timed around it."""
    from pvtool.sim import floor

    built = []
    build = floor._build_problem

    def timed(*a, **k):
        t0 = time.perf_counter()
        try:
            return build(*a, **k)
        finally:
            built.append(time.perf_counter() - t0)

    floor._build_problem = timed
    try:
        return floor.solve_floor(sc, settings), sum(built)
    finally:
        floor._build_problem = build


if __name__ == "__main__":
    raise SystemExit(main())
