"""Benchmark: identification of the bundled logs (target: < 60 s on 2 cores).

Usage::

    python benchmarks/bench_identify.py [--cold] [--repeat N]

``--cold`` uses an empty cache for the compiled CasADi functions, so the C compilation
of the pressure simulator is included (it is cached on disk afterwards). Prints the
wall time of each stage and the accuracy against data/truth.toml.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cold", action="store_true", help="empty compiled-function cache")
    ap.add_argument("--repeat", type=int, default=1, help="runs (the best is reported)")
    args = ap.parse_args(argv)
    tmp = None
    if args.cold:
        tmp = tempfile.TemporaryDirectory()
        os.environ["PVTOOL_CACHE_DIR"] = tmp.name

    from pvtool.identify.pipeline import identify
    from pvtool.model.params import VALVE_NAMES
    from pvtool.model.rigfile import load_rig
    from pvtool.model.valves import flow_gain, full_open_gain

    rig = load_rig(ROOT / "data" / "rig.toml")
    truth = load_rig(ROOT / "data" / "truth.toml")
    logs = ROOT / "data" / "logs"
    best = None
    for _ in range(max(1, args.repeat)):
        t0 = time.perf_counter()
        res = identify([logs / "ident_1.csv.gz", logs / "ident_2.csv.gz"], rig,
                       logs / "validation.csv.gz")
        wall = time.perf_counter() - t0
        if best is None or wall < best[0]:
            best = (wall, res)
    wall, res = best
    s = res.summary
    print(f"identification of the bundled logs: {wall:.2f} s wall "
          f"({'cold' if args.cold else 'warm'} compile cache, {os.cpu_count()} cores)")
    for k, v in dataclasses.asdict(s.timing_s).items():
        print(f"  {k:<11}{v:7.2f} s")
    print(f"beta error {100 * (s.beta.value / truth.fluid.beta - 1):+.3f} %")
    for i, name in enumerate(VALVE_NAMES):
        v = s.valves[name]
        tv = truth.valves[i]
        db = v.deadband.value
        kt = np.array([float(flow_gain(db + g, tv)) for g in v.opening_grid])
        ident = np.array(v.knot_identified)
        ident[0] = False
        err = (np.array(v.K, dtype=float) - kt)[ident] / float(full_open_gain(tv))
        rms = 100 * float(np.sqrt(np.mean(err**2))) if ident.any() else float("nan")
        print(f"{name}: deadband error {db - tv.deadband:+.3f} V, table RMS error "
              f"{rms:.2f} % of full-open gain over {int(ident.sum())} knots")
    val = s.validation
    print(f"validation fit P1 {val.fit_P1:.2f} %, P2 {val.fit_P2:.2f} %")
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
