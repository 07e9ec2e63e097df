"""The energy floor of moves (pvtool.sim.floor): for each scenario, the floor's supply
energy (re-simulated with the engine), its tracking error, IPOPT's status, and the
matrix controllers' supply energy on the same move as % above the floor.

Usage: python benchmarks/floor.py [--trajectory fast] [--payload 25] [--max-iter 300]
       [--starts warm,regeneration]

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
    from pvtool.control.trajectory import get_trajectory
    from pvtool.model.rigfile import load_rig
    from pvtool.sim.floor import FloorSettings, solve_floor
    from pvtool.sim.metrics import run_metrics
    from pvtool.sim.scenario import Scenario, run_scenario

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trajectory", action="append", help="preset or TOML (repeatable)")
    ap.add_argument("--payload", action="append", type=float, help="kg (repeatable)")
    ap.add_argument("--max-iter", type=int, default=300)
    ap.add_argument("--starts", default="warm,regeneration")
    args = ap.parse_args(argv)
    rig = load_rig(ROOT / "data" / "rig.toml")
    settings = FloorSettings(max_iter=args.max_iter, starts=tuple(args.starts.split(",")))
    print("| scenario | floor (J) | tracking (mrad), valid | IPOPT | start | "
          + " | ".join(f"{c} (J, % above)" for c in matrix_controllers()) + " | time (s) |")
    print("|---|---|---|---|---|" + "---|" * len(matrix_controllers()) + "---|")
    for traj in args.trajectory or ["fast"]:
        for mL in args.payload or [25.0]:
            sc = Scenario(model=rig, trajectory=get_trajectory(traj), payload=mL)
            t0 = time.perf_counter()
            res = solve_floor(sc, settings)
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
                  + " | ".join(cells) + f" | {wall:.0f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
