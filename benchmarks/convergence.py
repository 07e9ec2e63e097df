"""Convergence of the engine's step choice on the CLI's matrix (50 runs): every run at the
default step choice, at 4x and 16x finer steps (``SimConfig(refine=4)``, ``16``: every
period's chosen substep count times 4 or 16), with 40 fixed substeps, and the default and
the 4x finer run with the payload 1e-9 kg heavier. Prints, per run and metric, where the
default leaves the bound of docs/engine.md ("Accuracy": 1 %, 2 kPa for the off-side
pressures) of the 4x finer run, and which runs are ill-conditioned there (the 4x and the
16x finer run, or a run and its 1e-9 kg twin, leave the bound of each other).

Usage: python benchmarks/convergence.py

Nothing is asserted; the figures are measured here and now (a few minutes on 2 cores).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

#: The metrics the bound is on (RunMetrics fields) and whether each is a pressure.
METRICS = {"max_abs_z1": False, "final_abs_z1": False, "offside_dev_rms": True,
           "offside_dev_max": True, "E_supply": False, "n_switches": False}


def within(name: str, a: float | None, b: float | None) -> bool:
    """Whether ``a`` is within the bound of ``b``: 2 kPa for the off-side pressures, 1 %
    otherwise (both None: a run without the figure)."""
    if a is None or b is None:
        return a is None and b is None
    if METRICS[name]:
        return abs(a - b) <= 2.0e3
    return abs(a - b) <= 0.01 * abs(b)


def _fmt(v: dict) -> str:
    """The figures of the default, 4x, 16x finer and fixed-40 runs."""
    return " ".join(f"{k} {v[k]:.6g}" for k in ("default", "4x", "16x", "fixed 40"))


def main() -> None:
    from pvtool.control.trajectory import get_trajectory
    from pvtool.model.rigfile import load_rig
    from pvtool.sim.engine import SimConfig
    from pvtool.sim.matrix import MatrixSpec, matrix_scenarios, overrunning_case
    from pvtool.sim.metrics import run_metrics
    from pvtool.sim.scenario import run_scenario, scenario_engine
    from pvtool.sim.schedule import Schedule

    argparse.ArgumentParser(description=__doc__).parse_args()
    rig = load_rig(Path(__file__).resolve().parents[1] / "data" / "rig.toml")
    slow = get_trajectory("slow")
    spec = MatrixSpec(rig, (slow, get_trajectory("fast")), cases=(overrunning_case(slow),))
    configs = {"default": SimConfig(), "4x": SimConfig(refine=4), "16x": SimConfig(refine=16),
               "fixed 40": SimConfig(adaptive=False, substeps=40)}
    runs: dict[str, dict[str, dict]] = {}
    n_sub = {}
    for sc in matrix_scenarios(spec):
        p = sc.payload_schedule
        twin = dataclasses.replace(sc, payload=Schedule(p.times, tuple(v + 1e-9 for v in p.values),
                                                        p.kind))
        row = {}
        for name, cfg in configs.items():
            eng = scenario_engine(sc, cfg)
            run = run_scenario(sc, engine=eng)
            row[name] = run_metrics(run.frame)
            if name == "default":
                n_sub[sc.label] = float(run.frame["n_sub"].mean())
            if name in ("default", "4x"):
                row[name + " +1e-9 kg"] = run_metrics(run_scenario(twin, engine=eng).frame)
        runs[sc.label] = row
    fails, ill = [], []
    for label, row in runs.items():
        for m in METRICS:
            v = {k: getattr(r, m) for k, r in row.items()}
            why = [w for w, (a, b) in {"4x/16x": ("16x", "4x"),
                                       "1e-9 kg": ("default +1e-9 kg", "default"),
                                       "1e-9 kg at 4x": ("4x +1e-9 kg", "4x")}.items()
                   if not within(m, v[a], v[b])]
            if why:
                ill.append((label, m, why, v))
            elif not within(m, v["default"], v["4x"]):
                fails.append((label, m, v))
    print(f"{len(runs)} runs; default substeps per period {sum(n_sub.values()) / len(n_sub):.3f}"
          " on average")
    print(f"ill-conditioned (run, metric): {len(ill)}")
    for label, m, why, v in ill:
        print(f"  {label:50s} {m:16s} {', '.join(why):14s} {_fmt(v)}")
    print(f"default outside the bound of the 4x finer run, well-conditioned: {len(fails)}")
    for label, m, v in fails:
        print(f"  {label:50s} {m:16s} {_fmt(v)}")


if __name__ == "__main__":
    main()
