"""The tables of docs/control.md, "Reproduction of the paper's results", measured now:
the CLI's matrix (the paper's four scenarios and the overrunning-load scenario, every
matrix controller), in full and compact (one row per scenario, BENCHMARKS.md), the
savings of the programmable-valve controllers and the payload adaptation of ``offside``
(load_init off, the default, and on; the payload schedule ``0@0,25@4.8``).

Usage: python benchmarks/reproduction.py [--gains gains.toml]

Prints Markdown tables. Nothing is asserted (the bounds are in tests/control/test_arc.py
and tests/sim/test_overrunning.py); the numbers are the runs of this process.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _matrix_table(model: Path, settings) -> None:
    from pvtool.commands.simulate import MatrixExtras, run_paper_matrix
    from pvtool.model.rigfile import load_rig

    with tempfile.TemporaryDirectory() as tmp:
        res = run_paper_matrix(load_rig(model), model, Path(tmp), True,
                               extras=MatrixExtras(settings=settings))
    print("| scenario | controller | max \\|z1\\| (mrad) | final \\|z1\\| (mrad) | max \\|z1\\| "
          "within 0.3 s after a switch into T1-T6 (mrad) | supply energy (kJ) | anticipated "
          "LS energy (kJ) | time in T3/R1/R3 (s) | off-side deviation from P0 while "
          "tracking, RMS / max (kPa) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in res.runs:
        m = r.metrics
        off = (f"{m.offside_dev_rms / 1e3:.0f} / {m.offside_dev_max / 1e3:.0f}"
               if m.offside_dev_rms is not None else "n/a")
        print(f"| {r.scenario} | {r.controller} | {m.max_abs_z1 * 1e3:.3f} | "
              f"{m.final_abs_z1 * 1e3:.3f} | {m.max_abs_z1_after_switch * 1e3:.3f} | "
              f"{m.E_supply / 1e3:.3f} | {m.E_ls_anticipated / 1e3:.3f} | "
              f"{m.energy_free_time:.2f} | {off} |")
    print(f"\n{len(res.runs)} runs, {res.wall_time:.2f} s wall")
    _compact_table(res)
    for c in ("offside", "offside-regen"):
        _savings_table(res, c)


def _compact_table(res) -> None:
    """max |z1| (mrad) and supply energy (kJ) per scenario and controller."""
    ctrls = list(dict.fromkeys(r.controller for r in res.runs))
    by = {(r.scenario, r.controller): r.metrics for r in res.runs}
    print("\n| scenario | " + " | ".join(f"{c}: max \\|z1\\| mrad, kJ" for c in ctrls)
          + " |")
    print("|---|" + "---|" * len(ctrls))
    for s in dict.fromkeys(r.scenario for r in res.runs):
        print(f"| {s} | " + " | ".join(
            f"{by[(s, c)].max_abs_z1 * 1e3:.2f}, {by[(s, c)].E_supply / 1e3:.3f}"
            for c in ctrls) + " |")


def _savings_table(res, ctrl: str) -> None:
    """Savings of ``ctrl`` against each baseline on each supply, and the paper's
    anticipated figure (constant-supply runs against the symmetric valve)."""
    from pvtool.report.tables import saving_percent

    by = {(r.scenario, r.controller): r.metrics for r in res.runs}
    motions = sorted({r.scenario.replace("_ls", "") for r in res.runs},
                     key=[r.scenario for r in res.runs].index)
    print(f"\n| scenario | {ctrl} vs conventional, constant (%) | vs matched, constant (%) | "
          "anticipated LS vs conventional (paper, %) | vs conventional, LS pump (%) | "
          "vs matched, LS pump (%) | conventional LS pump / its anticipated figure |")
    print("|---|---|---|---|---|---|---|")
    for s in motions:
        ls = s + "_ls"

        def sav(scen, base, attr="E_supply"):
            saving = saving_percent(getattr(by[(scen, ctrl)], attr),
                                    getattr(by[(scen, base)], attr))
            return "-" if saving is None else f"{saving:.1f}"
        ratio = by[(ls, "conventional")].E_supply / by[(s, "conventional")].E_ls_anticipated
        print(f"| {s} | {sav(s, 'conventional')} | {sav(s, 'conventional-matched')} | "
              f"{sav(s, 'conventional', 'E_ls_anticipated')} | {sav(ls, 'conventional')} | "
              f"{sav(ls, 'conventional-matched')} | {ratio:.2f} |")


def _adaptation_table(model: Path, settings) -> None:
    from pvtool.control.settings import ControllerSettings
    from pvtool.control.trajectory import PRESETS, moving_intervals
    from pvtool.model.rigfile import load_rig
    from pvtool.sim.scenario import Scenario, run_scenario
    from pvtool.sim.schedule import parse_schedule

    rig = load_rig(model)
    base = settings or ControllerSettings()
    truth = rig.arm.Jc / (rig.arm.Jc + 25.0 * rig.arm.le**2)
    print(f"\n| move | payload (kg) | load_init | max \\|z1\\| (mrad) | final \\|z1\\| (mrad) | "
          f"theta1 start -> check -> end (truth {truth:.3f}) |")
    print("|---|---|---|---|---|---|")
    rows = [("slow", "25", False), ("slow", "25", True), ("fast", "25", False),
            ("fast", "25", True), ("slow", "0@0,25@4.8", False)]
    for traj, payload, load_init in rows:
        s = dataclasses.replace(base, arc=dataclasses.replace(base.arc, load_init=load_init))
        sched = parse_schedule(payload, "--payload", "step", unit="kg", nonnegative=True)
        sc = Scenario(model=rig, trajectory=PRESETS[traj], payload=sched,
                      controller="offside", settings=s)
        f = run_scenario(sc).frame
        t_check = (3.0 if traj == "fast" else moving_intervals(PRESETS[traj])[0][1])
        if "@" in payload:
            t_check = 4.8
        th1 = f["th1"].to_numpy()
        z1 = np.abs(f["z1"].to_numpy())
        mid = float(np.interp(t_check, f["t"], th1))
        print(f"| {traj} | {payload} | {'on' if load_init else 'off'} | {z1.max() * 1e3:.2f} | "
              f"{z1[-1] * 1e3:.3f} | {th1[0]:.3f} -> {mid:.3f} (t = {t_check:g} s) -> "
              f"{th1[-1]:.3f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--model", type=Path, default=ROOT / "data" / "rig.toml")
    ap.add_argument("--gains", type=Path, default=None)
    args = ap.parse_args()
    settings = None
    if args.gains:
        from pvtool.control.gainsfile import load_settings

        settings = load_settings(args.gains)
    _matrix_table(args.model, settings)
    _adaptation_table(args.model, settings)


if __name__ == "__main__":
    main()
