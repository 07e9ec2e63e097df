"""Benchmark: identification of the bundled logs with cross-validation (target: <= 10 s
on 2 cores, warm cache).

Usage::

    python benchmarks/bench_identify.py [--cold] [--repeat N] [--no-cross-validate]
        [--compare]

``--cold`` uses an empty cache for the compiled CasADi functions, so the C compilation
of the pressure simulator is included (it is cached on disk afterwards). Prints the
wall time of each stage (the cross-validation's: the time it adds after the validation;
its folds run beside the main fit in worker processes) and the accuracy against
data/truth.toml. ``--compare`` also runs the folds one after another after the main fit
(this process bound to one core, Linux) and prints both totals and their ratio,
measured in the same run.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cold", action="store_true", help="empty compiled-function cache")
    ap.add_argument("--repeat", type=int, default=1, help="runs (the best is reported)")
    ap.add_argument("--no-cross-validate", dest="cv", action="store_false",
                    help="without the leave-one-log-out folds")
    ap.add_argument("--compare", action="store_true",
                    help="also run the folds sequentially and print the ratio")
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

    def best_of(sequential: bool) -> tuple[float, object]:
        best = None
        for _ in range(max(1, args.repeat)):
            with _sequential_folds(sequential):
                t0 = time.perf_counter()
                res = identify([logs / "ident_1.csv.gz", logs / "ident_2.csv.gz"], rig,
                               logs / "validation.csv.gz", cross_validate=args.cv)
                wall = time.perf_counter() - t0
            if best is None or wall < best[0]:
                best = (wall, res)
        return best

    wall, res = best_of(False)
    s = res.summary
    print(f"identification of the bundled logs{' with cross-validation' if args.cv else ''}"
          f": {wall:.2f} s wall ({'cold' if args.cold else 'warm'} compile cache, "
          f"{os.cpu_count()} cores, best of {max(1, args.repeat)})")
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
    if args.compare and args.cv:
        wall_seq, res_seq = best_of(True)
        same = res_seq.summary.cross_validation == s.cross_validation
        print(f"folds one after another after the main fit: {wall_seq:.2f} s wall "
              f"({res_seq.summary.timing_s.cross_validation:.2f} s of it the folds); "
              f"beside it in workers: {wall:.2f} s, {wall_seq / wall:.2f}x faster; "
              f"folds {'identical' if same else 'DIFFERENT'}")
    if tmp is not None:
        tmp.cleanup()
    return 0


@contextmanager
def _sequential_folds(on: bool) -> Iterator[None]:
    """With ``on``, this process on one core, so that the folds run in it after the main
    fit (no workers: ``fold_workers`` counts the cores this process may use; Linux)."""
    cores = os.sched_getaffinity(0)
    if on:
        os.sched_setaffinity(0, {min(cores)})
    try:
        yield
    finally:
        os.sched_setaffinity(0, cores)


if __name__ == "__main__":
    sys.exit(main())
