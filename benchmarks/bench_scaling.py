"""Benchmark: how much two processes get out of this machine's two cores, on the engine's
own work (the local sweep runs one worker process per core).

Usage: python benchmarks/bench_scaling.py [--chunks 600] [--processes 2]

Each process loads the compiled chunk function of the slow move with ``offside`` (from a
shared fresh compile cache, compiled once before) and calls it ``--chunks`` times on the
same inputs (1000 periods each, no Python between the calls but the ctypes call). First
one process alone, then ``--processes`` at once; prints the time per chunk of each and
the throughput of all of them together relative to one process alone. Nothing is
asserted.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time


def _engine():
    from engine_case import engine_case

    from pvtool.sim.engine import Engine

    case = engine_case(argparse.Namespace(controller="offside", trajectory="slow",
                                          payload=10.0))
    eng = Engine(case.plant, case.ctrl, case.pp)
    eng.prepare()
    return eng, case.x0, case.sc.trajectory.t_end, case.pp


def worker(chunks: int) -> None:
    """Call the chunk function ``chunks`` times; print seconds per chunk."""
    import numpy as np

    from pvtool.model.pack import flatten

    eng, x0, t_end, pp = _engine()
    fn = eng._chunk_fn
    _, W = eng.exogenous(t_end, pp)
    args = (x0, eng.controller.initial_state(x0[:4]), W[:, 2000:3000], eng.config.dt,
            flatten(pp)[1], flatten(eng.controller.params)[1])
    log = np.empty(fn.shapes_out[2], order="F")
    fn(*args, out={2: log})
    t0 = time.perf_counter()
    for _ in range(chunks):
        fn(*args, out={2: log})
    print((time.perf_counter() - t0) / chunks)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--chunks", type=int, default=600)
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        worker(args.chunks)
        return
    os.environ["PVTOOL_CACHE_DIR"] = tempfile.mkdtemp(prefix="pvtool-bench-cache-")
    _engine()  # compile once into the shared cache
    cmd = [sys.executable, __file__, "--worker", "--chunks", str(args.chunks)]

    def batch(n: int) -> list[float]:
        procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True) for _ in range(n)]
        return [float(p.communicate()[0].split()[-1]) for p in procs]

    alone = batch(1)[0]
    together = batch(args.processes)
    again = batch(1)[0]
    print(f"one process alone        {alone * 1e3:6.2f} ms per 1000-period chunk "
          f"(again after: {again * 1e3:.2f} ms)")
    for i, s in enumerate(together):
        print(f"process {i + 1} of {args.processes} at once  {s * 1e3:6.2f} ms per chunk")
    ref = min(alone, again)
    total = sum(ref / s for s in together)
    print(f"{args.processes} processes together: {total:.2f}x the throughput of one alone")


if __name__ == "__main__":
    main()
