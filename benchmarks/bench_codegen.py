"""Benchmark: the compiled closed loop built three ways from the same CasADi functions:
the unrolled chain of periods (pvtool/sim/chain.py, ``repeat_periods``) with CasADi's
auxiliary functions (casadi_fmin, casadi_fmax, casadi_fabs, casadi_sq, casadi_copy)
global, as CasADi generates them; the same chain with them ``static inline``
(pvtool/codegen/compile.py, ``_HELPER``); and the chunk as a C loop over the period function
(pvtool/sim/loop.py, helpers inlined), as pvtool compiles it now.

Usage: python benchmarks/bench_codegen.py [--controller offside] [--trajectory slow]
                                          [--payload 0] [--repeat 15]

The libraries are built in this process (a fresh compile cache), then run the same
scenario from the same inputs, alternately; prints each one's compile time, best and
median run time, the ratios, and how far the runs' logs lie apart (inlined, the compiler
may fuse a few more multiply-adds; the loop evaluates the same functions in the same
order). Nothing is asserted.
"""

from __future__ import annotations

import time

import numpy as np
from engine_case import engine_case, parse_args


def main() -> None:
    args = parse_args(__doc__)

    from pvtool.codegen.compile import compile_function
    from pvtool.model.pack import flatten
    from pvtool.sim.engine import Engine, SimConfig
    from pvtool.sim.loop import compile_loop

    case = engine_case(args)
    sc, ctrl, plant, pp, x0 = case.sc, case.ctrl, case.plant, case.pp, case.x0
    traj = sc.trajectory
    cfg = SimConfig()
    eng = Engine(plant, ctrl, pp, cfg)
    t, W = eng.exogenous(traj.t_end, pp, sc.plant_schedule)
    inputs = (flatten(pp)[1], flatten(ctrl.params)[1])
    n_chunks = len(t) // cfg.chunk

    def run(fn) -> np.ndarray:
        xp, xc, logs = x0, ctrl.initial_state(x0[:4]), []
        for k in range(n_chunks):
            xs, cs, lg = fn(xp, xc, W[:, k * cfg.chunk:(k + 1) * cfg.chunk], cfg.dt, *inputs)
            xp, xc = xs[:, -1], cs[:, -1] if cs.size else xc
            logs.append(lg)
        return np.hstack(logs)

    variants = {}
    fns = eng.functions
    for name in ("global (CasADi)", "static inline", "loop"):
        fn, info = (compile_loop(fns.chunk_fn, fns.step_fn, fns.prep_fn, fns.prepc_fn,
                                 cfg.chunk) if name == "loop" else
                    compile_function(fns.chunk_fn, static_helpers=name == "static inline"))
        if info.mode != "compiled":
            raise SystemExit(f"no compiled library ({info.mode}): needs a C compiler")
        variants[name] = (fn, info.seconds)
    walls: dict[str, list[float]] = {k: [] for k in variants}
    logs = {k: run(fn) for k, (fn, _) in variants.items()}
    for _ in range(args.repeat):
        for k, (fn, _) in variants.items():
            t0 = time.perf_counter()
            run(fn)
            walls[k].append(time.perf_counter() - t0)
    print(f"scenario {sc.label}: {traj.t_end:g} s simulated, {n_chunks} chunks of "
          f"{cfg.chunk} periods, best and median of {args.repeat}, alternating")
    for k, (_, seconds) in variants.items():
        w = sorted(walls[k])
        print(f"{k:<16} compile {seconds:6.1f} s   run {w[0] * 1e3:7.1f} ms best, "
              f"{w[len(w) // 2] * 1e3:7.1f} ms median   {traj.t_end / w[0]:5.0f}x real time")
    for a, b in (("global (CasADi)", "static inline"), ("static inline", "loop")):
        print(f"{a} / {b}: {min(walls[a]) / min(walls[b]):.2f}x (best), "
              f"{np.median(walls[a]) / np.median(walls[b]):.2f}x (median)")
        ref, new = logs[a], logs[b]
        scale = np.maximum(np.abs(ref).max(axis=1, keepdims=True), 1e-300)
        diff = (np.abs(new - ref) / scale).max(axis=1)
        print(f"  logs: {int((diff > 0).sum())} of {len(diff)} signals differ at all; "
              f"largest difference {diff.max():.2e} of the signal's range")


if __name__ == "__main__":
    main()
