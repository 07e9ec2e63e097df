"""Robustness of the ARC controllers (docs/control.md, "Robustness"), as a sweep: runs
``pvtool sweep`` with the bundled spec data/sweeps/robustness.toml (the simulated plant
differs from the controller's model by beta x0.7..1.3, every flow gain x0.85..1.15, Gc0
and Df x0.8..1.2, a Coulomb friction of 30 N m, a payload of 0..25 kg unknown to the
controller; a Latin hypercube over the 8 fixed corners' ranges) and prints, per
trajectory and controller, the worst and median max |z1| and the share of runs within
the paper's 0.01 rad, measured now.

Usage: python benchmarks/robustness.py [--out DIR] [--samples N] [--workers N]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "data" / "sweeps" / "robustness.toml"
#: The paper's bound on max |z1|, rad.
BOUND = 0.01


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=None, help="sweep folder (default: a "
                    "temporary one)")
    ap.add_argument("--samples", type=int, default=None)
    ap.add_argument("--workers", type=int, default=None)
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="robustness-")) / "sweep"
    cmd = [sys.executable, "-m", "pvtool.cli", "--quiet", "sweep", "--model",
           str(ROOT / "data" / "rig.toml"), "--spec", str(SPEC), "--out", str(out),
           "--force"]
    if args.samples:
        cmd += ["--samples", str(args.samples)]
    if args.workers:
        cmd += ["--workers", str(args.workers)]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    f = pd.read_csv(out / "results.csv")
    print(f"{'trajectory':<10} {'controller':<22} {'runs':>5} {'failed':>6} "
          f"{'worst mrad':>11} {'median mrad':>12} {'< 10 mrad':>10}")
    for (traj, ctrl), g in f.groupby(["trajectory", "controller"], sort=False):
        ok = g[g["status"] == "ok"]["max_abs_z1"]
        print(f"{traj:<10} {ctrl:<22} {len(g):5d} {len(g) - len(ok):6d} "
              f"{ok.max() * 1e3:11.3f} {ok.median() * 1e3:12.3f} "
              f"{(ok < BOUND).sum() / len(g):10.1%}")
    print(f"{len(f)} runs in {wall:.1f} s wall (pvtool sweep, incl. start-up); "
          f"results in {out}")


if __name__ == "__main__":
    main()
