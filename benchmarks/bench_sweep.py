"""Speed of ``pvtool sweep``: N runs (default 1024) of the slow move with the off-side
ARC over a Latin hypercube of the robustness ranges, on the local worker
processes and on a Dask LocalCluster of as many workers, in the same invocation, after
the engine is compiled (a first tiny sweep warms the cache). Prints the wall time of
each path (the sweep's running time, from sweep.json, and the command's wall time),
runs per second, x real time summed over runs per core, and the Dask / local ratio.

Targets on a 2-core machine: 1024 runs in <= 30 s wall with the local
workers (>= 400x real time summed over the runs: 1024 x 12 s / 30 s = 410x, 205x per
core), the Dask LocalCluster within 1.3x of the local workers. Two processes get 1.5-2.1x
the throughput of one on this VM when nothing else runs (benchmarks/bench_scaling.py).

Usage: python benchmarks/bench_sweep.py [--runs 1024] [--workers 2] [--no-dask]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SPEC = """[sweep]
format = 1
name = "bench"
design = "lhs"
samples = {n}
seed = 1
chunk = 8

[[scenario]]
trajectory = "slow"
controllers = ["offside"]
supply = "constant"

[parameters]
beta = {{uniform = [0.7, 1.3]}}
K = {{uniform = [0.85, 1.15]}}
Gc0 = {{uniform = [0.8, 1.2]}}
Df = {{uniform = [0.8, 1.2]}}
payload = {{uniform = [0.0, 25.0]}}
"""


def sweep(folder: Path, n: int, extra: list[str]) -> tuple[float, dict]:
    """Run one sweep of ``n`` runs; its command wall time (s) and sweep.json."""
    spec = folder / f"bench_{n}.toml"
    spec.write_text(SPEC.format(n=n))
    out = folder / f"out_{n}_{'_'.join(extra).replace('-', '')}"
    cmd = [sys.executable, "-m", "pvtool.cli", "--quiet", "sweep", "--model",
           str(ROOT / "data" / "rig.toml"), "--spec", str(spec), "--out", str(out),
           "--force", *extra]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0, json.loads((out / "sweep.json").read_text())


def line(name: str, wall: float, doc: dict, cores: int) -> str:
    run_s = doc["timings"]["run_s"]
    t = doc["timings"]
    rtf = doc["simulated_s"] / run_s / cores
    return (f"{name:<28} {doc['runs']:5d} runs  {run_s:7.1f} s running  {wall:7.1f} s "
            f"command  {doc['runs'] / run_s:6.1f} runs/s  {rtf:6.1f}x real time per core  "
            f"engine {t['engine_s'] / t['task_s']:.0%} of the task time  "
            f"({doc['failed']} failed)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=1024)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--no-dask", action="store_true")
    args = ap.parse_args()
    w = ["--workers", str(args.workers)]
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        sweep(folder, 2, ["--workers", "1"])  # compile (or load) the engine once
        wall, doc = sweep(folder, args.runs, w)
        print(line(f"local, {args.workers} workers", wall, doc, args.workers))
        if not args.no_dask:
            wall_d, doc_d = sweep(folder, args.runs, ["--scheduler", "local", *w])
            print(line(f"dask LocalCluster, {args.workers}", wall_d, doc_d, args.workers))
            print(f"Dask / local: {doc_d['timings']['run_s'] / doc['timings']['run_s']:.2f}x "
                  f"running, {wall_d / wall:.2f}x command")


if __name__ == "__main__":
    main()
