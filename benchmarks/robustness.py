"""Robustness of the ARC controllers (docs/control.md, "Robustness"), as a sweep: runs
``pvtool sweep`` with a bundled spec on data/rig.toml and prints, per trajectory and
controller, the worst and median max |z1| and the share of runs within the paper's
0.01 rad, then the acceptance figures of the robustness corners (docs/sweeps.md,
"Acceptance of the corners"), each the worst over the runs and the share of runs
meeting its bound: max |z1|, off-side deviation from P0 while tracking (RMS, max), mode
switches, short modes, the final hold's supply energy and the estimates' swings (with
the estimate that swung most), and the share of runs meeting every bound, measured now.

Specs: data/sweeps/robustness.toml (the default: a Latin hypercube of 64 plants with
beta x0.7..1.3, every flow gain x0.85..1.15, Gc0 and Df x0.8..1.2, a Coulomb friction
of 30 N m and a payload of 0..25 kg unknown to the controller) or
data/sweeps/corners.toml (``--spec``: 15 plant parameters at the ends of their ranges in
16 corner plants, the slow and fast moves with 0 and 25 kg).

Usage: python benchmarks/robustness.py [--spec FILE] [--out DIR] [--samples N]
       [--workers N]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from pvtool.sweep.acceptance import ACCEPTANCE, meets_all

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "data" / "sweeps" / "robustness.toml"
#: The paper's bound on max |z1|, rad.
BOUND = 0.01


def _sweep(args: argparse.Namespace, out: Path) -> float:
    """Run the sweep into ``out``; the wall time (s)."""
    cmd = [sys.executable, "-m", "pvtool.cli", "--quiet", "sweep", "--model",
           str(ROOT / "data" / "rig.toml"), "--spec", str(args.spec), "--out", str(out),
           "--force"]
    if args.samples:
        cmd += ["--samples", str(args.samples)]
    if args.workers:
        cmd += ["--workers", str(args.workers)]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def _tracking(f: pd.DataFrame) -> None:
    print(f"{'trajectory':<10} {'controller':<22} {'runs':>5} {'failed':>6} "
          f"{'worst mrad':>11} {'median mrad':>12} {'< 10 mrad':>10}")
    for (traj, ctrl), g in f.groupby(["trajectory", "controller"], sort=False):
        ok = g[g["status"] == "ok"]["max_abs_z1"]
        print(f"{traj:<10} {ctrl:<22} {len(g):5d} {len(g) - len(ok):6d} "
              f"{ok.max() * 1e3:11.3f} {ok.median() * 1e3:12.3f} "
              f"{(ok < BOUND).sum() / len(g):10.1%}")


def _worst(g: pd.DataFrame, bound) -> str:
    """The worst figure of the runs that ran (in the bound's unit) and the share of all
    runs meeting the bound (a failed run does not)."""
    ok = g["status"] == "ok"
    v = g.loc[ok, bound.column].dropna().to_numpy(dtype=float)
    share = np.mean(ok & bound.met(g[bound.column].to_numpy(dtype=float)))
    return "-" if not len(v) else f"{v.max() * bound.scale:.4g} ({share:.0%})"


def _acceptance(f: pd.DataFrame) -> None:
    heads = [f"{b.label} {b.text}" for b in ACCEPTANCE]
    widths = [max(len(h), 12) for h in heads]
    print("\nacceptance figures: the worst over the runs (the share of runs meeting the "
          "bound in the header)")
    print(f"{'trajectory':<10} {'controller':<22} "
          + " ".join(f"{h:>{w}}" for h, w in zip(heads, widths, strict=True))
          + f" {'estimate':>8} {'meets all':>9}")
    for (traj, ctrl), g in f.groupby(["trajectory", "controller"], sort=False):
        ok = g[g["status"] == "ok"]
        cells = [_worst(g, b) for b in ACCEPTANCE]
        swings = ok["estimate_swings"].astype(float)
        est = ok.loc[swings.idxmax(), "estimate_swings_of"] if swings.notna().any() else ""
        met = meets_all(g["status"].to_numpy(),
                        {b.column: g[b.column].to_numpy(dtype=float) for b in ACCEPTANCE})
        print(f"{traj:<10} {ctrl:<22} "
              + " ".join(f"{c:>{w}}" for c, w in zip(cells, widths, strict=True))
              + f" {est or '-':>8} {np.mean(met):9.1%}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--spec", type=Path, default=SPEC, help="sweep spec (default: "
                    "data/sweeps/robustness.toml; data/sweeps/corners.toml for the corners)")
    ap.add_argument("--out", type=Path, default=None, help="sweep folder (default: a "
                    "temporary one)")
    ap.add_argument("--samples", type=int, default=None)
    ap.add_argument("--workers", type=int, default=None)
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="robustness-")) / "sweep"
    wall = _sweep(args, out)
    f = pd.read_csv(out / "results.csv", keep_default_na=False, na_values=[""])
    _tracking(f)
    _acceptance(f)
    print(f"{len(f)} runs in {wall:.1f} s wall (pvtool sweep, incl. start-up); "
          f"results in {out}")


if __name__ == "__main__":
    main()
