"""Benchmark: compiled closed-loop engine vs the scipy reference, same process, same run.

Usage: python benchmarks/bench_sim.py [--controller NAME] [--trajectory slow]
                                     [--no-reference] [--no-matrix] [--alpha0 A]

Prints compile time (fresh cache), cache-hit preparation time, wall times of the compiled
engine and of the scipy reference on the same 12 s scenario, their ratio and the real-time
factor, then the wall time of the paper's 12-run matrix, of the paper's matrix with every
matrix controller on both supplies and of the CLI's matrix
(with the overrunning-load scenario; CSV and metrics writing included) after compilation.
Nothing is asserted; the numbers are measured here and now.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import tempfile
import time
from pathlib import Path


def main() -> None:
    from pvtool.control.registry import controller_names

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--controller", default="offside", choices=controller_names())
    ap.add_argument("--trajectory", default="slow")
    ap.add_argument("--payload", type=float, default=0.0)
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--no-reference", action="store_true")
    ap.add_argument("--no-matrix", action="store_true")
    ap.add_argument("--alpha0", type=float, default=0.0,
                    help="entrained air of the plant (default 0: the nominal rig's none)")
    ap.add_argument("--substeps", type=int, default=0,
                    help="fixed RK4 substeps per period (default: chosen per period)")
    args = ap.parse_args()

    cache = tempfile.mkdtemp(prefix="pvtool-bench-cache-")
    os.environ["PVTOOL_CACHE_DIR"] = cache

    from pvtool.control.trajectory import get_trajectory
    from pvtool.model.plant import PlantParams, make_plant
    from pvtool.model.rigfile import load_rig
    from pvtool.sim import engine as engine_mod
    from pvtool.sim.scenario import Scenario, build_controller

    rig = load_rig(Path(__file__).resolve().parents[1] / "data" / "rig.toml")
    rig = dataclasses.replace(rig, fluid=dataclasses.replace(rig.fluid, alpha0=args.alpha0))
    traj = get_trajectory(args.trajectory)
    sc = Scenario(model=rig, trajectory=traj, payload=args.payload, controller=args.controller)
    ctrl = build_controller(sc)
    plant = make_plant(ctrl.plant_kind)
    pp = PlantParams(rig, mL=args.payload)
    x0 = plant.initial_state(traj.q0, pp)

    cfg = (engine_mod.SimConfig(adaptive=False, substeps=args.substeps) if args.substeps
           else engine_mod.SimConfig())
    t0 = time.perf_counter()
    eng = engine_mod.Engine(plant, ctrl, pp, cfg)
    build = time.perf_counter() - t0
    info = eng.prepare()
    print(f"scenario: {sc.label}, {traj.t_end:g} s simulated, dt = {eng.config.dt:g} s, "
          + (f"RK4 substeps chosen per period (|lambda h| < {eng.config.stability:g}, "
             f"pressure error < {eng.config.pressure_tol:g} Pa)"
             if eng.config.adaptive else f"{eng.config.substeps} RK4 substeps"))
    print(f"build (SX graph)          {build:8.3f} s")
    print(f"compile (fresh cache)     {info.seconds:8.3f} s   [{info.mode}]")
    engine_mod.clear()  # a fresh process: build again, load the library from disk
    eng2 = engine_mod.Engine(plant, ctrl, pp, cfg)
    t0 = time.perf_counter()
    info2 = eng2.prepare()
    print(f"prepare (cache hit)       {time.perf_counter() - t0:8.3f} s   [{info2.mode}]")
    walls = []
    n_sub = None
    for _ in range(args.repeat):
        run = eng2.run(x0, traj.t_end, pp)
        walls.append(run.wall_time)
    n_sub = run.frame["n_sub"]
    wall = min(walls)
    print(f"RK4 substeps per period    mean {n_sub.mean():.2f}, max {n_sub.max():.0f}")
    print(f"compiled engine run       {wall:8.4f} s   (best of {args.repeat}; "
          f"median {sorted(walls)[len(walls) // 2]:.4f} s)")
    print(f"real-time factor          {traj.t_end / wall:8.0f} x")
    if not args.no_reference:
        _bench_reference(eng2, x0, traj.t_end, pp, run, wall)
    if not args.no_matrix:
        _bench_matrix(rig, cfg)


def _bench_reference(eng, x0, t_end, pp, run, wall) -> None:
    """The scipy reference on the same scenario, and how far it lands from ``run``."""
    from pvtool.sim.reference import simulate_reference

    ref = simulate_reference(eng, x0, t_end, pp)
    print(f"scipy reference (LSODA)   {ref.wall_time:8.2f} s")
    print(f"engine speed-up vs scipy  {ref.wall_time / wall:8.0f} x")
    dq = (ref.frame["q"] - run.frame["q"]).abs().max()
    dP = max((ref.frame[k] - run.frame[k]).abs().max() for k in ("P1", "P2"))
    print(f"max |dq| = {dq:.3g} rad, max |dP| = {dP:.3g} Pa over the whole run "
          "(long holds may settle differently, see docs/engine.md, \"Accuracy\")")


def _bench_matrix(rig, cfg) -> None:
    """Wall time of the 12-run matrix (4 scenarios x the paper's three controllers,
    constant supply; target <= 1.5 s on 2 cores), of the paper's matrix with both
    baselines and supplies, and of the CLI's matrix (with the overrunning-load scenario), once
    everything is compiled (CSVs and metrics.json written)."""
    from pvtool.control.trajectory import get_trajectory
    from pvtool.sim.matrix import MatrixSpec, overrunning_case, run_matrix

    trajs = (get_trajectory("slow"), get_trajectory("fast"))
    specs = (("the paper's 3 controllers, constant supply",
              MatrixSpec(rig, trajs, config=cfg, supplies=("constant",),
                         controllers=("offside", "constp0", "conventional"))),
             ("paper", MatrixSpec(rig, trajs, config=cfg)),
             ("CLI", MatrixSpec(rig, trajs, config=cfg,
                                cases=(overrunning_case(get_trajectory("slow")),))))
    with tempfile.TemporaryDirectory() as tmp:
        for name, spec in specs:
            run_matrix(spec, Path(tmp) / f"warm-{name}")  # build and compile
            t0 = time.perf_counter()
            res = run_matrix(spec, Path(tmp) / f"runs-{name}")
            total = time.perf_counter() - t0
            simulated = sum(r.metrics.duration for r in res.runs)
            print(f"{len(res.runs)}-run matrix ({name}) after compile {total:6.2f} s wall "
                  f"({res.wall_time:.2f} s in the engine, {simulated:.0f} s simulated; "
                  f"{total / len(res.runs) * 1e3:.0f} ms wall per run)")


if __name__ == "__main__":
    main()
