"""Benchmark: the engine built for a sweep's columns (``Engine(columns=FRAME_COLUMNS)``:
only the plant signals and controller logs the metrics read are computed and logged)
against the full engine, on the same scenario from the same inputs, alternately, in one
process (both compiled first, into a fresh cache). Prints the best and median run time of
each (the chunks' compiled calls only, as ``SimRun.wall_time``), their ratio, the log rows
of each, and how far the two runs' plant states lie apart (they differ only by rounding:
gcc fuses multiply-adds differently in the smaller code). Nothing is asserted.

Usage: python benchmarks/bench_columns.py [--controller offside] [--trajectory slow]
                                          [--payload 0] [--repeat 15]
"""

from __future__ import annotations

import numpy as np
from engine_case import engine_case, parse_args


def main() -> None:
    args = parse_args(__doc__)

    from pvtool.sim.engine import Engine, SimConfig
    from pvtool.sim.metrics import FRAME_COLUMNS

    case = engine_case(args)
    sc, ctrl, plant, pp, x0 = case.sc, case.ctrl, case.plant, case.pp, case.x0
    traj = sc.trajectory
    engines = {"full": Engine(plant, ctrl, pp, SimConfig()),
               "sweep columns": Engine(plant, ctrl, pp, SimConfig(), FRAME_COLUMNS)}
    for eng in engines.values():
        if eng.prepare().mode not in ("compiled", "cached"):
            raise SystemExit("no compiled library: needs a C compiler")
    runs = {k: e.run(x0, traj.t_end, pp, schedule=sc.plant_schedule)
            for k, e in engines.items()}
    walls: dict[str, list[float]] = {k: [] for k in engines}
    for _ in range(args.repeat):
        for k, e in engines.items():
            walls[k].append(e.run(x0, traj.t_end, pp, schedule=sc.plant_schedule).wall_time)
    print(f"scenario {sc.label}: {traj.t_end:g} s simulated, best and median of "
          f"{args.repeat}, alternating")
    for k, e in engines.items():
        w = sorted(walls[k])
        rows = e.functions.chunk_fn.size1_out(2)
        print(f"{k:<14} {rows:3d} log rows   run {w[0] * 1e3:7.1f} ms best, "
              f"{w[len(w) // 2] * 1e3:7.1f} ms median   {traj.t_end / w[0]:5.0f}x real time")
    a, b = walls["full"], walls["sweep columns"]
    print(f"full / sweep columns: {min(a) / min(b):.2f}x (best), "
          f"{np.median(a) / np.median(b):.2f}x (median)")
    full, part = runs["full"].frame, runs["sweep columns"].columns
    worst = max(float(np.max(np.abs(part[k] - full[k].to_numpy())) /
                      max(float(np.max(np.abs(full[k].to_numpy()))), 1e-300))
                for k in ("P1", "P2", "Pp", "E_supply", "z1"))
    print(f"P1, P2, Pp, E_supply, z1: largest difference {worst:.1e} of the "
          "signal's range")


if __name__ == "__main__":
    main()
